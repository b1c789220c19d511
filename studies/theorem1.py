"""Theorem 1 of study A: sufficient conditions for the NILC to converge, checked for given gains.

    (15)  K_p > 2 K^-1 lambda_M(M) I                  K = kappa_1 of Lemma 1: x f(x) >= kappa_1 f(x)^2
    (17)  K_i + K_d > delta^(alpha-1) lambda_M(M) I + beta^alpha C_M I
    (18)  f(x1)' K_p x1 >= a ||f(x1)||^2               holds with a = kappa_1 min(K_p) > 0

``lambda_m(M)``, ``lambda_M(M)`` bound the eigenvalues of the mass matrix over the joint
workspace (Property 1), ``C_M`` bounds the Coriolis matrix, ||C(q, v)|| <= C_M ||v||
(Property 2). They come from the same CasADi model the FMUs are built from: M(q) is the
inverse of d q''/d u, C from the Christoffel symbols of M; each bound is the best of a
sampling of the workspace refined by local optimisation, with its worst configuration.
Condition (16) involves the potential energy along the trajectory and is not checked.

Beside the theorem, :func:`sensitivity_condition` checks what decides convergence of the
current-trial law in practice (docs/study_a.md derives it): per joint, with the decoupled
plant P = 1/(J s^2) and the law's PID C = K_P' + K_I'/s + K_d s, the trial-to-trial error
operator is S = 1/(1 + P C), and

    |S(jw)|^2 > 1  <=>  (K_d^2 - 2 K_P' J) w^4 + (K_P'^2 - 2 K_I' K_d) w^2 + K_I'^2 < 0,

so |S| > 1 at high frequencies whenever K_d^2 < 2 K_P' J: the error there grows every
iteration. K_P' = K_p + K_i, K_I' = K_i for the PID-type law; for NILC at small errors
(slope s0 = delta^(alpha-1) of f) K_P' = s0 K_p + K_i, K_I' = s0 K_i. J is the joint's
diagonal inertia M_jj(q) along the desired trajectory (drive inertia included).
The paper's (17) uses C_M as a torque-per-velocity gain, i.e. it presumes ||q'|| <= 1 rad/s;
we evaluate it as written and also report C_M times the largest reference speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from controllers import Saturation

__all__ = ["MassMatrixModel", "workspace_bounds", "check_conditions", "sensitivity_condition",
           "check_exoskeleton"]


class MassMatrixModel:
    """M(q) and dM/dq of a compiled arm (an ExplicitODE whose inputs start with the torques)."""

    def __init__(self, ode, parameters: np.ndarray, n: int):
        self.n = n
        x = ca.SX.sym("x", 2 * n)
        u = ca.SX.sym("u", len(ode.input_names))
        qdd = ode.f(0, x, u, parameters)[n:]
        inv_m = ca.jacobian(qdd, u[:n])
        q_only = ca.vertcat(x[:n], ca.DM.zeros(n))
        inv_m = ca.substitute(inv_m, x, q_only)
        self._inv_m = ca.Function("inv_m", [x[:n]], [inv_m])
        self._d_inv_m = ca.Function("d_inv_m", [x[:n]], [ca.jacobian(ca.vec(inv_m), x[:n])])

    def M(self, q) -> np.ndarray:
        return np.linalg.inv(np.array(self._inv_m(q)))

    def coriolis(self, q, v) -> np.ndarray:
        """C(q, v) from the Christoffel symbols: C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) v_k."""
        n = self.n
        M = self.M(q)
        d_inv = np.array(self._d_inv_m(q))
        dM = np.array([-M @ d_inv[:, k].reshape(n, n, order="F") @ M for k in range(n)])
        # dM[k, i, j] = dM_ij / dq_k
        return 0.5 * (np.einsum("kij,k->ij", dM, v) + np.einsum("jik,k->ij", dM, v)
                      - np.einsum("ijk,k->ij", dM, v))


@dataclass
class Bound:
    value: float
    q: list[float]


def _extremum(fun, lo, hi, samples: int, rng, extra_dims: int = 0) -> Bound:
    """max of fun over the box [lo, hi] (plus unconstrained extra coordinates)."""
    dim = len(lo) + extra_dims
    points = np.column_stack([rng.uniform(lo, hi, (samples, len(lo))),
                              rng.normal(size=(samples, extra_dims))]) if extra_dims else \
        rng.uniform(lo, hi, (samples, len(lo)))
    values = np.array([fun(p) for p in points])
    best = points[np.argsort(values)[-5:]]
    bounds = [(a, b) for a, b in zip(lo, hi)] + [(None, None)] * extra_dims
    top = Bound(float(values.max()), points[int(values.argmax())][: len(lo)].tolist())
    for start in best:
        res = minimize(lambda p: -fun(p), start, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": 200})
        if -res.fun > top.value:
            top = Bound(float(-res.fun), res.x[: len(lo)].tolist())
    assert dim >= len(lo)
    return top


def workspace_bounds(model: MassMatrixModel, q_min, q_max, samples: int = 1500, seed: int = 0) -> dict:
    """lambda_m, lambda_M of M(q) and C_M over the box q_min <= q <= q_max."""
    rng = np.random.default_rng(seed)
    n = model.n
    lo, hi = np.asarray(q_min, float), np.asarray(q_max, float)

    def eig(q):
        return np.linalg.eigvalsh(model.M(q))

    lam_max = _extremum(lambda q: eig(q)[-1], lo, hi, samples, rng)
    lam_min = _extremum(lambda q: -eig(q)[0], lo, hi, samples, rng)

    def coriolis_gain(p):
        q, v = p[:n], p[n:]
        norm = np.linalg.norm(v)
        return np.linalg.norm(model.coriolis(q, v / norm), 2) if norm > 1e-12 else 0.0

    c_m = _extremum(coriolis_gain, lo, hi, max(samples // 3, 100), rng, extra_dims=n)
    return {"lambda_m": -lam_min.value, "lambda_m_at": lam_min.q,
            "lambda_M": lam_max.value, "lambda_M_at": lam_max.q,
            "C_M": c_m.value, "C_M_at": c_m.q}


def check_conditions(kp, ki, kd, saturation: Saturation, bounds: dict, max_speed: float | None = None) -> dict:
    """Each condition of Theorem 1 with its per-joint margin (positive: satisfied)."""
    kp, ki, kd = (np.asarray(g, float) for g in (kp, ki, kd))
    kappa1 = saturation.kappa1
    lam_max, c_m = bounds["lambda_M"], bounds["C_M"]
    need15 = 2 * lam_max / kappa1
    need17 = saturation.slope_at_zero * lam_max + saturation.bound * c_m
    a = kappa1 * kp.min()
    out = {
        "kappa1": kappa1,
        "bounds": bounds,
        "conditions": {
            "15": {"text": "K_p > 2 lambda_M(M) / kappa_1", "required": need15,
                   "margin": (kp - need15).tolist()},
            "17": {"text": "K_i + K_d > delta^(alpha-1) lambda_M(M) + beta^alpha C_M",
                   "required": need17, "margin": (ki + kd - need17).tolist()},
            "18": {"text": "f(x1)' K_p x1 >= a ||f(x1)||^2 with a = kappa_1 min(K_p)",
                   "required": 0.0, "margin": [a] * len(kp), "a": a},
        },
    }
    if max_speed is not None:
        need = saturation.slope_at_zero * lam_max + saturation.bound * c_m * max_speed
        out["conditions"]["17_at_reference_speed"] = {
            "text": "as (17) with C_M times the largest reference speed", "required": need,
            "margin": (ki + kd - need).tolist(), "max_speed": max_speed}
    for c in out["conditions"].values():
        c["satisfied"] = [m > 0 for m in c["margin"]]
    out["all_satisfied"] = all(all(c["satisfied"]) for c in out["conditions"].values())
    return out


def law_gains(kp, ki, kd, saturation: Saturation | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K_P', K_I', K_d) of the small-error linear law: PID-type (saturation None) or NILC."""
    kp, ki, kd = (np.asarray(g, float) for g in (kp, ki, kd))
    s0 = 1.0 if saturation is None else saturation.slope_at_zero
    return s0 * kp + ki, s0 * ki, kd


