"""Online estimation of the limb's bio-impedance (study B, eqs. 2-4) by recursive least squares.

The limb is a spring-damper, f_e = b_e dx' + k_e dx (f_e the interaction force, dx the
displacement). Its bilinear (Tustin) discretisation at the sample time T,

    f_e(k) + f_e(k-1) = a1 dx(k) + a2 dx(k-1),   a1 = 2 b_e / T + k_e,   a2 = k_e - 2 b_e / T,

is linear in (a1, a2), identified by RLS; b_e = T (a1 - a2) / 4 and k_e = (a1 + a2) / 2.

The forgetting factor adapts (Fortescue, Kershenbaum and Ydstie 1981): the information the
last sample brings, (1 - phi'K) e^2, is kept constant, lambda = 1 - (1 - phi'K) e^2 / sigma0,
clipped to [lambda_min, 1]. A large prediction error (the limb changed) forgets fast; a
small one keeps the memory long. While the limb is at rest the data excite nothing and P
would grow as lambda^-k; its trace is bounded by 2 p0 (covariance limiting).

``instrument=True`` (instrumental variables, Soderstrom and Stoica 1989): the estimator
gets a third input ``z``, a signal that moves the limb but is independent of the limb's own
force disturbances, e.g. the robot's force perturbation (Perreault et al. 2001), and uses
(z(k), z(k-1)) in place of the regressors where least squares correlates them with the
error: K = P Z' (lambda I + Phi P Z')^-1, P = (P - K Phi P) / lambda. In closed loop, where
the limb's motor noise moves the hand it is measured through, least squares is biased and
the instrumental estimate is not (tests/test_rls.py; docs/study_b.md measures both).

With ``axes`` > 1 the force and displacement are vectors (e.g. the three Cartesian axes of
the end effector) and every axis gives one equation for the same (a1, a2): an isotropic
impedance. The batch update uses S = lambda I + Phi P Phi' and the information
lambda e' S^-1 e, which reduces to the scalar formula for one axis.
"""

from __future__ import annotations

import numpy as np

from cosim.blocks import Block

__all__ = ["ImpedanceRLS"]


class ImpedanceRLS(Block):
    """Inputs ``f`` (interaction force) and ``dx`` (displacement), ``axes`` values each;
    outputs ``b_e``, ``k_e`` and the forgetting factor ``lambda``."""

    def __init__(self, sample_time: float, sigma0: float = 1.0, lambda_min: float = 0.95,
                 p0: float = 1e8, theta0=(0.0, 0.0), axes: int = 1, instrument: bool = False):
        inputs = {"f": axes, "dx": axes, **({"z": axes} if instrument else {})}
        super().__init__(inputs=inputs, outputs={"b_e": 1, "k_e": 1, "lambda": 1}, sample_time=sample_time)
        self.instrument = instrument
        self._eye_axes, self._eye_2 = np.eye(axes), np.eye(2)
        self._phi = np.empty((axes, 2))  # the regressors (dx(k), dx(k-1)), filled in place
        if not 0 < lambda_min <= 1:
            raise ValueError(f"lambda_min must lie in (0, 1], not {lambda_min}")
        self.sigma0, self.lambda_min, self.p0 = sigma0, lambda_min, p0
        self.theta0 = np.asarray(theta0, float)
        self.reset()

    def reset(self) -> None:
        self.theta = self.theta0.copy()
        self.P = self.p0 * np.eye(2)
        self.lam = 1.0
        self._previous = None

    @property
    def impedance(self) -> tuple[float, float]:
        """(b_e, k_e) from the current (a1, a2)."""
        a1, a2 = self.theta
        return self.sample_time * (a1 - a2) / 4, (a1 + a2) / 2

    def update(self, t, inputs):
        f, dx = np.array(inputs["f"], float), np.array(inputs["dx"], float)
        z = np.array(inputs["z"], float) if self.instrument else dx
        if self._previous is not None and self.instrument:
            self._instrumental_step(f, dx, z)
        elif self._previous is not None:
            f_prev, dx_prev, _ = self._previous
            phi = self._phi
            phi[:, 0], phi[:, 1] = dx, dx_prev
            PphiT = self.P @ phi.T
            S = self.lam * self._eye_axes + phi @ PphiT
            gain = np.linalg.solve(S, PphiT.T).T
            error = f + f_prev - phi @ self.theta
            self.theta = self.theta + gain @ error
            # Joseph form: algebraically (P - K Phi P) / lambda, but it keeps P symmetric
            # positive definite in floating point (the short form loses it under noise).
            i_kphi = self._eye_2 - gain @ phi
            self.P = (i_kphi @ self.P @ i_kphi.T + self.lam * gain @ gain.T) / self.lam
            self.P = (self.P + self.P.T) / 2
            trace = self.P[0, 0] + self.P[1, 1]
            if trace > 2 * self.p0:  # no excitation (hand at rest): stop P winding up
                self.P *= 2 * self.p0 / trace
            info = self.lam * error @ np.linalg.solve(S, error)
            self.lam = min(max(float(1 - info / self.sigma0), self.lambda_min), 1.0)  # np.clip, without its overhead
        self._previous = (f, dx, z)
        b_e, k_e = self.impedance
        return {"b_e": np.array([b_e]), "k_e": np.array([k_e]), "lambda": np.array([self.lam])}

    def _instrumental_step(self, f, dx, z) -> None:
        """One instrumental-variable update (the instruments in place of the regressors where
        least squares would correlate them with the error); the same forgetting and limit."""
        f_prev, dx_prev, z_prev = self._previous
        phi, zeta = np.column_stack([dx, dx_prev]), np.column_stack([z, z_prev])
        PzT = self.P @ zeta.T
        S = self.lam * np.eye(len(f)) + phi @ PzT
        gain = np.linalg.solve(S.T, PzT.T).T  # P Z' S^-1
        error = f + f_prev - phi @ self.theta
        self.theta = self.theta + gain @ error
        self.P = (self.P - gain @ phi @ self.P) / self.lam
        trace = np.trace(self.P)
        if abs(trace) > 2 * self.p0:
            self.P *= 2 * self.p0 / abs(trace)
        info = self.lam * error @ np.linalg.solve(S, error)
        self.lam = float(np.clip(1 - abs(info) / self.sigma0, self.lambda_min, 1.0))
