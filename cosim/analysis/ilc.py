"""Convergence of iterative learning control ``u_{k+1} = Q (u_k + L e_k)``.

P, L, Q are discrete-time python-control systems with the same sample time (SISO, or MIMO
with square P). The error recursion over iterations is governed by the causal LTI operator

    T = Q (I - L P_s),    P_s = z^shift P

**Time-shift convention.** ``shift`` is part of L's definition: the law learns from
e_k(t + shift). With ``shift = r``, the relative degree of P (Markov parameters
h_0 = ... = h_{r-1} = 0), P_s = z^r P is proper and its first Markov parameter C A^(r-1) B
is non-zero; ``shift=None`` picks r. ``shift=0`` analyses a law that learns from e_k(t) at
the same instant (as a discretised continuous-time law such as eq. 10 of study A does).

Checks, over a trial of ``horizon`` samples:

- **lifted** (Markov parameters): T lifted over the trial is block lower-triangular Toeplitz,
  so its eigenvalues are those of the first Markov block T_0: ``spectral_radius`` = rho(T_0)
  < 1 is asymptotic convergence. ``lifted_sigma_max``, its largest singular value, < 1 is
  monotonic convergence in the 2-norm; it is found by a dense SVD for short trials, else by
  Lanczos (ARPACK) with T applied by FFT convolution (the matrix is never formed).
- **frequency domain**: ``freq_sup`` = sup_w sigma_max(T(e^{jw})) < 1 is the classical
  (long-trial) monotonic-convergence condition (a grid maximum refined by a bounded
  search); the band where it fails and a Q-filter cut-off that restores it are reported.

**Zero-phase Q** (``zero_phase=True``): the law filters u_k + L e_k with Q forward and backward
(scipy's ``filtfilt``, as :class:`controllers.learning.LearningFeedforward` and study A's ILC
do), which is non-causal: the frequency checks use |Q|^2 |T|; the lifted ones the operator
Q' Q (I - L P_s) with Q' Q the forward-backward filter from rest (``filtfilt`` also pads the
trial's ends: its edges differ), by ARPACK.

``predict(e1, iterations)`` runs the law on the linear model from a first-trial error (the
first ``shift`` samples, which no input reaches, stay; a zero-phase Q by ``filtfilt`` itself),
giving the predicted error-norm curve. ``robust_sup(delta)``: the worst long-trial factor per
trial when the true plant is P (1 + Delta), |Delta| <= delta at every frequency.
:func:`analyze_law` takes a learning block's own operators.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.fft import irfft, next_fast_len, rfft
from scipy.optimize import minimize_scalar
from scipy.signal import butter, fftconvolve, filtfilt
from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs, eigsh

__all__ = ["ILCAnalysis", "analyze", "analyze_law", "frequency_response", "markov", "relative_degree", "shifted", "q_filter"]


def _as_ss(sys) -> control.StateSpace:
    return sys if isinstance(sys, control.StateSpace) else control.ss(sys)


def _evaluate(sys, z: np.ndarray) -> np.ndarray:
    """``sys(z)`` as python-control returns it ((len(z),) for SISO, else (outputs, inputs,
    len(z))), for a state-space system by one batched solve C (zI - A)^-1 B + D over all z
    (python-control solves frequency by frequency); a pole on the unit circle among z falls
    back to python-control's own evaluation (inf there)."""
    scalar = np.ndim(z) == 0
    if not isinstance(sys, control.StateSpace) or sys.nstates == 0:
        return np.asarray(sys(z))
    z = np.atleast_1d(np.asarray(z, complex))
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    try:
        x = np.linalg.solve(z[:, None, None] * np.eye(len(A)) - A, np.broadcast_to(B, (len(z), *B.shape)))
    except np.linalg.LinAlgError:
        return np.asarray(sys(z[0] if scalar else z))
    out = np.moveaxis(C @ x + D, 0, -1)  # (outputs, inputs, len(z))
    out = out[0, 0] if out.shape[:2] == (1, 1) else out
    return out[..., 0] if scalar else out


