"""cosim.master with cosim.plant and cosim.blocks: coupling, wiring checks, trials, faults."""


import numpy as np
import pytest

from cosim.blocks import Block, Constant, PDController, Signal, Sum, Table
from cosim.master import CosimulationError, Master, Wiring, WiringError
from cosim.plant import Plant, PlantError, PortMap
from cosim.results import Results
from memory import resident_kb

N = 5
KP, KD = [50, 50, 20, 2, 2], [5, 5, 2, 0.2, 0.2]
PATIENT = {"k_passive[1]": 3.0, "k_passive[3]": 2.0, "c_passive[2]": 0.2}


def reference(t):
    """SPEC study A's desired trajectory."""
    j = np.arange(1, N + 1)
    return 1 / (2 * j) + 0.25 * sum(j / (j * k + 1) * np.sin(k * t + np.pi * j / (2 * k)) for k in (1, 2, 3))


def reference_rate(t):
    j = np.arange(1, N + 1)
    return 0.25 * sum(j / (j * k + 1) * k * np.cos(k * t + np.pi * j / (2 * k)) for k in (1, 2, 3))


def tracking_wiring(plant: Plant, h: float, name: str = "plant") -> Wiring:
    """The study wiring: reference -> PD -> plant, angles and rates fed back."""
    w = Wiring()
    w.add(name, plant)
    w.add("pd", PDController(KP, KD, sample_time=h))
    w.add("ref", Signal(reference, N, h))
    w.add("ref_rate", Signal(reference_rate, N, h))
    for src, dst in (("ref.y", "pd.r"), ("ref_rate.y", "pd.r_dot"), (f"{name}.q", "pd.y"),
                     (f"{name}.qd", "pd.y_dot"), ("pd.u", f"{name}.u")):
        w.connect(src, dst)
    return w


def fmu(fmus, model, version=2):
    return fmus[(model, version)].path


# --------------------------------------------------------------- split vs monolithic

def split_trial(fmus, h, duration, version):
    arm = Plant(fmu(fmus, "Exoskeleton5DOF", version), tolerance=1e-10)
    ports = PortMap.from_toml(fmu(fmus, "PatientLimb5", version).with_suffix(".toml"))
    ports.parameters.update(PATIENT)
    patient = Plant(fmu(fmus, "PatientLimb5", version), ports)
    w = tracking_wiring(arm, h, "arm")
    w.add("patient", patient)
    for src, dst in (("arm.q", "patient.q"), ("arm.qd", "patient.qd"), ("patient.tau", "arm.tau_ext")):
        w.connect(src, dst)
    master = Master(w, h, record=["arm.q"])
    assert master.order.index("arm") < master.order.index("patient")  # arm: no feedthrough
    result = master.run_trial(duration)
    master.close()
    return result["arm.q"]


def monolithic_trial(fmus, h, duration, version):
    path = fmu(fmus, "ExoPatient", version)
    ports = PortMap.from_toml(path.with_suffix(".toml"))
    ports.parameters.update({f"patient.{k}": v for k, v in PATIENT.items()})
    master = Master(tracking_wiring(Plant(path, ports, tolerance=1e-10), h), h, record=["plant.q"])
    result = master.run_trial(duration)
    master.close()
    return result["plant.q"]


@pytest.mark.parametrize("version", [2, 3])
def test_split_matches_monolithic_at_first_order(fmus, version):
    duration = 12.0  # past the spasm onset at T0 = 10 s
    errors = []
    for h in (1e-3, 5e-4, 2.5e-4):
        q_split = split_trial(fmus, h, duration, version)
        q_mono = monolithic_trial(fmus, h, duration, version)
        errors.append(np.max(np.abs(q_split - q_mono)))
    assert errors[0] < 1e-4
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(1.8 < r < 2.2 for r in ratios), (errors, ratios)


# ----------------------------------------------------------------- a foreign plant

