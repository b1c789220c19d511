"""SSP import and export (cosim.ssp), blocks as FMUs (cosim.block_fmu), the Jacobi master.

Verified against: the original wiring (round trip), libcosim and FMPy running the exported
SSP in a process where rehab-cosim cannot be imported (tests/other_masters.py), and the exact
values of a hand-written SSP of two Reference-FMUs (tests/data/ssp)."""

import json
import subprocess
import sys
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest

from controllers import PIDILC
from cosim import ssp
from cosim.block_fmu import BlockExportError, export_block, restore_block, variable_names
from cosim.blocks import Block, Constant, Signal
from cosim.master import Master, Wiring
from cosim.ssp import SSPError

HERE = Path(__file__).parent
REFERENCE = HERE / "data" / "reference-fmus" / "fmi2"
HAND_SSD = HERE / "data" / "ssp" / "DahlquistFeedthrough.ssd"
Q = [f"q[{j}]" for j in range(1, 6)]


def _study_a(duration):
    from cosim.fmu_tools import joint_limits, start_values
    from studies import exo_nilc as ex

    config = ex.StudyConfig(duration=duration)
    arm, patient, paths = ex._plants(config)
    q_min, q_max = joint_limits(start_values(paths["Exoskeleton5DOF"]), 5)
    return ex._wiring(config, ex.learning_law(config, "nilc"), arm, patient, q_min, q_max).wiring, config


def _other_master(master, path, step, stop, component, names):
    out = subprocess.run([sys.executable, str(HERE / "other_masters.py"), master, str(path),
                          repr(step), repr(stop), component, *names],
                         capture_output=True, text=True, cwd=path.parent, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return np.array(json.loads(out.stdout.splitlines()[-1]))


def _hand_ssp(tmp_path, ssd_text=None, fmus=("Dahlquist", "Feedthrough"), files=None) -> Path:
    """The hand-written SSP, edited: ``ssd_text``, which FMUs, other ``files`` (name: text)."""
    path = tmp_path / "hand.ssp"
    files = {"resources/decay.ssv": HAND_SSD.with_name("decay.ssv").read_text(), **(files or {})}
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ssd_text if ssd_text is not None else HAND_SSD.read_text())
        for name, text in files.items():
            z.writestr(name, text)
        for name in fmus:
            z.write(REFERENCE / f"{name}.fmu", f"resources/{name}.fmu")
    return path


# --------------------------------------------------------------------- study A
def test_study_a_round_trip_carries_what_the_ilc_learnt(tmp_path):
    """Saved after one learning trial and loaded back, the wiring runs trial 2 exactly as
    the original does (the ILC block's feed-forward travels in its FMU)."""
    wiring, config = _study_a(1.0)
    master = Master(wiring, config.step, record=["arm.q", "safety.u"], progress=False)
    first = master.run_trial(config.duration)
    wiring.components["ilc"].use_applied_input(first["safety.u"])
    path = ssp.save(wiring, tmp_path / "a.ssp", config.step, config.duration)
    second = master.run_trial(config.duration)["arm.q"]
    master.close()

    loaded = ssp.load(path)
    assert loaded.experiment.step == config.step and loaded.experiment.stop_time == config.duration
    assert loaded.components["ilc"].trials == 1 and set(loaded.components) == set(wiring.components)
    again = Master(loaded, config.step, record=["arm.q"], progress=False).run_trial(config.duration)["arm.q"]
    assert np.abs(again - second).max() <= 1e-12
    assert np.abs(second - first["arm.q"]).max() > 1e-4  # the learning did change trial 2


@pytest.mark.parametrize("duration", [2.0, pytest.param(20.0, marks=pytest.mark.slow)])
def test_exported_study_a_runs_in_libcosim_without_rehab_cosim(tmp_path, duration):
    """libcosim's fixed-step (Jacobi) master gives our Jacobi master's joint angles."""
    wiring, config = _study_a(duration)
    path = ssp.save(wiring, tmp_path / "a.ssp", config.step, duration, algorithm="jacobi")
    ours = Master(_study_a(duration)[0], config.step, record=["arm.q"], progress=False,
                  algorithm="jacobi").run_trial(duration)["arm.q"]
    theirs = _other_master("libcosim", path, config.step, duration, "arm", Q)
    assert theirs.shape == ours[1:].shape
    assert np.abs(theirs - ours[1:]).max() <= 1e-12  # (measured 1.3e-14 rad over 2 s, 5e-14 over 20 s)


