"""linearize_fmu: any ME FMU's (A, B, C, D), against the CasADi linearisation of the same
model (our exoskeleton) and a hand case (Dahlquist: x' = -k x)."""

from pathlib import Path

import numpy as np
import pytest

from cosim.analysis.fmu_linearize import LinearizationError, fmu_jacobians, linearize_fmu
from cosim.analysis.linearize import Linearizer, discretize

REFERENCE = Path(__file__).parent / "data" / "reference-fmus"
N = 5


def relative(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("method", ["directional", "differences"])
def test_our_arm_matches_its_casadi_linearisation(fmus, exo, version, method):
    """Every entry of the discrete-time system at the 1 ms communication step, <= 1e-7
    relative (measured: round-off for AD, ~1e-9 for differences)."""
    rng = np.random.default_rng(7)
    x = np.r_[rng.uniform(-0.5, 0.5, N), rng.uniform(-1, 1, N)]
    u = rng.uniform(-3, 3, 2 * N)
    inputs = [f"u[{i + 1}]" for i in range(N)] + [f"tau_ext[{i + 1}]" for i in range(N)]
    ours = linearize_fmu(fmus[("Exoskeleton5DOF", version)].path, inputs, exo.output_names,
                         x=x, u=u, method=method)
    assert ours.linearization["method"] == ("directional derivatives" if method == "directional"
                                            else "central differences")
    theirs = Linearizer(exo).linearize(x, u)
    d_ours, d_theirs = discretize(ours, 1e-3), discretize(theirs, 1e-3)
    for name in "ABCD":
        assert relative(getattr(d_ours, name), getattr(d_theirs, name)) <= 1e-7, name


def test_a_foreign_fmu_without_directional_derivatives_by_differences():
    for version in (2, 3):
        A, B, C, D, info = fmu_jacobians(REFERENCE / f"fmi{version}" / "Dahlquist.fmu", [], ["x"])
        assert info["method"] == "central differences" and B.shape == (1, 0)
        np.testing.assert_allclose(A, [[-1.0]], rtol=1e-9)  # x' = -k x, k = 1
        np.testing.assert_allclose(C, [[1.0]], rtol=1e-9)
    with pytest.raises(LinearizationError, match="cannot represent a system without inputs"):
        linearize_fmu(REFERENCE / "fmi2" / "Dahlquist.fmu", [], ["x"])
    with pytest.raises(LinearizationError, match="does not provide directional derivatives"):
        linearize_fmu(REFERENCE / "fmi2" / "Dahlquist.fmu", [], ["x"], method="directional")
    with pytest.raises(LinearizationError, match="has no variable 'y'"):
        linearize_fmu(REFERENCE / "fmi2" / "Dahlquist.fmu", [], ["y"])


def in_output_coordinates(sys):
    """The same system with the outputs as states (C square and invertible): comparable
    entry by entry with a model whose states are those outputs."""
    T = np.asarray(sys.C)
    A = T @ sys.A @ np.linalg.inv(T)
    return A, T @ sys.B, np.eye(len(T)), sys.D


@pytest.mark.parametrize("version", [2, 3])
def test_our_arm_through_co_simulation_matches_casadi(fmus, exo, version):
    """The CS interface alone (impulse responses + ERA) at the 1 ms step, at rest with the
    gravity-holding torque: every entry of the discrete system (in the q, qd coordinates)
    <= 1e-7 relative to the CasADi linearisation's ZOH (measured ~1e-9)."""
    p = exo.parameters()
    x0 = np.array(exo.x0(p)).ravel()
    lin = Linearizer(exo)
    _, B, _, _ = lin.matrices(x0, np.zeros(2 * N))
    u0 = np.zeros(2 * N)
    u0[:N] = -np.linalg.solve(B[N:, :N], exo.rhs(0.0, x0, u0, p)[N:])
    outputs = [f"q[{i + 1}]" for i in range(N)] + [f"qd[{i + 1}]" for i in range(N)]
    ours = linearize_fmu(fmus[("Exoskeleton5DOF", version)].path, "u[1:5]", outputs,
                         u=u0[:N], interface="cs", step=1e-3)
    assert ours.dt == 1e-3 and ours.nstates == 2 * N
    assert ours.linearization["method"].startswith("impulse responses")
    theirs = discretize(lin.linearize(x0, u0), 1e-3)
    assert relative(theirs.C[:2 * N], np.eye(2 * N)) == 0.0  # its states are q, qd
    expected = (theirs.A, theirs.B[:, :N], np.eye(2 * N), theirs.D[:2 * N, :N])
    for name, a, b in zip("ABCD", in_output_coordinates(ours), expected):
        assert np.max(np.abs(a - b)) <= 1e-7 * max(np.max(np.abs(b)), 1e-3), name


def test_a_co_simulation_only_fmu_from_another_exporter(python_plant):
    """pythonfmu's plant has no ME interface: 'auto' linearises it through CS; against the
    exact sampled model of its damped inertia (J = 0.05, c = 0.5)."""
    import control

    ours = linearize_fmu(python_plant, "torque_1", ["angle_1", "rate_1"], step=1e-3, samples=60)
    J, c = 0.05, 0.5
    exact = control.c2d(control.ss([[0, 1], [0, -c / J]], [[0], [1 / J]], np.eye(2), 0), 1e-3)
    for name, a, b in zip("ABCD", in_output_coordinates(ours), (exact.A, exact.B, exact.C, exact.D)):
        assert np.max(np.abs(a - b)) <= 1e-6 * max(np.max(np.abs(b)), 1e-3), name
    with pytest.raises(LinearizationError, match="give step="):
        linearize_fmu(python_plant, "torque_1", "angle_1")
    with pytest.raises(LinearizationError, match="state after initialisation"):
        linearize_fmu(python_plant, "torque_1", "angle_1", x=[0.0, 0.0], step=1e-3)
    with pytest.raises(LinearizationError, match="has no variable|no variable"):
        linearize_fmu(python_plant, "torque_9", "angle_1", step=1e-3)


def test_eras_order_stops_at_the_largest_drop_not_at_an_embedded_solvers_floor():
    """Hand-made Hankel singular values: two modes above a floor at 1e-5 (an embedded
    solver's error) give order 2; modes down to 1e-3 then round-off give 3; a drop below
    tol counts; all above tol keeps all."""
    from cosim.analysis.impulse_response import numerical_order

    assert numerical_order(np.array([1.0, 0.5, 2e-5, 1.9e-5, 1.2e-5, 1e-6, 1e-7])) == 2
    assert numerical_order(np.array([1.0, 0.1, 1e-3, 1e-12, 1e-13])) == 3
    assert numerical_order(np.array([1.0, 1e-2, 1e-4, 1e-7]), tol=1e-5) == 3
    assert numerical_order(np.array([2.0, 1.0])) == 2 and numerical_order(np.zeros(3)) == 0
