"""Nonlinear algebraic loops solved in the FMU by a generated Newton iteration (CasADi's
fast_newton), checked against SciPy solving the same equations written here by hand; a loop
without a solution is an FMU error that says so, with the time."""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from cosim.cli import main
from cosim.export import build
from cosim.fmu_tools import SimulationSettings, simulate
from cosim.master import CosimulationError

MODELS = Path(__file__).parent / "modelica"
RUNS = [(2, "cs"), (3, "me"),  # the default suite; the other two in the slow one
        pytest.param(2, "me", marks=pytest.mark.slow), pytest.param(3, "cs", marks=pytest.mark.slow)]


def two_loops_by_hand(times):
    """x' = -z with z + sin z + w = x and w^3 + w = z, the loop solved by fsolve."""
    def loop(x):
        return fsolve(lambda v: [v[0] + np.sin(v[0]) + v[1] - x, v[1] ** 3 + v[1] - v[0]],
                      [0.5, 0.5], xtol=1e-14)[0]

    solution = solve_ivp(lambda t, x: [-loop(x[0])], (0, times[-1]), [1.0], t_eval=times,
                         rtol=1e-11, atol=1e-12)
    return np.array([loop(x) for x in solution.y[0]])


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_nonlinear_loop_is_solved_in_the_fmu(tmp_path, version, interface):
    fmu = build("TwoLoops", version, tmp_path, MODELS / "TwoLoops.mo").path
    result = simulate(fmu, SimulationSettings(stop_time=2.0, step=0.05, tolerance=1e-9,
                                              interface=interface))
    assert np.abs(result.column("y")[:, 0] - two_loops_by_hand(result.time)).max() < 1e-7


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_loop_without_a_solution_is_an_fmu_error_naming_the_time(tmp_path, version, interface):
    """y*y = x for x = 2 - t: Newton fails once x < 0, near t = 2."""
    fmu = build("SquareRoot", version, tmp_path, MODELS / "SquareRoot.mo").path
    with pytest.raises(CosimulationError, match=r"SquareRoot.*Newton iteration of a nonlinear "
                                                r"algebraic loop did not converge at t = 2") as info:
        simulate(fmu, SimulationSettings(stop_time=3.0, step=0.01, interface=interface))
    assert 1.99 <= info.value.time <= 2.02


def test_inspect_shows_the_loop_and_build_makes_the_fmu(tmp_path, capsys):
    assert main(["inspect", "TwoLoops", "--source", str(MODELS / "TwoLoops.mo")]) == 0
    assert "1 nonlinear" in capsys.readouterr().out
    assert main(["build", "TwoLoops", "--source", str(MODELS / "TwoLoops.mo"),
                 "--out", str(tmp_path)]) == 0
    assert (tmp_path / "fmi2" / "TwoLoops.fmu").is_file()