def test_exported_study_a_runs_in_fmpy_without_rehab_cosim(tmp_path):
    """FMPy's master runs the exported closed loop to the end, finite, with every block
    loaded from its FMU. (Its trajectory differs from libcosim's and ours: it starts every
    connector at 0 instead of exchanging the initial outputs; docs/ssp.md.)"""
    wiring, config = _study_a(0.2)
    path = ssp.save(wiring, tmp_path / "a.ssp", config.step, 0.2)
    theirs = _other_master("fmpy", path, config.step, 0.2, "arm", Q)
    assert len(theirs) >= 200 and np.isfinite(theirs).all()
    assert np.abs(theirs).max() < 2.0  # the loop stays closed: angles of the order of q_d


def test_exported_block_fmus_pass_fmpy_validation_and_unpack_readable(tmp_path):
    """FMPy's validator finds no problem in any of study A's FMUs (before the export listed
    the InitialUnknowns it rejected every block FMU); unpacked, every file is 0644."""
    from fmpy.validation import validate_fmu

    wiring, config = _study_a(0.2)
    path = ssp.save(wiring, tmp_path / "a.ssp", config.step, 0.2)
    with zipfile.ZipFile(path) as z:
        assert {(i.external_attr >> 16) & 0o777 for i in z.infolist()} == {0o644}
        z.extractall(tmp_path / "a")
    for fmu in sorted((tmp_path / "a" / "resources").glob("*.fmu")):
        assert validate_fmu(str(fmu)) == [], fmu.name


@pytest.mark.slow
@pytest.mark.parametrize("master", ["fmpy", "libcosim"])
def test_other_masters_exit_cleanly_every_time(tmp_path, master):
    """20 processes running the exported loop all exit 0: pythonfmu's native library freed
    its interpreter state twice at exit ("corrupted double-linked list", about one exit in
    five before the block slave's work-around, docs/ssp.md)."""
    wiring, config = _study_a(0.05)
    path = ssp.save(wiring, tmp_path / "a.ssp", config.step, 0.05, algorithm="jacobi")
    for _ in range(20):
        assert len(_other_master(master, path, config.step, 0.05, "arm", Q)) == 50


