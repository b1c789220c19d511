"""The Modelica Association Reference-FMUs through the Co-Simulation interface: each matches
the reference result shipped with its sources at the default experiment (those CSVs are the
FMUs' own fixed-step results, so the match is to round-off), Stair ends at t = 9 where it
asks to, and an FMU with no Co-Simulation interface gets a message saying what it offers."""

import csv
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.fmu_tools import SimulationSettings, simulate
from cosim.plant import Plant, PlantError, PortMap
from fmu_archive import copy_fmu

REFERENCE = Path(__file__).parent / "data" / "reference-fmus"
MODELS = ["BouncingBall", "Dahlquist", "VanDerPol", "Resource", "Stair"]


def reference_csv(path):
    rows = [r for r in csv.reader(path.open()) if r]
    return [h.strip() for h in rows[0]], np.array([[float(x) for x in r] for r in rows[1:]])


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("model", MODELS)
def test_reference_fmu_matches_its_reference_result(version, model):
    result = simulate(REFERENCE / f"fmi{version}" / f"{model}.fmu", SimulationSettings())
    time, terminated = result.time, result.terminated
    header, expected = reference_csv(REFERENCE / f"fmi{version}" / f"{model}_out.csv")
    # The reference's rows are a subset of ours (Resource's CSV has t = 0 and 1 only).
    rows = [int(np.argmin(np.abs(time - t))) for t in expected[:, 0]]
    np.testing.assert_allclose(time[rows], expected[:, 0], atol=1e-9)
    for j, name in enumerate(header[1:], start=1):
        np.testing.assert_allclose(result.column(name)[rows, 0], expected[:, j], atol=1e-6,
                                   rtol=0, err_msg=f"{model} FMI {version}: {name}")
    assert time[-1] == pytest.approx(expected[-1, 0])  # Stair: ends at 9, not at 10
    assert (terminated is not None) == (model == "Stair")
    if terminated:
        assert terminated["time"] == 9.0 and terminated["plant"] == model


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
                 "--output", str(out)]) == 0
    rows = [r for r in csv.reader(out.open()) if r]
    first = dict(zip([h.strip() for h in rows[0]], rows[1]))
    assert first["Int8_output"] == "-7" and first["Boolean_output"] == "true"
    assert first["Float32_continuous_output"] == "0.5"
    assert first["UInt64_output"] == str(2 ** 64 - 1)  # exactly, not through a float
    out2 = tmp_path / "ft2.csv"
    assert main(["simulate", str(REFERENCE / "fmi2" / "Feedthrough.fmu"), "--stop-time", "0.1",
                 "--set", "Int32_input=-7", "--output", str(out2)]) == 0
    rows = [r for r in csv.reader(out2.open()) if r]
    first = dict(zip([h.strip() for h in rows[0]], rows[1]))
    assert first["Int32_output"] == "-7" and first["String_output"] == "Set me!"
