"""Higher-index models reduced by Pantelides' algorithm and dummy derivatives, compiled to
FMUs, and checked against solutions worked out here by hand (analytic, or SciPy on the
minimal-coordinate equations)."""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.causalize import causalize
from cosim.export import build
from cosim.fmu_tools import SimulationSettings, simulate
from cosim.index_reduction import IndexReductionError, is_index_one
from cosim.modelica import load

MODELS = Path(__file__).parent / "modelica"
RUNS = [(2, "cs"), (3, "me"),  # the default suite; the other two in the slow one
        pytest.param(2, "me", marks=pytest.mark.slow), pytest.param(3, "cs", marks=pytest.mark.slow)]


def run(tmp_path, model, version, interface, stop):
    fmu = build(model, version, tmp_path, MODELS / f"{model}.mo").path
    result = simulate(fmu, SimulationSettings(stop_time=stop, step=0.01, tolerance=1e-9,
                                              interface=interface))
    return result.time, {n: c[:, 0] for n, c in zip(result.names, result.columns)}


@pytest.mark.parametrize("model", ["RigidInertias", "GearedInertias", "ConstrainedMass", "Pendulum"])
def test_each_model_is_of_higher_index_as_written(model):
    """(Otherwise the tests below would not test the reduction.)"""
    from cosim.state_aliases import merge_aliased_states

    assert not is_index_one(merge_aliased_states(load(MODELS / f"{model}.mo", model)))


@pytest.mark.parametrize("version, interface", RUNS)
def test_two_inertias_on_one_shaft_accelerate_as_one(tmp_path, version, interface):
    """J_a w' = T - tau, J_b w' = tau with one angle: w = T t / (J_a + J_b)."""
    time, y = run(tmp_path, "RigidInertias", version, interface, stop=2.0)
    expected = 1.0 * time / (0.01 + 0.03)
    assert np.abs(y["w_a"] - expected).max() < 1e-8 * expected.max()
    assert np.abs(y["w_b"] - expected).max() < 1e-8 * expected.max()


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_gear_reflects_the_load_inertia_by_the_square_of_its_ratio(tmp_path, version, interface):
    """phi_m = n phi_l, tau_l = n tau_m: the load accelerates at n T / (n^2 J_m + J_l)."""
    time, y = run(tmp_path, "GearedInertias", version, interface, stop=2.0)
    n, J_m, J_l, T = 20.0, 0.001, 0.5, 0.1
    acceleration = n * T / (n**2 * J_m + J_l)
    assert np.abs(y["w_l"] - acceleration * time).max() < 1e-8 * acceleration * time[-1]
    assert np.abs(y["phi_l"] - acceleration * time**2 / 2).max() < 1e-8


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_prescribed_motion_needs_the_force_of_its_second_derivative(tmp_path, version, interface):
    """x = A sin(w t) with m x'' = F - k x: F = k x - m A w^2 sin(w t) (differentiated twice)."""
    time, y = run(tmp_path, "ConstrainedMass", version, interface, stop=2.0)
    m, k, A, w = 2.0, 50.0, 0.1, 3.0
    assert np.abs(y["F"] - (k - m * w**2) * A * np.sin(w * time)).max() < 1e-12


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_cartesian_pendulum_swings_as_its_angle_equation(tmp_path, version, interface):
    """x^2 + y^2 = L^2 (index 3) against theta'' = -(g/L) sin(theta) from 0.5 rad, by SciPy."""
    time, y = run(tmp_path, "Pendulum", version, interface, stop=3.0)
    theta = solve_ivp(lambda t, s: [s[1], -9.81 * np.sin(s[0])], (0, 3), [0.5, 0], t_eval=time,
                      rtol=1e-12, atol=1e-12).y[0]
    assert np.abs(y["x"] - np.sin(theta)).max() < 1e-6
    assert np.abs(y["y"] + np.cos(theta)).max() < 1e-6


def test_the_pendulum_keeps_the_horizontal_position_and_velocity_as_states():
    """At the start (hanging, 0.5 rad out) x determines y well, y does not determine x."""
    assert causalize(load(MODELS / "Pendulum.mo", "Pendulum")).state_names == ["x", "vx"]


def test_a_constraint_on_an_input_cannot_be_differentiated(tmp_path):
    model = tmp_path / "Driven.mo"
    model.write_text("model Driven\n  input Real u;\n  Real x(start = 0);\n  Real v;\n  Real F;\n"
                     "equation\n  der(x) = v;\n  der(v) = F;\n  x = u;\nend Driven;\n")
    with pytest.raises(IndexReductionError, match=r"Driven: index reduction needs the derivative of "
                                                  r"the equation .* which involves an input"):
        causalize(load(model, "Driven"))
