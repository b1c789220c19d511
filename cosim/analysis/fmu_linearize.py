"""Linearise any Model Exchange FMU: A, B, C, D at an operating point, as a python-control system.

``linearize_fmu(fmu, inputs, outputs, t=0, x=None, u=None)`` instantiates the FMU through its
Model Exchange interface, initialises it, sets the operating point (time, continuous states,
inputs) and takes the Jacobians of the state derivatives and of the outputs with respect to
the states and inputs:

- from the FMU's **directional derivatives** (one call per column) when it provides them
  (``providesDirectionalDerivative(s)``; ours do, from CasADi's AD);
- else by **central differences** of ``getDerivatives`` / the outputs, with step
  1e-6 (1 + |v|) for a state or input of value v: about the cube root of the double
  precision, where truncation (h²) and round-off (eps / h) errors balance to ~1e-11 relative.

The method and step are in the result's ``linearization`` attribute.

A Co-Simulation-only FMU (or ``interface="cs"``) has no derivatives to differentiate: it is
linearised at its communication ``step`` from impulse responses, realised by ERA, as the
discrete-time system a master sees (:mod:`cosim.analysis.impulse_response`), from the state
right after initialisation.

Example
-------
>>> sys = linearize_fmu("fmus/fmi2/Exoskeleton5DOF.fmu", ["u[1:5]"], ["q[1:5]"])  # doctest: +SKIP
>>> sys.nstates, sys.ninputs, sys.noutputs                                          # doctest: +SKIP
(10, 5, 5)
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree

import control
import numpy as np
from fmpy import read_model_description

from ..errors import close_matches
from ..plant import Plant, PlantError, PortMap, expand_names
from .impulse_response import linearize_cs

__all__ = ["linearize_fmu", "fmu_jacobians", "LinearizationError", "FD_STEP"]

FD_STEP = 1e-6
"""Relative step of the central differences: h = FD_STEP (1 + |v|)."""


class LinearizationError(ValueError):
    """The FMU cannot be linearised as asked (no Model Exchange, unknown variable, ...)."""


def linearize_fmu(fmu: str | Path, inputs, outputs, t: float = 0.0, x=None, u=None,
                  method: str = "auto", interface: str = "auto", step: float | None = None,
                  samples: int = 200) -> control.StateSpace:
    """Continuous-time (A, B, C, D) of ``fmu`` at time ``t``, states ``x`` (default: those
    after initialisation) and input values ``u`` (default: their start values).
    ``inputs``/``outputs``: FMU variable names (``"u[1:5]"`` expands). ``method``: "auto"
    (directional derivatives if provided, else differences), "directional" or "differences".
    ``interface``: "me", "cs" or "auto" (ME when the FMU has it). Through CS the result is
    the discrete-time system at the communication ``step``, from ``samples`` steps of
    impulse response, at the initial state (``x`` must be None)."""
    if interface not in ("auto", "me", "cs"):
        raise LinearizationError(f"interface must be auto, me or cs, not {interface!r}")
    if interface == "cs" or (interface == "auto" and not _has_model_exchange(fmu)):
        return _linearize_cs(fmu, inputs, outputs, t, x, u, step, samples)
    A, B, C, D, info = fmu_jacobians(fmu, inputs, outputs, t, x, u, method)
    if not info["inputs"]:
        raise LinearizationError("python-control cannot represent a system without inputs: "
                                 "name at least one input (fmu_jacobians gives A and C alone)")
    sys = control.ss(A, B, C, D, states=info["states"], inputs=info["inputs"], outputs=info["outputs"])
    sys.linearization = {k: info[k] for k in ("method", "step", "t")}
    return sys


def _has_model_exchange(fmu) -> bool:
    try:
        return read_model_description(str(fmu)).modelExchange is not None
    except Exception as exc:
        raise LinearizationError(f"{fmu} is not a readable FMU: {exc}") from None


def _linearize_cs(fmu, inputs, outputs, t, x, u, step, samples) -> control.StateSpace:
    path = Path(fmu)
    if x is not None:
        raise LinearizationError(f"{path.name}: through Co-Simulation the operating point is "
                                 "the state after initialisation; set it with start values "
                                 "or parameters, not x")
    if step is None or not step > 0:
        raise LinearizationError(f"{path.name}: a Co-Simulation FMU is linearised at a "
                                 "communication step: give step=")
    inputs, outputs = _names(inputs), _names(outputs)
    if not inputs:
        raise LinearizationError("name at least one input")
    try:
        sys = linearize_cs(path, inputs, outputs, step, samples, u, t)
    except PlantError as exc:
        raise LinearizationError(str(exc)) from None
    identified = sys
    sys = control.ss(sys.A, sys.B, sys.C, sys.D, step, inputs=inputs, outputs=outputs)
    sys.markov_error = identified.markov_error
    sys.linearization = {"method": "impulse responses (central differences) + ERA",
                         "step": FD_STEP, "t": float(t), "samples": samples}
    return sys


def _names(spec) -> list[str]:
    return [n for s in ([spec] if isinstance(spec, str) else spec) for n in expand_names(s)]


def fmu_jacobians(fmu: str | Path, inputs, outputs, t: float = 0.0, x=None, u=None,
                  method: str = "auto"):
    """(A, B, C, D, info) as numpy arrays; ``info``: states, inputs, outputs, method, step, t."""
    if method not in ("auto", "directional", "differences"):
        raise LinearizationError(f"method must be auto, directional or differences, not {method!r}")
    path = Path(fmu)
    try:
        plant = Plant(path, PortMap(), name="linearize", interface="me")
    except PlantError as exc:
        raise LinearizationError(f"{exc} (a Co-Simulation-only FMU gives no derivatives: "
                                 "linearize_fmu linearises it at a communication step)") from None
    md = plant.md
    inputs, outputs = _names(inputs), _names(outputs)
    by_name = {v.name: v for v in md.modelVariables}
    for name in [*inputs, *outputs]:
        if name not in by_name:
            close = close_matches(name, by_name)
            hint = f"; close matches: {', '.join(close)}" if close else ""
            raise LinearizationError(f"{path.name} has no variable {name!r}{hint}")
    states = [d.variable.derivative for d in md.derivatives]
    provided = _provides_directional_derivatives(path, md)
    if method == "directional" and not provided:
        raise LinearizationError(f"{path.name} does not provide directional derivatives")
    use_ad = provided and method != "differences"
    with _Instance(plant) as fmu_:
        fmu_.operating_point(t, x, {n: value for n, value in zip(inputs, _values(u, len(inputs)))})
        known = [s.valueReference for s in states] + [by_name[n].valueReference for n in inputs]
        unknown = [d.variable.valueReference for d in md.derivatives] + \
                  [by_name[n].valueReference for n in outputs]
        jacobian = fmu_.jacobian_ad(unknown, known) if use_ad else fmu_.jacobian_fd(unknown, known, len(states))
    nx = len(states)
    info = {"states": [s.name for s in states], "inputs": inputs, "outputs": outputs,
            "method": "directional derivatives" if use_ad else "central differences",
            "step": None if use_ad else FD_STEP, "t": float(t)}
    return jacobian[:nx, :nx], jacobian[:nx, nx:], jacobian[nx:, :nx], jacobian[nx:, nx:], info


def _provides_directional_derivatives(path: Path, md) -> bool:
    """The ModelExchange capability flag. fmpy 0.3 reads FMI 2's providesDirectionalDerivative
    but not FMI 3's providesDirectionalDerivatives (it reports False): read that one here."""
    if md.fmiVersion.startswith("2"):
        return bool(md.modelExchange.providesDirectionalDerivative)
    with zipfile.ZipFile(path) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    element = root.find("ModelExchange")
    return element is not None and element.get("providesDirectionalDerivatives") == "true"


