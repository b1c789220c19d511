"""Controller blocks for the studies: saturation function, (N)ILC, velocity estimation,
safety supervision (study A); online bio-impedance estimation (study B). Each is a
:class:`cosim.blocks.Block`, testable without any FMU.

Their per-sample arithmetic is compiled by numba (cached per user: see :mod:`cosim`)."""

from .ilc import ILC, NILC, PIDILC
from .rls import ImpedanceRLS
from .safety import SafetySupervisor
from .saturation import Saturation
from .velocity import VelocityEstimator

__all__ = ["ILC", "ImpedanceRLS", "NILC", "PIDILC", "SafetySupervisor", "Saturation", "VelocityEstimator"]
