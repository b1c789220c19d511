"""Conformance of `rehab-cosim simulate` on the Modelica Association Reference-FMUs, per model,
FMI version and interface; the table in docs/fmu.md is written from :func:`table`.

Oracles: through Co-Simulation, the reference CSV shipped with the model (the FMUs' own
fixed-step results: floats to 1e-6, everything else exactly); through Model Exchange,
fmpy.simulate_fmu(fmi_type="ModelExchange") with the same CVODE tolerance (the FMU's default
experiment's, else 1e-5, on both sides) and output grid (floats to 1e-6 of each signal's
range). Feedthrough has no applicable CSV: it passes its inputs through, so its outputs must equal the input CSV (held between rows, exactly),
and fmpy's run with the same input; fmpy reads input CSVs as float64, which cannot hold
Int64/UInt64 extremes, so those two columns are checked against the CSV only; and fmpy's
CS loop records a CS FMU's outputs at t before it sets the inputs of t, so a feedthrough
output lags one step behind the input there (at t = 1 s: -128 where the input is already
127): through CS, the rows at an input change are compared with the input CSV only.
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import fmpy
import numpy as np
from fmpy.util import read_csv as fmpy_read_csv

from cosim.fmu_tools import SimulationSettings, parse_column, simulate
from cosim.master import CosimulationError
from cosim.plant import PlantError
from cosim.port_types import kind_of

REFERENCE = Path(__file__).parent / "data" / "reference-fmus"
MODELS = {2: ["BouncingBall", "Dahlquist", "VanDerPol", "Resource", "Stair", "Feedthrough"],
          3: ["BouncingBall", "Dahlquist", "VanDerPol", "Resource", "Stair", "Feedthrough",
              "StateSpace", "Roberts", "Clocks"]}
ALL_MODELS = MODELS[3]
NOT_RUN = {("Roberts", "cs"): "not run: its CS steps forward Euler at a fixed 1 ms to 1e8 s"}


def fmu(version: int, model: str) -> Path:
    return REFERENCE / f"fmi{version}" / f"{model}.fmu"


def input_csv(version: int, model: str) -> Path | None:
    path = REFERENCE / f"fmi{version}" / f"{model}_in.csv"
    return path if path.exists() else None


def check(version: int, model: str, interface: str) -> str:
    """'pass', 'refused: …', 'not run: …' or 'FAIL: …' (the first disagreement)."""
    if model not in MODELS[version]:
        return "—"
    if (model, interface) in NOT_RUN:
        return NOT_RUN[model, interface]
    settings = SimulationSettings(interface=interface, input_csv=input_csv(version, model))
    try:
        ours = simulate(fmu(version, model), settings)
    except (PlantError, CosimulationError) as exc:
        if "Scheduled Execution but no" in str(exc):
            return "refused: Scheduled Execution only"
        return f"FAIL: {exc}"
    try:
        if model == "Feedthrough":
            _compare_with_inputs(ours, version)
            _compare_with_fmpy(ours, version, model, "ModelExchange" if interface == "me" else "CoSimulation")
        elif interface == "cs":
            _compare_with_csv(ours, REFERENCE / f"fmi{version}" / f"{model}_out.csv")
        else:
            _compare_with_fmpy(ours, version, model, "ModelExchange")
    except AssertionError as exc:
        return f"FAIL: {exc}"
    return "pass"


def _compare_with_csv(ours, path: Path) -> None:
    with path.open(newline="") as f:
        rows = [r for r in csv.reader(f) if r]
    header, rows = [h.strip() for h in rows[0]], rows[1:]
    times = np.array([float(r[0]) for r in rows])
    at = [int(np.argmin(np.abs(ours.time - t))) for t in times]  # Resource: t = 0 and 1 only
    assert np.allclose(ours.time[at], times, atol=1e-9), f"{path.name}: time grid differs"
    assert abs(ours.time[-1] - times[-1]) < 1e-9, f"ends at {ours.time[-1]:g}, reference at {times[-1]:g}"
    for k, name in enumerate(header[1:], start=1):
        fmi_type = ours.types[ours.names.index(name)]
        expected = parse_column(path, name, [r[k] for r in rows], fmi_type)
        _same(name, fmi_type, ours.column(name)[at], expected, atol=1e-6)


def _compare_with_inputs(ours, version: int) -> None:
    """Feedthrough copies each typed input to its output: they must equal the input CSV."""
    path = input_csv(version, "Feedthrough")
    if path is None:
        return
    with path.open(newline="") as f:
        rows = [r for r in csv.reader(f) if r]
    times = np.array([float(r[0]) for r in rows[1:]])
    held = np.searchsorted(times, ours.time + 1e-12, side="right") - 1
    for k, name in enumerate(rows[0][1:], start=1):
        output = name.replace("_input", "_output")
        fmi_type = ours.types[ours.names.index(output)]
        expected = parse_column(path, name, [r[k] for r in rows[1:]], fmi_type)[held]
        _same(output, fmi_type, ours.column(output), expected, atol=0.0)


def _compare_with_fmpy(ours, version: int, model: str, fmi_type: str) -> None:
    step = float(ours.time[1] - ours.time[0])
    path = input_csv(version, model)
    with warnings.catch_warnings():  # fmpy casting the 64-bit extremes of an input CSV
        warnings.simplefilter("ignore", RuntimeWarning)
        theirs = fmpy.simulate_fmu(str(fmu(version, model)), fmi_type=fmi_type, output_interval=step,
                                   output=ours.names, record_events=False,
                                   input=fmpy_read_csv(str(path)) if path else None)
    n = min(len(theirs), len(ours.time))  # fmpy leaves out Stair's row at its termination
    assert np.allclose(ours.time[:n], theirs["time"][:n], atol=1e-9), "time grid differs from fmpy's"
    rows = np.arange(n)
    if path and fmi_type == "CoSimulation":  # fmpy's CS outputs lag at an input change
        changes = np.array([float(r.split(",")[0]) for r in path.read_text().splitlines()[2:]])
        rows = rows[~np.isin(np.round(ours.time[:n], 9), np.round(changes, 9))]
    for name, fmi_type_ in zip(ours.names, ours.types):
        if name not in theirs.dtype.names or (path and fmi_type_ in ("Int64", "UInt64")):
            continue  # fmpy records no String/Binary; see the module docstring for the 64-bit ones
        expected = np.asarray(theirs[name][:n]).reshape(n, -1)[rows]
        _same(name, fmi_type_, ours.column(name)[rows], expected, rtol_range=1e-6)


def _same(name, fmi_type, got, expected, atol=0.0, rtol_range=None) -> None:
    got, expected = np.asarray(got).reshape(len(got), -1), np.asarray(expected).reshape(len(expected), -1)
    if kind_of(fmi_type) != "float":
        bad = [k for k in range(len(got)) if list(got[k]) != list(expected[k])]
        assert not bad, f"{name} row {bad[0]}: {list(got[bad[0]])} != {list(expected[bad[0]])}"
        return
    expected = expected.astype(float)
    if rtol_range is not None:
        scale = float(np.ptp(expected)) or max(float(np.max(np.abs(expected), initial=0.0)), 1.0)
        atol = rtol_range * scale  # a constant signal: relative to its size (at least 1)
    error = np.abs(got.astype(float) - expected)
    assert error.max(initial=0.0) <= atol, f"{name}: error {error.max():.3g} > {atol:.3g}"


def table() -> str:
    """The conformance table (markdown), every cell measured now."""
    lines = ["| model | FMI 2 CS | FMI 2 ME | FMI 3 CS | FMI 3 ME |", "|---|---|---|---|---|"]
    for model in ALL_MODELS:
        cells = [check(v, model, i) for v in (2, 3) for i in ("cs", "me")]
        lines.append(f"| {model} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
