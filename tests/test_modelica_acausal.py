"""Acausal models: components joined by connectors (potential and flow variables, connect),
compiled and checked against the same system's ODE written here by hand."""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.causalize import causalize
from cosim.export import build
from cosim.fmu_tools import SimulationSettings, simulate
from cosim.modelica import load

MODELS = Path(__file__).parent / "modelica"


def dc_motor_by_hand(t_end: float, times: np.ndarray) -> np.ndarray:
    """L i' = V - R i - k w, J w' = k i, phi' = w (V = 10, R = 1, L = 0.1, k = 0.5, J = 0.01)."""
    V, R, L, k, J = 10.0, 1.0, 0.1, 0.5, 0.01

    def rhs(t, y):
        i, phi, w = y
        return [(V - R * i - k * w) / L, w, k * i / J]

    return solve_ivp(rhs, (0, t_end), [0, 0, 0], t_eval=times, rtol=1e-12, atol=1e-12).y


def test_a_dc_motor_of_connected_components_has_one_shaft_angle():
    """The EMF's flange angle and the load's are one variable under two names (connect):
    one state, the other an algebraic alias (it was 'structurally singular')."""
    ode = causalize(load(MODELS / "Electromech.mo", "DCMotor"))
    assert ode.state_names == ["l.i", "load.phi", "load.w"]
    p = ode.parameters()
    x = np.array([0.3, 0.2, 5.0])
    i, _, w = x
    assert ode.rhs(0.0, x, [], p) == pytest.approx([(10 - i - 0.5 * w) / 0.1, w, 0.5 * i / 0.01], rel=1e-14)


@pytest.mark.parametrize("version, interface", [(2, "cs"), (3, "me"), pytest.param(2, "me", marks=pytest.mark.slow),
                                                pytest.param(3, "cs", marks=pytest.mark.slow)])
def test_the_dc_motor_fmu_follows_the_hand_written_ode(tmp_path, version, interface):
    """Through the master, within 1e-6 of the hand-written ODE at rtol 1e-9."""
    fmu = build("DCMotor", version, tmp_path, MODELS / "Electromech.mo").path
    result = simulate(fmu, SimulationSettings(stop_time=0.5, step=0.01, tolerance=1e-9,
                                              interface=interface))
    by_hand = dc_motor_by_hand(0.5, result.time)
    for row, name in enumerate(["current", "angle", "speed"]):
        assert np.abs(result.column(name)[:, 0] - by_hand[row]).max() < 1e-6 * np.abs(by_hand[row]).max()
