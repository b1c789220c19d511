"""Hostile and careless arguments at every ``rehab-cosim`` command, each with the exit code and
the message it must give: a table of cases, run as a user runs them, counted.

    python tests/probe_cli.py            # every case in a process of its own (about 2 minutes)
    python tests/probe_cli.py --list     # the table

A case passes when the command exits with its code within its time, prints no traceback and
its stderr contains the expected message. ``tests/test_cli_probe.py`` runs the table in one
process through ``cosim.cli.main`` (a traceback there is an exception escaping main) and, marked
slow, as this script does.
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FEEDTHROUGH = ROOT / "tests" / "data" / "reference-fmus" / "fmi2" / "Feedthrough.fmu"
DAHLQUIST = ROOT / "tests" / "data" / "reference-fmus" / "fmi2" / "Dahlquist.fmu"
BOUNCING_BALL = ROOT / "tests" / "data" / "reference-fmus" / "fmi2" / "BouncingBall.fmu"
USAGE, FAILED = 2, 1


@dataclass(frozen=True)
class Case:
    name: str
    argv: tuple[str, ...]
    code: int
    message: str  # a regular expression stderr must match
    timeout: float = 120.0


def _archive(path: Path, source: Path, edit) -> str:
    """A copy of ``source`` whose entries pass through ``edit(name, data) -> [(name, data)]``."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(path, "w") as dst:
        for info in src.infolist():
            for name, data in edit(info.filename, src.read(info.filename)):
                dst.writestr(name, data)
    return str(path)


