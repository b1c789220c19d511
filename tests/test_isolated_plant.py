"""An untrusted FMU in a process of its own (``IsolatedPlant``, ``simulate --isolate``):
the Reference-FMUs' Dahlquist rebuilt from its own sources with a fault planted at t > 0.5 s
(a segfault, ``_exit(0)``, an endless loop in ``fmi2DoStep`` from t = 0.5 s on). In process each takes the
run down (or hangs it); isolated, the run reports the crash, the trial fails with the plant's
error naming the time, and the trials before it are kept."""

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import Constant
from cosim.master import CosimulationError, Master, Wiring
from cosim.isolated_plant import IsolatedPlant
from cosim.plant import Plant, PlantError, PortMap

ROOT = Path(__file__).resolve().parent.parent
DAHLQUIST = ROOT / "tests" / "data" / "reference-fmus" / "fmi2" / "Dahlquist.fmu"
FAULTS = {"segfault": "*(volatile int *)0 = 0", "exit": "_exit(0)", "hang": "for (;;) {}"}
PORTS = PortMap(inputs={}, outputs={"x": ["x"]})


def faulty_fmu(directory: Path, fault: str | None) -> Path:
    """Dahlquist with ``fault`` planted in its solver step from t = 0.5 s on, compiled by gcc
    from the archive's own sources (None: the FMU as it is)."""
    target = directory / f"Dahlquist_{fault}.fmu"
    if fault is None:
        return Path(shutil.copy(DAHLQUIST, target))
    build = directory / f"build_{fault}"
    with zipfile.ZipFile(DAHLQUIST) as archive:
        archive.extractall(build)
    sources = build / "sources"
    solver = (sources / "cosimulation.c").read_text()
    planted = "Status doFixedStep(ModelInstance *comp, bool* stateEvent, bool* timeEvent) {\n"
    assert planted in solver
    (sources / "cosimulation.c").write_text(
        solver.replace(planted, planted + "    if (comp->time > 0.45) { FAULT; }\n", 1))
    library = build / "binaries" / "linux64" / "Dahlquist.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-include", "unistd.h", f"-DFAULT={FAULTS[fault]}",
                    f"-I{sources}", f"-I{ROOT / 'cosim' / 'fmi_c' / 'include'}", str(sources / "all.c"),
                    "-o", str(library), "-lm"], check=True)
    with zipfile.ZipFile(DAHLQUIST) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            data = library.read_bytes() if info.filename.endswith(".so") else src.read(info.filename)
            dst.writestr(info.filename, data)
    return target


def wiring(fmu: Path, isolate: bool) -> Wiring:
    w = Wiring()
    w.add("fmu", (IsolatedPlant if isolate else Plant)(fmu, PORTS))
    return w


def test_an_isolated_plant_computes_what_the_plant_does_in_process(tmp_path):
    """The same trial in and out of process: x(t) = exp(-t) as the FMU integrates it,
    equal to the bit (the same binary, the same calls)."""
    fmu = faulty_fmu(tmp_path, None)
    results = []
    for isolate in (False, True):
        master = Master(wiring(fmu, isolate=isolate), 0.1, record=["fmu.x"], progress=False)
        try:
            results.append([master.run_trial(2.0)["fmu.x"] for _ in range(2)])  # (a reset between)
        finally:
            master.close()
    (a1, a2), (b1, b2) = results
    assert np.array_equal(a1, b1) and np.array_equal(a2, b2) and np.array_equal(b1, b2)
    t = np.arange(21) * 0.1
    # Dahlquist's own fixed-step explicit Euler (FIXED_SOLVER_STEP 0.1): x_k = 0.9^k
    assert np.allclose(b1.ravel(), 0.9 ** np.round(t / 0.1), rtol=1e-12)
    assert abs(b1.ravel()[-1] - math.exp(-2.0)) < 0.03  # and near exp(-t), as Euler with h = 0.1 is


@pytest.mark.parametrize("fault, how", [("segfault", "killed by SIGSEGV"), ("exit", "exit code 0")])
def test_a_crashing_fmu_fails_its_trial_and_keeps_the_finished_ones(tmp_path, fault, how):
    fmu = faulty_fmu(tmp_path, fault)
    master = Master(wiring(fmu, True), 0.1, record=["fmu.x"], progress=False)
    try:
        first = master.run_trial(0.5)  # (the fault is planted after t = 0.5)
        with pytest.raises(CosimulationError, match=f"died in do step at t = 0.5.*{how}"):
            master.run_trial(1.0)
    finally:
        master.close()
    assert len(first["fmu.x"]) == 6


def test_a_hanging_fmu_is_stopped_by_the_watchdog(tmp_path):
    plant = IsolatedPlant(faulty_fmu(tmp_path, "hang"), PORTS, step_timeout=2.0)
    plant.open()
    plant.reset(1.0)
    plant.do_step(0.0, 0.5)
    with pytest.raises(PlantError, match=r"do step at t = 0.5 did not return within 2 s"):
        plant.do_step(0.5, 0.1)
    assert plant._process is None  # (stopped)


@pytest.mark.parametrize("fault, said", [("segfault", "died in do step at t = 0.5 (killed by SIGSEGV)"),
                                         ("exit", "died in do step at t = 0.5 (exit code 0)"),
                                         ("hang", "do step at t = 0.5 did not return within 2 s")])
def test_simulate_isolate_reports_the_crash(tmp_path, fault, said):
    """In process, ``_exit(0)`` ends simulate with exit 0 and nothing written, a segfault with
    signal 11 (the faulthandler says where), a hang never ends; with --isolate the command
    says what happened (exit 1)."""
    fmu = faulty_fmu(tmp_path, fault)
    out = tmp_path / "out.csv"
    if fault != "hang":
        plain = subprocess.run([sys.executable, "-m", "cosim", "simulate", str(fmu), "--stop-time", "1",
                                "--output", str(out)], capture_output=True, text=True, timeout=120)
        assert not out.exists() and plain.returncode == {"segfault": -11, "exit": 0}[fault]
        if fault == "segfault":
            assert "Fatal Python error: Segmentation fault" in plain.stderr
    isolated = subprocess.run([sys.executable, "-m", "cosim", "simulate", str(fmu), "--stop-time", "1",
                               "--isolate", "--step-timeout", "2", "--output", str(out)],
                              capture_output=True, text=True, timeout=120)
    assert isolated.returncode == 1 and "Traceback" not in isolated.stderr, isolated.stderr
    assert said in isolated.stderr and not out.exists()


def test_an_isolated_plant_with_a_bad_variable_fails_before_it_forks(tmp_path):
    with pytest.raises(PlantError, match="no variable 'y'"):
        IsolatedPlant(DAHLQUIST, PortMap(outputs={"y": ["y"]}))


def test_a_constant_input_reaches_the_isolated_fmu(tmp_path):
    """Inputs cross too: the Reference-FMUs' Feedthrough copies its Float64 input to its output."""
    fmu = ROOT / "tests" / "data" / "reference-fmus" / "fmi2" / "Feedthrough.fmu"
    w = Wiring()
    w.add("fmu", IsolatedPlant(fmu, PortMap(inputs={"u": ["Float64_continuous_input"]},
                                            outputs={"y": ["Float64_continuous_output"]})))
    w.add("c", Constant([2.5], 0.01))
    w.connect("c.y", "fmu.u")
    master = Master(w, 0.01, record=["fmu.y"], progress=False)
    try:
        y = master.run_trial(0.1)["fmu.y"]
    finally:
        master.close()
    assert np.all(y[1:] == 2.5)
