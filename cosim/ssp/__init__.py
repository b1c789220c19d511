"""SSP 1.0 (System Structure and Parameterization): a wiring to and from a ``.ssp`` archive.

:func:`save` (:mod:`cosim.ssp.write`) writes a :class:`~cosim.master.Wiring` as an SSP that
another master can run without rehab-cosim: the plants' FMUs, each Python block as an FMI
2.0 Co-Simulation FMU carrying its code and state (:mod:`cosim.block_fmu`), the connections
and parameter values, the step and algorithm. :func:`load` (:mod:`cosim.ssp.read`) reads any
SSP 1.0 archive or unpacked folder into an :class:`SSPSystem` the master runs;
:func:`simulate` (:mod:`cosim.ssp.simulate`) runs one once. docs/ssp.md.
"""

from .common import Experiment, SSPError, SSPSystem
from .read import load
from .simulate import simulate
from .write import save

__all__ = ["Experiment", "SSPError", "SSPSystem", "load", "save", "simulate"]
