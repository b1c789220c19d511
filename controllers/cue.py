"""The reaching cue of study B: the movement the training screen asks the patient to make.

Back and forth between targets A and B: a minimum-jerk reach (Flash and Hogan 1985) of
duration ``T_move``, then a pause ``T_pause`` at the target, repeated. It is the same
intended path as the VirtualPatient's (which is told the same timing), written separately
here because on the real rig the robot side generates the cue; the bio-impedance estimator
measures the limb's deflection from it.

``F_load`` is the voluntary push the cued motion takes against an anticipated resistance
``load``: ``load v / sqrt(|v|^2 + v_fade^2)`` along the cued velocity (the patient's
feedforward). The estimator removes it from the sensor force, leaving the limb's
impedance response to its deflection.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cosim.blocks import Block
from cosim.kernels import Kernel, compiled_kernel, port

__all__ = ["ReachingCue"]


class ReachingCue(Block):
    """Outputs ``x``, ``v``: the cued hand position and velocity at time t; ``F_load``."""

    def __init__(self, x_a, x_b, T_move: float, T_pause: float, sample_time: float,
                 load: float = 0.0, v_fade: float = 0.01):
        super().__init__(inputs={}, outputs={"x": 3, "v": 3, "F_load": 3}, sample_time=sample_time,
                         feedthrough=False)
        self.load, self.v_fade = float(load), float(v_fade)
        if not (T_move > 0 and T_pause >= 0):
            raise ValueError(f"T_move must be positive and T_pause non-negative, not {T_move}, {T_pause}")
        self.x_a, self.x_b = np.asarray(x_a, float), np.asarray(x_b, float)
        self._path = self.x_b - self.x_a
        self.T_move, self.T_pause = float(T_move), float(T_pause)

    @property
    def cycle(self) -> float:
        """Duration of one back-and-forth cycle."""
        return 2 * (self.T_move + self.T_pause)

    def progress(self, t: float) -> tuple[float, float]:
        """(s, ds/dt) of the minimum-jerk profile, s = 0 at A and 1 at B."""
        phase = t % self.cycle
        half = self.T_move + self.T_pause
        outbound = phase < half
        tau = min((phase if outbound else phase - half) / self.T_move, 1.0)
        moving = tau < 1.0
        s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
        rate = (30 * tau ** 2 - 60 * tau ** 3 + 30 * tau ** 4) / self.T_move if moving else 0.0
        return (s, rate) if outbound else (1 - s, -rate)

    def update(self, t, inputs):
        x, v, f_load = _cued(self.x_a, self._path, *self.progress(t), self.load, self.v_fade ** 2)
        return {"x": x, "v": v, "F_load": f_load}

    def initial_outputs(self):
        return {"x": self.x_a.copy(), "v": np.zeros(3), "F_load": np.zeros(3)}

    def kernel(self):
        constants = np.array([self.cycle, self.T_move + self.T_pause, self.T_move, self.load, self.v_fade ** 2,
                              2.0, 3.0, 4.0, 5.0])
        return Kernel(_KERNEL, (self.x_a, self._path, constants))


@njit(cache=True)
def _cued(x_a, path, s, rate, load, v_fade_squared):
    """(x, v, F_load) at progress ``s`` and rate. (Compiled: numpy's per-call cost was most
    of the cue's time.)"""
    v = path * rate
    return x_a + path * s, v, load * v / math.sqrt(np.dot(v, v) + v_fade_squared)


def _kernel(t, k, ports, sizes):
    """ReachingCue.update: ports x, v, F_load; x_a, the path, (cycle, half cycle, T_move,
    load, v_fade^2, and the exponents 2, 3, 4, 5)."""
    x, v, f_load = port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2)
    x_a, path, constants = port(ports, sizes, 3), port(ports, sizes, 4), port(ports, sizes, 5)
    cycle, half, t_move = constants[0], constants[1], constants[2]
    # The exponents come from the array: Python's tau ** 2 is libm's pow, but a constant
    # exponent 2.0 is compiled to tau * tau, which differs in the last bit about once in 1000.
    two, three, four, five = constants[5], constants[6], constants[7], constants[8]
    phase = t % cycle
    outbound = phase < half
    tau = min((phase if outbound else phase - half) / t_move, 1.0)
    s = 10 * tau ** three - 15 * tau ** four + 6 * tau ** five
    rate = (30 * tau ** two - 60 * tau ** three + 30 * tau ** four) / t_move if tau < 1.0 else 0.0
    if not outbound:
        s, rate = 1 - s, -rate
    x[:], v[:], f_load[:] = _cued(x_a, path, s, rate, constants[3], constants[4])
    return 0


_KERNEL = compiled_kernel(_kernel)
