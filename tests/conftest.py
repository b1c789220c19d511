import pytest

from cosim.causalize import causalize
from cosim.modelica import library_path, load


@pytest.fixture(scope="session")
def exo_dae():
    return load(library_path(), "Exoskeleton5DOF")


@pytest.fixture(scope="session")
def exo(exo_dae):
    return causalize(exo_dae)