def frequency_response(sys, f_hz) -> np.ndarray:
    """``sys(e^{j 2 pi f dt})`` of a discrete-time system at the frequencies ``f_hz``, shape
    (len(f_hz), outputs, inputs)."""
    sys = _as_ss(sys)
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) * sys.dt)
    resp = np.asarray(_evaluate(sys, z))
    return np.moveaxis(resp.reshape(sys.noutputs, sys.ninputs, len(z)), -1, 0)


def markov(sys, n: int) -> np.ndarray:
    """The first ``n`` Markov parameters h_0 = D, h_k = C A^(k-1) B, shape (n, outputs, inputs)."""
    sys = _as_ss(sys)
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (sys.A, sys.B, sys.C, sys.D))
    out = np.empty((n, D.shape[0], D.shape[1]))
    out[0] = D
    if A.size == 0 or n == 1:
        out[1:] = 0.0
        return out
    X = np.empty((n - 1, *B.shape))  # A^(k-1) B for k = 1 .. n-1
    X[0] = B
    rows, dot = list(X), np.dot  # (lists: cheaper to index in the loop)
    for k in range(n - 2):
        dot(A, rows[k], out=rows[k + 1])
    out[1:] = C @ X
    return out


def relative_degree(sys, limit: int = 1000, tol: float = 1e-14) -> int:
    """The index of the first Markov parameter that is not zero (below ``tol`` times the
    largest of the next 50 counts as round-off, and so does one within ``sys.markov_error``,
    the error bound an identified model carries: :func:`cosim.analysis.impulse_response.era`),
    searched up to ``limit``. Markov parameters that overflow are an error saying so."""
    h = markov(sys, limit)
    magnitude = np.abs(h).reshape(limit, -1).max(axis=1)
    finite = np.isfinite(magnitude)
    if not finite.all():
        first = int(np.argmin(finite))
        radius = float(np.max(np.abs(np.linalg.eigvals(np.asarray(_as_ss(sys).A, float)))))
        raise ValueError(f"the model's Markov parameters overflow (h_{first} is not finite): its "
                         f"spectral radius is {radius:.3g} per step. A linearisation at a "
                         "discontinuity (Coulomb friction at zero velocity, a steep tanh) does "
                         "this: linearise away from it, or smooth the model there")
    noise = float(getattr(sys, "markov_error", 0.0))
    for k in range(limit):
        if magnitude[k] > max(tol * max(magnitude[k:k + 50].max(), 1e-300), noise):
            return k
    raise ValueError(f"the system's first {limit} Markov parameters are all zero")


def shifted(sys, r: int) -> control.StateSpace:
    """z^r P as a proper system (requires h_0 .. h_{r-1} = 0, to round-off or within the
    identified model's ``markov_error``; those are dropped)."""
    noise = float(getattr(sys, "markov_error", 0.0))
    sys = _as_ss(sys)
    if r == 0:
        return sys
    A, B, C = sys.A, sys.B, sys.C
    h = markov(sys, r)
    if np.abs(h).max() > max(1e-12 * max(np.abs(markov(sys, r + 1)).max(), 1e-300), noise):
        raise ValueError(f"cannot shift by {r}: the system's relative degree is lower")
    Ar = np.linalg.matrix_power(A, r)
    return control.ss(A, B, C @ Ar, C @ np.linalg.matrix_power(A, r - 1) @ B, sys.dt)


def q_filter(cutoff_hz: float, dt: float, order: int = 2) -> control.TransferFunction:
    """A causal Butterworth low-pass Q (run forward-backward by the ILC block: zero phase)."""
    b, a = butter(order, cutoff_hz, fs=1.0 / dt)
    return control.tf(b, a, dt)


