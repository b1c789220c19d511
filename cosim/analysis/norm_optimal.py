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

The learnt input acts on the output ``shift`` samples later (``shift`` = the relative degree
r of G, found by default: G is replaced by z^r G, whose first Markov parameter is non-zero,
and u(t) learns from e(t + r); the last r inputs of a trial reach no output in it and stay).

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

from .ilc import _as_ss, relative_degree, shifted

__all__ = ["NormOptimalDesign", "design", "lifted_matrix"]


@dataclass
class NormOptimalDesign:
    """Riccati gains of one norm-optimal law, and what it predicts."""

    system: control.StateSpace
    """z^shift G: the model the gains are for."""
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
        A, B, C, D = self._matrices()
        n, m = A.shape[0], B.shape[1]
        e = np.zeros((self.horizon, C.shape[0]))
        e[:self.horizon - self.shift] = np.asarray(error, float).reshape(self.horizon, -1)[self.shift:]
        w = np.zeros((self.horizon, m)) if u is None else np.asarray(u, float).reshape(self.horizon, m) @ self.R
        q = -(e @ self.Q) @ C           # rows: (C'Q e_t)' with a minus: the linear state cost
        rho = w - (e @ self.Q) @ D      # the linear input cost
        p = np.zeros(n)
        feed = np.empty((self.horizon, m))
        for t in range(self.horizon - 1, -1, -1):
            g = rho[t] + B.T @ p
            feed[t] = self.solves[t] @ g
            p = q[t] + A.T @ p - self.gains[t].T @ g
        x = np.zeros(n)
        du = np.empty((self.horizon, m))
        for t in range(self.horizon):
            du[t] = -self.gains[t] @ x - feed[t]
            x = A @ x + B @ du[t]
        return du

    def response(self, du: np.ndarray) -> np.ndarray:
        """G du on the model, aligned with the error (the first ``shift`` samples are 0)."""
        y = np.zeros((self.horizon, self.system.noutputs))
        y[self.shift:] = _simulate(self.system, du)[:self.horizon - self.shift]
        return y

    def predict(self, e1: np.ndarray, iterations: int) -> np.ndarray:
        """Error 2-norms of iterations 1..iterations on the model, from the first error."""
        e = np.asarray(e1, float).reshape(self.horizon, -1)
        u = np.zeros((self.horizon, self.system.ninputs))
        norms = [np.linalg.norm(e)]
        for _ in range(iterations - 1):
            du = self.update(e, u)
            u, e = u + du, e - self.response(du)
            norms.append(np.linalg.norm(e))
        return np.array(norms)

    # ------------------------------------------------------------------ verdicts
    def contraction(self) -> float:
        """The largest factor by which one trial can leave the error 2-norm (R = 0): the
        largest eigenvalue of e -> e - G du(e), found by Lanczos (the operator is applied
        by the two passes, never formed)."""
        shape = (self.horizon - self.shift) * self.system.noutputs

        def apply(v):
            e = np.zeros((self.horizon, self.system.noutputs))
            e[self.shift:] = v.reshape(-1, self.system.noutputs)
            return (e - self.response(self.update(e)))[self.shift:].ravel()

        if shape <= 400:
            dense = np.column_stack([apply(col) for col in np.eye(shape)])
            return float(np.abs(np.linalg.eigvals(dense)).max())
        op = LinearOperator((shape, shape), matvec=apply, dtype=float)
        return float(eigsh(op, k=1, which="LA", tol=1e-6, return_eigenvectors=False)[0])

    def robust_factor(self, delta: float, frequencies_hz) -> np.ndarray:
        """Long-trial worst per-trial factor of the error at each frequency when the plant is
        G (1 + Delta) with any |Delta(e^{jw})| <= ``delta`` (SISO; Q = q, S = s):
        |1 - mu| + delta mu, with mu = q|G|^2 / (q|G|^2 + s) the nominal learning at that
        frequency. Below 1 wherever the law learns (mu > 0) for every delta < 1."""
        if self.system.ninputs != 1 or self.system.noutputs != 1:
            raise ValueError("robust_factor is for SISO designs; design each joint alone")
        w = 2 * np.pi * np.asarray(frequencies_hz, float) * self.system.dt
        g = np.abs(np.atleast_1d(np.squeeze(self.system(np.exp(1j * w)))))
        mu = self.Q[0, 0] * g ** 2 / (self.Q[0, 0] * g ** 2 + self.S[0, 0])
        return np.abs(1 - mu) + delta * mu

    def _matrices(self):
        s = self.system
        return (np.atleast_2d(s.A), np.atleast_2d(s.B), np.atleast_2d(s.C), np.atleast_2d(s.D))


def design(G, horizon: int, Q=1.0, S=1e-6, R=0.0, shift: int | None = None) -> NormOptimalDesign:
    """The norm-optimal law for the discrete model ``G`` over trials of ``horizon`` samples.
    Weights: scalars (times the identity) or matrices; ``shift``: None picks the relative
    degree."""
    G = _as_ss(G)
    if not G.isdtime(strict=True):
        raise ValueError("G must be a discrete-time system (discretise it at the trial's step)")
    shift = relative_degree(G) if shift is None else int(shift)
    system = shifted(G, shift)
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (system.A, system.B, system.C, system.D))
    p, m = C.shape[0], B.shape[1]
    Q, S, R = (np.eye(k) * w if np.isscalar(w) else np.asarray(w, float)
               for k, w in ((p, Q), (m, S), (m, R)))
    if np.linalg.eigvalsh(S + R).min() <= 0 and np.linalg.matrix_rank(D.T @ Q @ D) < m:
        raise ValueError("S + R must be positive definite (or D'QD of full rank)")
    Qx, N_, Ru = C.T @ Q @ C, C.T @ Q @ D, D.T @ Q @ D + S + R
    P = np.zeros((A.shape[0], A.shape[0]))
    gains = np.empty((horizon, m, A.shape[0]))
    solves = np.empty((horizon, m, m))
    for t in range(horizon - 1, -1, -1):
        H = Ru + B.T @ P @ B
        Hinv = np.linalg.inv(H)
        M = N_ + A.T @ P @ B
        gains[t], solves[t] = Hinv @ M.T, Hinv
        P = Qx + A.T @ P @ A - M @ gains[t]
        P = (P + P.T) / 2
    return NormOptimalDesign(system, horizon, shift, Q, S, R, gains, solves)


def lifted_matrix(G, horizon: int) -> np.ndarray:
    """The dense lifted matrix of G over ``horizon`` samples (block lower-triangular Toeplitz
    of its Markov parameters) — a reference for short trials."""
    from .ilc import markov

    h = markov(G, horizon)
    p, m = h.shape[1], h.shape[2]
    out = np.zeros((horizon * p, horizon * m))
    for i in range(horizon):
        for j in range(i + 1):
            out[i * p:(i + 1) * p, j * m:(j + 1) * m] = h[i - j]
    return out


def _simulate(system: control.StateSpace, u: np.ndarray) -> np.ndarray:
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (system.A, system.B, system.C, system.D))
    x = np.zeros(A.shape[0])
    y = np.empty((len(u), C.shape[0]))
    for t, ut in enumerate(np.asarray(u, float).reshape(len(u), -1)):
        y[t] = C @ x + D @ ut
        x = A @ x + B @ ut
    return y
