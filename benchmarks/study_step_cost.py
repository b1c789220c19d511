"""Cost per simulated step of study A, next to the master's bare overhead, in one run.

    python benchmarks/study_step_cost.py

A: study A's closed loop (arm and patient FMUs, reference tables, velocity estimator, NILC,
   safety supervisor) at 1 ms, one trial of one instance on its Master.
L: the same loop, NILC and PID-type ILC alternating, 2, 4 and 8 instances in lockstep
   (cosim.lockstep): the cost per instance and step.
B: the master's bare loop from benchmarks/master_overhead.py: Exoskeleton5DOF.fmu under a
   PD block at 1 ms.
All are trials of masters opened once (the FMUs reset, not extracted again). Each figure
is the best of five trials of 5 s (after one to warm up), the five taken in rounds that
visit every configuration in turn: a slow spell of the machine then slows all of them, not
one.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from master_overhead import bare_master  # noqa: E402

from cosim.export import build  # noqa: E402
from cosim.fmu_tools import joint_limits, start_values  # noqa: E402
from cosim.lockstep import Lockstep  # noqa: E402
from cosim.master import Master  # noqa: E402
from studies import exo_nilc  # noqa: E402

DURATION = 5.0
INSTANCES = (1, 2, 4, 8)
ROUNDS = 5


def study_masters(config, count: int) -> list[Master]:
    masters = []
    for i in range(count):
        arm, patient, paths = exo_nilc._plants(config)
        q_min, q_max = joint_limits(start_values(paths["Exoskeleton5DOF"]), exo_nilc.N)
        law = exo_nilc.learning_law(config, ("nilc", "ilc")[i % 2])
        wiring = exo_nilc._wiring(config, law, arm, patient, q_min, q_max).wiring
        masters.append(Master(wiring, config.step, record=["arm.q", "safety.u"], progress=False,
                              keep_trials=False))
    return masters


def main() -> None:
    config = exo_nilc.StudyConfig(duration=DURATION)
    steps = round(DURATION / config.step)
    masters = {n: study_masters(config, n) for n in INSTANCES}
    runs = {n: masters[n][0].run_trial if n == 1 else Lockstep(masters[n]).run_trial for n in INSTANCES}
    bare_loop = bare_master(build("Exoskeleton5DOF", 2).path, DURATION)
    runs["bare"] = bare_loop.run_trial
    for run in runs.values():
        run(DURATION)  # warm up (opens the FMUs)
    best = {n: float("inf") for n in runs}
    for _ in range(ROUNDS):
        for n, run in runs.items():
            start = time.perf_counter()
            run(DURATION)
            best[n] = min(best[n], time.perf_counter() - start)
    for master in [bare_loop, *(m for group in masters.values() for m in group)]:
        master.close()
    cost = {n: best[n] / steps / n * 1e6 for n in INSTANCES}
    bare = best["bare"] / steps * 1e6
    print(f"master bare: PD block + arm FMU, 1 ms               {bare:7.1f} us per step")
    print(f"study A, one instance on its Master                 {cost[1]:7.1f} us per step"
          f"   ratio to bare {cost[1] / bare:5.2f}")
    for n in INSTANCES[1:]:
        print(f"study A, {n} instances in lockstep, per instance      {cost[n]:7.1f} us per step"
              f"   ratio to bare {cost[n] / bare:5.2f}   to one instance {cost[n] / cost[1]:5.2f}")


if __name__ == "__main__":
    main()
