"""Writing an SSP: :func:`save` (the package docstring says what goes in)."""

from __future__ import annotations

import io
import json
import stat
import tempfile
import time
import zipfile
from pathlib import Path

from lxml import etree

from ..atomic import write_atomic
from ..block_fmu import export_block, variable_names
from ..master import ALGORITHMS, Wiring
from ..plant import Plant
from ..port_types import canonical_type, to_fmi, to_text
from .common import (ANNOTATION, BASE_UNITS, FMU_TYPE, NS, PORTS_FILE, SSPError, qualified as _q,
                     ssp_type, validate_ssd)

__all__ = ["save"]

def save(wiring: Wiring, path: str | Path, step: float, stop_time: float,
         start_time: float = 0.0, algorithm: str = "gauss-seidel", name: str = "system") -> Path:
    """Write ``wiring`` as the SSP archive ``path`` (written whole or not at all)."""
    if algorithm not in ALGORITHMS:
        raise SSPError(f"algorithm must be one of {', '.join(ALGORITHMS)}, not {algorithm!r}")
    if not (0 < step < float("inf") and stop_time > start_time):
        raise SSPError(f"need a positive step and a stop time after the start time, not step "
                       f"{step}, {start_time}..{stop_time}")
    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="rehab-ssp-") as tmp:
        files, ports, elements = {}, {}, []
        for cname, component in wiring.components.items():
            source = f"resources/{cname}.fmu"
            if isinstance(component, Plant):
                files[source] = component.path.read_bytes()
                ports[cname] = _plant_ports(cname, component)
                values = {**component.ports.start, **component.ports.parameters}
                if values:
                    files[f"resources/{cname}.ssv"] = _ssv(cname, component, values)
            else:
                fmu = export_block(component, cname, Path(tmp) / f"{cname}.fmu")
                files[source] = fmu.read_bytes()
                ports[cname] = {d: variable_names(component, d) for d in ("inputs", "outputs")}
            elements.append(_component_xml(cname, component, ports[cname], source,
                                           f"resources/{cname}.ssv" in files))
        ssd = _ssd_xml(wiring, name, elements, ports, step, start_time, stop_time, algorithm)
        files["SystemStructure.ssd"] = ssd
        files[PORTS_FILE] = json.dumps(ports, indent=1).encode()
        data = _zip(files)
    validate_ssd(etree.fromstring(ssd), path)
    for name, content in files.items():
        if name.endswith(".ssv"):
            validate_ssd(etree.fromstring(content), f"{path}: {name}", "SystemStructureParameterValues.xsd")
    write_atomic(path, data)
    return path


def _plant_ports(cname: str, plant: Plant) -> dict:
    ports = {"inputs": {}, "outputs": {}, "feedthrough": plant.ports.feedthrough,
             "tolerance": plant.tolerance, "interface": plant.interface}
    for direction in ("inputs", "outputs"):
        for port, names in getattr(plant.ports, direction).items():
            if getattr(plant, direction)[port] != len(names):
                raise SSPError(f"plant {cname!r}: port {port!r} maps an FMI 3 array variable; "
                               "SSP 1.0 connectors are scalars")
            ports[direction][port] = list(names)
    return ports


def _variables(plant: Plant) -> dict:
    return {v.name: v for v in plant.md.modelVariables}


def _ssp_type(fmi_type: str, where: str) -> str:
    typ = ssp_type(fmi_type)
    if typ is None:
        raise SSPError(f"{where}: an FMI {fmi_type} has no SSP 1.0 connector type")
    return typ


