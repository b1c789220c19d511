"""rehab-cosim: Modelica/FMU co-simulation toolchain for rehabilitation-robot control research.

Compiled numba code (the blocks' kernels and per-sample arithmetic, the lifted analysis) is
kept in the per-user cache (``NUMBA_CACHE_DIR``, unless set), never beside the installed
sources: set here, before anything imports numba."""

import os as _os

from .paths import cache_dir as _cache_dir

__version__ = "0.1.0"

_os.environ.setdefault("NUMBA_CACHE_DIR", str(_cache_dir() / "numba"))
