"""Gravity compensation and the resistance controller of study B, on the WAM."""

import numpy as np
import pytest

from controllers.arm import ArmModel, GravityCompensation, ResistanceController
from cosim.blocks import Constant, Sum
from cosim.causalize import causalize
from cosim.master import Master, Wiring
from cosim.modelica import library_path, load
from cosim.plant import Plant, PortMap
from serial_chain_reference import Chain, input_vector

N = 4
HOME = np.array([0.0, -1.2, 0.2, 1.8])


@pytest.fixture(scope="module")
def wam():
    dae = load(library_path(), "WAM4DOF")
    return causalize(dae), Chain.from_dae(dae)


def test_model_gravity_and_jacobian_match_the_reference(wam):
    ode, chain = wam
    arm = ArmModel(ode)
    rng = np.random.default_rng(3)
    for q in rng.uniform(-1.5, 1.5, (20, N)):
        np.testing.assert_allclose(arm.gravity(q), chain.bias_torques(q, np.zeros(N)), rtol=1e-9, atol=1e-12)
        _, J = chain.tool_jacobian(q, np.array([0, 0, 0.36]))
        np.testing.assert_allclose(arm.jacobian_transpose(q), J.T, rtol=1e-9, atol=1e-12)


def test_resistance_force_opposes_motion_smoothly(wam):
    arm = ArmModel(wam[0])
    ctrl = ResistanceController(arm, 1e-3, v_smooth=0.01)
    fast = ctrl.update(0.0, {"q": HOME, "v": np.array([0.3, 0.0, -0.4]), "f_cmd": np.array([20.0])})
    F = fast["F"]
    assert fast["f_res"][0] == 20.0 and np.linalg.norm(F) == pytest.approx(20.0, rel=1e-3)
    assert F @ np.array([0.3, 0.0, -0.4]) < 0
    rest = ctrl.update(0.0, {"q": HOME, "v": np.zeros(3), "f_cmd": np.array([20.0])})
    np.testing.assert_array_equal(rest["F"], 0.0)


def test_the_wam_renders_the_resistance_as_a_hand_force(wam):
    """f_res in the model acts exactly like F_ext = -f_res v / sqrt(|v|^2 + v_smooth^2)."""
    ode, _ = wam
    ctrl = ResistanceController(ArmModel(ode), 1e-3, v_smooth=0.01)
    p = ode.parameters(v_smooth=0.01)
    out = {name: k for k, name in enumerate(ode.output_names)}
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = np.r_[HOME + rng.normal(scale=0.3, size=N), rng.normal(scale=0.5, size=N)]
        y = np.asarray(ode.g(0.0, x, input_vector(ode), p)).ravel()
        v = y[[out[f"v[{k}]"] for k in (1, 2, 3)]]
        rendered = ode.rhs(0.0, x, input_vector(ode, f_res=[15.0]), p)
        applied = ode.rhs(0.0, x, input_vector(ode, F_ext=ctrl.force(15.0, v)), p)
        np.testing.assert_allclose(rendered, applied, rtol=1e-10, atol=1e-10)


def held_arm(fmus, fraction, duration=1.0):
    path = fmus[("WAM4DOF", 2)].path
    ports = PortMap.from_toml(path.with_suffix(".toml"))
    ports.start.update({f"q[{i + 1}]": HOME[i] for i in range(N)})
    arm_model = ArmModel(causalize(load(library_path(), "WAM4DOF")))
    w = Wiring()
    w.add("wam", Plant(path, ports, tolerance=1e-10))
    w.add("gravity", GravityCompensation(arm_model, fraction, 1e-3))
    w.add("zero4", Constant(np.zeros(N), 1e-3))
    w.add("zero3", Constant(np.zeros(3), 1e-3))
    w.add("zero1", Constant([0.0], 1e-3))
    w.add("sum", Sum(N, 1e-3))
    for src, dst in (("wam.q", "gravity.q"), ("gravity.u", "sum.a"), ("zero4.y", "sum.b"),
                     ("sum.y", "wam.u"), ("zero4.y", "wam.tau_ext"),
                     ("zero3.y", "wam.F_ext"), ("zero1.y", "wam.f_res")):
        w.connect(src, dst)
    master = Master(w, 1e-3, record=["wam.q"])
    q = master.run_trial(duration)["wam.q"]
    master.close()
    return q


def test_full_gravity_compensation_holds_the_arm_still(fmus):
    held = held_arm(fmus, 1.0)
    assert np.abs(held - HOME).max() < 1e-6
    dropped = held_arm(fmus, 0.0)
    assert np.abs(dropped - HOME).max() > 0.1  # without compensation the arm falls
