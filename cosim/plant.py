"""Plant adapter: an FMU plus a port map, so the master never hard-codes FMU variable names.

A :class:`PortMap` names which FMU variables form each port (``u`` = ``u[1]..u[5]``) and
optional parameter and start-value overrides. It is written in Python or as a TOML file
next to the FMU (``MyArm.fmu`` + ``MyArm.toml``); without either, :meth:`PortMap.default`
makes a port of each input and output variable (and of each FMI 2 array ``x[1]..x[n]``)::

    [inputs]
    u = "u[1:5]"                 # shorthand for u[1], ..., u[5]
    [outputs]
    q = "q[1:5]"
    qd = ["qd[1]", "qd[2]", "qd[3]", "qd[4]", "qd[5]"]
    [parameters]
    "b_joint[1]" = 0.5
    [start]
    "q[1]" = 0.3

and, optionally at the top, ``feedthrough = false`` to declare that the mapped outputs do
not depend on the inputs at the same instant when the FMU's ModelStructure does not say.

FMI 2.0 and 3.0 FMUs work, Co-Simulation and Model Exchange (``interface="auto"``: CS if
offered, else ME; an ME plant is integrated by :mod:`cosim.model_exchange` with CVODE). The
archive is extracted once per plant, and a trial reset restores the FMU state saved after
initialisation (or calls reset and initialises again when the FMU cannot save its state).
"""

from __future__ import annotations

import ctypes
import math
import os
import re
import shutil
import tempfile
import tomllib
import zipfile
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from .errors import close_matches
from .atomic import pid_running
from .fmi_log import formatting_logger
from .fmi_log import release as release_logger
from .model_exchange import MEIntegrator, METerminated
from .port_types import VALUE_TYPES, empty, to_fmi

__all__ = ["PlantError", "PlantTerminated", "PortMap", "Plant", "chosen_interface", "expand_names", "ARRAY_ELEMENT"]

_RANGE = re.compile(r"^(?P<base>.+)\[(?P<lo>\d+):(?P<hi>\d+)\]$")
_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
MAX_EXTRACT_BYTES = 2 ** 30
_sum = np.add.reduce  # (ndarray.sum goes through a Python wrapper: this is the hot path)
"""Default cap on the unpacked size of an FMU archive (1 GiB; ``Plant(max_extract_bytes=)``)."""


def _unconverted(address: int):
    """The FMU library's function at ``address`` called with ctypes objects as they are (no
    per-call argument conversion), returning the int status."""
    return ctypes.CFUNCTYPE(ctypes.c_int)(address)


class PlantError(RuntimeError):
    """A plant FMU could not be set up or failed during a step; names plant, variable and time."""

    def __init__(self, message: str, plant: str = "", variable: str = "", time: float | None = None,
                 status: str = ""):
        super().__init__(message)
        self.plant, self.variable, self.time, self.status = plant, variable, time, status

    def __reduce__(self):  # (to cross from a worker process)
        return type(self), (str(self), self.plant, self.variable, self.time, self.status)


EXTRACT_PREFIX = "rehab-cosim-fmu-"
"""Unpacked FMUs go to TMPDIR/rehab-cosim-fmu-PID-XXXX, removed when the plant closes; those
of a process that died without closing (killed, crashed) are removed by the next one."""


def _remove_orphaned_extractions() -> None:
    for folder in Path(tempfile.gettempdir()).glob(f"{EXTRACT_PREFIX}*-*"):
        pid = folder.name[len(EXTRACT_PREFIX):].split("-")[0]
        if pid.isdigit() and not pid_running(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)


def archive_problem(path: str | Path) -> str | None:
    """What makes the archive at ``path`` unsafe or unusable, or None: not a zip archive, an
    entry that would unpack outside its folder (an absolute path, ``..``, a drive or a
    backslash), an entry whose data fails its CRC check (a damaged download)."""
    try:
        with zipfile.ZipFile(path) as archive:
            for name in archive.namelist():
                parts = name.replace("\\", "/").split("/")
                if name.startswith(("/", "\\")) or ".." in parts or "\\" in name or ":" in parts[0]:
                    return f"its entry {name!r} would be unpacked outside the FMU's folder"
            damaged = archive.testzip()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, NotImplementedError) as exc:
        return f"not a readable zip archive ({exc})"
    if damaged is not None:
        return f"the archive is damaged: its entry {damaged!r} fails its CRC check"
    return None


class PlantTerminated(PlantError):
    """The FMU asked to end the simulation (FMI 3 ``terminateSimulation``, FMI 2 Discard with
    ``fmi2Terminated``); ``time`` is its last successful time."""


