"""Norm-optimal ILC (cosim.analysis.norm_optimal, controllers.norm_optimal) against dense
lifted references and hand-derived cases, and study A with the designed law."""

import control
import numpy as np
import pytest

from cosim.analysis.norm_optimal import design, lifted_matrix

RNG = np.random.default_rng(7)


def _random_system(n, m, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.9 / np.abs(np.linalg.eigvals(A)).max()
    return control.ss(A, rng.standard_normal((n, m)), rng.standard_normal((m, n)), np.zeros((m, m)), 0.01)


def _shifted_error(e, shift):
    out = np.zeros_like(e)
    out[:len(e) - shift] = e[shift:]
    return out


@pytest.mark.parametrize("n, m", [(3, 1), (6, 2)])
def test_update_equals_the_dense_lifted_solution(n, m):
    """(G'QG + S + R) du = G'Q e - R u at N = 60, SISO and MIMO, to 1e-9."""
    G, N = _random_system(n, m, n), 60
    Q, S, R = np.diag(RNG.uniform(1, 2, m)), 0.1 * np.eye(m), 0.01 * np.eye(m)
    d = design(G, N, Q=Q, S=S, R=R)
    e, u = RNG.standard_normal((N, m)), RNG.standard_normal((N, m))
    lifted = lifted_matrix(d.system, N)
    Qb, Sb, Rb = (np.kron(np.eye(N), W) for W in (Q, S, R))
    Qb[-m:, -m:] = 0  # the last input reaches the output only after the trial
    dense = np.linalg.solve(lifted.T @ Qb @ lifted + Sb + Rb,
                            lifted.T @ Qb @ _shifted_error(e, d.shift).ravel() - Rb @ u.ravel())
    np.testing.assert_allclose(d.update(e, u).ravel(), dense, atol=1e-9 * np.abs(dense).max())


def test_time_varying_model_equals_its_dense_lifted_solution():
    """An LTV model (A_t, B_t, C_t) against its dense lifted matrix built sample by sample."""
    N, n = 40, 3
    A = np.array([0.9 * np.eye(n) + 0.05 * RNG.standard_normal((n, n)) for _ in range(N + 1)])
    B = RNG.standard_normal((N + 1, n, 1))
    C = RNG.standard_normal((N + 1, 1, n))
    D = np.zeros((N + 1, 1, 1))
    d = design((A, B, C, D), N, Q=1.0, S=0.05, dt=0.01)
    lifted = np.zeros((N, N))  # y(t + 1) from u(j), j <= t
    for t in range(N):
        for j in range(t + 1):
            phi = np.eye(n)
            for s in range(t, j, -1):
                phi = phi @ A[s]
            lifted[t, j] = (C[t + 1] @ phi @ B[j])[0, 0]
    e = RNG.standard_normal((N, 1))
    lifted[-1] = 0  # y(N) is after the trial: no weight
    dense = np.linalg.solve(lifted.T @ lifted + 0.05 * np.eye(N), lifted.T @ _shifted_error(e, 1)[:, 0])
    np.testing.assert_allclose(d.update(e)[:, 0], dense, atol=1e-9 * np.abs(dense).max())
    same = design((np.repeat(A[:1], N + 1, 0), np.repeat(B[:1], N + 1, 0),
                   np.repeat(C[:1], N + 1, 0), D), N, Q=1.0, S=0.05, dt=0.01)
    lti = design(control.ss(A[0], B[0], C[0], D[0], 0.01), N, Q=1.0, S=0.05)
    np.testing.assert_allclose(same.update(e), lti.update(e), rtol=1e-10, atol=1e-12)


def test_contraction_is_the_closed_form_on_the_model():
    """With Q = q I, S = s I, R = 0 the error operator is s (q G G' + s)^-1: its largest
    eigenvalue is s / (q sigma_min(G)^2 + s), and every trial lowers the error norm."""
    G, N = _random_system(4, 1, 11), 50
    d = design(G, N, Q=2.0, S=0.3)
    sigma = np.linalg.svd(lifted_matrix(d.system, N)[:N - 1, :N - 1], compute_uv=False)
    assert d.contraction() == pytest.approx(0.3 / (2.0 * sigma.min() ** 2 + 0.3), rel=1e-9)
    norms = d.predict(RNG.standard_normal((N, 1)), 8)
    assert np.all(np.diff(norms) < 0)


def test_robust_factor_of_a_first_order_plant_by_hand():
    """G = b z^-1 / (1 - a z^-1): mu = q|G|^2 / (q|G|^2 + s), factor |1 - mu| + delta mu,
    below 1 for every delta < 1."""
    a, b, dt = 0.9, 0.1, 0.01
    G = control.tf([b], [1, -a], dt)
    d = design(G, 100, Q=1.0, S=0.01)
    f = np.array([0.1, 1.0, 10.0])
    z = np.exp(2j * np.pi * f * dt)
    g2 = np.abs(b / (z - a)) ** 2
    mu = g2 / (g2 + 0.01)
    np.testing.assert_allclose(d.robust_factor(0.4, f), 1 - mu + 0.4 * mu, rtol=1e-12)
    assert np.all(d.robust_factor(0.99, f) < 1) and np.all(d.robust_factor(1.2, f) > 1)


def test_design_refuses_what_it_cannot_solve():
    with pytest.raises(ValueError, match="discrete-time"):
        design(control.tf([1], [1, 1]), 10)
    with pytest.raises(ValueError, match="positive definite"):
        design(control.tf([1], [1, -0.5], 0.1), 10, S=0.0)
    with pytest.raises(ValueError, match="samples; 12 are needed"):
        design((np.zeros((5, 1, 1)), np.ones((5, 1, 1)), np.ones((5, 1, 1)), np.zeros((5, 1, 1))),
               11, shift=1, dt=0.1)


def test_study_a_norm_optimal_short_run():
    """Study A, 2 s trials: the designed law lowers the error norm at every iteration, by
    two orders of magnitude in five; its forecast from trial 1 (linear: it cannot see the
    first trial's large-error nonlinearity) comes within 20 % as the error shrinks."""
    from dataclasses import replace

    from studies import exo_nilc as ex

    config = replace(ex.StudyConfig(duration=2.0, iterations=5), controllers=["norm-optimal"])
    run = ex.run_controller(config, "norm-optimal")
    predicted, cosimulated = (np.array(run[k]) for k in ("predicted_error_norm", "cosimulated_error_norm"))
    assert np.all(np.diff(cosimulated) < 0) and cosimulated[-1] < 0.01 * cosimulated[0]
    assert abs(predicted[-1] / cosimulated[-1] - 1) <= 0.2


@pytest.mark.slow
def test_study_a_norm_optimal_meets_the_targets():
    """Aligned start, the paper's spasm, 20 iterations of 20 s: RMS <= 1e-3 rad on every
    joint by iteration 10 and below the paper's laws' best iteration; monotonic; forecast
    within 20 %."""
    from dataclasses import replace

    from studies import exo_nilc as ex

    config = ex.StudyConfig()
    runs = {k: ex.run_controller(replace(config, controllers=[k]), k) for k in ex.CONTROLLERS}
    designed = runs["norm-optimal"]
    rms = np.array(designed["rms_error"])
    assert np.all(rms[9] <= 1e-3) and all(designed["monotonic"])
    paper_best = np.minimum(*(np.array(runs[k]["rms_error"]).min(axis=0) for k in ("nilc", "ilc")))
    assert np.all(rms.min(axis=0) <= paper_best)
    ratio = np.array(designed["predicted_error_norm"]) / np.array(designed["cosimulated_error_norm"])
    assert np.all(np.abs(ratio - 1) <= 0.2)


def test_lead_50_law_on_a_pure_delay_plant_converges_in_one_iteration():
    """P = z^-50 and u_{k+1}(t) = u_k(t) + e_k(t + 50): the analysis says T = 0 (rho and
    sigma_max 0), and co-simulated through the master the second trial tracks exactly
    wherever the input can reach (after the first 50 samples)."""
    from controllers import PIDILC
    from cosim.analysis.ilc import analyze
    from cosim.blocks import Block, Constant, Table
    from cosim.master import Master, Wiring

    h, lead, T = 1e-3, 50, 0.3
    P = control.tf([1], [1] + [0] * lead, h)
    verdict = analyze(P, control.tf([1], [1], h), horizon=round(T / h) + 1, shift=lead)
    assert verdict.spectral_radius == 0 and verdict.lifted_sigma_max == 0

    class Delay(Block):
        """y(t) = u(t - 50 h): 49 samples in the line, and one more because a block without
        feedthrough sees its input of the previous step."""

        def __init__(self):
            super().__init__(inputs={"u": 1}, outputs={"y": 1}, sample_time=h, feedthrough=False)

        def reset(self):
            self.line = np.zeros(lead - 1)

        def update(self, t, inputs):
            y, self.line = self.line[:1].copy(), np.r_[self.line[1:], inputs["u"]]
            return {"y": y}

    times = h * np.arange(round(T / h) + 1)
    w = Wiring()
    w.add("ref", Table(times, np.sin(20 * times)[:, None], h))
    w.add("zero", Constant(np.zeros(1), h))
    w.add("plant", Delay())
    w.add("ilc", PIDILC(1.0, 0.0, 0.0, h, T, form="previous", shift=lead))
    for src, dst in [("ref.y", "ilc.q_d"), ("zero.y", "ilc.qd_d"), ("plant.y", "ilc.q"),
                     ("zero.y", "ilc.qd"), ("ilc.u", "plant.u")]:
        w.connect(src, dst)
    master = Master(w, h, record=["ref.y", "plant.y"], progress=False)
    first, second = (master.run_trial(T) for _ in range(2))
    assert np.abs(first["ref.y"] - first["plant.y"])[lead:].max() > 0.5
    assert np.abs(second["ref.y"] - second["plant.y"])[lead + 1:].max() < 1e-12
