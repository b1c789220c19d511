"""Where rehab-cosim finds what it ships and where it keeps what it builds.

Shipped files (the RehabLib Modelica package, the generic FMU C sources and FMI headers,
the studies' data) are package data, found through :mod:`importlib.resources`, so they
are there in a wheel install as in a checkout. Nothing is written next to them: built
FMUs go to ``--out`` when given, else to the per-user cache (:func:`cache_dir`).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import platformdirs

__all__ = ["package_path", "library_path", "c_sources_path", "cache_dir"]


def package_path(package: str, *parts: str) -> Path:
    """A file or directory shipped inside ``package``, as a real filesystem path.

    pymoca and gcc read real files, so a zipped install (where the resource has no
    filesystem path) is an error rather than a silent copy.
    """
    resource = files(package).joinpath(*parts)
    path = Path(str(resource))
    if not path.exists():
        raise FileNotFoundError(f"{'/'.join(parts)} is missing from the installed package "
                                f"{package!r} ({path}); reinstall rehab-cosim")
    return path


def library_path() -> Path:
    """The RehabLib Modelica package shipped with rehab-cosim."""
    return package_path("cosim", "models", "RehabLib")


def c_sources_path() -> Path:
    """The generic FMU C sources and FMI headers (``fmi_c``)."""
    return package_path("cosim", "fmi_c")


def cache_dir() -> Path:
    """The per-user cache (``$XDG_CACHE_HOME/rehab-cosim`` on Linux, else the platform's)."""
    return Path(platformdirs.user_cache_dir("rehab-cosim", appauthor=False))
