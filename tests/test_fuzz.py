"""Property-based fuzzing (hypothesis): random bytes, model descriptions and CSV files at the
FMU loader and `simulate`, random FMI call sequences at a generated FMU's C API (in a worker
process, so a crash fails the test). Small budgets by default; `-m slow` runs larger ones."""

import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.errors import UsageError
from cosim.fmu_tools import fmu_summary, read_csv
from cosim.plant import Plant, PlantError, PortMap

FAST = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
SLOW = settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def fmu_with(description: bytes) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        z.writestr("modelDescription.xml", description)
    return buffer.getvalue()


XML_PIECES = st.sampled_from([
    '<?xml version="1.0"?>', "<fmiModelDescription", ' fmiVersion="2.0"', ' fmiVersion="3.0"',
    ' modelName="M"', ' guid="{x}"', ' instantiationToken="{x}"', ">", "/>", "</fmiModelDescription>",
    '<CoSimulation modelIdentifier="M"/>', "<ModelVariables>", "</ModelVariables>",
    '<ScalarVariable name="x" valueReference="0" causality="output">', "<Real/>", "</ScalarVariable>",
    '<Float64 name="x" valueReference="1" causality="output"/>', "<ModelStructure/>",
    '<DefaultExperiment stopTime="nan" stepSize="-1"/>', "&", "<!DOCTYPE x [<!ENTITY a 'b'>]>", "&a;",
    "\x00", "\udcff",
])


def check_loader(tmp_path, data: bytes):
    """The loader either reads the file or refuses it with our error, nothing else."""
    path = tmp_path / "fuzz.fmu"
    path.write_bytes(data)
    try:
        fmu_summary(path)
    except UsageError:
        pass
    try:
        Plant(path, ports=PortMap()).close()
    except PlantError:
        pass


@FAST
@given(st.binary(max_size=2000))
def test_random_bytes_are_refused_cleanly(tmp_path, data):
    check_loader(tmp_path, data)


@FAST
@given(st.lists(XML_PIECES, max_size=30))
def test_random_model_descriptions_are_refused_cleanly(tmp_path, pieces):
    check_loader(tmp_path, fmu_with("".join(pieces).encode("utf-8", "surrogateescape")))


CSV_CELLS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                      st.sampled_from(["", "time", "x", '"q"', "1e309", "\xe9", "1,2", "\n"]))


@FAST
@given(st.lists(st.lists(CSV_CELLS, min_size=1, max_size=4), max_size=8),
       st.sampled_from(["utf-8", "latin-1"]))
def test_random_csv_files_are_read_or_refused_by_name(tmp_path, rows, encoding):
    path = tmp_path / "fuzz.csv"
    path.write_bytes("\n".join(",".join(r) for r in rows).encode(encoding, "replace"))
    try:
        names, data = read_csv(path)
    except UsageError as exc:
        assert str(exc).startswith(str(path))
        return
    assert np.isfinite(data).all() and np.all(np.diff(data[:, 0]) >= 0)
    assert data.shape[1] == len(names) + 1


# ------------------------------------------------------------------ FMI call sequences

VALUE = st.one_of(st.floats(-1e6, 1e6), st.sampled_from(["nan", "inf", "-inf", 0.0, 1e308]))
CALL = st.one_of(
    st.tuples(st.just("initialize"), st.one_of(st.none(), st.floats(1e-12, 0.5), st.just("nan")),
              st.one_of(st.just(0.0), st.floats(-1e3, 1e3))),
    st.tuples(st.just("step"), st.one_of(st.just(0.0), st.floats(-1.0, 10.0), st.just("nan")),
              st.one_of(st.sampled_from([0.01, 1e-15, 0.0, -0.01, "inf", 1e300]), st.floats(1e-6, 5.0))),
    st.tuples(st.just("set"), st.integers(-1, 100), VALUE),
    st.tuples(st.just("get"), st.integers(-1, 100)),
    st.tuples(st.sampled_from(["reset", "terminate", "get_state", "set_state", "serialize"])),
    st.tuples(st.just("deserialize"), st.lists(st.integers(0, 255), max_size=64)),
)


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def worker(request, fmus):
    process = subprocess.Popen([sys.executable, str(Path(__file__).parent / "fmi_call_worker.py"),
                                str(fmus[("Exoskeleton5DOF", request.param)].path)],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                               cwd=Path(__file__).parent)
    yield process
    process.stdin.close()
    process.wait(timeout=30)


def run_calls(worker, calls):
    worker.stdin.write(json.dumps(calls) + "\n")
    worker.stdin.flush()
    answer = worker.stdout.readline()
    assert answer, f"the FMU crashed the worker (exit {worker.wait(timeout=30)}) on {calls}"
    outcomes = json.loads(answer)
    assert len(outcomes) == len(calls) + 1
    assert outcomes[-1] == "usable", (calls, outcomes)  # reset recovers from any error
    return outcomes


@FAST
@given(st.lists(CALL, max_size=12))
def test_random_fmi_call_sequences_never_crash(worker, calls):
    run_calls(worker, calls)


@pytest.mark.slow
@SLOW
@given(st.lists(CALL, max_size=25))
def test_random_fmi_call_sequences_never_crash_long(worker, calls):
    run_calls(worker, calls)
