"""docs/studies.md's example study runs as written, through the CLI's plug-in path."""

import argparse
import re
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import _add_command

DOC = Path(__file__).resolve().parent.parent / "docs" / "studies.md"


def test_the_example_study_runs(capsys):
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    namespace = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    parser = argparse.ArgumentParser()
    _add_command(parser.add_subparsers(dest="command"), namespace["COMMAND"], {"pd-sweep"})
    args = parser.parse_args(["pd-sweep", "--duration", "1"])
    assert args.run(args) == 0
    lines = capsys.readouterr().out.splitlines()
    errors = [float(line.split()[-2]) for line in lines]
    assert len(errors) == 3 and errors[0] > errors[1] > errors[2]  # stiffer tracks better


@pytest.mark.slow
def test_the_ilc_example_learns_a_foreign_fmu_without_a_port_map(tmp_path, monkeypatch, capsys):
    """docs/studies.md's second example, as written, on a pythonfmu FMU built here with no
    TOML beside it: ten trials, the error falling at every one, by 100x over the ten."""
    import subprocess
    import sys

    script = Path(__file__).parent / "plants" / "ActuatedJoint.py"
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(tmp_path)],
                   check=True, capture_output=True)
    assert not list(tmp_path.glob("*.toml"))
    section = DOC.read_text().split("## An ILC study of an FMU of your own")[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    errors = np.array(namespace["errors"])
    assert len(errors) == 10 and np.all(np.diff(errors) < 0) and errors[-1] < 0.01 * errors[0]
    assert capsys.readouterr().out.count("RMS error") == 10
