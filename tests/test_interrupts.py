"""Ctrl-C / SIGTERM at any moment: the finished work is written whole and marked, or nothing
is written and the message says so. An interrupt is injected at a chosen point (Python turns
the signal into KeyboardInterrupt wherever the main thread is); one test sends a real SIGTERM."""

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

import studies.exo_nilc as exo_nilc
from cosim.cli import main
from cosim.master import Master
from cosim.plant import EXTRACT_PREFIX
from studies.exo_nilc import StudyConfig


def fmu_dir(fmus):
    return str(fmus[("Exoskeleton5DOF", 2)].path.parent.parent)


def interrupt_on_call(monkeypatch, owner, name, call):
    """Make ``owner.name`` raise KeyboardInterrupt on its ``call``-th call (1-based)."""
    original, calls = getattr(owner, name), []

    def wrapper(*args, **kwargs):
        calls.append(1)
        if len(calls) == call:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, wrapper)


def no_temporaries(directory):
    return not list(directory.rglob("*.tmp"))


@pytest.mark.parametrize("call, finished", [(1, {"nilc": 0}), (4, {"nilc": 1, "ilc": 1}),
                                            (5, {"nilc": 2, "ilc": 2})])
def test_study_a_interrupted_in_a_trial_keeps_the_finished_iterations(fmus, tmp_path, monkeypatch, call, finished):
    """The two laws' trials alternate (NILC, ILC, NILC, ...): an interrupt in a trial keeps
    the iterations before it (an iteration is kept whole, both laws, or not at all)."""
    interrupt_on_call(monkeypatch, Master, "run_trial", call)
    config = StudyConfig(iterations=3, duration=1.0, fmu_dir=fmu_dir(fmus))
    if not any(finished.values()):
        with pytest.raises(KeyboardInterrupt):
            exo_nilc.main(config, ["aligned"], tmp_path)
        assert not list(tmp_path.iterdir())
        return
    summary = exo_nilc.main(config, ["aligned"], tmp_path)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["interrupted"] is True and summary["interrupted"] is True
    assert {k: len(c["rms_error"]) for k, c in on_disk["controllers"].items()} == finished
    assert (tmp_path / on_disk["traces"]).exists() and no_temporaries(tmp_path)


def test_study_a_interrupted_while_setting_up_writes_nothing(fmus, tmp_path, monkeypatch, capsys):
    interrupt_on_call(monkeypatch, exo_nilc, "_plants", 1)
    with pytest.raises(KeyboardInterrupt):
        exo_nilc.main(StudyConfig(iterations=2, duration=1.0, fmu_dir=fmu_dir(fmus)), ["aligned"], tmp_path)
    assert not list(tmp_path.iterdir())


def test_study_a_interrupted_while_drawing_keeps_a_complete_summary(fmus, tmp_path, monkeypatch):
    import studies.exo_nilc_figures as figures

    interrupt_on_call(monkeypatch, figures, "write_figures", 1)
    summary = exo_nilc.main(StudyConfig(iterations=2, duration=1.0, fmu_dir=fmu_dir(fmus)), ["aligned"], tmp_path)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    assert on_disk["interrupted"] and on_disk["figures_incomplete"]
    assert [len(c["rms_error"]) for c in on_disk["controllers"].values()] == [2, 2]


def test_the_cli_says_what_was_kept(tmp_path, monkeypatch, capsys):
    def interrupted(config, starts, out, workers=2):
        raise KeyboardInterrupt

    monkeypatch.setattr(exo_nilc, "main", interrupted)
    assert main(["study", "exo-nilc", "--out", str(tmp_path)]) == 130
    assert "interrupted before anything had finished: no results were written" in capsys.readouterr().err


def test_sigterm_stops_simulate_with_nothing_half_written(fmus, tmp_path):
    """A real signal: SIGTERM during a long `simulate` run ends it like Ctrl-C (exit 130, the
    message, no CSV and no temporary file)."""
    out = tmp_path / "out.csv"
    process = subprocess.Popen([sys.executable, "-m", "cosim", "simulate", str(fmus[("Exoskeleton5DOF", 2)].path),
                                "--stop-time", "2000", "--step", "0.001", "--output", str(out)],
                               stderr=subprocess.PIPE, text=True)
    unpacked = Path(tempfile.gettempdir()).glob  # the run has opened its plant: inside the run (about a minute)
    while process.poll() is None and not list(unpacked(f"{EXTRACT_PREFIX}{process.pid}-*")):
        time.sleep(0.1)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "interrupted before anything had finished: no results were written" in err
    assert "Traceback" not in err and not out.exists() and no_temporaries(tmp_path)


def test_wam_section_interrupted_in_its_second_section_keeps_the_first(fmus, tmp_path, monkeypatch):
    """--gravity both, Ctrl-C while the zero-gravity section runs: the full-gravity section is
    in summary.json, marked interrupted, with its traces; no comparison is claimed."""
    import studies.wam_section as wam_section

    interrupt_on_call(monkeypatch, Master, "run_trial", 2)
    config = wam_section.SectionConfig(patient="R1", cycles=1,
                                       fmu_dir=str(fmus[("WAM4DOF", 2)].path.parent.parent))
    summary = wam_section.main(config, ["full", "zero"], tmp_path)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["interrupted"] is True and list(on_disk["sections"]) == ["full"]
    assert "gravity_comparison" not in on_disk and summary["interrupted"]
    assert (tmp_path / on_disk["sections"]["full"]["traces"]).exists() and no_temporaries(tmp_path)
    interrupt_on_call(monkeypatch, Master, "run_trial", 1)
    with pytest.raises(KeyboardInterrupt):
        wam_section.main(config, ["full"], tmp_path / "none")
    assert not (tmp_path / "none").exists()


def test_study_a_ctrl_c_while_writing_traces_still_writes_a_complete_summary(fmus, tmp_path, monkeypatch):
    """A real SIGINT arriving while the traces are written is held back until they and the
    summary are complete; the figures are then skipped and the summary says so."""
    import os

    original = exo_nilc._save_traces

    def signalled(*args):
        os.kill(os.getpid(), signal.SIGINT)
        return original(*args)

    monkeypatch.setattr(exo_nilc, "_save_traces", signalled)
    summary = exo_nilc.main(StudyConfig(iterations=1, duration=1.0, fmu_dir=fmu_dir(fmus)), ["aligned"], tmp_path)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["interrupted"] and on_disk["figures_incomplete"] and "figures" not in on_disk
    assert (tmp_path / on_disk["traces"]).exists() and summary["interrupted"] and no_temporaries(tmp_path)


def test_sigterm_ends_a_run_stuck_in_a_hanging_fmu(tmp_path):
    """An FMU whose doStep never returns (Dahlquist with an endless loop planted): Python
    cannot act on SIGTERM inside that C call; after the grace period the command ends anyway
    (exit 130, the message), instead of ignoring the signal for ever."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_isolated_plant import faulty_fmu

    process = subprocess.Popen([sys.executable, "-m", "cosim", "simulate", str(faulty_fmu(tmp_path, "hang")),
                                "--stop-time", "1", "--output", str(tmp_path / "out.csv")],
                               stderr=subprocess.PIPE, text=True)
    stat = Path(f"/proc/{process.pid}/stat")
    while process.poll() is None and _cpu_seconds(stat) < 8.0:  # (start-up takes 2-3 s: then spinning in the FMU)
        time.sleep(0.1)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130 and "did not return for 5 s" in err and "Traceback" not in err, err
    assert not (tmp_path / "out.csv").exists()


def _cpu_seconds(stat: Path) -> float:
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
