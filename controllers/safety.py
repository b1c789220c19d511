"""Safety supervisor of the exoskeleton: torque limits and the joints' limit switches.

Every commanded torque is clipped to +-u_max. A joint outside its range [q_min, q_max]
trips its limit switch: that joint's command is cut (zero torque) for as long as it stays
outside, and the event (time, joint, angle, which limit) is recorded in :attr:`events`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cosim.blocks import BatchedBlock, Block

__all__ = ["SafetySupervisor"]


class SafetySupervisor(Block):
    """Inputs ``u`` (command) and ``q`` (measured angles); output ``u`` (what the motors get)."""

    def __init__(self, q_min, q_max, u_max, sample_time: float):
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        n = self.q_min.size
        self.u_max = np.broadcast_to(np.asarray(u_max, float), (n,)).copy()
        self._u_min = -self.u_max
        super().__init__(inputs={"u": n, "q": n}, outputs={"u": n}, sample_time=sample_time)
        self.events: list[dict] = []
        """Limit-switch trips of the running trial."""
        self.saturated = 0
        """Samples of the running trial with at least one torque clipped."""
        self._tripped = np.zeros(n, dtype=bool)

    def reset(self) -> None:
        self.events = []
        self.saturated = 0
        self._tripped[:] = False

    def update(self, t, inputs):
        q = np.asarray(inputs["q"], dtype=float)
        u, outside, any_outside, clipped = _supervised(q, np.asarray(inputs["u"], dtype=float),
                                                       self.q_min, self.q_max, self._u_min, self.u_max)
        if any_outside:
            for j in np.flatnonzero(outside & ~self._tripped):
                self.events.append({"time": float(t), "joint": int(j + 1), "angle": float(q[j]),
                                    "limit": "lower" if q[j] < self.q_min[j] else "upper"})
        self._tripped = outside
        self.saturated += clipped
        return {"u": u}

    def batched(self, blocks):
        return _Supervisors(blocks) if all(type(b) is type(self) and b.inputs == self.inputs
                                           for b in blocks) else None


class _Supervisors(BatchedBlock):
    """SafetySupervisor.update for several supervisors at once (row i: supervisor i); each
    keeps its own events and count."""

    def __init__(self, blocks):
        super().__init__(blocks)
        self.q_min, self.q_max, self.u_max, self.u_min = (
            np.stack([getattr(b, a) for b in blocks]) for a in ("q_min", "q_max", "u_max", "_u_min"))

    def begin(self):
        self.tripped = np.stack([b._tripped for b in self.blocks])

    def update(self, t, inputs):
        q = np.asarray(inputs["q"], dtype=float)
        u, outside, rows_outside, rows_clipped = _supervised_rows(q, np.asarray(inputs["u"], dtype=float),
                                                                  self.q_min, self.q_max, self.u_min, self.u_max)
        for i in rows_outside:
            for j in np.flatnonzero(outside[i] & ~self.tripped[i]):
                self.blocks[i].events.append({"time": float(t), "joint": int(j + 1), "angle": float(q[i, j]),
                                              "limit": "lower" if q[i, j] < self.q_min[i, j] else "upper"})
        self.tripped = outside
        for i in rows_clipped:
            self.blocks[i].saturated += 1
        return {"u": u}

    def end(self):
        for i, b in enumerate(self.blocks):
            b._tripped = self.tripped[i].copy()


@njit(cache=True)
def _supervised(q, command, q_min, q_max, u_min, u_max):
    """(u, which joints are outside, whether any, whether any torque was clipped) of
    SafetySupervisor.update. (Compiled: numpy's per-call cost was most of its time.)"""
    u, outside = np.empty(q.size), np.empty(q.size, dtype=np.bool_)
    any_outside = clipped = False
    for j in range(q.size):  # (as loops: numba compiles them in a fraction of the array form's time)
        outside[j] = q[j] < q_min[j] or q[j] > q_max[j]
        u[j] = command[j]
        if u[j] < u_min[j]:  # (np.minimum/np.maximum's result, NaN included)
            u[j] = u_min[j]
        if u[j] > u_max[j]:
            u[j] = u_max[j]
        clipped |= u[j] != command[j]
        any_outside |= outside[j]
    for j in range(q.size):
        if outside[j]:
            u[j] = 0.0
    return u, outside, any_outside, clipped


@njit(cache=True)
def _supervised_rows(q, command, q_min, q_max, u_min, u_max):
    """_supervised for each row (supervisor) of the arrays; the rows with a joint outside and
    the rows with a torque clipped as indices (usually none)."""
    u, outside = np.empty_like(command), np.empty(q.shape, dtype=np.bool_)
    any_outside, clipped = np.empty(len(q), dtype=np.bool_), np.empty(len(q), dtype=np.bool_)
    for i in range(len(q)):
        u[i], outside[i], any_outside[i], clipped[i] = _supervised(q[i], command[i], q_min[i], q_max[i],
                                                                   u_min[i], u_max[i])
    return u, outside, np.flatnonzero(any_outside), np.flatnonzero(clipped)
