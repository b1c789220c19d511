"""Movement-quality metrics for study B: the paper's smoothness S_m, mean speed, and the
field's current smoothness measures SPARC and LDLJ.

- ``smoothness_sm`` (study B, eq. 8): S_m = sqrt(1/2 int |x'''|^2 dt * T^5 / D^2), T the
  movement time, D the distance; dimensionless, lower is smoother (a minimum-jerk reach
  scores sqrt(360) = 18.97).
- ``sparc``: spectral arc length of the speed profile (Balasubramanian, Melendez-Calderon,
  Roby-Brami and Burdet 2015): the arc length of the normalised, zero-padded Fourier
  magnitude spectrum up to an adaptive cut-off (at most 10 Hz, where the spectrum last
  exceeds 5 % of its peak); closer to zero is smoother.
- ``ldlj``: log dimensionless jerk of the speed profile (Balasubramanian et al. 2015),
  -ln(T^3 / v_peak^2 int |v''|^2 dt); closer to zero is smoother.

Derivatives of sampled signals are central differences (``numpy.gradient``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["smoothness_sm", "mean_speed", "sparc", "ldlj", "speed_profile"]


def _derivative(y: np.ndarray, t: np.ndarray, order: int) -> np.ndarray:
    for _ in range(order):
        y = np.gradient(y, t, axis=0)
    return y


def speed_profile(t, position) -> np.ndarray:
    """|x'| of a sampled path, position shape (n, dims)."""
    velocity = _derivative(np.asarray(position, float), np.asarray(t, float), 1)
    return np.linalg.norm(velocity.reshape(len(t), -1), axis=1)


def smoothness_sm(t, position) -> float:
    """S_m of eq. 8 for one movement sampled at times ``t`` (position shape (n, dims))."""
    t = np.asarray(t, float)
    x = np.asarray(position, float).reshape(len(t), -1)
    jerk = _derivative(x, t, 3)
    duration = t[-1] - t[0]
    distance = np.linalg.norm(x[-1] - x[0])
    if distance <= 0:
        raise ValueError("S_m needs a movement with a non-zero distance")
    integral = np.trapezoid(np.sum(jerk ** 2, axis=1), t)
    return float(np.sqrt(0.5 * integral * duration ** 5 / distance ** 2))


def mean_speed(t, position) -> float:
    """Path length over movement time."""
    x = np.asarray(position, float).reshape(len(t), -1)
    return float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)) / (t[-1] - t[0]))


def sparc(speed, fs: float, padlevel: int = 4, fc: float = 10.0, amp_th: float = 0.05) -> float:
    """Spectral arc length of a speed profile sampled at ``fs`` Hz."""
    speed = np.asarray(speed, float)
    nfft = int(2 ** (np.ceil(np.log2(len(speed))) + padlevel))
    freq = np.arange(nfft) * fs / nfft
    spectrum = np.abs(np.fft.fft(speed, nfft))
    spectrum = spectrum / spectrum.max()
    band = freq <= fc
    freq, spectrum = freq[band], spectrum[band]
    above = np.flatnonzero(spectrum >= amp_th)
    freq, spectrum = freq[above[0]:above[-1] + 1], spectrum[above[0]:above[-1] + 1]
    df = np.diff(freq) / (freq[-1] - freq[0])
    return float(-np.sum(np.sqrt(df ** 2 + np.diff(spectrum) ** 2)))


def ldlj(t, speed) -> float:
    """Log dimensionless jerk of a speed profile."""
    t = np.asarray(t, float)
    speed = np.asarray(speed, float)
    jerk = _derivative(speed, t, 2)
    duration = t[-1] - t[0]
    return float(-np.log(duration ** 3 / speed.max() ** 2 * np.trapezoid(jerk ** 2, t)))
