"""Hybrid Modelica models → FMUs with events, through FMI 2 and 3, Co-Simulation and Model
Exchange, run by the master; each against an analytic solution or a difference equation
worked out here by hand, and the bouncing ball against the Modelica Reference-FMUs'."""

from pathlib import Path

import numpy as np
import pytest

from cosim.export import build
from cosim.fmu_tools import SimulationSettings, simulate
from cosim.modelica import UnsupportedConstruct, load

MODELS = Path(__file__).parent / "modelica"
REFERENCE = Path(__file__).parent / "data" / "reference-fmus"
G, E = 9.81, 0.7
RUNS = [(2, "cs"), (3, "me"),  # the default suite; the other two in the slow one
        pytest.param(2, "me", marks=pytest.mark.slow), pytest.param(3, "cs", marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("event-fmus")
    cache = {}

    def fmu(name: str, version: int) -> Path:
        if (name, version) not in cache:
            cache[name, version] = build(name, version, out, MODELS / f"{name}.mo").path
        return cache[name, version]

    return fmu


def run(path, interface, stop, step, **settings):
    """Through the master. CS: the FMU's Dormand-Prince at rtol 1e-8; ME: the master's
    CVODE (BDF), at 1e-9 (at 1e-8 its error reaches 1.0e-6 s by the 11th bounce)."""
    tolerance = 1e-8 if interface == "cs" else 1e-9
    result = simulate(path, SimulationSettings(stop_time=stop, step=step, tolerance=tolerance,
                                               interface=interface, **settings))
    return result.time, {n: c[:, 0] for n, c in zip(result.names, result.columns)}


def event_times(stamps: np.ndarray) -> np.ndarray:
    """The distinct times a 'time of the last event' output took (its start value -1 left out)."""
    return np.unique(stamps[stamps >= 0])


def bounce_times(n: int, h0: float = 1.0) -> np.ndarray:
    """Analytic: the first fall takes sqrt(2 h0 / g); each flight after bounce k lasts 2 v_k / g."""
    t, v = [np.sqrt(2 * h0 / G)], np.sqrt(2 * G * h0)
    for _ in range(n - 1):
        v *= E
        t.append(t[-1] + 2 * v / G)
    return np.array(t)


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_bouncing_ball_bounces_at_the_analytic_times(fmus, version, interface):
    """reinit(v, -e*pre(v)) when h < 0: every bounce within 1e-6 s of the analytic time at
    rtol 1e-8, and the ball comes to rest when a bounce would be slower than v_min."""
    time, y = run(fmus("BouncingBall", version), interface, stop=3.0, step=0.01)
    bounces = event_times(y["t_bounce"])
    assert len(bounces) == 11 and y["bounces"][-1] == 11
    assert np.abs(bounces - bounce_times(11)).max() < 1e-6
    # At rest from the 11th bounce on (it would leave at E**11 * 4.43 m/s < v_min): v = 0, h = 0.
    rest = time > bounces[-1]
    assert np.abs(y["v"][rest]).max() == 0.0 and np.abs(y["h"][rest]).max() < 1e-6
    # Between bounces the flight is a parabola: h, v against the analytic ones.
    last = np.searchsorted(bounces, time, side="right") - 1
    v_after = np.sqrt(2 * G) * E ** np.arange(1, 12)
    flying = (last >= 0) & ~rest
    tau = time[flying] - bounces[last[flying]]
    v0 = v_after[last[flying]]
    assert np.abs(y["v"][flying] - (v0 - G * tau)).max() < 1e-5
    assert np.abs(y["h"][flying] - (v0 * tau - G * tau**2 / 2)).max() < 1e-5


@pytest.mark.parametrize("version", [2, 3])
def test_the_bouncing_ball_matches_the_reference_fmus(fmus, version):
    """The Reference-FMUs' BouncingBall (its own C code, through Model Exchange) and ours,
    written in Modelica, follow the same path."""
    ref_time, ref = run(REFERENCE / f"fmi{version}" / "BouncingBall.fmu", "me", stop=3.0, step=0.01)
    time, ours = run(fmus("BouncingBall", version), "cs", stop=3.0, step=0.01)
    assert np.array_equal(ref_time, time)
    assert np.abs(ours["h"] - ref["h"]).max() < 1e-5
    assert np.abs(ours["v"] - ref["v"]).max() < 1e-4


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_coulomb_friction_mass_reverses_every_half_period_then_sticks(fmus, version, interface):
    """m x'' = -k x - F_c sign(v): each half-period (pi for m = k = 1) ends in a reversal,
    the amplitude falling by 2 F_c / k; at x = 0.04, |k x| <= F_c and the mass sticks."""
    time, y = run(fmus("CoulombMass", version), interface, stop=16.0, step=0.05)
    reversals = event_times(y["t_reversal"])
    assert np.abs(reversals - np.pi * np.arange(1, 5)).max() < 1e-6
    assert y["reversals"][-1] == 4 and y["direction"][-1] == 0
    stuck = time > 4 * np.pi + 0.05
    assert np.abs(y["x"][stuck] - 0.04).max() < 1e-7 and np.abs(y["v"][stuck]).max() == 0.0
    # The first half-period, about the centre F_c / k: x = F_c + (1 - F_c) cos t.
    first = time < np.pi
    assert np.abs(y["x"][first] - (0.12 + 0.88 * np.cos(time[first]))).max() < 1e-7


@pytest.mark.parametrize("version, interface", RUNS)
def test_a_sampled_pi_follows_its_difference_equation(fmus, version, interface):
    """when sample(0, Ts): e = r - y; I = pre(I) + Ki Ts e; u = Kp e + I, around a plant
    tau y' = -y + u: with the control held, y_{k+1} = a y_k + (1 - a) u_k, a = exp(-Ts/tau).
    At a communication point on a tick the output is the value after the tick's event."""
    ts, kp, ki, tau, r = 0.1, 2.0, 1.0, 0.5, 1.0
    a = np.exp(-ts / tau)
    y, integral, u_by_hand = 0.0, 0.0, []
    for _ in range(20):
        e = r - y
        integral += ki * ts * e
        u = kp * e + integral
        u_by_hand.append(u)
        y = a * y + (1 - a) * u
    time, out = run(fmus("SampledPI", version), interface, stop=1.95, step=0.05)
    later = time > 0  # (a CS FMU handles the tick at the start time in its first step)
    k = np.floor(time[later] / ts + 1e-9).astype(int)  # the last tick at or before each point
    assert np.abs(out["u"][later] - np.array(u_by_hand)[k]).max() < 5e-8


@pytest.mark.parametrize("version, interface", RUNS)
def test_relations_switch_exactly_where_they_change(fmus, version, interface):
    """if time >= 1.5 and x < 0.5: x = 0, then t - 1.5, then 0.5 from t = 2 on, exactly
    (the integrator stops at both switches); noEvent(...) is the same relation, literal.
    Model Exchange's indicators are shifted by 1e-9 of their scale (the hysteresis that
    makes an importer stopping on a crossing see it): the switches move by ~3e-9 s."""
    time, y = run(fmus("TimedStep", version), interface, stop=3.0, step=0.1)
    expected = np.clip(time - 1.5, 0.0, 0.5)
    assert np.abs(y["x"] - expected).max() < (1e-9 if interface == "cs" else 1e-8)


def test_the_fmu_declares_its_event_indicators(fmus):
    from fmpy import read_model_description

    assert read_model_description(str(fmus("TimedStep", 2))).numberOfEventIndicators == 2
    md3 = read_model_description(str(fmus("TimedStep", 3)))
    assert md3.numberOfEventIndicators == 2
    variables = {v.name: v for v in read_model_description(str(fmus("BouncingBall", 2))).modelVariables}
    assert variables["bounces"].variability == "discrete"
    assert variables["h"].variability == "continuous"


def test_an_unsupported_event_construct_is_refused_with_its_line(tmp_path):
    model = tmp_path / "Odd.mo"
    model.write_text("model Odd\n  Real x(start = 1);\n  discrete Real c;\nequation\n  der(x) = -x;\n"
                     "  when terminal() then\n    c = 1;\n  end when;\nend Odd;\n")
    with pytest.raises(UnsupportedConstruct, match=r"Odd\.mo:6: unsupported construct: .*terminal\(\)"):
        load(model, "Odd")


@pytest.mark.parametrize("tolerance", [1e-4, 1e-5])
def test_stopping_at_events_costs_no_accuracy(tmp_path, tolerance):
    """x'' = -x against cos(t) over 20 s, with and without an event at each of its 6 zero
    crossings, at a loose tolerance (long steps). The integrator restarts from the located
    point, so that point is only as good as the dense output: Dormand-Prince's own (5th
    order) keeps the error of the run within 1.5x the run without events; the cubic Hermite
    interpolant made it 4-5x."""
    errors = {}
    for model in ("Plain", "Crossing"):
        fmu = build(model, 2, tmp_path, MODELS / "Oscillators.mo").path
        result = simulate(fmu, SimulationSettings(stop_time=20.0, step=0.5, tolerance=tolerance,
                                                  interface="cs"))
        errors[model] = np.abs(result.column("x")[:, 0] - np.cos(result.time)).max()
        if model == "Crossing":
            crossings = event_times(result.column("t_cross")[:, 0])
            assert len(crossings) == 6
            assert np.abs(crossings - (np.arange(1, 7) - 0.5) * np.pi).max() < 5 * errors["Plain"]
    assert errors["Crossing"] < 1.5 * errors["Plain"]
