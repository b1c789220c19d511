"""Iterative learning controllers of study A: the nonlinear NILC of eq. 10 and its linear
PID-type counterpart (the paper's unnamed "ILC" comparison).

Eq. 10, trial k -> k+1, with x1 = q_d - q, x2 = q_d' - q' (q' estimated from the angle):

    u_{k+1}(t) = u_k(t) + K_p f(x1) + K_i x1 + K_i int_0^t f(x1) dt + K_d x2

``form="current"`` (default, the closed loop of eq. 11): the error terms are those of the
running trial, added to the stored feed-forward u_k(t); the input actually applied is stored
as the next trial's feed-forward. ``form="previous"``: the running trial applies the stored
feed-forward only, and the error terms of this trial are added to it for the next trial.
The linear controller replaces f by the identity.

u_k is the input the plant received. When a safety supervisor after the law clips or cuts
the command, the study hands the law the applied input after each trial
(:meth:`ILC.use_applied_input`): storing the unclipped command instead would let the
feed-forward wind up beyond what the motors can give (as an integrator winds up).

The integral is a causal left Riemann sum at the sample time. The learnt feed-forward is
indexed by sample number; a trial longer than the stored one holds the last value.

``shift`` (previous-trial form only; 0 by default, as eq. 10) makes the law learn from the
error ``shift`` samples later, u_{k+1}(t) = u_k(t) + terms_k(t + shift): the usual time shift
of discrete ILC for a plant of relative degree ``shift`` (without it the first sample of a
trial never learns; see cosim.analysis.ilc).

``q_filter_hz`` (not in the paper; None by default) applies the usual robustness filter of
ILC between trials, u_{k+1} <- Q u_{k+1}, with Q a zero-phase (forward-backward)
second-order Butterworth low-pass: learning stops above its cut-off.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.signal import butter, filtfilt

from cosim.blocks import BatchedBlock, Block
from cosim.kernels import Kernel, compiled_kernel, port

from .saturation import Saturation, saturate

__all__ = ["ILC", "NILC", "PIDILC"]


class ILC(Block):
    """Eq.-10-type learning law with an optional saturation ``f`` (None: linear)."""

    def __init__(self, kp, ki, kd, sample_time: float, duration: float,
                 saturation: Saturation | None = None, form: str = "current",
                 q_filter_hz: float | None = None, shift: int = 0):
        kp, ki, kd = (np.atleast_1d(np.asarray(g, dtype=float)) for g in (kp, ki, kd))
        n = kp.size
        if not (ki.size == kd.size == n):
            raise ValueError("kp, ki and kd need the same number of joints")
        if form not in ("current", "previous"):
            raise ValueError(f"form must be 'current' or 'previous', not {form!r}")
        if shift and form != "previous":
            raise ValueError("a time shift is defined for the previous-trial form only")
        self.shift = int(shift)
        super().__init__(inputs={"q_d": n, "qd_d": n, "q": n, "qd": n}, outputs={"u": n},
                         sample_time=sample_time)
        self.kp, self.ki, self.kd = kp, ki, kd
        self.saturation = saturation
        self.form = form
        self.q_filter = None
        if q_filter_hz is not None:
            if not 0 < q_filter_hz < 0.5 / sample_time:
                raise ValueError(f"Q-filter cut-off {q_filter_hz} Hz must lie below {0.5 / sample_time:g} Hz")
            self.q_filter = butter(2, q_filter_hz, fs=1.0 / sample_time)
        self.q_filter_hz = q_filter_hz
        self.samples = int(round(duration / sample_time)) + 1
        self.feedforward = np.zeros((self.samples, n))
        """u_k: the feed-forward of the running trial, per sample."""
        self._this_trial = np.zeros((self.samples, n))
        self._applied = None
        self._integral = np.zeros(n)
        self.trials = 0
        self._f_parameters = np.zeros(4) if saturation is None else np.array(
            [saturation.alpha, saturation.beta, saturation.delta, saturation.slope_at_zero])
        """(alpha, beta, delta, slope) of f for the compiled sample; slope 0: f is the identity."""

    def f(self, x: np.ndarray) -> np.ndarray:
        return x if self.saturation is None else self.saturation.f(x)

    @property
    def small_error_slope(self) -> float:
        """f'(0): 1 for the linear law, delta^(alpha-1) for NILC (errors below delta)."""
        return 1.0 if self.saturation is None else self.saturation.slope_at_zero

    def linear_law(self, joint: int):
        """The terms of joint ``joint`` (0-based) at small errors as discrete-time transfer
        functions: ``(C_e, C_r)`` with terms = C_e(z) x1 + C_r x2, i.e.
        C_e = s K_p + K_i + s K_i h / (z - 1) (the left Riemann integral), C_r = K_d, and s
        the small-error slope. The analysis of a study composes them with its velocity
        estimator: C = C_e + C_r H_v (x2 = q_d' - H_v q)."""
        import control

        h, s = self.sample_time, self.small_error_slope
        kp, ki, kd = self.kp[joint], self.ki[joint], self.kd[joint]
        integral = control.tf([h], [1, -1], h)
        return s * kp + ki + s * ki * integral, control.tf([kd], [1], h)

    @property
    def q_filter_system(self):
        """The Q-filter's causal Butterworth as a python-control system (run forward and
        backward between trials: ``analyze(..., zero_phase=True)``), or None."""
        import control

        return None if self.q_filter is None else control.tf(*self.q_filter, self.sample_time)

    def reset(self) -> None:
        """Learn from the trial just run (if any), then start a new one."""
        if self.trials > 0:
            self.feedforward = self._learnt()
        self._this_trial[:] = 0.0
        self._applied = None
        self._integral[:] = 0.0
        self.trials += 1

    def _learnt(self) -> np.ndarray:
        """The next trial's feed-forward, from the trial just run."""
        applied = self._applied
        if self.form == "current":
            learnt = (self._this_trial if applied is None else applied).copy()
        else:
            terms = self._this_trial
            if self.shift:
                terms = np.concatenate([terms[self.shift:], np.repeat(terms[-1:], self.shift, 0)])
            learnt = (self.feedforward if applied is None else applied) + terms
        if self.q_filter is not None:
            learnt = filtfilt(*self.q_filter, learnt, axis=0)
        return learnt

    def use_applied_input(self, applied) -> None:
        """The input the plant actually received in the trial just run (samples x joints,
        e.g. after a safety supervisor): the next trial learns from it instead of from the
        law's own command."""
        applied = np.asarray(applied, dtype=float)
        if applied.shape != self._this_trial.shape:
            raise ValueError(f"applied input of shape {applied.shape}; the trial has "
                             f"{self._this_trial.shape}")
        if not np.isfinite(applied).all():
            raise ValueError("applied input is not finite")
        self._applied = applied.copy()

    def update(self, t, inputs):
        k = min(int(round(t / self.sample_time)), self.samples - 1)
        u = np.empty(self.kp.shape)
        self._sample(*(np.asarray(inputs[p], dtype=float) for p in ("q_d", "qd_d", "q", "qd")),
                     self.kp, self.ki, self.kd, self.sample_time, self._f_parameters, self._integral,
                     self.feedforward[k], self._this_trial[k], self.form == "current", u)
        return {"u": u}

    def kernel(self):
        if type(self).update is not ILC.update:
            return None
        this_trial = self._this_trial.reshape(-1)  # (a view: the kernel writes the trial memory)
        constants = np.array([self.sample_time, self.samples, self.form == "current"], dtype=float)
        return Kernel(_KERNEL, (self.kp, self.ki, self.kd, self._f_parameters, self._integral,
                                np.ascontiguousarray(self.feedforward).reshape(-1), this_trial, constants))

    def batched(self, blocks):
        """Laws of this update (saturated or not, with their own gains) that share the form,
        shift, sample time and trial length run as one (cosim.lockstep)."""
        same = all(isinstance(b, ILC) and type(b).update is ILC.update and b.kp.size == self.kp.size
                   and (b.form, b.shift, b.sample_time, b.samples) == (self.form, self.shift, self.sample_time, self.samples)
                   for b in blocks)
        return _Laws(blocks) if same else None