def test_foreign_plant_runs_under_the_same_wiring(python_plant):
    h, duration = 1e-3, 5.0
    master = Master(tracking_wiring(Plant(python_plant), h), h, record=["plant.q", "pd.u"])
    first = master.run_trial(duration)
    second = master.run_trial(duration)  # the reset path of an FMU made by another tool
    master.close()
    # The same closed loop, computed independently: PD at each step, exact damped inertia.
    J, c = 0.05, 0.5
    q, w = np.zeros(N), np.zeros(N)
    decay = np.exp(-c * h / J)
    for k in range(int(duration / h)):
        t = k * h
        u = np.array(KP) * (reference(t) - q) + np.array(KD) * (reference_rate(t) - w)
        np.testing.assert_allclose(first["pd.u"][k], u, rtol=1e-9, atol=1e-9)
        w_inf = u / c
        q = q + w_inf * h + (w - w_inf) * J / c * (1 - decay)
        w = w_inf + (w - w_inf) * decay
    np.testing.assert_allclose(first["plant.q"][-1], q, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(first["plant.q"], second["plant.q"])


def test_an_fmu_without_a_port_map_gets_a_port_per_variable(python_plant, fmus, tmp_path):
    """No port map and no TOML beside the FMU: a port per input and output variable, and one
    vector port for the elements x[1]..x[n] of an FMI 2 array, in index order."""
    copy = tmp_path / "Other.fmu"
    copy.write_bytes(python_plant.read_bytes())
    plant = Plant(copy)
    assert plant.inputs == {f"torque_{i}": 1 for i in range(1, 6)}
    assert set(plant.outputs) == {f"{kind}_{i}" for kind in ("angle", "rate") for i in range(1, 6)}
    arm = tmp_path / "Arm.fmu"
    arm.write_bytes(fmus[("Exoskeleton5DOF", 2)].path.read_bytes())
    plant = Plant(arm)
    assert plant.inputs == {"u": 5, "tau_ext": 5} and plant.outputs["q"] == 5
    assert plant.ports.inputs["u"] == [f"u[{i}]" for i in range(1, 6)]
    assert Plant(arm, feedthrough=True).feedthrough and not Plant(arm, feedthrough=False).feedthrough


def test_port_map_errors_list_close_matches(python_plant, tmp_path):
    with pytest.raises(PlantError, match=r"has no variable 'angle_6'; close matches: angle_5, .*angle_1"):
        Plant(python_plant, PortMap(inputs={"u": ["torque_1"]}, outputs={"q": ["angle_6"]}))
    with pytest.raises(PlantError, match=r"has no variable 'Angle_1'; close matches: angle_1"):
        Plant(python_plant, PortMap(inputs={"u": ["torque_1"]}, outputs={"q": ["Angle_1"]}))
    bad = tmp_path / "bad.toml"
    bad.write_text("[inputs]\nu = 'torque_1'\n[outptus]\n")
    with pytest.raises(PlantError, match=r"unknown port map section\(s\) \['outptus'\]"):
        PortMap.from_toml(bad)


# -------------------------------------------------------------------- wiring checks

def test_wiring_checks(fmus):
    h = 1e-3
    w = Wiring()
    w.add("arm", Plant(fmu(fmus, "Exoskeleton5DOF")))
    w.add("pd", PDController(KP, KD, h))
    with pytest.raises(WiringError, match=r"arm.x: 'arm' has no output port 'x' \(outputs: q, qd\)"):
        w.connect("arm.x", "pd.y")
    w.add("three", Constant([0, 0, 0], h))
    with pytest.raises(WiringError, match=r"three.y has size 3 but pd.r has size 5"):
        w.connect("three.y", "pd.r")
    w.connect("arm.q", "pd.y")
    with pytest.raises(WiringError, match=r"pd.y is connected already \(from arm.q\)"):
        w.connect("arm.qd", "pd.y")
    with pytest.raises(WiringError, match=r"unconnected input port\(s\): arm.u, arm.tau_ext, pd.r"):
        Master(w, h)


class Gain(Block):
    def __init__(self, h, k=1.0):
        super().__init__({"x": N}, {"y": N}, h)
        self.k = k

    def update(self, t, inputs):
        return {"y": self.k * inputs["x"]}


def test_algebraic_loop_is_named():
    w = Wiring()
    for name in ("a", "b", "c"):
        w.add(name, Gain(1e-3))
    w.connect("a.y", "b.x")
    w.connect("b.y", "c.x")
    w.connect("c.y", "a.x")
    with pytest.raises(WiringError, match=r"algebraic loop between direct-feedthrough components: "
                                          r"(a -> c -> b -> a|b -> a -> c -> b|c -> b -> a -> c)"):
        Master(w, 1e-3)


def test_sample_time_must_be_a_multiple_of_the_step():
    w = Wiring()
    w.add("s", Constant(np.zeros(N), 1.5e-3))
    with pytest.raises(WiringError, match=r"block 's': sample time 0.0015 is not a multiple"):
        Master(w, 1e-3)


class Counter(Block):
    """Counts its samples and outputs the count (multirate test)."""

    def __init__(self, h):
        super().__init__({}, {"y": 1}, h, feedthrough=False)
        self.count = 0

    def reset(self):
        self.count = 0

    def update(self, t, inputs):
        self.count += 1
        return {"y": np.array([self.count])}


def test_multirate_blocks_hold_their_outputs():
    w = Wiring()
    w.add("fast", Counter(1e-3))
    w.add("slow", Counter(5e-3))
    master = Master(w, 1e-3, record=["fast.y", "slow.y"])
    result = master.run_trial(0.02)
    assert result["fast.y"][:, 0].tolist() == list(range(1, 22))
    assert result["slow.y"][:, 0].tolist() == [1] * 5 + [2] * 5 + [3] * 5 + [4] * 5 + [5]
    assert master.run_trial(0.02)["slow.y"][-1, 0] == 5  # reset between trials


# ---------------------------------------------------------------------------- faults

class Faulty(Block):
    """Passes its input on; in trial ``trial`` at time ``at`` it fails in the chosen way."""

    def __init__(self, h, trial, at, mode):
        super().__init__({"x": N}, {"y": N}, h)
        self.trial, self.at, self.mode, self.trials = trial, at, mode, -1

    def reset(self):
        self.trials += 1

    def update(self, t, inputs):
        if self.trials == self.trial and t >= self.at:
            if self.mode == "raise":
                raise ZeroDivisionError("gain schedule hit zero")
            if self.mode == "nan":
                return {"y": np.array([0, 0, np.nan, 0, 0])}
            if self.mode == "interrupt":
                raise KeyboardInterrupt
            if self.mode == "interrupt in numba":  # what a Ctrl-C inside a numba function gives
                try:
                    raise KeyboardInterrupt
                except KeyboardInterrupt:
                    raise SystemError("CPUDispatcher(<function f>) returned a result with an exception set")
            if self.mode == "huge":
                return {"y": np.full(N, 1e300)}
        return {"y": np.array(inputs["x"])}


def faulty_master(fmus, mode, trial=2, at=0.05):
    h = 1e-3
    w = tracking_wiring(Plant(fmu(fmus, "ExoPatient")), h)
    w.add("fault", Faulty(h, trial, at, mode))
    w.sources.pop(next(e for e in w.sources if str(e) == "plant.u"))
    w.connect("pd.u", "fault.x")
    w.connect("fault.y", "plant.u")
    return Master(w, h, record=["plant.q"])


@pytest.mark.parametrize("mode, message", [
    ("raise", r"block 'fault' raised ZeroDivisionError at t = 0.05: gain schedule hit zero"),
    ("nan", r"block 'fault': output y\[3\] is nan at t = 0.05"),
    ("huge", r"plant 'ExoPatient': do step \(fmi2DoStep\) returned (error|discard) at t = 0.05"),
])
def test_faults_name_component_variable_time_and_keep_earlier_trials(fmus, mode, message):
    master = faulty_master(fmus, mode)
    with pytest.raises(CosimulationError, match=message) as info:
        master.run(trials=4, duration=0.2)
    assert info.value.time == pytest.approx(0.05)
    assert len(info.value.results) == 2 and len(master.results) == 2  # trials 0 and 1 survive
    assert info.value.results[1]["plant.q"].shape == (201, N)
    master.close()


def test_non_finite_plant_output_is_named(python_plant):
    h = 1e-3
    ports = PortMap.from_toml(python_plant.with_suffix(".toml"))
    ports.parameters["nan_after"] = 0.1
    master = Master(tracking_wiring(Plant(python_plant, ports), h), h)
    with pytest.raises(CosimulationError, match=r"plant 'DecoupledArm': output angle_3 is nan at t = 0.10"):
        master.run_trial(0.5)
    master.close()


@pytest.mark.parametrize("mode", ["interrupt", "interrupt in numba"])
def test_ctrl_c_keeps_finished_trials(fmus, mode):
    master = faulty_master(fmus, mode, trial=1)
    results = master.run(trials=5, duration=0.1)
    assert len(results) == 1 and results.metadata["interrupted"]
    master.close()


# ----------------------------------------------------------------- results, memory

def test_results_save_and_load_atomically(fmus, tmp_path):
    h = 1e-3
    master = Master(tracking_wiring(Plant(fmu(fmus, "ExoPatient", 3)), h), h,
                    record=["plant.q", "pd.u", "plant.u"])
    results = master.run(trials=2, duration=0.1)
    master.close()
    path = results.save(tmp_path / "run.npz")
    loaded = Results.load(path)
    assert len(loaded) == 2 and loaded.metadata["step"] == h
    np.testing.assert_array_equal(loaded[1]["plant.q"], results[1]["plant.q"])
    np.testing.assert_array_equal(loaded[0]["plant.u"], loaded[0]["pd.u"])  # an input records its source
    assert loaded[0].metadata["steps"] == 100
    assert np.load(path)["trial0/time"].shape == (101,)  # plain numpy can read it
    before = path.read_bytes()
    results.trials[0].signals["bad"] = np.array([object()], dtype=object)
    with pytest.raises(ValueError):
        results.save(path)
    assert path.read_bytes() == before  # the old file is intact, no temporary left behind
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]


