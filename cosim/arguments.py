"""Argument types of the command line: each refuses a bad value with a message argparse
prints (exit status 2)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

__all__ = ["positive_int", "finite_float", "positive_float", "non_negative_float", "output_file",
           "output_directory"]


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, not {text!r}")
    return value


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, not {text!r}")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, not {text!r}")
    return value


def non_negative_float(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, not {text!r}")
    return value


def _parent_is_a_directory(path: Path) -> None:
    """The nearest existing ancestor of ``path`` must be a directory (else nothing can be
    created under it)."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(f"{path}: {parent} is a file, not a directory")
            return


def output_file(text: str) -> Path:
    """A file to write: not an existing directory, not under a file."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a directory; give a file name")
    _parent_is_a_directory(path)
    return path


def output_directory(text: str) -> Path:
    """A directory to write into (created if missing): not an existing file, not under one."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a file, not a directory")
    _parent_is_a_directory(path)
    return path
