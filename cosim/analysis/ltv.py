"""Lifted analysis of a learning law on a linear time-varying model (e.g. an arm linearised
along its reference trajectory), without forming the N x N lifted matrices.

The model G is (A, B, C, D) with a leading sample axis (length 1: time-invariant), started
at rest: x_{t+1} = A_t x_t + B_t u_t, y_t = C_t x_t + D_t u_t. Lifted over a trial it is block
lower-triangular but not Toeplitz, so neither its eigenvalues nor its singular values come
from one Markov block or a frequency response. Both it and its adjoint are applied by one
pass over the trial (forward simulation; backward costate recursion
lambda_t = C_t' y_t + A_t' lambda_{t+1}, (G' y)_t = D_t' y_t + B_t' lambda_{t+1}).

For the law u_{k+1} = u_k + L e_k (L a time-invariant or -varying system, shift 0) the error
follows e_{k+1} = (I - G L) e_k. :func:`error_operator_sigma_max` is the largest singular value
of I - G L (below 1: the error 2-norm falls at every trial on this model), by ARPACK's Lanczos
on its Gram operator; :func:`predict` the error norms of the recursion from a first error;
the spectral radius is that of the diagonal blocks I - D^G_t D^L_t.
"""

from __future__ import annotations

import control
import numpy as np
from numba import njit
from scipy.sparse.linalg import LinearOperator, eigsh

from .ilc import fft_operators, markov

__all__ = ["simulate", "adjoint", "error_operator_sigma_max", "predict", "spectral_radius"]


def _matrices(sys):
    if hasattr(sys, "A"):  # a python-control system: one sample
        sys = (sys.A, sys.B, sys.C, sys.D)
    A, B, C, D = (np.asarray(m, float) for m in sys)
    if A.ndim == 2:
        A, B, C, D = A[None], B[None], C[None], D[None]
    return A, B, C, D


def simulate(sys, u: np.ndarray) -> np.ndarray:
    """y = G u from rest; u (samples, inputs)."""
    A, B, C, D = _matrices(sys)
    u = np.asarray(u, float)
    n = len(u)
    drive = _times(B, u)  # B_t u_t for every t at once: the loop does one product per sample
    x = np.zeros((n, A.shape[1]))
    _recur(A, drive[:n - 1], x)
    return _times(C, x) + _times(D, u)


@njit(cache=True)
def _recur(matrices, drives, rows):
    """rows[t + 1] = matrices[t] rows[t] + drives[t] for each t of ``drives``, in place
    (one matrix: the same at every t). (Compiled: the pass is most of the lifted analysis.)"""
    n = rows.shape[1]
    for t in range(drives.shape[0]):
        M = matrices[0] if matrices.shape[0] == 1 else matrices[t]
        for i in range(n):
            total = 0.0
            for j in range(n):
                total += M[i, j] * rows[t, j]
            rows[t + 1, i] = total + drives[t, i]


def adjoint(sys, y: np.ndarray) -> np.ndarray:
    """G' y, the lifted transpose (a backward pass); y (samples, outputs)."""
    A, B, C, D = _matrices(sys)
    y = np.asarray(y, float)
    n = len(y)
    source = _times(np.transpose(C, (0, 2, 1)), y)  # C_t' y_t
    lam = np.zeros((n + 1, A.shape[1]))  # lam[t + 1] = lambda_{t+1}, lambda_N = 0
    At = np.transpose(A, (0, 2, 1))
    # backwards: lam[t] = A_t' lam[t + 1] + source[t] for t = n - 1 .. 1, as a forward recursion
    _recur(At[n - 1:0:-1] if len(A) > 1 else At, source[n - 1:0:-1], lam[n:0:-1])
    return _times(np.transpose(B, (0, 2, 1)), lam[1:]) + _times(np.transpose(D, (0, 2, 1)), y)


def _times(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """M_t v_t for every sample (M with one sample, or broadcast: the same matrix for all)."""
    if len(M) == 1 or M.strides[0] == 0:
        return v @ M[0].T
    return np.einsum("tij,tj->ti", M[:len(v)], v)


def _error_step(G, apply_L, e):
    return e - simulate(G, apply_L(e))


def spectral_radius(G, L) -> float:
    """rho of the lifted I - G L: the largest eigenvalue magnitude of its diagonal blocks."""
    DG, DL = _matrices(G)[3], _matrices(L)[3]
    blocks = np.eye(DG.shape[1]) - DG @ DL
    return float(np.abs(np.linalg.eigvals(blocks)).max())


def error_operator_sigma_max(G, L, samples: int, tol: float = 3e-3, ncv: int = 40) -> float:
    """sigma_max of the lifted error operator I - G L over ``samples`` (Lanczos on its Gram
    operator; ``tol``: ARPACK's residual tolerance). A long trial's top singular values
    cluster, so a tight tolerance costs many passes while the value hardly moves: on study
    A's arm (20,001 samples) 3e-3 gives 1.36080 in ~5 s, 1e-6 gives 1.36112 in ~220 s — a
    Ritz value, so from below, here 2.4e-4 relative."""
    p = _matrices(G)[2].shape[1]
    size = samples * p
    apply_L, apply_Lt = _lti_or_ltv(L, samples)

    def gram(v):
        e = v.reshape(samples, p)
        z = e - simulate(G, apply_L(e))
        return (z - apply_Lt(adjoint(G, z))).ravel()

    op = LinearOperator((size, size), matvec=gram, dtype=float)
    start = np.random.default_rng(0).normal(size=size)
    top = eigsh(op, k=1, which="LA", tol=tol, ncv=min(ncv, size - 1), v0=start,
                return_eigenvectors=False)[0]
    return float(np.sqrt(max(top, 0.0)))


def _lti_or_ltv(L, samples: int):
    """L and L' over the trial: by FFT convolution with its Markov parameters if it is
    time-invariant (cheaper than a pass), else by passes."""
    A, B, C, D = _matrices(L)
    if len(A) > 1:
        return (lambda e: simulate(L, e)), (lambda y: adjoint(L, y))
    return fft_operators(markov(control.ss(A[0], B[0], C[0], D[0], True), samples))


def predict(G, L, e1: np.ndarray, iterations: int) -> np.ndarray:
    """Error norms of iterations 1..iterations of e_{k+1} = (I - G L) e_k, per output channel:
    shape (iterations, outputs)."""
    e = np.asarray(e1, float).reshape(len(e1), -1)
    apply_L = _lti_or_ltv(L, len(e))[0]
    norms = [np.linalg.norm(e, axis=0)]
    for _ in range(iterations - 1):
        e = _error_step(G, apply_L, e)
        norms.append(np.linalg.norm(e, axis=0))
    return np.array(norms)
