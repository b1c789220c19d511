"""What reading and writing an SSP share: namespaces, the error, the loaded system."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..master import Wiring
from ..port_types import kind_of

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"}
ANNOTATION = "org.rehab-cosim.master"
"""The default experiment's annotation type that carries the master's step and algorithm."""
PORTS_FILE = "resources/rehab-cosim.json"
"""Which scalar connectors form each port of each component (written by save)."""
FMU_TYPE = "application/x-fmu-sharedlibrary"
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SSP_TYPES = {"float": "Real", "int": "Integer", "bool": "Boolean", "string": "String"}


def ssp_type(fmi_type: str) -> str | None:
    """The SSP 1.0 connector type of an FMI variable type or a port kind (None for Binary)."""
    return _SSP_TYPES.get(kind_of(fmi_type))


class SSPError(ValueError):
    """An SSP that cannot be read or written: names the file and the element."""


@dataclass
class Experiment:
    """What the SSP's default experiment says (None where it is silent)."""

    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    algorithm: str = "gauss-seidel"


class SSPSystem(Wiring):
    """A wiring loaded from an SSP, with the experiment it declares."""

    def __init__(self, source: Path, experiment: Experiment):
        super().__init__()
        self.source, self.experiment = source, experiment
        self.unpacked: tempfile.TemporaryDirectory | None = None
        """The archive's files (the plants' FMUs), kept while this system lives."""

    def outputs(self) -> list[str]:
        """Every output port, as ``component.port`` (what ``rehab-cosim simulate`` records)."""
        return [f"{n}.{p}" for n, c in self.components.items() for p in c.outputs]


def qualified(prefix: str, tag: str) -> str:
    """``ssd:System`` as lxml spells it."""
    return f"{{{NS[prefix]}}}{tag}"


def validate_ssd(root, path, schema: str = "SystemStructureDescription.xsd") -> None:
    """Check an SSD (or, with ``schema``, an SSV/SSM) tree against the SSP 1.0 schemas FMPy ships."""
    from fmpy.ssp.ssd import validate_tree
    try:
        validate_tree(root, schema)
    except Exception as exc:
        what = "SystemStructure.ssd" if schema.startswith("SystemStructureDescription") else "the file"
        raise SSPError(f"{path}: {what} is not valid SSP 1.0: {exc}") from None
