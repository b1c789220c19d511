"""Reading an SSP: :func:`load`.

FMPy's SSD reader (``fmpy.ssp.ssd.read_ssd``) gives the structure: systems, components,
connectors, connections, parameter bindings with their ``.ssv`` sets and ``.ssm`` mappings.
It leaves out connector types and units, the connections' linear transformations and
``suppressUnitConversion``, ``ssd:Units`` conversions and the default experiment; those are
read here from the same XML, element by element in the order FMPy read them.

Our reading where SSP 1.0 leaves room: a connection with a linear transformation maps the
start connector's value to the end connector's as it says (no further unit conversion); one
without converts between differing units declared in ``ssd:Units`` (or the FMUs' unit
definitions) unless ``suppressUnitConversion="true"``; connected connectors must have the same
type. An FMU input no connection reaches keeps its start value, as in other SSP masters.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from lxml import etree

from ..block_fmu import is_block_fmu, restore_block, variable_names
from ..master import ALGORITHMS, WiringError
from ..plant import Plant, PlantError, PortMap
from ..port_types import from_text
from .common import (ANNOTATION, BASE_UNITS, FMU_TYPE, NS, PORTS_FILE, Experiment, SSPError,
                     SSPSystem, ssp_type, validate_ssd)

__all__ = ["load"]

MAX_UNPACKED_BYTES = 2 ** 31


@dataclass
class _Component:
    name: str                      # flattened: outer__inner__comp
    path: str                      # as the SSP names it: outer.inner.comp
    source: str
    type: str | None
    connectors: dict[str, dict]    # name -> {"kind", "type", "unit"}
    bindings: list = field(default_factory=list)   # fmpy ParameterBindings
    values: dict = field(default_factory=dict)     # parameter name -> value


@dataclass
class _Edge:
    start: tuple
    end: tuple
    factor: float | None
    offset: float | None
    suppress_units: bool
    text: str


def load(path: str | Path) -> SSPSystem:
    """Read an SSP archive, or a folder holding ``SystemStructure.ssd``, into an SSPSystem."""
    path = Path(path)
    unpacked = tempfile.TemporaryDirectory(prefix="rehab-ssp-")
    files = Path(unpacked.name) / "files"
    archive = _unpack(path, files, Path(unpacked.name))
    root = _parse(files / "SystemStructure.ssd", path)
    validate_ssd(root, path)
    ssd = _structure(archive, path)
    system = SSPSystem(path, _experiment(root, path))
    system.unpacked = unpacked
    reader = _Reader(path, files, _units(root))
    reader.walk(ssd.system, root.find("ssd:System", NS), ())
    reader.build(system)
    return system


# ------------------------------------------------------------------------ the archive
def _unpack(path: Path, into: Path, scratch: Path) -> Path:
    """Copy the SSP's files into ``into`` (zip-slip and size checked) and return a zip of
    them for FMPy's reader (the archive itself, or one made from a folder)."""
    if path.is_dir():
        if not (path / "SystemStructure.ssd").is_file():
            raise SSPError(f"{path}: no SystemStructure.ssd in this folder")
        archive = scratch / "folder.ssp"
        with zipfile.ZipFile(archive, "w") as z:
            for f in sorted(p for p in path.rglob("*") if p.is_file()):
                z.write(f, f.relative_to(path).as_posix())
    elif path.is_file():
        archive = path
    else:
        raise SSPError(f"{path}: no such SSP file or folder")
    try:
        with zipfile.ZipFile(archive) as z:
            infos = z.infolist()
            for info in infos:
                _check_entry(info.filename, path)
            if sum(i.file_size for i in infos) > MAX_UNPACKED_BYTES:
                raise SSPError(f"{path}: unpacks to more than {MAX_UNPACKED_BYTES} bytes; refused")
            if "SystemStructure.ssd" not in z.namelist():
                raise SSPError(f"{path}: the archive has no SystemStructure.ssd")
            z.extractall(into)
    except zipfile.BadZipFile as exc:
        raise SSPError(f"{path}: not an SSP archive (zip): {exc}") from None
    return archive


