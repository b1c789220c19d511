"""Norm-optimal iterative learning control (Amann, Owens & Rogers 1996), without N x N matrices.

For a plant (or a closed loop) G from the learnt input to the tracked output, trial k -> k+1
chooses the input change that minimises, over the model,

    J(du) = ||e_k - G du||_Q^2 + ||du||_S^2 + ||u_k + du||_R^2,     u_{k+1} = u_k + du

(Q, S, R constant weight matrices per sample). Setting the gradient to zero gives the lifted
normal equation (G'QG + S + R) du = G'Q e_k - R u_k; with G the state-space system (A, B, C,
D) started at rest, it is a finite-horizon LQ tracking problem, solved by a backward Riccati
pass (the gains depend on the model and weights only, so :func:`design` computes them once)
and, per trial, a backward costate pass and a forward simulation: O(N n^3) to design, O(N n^2)
per update, for N samples and n states; nothing of size N x N is formed.

G may also vary along the trial (LTV, e.g. linearised along the reference trajectory):
``design((A, B, C, D), horizon, dt=...)`` with arrays whose first axis is the sample; the
passes are the same with A_t, B_t, C_t, D_t.

The learnt input acts on the output ``shift`` samples later (``shift`` = the relative degree
r of G, found by default: G is replaced by z^r G, whose first Markov parameter is non-zero,
and u(t) learns from e(t + r); the last r inputs of a trial reach no output in it: the
outputs they would reach, after the trial, carry no weight, and those inputs stay).

Convergence on the model (R = 0, Q = q I, S = s I): the error recursion is
e_{k+1} = L e_k with L = s (q G G' + s)^-1, symmetric with eigenvalues s / (q sigma_i^2 + s)
in (0, 1) — the error 2-norm falls at every trial. Its largest eigenvalue is the predicted
worst-case contraction; with a multiplicative model error G_true = G (1 + Delta), the
long-trial contraction at each frequency is bounded by |1 - mu| + |Delta| mu with
mu = q|G|^2 / (q|G|^2 + s), below 1 for every |Delta| < 1 wherever the law learns
(:meth:`NormOptimalDesign.robust_factor`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
from scipy.sparse.linalg import LinearOperator, eigsh

from .ilc import _as_ss, _dense, markov, relative_degree, shifted
from .ltv import simulate

__all__ = ["NormOptimalDesign", "design", "lifted_matrix"]


@dataclass
class NormOptimalDesign:
    """Riccati gains of one norm-optimal law, and what it predicts."""

    system: control.StateSpace | None
    """z^shift G, the model the gains are for (None for an LTV model: :attr:`matrices`)."""
    matrices: tuple = field(repr=False)
    """(A, B, C, D) of z^shift G, each with a leading sample axis (length 1 if LTI)."""
    dt: float
    horizon: int
    shift: int
    Q: np.ndarray
    S: np.ndarray
    R: np.ndarray
    gains: np.ndarray = field(repr=False)
    """K_t, shape (horizon, inputs, states): du(t) = -K_t x(t) - k_t."""
    solves: np.ndarray = field(repr=False)
    """H_t^-1, shape (horizon, inputs, inputs)."""

    # ------------------------------------------------------------------ the law
    def update(self, error: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """The input change du (horizon x inputs) from a trial's tracking error (horizon x
        outputs) and, when R != 0, its input u."""
        A, B, C, D = self.matrices
        n, m, p_out = A.shape[1], B.shape[2], C.shape[1]
        e = np.zeros((self.horizon, p_out))
        e[:self.horizon - self.shift] = np.asarray(error, float).reshape(self.horizon, -1)[self.shift:]
        w = np.zeros((self.horizon, m)) if u is None else np.asarray(u, float).reshape(self.horizon, m) @ self.R
        eq = e @ self.Q  # (its last ``shift`` rows are 0: outputs after the trial)
        p = np.zeros(n)
        feed = np.empty((self.horizon, m))
        for t in range(self.horizon - 1, -1, -1):
            At, Bt, Ct, Dt = _at(self.matrices, t)
            g = w[t] - Dt.T @ eq[t] + Bt.T @ p          # the linear input cost, and what follows
            feed[t] = self.solves[t] @ g
            p = -Ct.T @ eq[t] + At.T @ p - self.gains[t].T @ g
        x = np.zeros(n)
        du = np.empty((self.horizon, m))
        for t in range(self.horizon):
            At, Bt, _, _ = _at(self.matrices, t)
            du[t] = -self.gains[t] @ x - feed[t]
            x = At @ x + Bt @ du[t]
        return du

    def response(self, du: np.ndarray) -> np.ndarray:
        """G du on the model, aligned with the error (the first ``shift`` samples are 0)."""
        y = np.zeros((self.horizon, self.outputs))
        y[self.shift:] = simulate(self.matrices, du)[:self.horizon - self.shift]
        return y

    @property
    def inputs(self) -> int:
        return self.matrices[1].shape[2]

    @property
    def outputs(self) -> int:
        return self.matrices[2].shape[1]

    def predict(self, e1: np.ndarray, iterations: int) -> np.ndarray:
        """Error 2-norms of iterations 1..iterations on the model, from the first error."""
        e = np.asarray(e1, float).reshape(self.horizon, -1)
        u = np.zeros((self.horizon, self.inputs))
        norms = [np.linalg.norm(e)]
        for _ in range(iterations - 1):
            du = self.update(e, u)
            u, e = u + du, e - self.response(du)
            norms.append(np.linalg.norm(e))
        return np.array(norms)

    # ------------------------------------------------------------------ verdicts
    def contraction(self, points: int = 4000) -> float:
        """The largest factor by which one trial can leave the error (R = 0): the largest
        eigenvalue magnitude of e -> e - G du(e). Exact (dense) for short trials; for long
        ones, an LTI design gives the long-trial value, the maximum over frequency of the
        largest eigenvalue of I - G (G*QG + S)^-1 G*Q, and an LTV design the Lanczos
        estimate with the operator applied by the two passes (slow: minutes at 20,000)."""
        shape = (self.horizon - self.shift) * self.outputs

        def apply(v):
            e = np.zeros((self.horizon, self.outputs))
            e[self.shift:] = v.reshape(-1, self.outputs)
            return (e - self.response(self.update(e)))[self.shift:].ravel()

        if shape <= 400:
            dense = np.column_stack([apply(col) for col in np.eye(shape)])
            return float(np.abs(np.linalg.eigvals(dense)).max())
        if self.system is not None:
            w = np.linspace(0.0, np.pi, points)
            worst = 0.0
            for g in np.moveaxis(self.system(np.exp(1j * w), squeeze=False), -1, 0):
                m = np.linalg.solve(g.conj().T @ self.Q @ g + self.S, g.conj().T @ self.Q)
                worst = max(worst, np.abs(np.linalg.eigvals(np.eye(self.outputs) - g @ m)).max())
            return float(worst)
        op = LinearOperator((shape, shape), matvec=apply, dtype=float)
        return float(eigsh(op, k=1, which="LA", tol=1e-6, return_eigenvectors=False)[0])

    def robust_factor(self, delta: float, frequencies_hz) -> np.ndarray:
        """Long-trial worst per-trial factor of the error at each frequency when the plant is
        G (1 + Delta) with any |Delta(e^{jw})| <= ``delta`` (SISO; Q = q, S = s):
        |1 - mu| + delta mu, with mu = q|G|^2 / (q|G|^2 + s) the nominal learning at that
        frequency. Below 1 wherever the law learns (mu > 0) for every delta < 1."""
        if self.system is None or self.inputs != 1 or self.outputs != 1:
            raise ValueError("robust_factor is for SISO LTI designs; design each joint alone")
        w = 2 * np.pi * np.asarray(frequencies_hz, float) * self.system.dt
        g = np.abs(np.atleast_1d(np.squeeze(self.system(np.exp(1j * w)))))
        mu = self.Q[0, 0] * g ** 2 / (self.Q[0, 0] * g ** 2 + self.S[0, 0])
        return np.abs(1 - mu) + delta * mu


def design(G, horizon: int, Q=1.0, S=1e-6, R=0.0, shift: int | None = None,
           dt: float | None = None) -> NormOptimalDesign:
    """The norm-optimal law for the discrete model ``G`` over trials of ``horizon`` samples:
    a python-control system (LTI), or (A, B, C, D) arrays with a leading sample axis of at
    least ``horizon + shift`` samples (LTV; ``dt`` its step). Weights: scalars (times the
    identity) or matrices; ``shift``: None picks the relative degree (of the first sample's
    system for an LTV model)."""
    if isinstance(G, tuple):
        if dt is None:
            raise ValueError("an LTV model (A, B, C, D) needs its step dt")
        first = control.ss(*(np.asarray(m)[0] for m in G), dt)
        shift = relative_degree(first) if shift is None else int(shift)
        system, matrices = None, _shifted_ltv(G, shift, horizon)
    else:
        G = _as_ss(G)
        if not G.isdtime(strict=True):
            raise ValueError("G must be a discrete-time system (discretise it at the trial's step)")
        shift = relative_degree(G) if shift is None else int(shift)
        system, dt = shifted(G, shift), G.dt
        matrices = tuple(np.atleast_2d(np.asarray(m, float))[None] for m in
                         (system.A, system.B, system.C, system.D))
    n, m, p = matrices[0].shape[1], matrices[1].shape[2], matrices[2].shape[1]
    Q, S, R = (np.eye(k) * w if np.isscalar(w) else np.asarray(w, float)
               for k, w in ((p, Q), (m, S), (m, R)))
    if np.linalg.eigvalsh(S + R).min() <= 0:
        raise ValueError("S + R must be positive definite")
    P = np.zeros((n, n))
    gains = np.empty((horizon, m, n))
    solves = np.empty((horizon, m, m))
    for t in range(horizon - 1, -1, -1):
        A, B, C, D = _at(matrices, t)
        Qt = Q if t < horizon - shift else np.zeros_like(Q)  # z(t) = y(t + shift): after the trial
        H = D.T @ Qt @ D + S + R + B.T @ P @ B
        Hinv = np.linalg.inv(H)
        M = C.T @ Qt @ D + A.T @ P @ B
        gains[t], solves[t] = Hinv @ M.T, Hinv
        P = C.T @ Qt @ C + A.T @ P @ A - M @ gains[t]
        P = (P + P.T) / 2
    return NormOptimalDesign(system, matrices, dt, horizon, shift, Q, S, R, gains, solves)


def _shifted_ltv(G, shift: int, horizon: int) -> tuple:
    """z^shift of an LTV model: y(t + r) = C_{t+r} A_{t+r-1} .. A_{t+1} (A_t x_t + B_t u_t)."""
    A, B, C, D = (np.asarray(m, float) for m in G)
    if len(A) < horizon + shift:
        raise ValueError(f"the LTV model has {len(A)} samples; {horizon + shift} are needed")
    if shift == 0:
        return A[:horizon], B[:horizon], C[:horizon], D[:horizon]
    Cs, Ds = np.empty((horizon, *C.shape[1:])), np.empty((horizon, *D.shape[1:]))
    for t in range(horizon):
        row = C[t + shift]
        for s in range(t + shift - 1, t, -1):
            row = row @ A[s]
        Cs[t], Ds[t] = row @ A[t], row @ B[t]
    return A[:horizon], B[:horizon], Cs, Ds


def _at(matrices, t: int):
    """The matrices at sample t (an LTI model has one sample)."""
    return tuple(m[t] if len(m) > 1 else m[0] for m in matrices)


def lifted_matrix(G, horizon: int) -> np.ndarray:
    """The dense lifted matrix of G over ``horizon`` samples (block lower-triangular Toeplitz
    of its Markov parameters) — a reference for short trials."""
    return _dense(markov(G, horizon))
