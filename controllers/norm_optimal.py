"""Norm-optimal ILC as blocks (:mod:`cosim.analysis.norm_optimal` designs them).

:class:`NormOptimalFeedforward`, for any plant: a feed-forward u_ff,k(t) replayed during a
trial and, after it, updated from the trial's error r - y by the design; add it to your own
feedback (a :class:`cosim.blocks.Sum`), and design from the closed loop it acts on.

:class:`NormOptimalILC`, study A's: the PID-type feedback within the trial, a feed-forward
learnt between trials.

Within trial k the block applies u(t) = u_ff,k(t) + C e(t), the same feedback terms as the
PID-type ILC (:class:`controllers.ilc.PIDILC`, so the design's model is the closed loop
G = (I + P C)^-1 P from the feed-forward to the angles); after the trial
u_ff,k+1 = u_ff,k + du, with du minimising ||e_k - G du||_Q^2 + ||du||_S^2 + ||u_ff,k + du||_R^2
on the model. The feedback is not folded into the feed-forward (the current-trial law does
that): the feed-forward is what the design chose, and the error it predicts is the error the
plant shows if the model is right.
"""

from __future__ import annotations

import numpy as np

from cosim.analysis.norm_optimal import NormOptimalDesign
from .ilc import PIDILC
from .learning import Feedforward

__all__ = ["NormOptimalFeedforward", "NormOptimalILC"]


class NormOptimalFeedforward(Feedforward):
    """Inputs ``r`` (reference) and ``y`` (measured output), output ``u`` (the feed-forward).
    Learns after every trial: u_ff <- u_ff + du(r - y)."""

    def __init__(self, design: NormOptimalDesign, sample_time: float):
        if abs(design.dt - sample_time) > 1e-12 * sample_time:
            raise ValueError(f"the design's step is {design.dt}, the block's {sample_time}")
        super().__init__(design.inputs, design.outputs, sample_time, design.horizon)
        self.design = design

    def learn(self, u: np.ndarray, error: np.ndarray) -> np.ndarray:
        return u + self.design.update(error, u)


class NormOptimalILC(PIDILC):
    """PID feedback (gains kp, ki, kd) plus a norm-optimal learnt feed-forward."""

    def __init__(self, kp, ki, kd, sample_time: float, duration: float, design: NormOptimalDesign):
        super().__init__(kp, ki, kd, sample_time, duration)
        if design.horizon != self.samples or design.inputs != self.kp.size:
            raise ValueError(f"the design is for {design.horizon} samples and "
                             f"{design.inputs} inputs; the trial has {self.samples} "
                             f"samples of {self.kp.size} joints")
        self.design = design
        self._error = np.zeros((self.samples, self.kp.size))

    def update(self, t, inputs):
        k = min(int(round(t / self.sample_time)), self.samples - 1)
        self._error[k] = inputs["q_d"] - inputs["q"]
        return super().update(t, inputs)

    def _learnt(self) -> np.ndarray:
        return self.feedforward + self.design.update(self._error, self.feedforward)
