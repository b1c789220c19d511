"""Safety supervisor of the exoskeleton: torque limits and the joints' limit switches.

Every commanded torque is clipped to +-u_max. A joint outside its range [q_min, q_max]
trips its limit switch: that joint's command is cut (zero torque) for as long as it stays
outside, and the event (time, joint, angle, which limit) is recorded in :attr:`events`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cosim.blocks import BatchedBlock, Block
from cosim.kernels import Kernel, compiled_kernel, port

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
        self._saturated = np.zeros(1)  # (an array: the compiled kernel counts in it too)
        self._tripped = np.zeros(n, dtype=bool)

    @property
    def saturated(self) -> int:
        """Samples of the running trial with at least one torque clipped."""
        return int(self._saturated[0])

    def reset(self) -> None:
        self.events = []
        self._saturated[:] = 0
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
        self._saturated += clipped
        return {"u": u}

    def kernel(self):
        """(A joint outside its range, or tripped at the last sample, runs in Python: it logs
        the event.)"""
        tripped = np.array([self._tripped.any()], dtype=float)
        return Kernel(_KERNEL, (self.q_min, self.q_max, self._u_min, self.u_max, self._saturated, tripped))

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
            self.blocks[i]._saturated += 1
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


def _kernel(t, k, ports, sizes):
    """SafetySupervisor.update without limit-switch events: ports u, q, u (out); q_min, q_max,
    u_min, u_max, the clipped-sample count, (a joint tripped at the last sample?)."""
    command, q, u = port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2)
    q_min, q_max, u_min, u_max = (
        port(ports, sizes, 3), port(ports, sizes, 4), port(ports, sizes, 5),
        port(ports, sizes, 6))
    saturated, tripped = port(ports, sizes, 7), port(ports, sizes, 8)
    if tripped[0]:
        return 1
    supervised, outside, any_outside, clipped = _supervised(q, command, q_min, q_max, u_min, u_max)
    if any_outside:
        return 1
    u[:] = supervised
    saturated[0] += clipped
    return 0


_KERNEL = compiled_kernel(_kernel)
