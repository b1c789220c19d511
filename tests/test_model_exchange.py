"""Model Exchange plants: the master integrates them with CVODE (cosim.model_exchange).

Checked against FMPy's own ME simulation with the same solver settings, and against exact
solutions as the tolerance is tightened (Dahlquist's exp(-k t), the bouncing ball's bounce
times)."""

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest

from cosim.cli import main
from cosim.master import Master, Wiring
from cosim.plant import Plant, PlantError, PortMap
from fmu_archive import copy_fmu

REFERENCE = Path(__file__).parent / "data" / "reference-fmus"
MODELS = ["BouncingBall", "Dahlquist", "VanDerPol", "Resource", "Stair"]


def outputs_of(fmu):
    md = fmpy.read_model_description(str(fmu))
    return md, [v.name for v in md.modelVariables if v.causality == "output"]


def run_me(fmu, stop, step, tolerance, trials=1):
    _, outs = outputs_of(fmu)
    w = Wiring()
    w.add("p", Plant(fmu, PortMap(outputs={"y": outs}), interface="me", tolerance=tolerance))
    master = Master(w, step, record=["p.y"])
    try:
        results = [master.run_trial(round(stop / step) * step) for _ in range(trials)]
    finally:
        master.close()
    return outs, results


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("model", MODELS)
def test_me_plant_matches_fmpy_model_exchange(version, model):
    fmu = REFERENCE / f"fmi{version}" / f"{model}.fmu"
    md, _ = outputs_of(fmu)
    stop = float(md.defaultExperiment.stopTime)
    step = float(md.defaultExperiment.stepSize or stop / 500)  # as `simulate` defaults it
    outs, (ours, again) = run_me(fmu, stop, step, 1e-8, trials=2)
    theirs = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", relative_tolerance=1e-8,
                               output_interval=step, output=outs, record_events=False)
    n = len(theirs)  # FMPy leaves out the row at Stair's termination time; we keep it
    assert len(ours.time) == (n + 1 if model == "Stair" else n)
    np.testing.assert_allclose(ours.time[:n], theirs["time"], atol=1e-12)
    for j, name in enumerate(outs):
        expected = theirs[name].astype(float)
        scale = max(np.ptp(expected), 1e-12)
        assert np.max(np.abs(ours["p.y"][:n, j] - expected)) <= 1e-6 * scale, name
    np.testing.assert_array_equal(again["p.y"], ours["p.y"])  # the trial reset is exact
    assert ("terminated" in ours.metadata) == (model == "Stair")


def test_me_event_times_match_fmpy():
    fmu = REFERENCE / "fmi3" / "BouncingBall.fmu"
    _, (ours,) = run_me(fmu, 3.0, 0.01, 1e-8)
    bounces = [t for t, kind in ours.metadata["events"]["p"] if kind == "state"]
    theirs = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", relative_tolerance=1e-8,
                               output_interval=0.01, record_events=True)
    repeated = theirs["time"][1:][np.diff(theirs["time"]) == 0]  # FMPy records an event twice
    assert len(bounces) == len(repeated) > 5
    np.testing.assert_allclose(bounces, repeated, atol=1e-6, rtol=0)


def bounce_times(n, h0=1.0, g=9.81, e=0.7):
    """Falling from h0 at rest: t1 = v0/g, then flights of 2 e^k v0 / g (v0 = sqrt(2 g h0))."""
    v0 = math.sqrt(2 * g * h0)
    times = [v0 / g]
    for k in range(1, n):
        times.append(times[-1] + 2 * e ** k * v0 / g)
    return np.array(times)


def test_me_converges_to_exact_solutions_as_the_tolerance_tightens():
    dahlquist, ball = [], []
    for tolerance in (1e-4, 1e-6, 1e-8):
        _, (r,) = run_me(REFERENCE / "fmi2" / "Dahlquist.fmu", 10.0, 0.1, tolerance)
        dahlquist.append(np.max(np.abs(r["p.y"][:, 0] - np.exp(-r.time))))
        _, (r,) = run_me(REFERENCE / "fmi2" / "BouncingBall.fmu", 3.0, 0.01, tolerance)
        bounces = [t for t, kind in r.metadata["events"]["p"] if kind == "state"][:5]
        ball.append(np.max(np.abs(np.array(bounces) - bounce_times(5))))
    # Measured: 3e-4, 4e-6, 1e-7 (Dahlquist); 7e-4, 6e-6, 5e-8 s (bounce times).
    for errors in (dahlquist, ball):
        assert errors[0] > 10 * errors[1] > 100 * errors[2] and errors[2] < 1e-6


def test_simulate_chooses_the_interface(tmp_path):
    """--interface cs runs the FMU's own fixed-step solver (its reference result), --interface
    me our CVODE integration (FMPy's ME result); the two differ by the former's Euler error."""
    fmu = REFERENCE / "fmi2" / "VanDerPol.fmu"
    runs = {}
    for interface in ("cs", "me"):
        out = tmp_path / f"{interface}.csv"
        assert main(["simulate", str(fmu), "--interface", interface, "--output", str(out),
                     "--tolerance", "1e-8", "--stop-time", "2"]) == 0
        runs[interface] = np.loadtxt(out, delimiter=",", skiprows=1)
    reference = np.loadtxt(REFERENCE / "fmi2" / "VanDerPol_out.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(runs["cs"], reference[:len(runs["cs"])], atol=1e-12)
    theirs = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", relative_tolerance=1e-8,
                               stop_time=2.0, output_interval=0.01, output=["x0", "x1"])
    np.testing.assert_allclose(runs["me"][:, 1:], np.c_[theirs["x0"], theirs["x1"]], atol=1e-6)
    assert np.max(np.abs(runs["cs"] - runs["me"])) > 1e-3


def test_auto_picks_model_exchange_when_it_is_all_the_fmu_offers(tmp_path):
    def drop_co_simulation(xml):
        start = xml.index(b"<CoSimulation")
        return xml[:start] + xml[xml.index(b"</CoSimulation>") + len(b"</CoSimulation>"):]

    fmu = copy_fmu(REFERENCE / "fmi2" / "Dahlquist.fmu", tmp_path / "Dahlquist.fmu",
                   edit_description=drop_co_simulation)
    assert Plant(fmu, PortMap()).interface == "me"
    with pytest.raises(PlantError, match="offers Model Exchange but no Co-Simulation"):
        Plant(fmu, PortMap(), interface="cs")
    with pytest.raises(PlantError, match="interface must be one of auto, cs, me, not 'ME'"):
        Plant(fmu, PortMap(), interface="ME")