class _Laws(BatchedBlock):
    """Several laws at once (row i of every array is law i; the feed-forward and trial memory
    are (samples, laws, n)), each with its own gains and f."""

    def __init__(self, blocks):
        super().__init__(blocks)
        first = blocks[0]
        self.sample_time, self.samples, self.form = first.sample_time, first.samples, first.form
        self.kp, self.ki, self.kd, self._f_parameters = (
            np.stack([getattr(b, g) for b in blocks]) for g in ("kp", "ki", "kd", "_f_parameters"))

    update = ILC.update  # (with the batched sample: row by row)

    def begin(self):
        self.feedforward = np.stack([b.feedforward for b in self.blocks], axis=1)
        self._this_trial = np.stack([b._this_trial for b in self.blocks], axis=1)
        self._integral = np.stack([b._integral for b in self.blocks])

    def end(self):
        for i, b in enumerate(self.blocks):
            b._this_trial[:] = self._this_trial[:, i]
            b._integral[:] = self._integral[i]


class NILC(ILC):
    """The nonlinear ILC of eq. 10."""

    def __init__(self, kp, ki, kd, sample_time: float, duration: float,
                 saturation: Saturation = Saturation(), form: str = "current",
                 q_filter_hz: float | None = None, shift: int = 0):
        super().__init__(kp, ki, kd, sample_time, duration, saturation, form, q_filter_hz, shift)


