"""Safety supervisor of the exoskeleton: torque limits and the joints' limit switches.

Every commanded torque is clipped to +-u_max. A joint outside its range [q_min, q_max]
trips its limit switch: that joint's command is cut (zero torque) for as long as it stays
outside, and the event (time, joint, angle, which limit) is recorded in :attr:`events`.
"""

from __future__ import annotations

import numpy as np

from cosim.blocks import Block

__all__ = ["SafetySupervisor"]

_any = np.logical_or.reduce  # (ndarray.any goes through a Python wrapper; this runs every sample)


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
        q, command = inputs["q"], inputs["u"]
        outside = (q < self.q_min) | (q > self.q_max)
        any_outside = _any(outside)
        if any_outside:
            for j in np.flatnonzero(outside & ~self._tripped):
                self.events.append({"time": float(t), "joint": int(j + 1), "angle": float(q[j]),
                                    "limit": "lower" if q[j] < self.q_min[j] else "upper"})
        self._tripped = outside
        u = np.minimum(np.maximum(command, self._u_min), self.u_max)  # np.clip, without its overhead
        if _any(u != command):
            self.saturated += 1
        return {"u": np.where(outside, 0.0, u) if any_outside else u}
