"""Lockstep runs: several masters of one shape stepped together compute, to the last bit,
what each computes alone; batched blocks keep each instance's state; bad input is named."""

import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from controllers import NILC, PIDILC, SafetySupervisor, Saturation, VelocityEstimator
from cosim.blocks import Block, Constant, PDController, Sum, Table
from cosim.export import build
from cosim.lockstep import Lockstep
from cosim.master import CosimulationError, Master, Wiring, WiringError
from cosim.plant import Plant, PortMap
from studies.exo_nilc import StudyConfig, run_controller, run_controllers

STEP = 1e-3


def arm_loop(fmus, law, q_ref=0.3, record=("arm.q", "safety.u", "ilc.u")):
    """The exoskeleton under a learning law, a velocity estimator and a safety supervisor
    (tight limits, so that clipping and limit switches happen), tracking a table."""
    path = fmus[("Exoskeleton5DOF", 2)].path
    w = Wiring()
    w.add("arm", Plant(path, PortMap.from_toml(path.with_suffix(".toml"))))
    times = np.arange(0, 0.5 + STEP / 2, STEP)
    w.add("ref", Table(times, q_ref * np.sin(3 * times)[:, None] * np.ones(5), STEP))
    w.add("ref_rate", Table(times, 3 * q_ref * np.cos(3 * times)[:, None] * np.ones(5), STEP))
    w.add("velocity", VelocityEstimator(5, STEP))
    w.add("ilc", law)
    w.add("safety", SafetySupervisor(np.full(5, -0.2), np.full(5, 0.2), 15.0, STEP))
    w.add("zero", Constant(np.zeros(5), STEP))
    w.add("sum", Sum(5, STEP))
    for src, dst in (("ref.y", "ilc.q_d"), ("ref_rate.y", "ilc.qd_d"), ("arm.q", "ilc.q"),
                     ("arm.q", "velocity.q"), ("velocity.qd", "ilc.qd"), ("ilc.u", "sum.a"),
                     ("zero.y", "sum.b"), ("sum.y", "safety.u"), ("arm.q", "safety.q"),
                     ("safety.u", "arm.u"), ("zero.y", "arm.tau_ext")):
        w.connect(src, dst)
    return Master(w, STEP, record=list(record), progress=False)


def laws():
    gains = ([10, 20, 10, 10, 10], [5, 2.4, 3, 4, 3], [3, 4, 3, 5, 4], STEP, 0.5)
    return [NILC(*gains), PIDILC(*gains), NILC(*gains, saturation=Saturation(0.5, 1.0, 0.02)),
            PIDILC(*gains, q_filter_hz=5.0)]


def test_lockstep_trials_equal_the_masters_alone_to_the_last_bit(fmus):
    alone = [arm_loop(fmus, law, q_ref) for law, q_ref in zip(laws(), (0.3, 0.5, 0.4, 0.6))]
    together = [arm_loop(fmus, law, q_ref) for law, q_ref in zip(laws(), (0.3, 0.5, 0.4, 0.6))]
    lockstep = Lockstep(together)
    assert set(lockstep.batched) >= {"ref", "ref_rate", "velocity", "ilc", "safety", "zero", "sum"}
    for trial in range(3):  # learning carries over: each law's feed-forward is its own
        mine = [m.run_trial(0.5) for m in alone]
        theirs = lockstep.run_trial(0.5)
        for a, b in zip(mine, theirs):
            for spec in ("arm.q", "safety.u", "ilc.u"):
                assert np.array_equal(a[spec], b[spec]), (trial, spec)
    for a, b in zip(alone, together):
        sa, sb = a.blocks["safety"], b.blocks["safety"]
        assert sa.events == sb.events and sa.saturated == sb.saturated
        assert np.array_equal(a.blocks["ilc"].feedforward, b.blocks["ilc"].feedforward)
    assert sum(m.blocks["safety"].saturated for m in alone) > 0  # clipping was exercised
    assert sum(len(m.blocks["safety"].events) for m in alone) > 0  # and the limit switches


def test_study_a_laws_in_lockstep_equal_each_run_alone(fmus):
    config = StudyConfig(iterations=2, duration=2.0, start="paper")
    together = run_controllers(config, ["nilc", "ilc"])
    for kind in ("nilc", "ilc"):
        alone = run_controller(config, kind)
        for key in ("rms_error", "max_error", "saturated_samples", "limit_events"):
            assert alone[key] == together[kind][key], (kind, key)