def _bad_crc(path: Path) -> str:
    """Dahlquist with one byte of its binary changed after compression (CRC mismatch)."""
    _archive(path, DAHLQUIST, lambda n, d: [(n, d)])
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("binaries/linux64/Dahlquist.so")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    raw[start + info.compress_size // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    return str(path)


def fixtures(work: Path) -> dict[str, str]:
    """The files the cases name, made in ``work``."""
    work.mkdir(parents=True, exist_ok=True)
    a_file = work / "a_file.txt"
    a_file.write_text("not a directory\n")
    a_dir = work / "a_dir"
    a_dir.mkdir(exist_ok=True)
    big_int = work / "big_int.csv"
    big_int.write_text("time,Int32_input\n0,3000000000\n1,3000000000\n")
    no_patients = work / "no_patients.json"
    no_patients.write_text(json.dumps({"schema": "x"}))
    not_json = work / "not_json.json"
    not_json.write_text("{")
    deep = work / "Deep.mo"
    deep.write_text("model Deep\n  Real x;\nequation\n  der(x) = " + "(" * 5000 + "1" + ")" * 5000 + ";\nend Deep;\n")
    return {
        "FILE": str(a_file), "DIR": str(a_dir), "UNDER_FILE": str(a_file / "x"),
        "BIG_INT_CSV": str(big_int), "NO_PATIENTS": str(no_patients), "NOT_JSON": str(not_json),
        "DEEP_MO": str(deep), "FEEDTHROUGH": str(FEEDTHROUGH), "DAHLQUIST": str(DAHLQUIST),
        "BOUNCING_BALL": str(BOUNCING_BALL),
        "ZIP_SLIP": _archive(work / "slip.fmu", DAHLQUIST,
                             lambda n, d: [(n, d)] + ([("../../evil.txt", b"x")] if n == "modelDescription.xml" else [])),
        "NOT_ELF": _archive(work / "not_elf.fmu", DAHLQUIST,
                            lambda n, d: [(n, b"#!/bin/sh\necho not a library\n" if n.endswith(".so") else d)]),
        "BAD_CRC": _bad_crc(work / "bad_crc.fmu"),
        "OTHER_BINARY": _archive(work / "other_binary.fmu", DAHLQUIST,
                                 lambda n, d: [(n.replace("Dahlquist.so", "Other.so"), d)]),
        "OUT": str(work / "out"),
    }


def _busy_port() -> tuple[socket.socket, int]:
    held = socket.socket()
    held.bind(("127.0.0.1", 0))
    held.listen()
    return held, held.getsockname()[1]


def cases(f: dict[str, str], busy_port: int) -> list[Case]:
    """The table: (name, arguments, exit code, message)."""
    sim = ("simulate", f["DAHLQUIST"])
    out = f["OUT"]
    return [
        # simulate: numbers out of range, paths that cannot be written, bad archives
        Case("simulate tiny step", (*sim, "--step", "1e-300", "--output", f"{out}/a.csv"), USAGE, r"steps"),
        Case("simulate huge stop", (*sim, "--stop-time", "1e308", "--output", f"{out}/a.csv"), USAGE, r"steps"),
        Case("simulate nan step", (*sim, "--step", "nan"), USAGE, r"step"),
        Case("simulate output is a directory", (*sim, "--output", f["DIR"]), USAGE, r"is a directory"),
        Case("simulate output under a file", (*sim, "--output", f["UNDER_FILE"]), USAGE, r"not a directory"),
        Case("simulate Int32 out of range", ("simulate", f["FEEDTHROUGH"], "--input", f["BIG_INT_CSV"],
                                              "--output", f"{out}/b.csv"), USAGE, r"Int32_input.*3000000000"),
        Case("simulate zip slip", ("simulate", f["ZIP_SLIP"], "--output", f"{out}/c.csv"), USAGE, r"evil\.txt"),
        Case("simulate not an ELF", ("simulate", f["NOT_ELF"], "--output", f"{out}/c.csv"), FAILED,
             r"cannot load|not a shared library|invalid ELF"),
        Case("simulate bad CRC", ("simulate", f["BAD_CRC"], "--output", f"{out}/c.csv"), USAGE, r"damaged|CRC"),
        Case("simulate other binary", ("simulate", f["OTHER_BINARY"], "--output", f"{out}/c.csv"), FAILED,
             r"binaries/linux64/Dahlquist\.so.*holds: Other\.so"),
        Case("simulate unknown --set", (*sim, "--set", "nope=1", "--output", f"{out}/d.csv"), USAGE, r"no variable 'nope'"),
        Case("inspect bad CRC", ("inspect", f["BAD_CRC"]), USAGE, r"damaged|CRC"),
        Case("inspect a directory", ("inspect", f["DIR"]), USAGE, r"no class|not a model|\.fmu|Modelica"),
        # build: class names and output paths
        Case("build quoted class name", ("build", "'a*/b'"), USAGE, r"class name"),
        Case("build 100k-character name", ("build", "A" * 100_000), USAGE, r"class name.*long"),
        Case("build out is a file", ("build", "LinearJoint", "--source", str(ROOT / "tests/models/LinearJoint.mo"),
                                     "--out", f["FILE"]), USAGE, r"not a directory"),
        Case("build deep expression", ("build", "Deep", "--source", f["DEEP_MO"], "--out", out), FAILED,
             r"nested|deep", timeout=60),
        # study A
        Case("exo-nilc huge duration", ("study", "exo-nilc", "--duration", "1e300", "--out", out), USAGE, r"steps"),
        Case("exo-nilc out is a file", ("study", "exo-nilc", "--iterations", "1", "--duration", "0.01",
                                        "--out", f["FILE"]), USAGE, r"not a directory"),
        Case("exo-nilc q-filter above Nyquist", ("study", "exo-nilc", "--q-filter", "1e9", "--out", out), USAGE,
             r"q-filter|Q-filter|Nyquist"),
        Case("exo-nilc negative drive inertia", ("study", "exo-nilc", "--drive-inertia", "-1", "--out", out), USAGE,
             r"drive-inertia"),
        Case("exo-nilc ssp into a directory", ("study", "exo-nilc", "--export-ssp", f["DIR"]), USAGE, r"is a directory"),
        # check-gains
        Case("check-gains negative alpha", ("check-gains", "--alpha", "-1"), USAGE, r"alpha"),
        Case("check-gains zero delta", ("check-gains", "--delta", "0"), USAGE, r"delta"),
        Case("check-gains nan gain", ("check-gains", "--kp", "nan,1,1,1,1"), USAGE, r"finite|nan"),
        Case("check-gains out is a directory", ("check-gains", "--out", f["DIR"]), USAGE, r"is a directory"),
        # study B
        Case("wam-section negative resistance", ("study", "wam-section", "--resistance", "-5", "--out", out), USAGE,
             r"resistance"),
        Case("wam-programme out under a file", ("study", "wam-programme", "--weeks", "1", "--patients", "R1",
                                                "--out", f["UNDER_FILE"]), USAGE, r"not a directory"),
        Case("wam-programme bad scheduler", ("study", "wam-programme", "--weeks", "1", "--patients", "R1",
                                             "--scheduler", "garbage://x", "--out", f"{out}/p"), FAILED,
             r"no Dask scheduler"),
        Case("wam-programme calibration without patients", ("study", "wam-programme", "--weeks", "1",
                                                            "--calibration", f["NO_PATIENTS"], "--out", f"{out}/q"),
             FAILED, r"not a calibration file"),
        Case("wam-programme calibration not JSON", ("study", "wam-programme", "--weeks", "1",
                                                    "--calibration", f["NOT_JSON"], "--out", f"{out}/q"),
             FAILED, r"not a readable"),
        # console
        Case("console port in use", ("console", "--port", str(busy_port), "--out", f"{out}/console"), USAGE,
             r"in use"),
        Case("console unresolvable host", ("console", "--host", "no-such-host.invalid", "--port", "0",
                                           "--out", f"{out}/console"), USAGE, r"no-such-host\.invalid"),
        Case("console port out of range", ("console", "--port", "70000"), USAGE, r"port"),
    ]


def run_case(case: Case, cwd: Path) -> dict:
    """``rehab-cosim ARGS`` in a process of its own: what happened, judged."""
    try:
        done = subprocess.run([sys.executable, "-m", "cosim", *case.argv], capture_output=True, text=True,
                              timeout=case.timeout, cwd=cwd, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return {"case": case.name, "outcome": "hang"}
    return judge(case, done.returncode, done.stderr)


def judge(case: Case, code: int, err: str) -> dict:
    if "Traceback" in err:
        outcome = "traceback"
    elif code != case.code:
        outcome = f"exit {code}, not {case.code}"
    elif not re.search(case.message, err, re.S):
        outcome = "message"
    else:
        outcome = "ok"
    return {"case": case.name, "outcome": outcome, "code": code, "stderr": err.strip()[-400:]}


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        held, port = _busy_port()
        table = cases(fixtures(Path(tmp)), port)
        if "--list" in sys.argv:
            for case in table:
                print(f"{case.name:45s} exit {case.code}  /{case.message}/")
            return 0
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
            results = list(pool.map(lambda c: run_case(c, Path(tmp)), table))
        held.close()
    for r in results:
        print(f"{r['outcome']:12s} {r['case']}" + ("" if r["outcome"] == "ok" else f"\n    {r.get('stderr', '')}"))
    counts = {o: sum(r["outcome"] == o for r in results) for o in sorted({r["outcome"] for r in results})}
    print(f"\n{len(results)} cases: " + ", ".join(f"{n} {o}" for o, n in counts.items()))
    return 0 if counts.get("ok") == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