class PIDILC(ILC):
    """The linear counterpart of eq. 10 (f replaced by the identity), the comparison "ILC"."""

    def __init__(self, kp, ki, kd, sample_time: float, duration: float, form: str = "current",
                 q_filter_hz: float | None = None, shift: int = 0):
        super().__init__(kp, ki, kd, sample_time, duration, None, form, q_filter_hz, shift)


@njit(cache=True)
def _law_sample(q_d, qd_d, q, qd, kp, ki, kd, h, f_parameters, integral, feedforward, memory,
                current, u):
    """One sample of the law, joint by joint, into ``u``; the integral and the trial memory
    updated in place. (Compiled: a dozen numpy calls a sample cost more than the arithmetic.)"""
    alpha, beta, delta, slope = f_parameters
    for j in range(u.size):
        x1 = q_d[j] - q[j]
        x2 = qd_d[j] - qd[j]
        fx = saturate(x1, alpha, beta, delta, slope) if slope > 0 else x1
        terms = kp[j] * fx + ki[j] * x1 + ki[j] * integral[j] + kd[j] * x2
        integral[j] += fx * h
        if current:
            u[j] = feedforward[j] + terms
            memory[j] = u[j]
        else:
            u[j] = feedforward[j]
            memory[j] = terms


@njit(cache=True)
def _laws_sample(q_d, qd_d, q, qd, kp, ki, kd, h, f_parameters, integral, feedforward, memory,
                 current, u):
    """_law_sample for each row (law) of the arrays."""
    for i in range(u.shape[0]):
        _law_sample(q_d[i], qd_d[i], q[i], qd[i], kp[i], ki[i], kd[i], h, f_parameters[i],
                    integral[i], feedforward[i], memory[i], current, u[i])


def _kernel(t, k, ports, sizes):
    """ILC.update: ports q_d, qd_d, q, qd, u; kp, ki, kd, f's parameters, the integral, the
    feed-forward and the trial memory (samples x n, flattened), (h, samples, current form?)."""
    q_d, qd_d, q, qd, u = (
        port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2),
        port(ports, sizes, 3), port(ports, sizes, 4))
    kp, ki, kd, f_parameters, integral = (
        port(ports, sizes, 5), port(ports, sizes, 6), port(ports, sizes, 7),
        port(ports, sizes, 8), port(ports, sizes, 9))
    feedforward, memory, constants = (
        port(ports, sizes, 10), port(ports, sizes, 11), port(ports, sizes, 12))
    h, n = constants[0], u.size
    row = min(int(round(t / h)), int(constants[1]) - 1) * n
    _law_sample(q_d, qd_d, q, qd, kp, ki, kd, h, f_parameters, integral, feedforward[row:row + n],
                memory[row:row + n], constants[2] != 0.0, u)
    return 0


_KERNEL = compiled_kernel(_kernel)
ILC._sample = staticmethod(_law_sample)  # (the kernels are defined after the classes)
_Laws._sample = staticmethod(_laws_sample)
