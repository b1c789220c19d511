"""The package as a user installs it: a wheel that carries what the commands read, and an
installed package that nothing writes into."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--outdir", str(out), str(ROOT)],
                   check=True, capture_output=True)
    return next(out.glob("rehab_cosim-*.whl"))


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """The wheel installed into a folder of its own (dependencies from this environment)."""
    target = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                    str(target), str(wheel)], check=True, capture_output=True)
    return target


def test_wheel_carries_the_modelica_library_c_sources_and_study_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {f"cosim/models/RehabLib/{p.name}" for p in (ROOT / "cosim/models/RehabLib").iterdir()}
    expected |= {f"cosim/fmi_c/{p.relative_to(ROOT / 'cosim/fmi_c').as_posix()}"
                 for p in (ROOT / "cosim/fmi_c").rglob("*") if p.is_file()}
    expected |= {"studies/data/wam_patients.json", "cosim/__main__.py", "cosim/native/fmi_batch.c",
                 "cosim/native/trial_loop.c"}
    assert expected <= names, sorted(expected - names)
    assert not any(n.startswith(("tests/", "models/", "docs/")) for n in names)


def _tree(folder: Path) -> dict[str, int]:
    # *.pyc: the interpreter's own bytecode cache (pip pre-compiles it at install); numba's
    # compiled kernels would sit beside them, in __pycache__, and are counted
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*")
            if p.suffix != ".pyc" and p.name != "__pycache__"}


def test_installed_package_is_never_written_into(installed, tmp_path):
    env = {**{k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"},  # (set if controllers ran here)
           "PYTHONPATH": str(installed), "XDG_CACHE_HOME": str(tmp_path / "cache"), "MPLBACKEND": "Agg"}
    work = tmp_path / "work"
    work.mkdir()

    def run(*args):
        result = subprocess.run([sys.executable, "-m", "cosim", *args], cwd=work, env=env,
                                capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        return result.stdout

    located = subprocess.run([sys.executable, "-c", "import cosim, studies; print(cosim.__file__)"],
                             cwd=work, env=env, capture_output=True, text=True, check=True)
    assert Path(located.stdout.strip()).is_relative_to(installed)  # the wheel, not the checkout
    before = _tree(installed)
    built = run("build", "ExoPatient")
    fmu = next(line.split()[0] for line in built.splitlines() if ".fmu" in line)
    (work / "u.csv").write_text("time,u[1],u[2],u[3],u[4],u[5]\n0,0,0,0,0,0\n1,1,1,1,1,1\n")
    run("simulate", fmu, "--stop-time", "0.01", "--input", "u.csv")  # (cosim alone: a table kernel)
    run("study", "exo-nilc", "--iterations", "1", "--duration", "1")
    run("report", "convergence")
    assert _tree(installed) == before
    assert str(tmp_path / "cache" / "rehab-cosim" / "fmu") in built  # the per-user cache
    assert any((tmp_path / "cache" / "rehab-cosim" / "numba").rglob("*.nbi"))  # numba's, too
    assert any((tmp_path / "cache" / "rehab-cosim" / "compiled").glob("fmi_batch_*.so"))  # and the FMI loop
    assert any((tmp_path / "cache" / "rehab-cosim" / "compiled").glob("trial_loop_*.so"))
    assert (work / "out" / "exo-nilc" / "summary.json").exists()
    assert (work / "out" / "convergence" / "report.html").exists()


def test_version_and_python_m_cosim():
    from cosim import __version__

    result = subprocess.run([sys.executable, "-m", "cosim", "--version"], capture_output=True,
                            text=True, check=True)
    assert result.stdout.strip() == f"rehab-cosim {__version__}"