def _values(u, n: int):
    if u is None:
        return [None] * n
    values = np.atleast_1d(np.asarray(u, float))
    if values.size != n:
        raise LinearizationError(f"{values.size} input values for {n} inputs")
    return values


class _Instance:
    """The plant's ME instance, opened (initialised, in Continuous-Time Mode) for the
    duration of a ``with`` block."""

    def __init__(self, plant: Plant):
        self.plant, self.md, self.version = plant, plant.md, plant.version
        self.nx = len(plant.md.derivatives)

    def __enter__(self):
        self.plant.open()
        self.fmu = self.plant.instance
        return self

    def __exit__(self, *exc):
        self.plant.close()

    def _get(self, refs):
        return np.array(self.fmu.getReal(refs) if self.version == 2 else self.fmu.getFloat64(refs))

    def _set(self, refs, values):
        (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)(refs, list(map(float, values)))

    def states(self) -> np.ndarray:
        x = np.zeros(max(self.nx, 1))
        self.fmu.getContinuousStates(np.ctypeslib.as_ctypes(x), self.nx)
        return x[:self.nx]

    def set_states(self, x) -> None:
        x = np.ascontiguousarray(x, dtype=float)
        self.fmu.setContinuousStates(np.ctypeslib.as_ctypes(x.copy()), self.nx)

    def operating_point(self, t: float, x, inputs: dict) -> None:
        self.fmu.setTime(float(t))
        if x is not None:
            x = np.asarray(x, float)
            if x.size != self.nx:
                raise LinearizationError(f"{x.size} state values for {self.nx} states")
            self.set_states(x)
        given = {n: v for n, v in inputs.items() if v is not None}
        if given:
            refs = [next(v.valueReference for v in self.md.modelVariables if v.name == n) for n in given]
            self._set(refs, given.values())

    def jacobian_ad(self, unknown, known) -> np.ndarray:
        columns = [self.fmu.getDirectionalDerivative(unknown, [ref], [1.0]) for ref in known]
        return np.array(columns, dtype=float).T

    def jacobian_fd(self, unknown, known, nx: int) -> np.ndarray:
        """Central differences: states through setContinuousStates, inputs through setReal."""
        x0 = self.states()
        input_refs = known[nx:]
        u0 = self._get(input_refs) if input_refs else np.zeros(0)
        columns = []
        for j in range(len(known)):
            base = x0[j] if j < nx else u0[j - nx]
            h = FD_STEP * (1 + abs(base))
            sides = []
            for sign in (1, -1):
                if j < nx:
                    x = x0.copy()
                    x[j] += sign * h
                    self.set_states(x)
                else:
                    u = u0.copy()
                    u[j - nx] += sign * h
                    self._set(input_refs, u)
                sides.append(self._get(unknown))
            self.set_states(x0)
            if input_refs:
                self._set(input_refs, u0)
            columns.append((sides[0] - sides[1]) / (2 * h))
        return np.array(columns).T
