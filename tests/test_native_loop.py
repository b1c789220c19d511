"""cosim.native_loop: a trial in the native loop, with the blocks' compiled kernels, gives the
Python loop's results to the last bit (learning across trials, a supervisor's limit-switch
events and clipping, Python blocks among compiled ones, scaled connections), and its errors
are the Python loop's, named the same."""

from pathlib import Path

import numpy as np
import pytest

from controllers.ilc import NILC
from controllers.safety import SafetySupervisor
from controllers.saturation import Saturation
from cosim.blocks import Block, Constant, PDController, Signal, Sum, Table
from cosim.kernels import Kernel, compiled_kernel
from cosim.master import CosimulationError, Master, Wiring
from cosim.plant import Plant, PortMap
from studies import exo_nilc
from test_master import fmu, reference, reference_rate, tracking_wiring

H = 1e-3
REFERENCE = Path(__file__).parent / "data" / "reference-fmus"


def study_a_master(native: bool, tight_limits: bool = True) -> Master:
    """Study A's closed loop for 0.4 s, its joint ranges narrowed and its torques limited so
    that the supervisor trips and clips (the kernel's hand-back to Python is exercised)."""
    config = exo_nilc.StudyConfig(duration=0.4, u_max=8.0)
    arm, patient, _ = exo_nilc._plants(config)
    q_d, _ = exo_nilc.desired_trajectory(np.zeros(1), config.omega)
    q_min, q_max = (q_d[0] - 0.01, q_d[0] + 0.01) if tight_limits else (q_d[0] - 3, q_d[0] + 3)
    law = NILC(config.kp, config.ki, config.kd, H, config.duration, saturation=Saturation(0.7, 1.0, 0.01))
    wiring = exo_nilc._wiring(config, law, arm, patient, q_min, q_max).wiring
    return Master(wiring, H, record=["arm.q", "safety.u", "velocity.qd"], progress=False, native=native)


def trials(master: Master, count: int = 3):
    """``count`` learning trials: each trial's signals, the supervisor's events and count."""
    out = []
    for _ in range(count):
        result = master.run_trial(0.4)
        master.blocks["ilc"].use_applied_input(result["safety.u"])
        safety = master.blocks["safety"]
        out.append((result, list(safety.events), safety.saturated))
    master.close()
    return out


@pytest.mark.parametrize("tight_limits", [False, True])
def test_study_a_in_the_native_loop_is_the_python_loop_to_the_bit(tight_limits):
    """Wide joint ranges: the kernels do every sample, the supervisor's clipping included;
    narrow ones: the supervisor's trips are logged by its update, in Python."""
    native, python = study_a_master(True, tight_limits), study_a_master(False, tight_limits)
    assert native.runs_natively and not python.runs_natively
    runs = trials(native), trials(python)
    for (a, events_a, clipped_a), (b, events_b, clipped_b) in zip(*runs):
        for spec in ("arm.q", "safety.u", "velocity.qd"):
            assert np.array_equal(a[spec], b[spec]), spec
        assert events_a == events_b and clipped_a == clipped_b
    assert any(events for _, events, _ in runs[0]) == tight_limits
    assert all(clipped for *_, clipped in runs[0])
    assert not np.array_equal(runs[0][0][0]["arm.q"], runs[0][2][0]["arm.q"])  # it learnt


class Doubler(Block):
    """A Python block without a kernel, with an int output."""

    def __init__(self, n):
        super().__init__(inputs={"x": n}, outputs={"y": n, "count": 1}, sample_time=2 * H,
                         output_types={"count": "int"})
        self.count = 0

    def reset(self):
        self.count = 0

    def update(self, t, inputs):
        self.count += 1
        return {"y": 2.0 * inputs["x"], "count": np.array([self.count])}


