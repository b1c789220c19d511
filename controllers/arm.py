"""Arm-model-based blocks for study B: gravity compensation, the resistance controller and
the null-space posture hold of the redundant WAM.

All use the compiled arm model (the same Modelica source as the FMU): the gravity torque
G(q) = -M(q) q''(q, 0, u = 0) and the end-effector Jacobian transpose J(q)' = M(q) d q''/d F,
with M(q) = (d q''/d u)^-1, and the hand position p(q) (the model's output), built once
as CasADi functions of q.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from numba import njit

from cosim.blocks import Block
from cosim.compiled import CompiledFunction
from cosim.kernels import Kernel, call_compiled, compiled_kernel, port

__all__ = ["ArmModel", "ForcePerturbation", "GravityCompensation", "NullSpaceHold", "ResistanceController"]


class ArmModel:
    """G(q), J(q)', its null-space projection and p(q) of an arm ExplicitODE with inputs
    u[n], tau_ext[n], F_ext[3] and outputs p[3]."""

    def __init__(self, ode, parameters=None, n: int = 4):
        self.n = n
        p = ode.parameters() if parameters is None else np.asarray(parameters, float)
        index = {name: k for k, name in enumerate(ode.input_names)}
        u_idx = [index[f"u[{i + 1}]"] for i in range(n)]
        f_idx = [index[f"F_ext[{k + 1}]"] for k in range(3)]
        q = ca.SX.sym("q", n)
        inputs = ca.SX.sym("inputs", len(ode.input_names))
        qdd = ode.f(0.0, ca.vertcat(q, ca.DM.zeros(n)), inputs, p)[n:]
        zero = ca.DM.zeros(len(ode.input_names))
        inv_m = ca.substitute(ca.jacobian(qdd, inputs[u_idx]), inputs, zero)
        M = ca.inv(inv_m)
        gravity = -M @ ca.substitute(qdd, inputs, zero)
        jacobian_t = M @ ca.substitute(ca.jacobian(qdd, inputs[f_idx]), inputs, zero)
        projection = ca.DM.eye(n) - jacobian_t @ ca.solve(jacobian_t.T @ jacobian_t, jacobian_t.T)
        # One function for all terms, evaluated once per sample however many blocks ask,
        # compiled to C (cosim.compiled: the same numbers, ~30 times faster per call).
        terms = ca.Function("arm_terms", [q], [ca.densify(ca.vertcat(gravity, ca.vec(jacobian_t.T),
                                                                     ca.vec(projection.T)))])
        self._terms_function = terms
        self._terms = CompiledFunction(terms)
        self._cached = (None, None)
        p_idx = [ode.output_names.index(f"p[{k + 1}]") for k in range(3)]
        hand = ode.g(0.0, ca.vertcat(q, ca.DM.zeros(n)), zero, p)[p_idx]
        self._hand = ca.Function("hand", [q], [hand])

    def _at(self, q):
        key = np.asarray(q, float).tobytes()
        if self._cached[0] != key:
            flat = self._terms(q)[0].copy()
            n = self.n
            self._cached = (key, (flat[:n], flat[n:4 * n].reshape(n, 3), flat[4 * n:].reshape(n, n)))
        return self._cached[1]

    def gravity(self, q) -> np.ndarray:
        """Torque that holds the arm still at q."""
        return self._at(q)[0].ravel()

    def jacobian_transpose(self, q) -> np.ndarray:
        """J(q)': hand force (base frame) to joint torque."""
        return self._at(q)[1]

    def null_space_projection(self, q) -> np.ndarray:
        """I - J' (J J')^-1 J: removes the torques that make a static hand force."""
        return self._at(q)[2]

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q's buffer, the terms' buffer, the calls) of the compiled terms, for a block's
        kernel (cosim.kernels.call_compiled): the same function on the same buffers."""
        (q,), (terms,) = self._terms.buffers
        return q, terms, self._terms.kernel_calls()

    def hand_position(self, q) -> np.ndarray:
        return np.asarray(self._hand(q)).ravel()

    def inverse_kinematics(self, target, q_guess, fixed: int | None = None) -> np.ndarray:
        """Joint angles that put the hand at ``target``, near ``q_guess``; joint ``fixed``
        (0-based, e.g. the redundant one) keeps its guessed angle. Raises if unreachable."""
        from scipy.optimize import least_squares

        q_guess = np.asarray(q_guess, float)
        free = [i for i in range(self.n) if i != fixed]

        def residual(z):
            q = q_guess.copy()
            q[free] = z
            return self.hand_position(q) - target

        fit = least_squares(residual, q_guess[free], xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if np.linalg.norm(fit.fun) > 1e-9:
            raise ValueError(f"hand target {np.round(target, 4).tolist()} m is out of reach "
                             f"(closest {np.linalg.norm(fit.fun):.3g} m away)")
        q = q_guess.copy()
        q[free] = fit.x
        return q


class GravityCompensation(Block):
    """u = fraction G(q): full (1), none (0) or partial compensation of the arm's weight."""

    def __init__(self, arm: ArmModel, fraction: float, sample_time: float):
        super().__init__(inputs={"q": arm.n}, outputs={"u": arm.n}, sample_time=sample_time)
        self.arm, self.fraction = arm, float(fraction)

    def update(self, t, inputs):
        return {"u": self.fraction * self.arm.gravity(inputs["q"])}

    def kernel(self):
        return Kernel(_GRAVITY, (*self.arm.kernel_arrays(), np.array([self.fraction])))


