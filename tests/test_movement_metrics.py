"""Movement metrics of study B against closed forms and the reference SPARC value."""

import numpy as np
import pytest

from cosim.analysis.movement import ldlj, mean_speed, smoothness_sm, sparc, speed_profile


START = np.array([0.45, -0.15, 0.25])  # a reach in a section: neither at t = 0 nor at the origin


def minimum_jerk(T=1.2, D=0.3, fs=1000.0, t0=0.0, direction=(1.0, 0.0, 0.0)):
    t = np.arange(0, T + 0.5 / fs, 1 / fs)
    tau = t / T
    s = D * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)
    return t0 + t, START + s[:, None] * np.asarray(direction) / np.linalg.norm(direction)


@pytest.mark.parametrize("T, D, t0", [(1.2, 0.3, 0.0), (0.6, 0.1, 7.5), (2.5, 0.45, 31.0)])
def test_sm_of_minimum_jerk_is_sqrt_360(T, D, t0):
    t, x = minimum_jerk(T, D, t0=t0, direction=(0.3, -1.0, 0.5))
    # 1 kHz sampling: central differences lose up to 0.7 % where the jerk peaks, at the ends.
    assert smoothness_sm(t, x) == pytest.approx(np.sqrt(360), rel=1e-2)


def test_speed_profile_of_minimum_jerk_is_its_derivative():
    """|x'| = (D/T) 30 tau^2 (1 - tau)^2; central differences are second order, one-sided at
    the two ends: within 1e-5 m/s of 0.38 m/s peak at 1 kHz."""
    t, x = minimum_jerk(1.2, 0.3, t0=4.0, direction=(1.0, 2.0, -0.5))
    tau = (t - t[0]) / 1.2
    np.testing.assert_allclose(speed_profile(t, x), 0.3 / 1.2 * 30 * tau ** 2 * (1 - tau) ** 2, atol=1e-5)


def test_sm_refuses_a_movement_that_ends_where_it_started():
    t, x = minimum_jerk(1.0, 0.2)
    back = np.concatenate([x, x[::-1]])
    with pytest.raises(ValueError, match="^S_m needs a movement with a non-zero distance$"):
        smoothness_sm(np.arange(len(back)) / 1000.0, back)


def test_sparc_reference_value():
    t = np.arange(-1, 1, 0.01)
    assert sparc(np.exp(-5 * t ** 2), 100.0) == pytest.approx(-1.41403, abs=1e-5)


def test_sparc_cuts_the_spectrum_at_10_hz_by_default():
    """Balasubramanian et al. (2015): the arc length is taken up to at most 10 Hz; a tremor at
    10.5 Hz above the 5 % threshold lies beyond it, one at 9 Hz within."""
    t = np.arange(-1, 1, 0.005)
    bell = np.exp(-5 * t ** 2)
    beyond, within = bell + 0.3 * np.sin(2 * np.pi * 10.5 * t), bell + 0.3 * np.sin(2 * np.pi * 9.0 * t)
    assert sparc(beyond, 200.0) == sparc(beyond, 200.0, fc=10.0) != sparc(beyond, 200.0, fc=11.0)
    assert sparc(within, 200.0) < sparc(bell, 200.0)


@pytest.mark.parametrize("T, D", [(1.2, 0.3), (0.6, 0.1), (2.5, 0.45)])
def test_ldlj_of_minimum_jerk_is_its_closed_form(T, D):
    """v = (D/T) 30 tau^2 (1 - tau)^2 peaks at 1.875 D/T and int v''^2 dt = 720 D^2 / T^5, so
    LDLJ = -ln(T^3 / v_peak^2 int v''^2 dt) = -ln(720 / 1.875^2) = -5.3220 for every T and D."""
    fs = 1000.0
    t = 3.0 + np.arange(0, T + 0.5 / fs, 1 / fs)  # a reach starting 3 s into a section
    tau = (t - t[0]) / T
    speed = D / T * 30 * tau ** 2 * (1 - tau) ** 2
    # numpy.gradient's one-sided differences where v'' jumps from 0 (the ends) lose up to
    # 0.25 % at 1 kHz (first order in 1/fs); a wrong power of T would move it by 2 |ln T|.
    assert ldlj(t, speed) == pytest.approx(-np.log(720 / 1.875 ** 2), rel=3e-3)


def test_ldlj_is_dimensionless_with_integer_microsecond_time_stamps():
    """A logger's integer time stamps (us) and speed in m/us: the same LDLJ as in seconds.
    (Integer arithmetic would overflow: a 3 s reach is 3e6 us, and (3e6)^3 > 2^63.)"""
    t_s = np.arange(0, 3.0 + 5e-4, 1e-3)
    tau = t_s / 3.0
    speed = 0.3 / 3.0 * 30 * tau ** 2 * (1 - tau) ** 2
    t_us = np.round(t_s * 1e6).astype(np.int64)
    assert ldlj(t_us, speed * 1e-6) == pytest.approx(ldlj(t_s, speed), rel=1e-9)


def test_mean_speed():
    t, x = minimum_jerk(1.2, 0.3, t0=12.0, direction=(0.0, 1.0, 1.0))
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
