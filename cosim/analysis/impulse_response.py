"""Linearise a Co-Simulation FMU from its impulse responses: the discrete-time (A, B, C, D) a
master sees at its communication step.

A CS FMU exposes neither its states nor their derivatives, only steps. So, at the operating
point (the state right after initialisation, inputs ``u``), each input in turn is raised and
lowered by h = FD_STEP (1 + |u_j|) for the first communication step only (held over it, as a
master holds an input), the outputs are read after every step, and the central difference of
the two runs is that input's column of the Markov parameters h_0 = D, h_k = C A^(k-1) B of the
sampled system (the run is restarted from the initial state for each: ``Plant.reset``, by FMU
state get/set where the FMU offers it, else by reset and re-initialisation).

The state-space model is then the Eigensystem Realisation Algorithm's (Ho & Kalman 1966; Juang
& Pappa 1985): the SVD of the Hankel matrix of the Markov parameters, truncated where its
singular values fall below ``tol`` times the largest (the numerical order; the differences are
exact to about 1e-10 relative, so 1e-7 keeps every real mode), and of those, the ones before
the largest relative drop (an embedded solver's error leaves a floor at about its tolerance:
:func:`numerical_order`). The states are the balanced
ones of that realisation, not the model's own: compare two such models by their Markov
parameters or frequency responses, or by a similarity transform.

For a plant away from equilibrium at the operating point the responses are those of the
linearisation along its unforced motion over the ``samples`` steps, not at a point.
"""

from __future__ import annotations

import control
import numpy as np

from ..plant import Plant, PlantError, PortMap

__all__ = ["impulse_responses", "era", "numerical_order", "linearize_cs"]

FD_STEP = 1e-6
"""Relative size of the input pulses: h = FD_STEP (1 + |u|)."""


def impulse_responses(fmu, inputs: list[str], outputs: list[str], step: float, samples: int,
                      u=None, t: float = 0.0) -> np.ndarray:
    """Markov parameters h_0 .. h_samples, shape (samples + 1, outputs, inputs), of the CS FMU
    sampled at ``step`` from its initial state with inputs held at ``u`` (default: their
    start values)."""
    plant = Plant(fmu, PortMap(inputs={"u": inputs}, outputs={"y": outputs}), interface="cs")
    plant.start_time = float(t)
    plant.open()
    try:
        u0 = _operating_inputs(plant, inputs, u)
        columns = []
        for j in range(len(inputs)):
            pulse = FD_STEP * (1 + abs(u0[j]))
            runs = []
            for sign in (1.0, -1.0):
                first = u0.copy()
                first[j] += sign * pulse
                runs.append(_run(plant, first, u0, step, samples, t))
            columns.append((runs[0] - runs[1]) / (2 * pulse))
    finally:
        plant.close()
    return np.stack(columns, axis=-1)


def _operating_inputs(plant: Plant, inputs: list[str], u) -> np.ndarray:
    if u is None:
        starts = [plant._vars[n].start for n in inputs]
        return np.array([float(s) if s is not None else 0.0 for s in starts])
    u0 = np.atleast_1d(np.asarray(u, float))
    if u0.size != len(inputs):
        raise PlantError(f"{u0.size} input values for {len(inputs)} inputs")
    return u0.copy()


def _run(plant: Plant, first: np.ndarray, rest: np.ndarray, step: float, samples: int,
         t0: float) -> np.ndarray:
    """Outputs y(t0 + k step), k = 0..samples, with ``first`` held over the first step and
    ``rest`` after it, from the initial state."""
    plant.reset()
    y = np.empty((samples + 1, plant.outputs["y"]))
    for k in range(samples + 1):
        t = t0 + k * step
        plant.input_ports["u"][:] = first if k == 0 else rest
        plant.write_inputs(t)
        plant.read_outputs(t)
        y[k] = plant.output_ports["y"]
        if k < samples:
            plant.do_step(t, step)
    return y


def era(h: np.ndarray, dt: float, order: int | None = None, tol: float = 1e-7) -> control.StateSpace:
    """A minimal discrete-time realisation of Markov parameters ``h`` (samples, p, m) by the
    Eigensystem Realisation Algorithm; ``order`` None: :func:`numerical_order` at ``tol``.
    The singular values are on ``.hankel_singular_values``; the first one dropped, which
    bounds the error of the realisation's Markov parameters, on ``.markov_error``."""
    h = np.asarray(h, float)
    n, p, m = h.shape
    rows = (n - 1) // 2
    if rows < 1:
        raise ValueError("ERA needs at least three Markov parameters")
    H0 = np.block([[h[1 + i + j] for j in range(rows)] for i in range(rows)])
    H1 = np.block([[h[2 + i + j] for j in range(rows)] for i in range(rows)])
    U, s, Vt = np.linalg.svd(H0)
    if order is None:
        order = numerical_order(s, tol)
    if order == 0:
        sys = control.ss([], [], [], h[0], dt)
    else:
        root = np.sqrt(s[:order])
        Ur, Vr = U[:, :order] * root, Vt[:order].T * root
        A = (U[:, :order] / root).T @ H1 @ (Vt[:order].T / root)
        sys = control.ss(A, Vr[:m].T, Ur[:p], h[0], dt)
    sys.hankel_singular_values = s
    sys.markov_error = float(s[order]) if order < len(s) else 0.0  # bounds |h_k - realised h_k|
    return sys


def numerical_order(s: np.ndarray, tol: float = 1e-7) -> int:
    """The order the Hankel singular values ``s`` (descending) show: of those above ``tol``
    times the largest, the ones before the largest relative drop (the next below ``tol``
    counts as the last drop). An exactly sampled model drops to round-off (~1e-10) after its
    modes; an FMU whose embedded solver controls its error leaves a slowly falling floor at
    about its tolerance instead (OpenModelica's CS Mass_Damper: 1, 0.997, then 2e-5, 1.9e-5,
    ... 385 values above 1e-7), which is error, not modes."""
    s = np.asarray(s, float)
    if not s.size or not s[0] > 0:
        return 0
    above = int(np.sum(s > tol * s[0]))
    if above == len(s):
        return above
    drops = s[:above] / np.maximum(s[1:above + 1], 1e-300 * s[0])
    return int(np.argmax(drops)) + 1


def linearize_cs(fmu, inputs: list[str], outputs: list[str], step: float, samples: int = 200,
                 u=None, t: float = 0.0, order: int | None = None) -> control.StateSpace:
    """The CS FMU's sampled linear model at ``step``: impulse responses over ``samples`` steps,
    realised by ERA (its order: ``order``, or :func:`numerical_order`)."""
    if not step or step <= 0:
        raise PlantError("a Co-Simulation FMU is linearised at a communication step: give step > 0")
    h = impulse_responses(fmu, inputs, outputs, step, samples, u, t)
    sys = era(h, step, order)
    sys.markov_parameters = h
    return sys
