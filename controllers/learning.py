"""A learning feed-forward for any plant: u_{k+1} = Q (u_k + L e_k(t + lead)).

Inputs ``r`` (reference) and ``y`` (measured output), output ``u``: the feed-forward of the
running trial, replayed sample by sample. After the trial, the error e_k = r - y it recorded
is advanced by ``lead`` samples (a non-causal lead of any length: the law learns from the
error ``lead`` samples later; the last ``lead`` samples learn from nothing), filtered by the
learning filter L (a gain, P-type, or any discrete-time python-control system, run from rest
over the trial) and added; then Q, a zero-phase low-pass (a 2nd-order Butterworth run forward
and backward, as scipy's ``filtfilt``) with cut-off ``q_filter_hz``, or none.

The block is the one source of its law: :attr:`operators` hands (L, Q, lead) to
:func:`cosim.analysis.ilc.analyze_law`, which analyses exactly what the block runs.
Add it to your feedback with a :class:`cosim.blocks.Sum`; design L from the loop it acts on.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.signal import butter, filtfilt

from cosim.blocks import Block

__all__ = ["Feedforward", "LearningFeedforward", "LearningOperators"]


@dataclass(frozen=True)
class LearningOperators:
    """What an analysis needs of a learning law u_{k+1} = Q (u_k + L e_k(t + lead))."""

    L: control.StateSpace
    Q: control.TransferFunction | None
    """The causal filter that the block runs forward and backward (zero phase); None: Q = I."""
    lead: int
    zero_phase: bool = True


class Feedforward(Block):
    """A feed-forward learnt between trials: inputs ``r`` and ``y`` (outputs channels),
    output ``u`` (inputs channels), replayed sample by sample over ``horizon`` samples; after
    each trial :meth:`learn` turns the trial's u and recorded error r - y into the next u.
    (Declared direct-feedthrough, although u does not depend on r and y, so that the master
    samples r and y before it.)"""

    def __init__(self, inputs: int, outputs: int, sample_time: float, horizon: int):
        super().__init__(inputs={"r": outputs, "y": outputs}, outputs={"u": inputs},
                         sample_time=sample_time)
        self.horizon = int(horizon)
        self.feedforward = np.zeros((self.horizon, inputs))
        self._error = np.zeros((self.horizon, outputs))
        self.trials = 0

    def learn(self, u: np.ndarray, error: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        if self.trials > 0:
            self.feedforward = self.learn(self.feedforward, self._error)
        self._error[:] = 0.0
        self.trials += 1

    def update(self, t, inputs):
        k = min(int(round(t / self.sample_time)), self.horizon - 1)
        self._error[k] = inputs["r"] - inputs["y"]
        return {"u": self.feedforward[k].copy()}


class LearningFeedforward(Feedforward):
    """Learns u from trial to trial; ``L``: a scalar or matrix gain, or a discrete system."""

    def __init__(self, L, sample_time: float, horizon: int, lead: int = 0,
                 q_filter_hz: float | None = None):
        self.L = _as_system(L, sample_time)
        if lead < 0 or lead >= horizon:
            raise ValueError(f"lead must lie in 0..{horizon - 1} samples, not {lead}")
        super().__init__(self.L.noutputs, self.L.ninputs, sample_time, horizon)
        self.lead = int(lead)
        self.q_filter_hz, self._q = q_filter_hz, None
        if q_filter_hz is not None:
            if not 0 < q_filter_hz < 0.5 / sample_time:
                raise ValueError(f"Q-filter cut-off {q_filter_hz} Hz must lie in (0, {0.5 / sample_time:g}) Hz")
            self._q = butter(2, q_filter_hz, fs=1.0 / sample_time)

    @property
    def operators(self) -> LearningOperators:
        Q = None if self._q is None else control.tf(*self._q, self.sample_time)
        return LearningOperators(self.L, Q, self.lead)

    def learn(self, u: np.ndarray, error: np.ndarray) -> np.ndarray:
        """The next trial's feed-forward from this trial's ``u`` and ``error`` (horizon rows)."""
        ahead = np.zeros_like(error)
        ahead[:self.horizon - self.lead] = error[self.lead:]
        _, du = control.forced_response(self.L, U=ahead.T, squeeze=False)[:2]
        learnt = u + np.asarray(du).T
        return learnt if self._q is None else filtfilt(*self._q, learnt, axis=0)


def _as_system(L, dt: float) -> control.StateSpace:
    if isinstance(L, (control.StateSpace, control.TransferFunction)):
        if L.dt != dt:
            raise ValueError(f"L has sample time {L.dt}; the block runs at {dt}")
        return L if isinstance(L, control.StateSpace) else control.ss(L)
    gain = np.atleast_2d(np.asarray(L, float))
    if not np.isfinite(gain).all():
        raise ValueError("the learning gain is not finite")
    return control.ss([], [], [], gain, dt)
