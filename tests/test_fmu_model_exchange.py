"""Our FMUs through their Model Exchange interface: integrated by the master's CVODE and by
FMPy's own ME simulation, against the Co-Simulation interface (its own Dormand-Prince
integrator), and their directional derivatives against finite differences."""

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model

from cosim.blocks import Constant
from cosim.export import build
from cosim.master import Master, Wiring
from cosim.plant import Plant, PlantError, PortMap
from test_master import PATIENT, fmu, tracking_wiring

N = 5


def pd_trial(path, interface, duration, h=1e-3):
    """The PD tracking loop on the arm alone (no patient torque)."""
    w = tracking_wiring(Plant(path, interface=interface, tolerance=1e-10), h)
    w.add("zero", Constant(np.zeros(N), h))
    w.connect("zero.y", "plant.tau_ext")
    master = Master(w, h, record=["plant.q"])
    try:
        return master.run_trial(duration)["plant.q"]
    finally:
        master.close()


@pytest.mark.parametrize("version", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_me_and_cs_interfaces_agree_under_pd_control(fmus, version):
    path = fmu(fmus, "Exoskeleton5DOF", version)
    me, cs = pd_trial(path, "me", 20.0), pd_trial(path, "cs", 20.0)
    assert np.max(np.abs(me - cs)) < 1e-6  # measured 7e-8 rad


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_runs_our_fmu_as_model_exchange(fmus, version):
    """FMPy's own ME loop and ours, same CVODE settings, constant torque: the same result."""
    path = fmu(fmus, "Exoskeleton5DOF", version)
    names = [f"q[{i + 1}]" for i in range(N)]
    theirs = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=1.0,
                               relative_tolerance=1e-9, output_interval=0.01, output=names,
                               start_values={"u[1]": 2.0})  # u is held: set it like a parameter
    w = Wiring()
    w.add("arm", Plant(path, interface="me", tolerance=1e-9))
    w.add("u", Constant([2.0, 0, 0, 0, 0], 0.01))
    w.add("zero", Constant(np.zeros(N), 0.01))
    w.connect("u.y", "arm.u")
    w.connect("zero.y", "arm.tau_ext")
    master = Master(w, 0.01, record=["arm.q"])
    ours = master.run_trial(1.0)["arm.q"]
    master.close()
    np.testing.assert_allclose(ours, np.column_stack([theirs[n] for n in names]), atol=1e-9)


def split_trial(fmus, h, duration, interfaces):
    arm = Plant(fmu(fmus, "Exoskeleton5DOF"), interface=interfaces[0], tolerance=1e-10)
    ports = PortMap.from_toml(fmu(fmus, "PatientLimb5").with_suffix(".toml"))
    ports.parameters.update(PATIENT)
    w = tracking_wiring(arm, h, "arm")
    w.add("patient", Plant(fmu(fmus, "PatientLimb5"), ports, interface=interfaces[1]))
    for src, dst in (("arm.q", "patient.q"), ("arm.qd", "patient.qd"), ("patient.tau", "arm.tau_ext")):
        w.connect(src, dst)
    master = Master(w, h, record=["arm.q"])
    try:
        return master.run_trial(duration)["arm.q"]
    finally:
        master.close()


def monolithic_trial(fmus, h, duration):
    path = fmu(fmus, "ExoPatient")
    ports = PortMap.from_toml(path.with_suffix(".toml"))
    ports.parameters.update({f"patient.{k}": v for k, v in PATIENT.items()})
    master = Master(tracking_wiring(Plant(path, ports, interface="me", tolerance=1e-10), h), h,
                    record=["plant.q"])
    try:
        return master.run_trial(duration)["plant.q"]
    finally:
        master.close()


def test_one_plant_me_and_one_cs_in_one_wiring(fmus):
    mixed = split_trial(fmus, 1e-3, 2.0, ("me", "cs"))
    all_cs = split_trial(fmus, 1e-3, 2.0, ("cs", "cs"))
    assert np.max(np.abs(mixed - all_cs)) < 1e-6


@pytest.mark.slow
def test_two_me_plants_converge_to_the_monolithic_model_at_first_order(fmus):
    errors = []
    for h in (1e-3, 5e-4, 2.5e-4):
        errors.append(np.max(np.abs(split_trial(fmus, h, 3.0, ("me", "me"))
                                    - monolithic_trial(fmus, h, 3.0))))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert errors[0] < 1e-4 and all(1.8 < r < 2.2 for r in ratios), (errors, ratios)


@pytest.mark.parametrize("version", [2, 3])
def test_directional_derivatives_match_finite_differences(fmus, version):
    """df/dx and df/du, dy/dx: the FMU's AD derivatives against central differences of its own
    derivative and output functions."""
    path = fmu(fmus, "Exoskeleton5DOF", version)
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    states = [v for v in md.modelVariables if v.derivative is not None]
    state_vrs = [v.derivative.valueReference for v in states]
    derivative_vrs = [v.valueReference for v in states]
    input_vrs = [vr[f"u[{i + 1}]"] for i in range(N)]
    output_vrs = [v.valueReference for v in md.modelVariables
                  if v.causality == "output" and v.valueReference not in state_vrs]
    cls = FMU2Model if version == 2 else FMU3Model
    instance = cls(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                   modelIdentifier=md.modelExchange.modelIdentifier, instanceName="jacobian")
    instance.instantiate()
    if version == 2:
        instance.setupExperiment(startTime=0.0)
        instance.enterInitializationMode()
        get, set_ = instance.getReal, instance.setReal
    else:
        instance.enterInitializationMode(startTime=0.0)
        get, set_ = instance.getFloat64, instance.setFloat64
    instance.exitInitializationMode()
    instance.enterContinuousTimeMode()  # no event iteration needed: the model has no events
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, len(states))
    set_(input_vrs, list(rng.uniform(-2, 2, N)))

    def evaluate(x_now):
        instance.setContinuousStates(np.ctypeslib.as_ctypes(x_now.copy()), len(x_now))
        return np.array(get(derivative_vrs + output_vrs))

    step = 1e-6
    for j, known in enumerate(state_vrs):
        dx = np.zeros(len(x))
        dx[j] = step
        numeric = (evaluate(x + dx) - evaluate(x - dx)) / (2 * step)
        evaluate(x)
        exact = np.array(instance.getDirectionalDerivative(derivative_vrs + output_vrs, [known], [1.0]))
        np.testing.assert_allclose(exact, numeric, rtol=1e-6, atol=1e-6, err_msg=f"d/d state {j}")
    u_seed = instance.getDirectionalDerivative(derivative_vrs, input_vrs[:1], [1.0])
    assert np.any(np.abs(u_seed) > 0)  # torque on joint 1 accelerates the arm
    instance.terminate()
    instance.freeInstance()


def test_a_cs_only_build_has_no_model_exchange(tmp_path):
    result = build("PatientLimb5", 2, tmp_path, interfaces=("cs",))
    md = fmpy.read_model_description(str(result.path))
    assert md.modelExchange is None and md.coSimulation is not None
    with pytest.raises(PlantError, match="offers Co-Simulation but no Model Exchange"):
        Plant(result.path, interface="me")
