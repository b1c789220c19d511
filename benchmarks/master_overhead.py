"""Per-step cost of the co-simulation master against fmpy.simulate_fmu, in one run.

    python benchmarks/master_overhead.py [--duration 20]

A: the master runs Exoskeleton5DOF.fmu (FMI 2.0, RK4, 1 ms) under a PD block at 1 ms with a
   constant reference, recording q.
B: fmpy.simulate_fmu on the same FMU, same solver and step, constant input, recording q.
Both include opening the FMU; each is the best of three. Target: ratio A / B <= 1.5.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from fmpy import simulate_fmu

from cosim.blocks import Constant, PDController
from cosim.export import build
from cosim.master import Master, Wiring
from cosim.plant import Plant, PortMap

N = 5
STEP = 1e-3
PARAMETERS = {"solver.method": 2, **{f"b_joint[{i + 1}]": 0.5 for i in range(N)}}


def bare_master(path, duration: float, native: bool = True) -> Master:
    """The arm FMU under a PD block, the master's lightest closed loop (``native``: in the
    native loop, cosim.native_loop, or in Python)."""
    ports = PortMap.from_toml(path.with_suffix(".toml"))
    ports.parameters.update(PARAMETERS)
    w = Wiring()
    w.add("arm", Plant(path, ports))
    w.add("pd", PDController([50, 50, 20, 2, 2], [5, 5, 2, 0.2, 0.2], STEP))
    w.add("ref", Constant(np.full(N, 0.3), duration))
    w.add("zero", Constant(np.zeros(N), duration))
    for src, dst in (("ref.y", "pd.r"), ("zero.y", "pd.r_dot"), ("arm.q", "pd.y"),
                     ("arm.qd", "pd.y_dot"), ("pd.u", "arm.u"), ("zero.y", "arm.tau_ext")):
        w.connect(src, dst)
    return Master(w, STEP, record=["arm.q"], progress=False, native=native)


def master_run(path, duration: float) -> float:
    """Wall time of one run, opening the FMU included (as fmpy's simulate_fmu does)."""
    start = time.perf_counter()
    master = bare_master(path, duration)
    master.run_trial(duration)
    master.close()
    return time.perf_counter() - start


def fmpy_run(path, duration: float) -> float:
    names = [f"u[{i + 1}]" for i in range(N)] + [f"tau_ext[{i + 1}]" for i in range(N)]
    row = [0.1] * N + [0.0] * N
    signal = np.array([(0.0, *row), (duration, *row)], dtype=[("time", float)] + [(n, float) for n in names])
    start = time.perf_counter()
    simulate_fmu(str(path), stop_time=duration, step_size=STEP, output_interval=STEP,
                 start_values=PARAMETERS, input=signal, output=[f"q[{i + 1}]" for i in range(N)])
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args()
    path = build("Exoskeleton5DOF", 2).path
    steps = round(args.duration / STEP)
    a = min(master_run(path, args.duration) for _ in range(3)) / steps * 1e6
    b = min(fmpy_run(path, args.duration) for _ in range(3)) / steps * 1e6
    print(f"master, PD block + Exoskeleton5DOF.fmu, 1 ms   {a:8.1f} us per step")
    print(f"fmpy.simulate_fmu, constant input, 1 ms        {b:8.1f} us per step")
    print(f"ratio master / simulate_fmu                    {a / b:8.2f}   (target <= 1.5)")


if __name__ == "__main__":
    main()