def test_thousand_trials_do_not_grow_memory(fmus):
    h = 1e-3
    master = Master(_arm_wiring(fmus, h), h, record=["arm.q"])
    for _ in range(50):
        master.run_trial(0.01)
    master.results.trials.clear()
    before = resident_kb()
    for _ in range(1000):
        master.run_trial(0.01)
        master.results.trials.clear()  # a study keeps what it needs; the master keeps nothing else
    assert resident_kb() - before < 10 * 1024
    master.close()


def _arm_wiring(fmus, h):
    w = tracking_wiring(Plant(fmu(fmus, "Exoskeleton5DOF")), h, "arm")
    w.add("zero", Constant(np.zeros(N), h))
    w.connect("zero.y", "arm.tau_ext")
    return w


# --------------------------------------------------------------- blocks cannot corrupt data

class Writer(Block):
    """Tries to overwrite its input in place, then returns ``result`` as its output."""

    def __init__(self, result=None, tamper=False):
        super().__init__(inputs={"x": 5}, outputs={"y": 5}, sample_time=0.01)
        self.result, self.tamper = result, tamper

    def update(self, t, inputs):
        if self.tamper:
            inputs["x"][:] = 99.0
        return {"y": self.result}


def writer_wiring(writer):
    w = Wiring()
    w.add("src", Constant(np.arange(5.0), 0.01))
    w.add("writer", writer)
    w.add("reader", Sum(5, sample_time=0.01))
    w.connect("src.y", "writer.x")
    w.connect("src.y", "reader.a")
    w.connect("writer.y", "reader.b")
    return Master(w, 0.01, record=["src.y"])


