"""The exported FMUs: standard-valid, correct against a reference integration, robust."""

from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from cosim.causalize import causalize
from cosim.export import DEFAULT_MODELS, build
from cosim.modelica import library_path, load
from fmu_driver import Driver

N = 5
VERSIONS = (2, 3)


@pytest.mark.parametrize("model", DEFAULT_MODELS)
@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_validates(fmus, model, version):
    result = fmus[(model, version)]
    assert validate_fmu(str(result.path)) == []


def test_rebuild_only_when_sources_change(fmus, tmp_path):
    first = build("PatientLimb5", 3, tmp_path)
    again = build("PatientLimb5", 3, tmp_path)
    assert first.rebuilt and not again.rebuilt and again.path == first.path
    source = tmp_path / "lib"
    source.mkdir()
    for f in library_path().glob("*.mo"):
        (source / f.name).write_text(f.read_text())
    build("PatientLimb5", 3, tmp_path / "other", source=source)
    spasm = source / "SpasmTorque.mo"
    spasm.write_text(spasm.read_text().replace("T0(unit=\"s\") = 10", "T0(unit=\"s\") = 11"))
    assert build("PatientLimb5", 3, tmp_path / "other", source=source).rebuilt


# ------------------------------------------------------------------ against a reference

def torque_signal(t):
    """A smooth, bounded torque test signal on every joint."""
    return np.array([1.5 * np.sin(0.7 * t + i) + 0.5 * np.cos(1.9 * t) for i in range(N)])


FRICTION = {f"b_joint[{i + 1}]": 0.8 for i in range(N)}
PLANT_FRICTION = {f"exo.b_joint[{i + 1}]": 0.8 for i in range(N)}
Q0 = [0.3, 0.4, -0.2, 0.1, 0.2]
COMM_STEP = 0.1
DURATION = 20.0


def reference(ode, params, x0):
    """solve_ivp at rtol 1e-10 of the explicit ODE with the input held over each step."""
    p = ode.parameters(**params)
    n_u = len(ode.input_names)
    xs = [np.asarray(x0, float)]
    x = xs[0]
    times = np.arange(0.0, DURATION + 1e-9, COMM_STEP)
    for t0 in times[:-1]:
        u = np.zeros(n_u)
        u[:N] = torque_signal(t0)
        sol = solve_ivp(lambda t, x: ode.rhs(t, x, u, p), (t0, t0 + COMM_STEP), x,
                        method="DOP853", rtol=1e-10, atol=1e-12)
        assert sol.success
        x = sol.y[:, -1]
        xs.append(x)
    return times, np.array(xs)


@pytest.fixture(scope="module")
def references():
    out = {}
    for model, params in (("Exoskeleton5DOF", FRICTION), ("ExoPatient", PLANT_FRICTION)):
        ode = causalize(load(library_path(), model))
        out[model] = reference(ode, params, Q0 + [0] * N)
    return out


def run_fmu(path, params, solver, state_prefix, tolerance=1e-10):
    d = Driver(str(path)).instantiate()
    start = {**params, **solver, **{f"{state_prefix}q[{i + 1}]": Q0[i] for i in range(N)}}
    d.initialize(tolerance=tolerance, values=start)
    names = [f"q[{i + 1}]" for i in range(N)] + [f"qd[{i + 1}]" for i in range(N)]
    u_vr = [d.vr[f"u[{i + 1}]"] for i in range(N)]
    times = np.arange(0.0, DURATION + 1e-9, COMM_STEP)
    ys = [d.get(names)]
    for t in times[:-1]:
        d.set_real(u_vr, list(torque_signal(t)))
        d.step(t, COMM_STEP)
        ys.append(d.get(names))
    d.free()
    return np.array(ys)


SOLVERS = {"dopri5": {"solver.method": 1}, "rk4": {"solver.method": 2, "solver.rk4_substeps": 200}}


@pytest.mark.parametrize("model", ["Exoskeleton5DOF", "ExoPatient"])
@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("version", VERSIONS)
def test_outputs_match_reference_integration(fmus, references, model, solver, version):
    params, prefix = (FRICTION, "") if model == "Exoskeleton5DOF" else (PLANT_FRICTION, "exo.")
    _, expected = references[model]
    ys = run_fmu(fmus[(model, version)].path, params, SOLVERS[solver], prefix)
    assert np.ptp(expected[:, :N]) > 0.5  # the arm really moves
    print(f"max |q error| {np.max(np.abs(ys[:, :N] - expected[:, :N])):.2e} rad, "
          f"max |qd error| {np.max(np.abs(ys[:, N:] - expected[:, N:])):.2e} rad/s")
    assert np.max(np.abs(ys[:, :N] - expected[:, :N])) < 1e-6  # angles, rad
    assert np.max(np.abs(ys[:, N:] - expected[:, N:])) < 1e-5  # rates, rad/s


@pytest.mark.parametrize("version", VERSIONS)
def test_patient_fmu_outputs_equal_model(fmus, version):
    ode = causalize(load(library_path(), "PatientLimb5"))
    d = Driver(str(fmus[("PatientLimb5", version)].path)).instantiate().initialize()
    p = ode.parameters()
    rng = np.random.default_rng(0)
    t = 0.0
    for _ in range(300):
        qqd = rng.uniform(-1, 1, 2 * N)
        d.set_real([d.vr[n] for n in ode.input_names], list(qqd))
        tau = d.get([f"tau[{i + 1}]" for i in range(N)])
        np.testing.assert_allclose(tau, np.asarray(ode.g(t, [], qqd, p)).ravel(), rtol=1e-14, atol=1e-15)
        d.step(t, 0.07)
        t += 0.07
    d.free()


def test_the_embedded_solver_meets_its_tolerance_and_holds_a_state_at_zero(tmp_path):
    """LinearJoint (J = 0.2, c = 0.5) under a constant torque from rest, through its own
    Dormand-Prince 5(4) at tolerance 1e-6, against the closed form
    q(t) = (u/c) (t - (J/c)(1 - exp(-c t / J))): the error stays within ten times the
    tolerance. With no torque the states stay exactly 0 (planted: the error scale without its
    absolute part, under which a state at 0 can never take a step, passed the suite)."""
    source = Path(__file__).parent / "models" / "LinearJoint.mo"
    path = build("LinearJoint", 2, tmp_path, source=source).path
    J, c = 0.2, 0.5
    for u in (1.0, 0.0):
        d = Driver(str(path)).instantiate()
        d.initialize(tolerance=1e-6, values={"solver.method": 1})
        d.set_real([d.vr["u"]], [u])
        worst = 0.0
        for k in range(20):
            d.step(0.1 * k, 0.1)
            t = 0.1 * (k + 1)
            exact = u / c * (t - J / c * (1 - np.exp(-c * t / J)))
            worst = max(worst, abs(d.get(["q"])[0] - exact))
        d.free()
        assert worst <= (1e-5 if u else 0.0), (u, worst)


def test_a_step_from_the_wrong_time_or_of_no_length_is_an_error(tmp_path):
    """fmi2DoStep from a communication point other than the FMU's time, or with h <= 0, is an
    error status (planted: either check dropped, which passed the suite)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    source = Path(__file__).parent / "models" / "LinearJoint.mo"
    path = build("LinearJoint", 2, tmp_path, source=source).path
    md = read_model_description(str(path))
    for t, h in ((0.5, 0.1), (0.0, 0.0), (0.0, -0.1)):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="j")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        with pytest.raises(Exception, match="fmi2DoStep failed with status 3"):
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        fmu.freeInstance()
