"""Cost of an ME plant stepped by the master against fmpy.simulate_fmu's own ME run, in one run.

    python benchmarks/model_exchange_cost.py [--duration 5] [--tolerance 1e-8]

A: the master runs Exoskeleton5DOF.fmu (FMI 2.0) through its Model Exchange interface, CVODE
   at the given relative tolerance, 1 ms communication step, constant inputs, recording q.
B: fmpy.simulate_fmu on the same FMU, fmi_type="ModelExchange", same CVODE tolerance and
   output interval, the same constant inputs, recording q.
Both include opening the FMU; each is the best of three. Target: ratio A / B <= 1.5.
C (for information): A under a PD block, whose torque changes at every step, so CVODE is
   restarted at every communication point (what a feedback loop costs in ME).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from fmpy import simulate_fmu

from cosim.blocks import Constant, PDController
from cosim.export import build
from cosim.master import Master, Wiring
from cosim.plant import Plant

N = 5
STEP = 1e-3
TORQUE = 0.1


def master_run(path, duration: float, tolerance: float, feedback: bool = False) -> float:
    w = Wiring()
    w.add("arm", Plant(path, interface="me", tolerance=tolerance))
    w.add("zero", Constant(np.zeros(N), duration))
    w.connect("zero.y", "arm.tau_ext")
    if feedback:
        w.add("pd", PDController([50, 50, 20, 2, 2], [5, 5, 2, 0.2, 0.2], STEP))
        w.add("ref", Constant(np.full(N, 0.3), duration))
        for src, dst in (("ref.y", "pd.r"), ("zero.y", "pd.r_dot"), ("arm.q", "pd.y"),
                         ("arm.qd", "pd.y_dot"), ("pd.u", "arm.u")):
            w.connect(src, dst)
    else:
        w.add("torque", Constant(np.full(N, TORQUE), duration))
        w.connect("torque.y", "arm.u")
    start = time.perf_counter()
    master = Master(w, STEP, record=["arm.q"], progress=False)
    master.run_trial(duration)
    master.close()
    return time.perf_counter() - start


def fmpy_run(path, duration: float, tolerance: float) -> float:
    names = [f"u[{i + 1}]" for i in range(N)] + [f"tau_ext[{i + 1}]" for i in range(N)]
    row = [TORQUE] * N + [0.0] * N
    signal = np.array([(0.0, *row), (duration, *row)], dtype=[("time", float)] + [(n, float) for n in names])
    start = time.perf_counter()
    simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=duration, relative_tolerance=tolerance,
                 output_interval=STEP, input=signal, output=[f"q[{i + 1}]" for i in range(N)])
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--tolerance", type=float, default=1e-8)
    args = parser.parse_args()
    path = build("Exoskeleton5DOF", 2).path
    steps = round(args.duration / STEP)
    a = min(master_run(path, args.duration, args.tolerance) for _ in range(3)) / steps * 1e6
    b = min(fmpy_run(path, args.duration, args.tolerance) for _ in range(3)) / steps * 1e6
    c = master_run(path, args.duration, args.tolerance, feedback=True) / steps * 1e6
    print(f"A master, ME Exoskeleton5DOF.fmu, CVODE, constant input   {a:8.1f} us per step")
    print(f"B fmpy.simulate_fmu ME, same FMU, tolerance and input     {b:8.1f} us per step")
    print(f"ratio A / B                                               {a / b:8.2f}   (target <= 1.5)")
    print(f"C master, ME under PD feedback (CVODE restart each step)  {c:8.1f} us per step")


if __name__ == "__main__":
    main()