def _component_xml(cname, component, ports, source, has_parameters):
    c = etree.Element(_q("ssd", "Component"), name=cname, type=FMU_TYPE, source=source)
    connectors = etree.SubElement(c, _q("ssd", "Connectors"))
    variables = _variables(component) if isinstance(component, Plant) else {}
    for direction in ("inputs", "outputs"):
        for port, names in ports[direction].items():
            for name in names:
                kind = direction[:-1]
                con = etree.SubElement(connectors, _q("ssd", "Connector"), name=name, kind=kind)
                if isinstance(component, Plant):
                    variable = variables[name]
                    typ = etree.SubElement(con, _q("ssc", _ssp_type(variable.type, f"{cname}.{name}")))
                    if variable.unit and typ.tag == _q("ssc", "Real"):
                        typ.set("unit", variable.unit)
                else:
                    types = getattr(component, f"{kind}_types")
                    etree.SubElement(con, _q("ssc", _ssp_type(canonical_type(types[port]), f"{cname}.{name}")))
    if has_parameters:
        bindings = etree.SubElement(c, _q("ssd", "ParameterBindings"))
        etree.SubElement(bindings, _q("ssd", "ParameterBinding"), source=f"resources/{cname}.ssv")
    return c


def _ssv(cname: str, plant: Plant, values: dict) -> bytes:
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"]}, version="1.0",
                         name=cname)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    variables = _variables(plant)
    for vname, value in values.items():
        variable = variables.get(vname)
        if variable is None:
            raise SSPError(f"plant {cname!r}: no FMU variable {vname!r} to save a value for")
        typ = _ssp_type(variable.type, f"{cname}.{vname}")
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=vname)
        etree.SubElement(p, _q("ssv", typ), value=to_text(variable.type, to_fmi(variable.type, [value])[0]))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)



def _ssd_xml(wiring, name, elements, ports, step, start_time, stop_time, algorithm) -> bytes:
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap={k: NS[k] for k in ("ssd", "ssc")}, version="1.0", name=name,
                         generationTool="rehab-cosim")
    system = etree.SubElement(root, _q("ssd", "System"), name=name)
    parts = etree.SubElement(system, _q("ssd", "Elements"))
    parts.extend(elements)
    connections = etree.SubElement(system, _q("ssd", "Connections"))
    for dst, src in wiring.sources.items():
        factor, offset = wiring.transforms.get(dst, (1.0, 0.0))
        starts = ports[src.component]["outputs"][src.port]
        ends = ports[dst.component]["inputs"][dst.port]
        for start, end in zip(starts, ends):
            con = etree.SubElement(connections, _q("ssd", "Connection"), startElement=src.component,
                                   startConnector=start, endElement=dst.component, endConnector=end)
            if (factor, offset) != (1.0, 0.0):
                etree.SubElement(con, _q("ssc", "LinearTransformation"), factor=repr(factor),
                                 offset=repr(offset))
    units = _units(wiring)
    if len(units):
        root.append(units)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(float(start_time)),
                                  stopTime=repr(float(stop_time)))
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    note = etree.SubElement(annotations, _q("ssc", "Annotation"), type=ANNOTATION)
    etree.SubElement(note, "master", step=repr(float(step)), algorithm=algorithm)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _units(wiring: Wiring):
    """``ssd:Units`` for every unit the plants' FMUs define (the ones their connectors use)."""
    units, seen = etree.Element(_q("ssd", "Units")), set()
    for component in wiring.components.values():
        if not isinstance(component, Plant):
            continue
        for unit in component.md.unitDefinitions:
            if unit.name in seen or unit.baseUnit is None:
                continue
            seen.add(unit.name)
            u = etree.SubElement(units, _q("ssc", "Unit"), name=unit.name)
            base = etree.SubElement(u, _q("ssc", "BaseUnit"))
            for attr in BASE_UNITS:
                exponent = int(getattr(unit.baseUnit, attr, 0) or 0)
                if exponent:
                    base.set(attr, str(exponent))
            for attr, neutral in (("factor", 1.0), ("offset", 0.0)):
                value = float(getattr(unit.baseUnit, attr, neutral) or neutral)
                if value != neutral:
                    base.set(attr, repr(value))
    return units


def _zip(files: dict[str, bytes]) -> bytes:
    """The archive of ``files``, each a regular file of mode 0644 when unpacked (``writestr``
    with a bare name would make them 0600, unreadable to other users)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            info = zipfile.ZipInfo(name, date_time=time.localtime()[:6])
            info.external_attr = (stat.S_IFREG | 0o644) << 16
            z.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED)
    return buffer.getvalue()
