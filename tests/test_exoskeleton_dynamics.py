"""The compiled Exoskeleton5DOF against an independent derivation of the same chain."""

import casadi as ca
import numpy as np
import pytest

from serial_chain_reference import Chain, worst_rhs_error

N = 5


@pytest.fixture(scope="module")
def chain(exo_dae):
    return Chain.from_dae(exo_dae)


def random_configurations(exo_dae, rng, count):
    lo = np.array([exo_dae.parameter(f"q_min[{i + 1}]").value for i in range(N)])
    hi = np.array([exo_dae.parameter(f"q_max[{i + 1}]").value for i in range(N)])
    return rng.uniform(lo, hi, size=(count, N))


def test_table1_parameters_in_si(exo_dae):
    value = lambda name: [exo_dae.parameter(f"{name}[{i + 1}]").value for i in range(N)]
    assert value("m_link") == pytest.approx([2.37123, 0.9926, 3.477, 0.618, 0.237])
    assert value("d_c") == pytest.approx([0.120, 0.145, 0.103, 0.032, 0.077])
    assert value("l") == pytest.approx([0.105, 0.290, 0.220, 0.057, 0.080])
    assert value("b_joint") == [0.0] * N


def test_rhs_matches_independent_derivation(exo, exo_dae, chain):
    rng = np.random.default_rng(1)
    assert worst_rhs_error(exo, chain, random_configurations(exo_dae, rng, 200), rng) <= 1e-9


def test_drive_inertia_adds_to_the_mass_matrix(exo, exo_dae, chain):
    j = np.array([0.05, 0.04, 0.03, 0.02, 0.01])
    p = exo.parameters(**{f"J_drive[{i + 1}]": j[i] for i in range(N)})
    q, qd = np.full(N, 0.3), np.array([0.5, -1.0, 1.0, 2.0, -0.5])
    u = np.array([1.0, -2.0, 0.5, 0.1, 0.2])
    expected_chain = Chain(**{**chain.__dict__, "j_drive": j})
    xdot = exo.rhs(0.0, np.r_[q, qd], np.r_[u, np.zeros(N)], p)
    np.testing.assert_allclose(xdot[N:], expected_chain.forward_dynamics(q, qd, u, np.zeros(N)),
                               rtol=1e-9, atol=1e-12)


def test_friction_parameter_enters_dynamics(exo, exo_dae, chain):
    b = np.array([0.5, 0.4, 0.3, 0.2, 0.1])
    p = exo.parameters(**{f"b_joint[{i + 1}]": b[i] for i in range(N)})
    with_friction = Chain(**{**chain.__dict__, "b": b})
    q, qd = np.full(N, 0.2), np.array([1.0, -2.0, 0.5, 1.5, -1.0])
    xdot = exo.rhs(0.0, np.r_[q, qd], np.zeros(2 * N), p)
    expected = with_friction.forward_dynamics(q, qd, np.zeros(N), np.zeros(N))
    np.testing.assert_allclose(xdot[N:], expected, rtol=1e-9, atol=1e-12)


class CompiledMassMatrix:
    """M(q), dM/dq and C(q, qd) qd of the compiled model, obtained from f alone."""

    def __init__(self, exo):
        x = ca.SX.sym("x", 2 * N)
        u = ca.SX.sym("u", 2 * N)
        p = exo.parameters()
        qdd = exo.f(0, x, u, p)[N:]
        inv_m = ca.jacobian(qdd, u[:N])  # qdd = M^-1 (u - ...), so d qdd / du = M^-1
        self.inv_m = ca.Function("inv_m", [x], [inv_m])
        self.d_inv_m = ca.Function("d_inv_m", [x], [ca.jacobian(ca.vec(inv_m), x[:N])])
        self.qdd_free = ca.Function("qdd", [x], [ca.substitute(qdd, u, ca.DM.zeros(2 * N))])

    def at(self, q, qd):
        x = np.r_[q, qd]
        M = np.linalg.inv(np.array(self.inv_m(x)))
        d_inv = np.array(self.d_inv_m(x))  # column k: d vec(M^-1) / d q_k
        dM = [-M @ d_inv[:, k].reshape(N, N, order="F") @ M for k in range(N)]
        velocity_term = -M @ (np.array(self.qdd_free(x)).ravel()
                              - np.array(self.qdd_free(np.r_[q, 0 * qd])).ravel())
        return M, dM, velocity_term


