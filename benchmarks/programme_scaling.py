"""Study B's programme on Dask: wall time of one patient against four, side by side.

Each programme is shortened the same way (one week, the first ``SECTIONS`` sections, two
maximal tests before the first section) so the run takes minutes; the work per patient is
the protocol's, only fewer sections. Four independent patients on a two-worker local
cluster should take well under four times one patient's wall time.

    .venv/bin/python benchmarks/programme_scaling.py
"""

import tempfile
import time

from studies.wam_programme import main

SECTIONS = 4
OPTIONS = dict(max_sections=SECTIONS, max_tests=2)


def wall(patients, out):
    start = time.perf_counter()
    main(patients, 1, out, workers=2, controllers=("hierarchical",), **OPTIONS)
    return time.perf_counter() - start


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as one, tempfile.TemporaryDirectory() as four:
        t1 = wall(["R1"], one)
        t4 = wall(["R1", "R2", "R3", "R4"], four)
    print(f"one patient:   {t1:7.1f} s wall ({SECTIONS} sections + assessments, 2 workers)")
    print(f"four patients: {t4:7.1f} s wall")
    print(f"ratio four / one: {t4 / t1:.2f} (4.0 would be no parallelism; patients differ in speed)")