def _check_entry(name: str, path: Path) -> None:
    parts = PurePosixPath(name.replace("\\", "/")).parts
    if not parts or name.startswith(("/", "\\")) or ".." in parts or ":" in parts[0]:
        raise SSPError(f"{path}: archive entry {name!r} points outside the archive (zip-slip); "
                       "refused")


def _parse(ssd: Path, path: Path):
    try:
        return etree.parse(str(ssd)).getroot()
    except etree.XMLSyntaxError as exc:
        raise SSPError(f"{path}: SystemStructure.ssd is not well-formed XML: {exc}") from None


def _structure(archive: Path, path: Path):
    from fmpy.ssp.ssd import read_ssd
    try:
        return read_ssd(str(archive), validate=False)  # validated above; .ssv/.ssm are here
    except KeyError as exc:
        raise SSPError(f"{path}: a parameter binding names a file the SSP lacks: {exc}") from None
    except Exception as exc:
        raise SSPError(f"{path}: {exc}") from None


def _experiment(root, path: Path) -> Experiment:
    e = root.find("ssd:DefaultExperiment", NS)
    if e is None:
        return Experiment()
    experiment = Experiment(float(e.get("startTime", 0.0)),
                            float(e.get("stopTime")) if e.get("stopTime") else None)
    for note in e.findall("ssd:Annotations/ssc:Annotation", NS):
        master = note.find("master") if note.get("type") == ANNOTATION else None
        if master is not None:
            experiment.step = float(master.get("step")) if master.get("step") else None
            experiment.algorithm = master.get("algorithm", experiment.algorithm)
            if experiment.algorithm not in ALGORITHMS:
                raise SSPError(f"{path}: annotation {ANNOTATION}: algorithm "
                               f"{experiment.algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    return experiment


def _units(root) -> dict[str, tuple]:
    """``ssd:Units``: name -> (base exponents, factor, offset)."""
    units = {}
    for u in root.findall("ssd:Units/ssc:Unit", NS):
        base = u.find("ssc:BaseUnit", NS)
        attrs = base.attrib if base is not None else {}
        units[u.get("name")] = (tuple(int(attrs.get(a, 0)) for a in BASE_UNITS),
                                float(attrs.get("factor", 1.0)), float(attrs.get("offset", 0.0)))
    return units


# ------------------------------------------------------------------------ the system
class _Reader:
    """Flattens the systems, resolves connections to component connectors, builds the wiring."""

    def __init__(self, path: Path, files: Path, units: dict):
        self.path, self.files, self.units = path, files, units
        self.components: dict[str, _Component] = {}
        self.system_connectors: dict[tuple, dict] = {}   # (system path, name) -> connector
        self.drives: dict[tuple, _Edge] = {}             # end endpoint -> its edge
        self.system_bindings: list[tuple[tuple, object]] = []

    def fail(self, message: str):
        raise SSPError(f"{self.path}: {message}")

    # ----------------------------------------------------------------- flattening
    def walk(self, system, xml, prefix: tuple) -> None:
        from fmpy.ssp.ssd import Component, System
        for c in system.connectors:
            self.system_connectors[(prefix, c.name)] = {"kind": c.kind}
        for binding in system.parameterBindings:
            self.system_bindings.append((prefix, binding))
        members = {}
        elements = system.elements
        components = [e for e in elements if isinstance(e, Component)]
        for obj, x in zip(components, xml.findall("ssd:Elements/ssd:Component", NS)):
            path = ".".join((*prefix, obj.name))
            name = re.sub(r"\W", "_", "__".join((*prefix, obj.name)))
            name = f"_{name}" if name[0].isdigit() else name
            if name in self.components:
                self.fail(f"component {path!r}: two components flatten to the name {name!r}")
            self.components[name] = _Component(name, path, obj.source, obj.type,
                                               _connectors(x), obj.parameterBindings)
            members[obj.name] = ("c", name)
        if len(xml.findall("ssd:Elements/ssd:SignalDictionaryReference", NS)):
            self.fail(f"system {'.'.join(prefix) or system.name!r}: signal dictionaries are not "
                      "supported")
        subsystems = [e for e in elements if isinstance(e, System)]
        for obj, x in zip(subsystems, xml.findall("ssd:Elements/ssd:System", NS)):
            members[obj.name] = ("s", (*prefix, obj.name))
            self.walk(obj, x, (*prefix, obj.name))
        for c in xml.findall("ssd:Connectors/ssd:Connector", NS):
            self.system_connectors[(prefix, c.get("name"))].update(_connector_type(c))
        for obj, x in zip(system.connections, xml.findall("ssd:Connections/ssd:Connection", NS)):
            self._connection(obj, x, prefix, members)

    def _connection(self, c, xml, prefix, members) -> None:
        where = ".".join(prefix) or "the top system"
        text = (f"connection {c.startElement or ''}.{c.startConnector} -> "
                f"{c.endElement or ''}.{c.endConnector} (in {where})")
        start = self._endpoint(c.startElement, c.startConnector, prefix, members, text)
        end = self._endpoint(c.endElement, c.endConnector, prefix, members, text)
        t = xml.find("ssc:LinearTransformation", NS)
        if any(xml.find(f"ssc:{kind}MappingTransformation", NS) is not None
               for kind in ("Boolean", "Integer", "Enumeration")):
            self.fail(f"{text}: only linear transformations are supported")
        edge = _Edge(start, end, float(t.get("factor", 1.0)) if t is not None else None,
                     float(t.get("offset", 0.0)) if t is not None else None,
                     xml.get("suppressUnitConversion") == "true", text)
        if end in self.drives:
            self.fail(f"{text}: {self.drives[end].text} drives the same connector already")
        self.drives[end] = edge

    def _endpoint(self, element, connector, prefix, members, text) -> tuple:
        if element is None:
            key = ("s", prefix, connector)
            if (prefix, connector) not in self.system_connectors:
                self.fail(f"{text}: the system has no connector {connector!r}")
            return key
        if element not in members:
            self.fail(f"{text}: no element {element!r} in this system "
                      f"(elements: {', '.join(members) or 'none'})")
        kind, ident = members[element]
        if kind == "s":
            if (ident, connector) not in self.system_connectors:
                self.fail(f"{text}: system {element!r} has no connector {connector!r}")
            return ("s", ident, connector)
        if connector not in self.components[ident].connectors:
            self.fail(f"{text}: component {element!r} declares no connector {connector!r}")
        return ("c", ident, connector)

    # ----------------------------------------------------------------- building
    def build(self, system: SSPSystem) -> None:
        self._distribute_system_bindings()
        ports_file = self.files / PORTS_FILE
        grouping = json.loads(ports_file.read_text()) if ports_file.is_file() else {}
        links = self._links()
        for comp in self.components.values():
            system.add(comp.name, self._make(comp, grouping.get(comp.path), links))
        self._connect(system, links)

    def _make(self, comp: _Component, group: dict | None, links: dict):
        if (comp.type or FMU_TYPE) != FMU_TYPE:
            self.fail(f"component {comp.path!r}: type {comp.type!r} is not supported (FMUs only, "
                      f"{FMU_TYPE})")
        fmu = self._file(comp.source, f"component {comp.path!r}")
        for binding in comp.bindings:
            comp.values.update(self._binding_values(binding, f"component {comp.path!r}"))
        if is_block_fmu(fmu):
            if comp.values:
                self.fail(f"component {comp.path!r} is a rehab-cosim block: it has no parameters "
                          f"to bind ({', '.join(comp.values)})")
            return restore_block(fmu)
        inputs = {c: [c] for c, spec in comp.connectors.items()
                  if spec["kind"] == "input" and ("c", comp.name, c) in links}
        outputs = {c: [c] for c, spec in comp.connectors.items() if spec["kind"] == "output"}
        options = {}
        if group:
            inputs, outputs = group["inputs"], group["outputs"]
            options = {"tolerance": group.get("tolerance"), "interface": group.get("interface", "auto")}
        ports = PortMap(inputs=inputs, outputs=outputs, parameters=comp.values,
                        feedthrough=group.get("feedthrough") if group else None)
        try:
            plant = Plant(fmu, ports, name=comp.name, **options)
        except PlantError as exc:
            self.fail(f"component {comp.path!r} ({comp.source}): {exc}")
        self._check_types(comp, plant)
        return plant

    def _file(self, source: str | None, what: str) -> Path:
        if not source:
            self.fail(f"{what}: no source attribute")
        if source.startswith("file:"):
            source = source[5:]
        _check_entry(source, self.path)
        f = self.files / source
        if not f.is_file():
            self.fail(f"{what}: its FMU {source!r} is not in the SSP")
        return f

    def _check_types(self, comp: _Component, plant: Plant) -> None:
        """Connector types against the FMU's; units from the FMU where the SSD gives none."""
        for unit in plant.md.unitDefinitions:
            if unit.name not in self.units and unit.baseUnit is not None:
                b = unit.baseUnit
                self.units[unit.name] = (tuple(int(getattr(b, a, 0) or 0) for a in BASE_UNITS),
                                         float(b.factor or 1.0), float(b.offset or 0.0))
        variables = {v.name: v for v in plant.md.modelVariables}
        for name, spec in comp.connectors.items():
            if spec["kind"] not in ("input", "output", "parameter"):
                continue
            variable = variables.get(name)
            if variable is None:
                self.fail(f"component {comp.path!r}: connector {name!r} is not a variable of "
                          f"{comp.source}")
            actual = ssp_type(variable.type) or variable.type
            if spec["type"] and spec["type"] != actual:
                self.fail(f"component {comp.path!r}: connector {name!r} is declared {spec['type']} "
                          f"but the FMU variable is {variable.type}")
            spec["type"] = spec["type"] or actual
            spec["unit"] = spec["unit"] or variable.unit or (variable.declaredType.unit
                                                             if variable.declaredType else None)

    # ----------------------------------------------------------------- parameters
    def _binding_values(self, binding, what: str) -> dict:
        values = {}
        renames, scales = {}, {}
        for mapping in binding.parameterMapping:
            for entry in mapping.mappingEntries:
                renames[entry.source] = entry.target
                t = entry.transformation
                if t is not None:
                    scales[entry.source] = (float(t.factor), float(t.offset))
        prefix = binding.prefix or ""
        for parameter_set in binding.parameterValues:
            for p in parameter_set.parameters:
                value = _typed(p.type, p.value, f"{what}: parameter {p.name!r}", self.path)
                if p.name in scales and p.type == "Real":
                    value = scales[p.name][0] * value + scales[p.name][1]
                values[prefix + renames.get(p.name, p.name)] = value
        return values

    def _distribute_system_bindings(self) -> None:
        """A system's parameter names are ``element.variable``: give each to its component."""
        for prefix, binding in self.system_bindings:
            where = f"system {'.'.join(prefix) or 'top'}"
            for name, value in self._binding_values(binding, where).items():
                full = ".".join((*prefix, name))
                owners = [c for c in self.components.values() if full.startswith(c.path + ".")]
                if not owners:
                    self.fail(f"{where}: parameter {name!r} names no component")
                owner = max(owners, key=lambda c: len(c.path))
                owner.values[full[len(owner.path) + 1:]] = value

    # ----------------------------------------------------------------- connections
    def _links(self) -> dict[tuple, tuple]:
        """Each component input reached by a connection -> (source component connector, edges
        from source to input)."""
        links = {}
        for end in self.drives:
            if end[0] != "c":
                continue
            chain, key = [], end
            while key in self.drives:
                edge = self.drives[key]
                chain.append(edge)
                key = edge.start
                if len(chain) > len(self.drives):
                    self.fail(f"{edge.text}: the connections form a cycle")
            if key[0] != "c":
                self.fail(f"{chain[-1].text}: nothing drives the system connector "
                          f"{'.'.join((*key[1], key[2]))} (a dangling connection)")
            if self.components[key[1]].connectors[key[2]]["kind"] not in ("output", "parameter",
                                                                          "calculatedParameter"):
                self.fail(f"{chain[-1].text}: starts at {self.components[key[1]].path}.{key[2]}, "
                          f"which is an {self.components[key[1]].connectors[key[2]]['kind']}")
            links[end] = (key, chain[::-1])
        return links

    def _scale(self, edges: list[_Edge]) -> tuple[float, float]:
        factor, offset = 1.0, 0.0
        for edge in edges:
            start, end = self._spec(edge.start), self._spec(edge.end)
            if start["type"] and end["type"] and start["type"] != end["type"]:
                self.fail(f"{edge.text}: type mismatch, {start['type']} -> {end['type']}")
            if edge.factor is not None:
                f, o = edge.factor, edge.offset
            elif not edge.suppress_units:
                f, o = self._conversion(start["unit"], end["unit"], edge.text)
            else:
                f, o = 1.0, 0.0
            factor, offset = f * factor, f * offset + o
        return factor, offset

    def _spec(self, key: tuple) -> dict:
        if key[0] == "c":
            return self.components[key[1]].connectors[key[2]]
        return self.system_connectors[(key[1], key[2])]

    def _conversion(self, a: str | None, b: str | None, text: str) -> tuple[float, float]:
        if not a or not b or a == b:
            return 1.0, 0.0
        for unit in (a, b):
            if unit not in self.units:
                self.fail(f"{text}: unit {unit!r} is not defined (ssd:Units or the FMU's unit "
                          "definitions), so it cannot be converted")
        (ea, fa, oa), (eb, fb, ob) = self.units[a], self.units[b]
        if ea != eb:
            self.fail(f"{text}: unit mismatch, {a} -> {b} (different dimensions)")
        return fa / fb, (oa - ob) / fb  # x_b = (fa x_a + oa - ob) / fb

    def _connect(self, system: SSPSystem, links: dict) -> None:
        index = {}  # (component, tuple of output connectors) -> port
        for name, c in system.components.items():
            for port, names in _port_names(c, "outputs").items():
                index[(name, tuple(names))] = port
        for name, c in system.components.items():
            for port, names in _port_names(c, "inputs").items():
                ends = [("c", name, n) for n in names]
                if not any(e in links for e in ends):
                    continue
                where = f"{self.components[name].path}.{port}"
                if not all(e in links for e in ends):
                    self.fail(f"input port {where}: only some of its connectors are connected")
                sources = [links[e][0] for e in ends]
                scales = {self._scale(links[e][1]) for e in ends}
                owner = {s[1] for s in sources}
                src_port = index.get((sources[0][1], tuple(s[2] for s in sources)))
                if len(owner) != 1 or src_port is None or len(scales) != 1:
                    self.fail(f"input port {where}: its connectors are not driven by one output "
                              "port element by element with one transformation; remove "
                              f"{PORTS_FILE} to load the system connector by connector")
                factor, offset = scales.pop()
                if not (math.isfinite(factor) and math.isfinite(offset)):
                    self.fail(f"input port {where}: the transformation is not finite")
                try:
                    system.connect(f"{sources[0][1]}.{src_port}", f"{name}.{port}", factor, offset)
                except WiringError as exc:
                    self.fail(f"{links[ends[0]][1][-1].text}: {exc}")


def _port_names(component, direction: str) -> dict[str, list[str]]:
    """The scalar connector names of each port (a block's: :func:`variable_names`)."""
    if isinstance(component, Plant):
        return dict(getattr(component.ports, direction))
    return variable_names(component, direction)


def _connectors(xml) -> dict[str, dict]:
    out = {}
    for c in xml.findall("ssd:Connectors/ssd:Connector", NS):
        out[c.get("name")] = {"kind": c.get("kind"), **_connector_type(c)}
    return out


def _connector_type(c) -> dict:
    for typ in ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary"):
        t = c.find(f"ssc:{typ}", NS)
        if t is not None:
            return {"type": "Integer" if typ == "Enumeration" else typ, "unit": t.get("unit")}
    return {"type": None, "unit": None}


def _typed(ssp_type_: str | None, text: str | None, what: str, path: Path):
    """A parameter value of an SSV type (Real, Integer, Boolean, String, Enumeration) from
    its text, as a CSV cell of that type is read."""
    if ssp_type_ not in ("Real", "Integer", "Boolean", "String", "Enumeration"):
        raise SSPError(f"{path}: {what}: type {ssp_type_} cannot be set")
    try:
        return from_text(ssp_type_, text)
    except (AttributeError, TypeError, ValueError) as exc:
        raise SSPError(f"{path}: {what}: {exc}") from None