@dataclass
class ILCAnalysis:
    spectral_radius: float
    lifted_sigma_max: float
    freq_sup: float
    asymptotic: bool
    monotonic: bool
    horizon: int
    shift: int
    dt: float
    frequencies_hz: np.ndarray = field(repr=False)
    gain: np.ndarray = field(repr=False)
    """sigma_max(T(e^{jw})) on ``frequencies_hz``."""
    response: np.ndarray = field(repr=False)
    """T(e^{jw}) (SISO: complex values; MIMO: the largest singular value)."""
    failing_band_hz: list = field(default_factory=list)
    q_cutoff_hz: float | None = None
    """A Q-filter cut-off (2nd-order Butterworth, zero phase) that brings freq_sup below 1."""
    filtered: bool = False
    """A Q-filter is part of the law: it converges to a limit that is not zero error."""
    _T: np.ndarray = field(default=None, repr=False)
    _model: dict = field(default=None, repr=False)
    """Markov parameters of z^shift P, L and Q (or Q's coefficients if zero phase), and
    frequency responses of Q and L z^shift P on ``frequencies_hz``: what predict and
    robust_sup use."""

    @property
    def verdict(self) -> str:
        if self.monotonic and self.filtered:
            return ("converges monotonically to the Q-filter's limit (every iteration brings the "
                    "learnt input closer to it; the error norm itself can level off, or rise a "
                    "little, above zero)")
        if self.monotonic:
            return "converges monotonically (every iteration reduces the error norm)"
        if self.asymptotic:
            return ("converges only asymptotically: the error norm may grow (possibly by a "
                    "large factor) before it decays")
        return "does not converge: the error eventually grows without bound"

    def apply(self, e: np.ndarray) -> np.ndarray:
        """T applied to one trial's signal, shape (horizon,) or (horizon, channels)."""
        return _convolve(self._T, e)

    def predict(self, e1: np.ndarray, iterations: int) -> np.ndarray:
        """Error 2-norms of iterations 1..iterations on the linear model, from the first
        trial's error (and a first feed-forward of zero)."""
        model, n, s = self._model, self.horizon, self.shift
        e = np.array(e1, float).reshape(n, -1)
        u = np.zeros((n, model["L"].shape[1]))
        norms = [np.linalg.norm(e)]
        for _ in range(iterations - 1):
            ahead = np.zeros_like(e)
            ahead[:n - s] = e[s:]
            learnt = u + _convolve(model["L"], ahead)
            if model.get("Q") is not None:
                learnt = _convolve(model["Q"], learnt)
            elif model.get("Q_zero_phase") is not None:
                learnt = filtfilt(*model["Q_zero_phase"], learnt, axis=0)
            e[s:] -= _convolve(model["P"], learnt - u)[:n - s]
            u = learnt
            norms.append(np.linalg.norm(e))
        return np.array(norms)

    def robust_sup(self, delta: float) -> float:
        """sup over frequency of |Q| (sigma(I - L P_s) + delta sigma(L P_s)): a bound on the
        long-trial factor per trial for every plant P (1 + Delta) with |Delta| <= delta."""
        model = self._model
        return float(np.max(model["q_gain"] * (model["t_gain"] + delta * model["lp_gain"])))


