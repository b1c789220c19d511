"""Running a loaded SSP system once through the master (``rehab-cosim simulate SYSTEM.ssp``)."""

from __future__ import annotations

from pathlib import Path

from ..errors import UsageError
from ..fmu_tools import SimulationResult, run_interval
from .read import load

__all__ = ["simulate"]


def simulate(path: str | Path, start_time: float | None = None, stop_time: float | None = None,
             step: float | None = None, algorithm: str | None = None) -> SimulationResult:
    """Every component output of the SSP at ``path``; what is not given comes from its default
    experiment, else start 0, stop start + 1, step a 500th of the run, Gauss–Seidel."""
    system = load(path)
    e = system.experiment
    start = start_time if start_time is not None else e.start_time
    stop = stop_time if stop_time is not None else (e.stop_time if e.stop_time is not None else start + 1)
    if not stop > start:
        raise UsageError(f"the stop time {stop} must be after the start time {start}")
    step = step or e.step or (stop - start) / 500
    outputs = system.outputs()
    result = run_interval(system, start, stop, step, outputs, algorithm or e.algorithm)
    types = [system.components[n].output_types[p] for n, _, p in (o.partition(".") for o in outputs)]
    return SimulationResult(outputs, types, result.time, [result[o] for o in outputs],
                            result.metadata.get("terminated"))
