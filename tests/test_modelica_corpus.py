"""Language features, one small model each (tests/modelica/Language.mo), compiled to FMI 2 and
3 FMUs, run through both interfaces by the master, against SciPy integrating the model's
equations written here by hand."""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.export import build
from cosim.fmu_tools import SimulationSettings, simulate

SOURCE = Path(__file__).parent / "modelica" / "Language.mo"
RUNS = [(2, "cs"), (3, "me"),  # the default suite; the other two in the slow one
        pytest.param(2, "me", marks=pytest.mark.slow), pytest.param(3, "cs", marks=pytest.mark.slow)]

# model: (right-hand side by hand, initial state, outputs from the state by hand)
BY_HAND = {
    "RecordParameters": (lambda t, x: [-2 / 2 * x[0]], [1.0], lambda x: {"x": x[0]}),
    "EnumerationSwitch": (lambda t, x: [-x[0]], [1.0], lambda x: {"x": x[0]}),
    "PackageScope": (lambda t, x: [-9.81 * x[0] ** 2 / 10], [1.0], lambda x: {"x": x[0]}),
    "Redeclared": (lambda t, x: [-3 * x[0]], [1.0], lambda x: {"x": x[0]}),
    "ImportedFunction": (lambda t, x: [-2 * x[0]], [1.0], lambda x: {"x": x[0]}),
    "MatrixOscillator": (lambda t, x: [x[1], -4 * x[0] - 0.2 * x[1]], [1.0, 0.0],
                         lambda x: {"x1": x[0], "spread": np.max(x, axis=0) - np.min(x, axis=0),
                                    "energy": x[0] ** 2 + x[1] ** 2}),
    "RLCircuit": (lambda t, x: [(4 - 2 * x[0]) / 0.5], [0.0], lambda x: {"i": x[0]}),
    "ForChain": (lambda t, x: [-x[0], x[0] - x[1], x[1] - x[2], x[2] - x[3]], [1.0, 0, 0, 0],
                 lambda x: {"last": x[3]}),
    "AlgorithmSection": (lambda t, x: [-0.5 * x[0] if x[0] < 0.5 else -x[0]], [1.0],
                         lambda x: {"x": x[0]}),
    "FunctionLoop": (lambda t, x: [-(1 + 2 * x[0] + 3 * x[0] ** 2) / 10], [1.0], lambda x: {"x": x[0]}),
    "MatrixImplicit": (lambda t, x: list(np.linalg.solve([[2, 0.5], [0.5, 1]], -np.asarray(x))),
                       [1.0, -1.0], lambda x: {"v1": x[0], "v2": x[1]}),
    "InitialValue": (lambda t, x: [-x[0]], [3.0], lambda x: {"x": x[0]}),
    "CalculatedParameter": (lambda t, x: [-1.5 * x[0]], [1.0], lambda x: {"x": x[0]}),
    "ExtendsModified": (lambda t, x: [3 * (2 - x[0])], [0.0], lambda x: {"x": x[0]}),
    "CrossProduct": (lambda t, x: list(np.cross([0, 0, 2], x)), [1.0, 0, 0],
                     lambda x: {"w1": x[0], "w2": x[1]}),
    "TimeDriven": (lambda t, x: [np.sin(t) - x[0]], [0.0], lambda x: {"x": x[0]}),
    "CoulombDrive": (lambda t, x: [1 - 0.4 * np.sign(x[0])], [0.1], lambda x: {"v": x[0]}),
    "MultipleOutputs": (lambda t, x: [np.arctan2(1, x[0]) - np.hypot(x[0], 1)], [1.0], lambda x: {"x": x[0]}),
    "ForRelations": (lambda t, x: [-(v if v > 0.5 else 0.5 * v) for v in x], [1.0, 0.8, 0.6],
                     lambda x: {"x1": x[0], "x3": x[2]}),
    "MinimalArm": (lambda t, x: [x[1], (-9.81 * 0.5 * np.sin(x[0]) - 0.1 * x[1]) / 0.25], [1.0, 0.0],
                   lambda x: {"q": x[0]}),
}


@pytest.mark.parametrize("model", sorted(BY_HAND))
@pytest.mark.parametrize("version, interface", RUNS)
def test_the_model_runs_as_its_equations_by_hand(tmp_path, model, version, interface):
    rhs, x0, outputs = BY_HAND[model]
    fmu = build(model, version, tmp_path, SOURCE).path
    result = simulate(fmu, SimulationSettings(stop_time=2.0, step=0.02, tolerance=1e-9,
                                              interface=interface))
    states = solve_ivp(rhs, (0, 2), x0, t_eval=result.time, rtol=1e-12, atol=1e-12).y
    for name, expected in outputs(states).items():
        assert np.abs(result.column(name)[:, 0] - expected).max() < 1e-6, name


@pytest.mark.parametrize("version, interface", RUNS)
def test_an_if_equation_switches_at_its_event(tmp_path, version, interface):
    """x = -1 + 2 t until x = 0 at t = 0.5, then t - 0.5: exactly, the integrator stopping there."""
    fmu = build("IfEquation", version, tmp_path, SOURCE).path
    result = simulate(fmu, SimulationSettings(stop_time=1.0, step=0.05, tolerance=1e-9,
                                              interface=interface))
    t = result.time
    assert np.abs(result.column("x")[:, 0] - np.where(t < 0.5, -1 + 2 * t, t - 0.5)).max() < 1e-9


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_failed_assertion_is_an_fmu_error_with_its_message(tmp_path, version, interface):
    """assert(x > 0.5, ...) with x = exp(-t): checked after every integrator step (CS) or
    completed step (ME), it fails within a step of t = ln 2."""
    from cosim.master import CosimulationError

    fmu = build("Asserted", version, tmp_path, SOURCE).path
    with pytest.raises(CosimulationError, match=r"Asserted.*assertion failed at t = 0\.69[0-9]*: "
                                                r"x fell below 0\.5") as info:
        simulate(fmu, SimulationSettings(stop_time=2.0, step=0.001, tolerance=1e-9,
                                         interface=interface))
    assert np.log(2) - 0.001 <= info.value.time <= np.log(2) + 0.001