def mixed_master(fmus, native: bool) -> Master:
    """Python blocks (signals, a doubler at twice the step) between compiled ones (PD, sum,
    table, constant), a scaled connection into a compiled block, an int output recorded."""
    w = Wiring()
    w.add("arm", Plant(fmu(fmus, "Exoskeleton5DOF")))
    w.add("ref", Signal(reference, 5, H))
    w.add("ref_rate", Signal(reference_rate, 5, H))
    w.add("pd", PDController([30, 30, 10, 1, 1], [3, 3, 1, 0.1, 0.1], H))
    w.add("double", Doubler(5))
    w.add("bias", Table([0.0, 0.1, 0.2], [[0.0] * 5, [0.5] * 5, [-0.5] * 5], H, interpolation="linear"))
    w.add("total", Sum(5, H, signs=(1.0, 0.5)))
    w.add("zero", Constant(np.zeros(5), H))
    for src, dst in (("ref.y", "pd.r"), ("ref_rate.y", "pd.r_dot"), ("arm.q", "double.x"),
                     ("arm.qd", "pd.y_dot"), ("pd.u", "total.a"), ("bias.y", "total.b"),
                     ("total.y", "arm.u"), ("zero.y", "arm.tau_ext")):
        w.connect(src, dst)
    w.connect("double.y", "pd.y", factor=0.5)
    return Master(w, H, record=["arm.q", "total.y", "double.count"], progress=False, native=native)


def test_python_blocks_among_compiled_ones_give_the_python_loops_trial(fmus):
    native, python = mixed_master(fmus, True), mixed_master(fmus, False)
    assert native.runs_natively
    ticks = []
    a = native.run_trial(0.3, progress=ticks.append)
    b = python.run_trial(0.3)
    for spec in ("arm.q", "total.y", "double.count"):
        assert np.array_equal(a[spec], b[spec]) and a[spec].dtype == b[spec].dtype, spec
    assert a["double.count"][-1, 0] == 151  # sampled every other step, in Python
    assert len(ticks) >= 40 and ticks == sorted(ticks) and ticks[-1] < 0.3
    native.close(), python.close()


class NaNAfter(Block):
    """A Python block whose output turns NaN at ``t_bad``."""

    def __init__(self, t_bad, n=5):
        super().__init__(inputs={"x": n}, outputs={"y": n}, sample_time=H)
        self.t_bad = t_bad

    def update(self, t, inputs):
        y = np.array(inputs["x"], dtype=float)
        if t >= self.t_bad:
            y[2] = np.nan
        return {"y": y}


@pytest.mark.parametrize("native", [True, False])
def test_a_nan_before_a_feedthrough_plant_names_the_block_and_time(fmus, native):
    w = tracking_wiring(Plant(fmu(fmus, "Exoskeleton5DOF")), H, "arm")
    ports = PortMap.from_toml(fmu(fmus, "PatientLimb5").with_suffix(".toml"))
    w.add("patient", Plant(fmu(fmus, "PatientLimb5"), ports))
    w.add("spoil", NaNAfter(0.05))
    for src, dst in (("arm.q", "spoil.x"), ("spoil.y", "patient.q"), ("arm.qd", "patient.qd"),
                     ("patient.tau", "arm.tau_ext")):
        w.connect(src, dst)
    master = Master(w, H, progress=False, native=native)
    assert master.runs_natively == native
    with pytest.raises(CosimulationError, match=r"block 'spoil': output y\[3\] is nan at t = 0.05$") as caught:
        master.run_trial(0.1)
    assert (caught.value.component, caught.value.variable, caught.value.time) == ("spoil", "y[3]", 0.05)
    master.close()


@pytest.mark.parametrize("native", [True, False])
def test_a_plant_output_gone_nan_is_named_as_in_the_python_loop(python_plant, native):
    ports = PortMap.from_toml(python_plant.with_suffix(".toml"))
    ports.parameters["nan_after"] = 0.1
    w = tracking_wiring(Plant(python_plant, ports), H)
    master = Master(w, H, progress=False, native=native)
    assert master.runs_natively == native
    with pytest.raises(CosimulationError, match=r"plant 'DecoupledArm': output angle_3 is nan at t = 0.10"):
        master.run_trial(0.3)
    master.close()