def test_a_block_cannot_write_to_its_inputs():
    master = writer_wiring(Writer(tamper=True))
    with pytest.raises(CosimulationError, match=r"block 'writer' raised ValueError at t = 0: .*read-only"):
        master.run_trial(0.05)


@pytest.mark.parametrize("value, got", [
    (1.5, "shape ()"),                  # a scalar would be broadcast to all 5
    (None, "shape ()"),
    ([1.0, 2.0], "shape (2,)"),
    (np.ones((5, 1)), "shape (5, 1)"),
    ("abc", "str"),
])
def test_a_block_output_of_the_wrong_shape_is_named(value, got):
    master = writer_wiring(Writer(result=value))
    with pytest.raises(CosimulationError) as info:
        master.run_trial(0.05)
    message = str(info.value)
    assert "block 'writer': output 'y' at t = 0 must be 5 value(s) of its type (float64), got" in message
    assert got in message and info.value.component == "writer"


def test_a_block_returning_no_mapping_is_named():
    class NoDict(Writer):
        def update(self, t, inputs):
            return [1.0] * 5

    with pytest.raises(CosimulationError, match="block 'writer': update returned list, not a mapping"):
        writer_wiring(NoDict(result=0)).run_trial(0.05)


def test_table_interpolates_linearly_and_steps_at_a_repeated_time():
    table = Table([0.0, 1.0, 1.0, 2.0], [[0.0], [10.0], [20.0], [40.0]], 0.1, interpolation="linear")
    expected = {-1.0: 0.0, 0.0: 0.0, 0.25: 2.5, 0.999: 9.99, 1.0: 20.0, 1.5: 30.0, 2.0: 40.0, 3.0: 40.0}
    for t, value in expected.items():
        assert table.update(t, {})["y"] == pytest.approx([value], rel=1e-12), t
    held = Table([0.0, 1.0, 1.0, 2.0], [[0.0], [10.0], [20.0], [40.0]], 0.1)
    assert held.update(0.999, {})["y"] == [0.0] and held.update(1.5, {})["y"] == [20.0]
    with pytest.raises(ValueError, match=r"interpolation must be 'hold' or \(for floats\) 'linear', not 'cubic'"):
        Table([0.0], [[0.0]], 0.1, interpolation="cubic")


