"""What running an FMU in a process of its own costs per step, side by side in one run.

    python benchmarks/isolated_plant.py [--steps 20000] [--repeats 3]

The exoskeleton FMU (FMI 2.0, Co-Simulation, 5 torque inputs, q and q' out) stepped at 1 ms
by the master with constant torques: in process (``Plant``, the master's Python loop, as for
an isolated one), and isolated (``IsolatedPlant``: a step, with the inputs and the outputs
after it, is one round trip over a pipe to the child). Prints each one's cost per step (the
median of the repeats) and their ratio.
"""

from __future__ import annotations

import argparse
import statistics
import time

from cosim.blocks import Constant
from cosim.export import build
from cosim.master import Master, Wiring
from cosim.isolated_plant import IsolatedPlant
from cosim.plant import Plant, PortMap


def seconds_per_step(isolate: bool, steps: int, step: float = 1e-3) -> float:
    fmu = build("Exoskeleton5DOF", 2).path
    w = Wiring()
    w.add("arm", (IsolatedPlant if isolate else Plant)(fmu, PortMap.from_toml(fmu.with_suffix(".toml"))))
    w.add("tau", Constant([0.0] * 5, step))
    w.connect("tau.y", "arm.u")
    w.connect("tau.y", "arm.tau_ext")
    master = Master(w, step, record=["arm.q"], progress=False, native=False)
    try:
        master.run_trial(step * 100)  # (open, warm up)
        started = time.perf_counter()
        master.run_trial(step * steps)
        return (time.perf_counter() - started) / steps
    finally:
        master.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    runs = {False: [], True: []}
    for _ in range(args.repeats):  # alternated, so that both see the same machine load
        for isolate in runs:
            runs[isolate].append(seconds_per_step(isolate, args.steps))
    plain, isolated = (statistics.median(runs[k]) for k in (False, True))
    print(f"in process: {plain * 1e6:8.1f} us per step")
    print(f"isolated:   {isolated * 1e6:8.1f} us per step")
    print(f"ratio isolated / in process: {isolated / plain:.2f} "
          f"(+{(isolated - plain) * 1e6:.1f} us per step: a round trip between processes)")


if __name__ == "__main__":
    main()
