"""This checkout against an earlier revision, side by side in one run: the time to build the
study FMUs, and short runs of study A and study B, whose summary.json numbers are compared.

    python benchmarks/compare_revision.py --base 67a8f18

The earlier revision is checked out into a temporary git worktree and run with the same
Python (its `cosim` put first on the path). Each side builds the default models (FMI 2,
forced), then runs `study exo-nilc --iterations 3 --duration 5` and `study wam-section
--cycles 3`. Printed: each side's build time and their ratio, and the largest relative
change of any number in the two summaries (wall times left out).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUILD = """
import time
from cosim.export import DEFAULT_MODELS, build
start = time.perf_counter()
for model in DEFAULT_MODELS:
    build(model, 2, "fmus", force=True)
print(time.perf_counter() - start)
"""
STUDIES = [["exo-nilc", "--iterations", "3", "--duration", "5"], ["wam-section", "--cycles", "3"]]


def run_side(source: Path, work: Path) -> tuple[float, list[dict]]:
    """Build time and the studies' summaries with the `cosim` of ``source``, run in ``work``."""
    work.mkdir(parents=True)
    env = {**os.environ, "PYTHONPATH": str(source)}
    seconds = float(subprocess.run([sys.executable, "-c", BUILD], cwd=work, env=env, check=True,
                                   capture_output=True, text=True).stdout.split()[-1])
    summaries = []
    for k, study in enumerate(STUDIES):
        out = work / f"study{k}"
        subprocess.run([sys.executable, "-m", "cosim", "study", *study, "--out", str(out)], cwd=work,
                       env=env, check=True, capture_output=True)
        summaries.append(json.loads((out / "summary.json").read_text()))
    return seconds, summaries


def numbers(value, path=""):
    """(path, number) of every number in a JSON value, wall times left out."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from numbers(item, f"{path}/{key}")
    elif isinstance(value, list):
        for k, item in enumerate(value):
            yield from numbers(item, f"{path}[{k}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool) and "wall_time" not in path:
        yield path, float(value)


def largest_change(before: dict, after: dict) -> tuple[float, str]:
    old, new = dict(numbers(before)), dict(numbers(after))
    worst = (0.0, "")
    for path, value in old.items():
        if path not in new:
            return float("inf"), f"{path} (missing)"
        change = 0.0 if value == new[path] else abs(new[path] - value) / max(abs(value), 1e-300)
        worst = max(worst, (change, path))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the earlier revision (a commit or tag)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rehab-cosim-compare-") as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(base),
                        args.base], check=True)
        try:
            start = time.perf_counter()
            base_build, base_summaries = run_side(base, Path(tmp) / "run-base")
            head_build, head_summaries = run_side(ROOT, Path(tmp) / "run-head")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                           check=True)
    print(f"build of the default FMUs: {args.base} {base_build:.1f} s, this checkout "
          f"{head_build:.1f} s, ratio {head_build / base_build:.2f}")
    for study, before, after in zip(STUDIES, base_summaries, head_summaries):
        change, path = largest_change(before, after)
        print(f"study {study[0]}: largest relative change of a summary number {change:.3g}"
              + (f" ({path})" if change else ""))
    print(f"({time.perf_counter() - start:.0f} s in all)")


if __name__ == "__main__":
    main()