def sensitivity_peak(p_gain, i_gain, d_gain, inertia, frequencies=np.logspace(-2, 3, 4000)):
    """max |S(jw)| of S = J s^3 / (J s^3 + K_d s^2 + K_P' s + K_I') and where (Hz)."""
    s = 2j * np.pi * frequencies
    S = np.abs(inertia * s ** 3 / (inertia * s ** 3 + d_gain * s ** 2 + p_gain * s + i_gain))
    k = int(np.argmax(S))
    return float(S[k]), float(frequencies[k])


def sensitivity_condition(kp, ki, kd, saturation: Saturation, inertia_range) -> dict:
    """Per law and joint: the margin K_d^2 - 2 K_P' J_min (negative: |S| > 1 at high
    frequencies for every J on the trajectory), the inertia above which it fails, and the
    peak |S| at J_min and J_max."""
    j_min, j_max = (np.asarray(v, float) for v in inertia_range)
    out = {"text": "|S| = |1/(1 + P C)| > 1 at high frequencies whenever K_d^2 < 2 K_P' J",
           "inertia_min": j_min.tolist(), "inertia_max": j_max.tolist(), "laws": {}}
    for law, sat in (("ilc", None), ("nilc", saturation)):
        p_gain, i_gain, d_gain = law_gains(kp, ki, kd, sat)
        margin = d_gain ** 2 - 2 * p_gain * j_min
        peaks = [[sensitivity_peak(p_gain[j], i_gain[j], d_gain[j], J) for J in (j_min[j], j_max[j])]
                 for j in range(len(d_gain))]
        out["laws"][law] = {
            "K_P": p_gain.tolist(), "K_I": i_gain.tolist(), "margin": margin.tolist(),
            "fails_above_inertia": (d_gain ** 2 / (2 * p_gain)).tolist(),
            "diverges": (margin < 0).tolist(),
            "peak_S": [[pk for pk, _ in row] for row in peaks],
            "peak_hz": [[hz for _, hz in row] for row in peaks]}
    return out