class ResistanceController(Block):
    """Sets the magnitude ``f_res`` of the resistance the WAM renders against the hand's
    motion, F_res = -f_res v / sqrt(|v|^2 + v_smooth^2) (the WAM4DOF model's servo-loop
    resistance, smooth through rest).

    ``f_res`` is the commanded ``f_cmd``, scaled down when at the present velocity direction
    some joint would need more than its share ``tau_limit`` of the torque, J(q)' F_res.
    Inputs ``q``, ``v`` (end-effector velocity) and ``f_cmd`` (N); outputs ``f_res`` and
    ``F``, the force that is rendered at this sample."""

    def __init__(self, arm: ArmModel, sample_time: float, v_smooth: float = 0.01, tau_limit=None):
        super().__init__(inputs={"q": arm.n, "v": 3, "f_cmd": 1}, outputs={"f_res": 1, "F": 3},
                         sample_time=sample_time)
        if not v_smooth > 0:
            raise ValueError("v_smooth must be positive")
        self.arm, self.v_smooth = arm, float(v_smooth)
        self.tau_limit = None if tau_limit is None else np.broadcast_to(np.asarray(tau_limit, float), (arm.n,))
        if self.tau_limit is not None and not np.all(self.tau_limit > 0):
            raise ValueError(f"tau_limit must be positive, not {self.tau_limit}")
        self._limited = np.zeros(1)  # (an array: the compiled kernel counts in it too)

    @property
    def limited(self) -> int:
        """Samples of the running trial at which the force was scaled down."""
        return int(self._limited[0])

    def reset(self) -> None:
        self._limited[:] = 0

    def force(self, f_res: float, v) -> np.ndarray:
        """The rendered resistance for magnitude ``f_res`` at hand velocity ``v``."""
        return -f_res * np.asarray(v) / math.sqrt(np.dot(v, v) + self.v_smooth ** 2)

    def update(self, t, inputs):
        f_res = max(float(inputs["f_cmd"][0]), 0.0)
        v = np.asarray(inputs["v"], dtype=float)
        if self.tau_limit is None:
            return {"f_res": np.array([f_res]), "F": self.force(f_res, v)}
        f_res, force, limited = _limited_resistance(f_res, v, self.v_smooth ** 2,
                                                    self.arm.jacobian_transpose(inputs["q"]), self.tau_limit)
        self._limited += limited
        return {"f_res": np.array([f_res]), "F": force}

    def kernel(self):
        if self.tau_limit is None:
            return None
        return Kernel(_RESISTANCE, (*self.arm.kernel_arrays(), np.ascontiguousarray(self.tau_limit),
                                    np.array([self.v_smooth ** 2]), self._limited))


class NullSpaceHold(Block):
    """Holds the posture of a redundant arm without pushing the hand:

        u = (I - J' J'^+) (K_p (q_0 - q) - K_d qd)

    The projection removes every torque that would make a static force at the hand, so only
    the redundant motion (the WAM's elbow swivel) is held (redundancy resolution, Khatib
    1987). Inputs ``q``, ``qd``; output ``u``."""

    def __init__(self, arm: ArmModel, q0, kp: float, kd: float, sample_time: float):
        super().__init__(inputs={"q": arm.n, "qd": arm.n}, outputs={"u": arm.n}, sample_time=sample_time)
        self.arm, self.q0, self.kp, self.kd = arm, np.asarray(q0, float), float(kp), float(kd)

    def update(self, t, inputs):
        q, qd = np.asarray(inputs["q"], dtype=float), np.asarray(inputs["qd"], dtype=float)
        return {"u": _held(self.arm.null_space_projection(q), self.q0, q, qd, self.kp, self.kd)}

    def kernel(self):
        return Kernel(_HOLD, (*self.arm.kernel_arrays(), self.q0, np.array([self.kp, self.kd])))


