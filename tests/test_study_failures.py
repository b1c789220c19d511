"""Study A keeps what finished when a trial fails: a plant's error in one law's iteration 3
keeps that law's iterations 1-2, the other law's and the other start's whole runs; a start
whose worker process crashes keeps the other start's; the summary and the exit code say what
failed, where."""

import json
import os
import signal

import numpy as np
import pytest

import studies.exo_nilc as exo_nilc
from controllers import NILC
from cosim.cli import main
from cosim.master import CosimulationError, Master
from studies.exo_nilc import StudyConfig


def fmu_dir(fmus):
    return str(fmus[("Exoskeleton5DOF", 2)].path.parent.parent)


def test_a_failed_trial_keeps_every_finished_iteration(fmus, tmp_path, monkeypatch, capsys):
    config = StudyConfig(iterations=4, duration=0.5, fmu_dir=fmu_dir(fmus))
    paper_q0 = exo_nilc.initial_state(StudyConfig(start="paper"))[0]
    original = Master.run_trial

    def run_trial(self, duration, *args, **kwargs):
        law = self.wiring.components["ilc"]
        from_paper = np.array_equal(self.wiring.components["arm"].ports.parameters["q_start[1]"], paper_q0[0])
        if isinstance(law, NILC) and from_paper and self._trials_run == 2:
            raise CosimulationError("plant 'arm': do step (fmi2DoStep) returned error at t = 0.25: "
                                    "the integrator failed", "arm", "", 0.25)
        return original(self, duration, *args, **kwargs)

    monkeypatch.setattr(Master, "run_trial", run_trial)
    summary = exo_nilc.main(config, ["aligned", "paper"], tmp_path, workers=2)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    counts = {start: {k: len(c["rms_error"]) for k, c in s["controllers"].items()}
              for start, s in on_disk["starts"].items()}
    assert counts == {"aligned": {"nilc": 4, "ilc": 4}, "paper": {"nilc": 2, "ilc": 4}}
    assert not on_disk["interrupted"]
    [failure] = on_disk["failures"]
    assert failure["controller"] == "nilc" and failure["start"] == "paper" and failure["iteration"] == 3
    assert failure["component"] == "arm" and failure["time_s"] == 0.25 and "integrator failed" in failure["message"]
    assert on_disk["starts"]["paper"]["controllers"]["nilc"]["failed"]["iteration"] == 3
    assert (tmp_path / on_disk["starts"]["paper"]["traces"]).exists()

    monkeypatch.setattr(exo_nilc, "main", lambda *a, **k: summary)
    assert main(["study", "exo-nilc", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "nilc from the paper start failed in iteration 3" in err and "summary.json" in err


def test_a_crashed_worker_keeps_the_other_start(fmus, tmp_path, monkeypatch):
    """The paper start's worker dies of a segfault in its first trial: the aligned start's
    results are written, and the failure names the start and the signal."""
    original = exo_nilc._timed_study

    def crash_paper(config, report):
        if config.start == "paper":
            os.kill(os.getpid(), signal.SIGSEGV)
        return original(config, report)

    monkeypatch.setattr(exo_nilc, "_timed_study", crash_paper)
    config = StudyConfig(iterations=2, duration=0.5, fmu_dir=fmu_dir(fmus))
    summary = exo_nilc.main(config, ["aligned", "paper"], tmp_path, workers=2)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert list(on_disk["starts"]) == ["aligned"] and not on_disk["interrupted"]
    assert [len(c["rms_error"]) for c in on_disk["starts"]["aligned"]["controllers"].values()] == [2, 2]
    [failure] = summary["failures"]
    assert failure["start"] == "paper" and "SIGSEGV" in failure["message"]


def test_when_nothing_finished_the_error_says_so(fmus, tmp_path, monkeypatch, capsys):
    def fail(self, duration, *args, **kwargs):
        raise CosimulationError("plant 'arm': get outputs returned error at t = 0", "arm", "", 0.0)

    monkeypatch.setattr(Master, "run_trial", fail)
    monkeypatch.chdir(tmp_path)
    code = main(["study", "exo-nilc", "--iterations", "2", "--duration", "0.5", "--start", "aligned",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1 and "nothing was written" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_kill_9_of_study_a_leaves_no_worker_behind(fmus, tmp_path):
    """SIGKILL of the command while both starts run in their workers: within 5 s no process
    of it is left (they kept the caller's pipes open, so a script waiting on it hung)."""
    import subprocess
    import sys

    import psutil

    process = subprocess.Popen([sys.executable, "-m", "cosim", "study", "exo-nilc", "--iterations", "400",
                                "--duration", "2", "--out", str(tmp_path / "out")], stderr=subprocess.PIPE,
                               text=True)
    seen = []
    while not all(any(f"{start} start" in line for line in seen) for start in ("aligned", "paper")):
        seen.append(process.stderr.readline())
        assert seen[-1], seen  # (both starts under way: each worker has finished an iteration)
    workers = psutil.Process(process.pid).children(recursive=True)
    assert len(workers) >= 2
    process.kill()
    process.wait(30)
    gone, alive = psutil.wait_procs(workers, timeout=5)
    for left in alive:
        left.kill()
    assert not alive
    assert process.stderr.read() is not None  # (EOF: nobody holds the pipe any more)


def test_a_law_failing_in_lockstep_leaves_the_other_law_as_it_would_run(fmus, tmp_path, monkeypatch):
    """The laws stepped together (cosim.lockstep, as where the native loop is not available):
    NILC's plant fails in iteration 3; the PID-type law goes on alone from that iteration and
    ends with exactly the errors of a run in which nothing failed."""
    from cosim.lockstep import Lockstep

    monkeypatch.setattr(Master, "runs_natively", property(lambda self: False))
    config = StudyConfig(iterations=4, duration=0.5, fmu_dir=fmu_dir(fmus))
    clean = exo_nilc.run_controllers(config, ["nilc", "ilc"])
    original, calls = Lockstep.run_trial, []

    def run_trial(self, duration, *args, **kwargs):
        calls.append(len(self.masters))
        if len(calls) == 3:
            error = CosimulationError("lockstep, instance 0: plant 'arm': do step (fmi2DoStep) returned "
                                      "error at t = 0.25", "arm", "", 0.25)
            error.instance = 0
            raise error
        return original(self, duration, *args, **kwargs)

    monkeypatch.setattr(Lockstep, "run_trial", run_trial)
    runs = exo_nilc.run_controllers(config, ["nilc", "ilc"])
    assert calls == [2, 2, 2]  # (then the PID-type law alone, in its own master)
    assert len(runs["nilc"]["rms_error"]) == 2 and runs["nilc"]["failed"]["iteration"] == 3
    assert runs["ilc"]["rms_error"] == clean["ilc"]["rms_error"] and "failed" not in runs["ilc"]
    assert runs["nilc"]["rms_error"] == clean["nilc"]["rms_error"][:2]
