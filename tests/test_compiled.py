"""CasADi functions compiled to C (cosim.compiled): the same numbers as CasADi's own
evaluation, to the last bit, from a cached library."""

import pickle

import casadi as ca
import numpy as np
import pytest

from cosim.compiled import CompiledFunction


def test_compiled_arm_terms_equal_casadi_to_the_last_bit():
    from controllers.arm import ArmModel
    from cosim.causalize import causalize
    from cosim.modelica import library_path, load

    arm = ArmModel(causalize(load(library_path(), "WAM4DOF")))
    reference = arm._terms_function  # the CasADi function the C was generated from
    for q in np.random.default_rng(0).uniform(-1.5, 1.5, (200, 4)):
        expected = np.asarray(reference(q)).ravel(order="F")
        assert np.array_equal(arm._terms(q)[0], expected)


def test_matrices_come_back_column_major_and_the_library_is_cached(tmp_path):
    x = ca.SX.sym("x", 2, 2)
    y = ca.SX.sym("y", 3)
    f = ca.Function("mixed", [x, y], [x @ ca.DM([[1.0], [2.0]]), ca.densify(ca.vertcat(ca.sin(y), x[0, 1]))])
    compiled = CompiledFunction(f, tmp_path)
    X, Y = np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([0.1, 0.2, 0.3])
    out = compiled(X, Y)
    assert np.array_equal(out[0], np.asarray(f(X, Y)[0]).ravel(order="F"))
    assert np.array_equal(out[1], np.asarray(f(X, Y)[1]).ravel(order="F"))
    assert len(list(tmp_path.glob("mixed_*.so"))) == 1
    CompiledFunction(f, tmp_path)  # the same code: the same library, not another
    assert len(list(tmp_path.glob("*.so"))) == 1 and not list(tmp_path.glob("tmp*"))
    again = pickle.loads(pickle.dumps(compiled))  # (blocks holding one are exported as FMUs)
    assert np.array_equal(again(X, Y)[1], out[1])
    with pytest.raises(ValueError, match="input 1 has 1 values, not 3"):
        compiled(X, 0.5)  # a scalar is not broadcast into a vector input
    with pytest.raises(TypeError, match="takes 2 input"):
        compiled(X)


def test_a_sparse_function_is_refused_with_the_fix(tmp_path):
    x = ca.SX.sym("x", 3)
    with pytest.raises(ValueError, match="sparse.*densify"):
        CompiledFunction(ca.Function("sparse", [x], [ca.diag(x)]), tmp_path)
