import subprocess
import sys
from pathlib import Path

import pytest

from cosim.causalize import causalize
from cosim.export import DEFAULT_MODELS, build
from cosim.modelica import library_path, load


@pytest.fixture(scope="session")
def exo_dae():
    return load(library_path(), "Exoskeleton5DOF")


@pytest.fixture(scope="session")
def exo(exo_dae):
    return causalize(exo_dae)


@pytest.fixture(scope="session")
def fmus():
    """The default FMUs, FMI 2.0 and 3.0: {(model, version): BuildResult}. From the per-user
    cache as `rehab-cosim build` leaves them there (rebuilt when the sources, the exporter or
    the tools change: the cache is keyed by their hash), so the test processes do not each
    build them again; the build itself is tested in test_fmu_export.py. Tests only read them."""
    return {(m, v): build(m, v) for m in DEFAULT_MODELS for v in (2, 3)}


@pytest.fixture(scope="session")
def python_plant(tmp_path_factory):
    """A plant FMU written in Python and exported by pythonfmu, with its own port map."""
    out = tmp_path_factory.mktemp("pythonfmu")
    script = Path(__file__).parent / "plants" / "DecoupledArm.py"
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(out)],
                   check=True, capture_output=True)
    path = out / "DecoupledArm.fmu"
    path.with_suffix(".toml").write_text(
        'feedthrough = false\n[inputs]\nu = ["torque_1", "torque_2", "torque_3", "torque_4", "torque_5"]\n'
        '[outputs]\nq = ["angle_1", "angle_2", "angle_3", "angle_4", "angle_5"]\n'
        'qd = ["rate_1", "rate_2", "rate_3", "rate_4", "rate_5"]\n')
    return path
