"""Initial equations beyond start values: a steady state (der(x) = 0), a condition on the
acceleration with the position fixed, an implicit equation, solved by Newton's method in the
FMU at initialisation; each against its solution by hand."""

from pathlib import Path

import numpy as np
import pytest

from cosim.causalize import causalize
from cosim.export import build
from cosim.fmu_tools import SimulationSettings, simulate
from cosim.modelica import load

MODELS = Path(__file__).parent / "modelica"
RUNS = [(2, "cs"), (3, "me"),  # the default suite; the other two in the slow one
        pytest.param(2, "me", marks=pytest.mark.slow), pytest.param(3, "cs", marks=pytest.mark.slow)]


def run(tmp_path, model, version, interface, **values):
    fmu = build(model, version, tmp_path, MODELS / f"{model}.mo").path
    result = simulate(fmu, SimulationSettings(stop_time=1.0, step=0.1, tolerance=1e-9,
                                              interface=interface, values=values))
    return result.time, {n: c[:, 0] for n, c in zip(result.names, result.columns)}


@pytest.mark.parametrize("version, interface", RUNS)
@pytest.mark.parametrize("force", [2.0, -3.0])
def test_a_steady_state_start_stays_at_rest(tmp_path, version, interface, force):
    """der(x) = 0, der(v) = 0: x = F / k, v = 0, for the F set before initialisation, and
    the mass stays there."""
    _, y = run(tmp_path, "SpringEquilibrium", version, interface, F=force)
    assert np.abs(y["x"] - force / 4).max() < 1e-10 and np.abs(y["v"]).max() < 1e-10


@pytest.mark.parametrize("version, interface", RUNS)
def test_initial_equations_solve_the_states_not_fixed(tmp_path, version, interface):
    """x fixed at 0.1; der(v) = 0 gives v = (F - k x) / c = 3.2; r^3 + r = 10 gives r = 2."""
    _, y = run(tmp_path, "DriftingSpring", version, interface)
    assert y["x"][0] == pytest.approx(0.1, abs=1e-12)
    assert y["v"][0] == pytest.approx((2 - 4 * 0.1) / 0.5, abs=1e-10)
    assert np.abs(y["r"] - 2.0).max() < 1e-10


def test_the_casadi_model_starts_from_the_same_solution():
    ode = causalize(load(MODELS / "DriftingSpring.mo", "DriftingSpring"))
    assert np.asarray(ode.x0(ode.parameters()), float).ravel() == pytest.approx([0.1, 3.2, 2.0], abs=1e-12)
    assert ode.generated.free_states == [1, 2]


def test_the_fmu_marks_the_solved_states_approximate(tmp_path):
    from fmpy import read_model_description

    fmu = build("DriftingSpring", 3, tmp_path, MODELS / "DriftingSpring.mo").path
    initial = {v.name: v.initial for v in read_model_description(str(fmu)).modelVariables}
    assert (initial["x"], initial["v"], initial["r"]) == ("exact", "approx", "approx")