INTERFACES = ("auto", "cs", "me")
_INTERFACE_NAMES = (("Co-Simulation", "coSimulation"), ("Model Exchange", "modelExchange"),
                    ("Scheduled Execution", "scheduledExecution"))
_REAL_TYPES = ("Real", "Float64")


@dataclass
class _Port:
    """One port: FMU variables of one FMI type; an FMI 3 array variable gives ``count`` values."""

    fmi_type: str
    names: list[str]
    refs: list[int]
    counts: list[int]

    @property
    def size(self) -> int:
        return sum(self.counts)

    def element_names(self) -> list[str]:
        return [n if c == 1 else f"{n}[{i + 1}]" for n, c in zip(self.names, self.counts)
                for i in range(c)]


def expand_names(spec: str | list[str]) -> list[str]:
    """``"q[1:5]"`` -> ``["q[1]", ..., "q[5]"]``; a list is returned as it is."""
    if isinstance(spec, (list, tuple)):
        return [str(s) for s in spec]
    match = _RANGE.match(spec)
    if not match:
        return [spec]
    lo, hi = int(match["lo"]), int(match["hi"])
    return [f"{match['base']}[{i}]" for i in range(lo, hi + 1)]


@dataclass
class PortMap:
    """Which FMU variables form each input and output port, plus value overrides."""

    inputs: dict[str, list[str]] = field(default_factory=dict)
    outputs: dict[str, list[str]] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)
    start: dict[str, float] = field(default_factory=dict)
    feedthrough: bool | None = None
    """Do outputs depend on inputs at the same instant? None: read the FMU's ModelStructure."""

    def __post_init__(self):
        self.inputs = {k: expand_names(v) for k, v in self.inputs.items()}
        self.outputs = {k: expand_names(v) for k, v in self.outputs.items()}

    @classmethod
    def default(cls, md) -> "PortMap":
        """One port per input and per output variable of the model description ``md``, named
        as the variable; the elements ``x[1]``, ``x[2]``, ... of an FMI 2 array (structured
        names, every index from 1 to n once) form one vector port ``x``, in index order. An
        element of a variable of another type than its array's others stays a port of its own."""
        return cls(**{direction: _default_ports([v for v in md.modelVariables if v.causality == causality])
                      for direction, causality in (("inputs", "input"), ("outputs", "output"))})

    @classmethod
    def from_toml(cls, path: str | Path) -> "PortMap":
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise PlantError(f"{path}: cannot read the port map: {exc}") from None
        unknown = set(data) - {"inputs", "outputs", "parameters", "start", "feedthrough"}
        if unknown:
            raise PlantError(f"{path}: unknown port map section(s) {sorted(unknown)}; expected "
                             "inputs, outputs, parameters, start, feedthrough")
        feedthrough = data.pop("feedthrough", None)
        if feedthrough is not None and not isinstance(feedthrough, bool):
            raise PlantError(f"{path}: feedthrough must be true or false")
        return cls(**{k: dict(v) for k, v in data.items()}, feedthrough=feedthrough)


ARRAY_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>[1-9][0-9]*)\]$")
"""An FMI 2 array element's structured name, ``x[3]``: its base name and 1-based index."""


def _default_ports(variables) -> dict[str, list[str]]:
    arrays: dict[str, dict[int, object]] = {}
    for v in variables:
        match = ARRAY_ELEMENT.match(v.name)
        if match:
            arrays.setdefault(match["base"], {})[int(match["index"])] = v
    ports = {}
    for v in variables:
        match = ARRAY_ELEMENT.match(v.name)
        elements = arrays.get(match["base"]) if match else None
        whole = (elements is not None and sorted(elements) == list(range(1, len(elements) + 1))
                 and len({e.type for e in elements.values()}) == 1 and match["base"] not in ports)
        if whole:
            ports[match["base"]] = [elements[i].name for i in range(1, len(elements) + 1)]
        elif not (elements is not None and match["base"] in ports):
            ports[v.name] = [v.name]
    return ports


def chosen_interface(fmu: str | Path, interface: str = "auto") -> str:
    """"cs" or "me": the interface a :class:`Plant` of ``fmu`` runs for ``interface`` (for
    "auto": Co-Simulation if the FMU offers it, else Model Exchange)."""
    path = Path(fmu)
    try:
        md = read_model_description(str(path))
    except Exception as exc:
        raise PlantError(f"{path} is not a readable FMU: {exc}") from None
    return _choose_interface(md, interface, path.stem, path)


