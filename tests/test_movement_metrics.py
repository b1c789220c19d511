"""Movement metrics of study B against closed forms and the reference SPARC value."""

import numpy as np
import pytest

from cosim.analysis.movement import ldlj, mean_speed, smoothness_sm, sparc, speed_profile


def minimum_jerk(T=1.2, D=0.3, fs=1000.0):
    t = np.arange(0, T + 0.5 / fs, 1 / fs)
    tau = t / T
    x = D * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)
    return t, np.column_stack([x, 0 * x, 0 * x])


@pytest.mark.parametrize("T, D", [(1.2, 0.3), (0.6, 0.1), (2.5, 0.45)])
def test_sm_of_minimum_jerk_is_sqrt_360(T, D):
    t, x = minimum_jerk(T, D)
    # 1 kHz sampling: central differences lose up to 0.7 % where the jerk peaks, at the ends.
    assert smoothness_sm(t, x) == pytest.approx(np.sqrt(360), rel=1e-2)


def test_sparc_reference_value():
    t = np.arange(-1, 1, 0.01)
    assert sparc(np.exp(-5 * t ** 2), 100.0) == pytest.approx(-1.41403, abs=1e-5)


@pytest.mark.parametrize("T, D", [(1.2, 0.3), (0.6, 0.1), (2.5, 0.45)])
def test_ldlj_of_minimum_jerk_is_its_closed_form(T, D):
    """v = (D/T) 30 tau^2 (1 - tau)^2 peaks at 1.875 D/T and int v''^2 dt = 720 D^2 / T^5, so
    LDLJ = -ln(T^3 / v_peak^2 int v''^2 dt) = -ln(720 / 1.875^2) = -5.3220 for every T and D."""
    fs = 1000.0
    t = np.arange(0, T + 0.5 / fs, 1 / fs)
    tau = t / T
    speed = D / T * 30 * tau ** 2 * (1 - tau) ** 2
    # numpy.gradient's one-sided differences where v'' jumps from 0 (the ends) lose up to
    # 0.25 % at 1 kHz (first order in 1/fs); a wrong power of T would move it by 2 |ln T|.
    assert ldlj(t, speed) == pytest.approx(-np.log(720 / 1.875 ** 2), rel=3e-3)


def test_mean_speed():
    t, x = minimum_jerk(1.2, 0.3)
    assert mean_speed(t, x) == pytest.approx(0.3 / 1.2, rel=1e-9)


def test_noisier_movement_scores_worse_on_all_three():
    t, x = minimum_jerk(1.2, 0.3)
    rng = np.random.default_rng(0)
    tremor = 0.002 * np.sin(2 * np.pi * 6 * t)[:, None] * np.array([1.0, 0.5, 0.0])
    jerky = x + tremor + 1e-4 * np.cumsum(rng.normal(size=x.shape), axis=0) / 30
    fs = 1000.0
    smooth_speed, jerky_speed = speed_profile(t, x), speed_profile(t, jerky)
    assert smoothness_sm(t, jerky) > smoothness_sm(t, x)
    assert sparc(jerky_speed, fs) < sparc(smooth_speed, fs)
    assert ldlj(t, jerky_speed) < ldlj(t, smooth_speed)
