"""The saturation function f of study A (eq. 9) and its antiderivative F (eq. 8, corrected).

    f(x) = delta^(alpha-1) x          |x| <= delta
           |x|^alpha sgn(x)           delta < |x| < beta
           beta^alpha sgn(x)          |x| >= beta

"Small errors amplified, large errors saturated": the slope at zero is delta^(alpha-1) > 1.

F(x) = integral_0^x f. The paper's eq. 8 gives the constants (alpha-1) delta^alpha / (2 alpha)
and ((alpha-1) delta^alpha - 2 alpha beta^alpha) / (2 alpha); with them F is not continuous
at |x| = delta or beta. Integrating f piecewise gives instead

    F(x) = delta^(alpha-1) x^2 / 2                                        |x| <= delta
           |x|^(alpha+1)/(alpha+1) + c1                                   delta < |x| < beta
           beta^alpha |x| + c1 - alpha beta^(alpha+1)/(alpha+1)           |x| >= beta
    c1 = (alpha - 1) delta^(alpha+1) / (2 (alpha + 1))

which is continuous, with F' = f everywhere (tests check both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["Saturation"]


@dataclass(frozen=True)
class Saturation:
    """f and F with design parameters ``alpha, delta in (0, 1]`` and ``beta > delta``."""

    alpha: float = 0.7
    beta: float = 1.0
    delta: float = 0.01

    def __post_init__(self):
        if not (0 < self.alpha <= 1 and 0 < self.delta <= 1 and self.beta > self.delta):
            raise ValueError(f"need alpha, delta in (0, 1] and beta > delta; got alpha={self.alpha}, "
                             f"delta={self.delta}, beta={self.beta}")
        object.__setattr__(self, "_slope", self.delta ** (self.alpha - 1))  # (f runs every sample)

    def f(self, x):
        """Eq. 9, element-wise."""
        x = np.asarray(x, dtype=float)
        return _saturated(x.ravel(), self.alpha, self.beta, self.delta, self._slope).reshape(x.shape)

    def F(self, x):
        """The antiderivative of f with F(0) = 0 (corrected eq. 8), element-wise."""
        x = np.asarray(x, dtype=float)
        a, d, b = self.alpha, self.delta, self.beta
        ax = np.abs(x)
        c1 = (a - 1) * d ** (a + 1) / (2 * (a + 1))
        return np.where(ax <= d, d ** (a - 1) * x ** 2 / 2,
                        np.where(ax < b, ax ** (a + 1) / (a + 1) + c1,
                                 b ** a * ax + c1 - a * b ** (a + 1) / (a + 1)))

    @property
    def kappa(self) -> float:
        """Largest kappa with F(x) >= kappa f(x)^2 (Lemma 1, property 3): delta^(1-alpha) / 2."""
        return self.delta ** (1 - self.alpha) / 2

    @property
    def kappa1(self) -> float:
        """Largest kappa with x f(x) >= kappa f(x)^2 for all x (Lemma 1): delta^(1-alpha)."""
        return self.delta ** (1 - self.alpha)

    @property
    def bound(self) -> float:
        """|f(x)| <= beta^alpha."""
        return self.beta ** self.alpha

    @property
    def slope_at_zero(self) -> float:
        return self._slope


@njit(cache=True)
def saturate(x, alpha, beta, delta, slope):
    """Eq. 9 for one value; ``slope`` = delta^(alpha-1). (Compiled: the learning law calls
    it for every joint at every sample. min(|x|, beta)^alpha covers both outer pieces.)"""
    ax = abs(x)
    if ax <= delta:
        return slope * x
    return math.copysign(min(ax, beta) ** alpha, x)


@njit(cache=True)
def _saturated(x, alpha, beta, delta, slope):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = saturate(x[i], alpha, beta, delta, slope)
    return out
