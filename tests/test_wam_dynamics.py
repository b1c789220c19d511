"""The compiled WAM4DOF against the independent serial-chain derivation and the published data."""

import numpy as np
import pytest

from cosim.causalize import causalize
from cosim.modelica import library_path, load
from serial_chain_reference import Chain, input_vector, worst_rhs_error

N = 4


@pytest.fixture(scope="module")
def wam_dae():
    return load(library_path(), "WAM4DOF")


def test_published_parameters(wam_dae):
    value = lambda name: [wam_dae.parameter(f"{name}[{i + 1}]").value for i in range(N)]
    assert value("m") == pytest.approx([10.7677, 3.8749, 1.8023, 1.0651])
    assert value("dh_d") == pytest.approx([0, 0, 0.55, 0])
    assert value("dh_a") == pytest.approx([0, 0, 0.045, -0.045])
    assert wam_dae.parameter("Ixy[3]").value == pytest.approx(-0.00249612)
    assert value("tau_max") == pytest.approx([25, 20, 15, 15])


def test_rhs_matches_independent_derivation(wam_dae):
    ode = causalize(wam_dae)
    chain = Chain.from_dae(wam_dae)
    lo = [wam_dae.parameter(f"q_min[{i + 1}]").value for i in range(N)]
    hi = [wam_dae.parameter(f"q_max[{i + 1}]").value for i in range(N)]
    rng = np.random.default_rng(7)
    configurations = rng.uniform(lo, hi, (200, N))
    assert worst_rhs_error(ode, chain, configurations, rng, rate=2.0, torque=15.0, external=3.0) <= 1e-9
    assert all(np.linalg.eigvalsh(chain.mass_matrix(q)).min() > 0 for q in configurations)


def test_gravity_at_home_posture(wam_dae):
    """Holding torque at the published home posture: the arm folded, mostly joint 2."""
    ode = causalize(wam_dae)
    chain = Chain.from_dae(wam_dae)
    home = np.array([0, -1.96, 0, 3.15])
    gravity = chain.bias_torques(home, np.zeros(N))
    xdot = ode.rhs(0.0, np.r_[home, np.zeros(N)], input_vector(ode, u=gravity), ode.parameters())
    np.testing.assert_allclose(xdot[N:], 0.0, atol=1e-9)  # gravity exactly compensated
    # The holding torque at home, stated in docs/models.md: (0, 10.42, -0.0002, -1.231) N m.
    np.testing.assert_allclose(gravity, [0.0, 10.4202, -0.0002, -1.2310], atol=5e-5)


def test_end_effector_kinematics_and_force(wam_dae):
    """p, v = J qd and the hand force through J' against the reference Jacobian."""
    ode = causalize(wam_dae)
    chain = Chain.from_dae(wam_dae)
    tool = np.array([0.0, 0.0, 0.36])
    rng = np.random.default_rng(8)
    p = ode.parameters()
    y_index = {name: k for k, name in enumerate(ode.output_names)}
    for _ in range(50):
        q, qd = rng.uniform(-1.5, 1.5, N), rng.uniform(-1, 1, N)
        u, force = rng.uniform(-10, 10, N), rng.uniform(-20, 20, 3)
        inputs = input_vector(ode, u=u, F_ext=force)
        y = np.asarray(ode.g(0.0, np.r_[q, qd], inputs, p)).ravel()
        point, J = chain.tool_jacobian(q, tool)
        np.testing.assert_allclose(y[[y_index[f"p[{k}]"] for k in (1, 2, 3)]], point, atol=1e-12)
        np.testing.assert_allclose(y[[y_index[f"v[{k}]"] for k in (1, 2, 3)]], J @ qd, atol=1e-12)
        xdot = ode.rhs(0.0, np.r_[q, qd], inputs, p)
        expected = chain.forward_dynamics(q, qd, u + J.T @ force, np.zeros(N))
        np.testing.assert_allclose(xdot[N:], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # At the home posture the tool point is where the published geometry puts it.
    home_point, _ = chain.tool_jacobian(np.array([0, -1.96, 0, 3.15]), tool)
    assert np.linalg.norm(home_point) < 0.55  # folded: well inside the 0.55 + 0.36 m reach
