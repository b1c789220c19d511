"""docs/studies.md's example study runs as written, through the CLI's plug-in path."""

import argparse
import re
from pathlib import Path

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