# ------------------------------------------------------------------------- typed ports

def test_connect_checks_port_types(tmp_path):
    """Reference-FMU Feedthrough has ports of every FMI type: connect checks kinds as it
    checks sizes, and values keep their type end to end."""
    from conformance import REFERENCE

    fmu3 = REFERENCE / "fmi3" / "Feedthrough.fmu"
    ports = PortMap(inputs={"i": ["Int8_input"], "u": ["UInt64_input"], "b": ["Boolean_input"],
                            "s": ["String_input"], "f": ["Float64_continuous_input"]},
                    outputs={"i": ["Int8_output"], "u": ["UInt64_output"], "b": ["Boolean_output"],
                             "s": ["String_output"], "f": ["Float64_continuous_output"]})
    w = Wiring()
    w.add("ft", Plant(fmu3, ports))
    w.add("float", Constant([0.5], 0.1))
    with pytest.raises(WiringError, match=r"float.y carries float but ft.i takes Int8: a float cannot "
                                          r"drive a int port"):
        w.connect("float.y", "ft.i")
    w.add("ints", Table([0.0, 0.15], [[-7], [9]], 0.1, kind="int"))
    w.add("big", Table([0.0], [[2 ** 64 - 1]], 0.1, kind="UInt64"))
    w.add("flag", Table([0.0], [[True]], 0.1, kind="bool"))
    w.add("text", Table([0.0], [["hello, FMU"]], 0.1, kind="string"))
    for src, dst in (("ints.y", "ft.i"), ("big.y", "ft.u"), ("flag.y", "ft.b"), ("text.y", "ft.s"),
                     ("flag.y", "ft.f")):  # a bool widens into a float port
        w.connect(src, dst)
    master = Master(w, 0.1, record=["ft.i", "ft.u", "ft.b", "ft.s", "ft.f"])
    result = master.run_trial(0.3)
    master.close()
    assert result["ft.i"][:, 0].tolist() == [-7, -7, 9, 9] and result["ft.i"].dtype == np.int64
    assert result["ft.u"][0, 0] == 2 ** 64 - 1 and result["ft.u"].dtype == np.uint64
    assert result["ft.b"].all() and result["ft.f"][0, 0] == 1.0
    assert result["ft.s"][-1, 0] == "hello, FMU"
    loaded = Results(trials=[result]).save(tmp_path / "typed.npz")
    again = Results.load(loaded)[0]
    assert again["ft.u"][0, 0] == 2 ** 64 - 1 and again["ft.s"][0, 0] == "hello, FMU"


