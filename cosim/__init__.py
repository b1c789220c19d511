"""rehab-cosim: Modelica/FMU co-simulation toolchain for rehabilitation-robot control research."""

__version__ = "0.1.0"