def trajectory_inertia(model: MassMatrixModel, q_trajectory) -> tuple[np.ndarray, np.ndarray]:
    """min and max over the trajectory of each joint's diagonal inertia M_jj(q)."""
    diagonals = np.array([np.diag(model.M(q)) for q in q_trajectory])
    return diagonals.min(axis=0), diagonals.max(axis=0)


def check_exoskeleton(kp, ki, kd, saturation: Saturation, drive_inertia: float = 0.05) -> dict:
    """Theorem 1 for study A's exoskeleton (Exoskeleton5DOF with the given drive inertia)."""
    from cosim.causalize import causalize
    from cosim.modelica import library_path, load

    from .exo_nilc import N, desired_trajectory

    ode = causalize(load(library_path(), "Exoskeleton5DOF"))
    p = ode.parameters(**{f"J_drive[{i + 1}]": drive_inertia for i in range(N)})
    limits = [[ode.dae.parameter(f"{b}[{i + 1}]").value for i in range(N)] for b in ("q_min", "q_max")]
    model = MassMatrixModel(ode, p, N)
    bounds = workspace_bounds(model, *limits)
    q, qd = desired_trajectory(np.linspace(0, 2 * np.pi, 2001))
    result = check_conditions(kp, ki, kd, saturation, bounds, float(np.max(np.linalg.norm(qd, axis=1))))
    result["sensitivity"] = sensitivity_condition(kp, ki, kd, saturation, trajectory_inertia(model, q[::10]))
    result["gains"] = {"kp": list(kp), "ki": list(ki), "kd": list(kd)}
    result["drive_inertia"] = drive_inertia
    return result