def test_export_ssp_option_of_both_studies(tmp_path):
    from cosim.cli import main

    assert main(["study", "exo-nilc", "--export-ssp", str(tmp_path / "a.ssp")]) == 0
    exported = ssp.load(tmp_path / "a.ssp")
    assert set(exported.components) == {"arm", "patient", "ref", "ref_rate", "velocity", "ilc", "safety"}
    assert exported.experiment.algorithm == "jacobi"  # as libcosim and FMPy step it
    # in another process the blocks come back as rehab-cosim's own classes, not copies
    run = subprocess.run([sys.executable, "-m", "cosim", "simulate", str(tmp_path / "a.ssp"),
                          "--stop-time", "0.01", "--output", str(tmp_path / "a.csv")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert main(["study", "wam-section", "--export-ssp", str(tmp_path / "b.ssp")]) == 0
    system = ssp.load(tmp_path / "b.ssp")
    assert {"wam", "patient", "rls", "safety"} <= set(system.components)
    assert system.experiment.step == 2e-3


# --------------------------------------------------------------------- a hand-written SSP
def test_handwritten_ssp_runs_in_simulate_with_parameters_and_conversions(tmp_path):
    """Dahlquist (k = 0.5 from the parameter set; its CS is forward Euler at the 0.1 s
    step) into Feedthrough through a m -> mm unit conversion and a 2 x + 1 transformation."""
    from cosim.cli import main

    out = tmp_path / "out.csv"
    assert main(["simulate", str(_hand_ssp(tmp_path)), "--step", "0.1", "--output", str(out)]) == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    x = 0.95 ** np.arange(21)
    np.testing.assert_allclose(data["time"], 0.1 * np.arange(21), atol=1e-12)
    np.testing.assert_allclose(data["decayx"], x, rtol=1e-12)
    np.testing.assert_allclose(data["throughFloat64_continuous_output"], 1000 * x, rtol=1e-12)
    np.testing.assert_allclose(data["throughFloat64_discrete_output"], 2 * x + 1, rtol=1e-12)


def test_handwritten_ssp_agrees_with_libcosim_and_fmpy_where_they_implement_ssp(tmp_path):
    """libcosim applies the parameter binding and the linear transformation as we do (not
    the unit conversion); FMPy applies the parameter set it is given (not the SSD's bindings,
    transformations or conversions): compared on what each implements."""
    path = _hand_ssp(tmp_path)
    ours = Master(ssp.load(path), 0.1, record=["decay.x", "through.Float64_discrete_output"],
                  progress=False, algorithm="jacobi").run_trial(2.0)
    names = ["Float64_discrete_output", "Float64_continuous_output"]
    lib = _other_master("libcosim", path, 0.1, 2.0, "through", names)
    np.testing.assert_allclose(lib[:, 0], ours["through.Float64_discrete_output"][1:, 0], rtol=1e-12)
    lib_x = _other_master("libcosim", path, 0.1, 2.0, "decay", ["x"])[:, 0]
    np.testing.assert_allclose(lib_x, ours["decay.x"][1:, 0], rtol=1e-12)
    fmpy_x = _other_master("fmpy", path, 0.1, 2.0, "decay", ["x"])[:, 0]
    np.testing.assert_allclose(fmpy_x[:20], ours["decay.x"][1:, 0], rtol=1e-12)


def test_folder_form_and_nested_system(tmp_path):
    """An unpacked SSP folder loads; a subsystem is flattened with its connectors resolved."""
    text = HAND_SSD.read_text().replace(
        '<ssd:Component name="through"', '<ssd:System name="sub"><ssd:Connectors>'
        '<ssd:Connector name="a" kind="input"><ssc:Real unit="mm"/></ssd:Connector>'
        '<ssd:Connector name="b" kind="input"><ssc:Real/></ssd:Connector></ssd:Connectors>'
        '<ssd:Elements><ssd:Component name="through"').replace(
        '</ssd:Component>\n    </ssd:Elements>',
        '</ssd:Component></ssd:Elements><ssd:Connections>'
        '<ssd:Connection startConnector="a" endElement="through" endConnector="Float64_continuous_input"/>'
        '<ssd:Connection startConnector="b" endElement="through" endConnector="Float64_discrete_input"/>'
        '</ssd:Connections></ssd:System>\n    </ssd:Elements>').replace(
        'endElement="through" endConnector="Float64_continuous_input"/>\n',
        'endElement="sub" endConnector="a"/>\n').replace(
        'endElement="through" endConnector="Float64_discrete_input">',
        'endElement="sub" endConnector="b">')
    folder = tmp_path / "folder"
    with zipfile.ZipFile(_hand_ssp(tmp_path, text)) as z:
        z.extractall(folder)
    system = ssp.load(folder)
    assert set(system.components) == {"decay", "sub__through"}
    r = Master(system, 0.1, record=["sub__through.Float64_continuous_output"], progress=False).run_trial(1.0)
    np.testing.assert_allclose(r["sub__through.Float64_continuous_output"][:, 0], 1000 * 0.95 ** np.arange(11))


# --------------------------------------------------------------------- bad SSPs
BAD = {
    "missing FMU": (lambda t: t, ("Dahlquist",), "'resources/Feedthrough.fmu' is not in the SSP"),
    "dangling connection": (lambda t: t.replace('startElement="decay" startConnector="x" endElement="through" '
                                                'endConnector="Float64_continuous_input"',
                                                'startElement="decay" startConnector="y" endElement="through" '
                                                'endConnector="Float64_continuous_input"'),
                            None, "component 'decay' declares no connector 'y'"),
    "type mismatch": (lambda t: t.replace('name="Float64_discrete_input" kind="input"><ssc:Real/>',
                                          'name="Float64_discrete_input" kind="input"><ssc:Integer/>'),
                      None, "connector 'Float64_discrete_input' is declared Integer but the FMU variable is Real"),
    "unit mismatch": (lambda t: t.replace('<ssc:BaseUnit m="1" factor="0.001"/>', '<ssc:BaseUnit s="1"/>'),
                      None, "unit mismatch, m -> mm"),
    "schema-invalid": (lambda t: t.replace("ssd:Connections>", "ssd:Wires>"), None, "is not valid SSP 1.0"),
    "not XML": (lambda t: t[:200], None, "not well-formed XML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_ssp_gives_one_clear_error(tmp_path, case):
    edit, fmus, message = BAD[case]
    path = _hand_ssp(tmp_path, edit(HAND_SSD.read_text()), fmus or ("Dahlquist", "Feedthrough"))
    with pytest.raises(SSPError, match=None) as info:
        ssp.load(path)
    assert message in str(info.value), str(info.value)


def test_zip_slip_entry_is_refused(tmp_path):
    path = _hand_ssp(tmp_path)
    with zipfile.ZipFile(path, "a") as z:
        z.writestr("../../evil.txt", "x")
    with pytest.raises(SSPError, match="'../../evil.txt' points outside the archive"):
        ssp.load(path)
    assert not (tmp_path.parent / "evil.txt").exists()


def test_cli_exit_status_2_on_a_bad_ssp(tmp_path, capsys):
    from cosim.cli import main

    path = _hand_ssp(tmp_path, fmus=("Dahlquist",))
    assert main(["simulate", str(path)]) == 2
    assert "Feedthrough.fmu' is not in the SSP" in capsys.readouterr().err


# --------------------------------------------------------------------- blocks as FMUs
class _Typed(Block):
    """Ports of every FMI 2 kind, and a name used as input and output."""

    def __init__(self):
        super().__init__(inputs={"u": 2, "n": 1}, outputs={"u": 2, "flag": 1, "label": 1},
                         sample_time=0.002, input_types={"n": "int"},
                         output_types={"flag": "bool", "label": "string"})

    def update(self, t, inputs):
        return {"u": 2 * inputs["u"] + inputs["n"], "flag": np.array([t > 0.003]),
                "label": np.array([f"t={t:.3f}"], dtype=object)}


def test_block_fmu_runs_under_fmpy_with_the_jacobi_semantics(tmp_path):
    """The block FMU alone, stepped by FMPy: initial outputs first, then a sample at each
    multiple of its sample time with the inputs set before the step."""
    from fmpy import simulate_fmu

    path = export_block(_Typed(), "typed", tmp_path / "typed.fmu")
    assert variable_names(_Typed(), "inputs")["u"] == ["in.u[1]", "in.u[2]"]
    start = {"in.u[1]": 1.0, "in.u[2]": -1.0, "n[1]": 3}
    r = simulate_fmu(str(path), stop_time=0.006, output_interval=0.001, start_values=start)
    assert r["out.u[1]"].tolist() == [0, 0, 5, 5, 5, 5, 5] and r["out.u[2]"][2] == 1
    assert r["flag[1]"].tolist() == [0, 0, 0, 0, 1, 1, 1]
    assert isinstance(restore_block(path), _Typed)


def test_block_export_names_what_cannot_be_carried(tmp_path):
    block = Constant(np.zeros(1), 0.001)
    block.lock = threading.Lock()
    with pytest.raises(BlockExportError, match="block 'held'.*does not pickle"):
        export_block(block, "held", tmp_path / "held.fmu")
    module = tmp_path / "my_lab_blocks.py"
    module.write_text("import numpy as np\nGAIN = 2.0\ndef law(t):\n    return np.array([GAIN * t])\n")
    sys.path.insert(0, str(tmp_path))
    try:
        from my_lab_blocks import law
        with pytest.raises(BlockExportError, match="needs the module 'my_lab_blocks'.*by_value"):
            export_block(Signal(law, 1, 0.001), "signal", tmp_path / "s.fmu")
        export_block(Signal(law, 1, 0.001), "signal", tmp_path / "s.fmu", by_value=("my_lab_blocks",))
    finally:
        sys.path.remove(str(tmp_path))
    assert (tmp_path / "s.fmu").is_file()


# --------------------------------------------------------------------- the master
class _Echo(Block):
    def __init__(self):
        super().__init__(inputs={"x": 1}, outputs={"y": 1}, sample_time=1.0)

    def update(self, t, inputs):
        return {"y": inputs["x"] + 1.0}


def test_jacobi_delays_every_block_input_by_one_step():
    """A chain ramp -> echo -> echo: Gauss–Seidel passes values on within the step; Jacobi
    hands each block the values of the previous communication point (first: initial
    outputs, zeros)."""
    def run(algorithm):
        w = Wiring()
        w.add("ramp", Signal(lambda t: np.array([10.0 * t]), 1, 1.0))
        w.add("a", _Echo())
        w.add("b", _Echo())
        w.connect("ramp.y", "a.x")
        w.connect("a.y", "b.x", factor=2.0, offset=0.5)
        r = Master(w, 1.0, record=["a.y", "b.y"], progress=False, algorithm=algorithm).run_trial(3.0)
        return r["a.y"][:, 0].tolist(), r["b.y"][:, 0].tolist()

    assert run("gauss-seidel") == ([1, 11, 21, 31], [3.5, 23.5, 43.5, 63.5])
    assert run("jacobi") == ([0, 1, 11, 21], [0, 1.5, 3.5, 23.5])


def test_scaled_connections_need_a_float_destination():
    from cosim.master import WiringError

    w = Wiring()
    w.add("t", _Typed())
    w.add("e", _Echo())
    with pytest.raises(WiringError, match="scaled connection"):
        w.connect("t.flag", "t.n", factor=2.0)  # bool -> int: allowed, but not scaled
    with pytest.raises(WiringError, match="finite"):
        w.connect("e.y", "e.x", offset=float("nan"))
    with pytest.raises(WiringError, match="algorithm must be one of"):
        Master(Wiring(), 1.0, algorithm="parallel")


def test_pid_ilc_block_exports_with_its_state(tmp_path):
    block = PIDILC(1.0, 0.0, 0.1, 0.01, 0.1)
    block.feedforward[:] = 0.25
    restored = restore_block(export_block(block, "ilc", tmp_path / "ilc.fmu"))
    np.testing.assert_array_equal(restored.feedforward, block.feedforward)


def test_parameter_mapping_renames_and_scales(tmp_path):
    """A binding's .ssm maps the set's 'rate' (in per minute) to the FMU's k (per second)."""
    ssv = HAND_SSD.with_name("decay.ssv").read_text().replace('name="k"><ssv:Real value="0.5"/>',
                                                              'name="rate"><ssv:Real value="30"/>')
    ssm = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssm:ParameterMapping version="1.0" '
           'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
           'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">'
           '<ssm:MappingEntry source="rate" target="k">'
           '<ssc:LinearTransformation factor="0.016666666666666666" offset="0"/></ssm:MappingEntry>'
           '</ssm:ParameterMapping>')
    text = HAND_SSD.read_text().replace(
        '<ssd:ParameterBinding source="resources/decay.ssv"/>',
        '<ssd:ParameterBinding source="resources/decay.ssv">'
        '<ssd:ParameterMapping source="resources/decay.ssm"/></ssd:ParameterBinding>')
    system = ssp.load(_hand_ssp(tmp_path, text, files={"resources/decay.ssv": ssv,
                                                       "resources/decay.ssm": ssm}))
    assert system.components["decay"].ports.parameters == {"k": pytest.approx(0.5)}


def test_export_after_a_pythonfmu_fmu_ran_in_this_process(tmp_path):
    """A pythonfmu FMU run first in a process imports the copy of pythonfmu inside it (no
    binaries); exporting a block afterwards still builds a complete FMU."""
    first = export_block(Constant(np.ones(1), 0.001), "first", tmp_path / "first.fmu")
    script = (f"from fmpy import simulate_fmu; simulate_fmu({str(first)!r}, stop_time=0.002)\n"
              "import numpy as np, pythonfmu; print(pythonfmu.__file__)\n"
              "from cosim.blocks import Constant; from cosim.block_fmu import export_block\n"
              f"export_block(Constant(np.ones(1), 0.001), 'second', {str(tmp_path / 'second.fmu')!r})")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "site-packages" not in run.stdout  # the FMU's own copy was the one imported
    with zipfile.ZipFile(tmp_path / "second.fmu") as z:
        assert "binaries/linux64/block_second.so" in z.namelist()


# ------------------------------------------------- hand-derived SSP cases (units, bindings)
def _run_hand(path, names):
    result = Master(ssp.load(path), 0.1, record=names, progress=False).run_trial(1.0)
    return {name: result[name][:, 0] for name in names}


def test_a_unit_with_an_offset_converts_affinely(tmp_path):
    """x in degC into an input in degF: by hand F = 1.8 C + 32 (degC: K = C + 273.15; degF:
    K = 5/9 F + 5/9 * 459.67), on the Reference-FMU Dahlquist's x = 0.95^k at k = 0.5."""
    text = HAND_SSD.read_text().replace('<ssc:Real unit="m"/>', '<ssc:Real unit="degC"/>').replace(
        '<ssc:Real unit="mm"/>', '<ssc:Real unit="degF"/>').replace(
        '<ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>',
        '<ssc:Unit name="degC"><ssc:BaseUnit K="1" offset="273.15"/></ssc:Unit>').replace(
        '<ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>',
        '<ssc:Unit name="degF"><ssc:BaseUnit K="1" factor="0.5555555555555556" offset="255.37222222222223"/></ssc:Unit>')
    out = _run_hand(_hand_ssp(tmp_path, text), ["decay.x", "through.Float64_continuous_output"])
    x = 0.95 ** np.arange(11)
    np.testing.assert_allclose(out["decay.x"], x, rtol=1e-12)
    np.testing.assert_allclose(out["through.Float64_continuous_output"], 1.8 * x + 32, rtol=1e-12)


def test_an_offset_only_transformation(tmp_path):
    """factor 1 (the default), offset -0.25: y = x - 0.25 by hand."""
    text = HAND_SSD.read_text().replace('<ssc:LinearTransformation factor="2" offset="1"/>',
                                        '<ssc:LinearTransformation offset="-0.25"/>')
    out = _run_hand(_hand_ssp(tmp_path, text), ["through.Float64_discrete_output"])
    np.testing.assert_allclose(out["through.Float64_discrete_output"], 0.95 ** np.arange(11) - 0.25, rtol=1e-12)
