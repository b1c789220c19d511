"""Study A's linear models: the exoskeleton linearised at the mean posture of the desired
trajectory, discretised, and closed by a learning law's feedback terms — what the
convergence report analyses and the norm-optimal law is designed from.

The model is the same Modelica source as the FMUs, with the study's drive inertia,
linearised at the mean posture (holding torque = gravity) and discretised with an exact ZOH
at the study's step. A law's feedback C(z) is taken from the study's own blocks
(``ILC.linear_law``, ``VelocityEstimator.transfer_function``), not re-typed.
"""

from __future__ import annotations

import control
import numpy as np

from cosim.analysis.linearize import Linearizer, discretize, joint
from cosim.causalize import causalize
from cosim.modelica import library_path, load

from .exo_nilc import N, StudyConfig, desired_trajectory

__all__ = ["arm_model", "joint_plants", "learning_operator", "closed_loop"]


def arm_model(config: StudyConfig) -> tuple[control.StateSpace, np.ndarray]:
    """The discrete MIMO arm (torques -> angles, 2N states) and the mean posture."""
    ode = causalize(load(library_path(), "Exoskeleton5DOF"))
    p = ode.parameters(**{f"J_drive[{i + 1}]": config.drive_inertia for i in range(N)})
    lin = Linearizer(ode, p)
    q_mean = desired_trajectory(np.linspace(0, 2 * np.pi, 2001), config.omega)[0].mean(axis=0)
    x = np.r_[q_mean, np.zeros(N)]
    qdd_free = ode.rhs(0.0, x, np.zeros(2 * N), p)[N:]
    A, B, _, _ = lin.matrices(x, np.zeros(2 * N))
    holding = -np.linalg.solve(B[N:, :N], qdd_free)  # u with q'' = 0: the gravity torque
    sys_d = discretize(lin.linearize(x, np.r_[holding, np.zeros(N)]), config.step)
    return control.ss(sys_d.A, sys_d.B[:, :N], sys_d.C[:N], sys_d.D[:N, :N], sys_d.dt), q_mean


def joint_plants(config: StudyConfig) -> tuple[list[control.StateSpace], np.ndarray]:
    """The decoupled SISO plant of each joint, and the mean posture."""
    arm, q_mean = arm_model(config)
    return [joint(arm, j, N) for j in range(N)], q_mean


def learning_operator(law, estimator, j: int) -> control.TransferFunction:
    """C(z) of joint j from the study's own blocks: the law's terms composed with the
    velocity estimator it learns through, C = C_e + C_r H_v."""
    c_error, c_rate = law.linear_law(j)
    return c_error + c_rate * estimator.transfer_function()


def closed_loop(config: StudyConfig, law, estimator) -> control.StateSpace:
    """The MIMO closed loop from a feed-forward torque to the joint angles with the law's
    feedback terms in place: G = (I + P C)^-1 P, C = diag(C_j)."""
    arm, _ = arm_model(config)
    C = control.append(*(control.ss(learning_operator(law, estimator, j)) for j in range(N)))
    return control.feedback(arm, C)
