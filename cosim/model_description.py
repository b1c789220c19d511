"""The variables of an exported FMU and its modelDescription.xml (FMI 2.0 and 3.0).

One table, :func:`fmu_variables`, gives every FMU variable its value reference, causality,
variability, start value and the slot it lives in inside the C code; the generated C variable
table and the XML are both written from it, so they cannot disagree.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.etree import ElementTree as ET

import casadi as ca
import numpy as np

from . import __version__
from .causalize import ExplicitODE
from .units import derivative_unit, parse_unit

__all__ = ["FmuVariable", "FmuInterface", "fmu_interface", "model_description_xml"]

LOG_CATEGORIES = {
    "logStatusError": "Errors: bad input, failed evaluations, calls in the wrong state",
    "logStatusDiscard": "The integrator could not complete a communication step",
    "logStatusWarning": "Warnings",
    "logInfo": "Informative messages (only with debug logging on)",
}

SOLVER_NAME = "solver.method"
SUBSTEPS_NAME = "solver.rk4_substeps"
INDICATOR_NAME = "_eventIndicator"


@dataclass(frozen=True)
class FmuVariable:
    vr: int
    name: str
    kind: str
    """C slot: time, state, derivative, input, output, parameter, calculated, local, discrete,
    indicator, solver, substeps."""
    index: int
    causality: str
    variability: str
    initial: str | None
    start: float | int | None
    unit: str = ""
    description: str = ""
    type: str = "Real"
    derivative_of: int | None = None
    """For a derivative: the value reference of its state."""


@dataclass
class FmuInterface:
    """The FMU variables plus the CasADi functions that compute each C slot."""

    variables: list[FmuVariable]
    output_rows: list[int]
    """Rows of ``ode.g`` that are FMU outputs computed by the model (not states)."""
    local_rows: list[int]
    """Algebraic variables exposed as local variables."""
    dependencies: dict[int, list[int]]
    """Output or derivative value reference -> the states and inputs it depends on."""
    initial_dependencies: dict[int, list[int]]
    """Initial unknown value reference -> the states, inputs and parameters it depends on."""

    def of_kind(self, kind: str) -> list[FmuVariable]:
        return [v for v in self.variables if v.kind == kind]


def fmu_interface(ode: ExplicitODE) -> FmuInterface:
    """Lay out the FMU variables of ``ode`` and their dependencies."""
    dae = ode.dae
    p = ode.parameters()
    x0 = np.asarray(ode.x0(p), dtype=float).ravel()
    outputs = set(dae.outputs)
    state_names = set(ode.state_names)
    algebraic_names = [v.name for v in dae.algebraics]
    output_rows = [k for k, n in enumerate(dae.outputs) if n not in state_names]
    non_state_outputs = {dae.outputs[k] for k in output_rows}
    exported = dae.discrete[:ode.generated.exported]
    discrete_names = {v.name for v in exported}
    bad = non_state_outputs - set(algebraic_names) - discrete_names
    if bad:
        raise ValueError(f"{dae.name}: outputs {sorted(bad)} are inputs; an FMU output must be "
                         "computed by the model")
    local_rows = [k for k, n in enumerate(algebraic_names) if n not in outputs]
    tunable = _tunable_parameters(ode)

    rows: list[dict] = [dict(name="time", kind="time", index=0, causality="independent",
                             variability="continuous", initial=None, start=None, unit="s",
                             description="Simulation time")]
    free = set(ode.generated.free_states)  # (solved from initial equations: start a guess)
    for i, v in enumerate(dae.states):
        rows.append(dict(name=v.name, kind="state", index=i,
                         causality="output" if v.name in outputs else "local",
                         variability="continuous", initial="approx" if i in free else "exact",
                         start=float(x0[i]), unit=v.unit, description=v.description))
    for i, v in enumerate(dae.states):
        rows.append(dict(name=f"der({v.name})", kind="derivative", index=i, causality="local",
                         variability="continuous", initial="calculated", start=None,
                         unit=derivative_unit(v.unit), description=f"Derivative of {v.name}"))
    for i, v in enumerate(dae.inputs):
        rows.append(dict(name=v.name, kind="input", index=i, causality="input",
                         variability="continuous", initial=None, start=0.0, unit=v.unit,
                         description=v.description))
    by_name = {v.name: v for v in [*dae.algebraics, *exported]}
    for j, k in enumerate(output_rows):
        v = by_name[dae.outputs[k]]
        rows.append(dict(name=v.name, kind="output", index=j, causality="output",
                         variability="discrete" if v.name in discrete_names else "continuous",
                         initial="calculated", start=None, unit=v.unit, description=v.description))
    for i, q in enumerate(dae.parameters):
        rows.append(dict(name=q.name, kind="parameter", index=i, causality="parameter",
                         variability="tunable" if tunable[i] else "fixed", initial="exact",
                         start=float(p[i]), unit=q.unit, description=q.description))
    free_syms = dae.parameter_vector()
    for i, q in enumerate(dae.calculated):
        depends_on_tunable = any(tunable[k] and ca.depends_on(q.expression, free_syms[k])
                                 for k in range(len(dae.parameters)))
        rows.append(dict(name=q.name, kind="calculated", index=i, causality="calculatedParameter",
                         variability="tunable" if depends_on_tunable else "fixed",
                         initial="calculated", start=None, unit=q.unit,
                         description=q.description))
    for j, k in enumerate(local_rows):
        v = dae.algebraics[k]
        rows.append(dict(name=v.name, kind="local", index=j, causality="local",
                         variability="continuous", initial="calculated", start=None,
                         unit=v.unit, description=v.description))
    for i, v in enumerate(exported):
        if v.name not in outputs:
            rows.append(dict(name=v.name, kind="discrete", index=i, causality="local",
                             variability="discrete", initial="calculated", start=None,
                             unit=v.unit, description=v.description))
    for i in range(len(ode.generated.relation_ops)):
        rows.append(dict(name=f"{INDICATOR_NAME}[{i + 1}]", kind="indicator", index=i,
                         causality="local", variability="continuous", initial="calculated",
                         start=None, description="Event indicator: left minus right side of a "
                         "relation that generates events"))
    rows.append(dict(name=SOLVER_NAME, kind="solver", index=0, causality="parameter",
                     variability="tunable", initial="exact", start=1, type="Integer",
                     description="Integrator: 1 = Dormand-Prince 5(4), adaptive with error "
                                 "control at the experiment tolerance; 2 = fixed-step RK4"))
    rows.append(dict(name=SUBSTEPS_NAME, kind="substeps", index=0, causality="parameter",
                     variability="tunable", initial="exact", start=1, type="Integer",
                     description="RK4 sub-steps per communication step"))
    names = [r["name"] for r in rows]
    clash = {n for n in names if names.count(n) > 1}
    if clash:
        raise ValueError(f"{dae.name}: FMU variable names clash: {sorted(clash)}")
    state_vr = {r["name"]: k for k, r in enumerate(rows) if r["kind"] == "state"}
    for r in rows:
        if r["kind"] == "derivative":
            r["derivative_of"] = state_vr[r["name"][4:-1]]
    variables = [FmuVariable(vr=k, **r) for k, r in enumerate(rows)]
    runtime, initial = _dependencies(ode, variables, output_rows)
    return FmuInterface(variables, output_rows, local_rows, runtime, initial)


def _tunable_parameters(ode: ExplicitODE) -> list[bool]:
    """A parameter is tunable when the equations use it; fixed when only start values do."""
    args = [ca.SX.sym(n, ode.f.size1_in(k)) for k, n in enumerate(("t", "x", "u", "p"))]
    exprs = ca.vertcat(ode.f(*args), ode.g(*args), ode.algebraics(*args))
    gen = ode.generated
    if gen.n_discrete:
        d = ca.SX.sym("d", gen.n_discrete)
        s, init = ca.SX.sym("s", gen.n_samples), ca.SX.sym("init")
        exprs = ca.vertcat(exprs, gen.f(*args, d)[0], gen.indicators(*args, d),
                           *gen.update(*args, d, s, init), *gen.samples(args[3]))
    p = args[3]
    return [bool(ca.depends_on(exprs, p[k])) for k in range(p.numel())]


def _dependencies(ode: ExplicitODE, variables: list[FmuVariable], output_rows: list[int]):
    """Structural dependencies from the Jacobian sparsity of the CasADi functions."""
    t, x, u, p = (ca.SX.sym(n, ode.f.size1_in(k)) for k, n in enumerate(("t", "x", "u", "p")))
    vr = {(v.kind, v.index): v.vr for v in variables}
    known = [("state", x), ("input", u), ("parameter", p)]

    def depends(expr, kinds):
        out = []
        for kind, sym in known:
            if kind in kinds and sym.numel():
                cols = set(ca.jacobian(expr, sym).sparsity().get_col())
                out += [vr[(kind, c)] for c in sorted(cols)]
        return out

    xdot = ode.f(t, x, u, p)
    y = ode.g(t, x, u, p)
    runtime: dict[int, list[int]] = {}
    initial: dict[int, list[int]] = {}
    for v in variables:
        if v.kind == "state" and v.initial == "approx":  # from the initial equations
            initial[v.vr] = [vr[(kind, k)] for kind, sym in known[1:] for k in range(sym.numel())]
        if v.kind == "state" and v.causality == "output":
            runtime[v.vr] = [v.vr]
        elif v.kind in ("output", "derivative"):
            expr = y[output_rows[v.index]] if v.kind == "output" else xdot[v.index]
            runtime[v.vr] = depends(expr, {"state", "input"})
            initial[v.vr] = depends(expr, {"state", "input", "parameter"})
        elif v.kind == "calculated":
            expr = ode.dae.calculated[v.index].expression
            initial[v.vr] = [vr[("parameter", k)] for k in range(p.numel())
                             if ca.depends_on(expr, ode.dae.parameters[k].symbol)]
    return runtime, initial


# ------------------------------------------------------------------------------------ XML


def model_description_xml(ode: ExplicitODE, interface: FmuInterface, fmi_version: int,
                          identifier: str, token: str, source_files: list[str],
                          interfaces: tuple[str, ...] = ("cs", "me")) -> bytes:
    """modelDescription.xml for an FMI ``fmi_version`` (2 or 3) FMU offering ``interfaces``
    (Co-Simulation "cs", Model Exchange "me")."""
    if fmi_version not in (2, 3):
        raise ValueError(f"FMI version must be 2 or 3, not {fmi_version}")
    root = ET.Element("fmiModelDescription")
    root.set("fmiVersion", "2.0" if fmi_version == 2 else "3.0")
    root.set("modelName", ode.name)
    root.set("guid" if fmi_version == 2 else "instantiationToken", token)
    if ode.dae.description:
        root.set("description", ode.dae.description)
    root.set("generationTool", f"rehab-cosim {__version__} (pymoca + CasADi)")
    root.set("variableNamingConvention", "structured")
    if fmi_version == 2:
        root.set("numberOfEventIndicators", str(len(interface.of_kind("indicator"))))

    steps = bool(ode.generated.messages)  # assertions are checked after integrator steps
    if "me" in interfaces:  # the schemas order ModelExchange before CoSimulation
        _interface_element(root, "ModelExchange", fmi_version, identifier, source_files, steps)
    if "cs" in interfaces:
        _interface_element(root, "CoSimulation", fmi_version, identifier, source_files)

    _unit_definitions(root, interface)
    categories = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(categories, "Category", name=name, description=text)
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="20", tolerance="1e-06",
                  stepSize="0.001")
    if fmi_version == 2:
        _variables_fmi2(root, interface)
    else:
        _variables_fmi3(root, interface)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _interface_element(root: ET.Element, tag: str, fmi_version: int, identifier: str,
                       source_files: list[str], needs_steps: bool = False) -> None:
    element = ET.SubElement(root, tag, modelIdentifier=identifier)
    if fmi_version == 2:
        capabilities = dict(canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                            canNotUseMemoryManagementFunctions="true",
                            providesDirectionalDerivative="true")
    else:
        capabilities = dict(canGetAndSetFMUState="true", canSerializeFMUState="true",
                            providesDirectionalDerivatives="true")
    if tag == "ModelExchange":
        if fmi_version == 2:
            capabilities["completedIntegratorStepNotNeeded"] = "false" if needs_steps else "true"
        else:
            capabilities["needsCompletedIntegratorStep"] = "true" if needs_steps else "false"
    else:
        capabilities.update(canHandleVariableCommunicationStepSize="true", maxOutputDerivativeOrder="0")
        if fmi_version == 2:
            capabilities["canInterpolateInputs"] = "false"
        else:
            capabilities.update(hasEventMode="false", canReturnEarlyAfterIntermediateUpdate="false")
    for key, value in capabilities.items():
        element.set(key, value)
    if fmi_version == 2:
        files = ET.SubElement(element, "SourceFiles")
        for name in source_files:
            if name.endswith(".c"):
                ET.SubElement(files, "File", name=name)


def _unit_definitions(root: ET.Element, interface: FmuInterface) -> None:
    units = sorted({v.unit for v in interface.variables if v.unit})
    if not units:
        return
    defs = ET.SubElement(root, "UnitDefinitions")
    for name in units:
        unit = ET.SubElement(defs, "Unit", name=name)
        base = parse_unit(name)
        if base is not None:
            attrs = {k: str(e) for k, e in base.exponents.items()}
            if base.factor != 1.0:
                attrs["factor"] = repr(base.factor)
            ET.SubElement(unit, "BaseUnit", attrs)


def _common_attributes(v: FmuVariable) -> dict[str, str]:
    attrs = {"name": v.name, "valueReference": str(v.vr)}
    if v.description:
        attrs["description"] = v.description
    attrs["causality"] = v.causality
    attrs["variability"] = v.variability
    if v.initial:
        attrs["initial"] = v.initial
    return attrs


def _start(v: FmuVariable) -> str:
    return str(int(v.start)) if v.type == "Integer" else repr(float(v.start))


def _variables_fmi2(root: ET.Element, interface: FmuInterface) -> None:
    variables = ET.SubElement(root, "ModelVariables")
    index = {v.vr: k + 1 for k, v in enumerate(interface.variables)}  # 1-based positions
    for v in interface.variables:
        attrs = _common_attributes(v)
        sv = ET.SubElement(variables, "ScalarVariable", attrs)
        typed = ET.SubElement(sv, v.type)
        if v.start is not None:
            typed.set("start", _start(v))
        if v.unit:
            typed.set("unit", v.unit)
        if v.derivative_of is not None:
            typed.set("derivative", str(index[v.derivative_of]))

    def unknowns(parent: ET.Element, selected, initial: bool = False):
        for v in selected:
            deps = (interface.initial_dependencies if initial else interface.dependencies)[v.vr]
            ET.SubElement(parent, "Unknown", index=str(index[v.vr]),
                          dependencies=" ".join(str(index[d]) for d in deps))

    structure = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in interface.variables if v.causality == "output"]
    derivatives = interface.of_kind("derivative")
    if outputs:
        unknowns(ET.SubElement(structure, "Outputs"), outputs)
    if derivatives:
        unknowns(ET.SubElement(structure, "Derivatives"), derivatives)
    initial = _initial_unknowns(interface)
    if initial:
        unknowns(ET.SubElement(structure, "InitialUnknowns"), initial, initial=True)


def _variables_fmi3(root: ET.Element, interface: FmuInterface) -> None:
    variables = ET.SubElement(root, "ModelVariables")
    for v in interface.variables:
        attrs = _common_attributes(v)
        tag = "Float64" if v.type == "Real" else "Int32"
        if v.start is not None:
            attrs["start"] = _start(v)
        if v.unit:
            attrs["unit"] = v.unit
        if v.derivative_of is not None:
            attrs["derivative"] = str(v.derivative_of)
        ET.SubElement(variables, tag, attrs)

    structure = ET.SubElement(root, "ModelStructure")

    def unknown(tag: str, v: FmuVariable, deps: list[int]) -> None:
        ET.SubElement(structure, tag, valueReference=str(v.vr),
                      dependencies=" ".join(str(d) for d in deps))

    for v in interface.variables:
        if v.causality == "output":
            unknown("Output", v, interface.dependencies[v.vr])
    for v in interface.of_kind("derivative"):
        unknown("ContinuousStateDerivative", v, interface.dependencies[v.vr])
    for v in _initial_unknowns(interface):
        unknown("InitialUnknown", v, interface.initial_dependencies[v.vr])
    for v in interface.of_kind("indicator"):
        ET.SubElement(structure, "EventIndicator", valueReference=str(v.vr))


def _initial_unknowns(interface: FmuInterface) -> list[FmuVariable]:
    return [v for v in interface.variables
            if v.initial == "calculated" and v.kind in ("output", "derivative", "calculated")
            or v.initial == "approx" and v.kind == "state"]