@pytest.mark.parametrize("version", [2, 3])
def test_a_plant_asking_to_terminate_ends_the_native_trial_as_the_python_one(version):
    """Stair (its Integer output left out) asks to terminate at t = 9."""
    def run(native):
        w = Wiring()
        w.add("stair", Plant(REFERENCE / f"fmi{version}" / "Stair.fmu", PortMap()))
        w.add("level", Constant([1.0], 0.5))
        master = Master(w, 0.5, record=["level.y"], progress=False, native=native)
        assert master.runs_natively == native
        result = master.run_trial(12.0)
        master.close()
        return result.metadata["terminated"], result.time.tolist(), result["level.y"].tolist()

    assert run(True) == run(False)
    assert run(True)[0]["time"] == pytest.approx(9.0)


def _writes_nothing(t, k, ports, sizes):
    return 0


def test_a_kernel_with_a_wrong_array_is_a_clear_error():
    with pytest.raises(TypeError, match=r"kernel _writes_nothing: array 1 must be a C-contiguous 1-D "
                                        "float64 array, not int64"):
        Kernel(compiled_kernel(_writes_nothing), (np.zeros(2), np.zeros(2, dtype=int)))


def test_a_wiring_without_compiled_blocks_runs_in_python(fmus):
    w = Wiring()
    w.add("arm", Plant(fmu(fmus, "Exoskeleton5DOF")))
    w.add("u", Signal(lambda t: np.zeros(5), 5, H))
    w.add("tau", Signal(lambda t: np.zeros(5), 5, H))
    w.connect("u.y", "arm.u"), w.connect("tau.y", "arm.tau_ext")
    master = Master(w, H, progress=False)
    assert not master.runs_natively
    master.close()


def test_the_supervisor_counts_the_same_when_it_runs_alone():
    """update (Python) and the kernel share the clipped-sample count."""
    supervisor = SafetySupervisor(-np.ones(2), np.ones(2), 1.0, H)
    supervisor.update(0.0, {"u": np.array([3.0, 0.0]), "q": np.zeros(2)})
    assert supervisor.saturated == 1
    supervisor.reset()
    assert supervisor.saturated == 0


class Label(Block):
    """A Python block with a string output."""

    def __init__(self):
        super().__init__(inputs={"x": 5}, outputs={"label": 1}, sample_time=H,
                         output_types={"label": "string"})

    def update(self, t, inputs):
        return {"label": np.array(["up" if inputs["x"][0] > 0 else "down"], dtype=object)}


def test_a_recorded_string_port_is_recorded_as_in_the_python_loop(fmus):
    def run(native):
        w = Wiring()
        w.add("arm", Plant(fmu(fmus, "Exoskeleton5DOF")))
        w.add("u", Constant(np.ones(5), H))
        w.add("tau", Constant(np.zeros(5), H))
        w.add("label", Label())
        w.connect("u.y", "arm.u"), w.connect("tau.y", "arm.tau_ext"), w.connect("arm.qd", "label.x")
        master = Master(w, H, record=["label.label", "arm.q"], progress=False, native=native)
        result = master.run_trial(0.05)
        master.close()
        return result["label.label"].ravel().tolist(), result["arm.q"]

    (labels, q), (labels_python, q_python) = run(True), run(False)
    assert labels == labels_python and {"up", "down"} >= set(labels) and np.array_equal(q, q_python)


def test_a_triggered_study_b_section_in_the_native_loop_is_the_python_loop_to_the_bit(fmus, monkeypatch):
    """Study B's section mixes compiled blocks (the cue, sums, the supervisor) with Python
    ones (the arm-model blocks, the estimator, the fuzzy trigger)."""
    import studies.wam_section as section

    config = section.SectionConfig(patient="R1", controller="triggered", cycles=2,
                                   fmu_dir=str(fmus[("WAM4DOF", 2)].path.parent.parent))
    native_trials = []
    run_native = Master._run_native
    monkeypatch.setattr(Master, "_run_native", lambda self, *a: native_trials.append(1) or run_native(self, *a))
    native = section.simulate_section(config, reaches=3)
    assert native_trials == [1]
    monkeypatch.setattr(section, "Master", lambda *args, **kwargs: Master(*args, **kwargs, native=False))
    python = section.simulate_section(config, reaches=3)
    for name, trace in native["traces"].items():
        assert np.array_equal(trace, python["traces"][name]), name
    assert native["trigger"] == python["trigger"] and native["limit_events"] == python["limit_events"]