def _convolve(h: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Causal convolution y(t) = sum_j h_j e(t - j) over the horizon; h (N, p, m), e (N, m)."""
    e2 = e.reshape(len(e), -1)
    n, p, m = h.shape
    y = np.zeros((len(e2), p))
    for i in range(p):
        for j in range(m):
            y[:, i] += fftconvolve(h[:, i, j], e2[:, j])[: len(e2)]
    return y.reshape(e.shape) if e.ndim == 1 else y


def fft_operators(h: np.ndarray):
    """(T, T') of the lifted operator with Markov parameters h (N, p, m) as functions of a
    signal (N, m) resp. (N, p), by FFT convolution with the transform computed once."""
    n = len(h)
    size = next_fast_len(2 * n - 1, real=True)  # long enough for no wrap-around, and fast
    H = rfft(h, n=size, axis=0)  # (freq, p, m)
    if h.shape[1:] == (1, 1):  # SISO: a product per frequency
        H1 = H[:, :, 0]

        def forward(x):
            return irfft(H1 * rfft(x, n=size, axis=0), n=size, axis=0)[:n]

        def adjoint(y):
            return irfft(H1 * rfft(y[::-1], n=size, axis=0), n=size, axis=0)[:n][::-1]

        return forward, adjoint

    def forward(x):  # causal convolution over the horizon
        X = rfft(x, n=size, axis=0)
        return irfft(np.einsum("fij,fj->fi", H, X), n=size, axis=0)[:n]

    def adjoint(y):  # the time-reversed convolution with the transposed blocks
        Y = rfft(y[::-1], n=size, axis=0)
        return irfft(np.einsum("fji,fj->fi", H, Y), n=size, axis=0)[:n][::-1]

    return forward, adjoint


DENSE_LIMIT = 400
"""Lifted operators up to this many rows or columns are formed and decomposed densely."""
SIGMA_TOL = 1e-5
"""ARPACK's tolerance on the residual of the top eigenpair of T'T (relative)."""


def _sigma_max(h: np.ndarray) -> float:
    """Largest singular value of the lifted (block lower-triangular Toeplitz) operator.

    Small operators are formed and decomposed densely. Larger ones: the largest eigenvalue
    of T'T by ARPACK's Lanczos iteration, with T and T' applied by FFT convolution (never
    formed), started near the top singular vector (:func:`_start`). Tolerance 1e-5 on the
    residual; the Ritz value converges quadratically: sigma to within 5e-7 relative (measured
    on study A's laws against runs to 1e-6 from a random start), also when the top singular
    values of a long trial cluster (where power iteration stalls)."""
    n, p, m = h.shape
    if not np.any(h):
        return 0.0
    if n * max(p, m) <= DENSE_LIMIT:  # small enough to form: exact, and cheap
        return float(np.linalg.svd(_dense(h), compute_uv=False)[0])
    forward, adjoint = fft_operators(h)
    gram = LinearOperator((n * m, n * m), matvec=lambda x: adjoint(forward(x.reshape(n, m))).ravel(),
                          dtype=float)
    try:
        top = eigsh(gram, k=1, which="LA", tol=SIGMA_TOL, ncv=min(40, n * m - 1), v0=_start(h),
                    return_eigenvectors=False)
    except ArpackNoConvergence as error:
        if not len(error.eigenvalues):
            raise RuntimeError("the lifted sigma_max did not converge (ARPACK)") from error
        top = error.eigenvalues
    return float(np.sqrt(max(float(top[0]), 0.0)))


def _start(h: np.ndarray) -> np.ndarray:
    """Lanczos' start: near the top singular vector of a long trial, a half-sine window
    over the trial at the frequency where the system's gain peaks, on the input direction
    of largest gain there (plus a little noise, so that no direction is missed)."""
    n, p, m = h.shape
    size = next_fast_len(2 * n - 1, real=True)
    H = rfft(h, n=size, axis=0)
    gains = np.abs(H).reshape(len(H), -1).max(axis=1)
    peak = int(np.argmax(gains))
    direction = np.linalg.svd(H[peak])[2][0].conj() if m > 1 else np.ones(1)
    k = np.arange(n)
    window = np.sin(np.pi * (k + 1) / (n + 1))
    wave = np.real(np.exp(2j * np.pi * peak / size * k)[:, None] * direction[None, :])
    start = window[:, None] * wave
    noise = np.random.default_rng(0).normal(size=(n, m))
    return (start / np.linalg.norm(start) + 1e-3 * noise / np.linalg.norm(noise)).ravel()


def _dense(h: np.ndarray) -> np.ndarray:
    """The lifted operator as a matrix (small horizons only)."""
    n, p, m = h.shape
    dense = np.zeros((n * p, n * m))
    for i in range(n):
        for j in range(i + 1):
            dense[i * p:(i + 1) * p, j * m:(j + 1) * m] = h[i - j]
    return dense


def _frequency_gain(T, dt, f=None, points: int = 2000):
    """(frequencies, sigma_max, response) of T on ``f`` (default: a log-and-linear grid to
    Nyquist); frequencies where T is not finite (a pole on the unit circle) are dropped."""
    nyquist = 0.5 / dt
    if f is None:
        f = np.unique(np.concatenate([[0.0], np.geomspace(1e-5 * nyquist, nyquist, points),
                                      np.linspace(0, nyquist, points)]))
    w = 2 * np.pi * f * dt
    z = np.exp(1j * w)
    with warnings.catch_warnings():  # a pole on the unit circle (an integrator) at some w
        warnings.simplefilter("ignore", RuntimeWarning)
        resp = _evaluate(T, z)  # (outputs, inputs, len(f)) for MIMO, (len(f),) for SISO
    finite = np.all(np.isfinite(resp.reshape(-1, len(f))), axis=0)
    f, resp = f[finite], resp[..., finite]
    if resp.ndim == 1:
        return f, np.abs(resp), resp
    resp = np.moveaxis(resp.reshape(T.noutputs, T.ninputs, -1), -1, 0)
    gain = np.linalg.svd(resp, compute_uv=False)[:, 0]
    return f, gain, gain


def _peak(T, dt, f, gain, scale=None) -> float:
    """sup over frequency of sigma_max(T(e^{jw})) (times ``scale(freq)`` if given): the grid
    maximum, refined by a bounded scalar search between its neighbours (a grid alone misses
    a sharp peak's top)."""
    k = int(np.argmax(gain))
    low, high = f[max(k - 1, 0)], f[min(k + 1, len(f) - 1)]

    def minus_gain(freq):
        resp = _evaluate(T, np.exp(2j * np.pi * freq * dt))
        value = float(np.linalg.svd(np.atleast_2d(resp), compute_uv=False)[0])
        return -value * (scale(freq) if scale else 1.0)

    if high <= low:
        return float(gain[k])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        best = minimize_scalar(minus_gain, bounds=(low, high), method="bounded",
                               options={"xatol": 1e-10 * max(high, 1e-300)})
    refined = -best.fun if np.isfinite(best.fun) else -np.inf
    return float(max(gain[k], refined))


def _bands(f, failing) -> list[tuple[float, float]]:
    """Contiguous frequency ranges where ``failing`` holds: [(first, last), ...]."""
    bands, start = [], None
    for k, bad in enumerate(failing):
        if bad and start is None:
            start = k
        if start is not None and (not bad or k == len(failing) - 1):
            last = k if bad else k - 1
            bands.append((float(f[start]), float(f[last])))
            start = None
    return bands


def analyze_law(P, law, horizon: int | None = None) -> ILCAnalysis:
    """:func:`analyze` of a learning block (anything with ``operators``: L, Q, lead, as
    :class:`controllers.learning.LearningFeedforward`) on plant P, over its own horizon."""
    ops = law.operators
    return analyze(P, ops.L, ops.Q, horizon or law.horizon, ops.lead, ops.zero_phase)


def analyze(P, L, Q=None, horizon: int = 1000, shift: int | None = None,
            zero_phase: bool = False) -> ILCAnalysis:
    """Convergence of u_{k+1} = Q (u_k + L e_k(t + shift)) for plant P over ``horizon`` samples
    (``zero_phase``: Q run forward and backward)."""
    P, L = _as_ss(P), _as_ss(L)
    dt = P.dt
    if not dt or dt is True:
        raise ValueError("P must be a discrete-time system with a numeric sample time")
    for name, sys in (("L", L), ("Q", Q)):
        if sys is not None and sys.dt != dt:
            raise ValueError(f"{name} has sample time {sys.dt}, P has {dt}")
    r = relative_degree(P) if shift is None else shift
    Ps = shifted(P, r)
    n_in = Ps.ninputs
    identity = control.ss([], [], [], np.eye(n_in), dt)
    T = identity - L * Ps
    model = {"P": markov(Ps, horizon), "L": markov(L, horizon)}
    f, t_gain, response = _frequency_gain(T, dt)
    _, lp_gain, _ = _frequency_gain(L * Ps, dt, f)
    gain, q_gain, scale = t_gain, 1.0, None
    if Q is not None:
        Q = _as_ss(Q)
        if zero_phase:  # Q(z) Q(1/z) = |Q|^2 on the unit circle, T itself stays causal
            q_gain = np.abs(_response(Q, f, dt)) ** 2
            gain, response = t_gain * q_gain, response * q_gain
            model["Q_zero_phase"] = _coefficients(Q)
            scale = lambda freq: np.abs(_response(Q, [freq], dt)[0]) ** 2  # noqa: E731
        else:
            T = Q * T
            model["Q"] = markov(Q, horizon)
            q_gain = _frequency_gain(Q, dt, f)[1]
            _, gain, response = _frequency_gain(T, dt, f)
    model.update(q_gain=q_gain, t_gain=t_gain, lp_gain=lp_gain)
    h = markov(T, horizon)
    if "Q_zero_phase" in model:
        rho, sigma = _zero_phase_lifted(h, markov(Q, horizon))
    else:
        rho = float(np.max(np.abs(np.linalg.eigvals(h[0]))))
        sigma = _sigma_max(h)
    sup = _peak(T, dt, f, gain, scale)
    failing = gain >= 1.0
    result = ILCAnalysis(rho, sigma, sup, rho < 1.0, sigma < 1.0, horizon, r, dt, f, gain,
                         response, _bands(f, failing), None, Q is not None, h, model)
    if sup >= 1.0:
        result.q_cutoff_hz = _restoring_cutoff(gain, f, dt)
    return result


def _response(sys, f, dt) -> np.ndarray:
    """A SISO system's complex response at frequencies ``f`` (Hz)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.atleast_1d(_evaluate(sys, np.exp(2j * np.pi * np.asarray(f) * dt))).reshape(-1)


def _coefficients(Q) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of a SISO filter, for scipy's filtfilt."""
    tf = control.tf(Q)
    return np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)


def _zero_phase_lifted(h: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """Spectral radius and largest singular value of Q' Q T lifted (q: Q's Markov
    parameters, a scalar filter applied per channel), matrix-free by ARPACK."""
    n, p, m = h.shape
    q = q[:, 0, 0]

    def smooth(x):  # Q' Q x per channel: forward, then time-reversed
        x = x.reshape(n, -1)
        forward = np.column_stack([fftconvolve(q, x[:, i])[:n] for i in range(x.shape[1])])
        back = np.column_stack([fftconvolve(q, forward[::-1, i])[:n] for i in range(x.shape[1])])
        return back[::-1]

    def forward(x):
        return smooth(_convolve(h, x.reshape(n, m))).ravel()

    def adjoint(y):  # T' (Q'Q)' y, with Q'Q symmetric
        z = smooth(y)[::-1]
        return _convolve(np.transpose(h, (0, 2, 1)), z)[::-1].ravel()

    size = n * m
    if size <= DENSE_LIMIT:
        dense = np.column_stack([forward(col) for col in np.eye(size)])
        return float(np.abs(np.linalg.eigvals(dense)).max()), float(np.linalg.svd(dense, compute_uv=False)[0])
    v0 = np.random.default_rng(0).normal(size=size)
    op = LinearOperator((size, size), matvec=forward, dtype=float)
    gram = LinearOperator((size, size), matvec=lambda x: adjoint(forward(x)), dtype=float)
    rho = float(np.abs(eigs(op, k=1, which="LM", tol=1e-6, v0=v0, return_eigenvectors=False)[0]))
    top = eigsh(gram, k=1, which="LA", tol=1e-6, v0=v0, return_eigenvectors=False)[0]
    return rho, float(np.sqrt(max(top, 0.0)))


def _restoring_cutoff(gain: np.ndarray, f: np.ndarray, dt: float) -> float | None:
    """Largest 2nd-order zero-phase Butterworth cut-off with sup |Q|^2 gain < 1, if any.

    None when the law fails at zero frequency, where a low-pass Q passes everything."""
    if gain[0] >= 1.0:
        return None
    failing = gain >= 1.0
    # (none on the grid: the refined peak lies between two of its points, next to the largest)
    fc = float(f[np.argmax(failing) if failing.any() else np.argmax(gain)])
    for _ in range(40):
        b, a = butter(2, min(fc, 0.49 / dt), fs=1.0 / dt)
        z = np.exp(1j * 2 * np.pi * f * dt)
        q = np.abs(np.polyval(b, z) / np.polyval(a, z)) ** 2
        if np.max(q * gain) < 1.0:
            return fc
        fc /= 1.25
    return None
