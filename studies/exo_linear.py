"""Study A's linear models: the exoskeleton linearised at a posture (the mean of the desired
trajectory) or along a trajectory, discretised, and closed by a learning law's feedback
terms — what the convergence report analyses and the norm-optimal law is designed from.
(``config`` is study A's StudyConfig; the trajectory comes from the caller, so this module
does not import the study.)

The model is the same Modelica source as the FMUs, with the study's drive inertia,
linearised at the mean posture (holding torque = gravity) and discretised with an exact ZOH
at the study's step. A law's feedback C(z) is taken from the study's own blocks
(``ILC.linear_law``, ``VelocityEstimator.transfer_function``), not re-typed.
"""

from __future__ import annotations

from functools import lru_cache

import control
import numpy as np

from cosim.analysis.linearize import Linearizer, discretize, discretize_along, joint
from cosim.causalize import causalize
from cosim.modelica import library_path, load

__all__ = ["arm_model", "joint_plants", "learning_operator", "learning_operators", "closed_loop",
           "arm_along", "closed_loop_along"]


N = 5


def _linearizer(config):
    return _arm_linearizer(float(config.drive_inertia))


@lru_cache(maxsize=4)
def _arm_linearizer(drive_inertia: float):
    """The arm's ODE, parameters and linearizer (loaded once per drive inertia)."""
    ode = causalize(load(library_path(), "Exoskeleton5DOF"))
    p = ode.parameters(**{f"J_drive[{i + 1}]": drive_inertia for i in range(N)})
    return ode, p, Linearizer(ode, p)


def arm_model(config, posture) -> control.StateSpace:
    """The discrete MIMO arm (torques -> angles, 2N states) at rest in ``posture``."""
    ode, p, lin = _linearizer(config)
    x = np.r_[posture, np.zeros(N)]
    qdd_free = ode.rhs(0.0, x, np.zeros(2 * N), p)[N:]
    A, B, _, _ = lin.matrices(x, np.zeros(2 * N))
    holding = -np.linalg.solve(B[N:, :N], qdd_free)  # u with q'' = 0: the gravity torque
    sys_d = discretize(lin.linearize(x, np.r_[holding, np.zeros(N)]), config.step)
    return control.ss(sys_d.A, sys_d.B[:, :N], sys_d.C[:N], sys_d.D[:N, :N], sys_d.dt)


def joint_plants(config, posture) -> list[control.StateSpace]:
    """The decoupled SISO plant of each joint at rest in ``posture``."""
    arm = arm_model(config, posture)
    return [joint(arm, j, N) for j in range(N)]


def learning_operator(law, estimator, j: int) -> control.TransferFunction:
    """C(z) of joint j from the study's own blocks: the law's terms composed with the
    velocity estimator it learns through, C = C_e + C_r H_v."""
    c_error, c_rate = law.linear_law(j)
    return c_error + c_rate * estimator.transfer_function()


def learning_operators(law, estimator) -> control.StateSpace:
    """C(z) of all joints, diag(C_1, ..., C_N), as one MIMO system."""
    return control.append(*(control.ss(learning_operator(law, estimator, j)) for j in range(N)))


def closed_loop(config, law, estimator, posture) -> control.StateSpace:
    """The MIMO closed loop from a feed-forward torque to the joint angles with the law's
    feedback terms in place, at rest in ``posture``: G = (I + P C)^-1 P, C = diag(C_j)."""
    arm = arm_model(config, posture)
    return control.feedback(arm, learning_operators(law, estimator))


def arm_along(config, q, qd) -> tuple[np.ndarray, np.ndarray]:
    """The arm linearised along a trajectory (q, qd: samples x joints at the study's step)
    and discretised exactly: (A, B) with a leading sample axis, B from the joint torques. At
    sample t the arm is linearised at (q, qd) with the torque that makes it follow qd'
    (inverse dynamics)."""
    ode, p, lin = _linearizer(config)
    samples = len(q)
    times = config.step * np.arange(samples)
    qdd = np.gradient(qd, config.step, axis=0)
    xs = np.c_[q, qd]
    rest = np.zeros((samples, 2 * N))
    f, Bu = lin.matrices_along(times, xs, rest, "fB")
    free = f[:, N:, 0]
    torque = np.linalg.solve(Bu[:, N:, :N], (qdd - free)[..., None])[..., 0]  # inverse dynamics
    Ac_arm, Bc_arm = lin.matrices_along(times, xs, np.c_[torque, np.zeros((samples, N))], "AB")
    return discretize_along(Ac_arm, Bc_arm[:, :, :N], config.step)


def closed_loop_along(config, law, estimator, q, qd, arm=None) -> tuple[np.ndarray, ...]:
    """The closed loop of :func:`closed_loop`, linearised along a trajectory (LTV): (A, B, C,
    D) with a leading sample axis; the arm as :func:`arm_along` gives it (``arm``: its result
    for this trajectory, when the caller has it already)."""
    Ap, Bp = arm if arm is not None else arm_along(config, q, qd)
    samples = len(Ap)
    controller = learning_operators(law, estimator)
    Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(m, float)) for m in
                      (controller.A, controller.B, controller.C, controller.D))
    n_p, n_c = 2 * N, Ac.shape[0]
    Cp = np.eye(N, n_p)
    A = np.empty((samples, n_p + n_c, n_p + n_c))
    A[:, :n_p, :n_p] = Ap - Bp @ (Dc @ Cp)
    A[:, :n_p, n_p:] = -Bp @ Cc
    A[:, n_p:, :n_p] = Bc @ Cp
    A[:, n_p:, n_p:] = Ac
    B = np.zeros((samples, n_p + n_c, N))
    B[:, :n_p] = Bp
    C = np.broadcast_to(np.c_[Cp, np.zeros((N, n_c))], (samples, N, n_p + n_c))
    D = np.broadcast_to(np.zeros((N, N)), (samples, N, N))
    return A, B, C, D