def test_a_port_mixing_fmi_types_is_refused():
    from conformance import REFERENCE

    with pytest.raises(PlantError, match=r"output port 'out' mixes FMI types: Int8_output \(Int8\), "
                                         r"Float64_continuous_output \(Float64\)"):
        Plant(REFERENCE / "fmi3" / "Feedthrough.fmu",
              PortMap(outputs={"out": ["Int8_output", "Float64_continuous_output"]}))


def test_an_int_block_output_must_be_integers():
    class Half(Block):
        def __init__(self):
            super().__init__(inputs={}, outputs={"n": 1}, sample_time=0.1, feedthrough=False,
                             output_types={"n": "int"})

        def update(self, t, inputs):
            return {"n": [0.5]}

    w = Wiring()
    w.add("half", Half())
    master = Master(w, 0.1, record=["half.n"])
    with pytest.raises(CosimulationError, match=r"output 'n' at t = 0 must be 1 value\(s\) of its "
                                                r"type \(int64\), got list: \[0.5\] \(a int64 port "
                                                r"takes integers, not float64\)"):
        master.run_trial(0.2)


def _counting_wiring():
    w = Wiring()
    w.add("clock", Signal(lambda t: np.array([t]), 1, 0.01))
    w.add("copy", Sum(1, 0.01))
    w.add("zero", Constant([0.0], 0.01))
    w.connect("clock.y", "copy.a")
    w.connect("zero.y", "copy.b")
    return w


def test_realtime_pacing_never_runs_ahead_of_the_wall_clock():
    """Factor 4: 0.4 s simulated take at least 0.1 s of wall time, less the 1 ms a point may
    be early (a lower bound: load only makes it later), the same numbers as unpaced, and the
    lag is reported."""
    import time as wall

    paced = Master(_counting_wiring(), 0.01, record=["copy.y"], realtime=4.0)
    start = wall.perf_counter()
    result = paced.run_trial(0.4)
    assert wall.perf_counter() - start >= 0.1 - 1e-3
    free = Master(_counting_wiring(), 0.01, record=["copy.y"]).run_trial(0.4)
    np.testing.assert_array_equal(result["copy.y"], free["copy.y"])
    report = result.metadata["realtime"]
    assert report["factor"] == 4.0 and report["points"] == 41 and report["max_lag_s"] >= report["mean_lag_s"] >= 0
    with pytest.raises(ValueError, match="real-time factor must be positive"):
        Master(_counting_wiring(), 0.01, realtime=0.0)


@pytest.mark.parametrize("factor, simulated", [(1.0, 0.3), (10.0, 1.0)])
def test_realtime_pacing_does_not_run_slower_than_asked(factor, simulated):
    """The upper side, as a ratio: the paced trial takes at most 4 x (its due wall time plus
    the same trial unpaced, measured beside it). A factor multiplied instead of divided makes
    factor 10 take 100 x its due time; load slows both runs alike, and a run that cannot keep
    up runs unpaced (so load cannot fail this)."""
    import time as wall

    start = wall.perf_counter()
    Master(_counting_wiring(), 0.01, record=["copy.y"]).run_trial(simulated)
    unpaced = wall.perf_counter() - start
    start = wall.perf_counter()
    Master(_counting_wiring(), 0.01, record=["copy.y"], realtime=factor).run_trial(simulated)
    paced = wall.perf_counter() - start
    assert paced / (simulated / factor + unpaced) <= 4.0


def test_a_paused_then_stopped_pacer_ends_the_trial_where_it_is():
    import threading

    from cosim.realtime import Pacer

    pacer = Pacer(10.0)
    master = Master(_counting_wiring(), 0.01, record=["copy.y"], realtime=pacer)
    threading.Timer(0.05, pacer.pause).start()
    threading.Timer(0.3, pacer.stop).start()
    result = master.run_trial(100.0)  # 10 s of wall time unpaused: ends long before
    stopped = result.metadata["stopped"]
    assert 0 < stopped < 5.0 and len(result.time) == round(stopped / 0.01)
    np.testing.assert_allclose(result["copy.y"][:, 0], result.time)


