"""cosim.causalize on hand-computed cases: BLT blocks, tearing, Newton blocks, bad structure."""

import textwrap

import numpy as np
import pytest
from scipy.optimize import brentq

from cosim.causalize import CausalizationError, causalize
from cosim.modelica import load


def compile_text(tmp_path, name, text):
    path = tmp_path / f"{name}.mo"
    path.write_text(textwrap.dedent(text))
    return causalize(load(path, name))


TWO_LINK = """\
    model TwoLink "planar two-link arm, point masses at the link ends, mass matrix by hand"
      parameter Real m1(unit="kg") = 1.3 "mass 1";
      parameter Real m2(unit="kg") = 0.7 "mass 2";
      parameter Real l1(unit="m") = 0.4 "length 1";
      parameter Real l2(unit="m") = 0.3 "length 2";
      parameter Real g(unit="m/s2") = 9.81 "gravity";
      input Real u[2](each unit="N.m") "torques";
      output Real q[2](each start=0.1, each unit="rad") "angles";
      output Real qd[2](each start=0, each unit="rad/s") "rates";
      Real M11, M12, M22, h1, h2;
    equation
      der(q) = qd;
      M11 = (m1 + m2)*l1^2 + m2*l2^2 + 2*m2*l1*l2*cos(q[2]);
      M12 = m2*l2^2 + m2*l1*l2*cos(q[2]);
      M22 = m2*l2^2;
      h1 = -m2*l1*l2*sin(q[2])*(2*qd[1]*qd[2] + qd[2]^2) + (m1 + m2)*g*l1*cos(q[1]) + m2*g*l2*cos(q[1] + q[2]);
      h2 = m2*l1*l2*sin(q[2])*qd[1]^2 + m2*g*l2*cos(q[1] + q[2]);
      M11*der(qd[1]) + M12*der(qd[2]) + h1 = u[1];
      M12*der(qd[1]) + M22*der(qd[2]) + h2 = u[2];
    end TwoLink;
    """


def test_two_link_matches_hand_derivation(tmp_path):
    ode = compile_text(tmp_path, "TwoLink", TWO_LINK)
    linear = [b for b in ode.blocks if b.kind == "linear"]
    assert [b.size for b in linear] == [2] and set(linear[0].tear) == {"der(qd[1])", "der(qd[2])"}
    m1, m2, l1, l2, g = 1.3, 0.7, 0.4, 0.3, 9.81
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, qd, u = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        M = np.array([[(m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2, m2 * l2**2 + m2 * l1 * l2 * c2],
                      [m2 * l2**2 + m2 * l1 * l2 * c2, m2 * l2**2]])
        h = np.array([-m2 * l1 * l2 * s2 * (2 * qd[0] * qd[1] + qd[1]**2)
                      + (m1 + m2) * g * l1 * np.cos(q[0]) + m2 * g * l2 * np.cos(q[0] + q[1]),
                      m2 * l1 * l2 * s2 * qd[0]**2 + m2 * g * l2 * np.cos(q[0] + q[1])])
        expected = np.r_[qd, np.linalg.solve(M, u - h)]
        np.testing.assert_allclose(ode.rhs(0, np.r_[q, qd], u, ode.parameters()), expected,
                                   rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(ode.x0(ode.parameters())).ravel(), [0.1, 0.1, 0, 0])


def test_exoskeleton_is_torn_on_the_joint_accelerations(exo):
    kinds = {b.kind for b in exo.blocks}
    assert kinds == {"explicit", "linear"}
    (block,) = [b for b in exo.blocks if b.kind == "linear"]
    assert sorted(block.tear) == [f"der(qd[{i + 1}])" for i in range(5)]


def test_nonlinear_block_solved_by_newton(tmp_path):
    ode = compile_text(tmp_path, "Cubic", """\
        model Cubic
          parameter Real a = 2 "gain";
          Real x(start=1.5) "state";
          Real z "defined implicitly";
        equation
          z^3 + a*z = x;
          der(x) = -z;
        end Cubic;
        """)
    assert [b.kind for b in ode.blocks if b.size == 1].count("nonlinear") == 1
    for x in (-3.0, 0.2, 1.5, 10.0):
        z = brentq(lambda z: z**3 + 2 * z - x, -10, 10, xtol=1e-15)
        assert ode.rhs(0, [x], [], ode.parameters())[0] == pytest.approx(-z, rel=1e-10)
        assert float(ode.algebraics(0, [x], [], ode.parameters())) == pytest.approx(z, rel=1e-10)


def test_a_high_index_pendulum_is_reduced_with_the_states_its_start_suits(tmp_path):
    """Started horizontal (x = L, y = 0), y determines x well: y and vy are the states
    (tests/test_index_reduction.py checks the motion)."""
    ode = compile_text(tmp_path, "Pendulum", """\
            model Pendulum
              parameter Real L = 1 "length";
              Real x(start=1) "x";
              Real y(start=0) "y";
              Real vx(start=0) "vx";
              Real vy(start=0) "vy";
              Real F "rod force";
            equation
              der(x) = vx;
              der(y) = vy;
              der(vx) = -F*x;
              der(vy) = -F*y - 9.81;
              x^2 + y^2 = L^2;
            end Pendulum;
            """)
    assert ode.state_names == ["y", "vy"]


def test_structurally_singular_system_is_rejected(tmp_path):
    with pytest.raises(CausalizationError, match=r"structurally singular: no equation is left "
                                                 r"to determine (z1|der\(x\))"):
        compile_text(tmp_path, "Singular", """\
            model Singular
              Real x(start=1) "x";
              Real z1 "z1";
              Real z2 "z2";
            equation
              der(x) = -x;
              z2 = x;
              z2 = 2*x;
            end Singular;
            """)
