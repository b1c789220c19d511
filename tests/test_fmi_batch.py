"""cosim.fmi_batch: plants set, stepped and read by one C loop give, to the last bit, what
the one-plant-at-a-time calls give; a failing call is the plant's own error, named; without
a C compiler the masters fall back to those calls."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import fmi_batch
from cosim.lockstep import Lockstep
from cosim.master import CosimulationError, Master, Wiring
from cosim.plant import Plant, PortMap
from test_master import PATIENT, fmu, tracking_wiring

H = 1e-3
REFERENCE = Path(__file__).parent / "data" / "reference-fmus"


def split_master(fmus, version):
    """The arm and patient FMUs under a PD loop (two plants, one of them fed through)."""
    ports = PortMap.from_toml(fmu(fmus, "PatientLimb5", version).with_suffix(".toml"))
    ports.parameters.update(PATIENT)
    w = tracking_wiring(Plant(fmu(fmus, "Exoskeleton5DOF", version)), H, "arm")
    w.add("patient", Plant(fmu(fmus, "PatientLimb5", version), ports))
    for src, dst in (("arm.q", "patient.q"), ("arm.qd", "patient.qd"), ("patient.tau", "arm.tau_ext")):
        w.connect(src, dst)
    return Master(w, H, record=["arm.q", "arm.qd", "patient.tau"], progress=False)


def trial(master):
    result = master.run_trial(0.3)
    master.close()
    return result


@pytest.mark.parametrize("version", [2, 3])
def test_batched_calls_give_the_one_by_one_results_to_the_bit(fmus, version, monkeypatch):
    master = split_master(fmus, version)
    master.open()
    assert fmi_batch.batchable(list(master.plants.values()))  # (else this compares nothing)
    batched = trial(master)
    monkeypatch.setattr(fmi_batch, "_library", lambda: None)
    one_by_one = trial(split_master(fmus, version))
    for spec in ("arm.q", "arm.qd", "patient.tau"):
        assert np.array_equal(batched[spec], one_by_one[spec]), spec


def test_a_non_finite_output_in_a_lockstep_batch_names_instance_plant_and_variable(python_plant):
    def master(nan_after):
        ports = PortMap.from_toml(python_plant.with_suffix(".toml"))
        ports.parameters["nan_after"] = nan_after
        return Master(tracking_wiring(Plant(python_plant, ports), H), H, progress=False)

    lockstep = Lockstep([master(1e30), master(0.1)])
    with pytest.raises(CosimulationError, match=r"instance 1: plant 'DecoupledArm': output angle_3 is nan "
                                                r"at t = 0.10") as caught:
        lockstep.run_trial(0.3)
    assert caught.value.instance == 1 and caught.value.component == "plant"
    lockstep.close()


def test_without_a_c_compiler_the_master_calls_the_plants_one_by_one(fmus, tmp_path):
    """CC names no compiler and the cache is empty: the loop cannot be built, the run still is."""
    script = ("import sys; from pathlib import Path; from types import SimpleNamespace\n"
              "from cosim import fmi_batch; from test_fmi_batch import split_master, trial\n"
              "fmus = {(m, 2): SimpleNamespace(path=Path(p)) for m, p in zip(sys.argv[1::2], sys.argv[2::2])}\n"
              "result = trial(split_master(fmus, 2))\n"
              "print(fmi_batch._library() is None, result['arm.q'].shape)\n")
    models = [str(x) for m in ("Exoskeleton5DOF", "PatientLimb5") for x in (m, fmu(fmus, m))]
    env = {**os.environ, "CC": "no-such-compiler", "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script, *models], env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[0] == "True (301, 5)"


@pytest.mark.parametrize("version", [2, 3])
def test_a_batched_plant_asking_to_terminate_ends_the_trial_as_one_by_one(version, monkeypatch):
    """Stair asks to terminate at t = 9 (its Integer output left out: it is batched)."""
    stair = REFERENCE / f"fmi{version}" / "Stair.fmu"

    def run(master):
        master.open()
        batched = fmi_batch.batchable(list(master.plants.values()))
        result = master.run_trial(12.0)
        master.close()
        return batched, result.metadata["terminated"], len(result.time)

    def stair_master():
        w = Wiring()
        w.add("stair", Plant(stair, PortMap()))
        return Master(w, 0.5, progress=False)

    batched = run(stair_master())
    monkeypatch.setattr(fmi_batch, "_library", lambda: None)
    one_by_one = run(stair_master())
    assert batched[0] and not one_by_one[0]
    assert batched[1:] == one_by_one[1:]
    assert batched[1]["plant"] == "Stair" and batched[1]["time"] == pytest.approx(9.0)
    lockstep = Lockstep([stair_master(), stair_master()])
    with pytest.raises(CosimulationError, match="instance 0: .*terminate.*whole for every instance"):
        lockstep.run_trial(12.0)
    lockstep.close()
