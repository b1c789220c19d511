"""The examples in the modules' docstrings run."""

import doctest

import pytest

import cosim.analysis.linearize
import cosim.blocks
import cosim.modelica


@pytest.mark.parametrize("module", [cosim.blocks, cosim.modelica, cosim.analysis.linearize])
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
