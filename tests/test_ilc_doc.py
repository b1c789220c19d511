"""docs/ilc.md's example runs as written: a norm-optimal law designed from an FMU's
linearisation lowers the co-simulated error at every trial."""

import re
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "ilc.md"


def test_the_example_runs_and_learns(capsys):
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    namespace = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    norms = [float(line.split()[4]) for line in capsys.readouterr().out.splitlines()]
    assert len(norms) == 5 and all(b < a for a, b in zip(norms, norms[1:]))
    assert norms[-1] < 0.05 * norms[0]
