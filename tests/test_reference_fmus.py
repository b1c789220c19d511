"""The Modelica Association Reference-FMUs through both interfaces (tests/conformance.py: each
against its reference result or FMPy), Stair ends at t = 9 where it asks to, typed --set
values, and the refusals: Scheduled Execution, no binary, FMI 1.0."""

import csv
import os
import zipfile
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.fmu_tools import SimulationSettings, simulate
from cosim.plant import Plant, PlantError, PortMap
import conformance
from fmu_archive import copy_fmu

REFERENCE = conformance.REFERENCE
DOC = Path(__file__).parent.parent / "docs" / "fmu.md"
BEGIN, END = "<!-- conformance table: begin -->", "<!-- conformance table: end -->"


CELLS = [(v, m, i) for m in conformance.ALL_MODELS for v in (2, 3) for i in ("cs", "me")
         if m in conformance.MODELS[v]]


@pytest.mark.parametrize("version, model, interface", CELLS)
def test_reference_fmu_conforms(version, model, interface):
    """Each cell of the conformance table (tests/conformance.py says against what)."""
    expected = conformance.NOT_RUN.get((model, interface),
                                       "refused: Scheduled Execution only" if model == "Clocks" else "pass")
    assert conformance.check(version, model, interface) == expected


def test_stair_ends_where_it_asks_to():
    for interface in ("cs", "me"):
        result = simulate(REFERENCE / "fmi3" / "Stair.fmu", SimulationSettings(interface=interface))
        assert result.time[-1] == 9.0 and result.terminated["time"] == 9.0
        assert result.terminated["plant"] == "Stair"


def test_the_conformance_table_in_the_docs_is_the_measured_one():
    """docs/fmu.md carries the table conformance.table() measures; REHAB_COSIM_REGENERATE=1
    rewrites it."""
    measured = conformance.table()
    doc = DOC.read_text()
    begin, end = doc.index(BEGIN) + len(BEGIN), doc.index(END)
    if os.environ.get("REHAB_COSIM_REGENERATE") == "1":
        DOC.write_text(doc[:begin] + "\n" + measured + "\n" + doc[end:])
        doc = DOC.read_text()
        begin, end = doc.index(BEGIN) + len(BEGIN), doc.index(END)
    assert doc[begin:end].strip() == measured, \
        "docs/fmu.md's conformance table is stale: run REHAB_COSIM_REGENERATE=1 pytest " \
        "tests/test_reference_fmus.py"


def test_simulate_says_the_fmu_asked_to_terminate(tmp_path, capsys):
    out = tmp_path / "stair.csv"
    assert main(["simulate", str(REFERENCE / "fmi2" / "Stair.fmu"), "--output", str(out)]) == 0
    assert "note: the FMU asked to terminate: the run ends at t = 9" in capsys.readouterr().out
    assert out.read_text().splitlines()[-1] == "9.0,10"  # an Integer is written as one


def test_an_fmu_without_co_simulation_says_what_it_offers():
    with pytest.raises(PlantError, match="Clocks.fmu offers Scheduled Execution but no Co-Simulation or Model Exchange"):
        Plant(REFERENCE / "fmi3" / "Clocks.fmu", ports=PortMap())


def test_an_fmu_without_a_binary_for_this_platform_says_which_it_has(tmp_path):
    fmu = copy_fmu(REFERENCE / "fmi2" / "Dahlquist.fmu", tmp_path / "Dahlquist.fmu",
                   rename=lambda n: n.replace("linux64", "win64").replace(".so", ".dll"))
    with pytest.raises(PlantError, match=r"has no binary for this platform \(linux64\); it has "
                                         r"binaries for: win64 \(it ships C sources; "):
        Plant(fmu, ports=PortMap())


def test_an_fmi_1_fmu_is_refused_by_version(tmp_path):
    fmu = tmp_path / "old.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", '<?xml version="1.0"?><fmiModelDescription fmiVersion="1.0" '
                   'modelName="M" modelIdentifier="M" guid="{x}" numberOfContinuousStates="0" '
                   'numberOfEventIndicators="0"><ModelVariables/><Implementation>'
                   "<CoSimulation_StandAlone><Capabilities/></CoSimulation_StandAlone></Implementation>"
                   "</fmiModelDescription>")
    with pytest.raises(PlantError, match="old.fmu is an FMI 1.0 FMU; rehab-cosim runs FMI 2.0 and 3.0"):
        Plant(fmu, ports=PortMap())


def test_set_uses_each_variables_own_type(tmp_path):
    """Feedthrough passes each typed input to an output of that type: --set values reach it
    through the setter of that type (an Int8 as Int8, a UInt64 beyond 2^63 exactly)."""
    out = tmp_path / "ft.csv"
    assert main(["simulate", str(REFERENCE / "fmi3" / "Feedthrough.fmu"), "--stop-time", "0.1",
                 "--set", "Int8_input=-7", "--set", "UInt64_input=18446744073709551615",
                 "--set", "Boolean_input=1", "--set", "Float32_continuous_input=0.5",
                 "--set", "String_input=a, b", "--output", str(out)]) == 0
    rows = [r for r in csv.reader(out.open()) if r]
    first = dict(zip([h.strip() for h in rows[0]], rows[1]))
    assert first["Int8_output"] == "-7" and first["Boolean_output"] == "true"
    assert first["Float32_continuous_output"] == "0.5"
    assert first["UInt64_output"] == str(2 ** 64 - 1)  # exactly, not through a float
    assert first["String_output"] == "a, b"
    out2 = tmp_path / "ft2.csv"
    assert main(["simulate", str(REFERENCE / "fmi2" / "Feedthrough.fmu"), "--stop-time", "0.1",
                 "--set", "Int32_input=-7", "--output", str(out2)]) == 0
    rows = [r for r in csv.reader(out2.open()) if r]
    first = dict(zip([h.strip() for h in rows[0]], rows[1]))
    assert first["Int32_output"] == "-7" and first["String_output"] == "Set me!"


def test_a_set_value_its_type_cannot_take_is_a_usage_error(capsys):
    fmu = str(REFERENCE / "fmi3" / "Feedthrough.fmu")
    for setting, message in (("Int8_input=1.5", "invalid literal for int"),
                             ("Float64_continuous_input=nan", "not finite"),
                             ("Boolean_input=maybe", "is not a Boolean")):
        assert main(["simulate", fmu, "--stop-time", "0.1", "--set", setting]) == 2, setting
        error = capsys.readouterr().err
        assert f"cannot set {setting.split('=')[0]!r}" in error and message in error, error
