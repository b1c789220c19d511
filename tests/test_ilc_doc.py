"""docs/ilc.md's examples run as written: a norm-optimal law designed from an FMU's
linearisation lowers the co-simulated error at every trial; the TOML report gives the
numbers the page quotes."""

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parent.parent / "docs" / "ilc.md"


def test_the_example_runs_and_learns(capsys):
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    namespace = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    norms = [float(line.split()[4]) for line in capsys.readouterr().out.splitlines()]
    assert len(norms) == 5 and all(b < a for a, b in zip(norms, norms[1:]))
    assert norms[-1] < 0.05 * norms[0]


def test_the_toml_report_example_runs_as_written(tmp_path, python_plant):
    """docs/ilc.md's TOML on pythonfmu's plant: the numbers the page quotes."""
    import shutil

    import numpy as np

    from studies.ilc_report import run_report

    toml = re.search(r"```toml\n(.*?)```", DOC.read_text(), re.S).group(1)
    shutil.copy(python_plant, tmp_path / "DecoupledArm.fmu")
    (tmp_path / "report.toml").write_text(toml)
    summary = run_report(tmp_path / "report.toml", tmp_path / "out")
    predicted, cosimulated = (np.array(summary[k]) for k in ("predicted_error_norm", "cosimulated_error_norm"))
    np.testing.assert_allclose(predicted, cosimulated, rtol=1e-7)
    assert summary["design"]["monotonic"] and summary["q_filter_hz"] == pytest.approx(1.99, abs=0.01)
    assert cosimulated[0] == pytest.approx(1.83, abs=0.01) and cosimulated[-1] == pytest.approx(0.435, abs=0.001)