class ForcePerturbation(Block):
    """A small multisine hand force, u = J(q)' F_p(t), that excites the limb so that its
    impedance is identifiable (stochastic-perturbation identification: Perreault et al. 2001).
    Each axis sums sines at 2-8 Hz with seeded phases, RMS ``amplitude`` N. Input ``q``;
    outputs ``u`` and ``F``."""

    FREQUENCIES = np.array([2.1, 3.3, 4.7, 6.1, 7.9])

    def __init__(self, arm: ArmModel, amplitude: float, sample_time: float, seed: int = 0):
        super().__init__(inputs={"q": arm.n}, outputs={"u": arm.n, "F": 3}, sample_time=sample_time)
        if amplitude < 0:
            raise ValueError(f"amplitude must be >= 0, not {amplitude}")
        self.arm, self.amplitude = arm, float(amplitude)
        self.phases = np.random.default_rng(seed).uniform(0, 2 * np.pi, (3, self.FREQUENCIES.size))

    def force(self, t: float) -> np.ndarray:
        waves = np.sin(2 * np.pi * self.FREQUENCIES * t + self.phases).sum(axis=1)
        return self.amplitude * waves / np.sqrt(self.FREQUENCIES.size / 2)

    def update(self, t, inputs):
        if not self.amplitude:  # off: nothing to compute (J' 0 = 0)
            return {"u": np.zeros(self.arm.n), "F": np.zeros(3)}
        force = self.force(t)
        return {"u": self.arm.jacobian_transpose(inputs["q"]) @ force, "F": force}

    def kernel(self):
        """(Off only: the multisine runs in Python.)"""
        return None if self.amplitude else Kernel(_NO_PERTURBATION)


@njit(cache=True)
def _limited_resistance(f_res, v, v_smooth_squared, jacobian_t, tau_limit):
    """(f_res, F, whether scaled down) of ResistanceController.update with a torque limit.
    (Compiled: a dozen numpy calls a sample cost more than the arithmetic; the product
    goes to the same BLAS routine as numpy's.)"""
    force = -f_res * v / math.sqrt(np.dot(v, v) + v_smooth_squared)
    worst = np.max(np.abs(jacobian_t @ force) / tau_limit)
    if worst > 1:
        return f_res / worst, force / worst, True
    return f_res, force, False


@njit(cache=True)
def _held(projection, q0, q, qd, kp, kd):
    """NullSpaceHold's torque. (Compiled, as _limited_resistance.)"""
    return projection @ (kp * (q0 - q) - kd * qd)


# The kernels (cosim.kernels) of the blocks above: the arm terms evaluated by the same
# compiled function on the same buffers, then what each update computes, in its order.

@njit(inline="always")
def _terms_at(q, q_in, calls):
    """Evaluate the arm terms at q into their buffer, as ArmModel._at does; 0 if it succeeded
    (else the kernel hands the sample to update, which raises the error)."""
    q_in[:] = q
    return call_compiled(calls)


def _gravity(t, k, ports, sizes):
    """GravityCompensation: ports q, u; the terms' q, terms and calls, (fraction)."""
    q, u = port(ports, sizes, 0), port(ports, sizes, 1)
    q_in, terms, calls = port(ports, sizes, 2), port(ports, sizes, 3), port(ports, sizes, 4)
    fraction = port(ports, sizes, 5)
    if _terms_at(q, q_in, calls):
        return 1
    for i in range(u.size):
        u[i] = fraction[0] * terms[i]
    return 0


def _resistance(t, k, ports, sizes):
    """ResistanceController with a torque limit: ports q, v, f_cmd, f_res, F; the terms' q,
    terms and calls, tau_limit, (v_smooth^2), the limited-sample count."""
    q, v, f_cmd, f_res, force = (
        port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2),
        port(ports, sizes, 3), port(ports, sizes, 4))
    q_in, terms, calls = port(ports, sizes, 5), port(ports, sizes, 6), port(ports, sizes, 7)
    tau_limit, v_smooth_squared = port(ports, sizes, 8), port(ports, sizes, 9)
    limited = port(ports, sizes, 10)
    if _terms_at(q, q_in, calls):
        return 1
    n = q.size
    jacobian_t = np.ascontiguousarray(terms[n:4 * n]).reshape((n, 3))
    command = f_cmd[0] if not 0.0 > f_cmd[0] else 0.0  # (Python's max(f_cmd, 0.0))
    magnitude, rendered, scaled = _limited_resistance(command, v, v_smooth_squared[0], jacobian_t, tau_limit)
    f_res[0] = magnitude
    force[:] = rendered
    limited[0] += scaled
    return 0


def _hold(t, k, ports, sizes):
    """NullSpaceHold: ports q, qd, u; the terms' q, terms and calls, q0, (kp, kd)."""
    q, qd, u = port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2)
    q_in, terms, calls = port(ports, sizes, 3), port(ports, sizes, 4), port(ports, sizes, 5)
    q0, gains = port(ports, sizes, 6), port(ports, sizes, 7)
    if _terms_at(q, q_in, calls):
        return 1
    n = q.size
    projection = np.ascontiguousarray(terms[4 * n:]).reshape((n, n))
    u[:] = _held(projection, q0, q, qd, gains[0], gains[1])
    return 0


def _no_perturbation(t, k, ports, sizes):
    """ForcePerturbation when off: ports q, u, F."""
    u, force = port(ports, sizes, 1), port(ports, sizes, 2)
    u[:] = 0.0
    force[:] = 0.0
    return 0


_GRAVITY, _RESISTANCE, _HOLD, _NO_PERTURBATION = (
    compiled_kernel(f) for f in (_gravity, _resistance, _hold, _no_perturbation))
