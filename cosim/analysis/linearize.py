"""Linearisation of a compiled model: A, B, C, D from CasADi's AD, as python-control systems.

``linearize`` gives the continuous-time system at an operating point; ``discretize`` the
exact zero-order-hold equivalent at a sample time (matrix exponential); ``along`` the
linear time-varying sequence along a recorded trajectory; ``joint`` the decoupled SISO
system of one joint of an arm (its angle and rate, its torque, its angle as output).

Example
-------
>>> from cosim.modelica import load, library_path
>>> from cosim.causalize import causalize
>>> ode = causalize(load(library_path(), "Exoskeleton5DOF"))
>>> lin = Linearizer(ode)
>>> sys_c = lin.linearize(x=[0.3] * 5 + [0] * 5, u=[0] * 10)
>>> sys_c.nstates, sys_c.ninputs, sys_c.noutputs
(10, 10, 10)
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np
from scipy.linalg import expm

__all__ = ["Linearizer", "discretize", "joint"]


class Linearizer:
    """Jacobians of x' = f(t, x, u, p), y = g(t, x, u, p) of an ExplicitODE."""

    def __init__(self, ode, parameters: np.ndarray | None = None):
        self.ode = ode
        self.p = ode.parameters() if parameters is None else np.asarray(parameters, float)
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", len(ode.state_names))
        u = ca.SX.sym("u", len(ode.input_names))
        p = ca.SX.sym("p", len(ode.parameter_names))
        f, g = ode.f(t, x, u, p), ode.g(t, x, u, p)
        self._terms = {"f": f, "A": ca.jacobian(f, x), "B": ca.jacobian(f, u),
                       "C": ca.jacobian(g, x), "D": ca.jacobian(g, u)}
        self._symbols = [t, x, u, p]
        self._mapped = {}
        self._jac = ca.Function("jacobians", [t, x, u, p], [ca.jacobian(f, x), ca.jacobian(f, u),
                                                      ca.jacobian(g, x), ca.jacobian(g, u)])

    def matrices(self, x, u, t: float = 0.0):
        A, B, C, D = (np.array(m) for m in self._jac(t, x, u, self.p))
        return A, B, C, D

    def linearize(self, x, u, t: float = 0.0) -> control.StateSpace:
        """Continuous-time linearisation at (t, x, u)."""
        A, B, C, D = self.matrices(x, u, t)
        ode = self.ode
        return control.ss(A, B, C, D, states=ode.state_names, inputs=ode.input_names,
                          outputs=ode.output_names)

    def matrices_along(self, times, xs, us, which: str = "ABCD") -> tuple[np.ndarray, ...]:
        """The terms named in ``which`` ("f" the derivatives, "A", "B", "C", "D") at every
        (t, x, u) of a trajectory, stacked on a leading sample axis (one vectorised CasADi
        evaluation on two threads; the mapped function is kept for the next call)."""
        k = len(times)
        if (which, k) not in self._mapped:
            function = ca.Function(f"terms_{which}", self._symbols, [self._terms[w] for w in which])
            self._mapped[which, k] = function.map(k, "thread", 2)
        out = self._mapped[which, k](np.asarray(times, float)[None, :], np.asarray(xs, float).T,
                                     np.asarray(us, float).T, np.repeat(self.p[:, None], k, axis=1))
        out = out if isinstance(out, (list, tuple)) else [out]
        return tuple(np.array(m).reshape(m.shape[0], k, -1).transpose(1, 0, 2) for m in out)

    def along(self, times, xs, us, dt: float) -> list[control.StateSpace]:
        """Exact ZOH discretisations along a trajectory (one system per sample: LTV)."""
        return [discretize(self.linearize(x, u, t), dt) for t, x, u in zip(times, xs, us)]


def discretize_along(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH of stacked (samples, n, n) and (samples, n, m) matrices, as :func:`discretize`."""
    n, m = A.shape[1], B.shape[2]
    augmented = np.zeros((len(A), n + m, n + m))
    augmented[:, :n, :n], augmented[:, :n, n:] = A * dt, B * dt
    phi = expm(augmented)
    return phi[:, :n, :n], phi[:, :n, n:]


def discretize(sys_c: control.StateSpace, dt: float) -> control.StateSpace:
    """Exact zero-order-hold discretisation (matrix exponential of the augmented matrix)."""
    return control.c2d(sys_c, dt, method="zoh")


def joint(sys: control.StateSpace, j: int, n: int) -> control.StateSpace:
    """The decoupled SISO system of joint ``j`` (0-based) of an n-joint arm with states
    (q, qd), inputs starting with the n torques and outputs starting with the n angles."""
    states = [j, n + j]
    A = sys.A[np.ix_(states, states)]
    B = sys.B[np.ix_(states, [j])]
    C = sys.C[np.ix_([j], states)]
    D = sys.D[np.ix_([j], [j])]
    return control.ss(A, B, C, D, sys.dt) if sys.isdtime() else control.ss(A, B, C, D)
