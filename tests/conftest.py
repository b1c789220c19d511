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
def fmus(tmp_path_factory):
    """The default FMUs, FMI 2.0 and 3.0, built once per session: {(model, version): BuildResult}."""
    out = tmp_path_factory.mktemp("fmu")
    return {(m, v): build(m, v, out) for m in DEFAULT_MODELS for v in (2, 3)}