def test_mass_matrix_symmetric_positive_definite(exo, exo_dae, chain):
    compiled = CompiledMassMatrix(exo)
    rng = np.random.default_rng(2)
    for q in random_configurations(exo_dae, rng, 1000):
        M = np.linalg.inv(np.array(compiled.inv_m(np.r_[q, np.zeros(N)])))
        assert np.max(np.abs(M - M.T)) <= 1e-10 * np.max(np.abs(M))
        assert np.linalg.eigvalsh(0.5 * (M + M.T)).min() > 0
        np.testing.assert_allclose(M, chain.mass_matrix(q), rtol=1e-9, atol=1e-12)


def test_mdot_minus_2c_is_skew_symmetric(exo, exo_dae):
    """Property 3: with C from the Christoffel symbols of the compiled M(q), the compiled
    velocity torque equals C qd, and dM/dt - 2C is skew-symmetric."""
    compiled = CompiledMassMatrix(exo)
    rng = np.random.default_rng(3)
    for q in random_configurations(exo_dae, rng, 50):
        qd = rng.uniform(-3, 3, N)
        M, dM, velocity_term = compiled.at(q, qd)
        # C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k
        C = np.zeros((N, N))
        for i in range(N):
            for j in range(N):
                C[i, j] = 0.5 * sum((dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * qd[k]
                                    for k in range(N))
        np.testing.assert_allclose(C @ qd, velocity_term, rtol=1e-7, atol=1e-9)
        S = sum(dM[k] * qd[k] for k in range(N)) - 2 * C
        assert np.max(np.abs(S + S.T)) <= 1e-9 * np.max(np.abs(S))
        v = rng.normal(size=N)
        assert abs(v @ S @ v) <= 1e-9 * np.max(np.abs(S)) * (v @ v)


def test_energy_conserved_without_input_and_friction(exo, exo_dae, chain):
    x = ca.SX.sym("x", 2 * N)
    ode = {"x": x, "ode": exo.f(0, x, ca.DM.zeros(2 * N), exo.parameters())}
    grid = np.linspace(0, 5, 251)
    sim = ca.integrator("sim", "cvodes", ode, 0.0, grid,
                        {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 200000})
    q0 = np.array([0.6, 0.8, -0.4, 0.5, 0.3])
    qd0 = np.array([1.0, -1.0, 2.0, -1.5, 1.0])
    xs = np.array(sim(x0=np.r_[q0, qd0])["xf"]).T
    energies = np.array([chain.energy(s[:N], s[N:]) for s in xs])
    total = energies.sum(axis=1)
    scale = energies[:, 0].max()  # the energy that moves between kinetic and potential
    assert np.ptp(energies[:, 0]) > 0.1 * scale  # the arm really swings
    assert np.max(np.abs(total - total[0])) / scale <= 1e-7


def test_generic_chain_with_full_inertia_tensors():
    """SerialChain with random DH table, centres of mass, inertia products and gravity."""
    from cosim.causalize import causalize
    from cosim.modelica import library_path, load

    dae = load(library_path(), "SerialChain")
    ode = causalize(dae)
    n = dae.structural["n"]
    rng = np.random.default_rng(4)
    for trial in range(20):
        values = {}
        for name, lo, hi in (("dh_a", -0.5, 0.5), ("dh_d", -0.5, 0.5), ("dh_alpha", -3, 3),
                             ("dh_theta0", -3, 3), ("m", 0.5, 5), ("b", 0, 1), ("J_drive", 0, 0.2)):
            values.update({f"{name}[{i + 1}]": rng.uniform(lo, hi) for i in range(n)})
        for i in range(n):
            A = rng.normal(size=(3, 3))
            inertia = A @ A.T * 0.01 + 0.001 * np.eye(3)
            for (r, c), label in zip(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)),
                                     ("xx", "yy", "zz", "xy", "xz", "yz")):
                values[f"I{label}[{i + 1}]"] = inertia[r, c]
            for k in range(3):
                values[f"rc[{i + 1},{k + 1}]"] = rng.uniform(-0.3, 0.3)
        values.update({f"g[{k + 1}]": rng.uniform(-10, 10) for k in range(3)})
        p = ode.parameters(**values)
        chain = Chain.from_dae(dae, values)
        q, qd = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
        u, tau_ext = rng.uniform(-10, 10, n), rng.uniform(-5, 5, n)
        xdot = ode.rhs(0.0, np.r_[q, qd], np.r_[u, tau_ext], p)
        expected = np.r_[qd, chain.forward_dynamics(q, qd, u, tau_ext)]
        np.testing.assert_allclose(xdot, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
