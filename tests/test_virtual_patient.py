"""RehabLib.VirtualPatient: the intended reach, the impedance, strength, fatigue, noise."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.causalize import causalize
from cosim.modelica import library_path, load

A = np.array([0.45, -0.15, 0.25])
B = np.array([0.45, 0.15, 0.25])


@pytest.fixture(scope="module")
def patient():
    return causalize(load(library_path(), "VirtualPatient"))


def outputs(ode, t, state, x, v, p):
    z = np.asarray(ode.algebraics(t, state, np.r_[x, v], p)).ravel()
    names = [n.name for n in ode.dae.algebraics]
    value = lambda name: z[names.index(name)]
    force = np.asarray(ode.g(t, state, np.r_[x, v], p)).ravel()
    return value, force


def test_intended_motion_is_minimum_jerk(patient):
    p = patient.parameters(quality=1.0)
    T, pause = 1.5, 0.5
    for t, expected in ((0.0, A), (T / 2, (A + B) / 2), (T, B), (T + pause / 2, B),
                        (T + pause + T / 2, (A + B) / 2), (2 * (T + pause), A)):
        value, _ = outputs(patient, t, [0, 0], A, np.zeros(3), p)
        np.testing.assert_allclose([value(f"x_int[{k}]") for k in (1, 2, 3)], expected, atol=1e-12)
    # Peak speed of a minimum-jerk reach: 1.875 |B - A| / T, at mid-reach; zero at the ends.
    value, _ = outputs(patient, T / 2, [0, 0], A, np.zeros(3), p)
    assert value("v_int[2]") == pytest.approx(1.875 * 0.3 / T, rel=1e-12)
    for t in (0.0, T, T + pause):
        value, _ = outputs(patient, t, [0, 0], A, np.zeros(3), p)
        assert abs(value("v_int[2]")) < 1e-12


def test_impedance_rises_with_activation(patient):
    p = patient.parameters(quality=1.0)
    x, v = A + np.array([0.0, -0.01, 0.0]), np.array([0.0, 0.02, 0.0])
    for activation in (0.0, 0.5, 1.0):
        _, force = outputs(patient, 0.0, [activation, 0.0], x, v, p)
        K, Bd = 100 + 600 * activation, 5 + 25 * activation
        np.testing.assert_allclose(force, K * (A - x) + Bd * (np.zeros(3) - v), rtol=1e-12, atol=1e-12)


def test_force_never_exceeds_the_available_strength(patient):
    p = patient.parameters(quality=0.0, F_max=30.0)  # the noise cannot break the limit either
    rng = np.random.default_rng(0)
    for _ in range(200):
        state = [rng.uniform(0, 1), rng.uniform(0, 0.8)]
        x, v = A + rng.normal(scale=0.3, size=3), rng.normal(scale=1.0, size=3)
        _, force = outputs(patient, rng.uniform(0, 10), state, x, v, p)
        assert np.linalg.norm(force) <= 30.0 * (1 - state[1]) * (1 + 1e-12)


def test_fatigue_builds_under_effort_and_recovers(patient):
    p = patient.parameters(quality=1.0, fatigue_rate=0.05, recovery_rate=0.01)
    far = A + np.array([0.0, 0.0, -0.3])  # the robot holds the hand away: a large demand
    work = solve_ivp(lambda t, s: patient.rhs(t, s, np.r_[far, np.zeros(3)], p), (0, 60), [0, 0],
                     rtol=1e-9, atol=1e-12)
    fatigue = work.y[1, -1]
    assert work.y[0, -1] == pytest.approx(1.0, abs=1e-6)  # full activation
    # The force is capped at the available F_max (1 - f) from the first milliseconds on (the
    # demand, 30 N + 180 N x activation, exceeds F_max = 40 N once activation > 0.06), so
    # df/dt = 0.05 (1 - f)^2 - 0.01 f; integrated here apart from the model it gives
    # f(60 s) = 0.61695 (the fixed point, 5 f^2 - 11 f + 5 = 0 -> 0.642, is not reached yet).
    alone = solve_ivp(lambda t, f: 0.05 * (1 - f) ** 2 - 0.01 * f, (0, 60), [0.0], rtol=1e-12, atol=1e-14)
    assert fatigue == pytest.approx(alone.y[0, -1], rel=1e-5)  # the uncapped first ms: 1e-6
    rest = solve_ivp(lambda t, s: patient.rhs(t, s, np.r_[A, np.zeros(3)], p), (0, 0.5),
                     work.y[:, -1], rtol=1e-9, atol=1e-12)
    assert rest.y[1, -1] < fatigue  # at the target, effort vanishes and fatigue recovers


def test_noise_is_signal_dependent_and_scales_with_quality(patient):
    x, v = A + np.array([0.0, -0.02, 0.0]), np.zeros(3)
    t = np.linspace(0, 100, 20001)
    still = {f"x_B[{k + 1}]": A[k] for k in range(3)}  # the intended point stays at A
    clean = outputs(patient, 0.0, [0.5, 0.0], x, v, patient.parameters(quality=1.0, **still))[1][1]
    for quality in (0.0, 0.5, 1.0):
        p = patient.parameters(quality=quality, **still)
        ratio = np.array([outputs(patient, tk, [0.5, 0.0], x, v, p)[1][1] / clean - 1 for tk in t])
        assert np.std(ratio) == pytest.approx(0.3 * (1 - quality), rel=0.05, abs=1e-12)


def test_feedforward_pushes_the_anticipated_load_along_the_intended_motion(patient):
    p = patient.parameters(quality=1.0, F_anticipated=12.0, F_max=100.0)
    T = 1.5
    value, _ = outputs(patient, T / 2, [0, 0], A, np.zeros(3), p)
    on_path = np.array([value(f"x_int[{k}]") for k in (1, 2, 3)])
    v_int = np.array([value(f"v_int[{k}]") for k in (1, 2, 3)])
    _, force = outputs(patient, T / 2, [0.3, 0], on_path, v_int, p)  # hand exactly on the plan
    np.testing.assert_allclose(force, 12.0 * v_int / np.sqrt(v_int @ v_int + 0.01 ** 2), rtol=1e-12)
    _, at_rest = outputs(patient, 0.0, [0.3, 0], A, np.zeros(3), p)  # no intended motion, no push
    np.testing.assert_allclose(at_rest, 0.0, atol=1e-12)
