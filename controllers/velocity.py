"""Joint velocity from the measured angle only: a filtered differentiator.

    H(s) = s / (s / wc + 1),   wc = 2 pi cutoff_hz

discretised with the bilinear (Tustin) transform at the sample time. It differentiates
below the cut-off and rolls off measurement noise above it; its lag is about 1/wc.
The default cut-off, 30 Hz, is well above the 0.16-0.48 Hz of study A's trajectory and well
below the 500 Hz Nyquist frequency of 1 ms sampling. On reset the filter starts at the first
measured angle with the arm's known initial velocity (``initial_velocity``; zero if not
given): its first output is that velocity, so a trial that starts on the trajectory
(Assumption 1) starts with no velocity error and no derivative kick K_d q_d'(0) for a
learning law to store.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.signal import cont2discrete

from cosim.blocks import BatchedBlock, Block
from cosim.kernels import Kernel, compiled_kernel, port

__all__ = ["VelocityEstimator"]


class VelocityEstimator(Block):
    """Input ``q`` (n), output ``qd`` (n): the filtered derivative of ``q``."""

    def __init__(self, n: int, sample_time: float, cutoff_hz: float = 30.0, initial_velocity=None):
        super().__init__(inputs={"q": n}, outputs={"qd": n}, sample_time=sample_time)
        if not 0 < cutoff_hz < 0.5 / sample_time:
            raise ValueError(f"cut-off {cutoff_hz} Hz must lie below the Nyquist frequency "
                             f"{0.5 / sample_time:g} Hz")
        self.cutoff_hz = cutoff_hz
        wc = 2 * np.pi * cutoff_hz
        num, den, _ = cont2discrete(([1.0, 0.0], [1.0 / wc, 1.0]), sample_time, method="bilinear")
        self.b = np.ravel(num) / den[0]
        self.a = np.ravel(den) / den[0]
        self._coefficients = (float(self.b[0]), float(self.b[1]), float(self.a[1]))
        self.initial_velocity = np.zeros(n) if initial_velocity is None else \
            np.broadcast_to(np.asarray(initial_velocity, float), (n,)).copy()
        self._q_prev = None
        self._v_prev = self.initial_velocity.copy()

    def transfer_function(self):
        """H_v(z), the filter from the angle to the velocity estimate (python-control)."""
        import control

        return control.tf(self.b, self.a, self.sample_time)

    def reset(self) -> None:
        self._q_prev = None
        self._v_prev = self.initial_velocity.copy()

    def update(self, t, inputs):
        q = inputs["q"]
        if type(q) is not np.ndarray:
            q = np.asarray(q, dtype=float)
        if self._q_prev is None:  # the first sample: the known initial velocity
            self._q_prev = np.array(q, dtype=float)
            return {"qd": self._v_prev.copy()}
        self._v_prev = _filtered(q, self._q_prev, self._v_prev, *self._coefficients)
        return {"qd": self._v_prev}

    def kernel(self):
        first = self._q_prev is None  # (the first sample runs in Python: it sets q_prev)
        q_prev = np.zeros(self.initial_velocity.size) if first else self._q_prev
        return Kernel(_KERNEL, (np.array([first, *self._coefficients], dtype=float), q_prev, self._v_prev))

    def batched(self, blocks):
        same = all(type(b) is type(self) and b._coefficients == self._coefficients
                   and b.inputs == self.inputs for b in blocks)
        return _Estimators(blocks) if same else None


class _Estimators(BatchedBlock):
    """VelocityEstimator.update for several estimators at once (row i: estimator i)."""

    def begin(self):
        self.q_prev = None
        self.v_prev = np.stack([b._v_prev for b in self.blocks])

    def update(self, t, inputs):
        q = inputs["q"]
        if self.q_prev is None:
            self.q_prev = np.array(q, dtype=float)
            return {"qd": self.v_prev.copy()}
        self.v_prev = _filtered(q, self.q_prev, self.v_prev, *self.blocks[0]._coefficients)
        return {"qd": self.v_prev}

    def end(self):
        for i, b in enumerate(self.blocks):
            b._q_prev = None if self.q_prev is None else self.q_prev[i].copy()
            b._v_prev = self.v_prev[i].copy()


@njit(cache=True)
def _filtered(q, q_prev, v_prev, b0, b1, a1):
    """The next velocity, b0 q + b1 q_prev - a1 v_prev (any shape); q_prev becomes q.
    (Compiled: numpy's per-call cost was most of the estimator's time.)"""
    v = np.empty_like(v_prev)
    for i in np.ndindex(q.shape):  # (a loop: numba compiles it faster than the array form)
        v[i] = b0 * q[i] + b1 * q_prev[i] - a1 * v_prev[i]
        q_prev[i] = q[i]
    return v


def _kernel(t, k, ports, sizes):
    """VelocityEstimator.update: ports q, qd; (first sample?, b0, b1, a1), q_prev, v_prev."""
    q, qd, constants = port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2)
    q_prev, v_prev = port(ports, sizes, 3), port(ports, sizes, 4)
    if constants[0]:
        return 1
    v = _filtered(q, q_prev, v_prev, constants[1], constants[2], constants[3])
    v_prev[:] = v
    qd[:] = v
    return 0


_KERNEL = compiled_kernel(_kernel)
