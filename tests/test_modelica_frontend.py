"""cosim.modelica: loading, metadata, and clear errors for bad input."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from cosim.cli import main
from cosim.modelica import ModelicaError, UnsupportedConstruct, library_path, load

REHABLIB_CLASSES = ["SerialChain", "Exoskeleton5DOF", "SpasmTorque", "BoundedDisturbance",
                    "PatientLimb5", "ExoPatient", "WAM4DOF", "VirtualPatient"]


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def assert_clean(exc_info):
    """One clear message, not a chained traceback from a dependency."""
    exc = exc_info.value
    assert exc.__cause__ is None and (exc.__context__ is None or exc.__suppress_context__)
    assert "Traceback" not in str(exc)


@pytest.mark.parametrize("cls", REHABLIB_CLASSES)
def test_every_parameter_and_variable_has_unit_and_description(cls):
    dae = load(library_path(), cls)
    items = [*dae.parameters, *dae.calculated, *dae.all_variables()]
    assert items
    missing_unit = [v.name for v in items if not v.unit]
    missing_description = [v.name for v in items if not v.description]
    assert not missing_unit and not missing_description


def test_class_names_resolve_relative_and_qualified():
    assert load(library_path(), "SpasmTorque").name == "RehabLib.SpasmTorque"
    assert load(library_path(), "RehabLib.SpasmTorque").name == "RehabLib.SpasmTorque"
    assert load(library_path() / "SpasmTorque.mo", "SpasmTorque").name == "RehabLib.SpasmTorque"


def test_parameter_values_and_calculated_parameters(exo_dae):
    assert exo_dae.parameter("l[3]").value == pytest.approx(0.220)
    calculated = exo_dae.parameter("dh_d[4]")
    assert calculated.expression is not None
    assert calculated.value == pytest.approx(0.220 + 0.057)
    assert exo_dae.structural == {"n": 5}
    assert exo_dae.parameter("m_link[1]").unit == "kg"


def test_syntax_error_names_file_and_line(tmp_path):
    path = write(tmp_path, "Broken.mo", """\
        model Broken
          Real x(start=1);
        equation
          der(x) = -x
        end Broken;
        """)
    with pytest.raises(ModelicaError, match=r"Broken\.mo:5:\d+: Modelica syntax error") as info:
        load(path, "Broken")
    assert_clean(info)


def test_unknown_class_suggests_close_names():
    with pytest.raises(ModelicaError, match=r"unknown class 'Exoskeleton5'; did you mean "
                                            r"RehabLib\.Exoskeleton5DOF") as info:
        load(library_path(), "Exoskeleton5")
    assert_clean(info)


def test_missing_source():
    with pytest.raises(ModelicaError, match="no such Modelica file"):
        load("no/such/dir", "X")


@pytest.mark.parametrize("body, line, construct", [
    ("Real y[3,3];\nequation\n  y = outerProduct(x, x);\n  der(x) = -x;", 5,
     r"call of the built-in function outerProduct\(\)"),
    ("Real y;\nequation\n  der(x) = -x;\n  y = delay(x[1], 0.1);", 6,
     r"call of the built-in function delay\(\), which is not supported yet"),
    ("Real y;\nequation\n  der(x) = -x;\nalgorithm\n  y := 0;\n  while y < 1 loop\n    y := y + 1;\n  end while;",
     6, r"while statement in an algorithm section"),
])
def test_unsupported_construct_is_named_with_its_file_and_line(tmp_path, body, line, construct):
    """Refused, never a traceback, and `build` exits 2."""
    body = textwrap.indent(body, "  ")
    path = write(tmp_path, "Odd.mo", f"model Odd\n  Real x[3](each start=1);\n{body}\nend Odd;\n")
    with pytest.raises(ModelicaError, match=rf"Odd\.mo:{line}: unsupported construct: {construct}") as info:
        load(path, "Odd")
    assert_clean(info)
    assert main(["build", "Odd", "--source", str(path), "--out", str(tmp_path / "out")]) == 2


def test_a_package_function_is_called_by_its_qualified_name(tmp_path):
    """(It was refused; pymoca's flattening has it, under its qualified name.)"""
    from cosim.causalize import causalize

    path = write(tmp_path, "P.mo", """\
        package P
          function sq
            input Real a;
            output Real b;
          algorithm
            b := a*a;
          end sq;
          model M
            Real x(start=1);
          equation
            der(x) = -P.sq(x);
          end M;
        end P;
        """)
    ode = causalize(load(path, "M"))
    assert ode.rhs(0.0, [3.0], [], ode.parameters())[0] == pytest.approx(-9.0, rel=1e-15)


def test_unbalanced_model(tmp_path):
    path = write(tmp_path, "U.mo", """\
        model U
          Real x(start=1);
          Real y;
        equation
          der(x) = -x;
        end U;
        """)
    with pytest.raises(ModelicaError, match=r"not balanced: 1 scalar equations for 2 unknowns"):
        load(path, "U")


def test_cli_reports_errors_without_traceback(capsys):
    assert main(["inspect", "Exoskeleton5"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "did you mean RehabLib.Exoskeleton5DOF" in err
    assert "Traceback" not in err


def test_cli_inspect_prints_interface_and_structure(capsys):
    assert main(["inspect", "Exoskeleton5DOF"]) == 0
    out = capsys.readouterr().out
    for text in ("Inputs (10 scalars)", "u[5]", "tau_ext[5]", "Outputs (10 scalars)",
                 "States (10 scalars)", "m_link[5]", "{2.37123, 0.9926, 3.477, 0.618, 0.237}",
                 "kg", "linear block      100 unknowns, torn on 5"):
        assert text in out


def test_console_script_help():
    result = subprocess.run([sys.executable, "-m", "cosim.cli", "--help"],
                            capture_output=True, text=True, check=True)
    assert "inspect" in result.stdout and "rehab-cosim" in result.stdout


HELP_IMPORTS = """
import contextlib, io, sys
from cosim.cli import main
with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):
    main(sys.argv[1:])
print(sorted(m for m in sys.modules if m.startswith("studies.") and m != "studies.commands"))
"""


def test_help_imports_only_the_study_it_is_asked_about():
    def studies_imported(*argv):
        result = subprocess.run([sys.executable, "-c", HELP_IMPORTS, *argv], capture_output=True,
                                text=True, check=True)
        return result.stdout.strip()

    assert studies_imported("--help") == "[]"  # (each study's options import it: seconds)
    assert "'studies.exo_nilc'" in studies_imported("study", "exo-nilc", "--help")
    assert "'studies.wam_section'" not in studies_imported("study", "exo-nilc", "--help")


def test_top_level_function_and_array_builtins(tmp_path):
    from cosim.causalize import causalize

    path = write(tmp_path, "F.mo", """\
        function sq "square"
          input Real a "a";
          output Real b "b";
        algorithm
          b := a*a;
        end sq;
        model F
          parameter Real k[3] = {1, 2, 3} "rates";
          parameter Real k0 = 2 "scale";
          parameter Real kk[3] = {k0, 0, k[3]/k0} "calculated from k0 and k";
          Real x[3](each start=1) "states";
          Real s "sum";
        equation
          der(x) = -k .* x;
          s = sum(x) + sq(x[1]) + kk[1] + kk[3];
        end F;
        """)
    ode = causalize(load(path, "F"))
    p = ode.parameters()
    assert ode.rhs(0, [1, 2, 3], [], p).tolist() == [-1, -4, -9]
    assert float(ode.algebraics(0, [1, 2, 3], [], p)) == pytest.approx(6 + 1 + 2 + 1.5)
    p = ode.parameters(k0=4.0)
    assert float(ode.algebraics(0, [1, 2, 3], [], p)) == pytest.approx(6 + 1 + 4 + 0.75)


def test_undeclared_name_is_named(tmp_path):
    path = write(tmp_path, "B.mo", "model B\n  Real x(start=1);\nequation\n  der(x) = -y;\nend B;\n")
    with pytest.raises(ModelicaError, match=r"B\.mo: class B: undeclared name 'y'") as info:
        load(path, "B")
    assert_clean(info)


def test_unknown_component_type(tmp_path):
    path = write(tmp_path, "C.mo", "model C\n  Foo f;\n  Real x(start=1);\nequation\n  der(x) = -x;\nend C;\n")
    with pytest.raises(ModelicaError, match=r"class C: cannot flatten the class: Type Foo"):
        load(path, "C")


def test_an_end_name_that_does_not_match_its_class_is_an_error(tmp_path):
    path = write(tmp_path, "mismatch.mo", """\
        package P "end names inside comments and strings do not count"
          type Angle = Real(unit = "rad");  // a short class: no end
          model A "end B;"
            Real x(start = 1); /* end C; */
          equation
            if x > 0 then der(x) = -x; else der(x) = 0; end if;
          end B;
        end P;
        """)
    with pytest.raises(ModelicaError, match=r"mismatch.mo:7: 'end B;' closes class 'A'") as info:
        load(path, "P.A")
    assert_clean(info)
    load(write(tmp_path, "fixed.mo", path.read_text().replace("end B;", "end A;")), "P.A")


@pytest.mark.parametrize("body", ["", "  parameter Real k = 1;\n"])
def test_a_model_with_nothing_to_simulate_is_an_error(tmp_path, body):
    path = write(tmp_path, "empty.mo", f"model E\n{body}end E;\n")
    with pytest.raises(ModelicaError, match="the model has no variables and no equations") as info:
        load(path, "E")
    assert_clean(info)


def test_a_huge_array_is_refused_before_it_is_expanded(tmp_path):
    path = write(tmp_path, "big.mo", """\
        model Big
          Real x[100000000](each start = 1);
        equation
          der(x) = -x;
        end Big;
        """)
    with pytest.raises(ModelicaError, match=r"100000000 scalar variables \(100000000 states\), "
                                            r"more than the front end's limit of 100000"):
        load(path, "Big")


DERIVATIVE_CASES = [
    # (equation of x, x' by hand as a function of (t, x, u, p))
    ("der(L*x) = u - R*x", lambda t, x, u: (u - 2.0 * x) / 0.5),       # L, R parameters
    ("der(x*x) = -x", lambda t, x, u: -0.5 + 0 * x),                   # 2 x x' = -x
    ("der((1 + time)*x) = u", lambda t, x, u: (u - x) / (1 + t)),      # x + (1 + t) x' = u
    ("der(sin(x)) = u", lambda t, x, u: u / np.cos(x)),                # cos(x) x' = u
    ("der(L*x + C) = u", lambda t, x, u: u / 0.5),                     # a constant's der is 0
]


@pytest.mark.parametrize("equation, by_hand", DERIVATIVE_CASES, ids=[c[0] for c in DERIVATIVE_CASES])
def test_der_of_an_expression_takes_parameters_and_constants_as_constant(tmp_path, equation, by_hand):
    """der() of an expression by the chain rule: pymoca made der(L) of a parameter a new
    unknown, and der(L*i) compiled to L*der(i) + L*i (a 20 % error in an RL circuit's
    settled current). The compiled x' against the hand-solved one at random points."""
    from cosim.causalize import causalize

    path = write(tmp_path, "D.mo", f"""\
        model D
          parameter Real L = 0.5;
          parameter Real R = 2.0;
          constant Real C = 3.0;
          input Real u;
          Real x(start = 0.3, fixed = true);
        equation
          {equation};
        end D;
        """)
    ode = causalize(load(path, "D"))
    p = ode.parameters()
    rng = np.random.default_rng(1)
    for t, x, u in rng.uniform([0.5, 0.1, -1.0], [2.0, 1.0, 1.0], size=(20, 3)):
        assert ode.rhs(t, [x], [u], p)[0] == pytest.approx(by_hand(t, x, u), rel=1e-12)


def test_end_in_a_subscript_is_the_size_of_that_dimension(tmp_path):
    """x[end], x[end - 1] and x[2:end]: refused before as "'end ];' closes class", then an
    undeclared name 'end'. The outputs against the states they name, at a random state."""
    from cosim.causalize import causalize

    path = write(tmp_path, "E.mo", """\
        model E
          Real x[4](each start = 1.0, each fixed = true);
          output Real last, before, tail;
        equation
          for k in 1:4 loop
            der(x[k]) = -k*x[k];
          end for;
          last = x[end];
          before = x[end - 1];
          tail = sum(x[2:end]);
        end E;
        """)
    ode = causalize(load(path, "E"))
    x = np.random.default_rng(2).uniform(-1, 1, 4)
    y = np.asarray(ode.g(0.0, x, [], ode.parameters()), float).ravel()
    outputs = dict(zip(ode.output_names, y))
    assert outputs == pytest.approx({"last": x[3], "before": x[2], "tail": x[1:].sum()}, rel=1e-14)


def test_a_two_link_arm_in_matrix_form(tmp_path):
    """M(q) qdd + C(q, qd) qd + G(q) = tau with M, C and G matrix and vector literals (each
    expanded to its element equations): the compiled qdd against numpy's solve of the same
    equations written out here (a planar two-link arm, point masses at the link ends)."""
    from cosim.causalize import causalize

    path = write(tmp_path, "TwoLink.mo", """\
        model TwoLink
          parameter Real m1 = 1.2, m2 = 0.8, l1 = 0.4, l2 = 0.3, g = 9.81;
          input Real tau[2];
          Real q[2](each start = 0.1, each fixed = true);
          Real qd[2](each start = 0, each fixed = true);
          Real M[2,2];
          Real C[2,2];
          Real G[2];
        equation
          M = [(m1 + m2)*l1^2 + m2*l2^2 + 2*m2*l1*l2*cos(q[2]), m2*l2^2 + m2*l1*l2*cos(q[2]);
               m2*l2^2 + m2*l1*l2*cos(q[2]), m2*l2^2];
          C = [-m2*l1*l2*sin(q[2])*qd[2], -m2*l1*l2*sin(q[2])*(qd[1] + qd[2]);
               m2*l1*l2*sin(q[2])*qd[1], 0];
          G = {(m1 + m2)*g*l1*cos(q[1]) + m2*g*l2*cos(q[1] + q[2]), m2*g*l2*cos(q[1] + q[2])};
          der(q) = qd;
          M*der(qd) + C*qd + G = tau;
        end TwoLink;
        """)
    ode = causalize(load(path, "TwoLink"))
    m1, m2, l1, l2, g = 1.2, 0.8, 0.4, 0.3, 9.81
    rng = np.random.default_rng(8)
    for _ in range(20):
        q, qd, tau = rng.uniform(-1.5, 1.5, 2), rng.normal(0, 1, 2), rng.normal(0, 3, 2)
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        M = np.array([[(m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2, m2 * l2**2 + m2 * l1 * l2 * c2],
                      [m2 * l2**2 + m2 * l1 * l2 * c2, m2 * l2**2]])
        h = m2 * l1 * l2 * s2
        C = np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])
        G = np.array([(m1 + m2) * g * l1 * np.cos(q[0]) + m2 * g * l2 * np.cos(q[0] + q[1]),
                      m2 * g * l2 * np.cos(q[0] + q[1])])
        qdd = np.linalg.solve(M, tau - C @ qd - G)
        x = dict(zip(ode.state_names, ode.rhs(0.0, np.concatenate([q, qd]), tau, ode.parameters())))
        assert [x["q[1]"], x["q[2]"]] == pytest.approx(qd, rel=1e-12)
        assert [x["qd[1]"], x["qd[2]"]] == pytest.approx(qdd, rel=1e-12, abs=1e-13)


ALGORITHM_MODEL = """\
    model Alg
      input Real u;
      Real x(start = 1, fixed = true);
      output Real y;
      output Real z[3];
    equation
      der(x) = -x + y;
    algorithm
      y := 2*u;
      if u > 0 then
        y := y + x;
      elseif u < -1 then
        y := -y;
      else
        y := 0;
      end if;
      for i in 1:3 loop
        z[i] := i*y;
      end for;
      z[end] := z[end] + 1;
    end Alg;
    """


def _algorithm_by_hand(x, u):
    y = 2 * u
    if u > 0:
        y = y + x
    elif u < -1:
        y = -y
    else:
        y = 0.0
    z = [i * y for i in (1, 2, 3)]
    z[2] += 1
    return y, z


def test_an_algorithm_section_runs_as_written(tmp_path):
    """Assignments, if/elseif/else, a for-loop and reassignment, against the same algorithm
    in Python at inputs in every branch (an algorithm with if gave a traceback, then a refusal)."""
    from cosim.causalize import causalize

    ode = causalize(load(write(tmp_path, "Alg.mo", ALGORITHM_MODEL), "Alg"))
    p = ode.parameters()
    for x, u in [(0.3, 0.7), (0.3, -0.5), (-0.2, -2.0), (1.5, 3.0)]:
        y, z = _algorithm_by_hand(x, u)
        outputs = dict(zip(ode.output_names, np.asarray(ode.g(0.0, [x], [u], p), float).ravel()))
        assert outputs == pytest.approx({"y": y, "z[1]": z[0], "z[2]": z[1], "z[3]": z[2]}, rel=1e-14)
        assert ode.rhs(0.0, [x], [u], p)[0] == pytest.approx(-x + y, rel=1e-14)


@pytest.mark.parametrize("body, what", [
    ("  y := y + 1;", "y read before the algorithm assigns it"),
    ("  y := 0;\n  while y < 1 loop\n    y := y + 1;\n  end while;", "while statement"),
])
def test_what_an_algorithm_section_cannot_do_is_named(tmp_path, body, what):
    path = write(tmp_path, "Bad.mo", f"model Bad\n  input Real u;\n  Real y;\nalgorithm\n{body}\nend Bad;\n")
    with pytest.raises(ModelicaError, match=rf"Bad\.mo:4: unsupported construct: {what}") as info:
        load(path, "Bad")
    assert_clean(info)


def test_initial_equations_that_give_a_value_become_start_values(tmp_path):
    """initial equation x = 3*a; v = -a: the states start there, for any a (by hand); a
    steady state der(x) = 0, der(v) = 0 is solved (x = a, v = 0); der(x) = 0 with v = 0 fixes
    v twice and leaves x open, which is named."""
    from cosim.causalize import causalize

    model = """\
        model IE
          parameter Real a = 2;
          Real x(start = 1);
          Real v;
        initial equation
          {initial}
        equation
          der(x) = v;
          der(v) = -x - 0.5*v + a;
        end IE;
        """
    path = write(tmp_path, "IE.mo", model.replace("{initial}", "x = 3*a;\n  v = -a;"))
    ode = causalize(load(path, "IE"))
    for a in (2.0, 5.0):
        assert np.asarray(ode.x0(ode.parameters(a=a)), float).ravel().tolist() == [3 * a, -a]
    steady = write(tmp_path, "Steady.mo", model.replace("IE", "Steady").replace("{initial}", "der(x) = 0;\n  der(v) = 0;"))
    ode = causalize(load(steady, "Steady"))
    for a in (2.0, 5.0):
        assert np.asarray(ode.x0(ode.parameters(a=a)), float).ravel() == pytest.approx([a, 0.0], abs=1e-12)
    open_x = write(tmp_path, "Open.mo", model.replace("IE", "Open").replace("{initial}", "der(x) = 0;\n  v = 0;"))
    with pytest.raises(ModelicaError, match=r"Open: the initial equations do not determine the states"):
        causalize(load(open_x, "Open"))


def test_cross_skew_and_product(tmp_path):
    """cross(), skew() and product() (pymoca 0.12 has none of them) against numpy's."""
    from cosim.causalize import causalize

    path = write(tmp_path, "Cr.mo", """\
        model Cr
          parameter Real w[3] = {0.1, -0.4, 0.9};
          Real x[3](start = {1, 0, 0}, each fixed = true);
          output Real p;
          output Real S[3,3];
        equation
          der(x) = cross(w, x);
          p = product(x);
          S = skew(x);
        end Cr;
        """)
    ode = causalize(load(path, "Cr"))
    x, w = np.random.default_rng(9).normal(size=3), np.array([0.1, -0.4, 0.9])
    np.testing.assert_allclose(ode.rhs(0.0, x, [], ode.parameters()), np.cross(w, x), rtol=1e-14)
    out = dict(zip(ode.output_names, np.asarray(ode.g(0.0, x, [], ode.parameters()), float).ravel()))
    assert out["p"] == pytest.approx(np.prod(x), rel=1e-14)
    skew = np.array([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]])
    np.testing.assert_allclose([[out[f"S[{i},{j}]"] for j in (1, 2, 3)] for i in (1, 2, 3)], skew, atol=1e-15)


def test_a_conditional_component_is_refused_with_its_line(tmp_path):
    """pymoca 0.12 drops a component's condition (it kept the component whatever the
    condition: a silently wrong model); a binding that is an if-expression is no condition."""
    path = write(tmp_path, "Cond.mo", """\
        package Cond
          model Part
            Real x(start = 1);
          equation
            der(x) = -x;
          end Part;
          model Uses
            parameter Boolean use_b = false;
            parameter Real k = if use_b then 1 else 2 "an if-expression";
            Part a;
            Part b(x(start = 2)) if use_b "conditional";
          end Uses;
          model Fine
            parameter Real k = if 1 > 0 then 1 else 2;
            Part b;
          end Fine;
        end Cond;
        """)
    with pytest.raises(UnsupportedConstruct, match=r"Cond\.mo:11: unsupported construct: "
                                                   r"conditional component b") as info:
        load(path, "Uses")
    assert_clean(info)
    assert [v.name for v in load(path, "Fine").states] == ["b.x"]


@pytest.mark.parametrize("body, line, construct", [
    ("  function f\n    input Real a;\n    output Real y;\n  algorithm\n    y := 1;\n"
     "    while y < a loop\n      y := 2*y;\n    end while;\n  end f;\n  model M\n"
     "    Real x(start = 1);\n  equation\n    der(x) = -f(x);\n  end M;", 7,
     r"a while-loop in function P\.f"),
    ("  record R\n    Real a;\n  end R;\n  model M\n    parameter R r = R(a = 1);\n"
     "    Real x(start = 1);\n  equation\n    der(x) = -r.a*x;\n  end M;", 6,
     r"the record constructor R\(\.\.\.\) as the binding of r"),
])
def test_what_pymoca_would_mistranslate_is_refused_with_its_line(tmp_path, body, line, construct):
    """(A while-loop in a function was a pymoca exception; a record constructor binding said
    'parameter r.a has no value'.)"""
    path = write(tmp_path, "P.mo", f"package P\n{body}\nend P;\n")
    with pytest.raises(UnsupportedConstruct, match=rf"P\.mo:{line}: unsupported construct: {construct}"):
        load(path, "M")