def kernel_update(block, t, inputs: dict, k: int = 0) -> tuple[int, dict]:
    """Call ``block``'s kernel as the native loop does, at time ``t`` and step ``k``: (its
    status, its outputs)."""
    import ctypes

    kernel = block.kernel()
    outputs = {name: np.zeros(size) for name, size in block.outputs.items()}
    arrays = [np.ascontiguousarray(inputs[name], dtype=float) for name in block.inputs]
    arrays += [*outputs.values(), *kernel.arrays]
    ports = (ctypes.c_void_p * len(arrays))(*(a.ctypes.data for a in arrays))
    sizes = (ctypes.c_int64 * len(arrays))(*(a.size for a in arrays))
    function = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_double, ctypes.c_int64, ctypes.c_void_p,
                                ctypes.c_void_p)(kernel.function.address)
    return function(t, k, ports, sizes), outputs


def test_the_reaching_cues_kernel_is_its_update_to_the_bit_over_whole_cycles():
    """(Python's tau ** 2 is libm's pow; compiled with a constant exponent it would be
    tau * tau, a last-bit difference at about one sample in 1000.)"""
    from controllers.cue import ReachingCue

    cue = ReachingCue([0.4, 0.1, 0.0], [0.55, -0.1, 0.05], 1.3, 0.4, 0.002, load=5.0)
    for t in np.arange(0.0, 3 * cue.cycle, 0.0007).tolist():
        status, outputs = kernel_update(cue, t, {})
        expected = cue.update(t, {})
        assert status == 0 and all(np.array_equal(outputs[p], expected[p]) for p in expected), t


def test_the_arm_model_blocks_kernels_are_their_updates_to_the_bit():
    """Gravity compensation, the torque-limited resistance (scaled down or not) and the
    null-space hold at random postures and velocities."""
    from controllers.arm import GravityCompensation, NullSpaceHold, ResistanceController
    from studies.wam_section import _arm

    arm, rng = _arm(), np.random.default_rng(7)
    blocks = [GravityCompensation(arm, 0.8, H), NullSpaceHold(arm, [0.1, 0.4, -0.2, 1.2], 20.0, 2.0, H),
              ResistanceController(arm, H, 0.01, tau_limit=[6.0, 6.0, 3.0, 2.0])]
    scaled = 0
    for _ in range(300):
        inputs = {"q": rng.uniform(-1.5, 1.5, 4), "qd": rng.normal(0, 1, 4), "v": rng.normal(0, 0.3, 3),
                  "f_cmd": rng.uniform(-5, 60, 1)}
        for block in blocks:
            ins = {name: inputs[name] for name in block.inputs}
            before = block.limited if isinstance(block, ResistanceController) else 0
            status, outputs = kernel_update(block, 0.0, ins)
            expected = block.update(0.0, ins)
            assert status == 0 and all(np.array_equal(outputs[p], expected[p]) for p in expected), type(block)
            if isinstance(block, ResistanceController):
                scaled += block.limited - before == 2  # (counted by the kernel and by update)
    assert 0 < scaled < 300


K_PASSIVE, C_PASSIVE, Q_REST = [3.0, 2.0, 1.5, 0.5, 0.2], [0.4, 0.3, 0.2, 0.1, 0.05], [0.2, -0.1, 0.3, 0.0, 0.1]


def _impedance_patient_master(native):
    """Study A's loop with the patient a feedthrough plant: a passive impedance on every joint
    (the fixtures' zero impedance made the patient's output ignore its inputs), no spasm."""
    config = exo_nilc.StudyConfig(duration=0.4, spasm="none")
    arm, _, paths = exo_nilc._plants(config)
    ports = PortMap.from_toml(paths["PatientLimb5"].with_suffix(".toml"))
    ports.parameters.update({f"{name}[{i + 1}]": values[i] for name, values in
                             (("k_passive", K_PASSIVE), ("c_passive", C_PASSIVE), ("q_rest", Q_REST))
                             for i in range(5)})
    ports.parameters["spasm.amplitude[1]"] = 0.0
    patient = Plant(paths["PatientLimb5"], ports, name="patient")
    q_d, _ = exo_nilc.desired_trajectory(np.zeros(1), config.omega)
    law = NILC(config.kp, config.ki, config.kd, H, config.duration, saturation=Saturation(0.7, 1.0, 0.01))
    wiring = exo_nilc._wiring(config, law, arm, patient, q_d[0] - 3, q_d[0] + 3).wiring
    return Master(wiring, H, record=["arm.q", "arm.qd", "patient.tau"], progress=False, native=native)


