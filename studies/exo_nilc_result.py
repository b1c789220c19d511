"""Study A's result on disk, typed: what ``rehab-cosim study exo-nilc`` writes and the
convergence report (or a user's script) reads.

A run directory holds ``summary.json`` (schema ``rehab-cosim/study-a``, version
:data:`VERSION`; one start's summary, or ``{"starts": {start: summary}}``) and per start
``traces_<start>.npz``: ``time``, ``q_d`` and each law's error trace at the selected
iterations, under names only this module spells (:func:`error_name`).

>>> result = StudyAResult.load("out/exo-nilc")              # doctest: +SKIP
>>> result.starts["aligned"].laws["nilc"].errors[1].shape    # doctest: +SKIP
(20001, 5)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.atomic import write_npz
from cosim.study_result import SchemaError, read_summary, stamped

__all__ = ["SCHEMA", "VERSION", "LawRun", "StartRun", "StudyAResult", "error_name", "write_traces"]

SCHEMA, VERSION = "rehab-cosim/study-a", 1


def error_name(kind: str, iteration: int) -> str:
    """The array name of law ``kind``'s error trace at ``iteration`` in a traces file."""
    return f"{kind}/error/{iteration}"


def traces_file(start: str) -> str:
    return f"traces_{start}.npz"


def write_traces(directory: Path, start: str, runs: dict) -> str:
    """The error traces of ``runs`` ({kind: run}) of one start; returns the file's name."""
    arrays = {}
    for kind, run in runs.items():
        if run["rms_error"]:
            arrays["time"], arrays["q_d"] = run["time"], run["q_d"]
        for iteration, trace in run["traces"].items():
            arrays[error_name(kind, iteration)] = trace["error"]
    write_npz(directory / traces_file(start), arrays)
    return traces_file(start)


def summary_with_schema(summary: dict) -> dict:
    return stamped(summary, SCHEMA, VERSION)


@dataclass
class LawRun:
    """One law at one start: error measures per iteration (rows) and joint (columns) and the
    error traces of the selected iterations (samples x joints)."""

    rms_error: np.ndarray
    max_error: np.ndarray
    errors: dict[int, np.ndarray]


@dataclass
class StartRun:
    """One start of the study: its configuration, laws, time and desired trajectory."""

    start: str
    config: dict
    laws: dict[str, LawRun]
    time: np.ndarray
    q_d: np.ndarray
    summary: dict


@dataclass
class StudyAResult:
    starts: dict[str, StartRun]
    summary: dict

    @classmethod
    def load(cls, directory: str | Path) -> "StudyAResult":
        """Read a run directory (SchemaError if it holds no study A result of this version)."""
        directory = Path(directory)
        summary = read_summary(directory, SCHEMA, VERSION)
        per_start = summary.get("starts") or {summary.get("start"): summary}
        return cls({start: _start(directory, start, s) for start, s in per_start.items()}, summary)


def _start(directory: Path, start: str, summary: dict) -> StartRun:
    path = directory / summary.get("traces", traces_file(start))
    try:
        with np.load(path) as traces:
            arrays = dict(traces)
    except OSError as exc:
        raise SchemaError(f"{path}: the traces of start {start!r} are missing or unreadable: {exc}") from None
    laws = {}
    for kind, c in summary["controllers"].items():
        errors = {int(name.rsplit("/", 1)[1]): values for name, values in arrays.items()
                  if name.startswith(error_name(kind, ""))}
        laws[kind] = LawRun(np.array(c["rms_error"]), np.array(c["max_error"]), errors)
    return StartRun(start, summary["config"], laws, arrays.get("time"), arrays.get("q_d"), summary)
