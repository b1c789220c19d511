"""Found by probing as an attacker and a careless user would, each fixed and held here: saved
sections never overwritten, the local Dask cluster on loopback only, result files with the
user's umask, the front end's nesting limit checked in linear time, integer values that
would wrap refused, damaged or unsafe FMU archives named, the CLI's hostile-argument table."""

import os
import stat
import sys
import threading
import zipfile
from pathlib import Path

import pytest

from cosim.atomic import write_atomic
from cosim.modelica import MAX_NESTING, ModelicaError, load
from cosim.plant import Plant, PlantError, PortMap, archive_problem
from cosim.port_types import from_text, to_fmi

sys.path.insert(0, str(Path(__file__).resolve().parent))
import probe_cli  # noqa: E402

DAHLQUIST = Path(__file__).resolve().parent / "data" / "reference-fmus" / "fmi2" / "Dahlquist.fmu"


def test_a_new_section_never_replaces_a_saved_one(tmp_path):
    """With only section_002/ there (001 deleted), the next is 003; two consoles claiming at
    once on one folder get different folders."""
    from studies.console.session import claim_section_directory

    (tmp_path / "section_002").mkdir()
    (tmp_path / "section_002" / "summary.json").write_text("{}")
    assert claim_section_directory(tmp_path).name == "section_003"
    claimed, barrier = [], threading.Barrier(8)

    def claim():
        barrier.wait()
        claimed.append(claim_section_directory(tmp_path).name)

    threads = [threading.Thread(target=claim) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(set(claimed)) == 8 and (tmp_path / "section_002" / "summary.json").read_text() == "{}"


def test_the_local_dask_cluster_listens_on_loopback_only():
    """Scheduler, workers and the (unauthenticated) dashboard: every listening socket of the
    process and its workers is on 127.0.0.1."""
    import psutil

    from studies.wam_programme import _connect

    client, cluster = _connect(None, 1)
    try:
        assert "127.0.0.1" in client.dashboard_link
        processes = [psutil.Process(), *psutil.Process().children(recursive=True)]
        listening = [c.laddr for p in processes for c in p.net_connections(kind="inet") if c.status == "LISTEN"]
    finally:
        client.close()
        cluster.close()
    assert listening and all(address.ip == "127.0.0.1" for address in listening), listening


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_result_files_get_the_umask_not_0600(tmp_path, umask):
    previous = os.umask(umask)
    try:
        path = write_atomic(tmp_path / "r.json", "{}")
    finally:
        os.umask(previous)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_deep_brackets_are_refused_at_once_with_the_line(tmp_path):
    """50,000 nested parentheses: refused before pymoca's parser recurses into them (it took
    minutes), naming the file and line; the limit itself still loads."""
    deep = tmp_path / "Deep.mo"
    deep.write_text("model Deep\n  Real x;\nequation\n  der(x) = " + "(" * 50_000 + "1" + ")" * 50_000
                    + ";\nend Deep;\n")
    with pytest.raises(ModelicaError, match=r"Deep\.mo:4: brackets nested more than 100 deep"):
        load(deep, "Deep")
    fine = tmp_path / "Fine.mo"
    fine.write_text('model Fine "a (( in a string"\n  // ((( in a comment\n  /* (( */\n  Real x(start = 1);\n'
                    "equation\n  der(x) = -" + "(" * (MAX_NESTING - 2) + "x" + ")" * (MAX_NESTING - 2) + ";\nend Fine;\n")
    assert load(fine, "Fine").states


@pytest.mark.parametrize("fmi_type, text", [("Integer", "2147483648"), ("Int32", "-2147483649"),
                                            ("UInt8", "256"), ("UInt64", "-1"), ("Int8", "128")])
def test_integers_that_would_wrap_are_refused(fmi_type, text):
    with pytest.raises(ValueError, match="out of the range"):
        from_text(fmi_type, text)
    with pytest.raises(ValueError, match="out of the range"):
        to_fmi(fmi_type, [int(text)])
    assert to_fmi("Int32", [2 ** 31 - 1]) == [2 ** 31 - 1]


def _copy(tmp_path, name, edit) -> Path:
    target = tmp_path / name
    with zipfile.ZipFile(DAHLQUIST) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            for entry, data in edit(info.filename, src.read(info.filename)):
                dst.writestr(entry, data)
    return target


def test_unsafe_or_damaged_archives_are_named(tmp_path):
    assert archive_problem(DAHLQUIST) is None
    for entry in ("../evil.txt", "/etc/evil", "a\\..\\evil", "C:/evil"):
        slip = _copy(tmp_path, "slip.fmu", lambda n, d: [(n, d)] + ([(entry, b"x")] if n.endswith(".xml") else []))
        assert "would be unpacked outside" in archive_problem(slip)
    damaged = probe_cli._bad_crc(tmp_path / "crc.fmu")
    assert "fails its CRC check" in archive_problem(damaged)
    with pytest.raises(PlantError, match="fails its CRC check"):
        Plant(damaged, PortMap(outputs={"x": ["x"]}))
    not_elf = _copy(tmp_path, "not_elf.fmu", lambda n, d: [(n, b"#!/bin/sh\n" if n.endswith(".so") else d)])
    plant = Plant(not_elf, PortMap(outputs={"x": ["x"]}))
    with pytest.raises(PlantError, match="cannot load the binary of not_elf.fmu"):
        plant.open()
    other = _copy(tmp_path, "other.fmu", lambda n, d: [(n.replace("Dahlquist.so", "Other.so"), d)])
    with pytest.raises(PlantError, match=r"has no binaries/linux64/Dahlquist\.so .*folder holds: Other\.so"):
        Plant(other, PortMap(outputs={"x": ["x"]}))


def test_hostile_cli_arguments_give_their_documented_exit_and_message(tmp_path, capsys, monkeypatch):
    """The probe's table (tests/probe_cli.py) through ``cosim.cli.main`` in this process: no
    exception escapes main (a traceback), each case exits with its code and says what is
    wrong. The slow variant runs each case in a process of its own, with a time limit."""
    from cosim.cli import main

    held, port = probe_cli._busy_port()
    monkeypatch.chdir(tmp_path)
    failures = []
    try:
        for case in probe_cli.cases(probe_cli.fixtures(tmp_path), port):
            if case.argv[0] == "console" and case.name != "console port out of range":
                continue  # (the console binds sockets and installs signal handlers: the slow test runs them)
            try:
                code = main(list(case.argv))
            except SystemExit as exit_:  # argparse's refusal
                code = exit_.code
            except BaseException as exc:  # noqa: BLE001 - what the user would see as a traceback
                failures.append((case.name, f"Traceback: {type(exc).__name__}: {exc}"))
                continue
            verdict = probe_cli.judge(case, code, capsys.readouterr().err)
            if verdict["outcome"] != "ok":
                failures.append((case.name, verdict))
    finally:
        held.close()
    assert not failures, failures


@pytest.mark.slow
def test_the_cli_probe_in_processes_of_their_own(tmp_path):
    """Every case as a user runs it (tracebacks, hangs and exit codes as the shell sees them)."""
    import subprocess

    done = subprocess.run([sys.executable, str(Path(probe_cli.__file__))], capture_output=True, text=True,
                          timeout=1200)
    assert done.returncode == 0, done.stdout[-4000:]


def test_fmi2_log_messages_have_their_arguments_filled_in():
    """The FMU logs "... value reference %u." with the reference as a printf argument: the
    plant's error shows the number, not the format."""
    plant = Plant(DAHLQUIST, PortMap(outputs={"x": ["x"]}, start={"der(x)": 1.0}))
    try:
        with pytest.raises(PlantError, match=r"Set Float64 is not allowed for value reference 2\.$"):
            plant.open()
    finally:
        plant.close()


def test_unpacked_fmus_of_a_dead_process_are_removed(tmp_path):
    """A process killed while its plant was open leaves TMPDIR/rehab-cosim-fmu-PID-*; the
    next plant to open removes it (and its own folder when it closes)."""
    import subprocess
    import tempfile

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    orphan = Path(tempfile.gettempdir()) / f"rehab-cosim-fmu-{dead.pid}-test"
    (orphan / "binaries").mkdir(parents=True)
    ours = Path(tempfile.gettempdir()) / f"rehab-cosim-fmu-{os.getpid()}-test"
    ours.mkdir(exist_ok=True)
    plant = Plant(DAHLQUIST, PortMap(outputs={"x": ["x"]}))
    plant.open()
    folder = Path(plant._unzip_dir)
    assert not orphan.exists() and ours.exists() and folder.name.startswith(f"rehab-cosim-fmu-{os.getpid()}-")
    plant.close()
    assert not folder.exists()
    ours.rmdir()


@pytest.fixture
def tiny_disk(tmp_path):
    """A 64 KiB tmpfs (root only: skipped where it cannot be mounted)."""
    import subprocess

    mount = tmp_path / "disk"
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                                           capture_output=True).returncode != 0:
        pytest.skip("needs to mount a tmpfs (root)")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def test_a_full_disk_is_named_and_leaves_no_partial_file(tiny_disk, capsys):
    """simulate's CSV (about 110 KiB) on a 64 KiB disk: exit 1, "no space left", and neither
    the CSV nor a temporary file is left there."""
    from cosim.cli import main

    out = tiny_disk / "out.csv"
    assert main(["simulate", str(DAHLQUIST), "--stop-time", "20", "--step", "0.005", "--output", str(out)]) == 1
    err = capsys.readouterr().err
    assert "no space left on the device" in err and "Traceback" not in err, err
    assert list(tiny_disk.iterdir()) == []


INTERRUPT_WHILE_IMPORTING = """
import os, signal, sys

class InterruptAt:
    def find_spec(self, name, path=None, target=None):
        if name == "cosim.cli":
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the command line is being imported
        return None

sys.meta_path.insert(0, InterruptAt())
from cosim.__main__ import run
sys.exit(run())
"""


def test_ctrl_c_while_the_command_starts_up_is_not_a_traceback():
    import subprocess

    done = subprocess.run([sys.executable, "-c", INTERRUPT_WHILE_IMPORTING, "--help"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 130 and "Traceback" not in done.stderr, done.stderr
    assert "interrupted before anything had finished" in done.stderr


def test_output_into_a_closed_pipe_is_not_an_error():
    """`rehab-cosim inspect X --json | head -c 10`: the reader has gone when the command
    writes; no "Broken pipe" message, no traceback (exit 141, as a program killed by SIGPIPE)."""
    import subprocess

    process = subprocess.Popen([sys.executable, "-m", "cosim", "inspect", "Exoskeleton5DOF", "--json"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()  # (before it writes: start-up takes seconds)
    err = process.stderr.read().decode()
    assert process.wait(120) == 141 and err == "", err
