"""Cost per simulated step of study A, next to the master's bare overhead, in one run.

    python benchmarks/study_step_cost.py

A: study A's closed loop (arm and patient FMUs, reference tables, velocity estimator, NILC,
   safety supervisor) at 1 ms, one trial of one instance on its Master: in the native loop
   (cosim.native_loop, the blocks' compiled kernels) and in the Python loop (native=False).
L: the same loop, NILC and PID-type ILC alternating, 2, 4 and 8 instances in lockstep
   (cosim.lockstep, Python blocks batched over instances): the cost per instance and step.
B: the master's bare loop from benchmarks/master_overhead.py: Exoskeleton5DOF.fmu under a
   PD block at 1 ms, native and in Python.
P: study A's two plants alone (arm at tolerance 1e-8 and patient, as in the study) under the
   torques study A applied, played back from a table, native: what the FMUs' own work
   costs, so that study A's cost minus it is what its blocks and the loop around them cost.
All are trials of masters opened once (the FMUs reset, not extracted again). Each figure
is the best of five trials of 5 s (after one to warm up), the five taken in rounds that
visit every configuration in turn: a slow spell of the machine then slows all of them, not
one.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from master_overhead import bare_master  # noqa: E402

from cosim.export import build  # noqa: E402
from cosim.fmu_tools import joint_limits, start_values  # noqa: E402
from cosim.lockstep import Lockstep  # noqa: E402
from cosim.blocks import Table  # noqa: E402
from cosim.master import Master, Wiring  # noqa: E402
from studies import exo_nilc  # noqa: E402

DURATION = 5.0
INSTANCES = (1, 2, 4, 8)
ROUNDS = 5


def study_masters(config, count: int, native: bool = True) -> list[Master]:
    masters = []
    for i in range(count):
        arm, patient, paths = exo_nilc._plants(config)
        q_min, q_max = joint_limits(start_values(paths["Exoskeleton5DOF"]), exo_nilc.N)
        law = exo_nilc.learning_law(config, ("nilc", "ilc")[i % 2])
        wiring = exo_nilc._wiring(config, law, arm, patient, q_min, q_max).wiring
        masters.append(Master(wiring, config.step, record=["arm.q", "safety.u"], progress=False,
                              keep_trials=False, native=native))
    return masters


def plants_alone(config, torques) -> Master:
    """Study A's arm and patient under ``torques`` (samples x joints) from a table."""
    arm, patient, _ = exo_nilc._plants(config)
    w = Wiring()
    w.add("arm", arm)
    w.add("patient", patient)
    w.add("torque", Table(config.step * np.arange(len(torques)), torques, config.step))
    for src, dst in (("torque.y", "arm.u"), ("arm.q", "patient.q"), ("arm.qd", "patient.qd"),
                     ("patient.tau", "arm.tau_ext")):
        w.connect(src, dst)
    return Master(w, config.step, record=["arm.q"], progress=False, keep_trials=False)


def main() -> None:
    config = exo_nilc.StudyConfig(duration=DURATION)
    steps = round(DURATION / config.step)
    groups = {"native": study_masters(config, 1), "python": study_masters(config, 1, native=False)}
    groups.update({n: study_masters(config, n, native=False) for n in INSTANCES[1:]})
    runs = {name: group[0].run_trial if len(group) == 1 else Lockstep(group).run_trial
            for name, group in groups.items()}
    path = build("Exoskeleton5DOF", 2).path
    bare = {"bare native": bare_master(path, DURATION), "bare python": bare_master(path, DURATION, native=False)}
    runs.update({name: m.run_trial for name, m in bare.items()})
    bare["plants"] = plants_alone(config, groups["native"][0].run_trial(DURATION)["safety.u"])
    runs["plants"] = bare["plants"].run_trial
    for run in runs.values():
        run(DURATION)  # warm up (opens the FMUs, loads the kernels)
    best = {name: float("inf") for name in runs}
    for _ in range(ROUNDS):
        for name, run in runs.items():
            start = time.perf_counter()
            run(DURATION)
            best[name] = min(best[name], time.perf_counter() - start)
    for master in [*bare.values(), *(m for group in groups.values() for m in group)]:
        master.close()
    cost = {name: best[name] / steps / len(groups.get(name, [0])) * 1e6 for name in runs}
    native, python = cost["native"], cost["python"]
    print(f"master bare: PD block + arm FMU, 1 ms, native loop  {cost['bare native']:7.1f} us per step")
    print(f"master bare: the same in the Python loop           {cost['bare python']:7.1f} us per step")
    print(f"study A, one instance, native loop                  {native:7.1f} us per step"
          f"   ratio to bare native {native / cost['bare native']:5.2f}   to bare Python "
          f"{native / cost['bare python']:5.2f}")
    print(f"study A, one instance, Python loop                  {python:7.1f} us per step"
          f"   ratio to bare Python {python / cost['bare python']:5.2f}   native / Python {native / python:5.2f}")
    plants = cost["plants"]
    print(f"study A's plants alone, native (its torques played back) {plants:6.1f} us per step"
          f"   study A native minus it: {native - plants:5.1f} us = {(native - plants) / cost['bare native']:5.2f} "
          "of bare native")
    for n in INSTANCES[1:]:
        print(f"study A, {n} instances in lockstep (Python), per instance {cost[n]:6.1f} us per step"
              f"   to one instance in Python {cost[n] / python:5.2f}   to one native {cost[n] / native:5.2f}")


if __name__ == "__main__":
    main()
