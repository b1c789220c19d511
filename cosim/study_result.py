"""A study's result on disk, versioned: the one format its writer and every reader share.

A result is a directory with ``summary.json`` (JSON) and the array files it names (npz,
:func:`cosim.atomic.write_npz`), each written atomically. The summary carries
``"schema": {"name": ..., "version": ...}``: a reader of another schema or version gets a
:class:`SchemaError` that says what it found and what to do, not a KeyError deep in a report.
A study defines its typed result on top (e.g. :class:`studies.exo_nilc_result.StudyAResult`).
"""

from __future__ import annotations

import json
from pathlib import Path

from .atomic import ResultFileError

__all__ = ["SchemaError", "stamped", "read_summary"]


class SchemaError(ResultFileError):
    """A result directory holds another kind or version of result than the reader reads."""


def stamped(summary: dict, name: str, version: int) -> dict:
    """``summary`` with its schema entry first."""
    return {"schema": {"name": name, "version": version}, **{k: v for k, v in summary.items() if k != "schema"}}


def read_summary(directory: str | Path, name: str, version: int) -> dict:
    """``directory/summary.json``, checked to be a ``name`` result of ``version``."""
    path = Path(directory) / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        raise SchemaError(f"{path}: no result here (no summary.json)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise SchemaError(f"{path}: not a readable result: {exc}") from None
    schema = summary.get("schema") if isinstance(summary, dict) else None
    if not isinstance(schema, dict):
        raise SchemaError(f"{path}: a result without a schema version (written by an older "
                          f"rehab-cosim, or not a {name} result): run the study again")
    if schema.get("name") != name:
        raise SchemaError(f"{path}: a {schema.get('name')} result, not a {name} result")
    if schema.get("version") != version:
        raise SchemaError(f"{path}: a {name} result of version {schema.get('version')}; this "
                          f"rehab-cosim reads version {version}: run the study again")
    return summary
