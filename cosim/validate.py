"""``rehab-cosim validate FILE``: what is wrong with an FMU or an SSP before anything runs it.

An FMU is checked as an archive (:func:`cosim.plant.archive_problem`: paths, sizes, CRCs), by
FMPy's validator (the model description against the FMI schema and its rules), and as a
plant here (a binary for this platform, a supported FMI version and interface). An SSP is
read as :func:`cosim.ssp.load` reads it (schema, connections, parameter bindings), and each FMU
it holds is checked as above.
"""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path

from .plant import Plant, PlantError, PortMap, archive_problem

__all__ = ["fmu_problems", "ssp_problems", "problems"]


def fmu_problems(path: str | Path) -> list[str]:
    """Every problem found in the FMU ``path``; [] if none."""
    from fmpy.validation import validate_fmu

    path = Path(path)
    problem = archive_problem(path)
    if problem:
        return [problem]
    try:
        found = list(validate_fmu(str(path)))
    except Exception as exc:  # noqa: BLE001 - whatever FMPy fails on is the FMU's problem
        found = [f"the model description cannot be read: {exc}"]
    try:
        Plant(path, PortMap())
    except PlantError as exc:
        found.append(str(exc))
    return found


def ssp_problems(path: str | Path) -> dict[str, list[str]]:
    """The problems of the SSP ``path`` (key "") and of each FMU it holds (key: its name)."""
    from .ssp import SSPError, load

    path = Path(path)
    out: dict[str, list[str]] = {"": []}
    try:
        load(path)
    except (SSPError, PlantError, OSError) as exc:
        out[""].append(str(exc))
    with tempfile.TemporaryDirectory(prefix="rehab-validate-") as tmp:
        for name, fmu in _fmus(path, Path(tmp)):
            out[name] = fmu_problems(fmu)
    return out


def _fmus(path: Path, tmp: Path):
    if path.is_dir():
        yield from ((p.relative_to(path).as_posix(), p) for p in sorted(path.rglob("*.fmu")))
        return
    try:
        with zipfile.ZipFile(path) as z:
            for name in sorted(n for n in z.namelist() if n.endswith(".fmu")):
                target = tmp / Path(name).name
                target.write_bytes(z.read(name))
                yield name, target
    except (zipfile.BadZipFile, OSError):
        return  # load() has said what is wrong with the archive


def problems(path: str | Path) -> dict[str, list[str]]:
    """The problems of an FMU ({path: [...]}) or of an SSP and its FMUs."""
    path = Path(path)
    if path.suffix.lower() == ".fmu":
        return {str(path): fmu_problems(path)}
    found = ssp_problems(path)
    return {f"{path}" + (f": {name}" if name else ""): p for name, p in found.items()}