def test_a_feedthrough_patient_answers_the_arm_of_the_same_instant():
    """At every sample the patient's torque is -k (q - q_rest) - c qd of the arm's q and qd
    at that same sample (by hand, from PatientLimb5's equation): the master sets a
    feedthrough plant's inputs before it reads its outputs. The native loop as the Python one."""
    results = {}
    for native in (True, False):
        master = _impedance_patient_master(native)
        results[native] = [master.run_trial(0.4) for _ in range(2)]
        master.close()
    for trial in results[True]:
        q, qd, tau = trial["arm.q"], trial["arm.qd"], trial["patient.tau"]
        expected = -np.array(K_PASSIVE) * (q - np.array(Q_REST)) - np.array(C_PASSIVE) * qd
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-14)
        assert np.ptp(tau, axis=0).min() > 1e-3  # the torque does move with the arm
    for a, b in zip(results[True], results[False]):
        for name in ("arm.q", "patient.tau"):
            assert np.array_equal(a[name], b[name]), name


def _one_torque_master(python_plant, source, native, outputs=("angle_1",), scale=(1.0, 0.0), **parameters):
    """The pythonfmu arm's first torque driven by the block ``source`` (through ``scale``:
    factor, offset); its angles ``outputs`` recorded as ``arm.q``."""
    ports = PortMap(inputs={"u": ["torque_1"]}, outputs={"q": list(outputs)}, parameters=parameters,
                    feedthrough=False)
    w = Wiring()
    w.add("arm", Plant(python_plant, ports))
    w.add("c", source)
    w.connect("c.y", "arm.u", *scale)
    master = Master(w, H, record=["arm.q"], progress=False, native=native)
    assert master.runs_natively == native
    return master


def test_a_scaled_connection_into_a_single_input_plant_by_hand(python_plant):
    """A constant 2 N m through factor 3 and offset 1 into the pythonfmu arm's one mapped
    torque: 7 N m held, so by hand angle_1(t) = (tau/c)(t - (J/c)(1 - exp(-c t/J))) with
    J = 0.05, c = 0.5 (the plant integrates exactly). In the native loop (planted: the offset
    dropped, or a plant with one input never set, both passed the suite) and in Python."""
    J, c, tau, t_end = 0.05, 0.5, 7.0, 0.3
    expected = tau / c * (t_end - J / c * (1 - np.exp(-c * t_end / J)))
    for native in (True, False):
        master = _one_torque_master(python_plant, Constant([2.0], H), native, scale=(3.0, 1.0))
        q = master.run_trial(t_end)["arm.q"][-1, 0]
        master.close()
        assert q == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("native", [True, False])
def test_an_infinite_block_output_is_named_as_a_nan_is(python_plant, native):
    """A compiled block's +inf output, from t = 0.05 s on, stops the trial naming it (planted:
    the native loop's finite check reduced to a NaN check, which passed the suite)."""
    master = _one_torque_master(python_plant, Table([0.0, 0.05], [[1.0], [np.inf]], H), native)
    with pytest.raises(CosimulationError, match=r"block 'c': output y\[1\] is inf at t = 0.05"):
        master.run_trial(0.1)
    master.close()


@pytest.mark.parametrize("native", [True, False])
def test_a_plants_last_output_gone_nan_is_named(python_plant, native):
    """The NaN in the plant's last output value (planted: the batch's finite check stopping
    one value short, which passed the suite)."""
    master = _one_torque_master(python_plant, Constant([1.0], H), native,
                                outputs=("angle_1", "angle_2", "angle_3"), nan_after=0.1)
    with pytest.raises(CosimulationError, match=r"output angle_3 is nan at t = 0.10"):
        master.run_trial(0.3)
    master.close()