class _TrialWatcher(Block):
    """Notes each reset and end_trial, and the last input it saw."""

    def __init__(self, h):
        super().__init__(inputs={"x": 1}, outputs={}, sample_time=h)
        self.calls, self.last = [], None

    def reset(self):
        self.calls.append("reset")

    def update(self, t, inputs):
        self.last = float(inputs["x"][0])
        return {}

    def end_trial(self, trial):
        self.calls.append((trial, self.last))


def test_blocks_hear_of_each_trials_end_with_its_index(python_plant):
    """reset() before every trial (the first too), end_trial(k) after trial k with the
    block as the trial left it; the native loop calls it as the Python one does."""
    h = 1e-3
    for native in (True, False):
        w = Wiring()
        w.add("plant", Plant(python_plant, PortMap(inputs={"u": ["torque_1"]}, outputs={"q": ["angle_1"]}),
                             feedthrough=False))
        w.add("one", Constant([1.0], h))
        w.add("watch", _TrialWatcher(h))
        w.connect("one.y", "plant.u")
        w.connect("plant.q", "watch.x")
        master = Master(w, h, native=native, progress=False)
        for _ in range(3):
            master.run_trial(0.1)
        master.close()
        calls = w.components["watch"].calls
        assert calls[::2] == ["reset"] * 3 and [c[0] for c in calls[1::2]] == [0, 1, 2]
        assert all(c[1] > 0 for c in calls[1::2])  # the trial's last sample, before the next reset


def test_a_port_size_is_any_integer_but_not_a_bool_or_a_float():
    """np.int64(2) (what numpy arithmetic gives) was refused as a port size."""
    assert Block({"x": np.int64(2)}, {"y": np.int32(1)}, 0.1).inputs == {"x": 2}
    for bad in (True, 2.0, 0, "2"):
        with pytest.raises(ValueError, match="needs a positive integer size"):
            Block({"x": bad}, {}, 0.1)


def test_a_trial_result_as_columns_csv_dataframe_and_html(tmp_path):
    """Per-element columns named as FMPy names them, in a CSV, a DataFrame and a notebook view."""
    import pandas

    from cosim.results import TrialResult

    t = np.array([0.0, 0.5, 1.0])
    q = np.column_stack([t, 2 * t])
    result = TrialResult(t, {"arm.q": q, "safety.tripped": np.array([[False], [True], [True]])}, {"trial": 0})
    assert list(result.columns()) == ["time", "arm.q[1]", "arm.q[2]", "safety.tripped"]
    frame = pandas.read_csv(result.to_csv(tmp_path / "r.csv"))
    np.testing.assert_array_equal(frame["arm.q[2]"], 2 * t)
    assert list(frame["safety.tripped"]) == [False, True, True]
    assert result.to_dataframe().shape == (3, 4)
    view = result._repr_html_()
    assert "arm.q" in view and "0 .. 2" in view and "3 samples" in view
    both = Results([result, result]).to_dataframe()
    assert list(both["trial"]) == [0, 0, 0, 1, 1, 1]


def test_a_stall_the_run_catches_up_from_is_counted_not_a_failure_to_keep_up():
    """The console marked a whole section "cannot keep up" for one 1.6 s stall at its start:
    now the stall is counted, and keeping up is judged by the latest point's lag."""
    import time as wall

    from cosim.realtime import Pacer

    pacer = Pacer(factor=1.0, tolerance=0.1)
    pacer.start(0.0)
    pacer.wait(0.0)
    wall.sleep(0.3)  # the stall (in this process: what is measured is this very delay)
    pacer.wait(0.01)
    assert not pacer.kept_up and pacer.stalls == 1 and pacer.max_lag >= 0.29
    pacer.wait(1.0)  # due in the future again: waited for, the lag back to about zero
    report = pacer.report()
    assert report["kept_up"] and report["stalls"] == 1 and report["worst_at_s"] == 0.01