class Doubler(Block):
    """A block with no batched version: the lockstep updates it instance by instance."""

    def __init__(self):
        super().__init__(inputs={"x": 5}, outputs={"y": 5}, sample_time=STEP)

    def update(self, t, inputs):
        return {"y": 2 * inputs["x"]}


def pd_loop(fmus, gain, extra=None):
    path = fmus[("Exoskeleton5DOF", 2)].path
    w = Wiring()
    w.add("arm", Plant(path, PortMap.from_toml(path.with_suffix(".toml"))))
    w.add("pd", PDController(gain, 1.0, STEP, n=5))
    w.add("ref", Constant(np.full(5, 0.2), STEP))
    w.add("double", extra or Doubler())
    for src, dst in (("ref.y", "pd.r"), ("ref.y", "pd.r_dot"), ("arm.q", "pd.y"), ("arm.qd", "pd.y_dot"),
                     ("pd.u", "double.x"), ("double.y", "arm.u"), ("ref.y", "arm.tau_ext")):
        w.connect(src, dst, factor=0.5) if dst == "arm.tau_ext" else w.connect(src, dst)
    return Master(w, STEP, record=["arm.q", "double.y"], progress=False)


def test_unbatched_blocks_and_scaled_connections_step_one_by_one(fmus):
    alone = [pd_loop(fmus, g).run_trial(0.2) for g in (20.0, 40.0)]
    lockstep = Lockstep([pd_loop(fmus, g) for g in (20.0, 40.0)])
    assert "double" not in lockstep.batched and "pd" in lockstep.batched
    for a, b in zip(alone, lockstep.run_trial(0.2)):
        assert np.array_equal(a["arm.q"], b["arm.q"]) and np.array_equal(a["double.y"], b["double.y"])


class NaNAfter(Doubler):
    def __init__(self, when):
        super().__init__()
        self.when = when

    def update(self, t, inputs):
        return {"y": np.full(5, np.nan) if t >= self.when else 2 * inputs["x"]}


def test_a_nan_names_the_instance_block_port_and_time(fmus):
    lockstep = Lockstep([pd_loop(fmus, 20.0), pd_loop(fmus, 20.0, NaNAfter(0.05))])
    with pytest.raises(CosimulationError) as caught:
        lockstep.run_trial(0.2)
    error = caught.value
    assert error.instance == 1 and error.component == "double" and error.variable == "y[1]"
    assert error.time == pytest.approx(0.05) and "instance 1" in str(error)


def test_masters_of_another_shape_are_refused(fmus):
    other = pd_loop(fmus, 20.0)
    other.wiring.components["double"].sample_time = 2 * STEP
    with pytest.raises(WiringError, match="differs|sample time"):
        Lockstep([pd_loop(fmus, 20.0), Master(other.wiring, 2 * STEP)])
    shared = pd_loop(fmus, 20.0)
    twin = Wiring()
    for name, component in shared.wiring.components.items():
        twin.add(name, component if name == "arm" else pd_loop(fmus, 20.0).wiring.components[name])
    for end, source in shared.wiring.sources.items():
        twin.connect(str(source), str(end), *shared.wiring.transforms.get(end, (1.0, 0.0)))
    with pytest.raises(WiringError, match="share a plant"):
        Lockstep([shared, Master(twin, STEP, record=["arm.q", "double.y"])])
    with pytest.raises(WiringError, match="records"):
        Lockstep([pd_loop(fmus, 20.0), Master(pd_loop(fmus, 20.0).wiring, STEP, record=["arm.q"])])


def test_study_a_in_two_processes_stops_cleanly_on_sigterm(tmp_path):
    """Both starts run in worker processes; SIGTERM to the command: exit 130, each start's
    finished iterations in summary.json (marked interrupted), nothing half-written."""
    for model in ("Exoskeleton5DOF", "PatientLimb5"):
        build(model, 2)  # the command's FMUs, up to date before it starts
    out = tmp_path / "study"
    process = subprocess.Popen([sys.executable, "-m", "cosim", "study", "exo-nilc", "--iterations", "400",
                                "--duration", "2", "--out", str(out)], stderr=subprocess.PIPE, text=True)
    seen = [process.stderr.readline() for _ in range(4)]  # both starts under way: an iteration each
    while not all(any(f"{start} start" in line for line in seen) for start in ("aligned", "paper")):
        seen.append(process.stderr.readline())
        assert seen[-1], seen
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and set(summary["starts"]) == {"aligned", "paper"}
    for start in summary["starts"].values():
        counts = {len(c["rms_error"]) for c in start["controllers"].values()}
        assert len(counts) == 1 and 0 < counts.pop() < 400  # the laws in lockstep: equal
    assert not list(out.rglob("*.tmp"))
