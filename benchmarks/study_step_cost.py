"""Cost per simulated step of study A, next to the master's bare overhead, in one run.

    python benchmarks/study_step_cost.py

A: one trial of study A (arm and patient FMUs, reference tables, velocity estimator, NILC,
   safety supervisor) at 1 ms.
B: the master's bare loop from benchmarks/master_overhead.py: Exoskeleton5DOF.fmu under a
   PD block at 1 ms.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from master_overhead import master_run  # noqa: E402

from cosim.export import build  # noqa: E402
from studies.exo_nilc import StudyConfig, run_controller  # noqa: E402

DURATION = 10.0


def main() -> None:
    config = StudyConfig(iterations=1, duration=DURATION)
    steps = round(DURATION / config.step)
    study = []
    for _ in range(3):
        start = time.perf_counter()
        run_controller(config, "nilc")
        study.append((time.perf_counter() - start) / steps * 1e6)
    bare = min(master_run(build("Exoskeleton5DOF", 2).path, DURATION) for _ in range(3)) / steps * 1e6
    print(f"study A, one NILC trial (7 components), 1 ms   {min(study):8.1f} us per step")
    print(f"master bare: PD block + arm FMU, 1 ms          {bare:8.1f} us per step")
    print(f"ratio study / bare master                      {min(study) / bare:8.2f}")


if __name__ == "__main__":
    main()