def _choose_interface(md, interface: str, name: str, path: Path) -> str:
    if interface not in INTERFACES:
        raise PlantError(f"plant {name!r}: interface must be one of {', '.join(INTERFACES)}, "
                         f"not {interface!r}", name)
    offered = [label for label, kind in _INTERFACE_NAMES if getattr(md, kind, None) is not None]
    has = {"cs": md.coSimulation is not None, "me": md.modelExchange is not None}
    chosen = interface if interface != "auto" else ("cs" if has["cs"] else "me")
    if not has[chosen]:
        wanted = "Co-Simulation" if chosen == "cs" else "Model Exchange"
        if interface == "auto":
            wanted = "Co-Simulation or Model Exchange"
        raise PlantError(f"plant {name!r}: {path.name} offers "
                         f"{' and '.join(offered) or 'no interface'} but no {wanted}; "
                         "rehab-cosim runs Co-Simulation and Model Exchange FMUs", name)
    return chosen


class Plant:
    """An FMU driven through its port map. Create, then :meth:`open` (the master does both)."""

    def __init__(self, fmu: str | Path, ports: PortMap | str | Path | None = None,
                 name: str | None = None, tolerance: float | None = None,
                 max_extract_bytes: int = MAX_EXTRACT_BYTES, interface: str = "auto",
                 max_step: float | None = None, feedthrough: bool | None = None):
        """``ports``: a :class:`PortMap` or its TOML file; default the TOML beside the FMU,
        else :meth:`PortMap.default` (a port per input and output variable).
        ``tolerance``: the FMU's (CS) or CVODE's (ME; default the FMU's default experiment
        tolerance, else 1e-5) relative tolerance;
        ``feedthrough``: whether the outputs depend on the inputs at the same instant, over
        the port map's and the FMU's ModelStructure's word (pythonfmu's FMUs say they do);
        ``max_step``: CVODE's largest internal step for an ME plant (default: a fiftieth of
        the trial, as FMPy does). An untrusted FMU: :class:`cosim.isolated_plant.IsolatedPlant`
        runs it in a process of its own."""
        self.path = Path(fmu)
        self.max_extract_bytes = max_extract_bytes
        self.start_time = 0.0  # set by the master before open()
        if not self.path.exists():
            raise PlantError(f"FMU {self.path} not found")
        self.name = name or self.path.stem
        problem = archive_problem(self.path)
        if problem:
            raise PlantError(f"plant {self.name!r}: {self.path}: {problem}", self.name)
        self.tolerance, self.max_step = tolerance, max_step
        try:
            self.md = read_model_description(str(self.path))
        except Exception as exc:
            raise PlantError(f"plant {self.name!r}: {self.path} is not a readable FMU: {exc}") from None
        if ports is None:
            toml = self.path.with_suffix(".toml")
            ports = toml if toml.exists() else PortMap.default(self.md)
        self.ports = ports if isinstance(ports, PortMap) else PortMap.from_toml(ports)
        self.version = int(self.md.fmiVersion[0])
        if self.version not in (2, 3):
            raise PlantError(f"plant {self.name!r}: {self.path.name} is an FMI {self.md.fmiVersion} "
                             "FMU; rehab-cosim runs FMI 2.0 and 3.0", self.name)
        self.interface = _choose_interface(self.md, interface, self.name, self.path)
        self._kind = self.md.coSimulation if self.interface == "cs" else self.md.modelExchange
        self._check_binary()
        self._vars = {v.name: v for v in self.md.modelVariables}
        self._values = {name: self._converted(name, value)  # checked before anything runs
                        for name, value in {**self.ports.start, **self.ports.parameters}.items()}
        self._in = {p: self._port(p, names, "input") for p, names in self.ports.inputs.items()}
        self._out = {p: self._port(p, names, "output") for p, names in self.ports.outputs.items()}
        self.inputs = {p: port.size for p, port in self._in.items()}
        self.outputs = {p: port.size for p, port in self._out.items()}
        self.input_types = {p: port.fmi_type for p, port in self._in.items()}
        self.output_types = {p: port.fmi_type for p, port in self._out.items()}
        self._discrete_inputs = any(self._vars[n].variability != "continuous"
                                    for port in self._in.values() for n in port.names)
        self._out_names = [n for port in self._out.values() for n in port.names]
        said = self.ports.feedthrough if feedthrough is None else feedthrough
        self.feedthrough = said if said is not None else self._has_feedthrough()
        self.log: deque[str] = deque(maxlen=50)
        self._fmu = None
        self._me: MEIntegrator | None = None
        self._unzip_dir = None
        self._initial_state = None

    def _check_binary(self) -> None:
        """The archive must hold a binary for this platform (sources are not compiled)."""
        import fmpy

        folder = fmpy.platform if self.version == 2 else fmpy.platform_tuple
        identifier = self._kind.modelIdentifier
        with zipfile.ZipFile(self.path) as archive:
            names = archive.namelist()
        if f"binaries/{folder}/{identifier}{fmpy.sharedLibraryExtension}" in names:
            return
        wanted = f"binaries/{folder}/{identifier}{fmpy.sharedLibraryExtension}"
        sources = " (it ships C sources; rehab-cosim does not compile FMUs it imports)" \
            if any(n.startswith("sources/") for n in names) else ""
        here = [n.split("/")[-1] for n in names if n.startswith(f"binaries/{folder}/") and not n.endswith("/")]
        if here:
            raise PlantError(f"plant {self.name!r}: {self.path.name} has no {wanted} (model identifier "
                             f"{identifier!r}); its binaries/{folder} folder holds: {', '.join(here)}{sources}",
                             self.name)
        offered = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") > 1})
        raise PlantError(f"plant {self.name!r}: {self.path.name} has no binary for this platform "
                         f"({folder}); it has binaries for: {', '.join(offered) or 'none'}{sources}",
                         self.name)

    # --------------------------------------------------------------- port resolution
    def _variable(self, name: str):
        if name not in self._vars:
            close = close_matches(name, self._vars)
            hint = f"; close matches: {', '.join(close)}" if close else ""
            raise PlantError(f"plant {self.name!r}: {self.path.name} has no variable {name!r}{hint}",
                             self.name, name)
        return self._vars[name]

    def _port(self, port: str, names: list[str], direction: str) -> _Port:
        """The variables of one port, checked: they exist, have one FMI type, can be set
        (inputs); each FMI 3 array variable gives as many values as it has elements."""
        variables = [self._variable(name) for name in names]
        for v in variables:
            if v.type not in VALUE_TYPES:
                raise PlantError(f"plant {self.name!r}: {direction} {v.name!r} is a {v.type}; "
                                 "ports carry values, not clocks", self.name, v.name)
            if direction == "input" and v.causality not in ("input", "parameter"):
                raise PlantError(f"plant {self.name!r}: {v.name!r} has causality {v.causality!r} "
                                 "and cannot be an input", self.name, v.name)
        types = sorted({v.type for v in variables})
        if len(types) > 1:
            listed = ", ".join(f"{v.name} ({v.type})" for v in variables)
            raise PlantError(f"plant {self.name!r}: {direction} port {port!r} mixes FMI types: "
                             f"{listed}; a port carries variables of one type (make one port "
                             "per type)", self.name, variables[0].name)
        return _Port(types[0] if types else "Float64", list(names),
                     [v.valueReference for v in variables], [self._count(v) for v in variables])

    def _count(self, v) -> int:
        """Elements of a variable: 1, or the product of an FMI 3 array's dimensions (fixed,
        or the value of a structural parameter: its override in the port map, else its start)."""
        count = 1
        for dim in getattr(v, "dimensions", []):
            if dim.start is not None:
                count *= int(dim.start)
            else:
                size = self.ports.parameters.get(dim.variable.name, dim.variable.start)
                count *= int(size)
        return count

    def _has_feedthrough(self) -> bool:
        """Do the mapped outputs depend on the inputs at the same instant (ModelStructure)?"""
        inputs = {v for v in self.md.modelVariables if v.causality == "input"}
        mapped = {self._vars[n] for n in self._out_names}
        for unknown in self.md.outputs:
            if unknown.variable not in mapped:
                continue
            if unknown.dependencies is None:
                return bool(inputs)  # "depends on all knowns"
            if any(d in inputs for d in unknown.dependencies):
                return True
        # Mapped variables that are not FMU outputs (locals): assume the worst.
        return any(self._vars[n].causality != "output" for n in self._out_names) and bool(inputs)

    # --------------------------------------------------------------------- life cycle
    def open(self) -> None:
        """Extract, instantiate and initialise the FMU; save its initial state for resets."""
        from fmpy.fmi2 import (FMU2Model, FMU2Slave, defaultCallbacks, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        if self._fmu is not None:
            return
        self._unzip_dir = self._extract()
        cls = {("cs", 2): FMU2Slave, ("cs", 3): FMU3Slave,
               ("me", 2): FMU2Model, ("me", 3): FMU3Model}[self.interface, self.version]
        cwd = os.getcwd()
        try:
            self._fmu = cls(guid=self.md.guid, unzipDirectory=self._unzip_dir,
                            modelIdentifier=self._kind.modelIdentifier, instanceName=self.name)
        except Exception as exc:  # fmpy raises Exception for a binary the loader refuses ...
            os.chdir(cwd)  # ... and leaves the process in the binary's folder, deleted next
            self.close()
            raise PlantError(f"plant {self.name!r}: cannot load the binary of {self.path.name}: {exc}",
                             self.name) from None

        def remember(message: bytes) -> None:
            self.log.append(message.decode(errors="replace"))

        if self.version == 2:
            callbacks = fmi2CallbackFunctions()
            log = self.log  # (not self: the logger's registry must not keep the plant alive)
            formatting = formatting_logger(lambda message: log.append(message.decode(errors="replace")))
            if formatting is not None:  # the messages' printf arguments filled in (cosim.fmi_log)
                address, self._log_environment = formatting
                callbacks.logger = ctypes.cast(address, fmi2CallbackLoggerTYPE)
                callbacks.componentEnvironment = self._log_environment
            else:
                callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: remember(msg))
            callbacks.allocateMemory = defaultCallbacks.allocateMemory
            callbacks.freeMemory = defaultCallbacks.freeMemory
            self._callbacks = callbacks
            self._call("instantiate", lambda: self._fmu.instantiate(callbacks=callbacks), 0.0)
        else:
            self._call("instantiate", lambda: self._fmu.instantiate(
                logMessage=lambda env, status, cat, msg: remember(msg)), 0.0)
        if self.interface == "me":
            self._me = MEIntegrator(self._fmu, self.md, self.tolerance)
        self._prepare_calls()
        self._initialize()
        if self._kind.canGetAndSetFMUstate:  # fmpy's name for both FMI versions
            self._initial_state = self._call("get FMU state", self._get_state, 0.0)
            self._initial_event = self._me.next_event if self._me else None

    def _extract(self) -> str:
        """Unpack the archive into a fresh folder (fmpy keeps entries inside it), refusing
        archives whose entries add up to more than ``max_extract_bytes``."""
        with zipfile.ZipFile(self.path) as archive:
            total = sum(info.file_size for info in archive.infolist())
        if total > self.max_extract_bytes:
            raise PlantError(f"plant {self.name!r}: {self.path.name} unpacks to {total} bytes, "
                             f"more than the limit of {self.max_extract_bytes} (max_extract_bytes)",
                             self.name)
        _remove_orphaned_extractions()
        folder = tempfile.mkdtemp(prefix=f"{EXTRACT_PREFIX}{os.getpid()}-")
        try:
            return extract(str(self.path), unzipdir=folder)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise

    def _initialize(self) -> None:
        fmu = self._fmu
        values = self._values
        structural = {n: v for n, v in values.items()
                      if self._vars[n].causality == "structuralParameter"}
        if structural:  # FMI 3: set in Configuration Mode, before initialisation
            self._call("enter configuration mode", fmu.enterConfigurationMode, self.start_time)
            self._set_values(structural)
            self._call("exit configuration mode", fmu.exitConfigurationMode, self.start_time)
        values = {n: v for n, v in values.items() if n not in structural}
        cs_tolerance = self.tolerance if self.interface == "cs" else None
        if self.version == 2:
            self._call("setup experiment", lambda: fmu.setupExperiment(
                tolerance=cs_tolerance, startTime=self.start_time), self.start_time)
            self._call("enter initialization", fmu.enterInitializationMode, 0.0)
        else:
            self._call("enter initialization", lambda: fmu.enterInitializationMode(
                tolerance=cs_tolerance, startTime=self.start_time), self.start_time)
        if values:
            self._set_values(values)
        self._call("exit initialization", fmu.exitInitializationMode, 0.0)
        if self._me is not None:
            try:
                self._call("initial event iteration", lambda: self._me.start(self.start_time),
                           self.start_time)
            except METerminated:
                raise PlantError(f"plant {self.name!r} asked to terminate during initialisation",
                                 self.name, "", self.start_time) from None
            self._last_inputs = None

    def _converted(self, name: str, value) -> list:
        """A start or parameter value as the list of values its type's setter takes; an array
        variable takes a list or a space-separated string (as in a cross-check CSV)."""
        v = self._variable(name)
        count = self._count(v)
        items = list(value) if isinstance(value, (list, tuple)) else \
            value.split() if isinstance(value, str) and count > 1 else [value]
        try:
            if v.type not in VALUE_TYPES:
                raise ValueError(f"a {v.type} cannot be set")
            if len(items) != count:
                raise ValueError(f"it has {count} element(s), {len(items)} given")
            return to_fmi(v.type, items)
        except ValueError as exc:
            raise PlantError(f"plant {self.name!r}: cannot set {name!r} ({v.type}) to "
                             f"{value!r}: {exc}", self.name, name) from None

    def _set_values(self, values: dict[str, list]) -> None:
        for name, converted in values.items():
            v = self._vars[name]
            setter = self._accessor("set", v.type)
            self._call(f"set {name}", lambda: setter([v.valueReference], converted), 0.0, name)

    def _get_state(self):
        return self._fmu.getFMUstate() if self.version == 2 else self._fmu.getFMUState()

    def _prepare_calls(self) -> None:
        """Port buffers, and the raw FMI calls of the per-step hot path: the Real (Float64)
        ports of each direction share one ctypes buffer that one FMI call fills or sends, and
        the ports are views into it; a port of another type has its own array and getter."""
        fmu = self._fmu
        self.input_ports, self._in_c, self._in_vr_c, n_in, v_in = self._buffers(self._in)
        self.output_ports, self._out_c, self._out_vr_c, n_out, v_out = self._buffers(self._out)
        self._real_in, self._real_out = n_in > 0, n_out > 0
        self._counts = (n_in, n_out, v_in, v_out)  # value references and values
        self._real_out_names = [n for port in self._out.values() if port.fmi_type in _REAL_TYPES
                                for n in port.element_names()]
        self._real_out_values = np.ctypeslib.as_array(self._out_c)[:v_out]
        self._typed_in = [(port, self.input_ports[p], self._accessor("set", port.fmi_type))
                          for p, port in self._in.items() if port.fmi_type not in _REAL_TYPES]
        self._typed_out = [(port, self.output_ports[p], self._accessor("get", port.fmi_type))
                           for p, port in self._out.items() if port.fmi_type not in _REAL_TYPES]
        self._has_inputs = bool(self._in)
        # The hot-path calls go to the FMU's functions directly, with their arguments made
        # ctypes objects once (fmpy's wrappers and ctypes' per-call argument conversion cost
        # more than the call). The doubles of a step are set in place.
        c, t_c, h_c = ctypes.c_void_p(fmu.component), ctypes.c_double(), ctypes.c_double()
        n_in_c, n_out_c, v_in_c, v_out_c = (ctypes.c_size_t(n) for n in (n_in, n_out, v_in, v_out))
        in_vr, in_values, out_vr, out_values = self._in_vr_c, self._in_c, self._out_vr_c, self._out_c
        names = (("fmi2GetReal", "fmi2SetReal", "fmi2DoStep") if self.version == 2
                 else ("fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep"))
        self._addresses = {call: ctypes.cast(getattr(fmu.dll, f), ctypes.c_void_p).value
                           for call, f in zip(("get", "set", "step"), names)}  # (also for fmi_batch)
        get_, set_, step_ = (_unconverted(a) for a in self._addresses.values())
        if self.version == 2:
            self._raw_get = lambda: get_(c, out_vr, n_out_c, out_values)
            self._raw_set = lambda: set_(c, in_vr, n_in_c, in_values)
            step_args = (c, t_c, h_c, ctypes.c_int(1))
        else:
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64

            flags = [fmi3Boolean() for _ in range(3)]
            last = fmi3Float64()
            self._step_flags = (*flags, last)  # event, terminate, early return, last time
            self._raw_get = lambda: get_(c, out_vr, n_out_c, out_values, v_out_c)
            self._raw_set = lambda: set_(c, in_vr, n_in_c, in_values, v_in_c)
            step_args = (c, t_c, h_c, fmi3Boolean(True), *(ctypes.byref(f) for f in (*flags, last)))
        if self._me is None:
            def raw_step(t, h):
                t_c.value, h_c.value = t, h
                return step_(*step_args)

            self._raw_step = raw_step
        self._raw_names = dict(zip(("get outputs", "set inputs", "do step"), names))
        if self._me is not None:
            self._raw_step = lambda t, h: self._me.advance(t, t + h)

    @staticmethod
    def _buffers(ports: dict[str, _Port]):
        """Port arrays (Real ones as views into one ctypes buffer), that buffer, its value
        references, their number and the number of values."""
        real = [port for port in ports.values() if port.fmi_type in _REAL_TYPES]
        refs = [r for port in real for r in port.refs]
        n_values = sum(port.size for port in real)
        values_c = (ctypes.c_double * max(n_values, 1))()
        flat = np.ctypeslib.as_array(values_c)
        arrays, k = {}, 0
        for name, port in ports.items():
            if port.fmi_type in _REAL_TYPES:
                arrays[name] = flat[k:k + port.size]
                k += port.size
            else:
                arrays[name] = empty(port.size, port.fmi_type)
        refs_c = (ctypes.c_uint32 * max(len(refs), 1))(*refs)
        return arrays, values_c, refs_c, len(refs), n_values

    @property
    def fmi_calls(self) -> dict | None:
        """What :mod:`cosim.fmi_batch` needs to set, step and read this plant from C (its
        FMI functions, instance, value references and buffers), or None if it cannot (Model
        Exchange, ports that are not Real); the plant must be open."""
        if self._me is not None or self._typed_in or self._typed_out:
            return None
        address = ctypes.addressof
        calls = {"instance": self._fmu.component, "version": self.version, **self._addresses,
                 "in_refs": address(self._in_vr_c), "out_refs": address(self._out_vr_c),
                 **dict(zip(("n_in", "n_out", "v_in", "v_out"), self._counts)),
                 "in_values": address(self._in_c), "out_values": address(self._out_c)}
        if self.version == 3:
            event, terminate, early, last = self._step_flags
            calls.update(event=address(event), terminate=address(terminate), early=address(early),
                         last_time=address(last))
        return calls

    def check_read(self, call: str, status: int, t: float) -> None:
        """Raise the error :meth:`read_outputs` (or :meth:`write_inputs`) raises for a batched
        call (:mod:`cosim.fmi_batch`) that failed: ``call`` "set", "get" or "not finite"."""
        if call == "not finite":
            self._check_finite(self._real_out_values, self._real_out_names, t)
        else:
            self._failed({"set": "set inputs", "get": "get outputs"}[call], status, t)

    def reset(self, duration: float | None = None) -> None:
        """Back to the state right after initialisation, for a new trial (of ``duration``:
        an ME plant's default largest solver step is a fiftieth of it)."""
        if self._fmu is None:
            self.open()
        elif self._initial_state is not None:
            restore = self._fmu.setFMUstate if self.version == 2 else self._fmu.setFMUState
            self._call("set FMU state", lambda: restore(self._initial_state), 0.0)
            if self._me is not None:
                self._me.next_event, self._me.events = self._initial_event, []
                self._call("restart the solver", lambda: self._me.restart(self.start_time), 0.0)
                self._last_inputs = None
        else:
            self._call("reset", self._fmu.reset, 0.0)
            self._initialize()
        if self._me is not None:
            max_step = self.max_step or (duration / 50 if duration else float("inf"))
            self._me.set_max_step(max_step)

    @property
    def instance(self):
        """The fmpy FMU object (after :meth:`open`), for analyses that call FMI functions
        directly (e.g. cosim.analysis.fmu_linearize)."""
        return self._fmu

    @property
    def events(self) -> list[tuple[float, str]]:
        """An ME plant's events this trial, ``(time, kind)``; a CS FMU handles its own: []."""
        return list(self._me.events) if self._me is not None else []

    def close(self) -> None:
        if getattr(self, "_fmu", None) is not None:
            try:
                if self._initial_state is not None:
                    free = self._fmu.freeFMUstate if self.version == 2 else self._fmu.freeFMUState
                    free(self._initial_state)
                self._fmu.freeInstance()
            except Exception:
                pass
            self._fmu = None
            self._initial_state = None
        if getattr(self, "_unzip_dir", None):
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            self._unzip_dir = None
        if getattr(self, "_log_environment", None):
            release_logger(self._log_environment)
            self._log_environment = None

    def __del__(self):
        self.close()

    # ----------------------------------------------------------------------- stepping
    def read_outputs(self, t: float) -> None:
        """Fill :attr:`output_ports` with the outputs at ``t``."""
        if self._real_out:
            status = self._raw_get()
            if status > 1:
                self._failed("get outputs", status, t)
            if not math.isfinite(_sum(self._real_out_values)):  # NaN or Inf somewhere (or overflow)
                self._check_finite(self._real_out_values, self._real_out_names, t)
        for port, array, get in self._typed_out:
            array[:] = self._call(f"get {port.fmi_type} outputs", lambda: self._get(get, port), t)
            if port.fmi_type == "Float32":
                self._check_finite(array, port.element_names(), t)

    def _check_finite(self, values: np.ndarray, names: list[str], t: float) -> None:
        """PlantError naming the first output that is NaN or Inf."""
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            k = int(bad[0])
            raise PlantError(f"plant {self.name!r}: output {names[k]} is {values[k]} at t = {t:.9g}",
                             self.name, names[k], t)

    def _get(self, get, port: _Port) -> list:
        if self.version == 3:
            return get(port.refs, port.size)
        values = get(port.refs)
        if port.fmi_type == "String":  # fmpy's FMI 2 getString returns bytes
            values = [v.decode("utf-8") if isinstance(v, bytes) else v for v in values]
        return values

    def write_inputs(self, t: float) -> None:
        """Send :attr:`input_ports` to the FMU. An ME plant whose inputs changed restarts its
        solver there (and handles the event a discrete input's change is)."""
        if not self._has_inputs:
            return
        if self._me is None:
            self._send_inputs(t)
            return
        current = self.input_ports.values()
        if self._last_inputs is not None and all(
                np.array_equal(a, b) for a, b in zip(self._last_inputs, current)):
            return
        if self._discrete_inputs:
            self._call("enter event mode", self._fmu.enterEventMode, t)
        self._send_inputs(t)
        if self._discrete_inputs:
            self._me.events.append((t, "input"))
            self._iterate_or_terminate(lambda: self._me.finish_event(t), t)
        elif self._last_inputs is not None:
            self._call("restart the solver", lambda: self._me.restart(t), t)
        self._last_inputs = [a.copy() for a in current]

    def _send_inputs(self, t: float) -> None:
        if self._real_in:
            status = self._raw_set()
            if status > 1:
                self._failed("set inputs", status, t)
        for port, array, set_ in self._typed_in:
            self._call(f"set {port.fmi_type} inputs",
                       lambda: set_(port.refs, to_fmi(port.fmi_type, array)), t)

    def do_step(self, t: float, h: float) -> None:
        """Step from ``t`` to ``t + h``; :class:`PlantTerminated` if the FMU asks to stop."""
        if self._me is not None:
            self._iterate_or_terminate(lambda: self._raw_step(t, h), t)
        else:
            self.check_step(self._raw_step(t, h), t)

    def check_step(self, status: int, t: float) -> None:
        """Raise for what a Co-Simulation step from ``t`` returned: :class:`PlantError` for
        discard or worse, :class:`PlantTerminated` if the FMU asks to stop."""
        try:
            if status > 1:
                self._failed("do step", status, t)
        except PlantError as exc:
            if self.version == 2 and exc.status == "discard" and self._fmi2_terminated():
                from fmpy.fmi2 import fmi2LastSuccessfulTime

                last = self._fmu.getRealStatus(fmi2LastSuccessfulTime)
                raise PlantTerminated(f"plant {self.name!r} asked to terminate at t = {last:.9g}",
                                      self.name, "", last) from None
            raise
        if self.version == 3 and self._step_flags[1].value:  # terminateSimulation
            last = self._step_flags[3].value
            raise PlantTerminated(f"plant {self.name!r} asked to terminate at t = {last:.9g}",
                                  self.name, "", last)

    def _iterate_or_terminate(self, fn, t: float) -> None:
        """Run an ME integration or event handling; a requested termination ends the trial."""
        try:
            self._call("integrate", fn, t)
        except METerminated as stop:
            raise PlantTerminated(f"plant {self.name!r} asked to terminate at t = {stop.time:.9g}",
                                  self.name, "", stop.time) from None

    def _fmi2_terminated(self) -> bool:
        from fmpy.fmi2 import fmi2Terminated

        try:
            return bool(self._fmu.getBooleanStatus(fmi2Terminated))
        except Exception:  # an FMU need not implement the status query
            return False

    def _accessor(self, verb: str, fmi_type: str):
        """fmpy's get/set function for variables of ``fmi_type`` (FMI 3: its own type;
        enumerations are Int64)."""
        if self.version == 2:
            suffix = fmi_type if fmi_type in ("Real", "Boolean", "String") else "Integer"
        else:
            suffix = "Int64" if fmi_type == "Enumeration" else fmi_type
        return getattr(self._fmu, verb + suffix)

    def _failed(self, what: str, status: int, t: float):
        """Raise for a hot-path FMI call (made on the ctypes function itself) that returned
        ``status`` (discard or worse), as :meth:`_call` does for the others."""
        raise self._status_error(what, FMICallException(function=self._raw_names[what], status=status), t)

    def _status_error(self, what: str, exc: FMICallException, t: float, variable: str = "") -> PlantError:
        status = _STATUS[exc.status] if 0 <= exc.status < len(_STATUS) else str(exc.status)
        message = self.log[-1] if self.log else "no message logged"
        return PlantError(f"plant {self.name!r}: {what} ({exc.function}) returned {status} at "
                          f"t = {t:.9g}: {message}", self.name, variable, t, status)

    def _call(self, what: str, fn, t: float, variable: str = ""):
        try:
            return fn()
        except FMICallException as exc:
            raise self._status_error(what, exc, t, variable) from None
        except (PlantError, METerminated):
            raise
        except Exception as exc:
            logged = f" (the FMU logged: {self.log[-1]})" if self.log else ""
            raise PlantError(f"plant {self.name!r}: {what} failed at t = {t:.9g}: {exc}{logged}",
                             self.name, variable, t) from None
