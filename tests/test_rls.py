"""The online bio-impedance estimator of study B against known spring-dampers."""

import numpy as np
import pytest

from controllers.rls import ImpedanceRLS


def limb_force(b_e, k_e, dx, T):
    """f_e = b_e dx' + k_e dx with the derivative of the Tustin model (exactly consistent)."""
    f = np.zeros_like(dx)
    a1, a2 = 2 * b_e / T + k_e, k_e - 2 * b_e / T
    for k in range(1, len(dx)):
        f[k] = a1 * dx[k] + a2 * dx[k - 1] - f[k - 1]
    return f


def run(estimator, f, dx, T):
    out = []
    for k in range(len(dx)):
        y = estimator.update(k * T, {"f": np.array([f[k]]), "dx": np.array([dx[k]])})
        out.append((y["b_e"][0], y["k_e"][0], y["lambda"][0]))
    return np.array(out)


def test_identifies_a_spring_damper():
    T = 1e-3
    t = np.arange(0, 4, T)
    dx = 0.05 * np.sin(2 * np.pi * 0.8 * t) + 0.02 * np.sin(2 * np.pi * 2.3 * t)
    f = limb_force(12.0, 350.0, dx, T)
    est = run(ImpedanceRLS(T), f, dx, T)
    assert est[-1, 0] == pytest.approx(12.0, rel=1e-4)  # the prior P0 leaves a tiny bias
    assert est[-1, 1] == pytest.approx(350.0, rel=1e-4)


def test_adaptive_forgetting_tracks_a_change_of_the_limb():
    T = 1e-3
    t = np.arange(0, 8, T)
    dx = 0.05 * np.sin(2 * np.pi * 0.8 * t) + 0.02 * np.sin(2 * np.pi * 2.3 * t)
    half = len(t) // 2
    f = np.concatenate([limb_force(10.0, 300.0, dx[:half], T), np.zeros(len(t) - half)])
    f[half:] = limb_force(20.0, 360.0, dx, T)[half:]  # the limb stiffens at t = 4 s
    adaptive = run(ImpedanceRLS(T, sigma0=1e-3, lambda_min=0.98), f, dx, T)
    fixed = run(ImpedanceRLS(T, sigma0=np.inf), f, dx, T)  # lambda = 1: no forgetting
    after = half + 2000  # 2 s after the change
    assert adaptive[after, 1] == pytest.approx(360.0, rel=0.02)
    assert abs(fixed[after, 1] - 360.0) > 5 * abs(adaptive[after, 1] - 360.0)
    assert adaptive[half + 50:half + 500, 2].min() < 0.999 and fixed[:, 2].min() == 1.0


def test_reset_forgets_everything():
    est = ImpedanceRLS(1e-3)
    est.update(0.0, {"f": np.array([1.0]), "dx": np.array([0.01])})
    est.update(0.001, {"f": np.array([2.0]), "dx": np.array([0.02])})
    est.reset()
    assert est.impedance == (0.0, 0.0) and est.lam == 1.0


def test_interface_and_defaults():
    rls = ImpedanceRLS(0.01)
    assert rls.inputs == {"f": 1, "dx": 1} and rls.outputs == {"b_e": 1, "k_e": 1, "lambda": 1}
    assert (rls.sigma0, rls.lambda_min, rls.p0) == (1.0, 0.95, 1e8)
    assert ImpedanceRLS(0.01, axes=3).inputs == {"f": 3, "dx": 3}
    assert ImpedanceRLS(0.01, lambda_min=1.0).lambda_min == 1.0  # no forgetting is allowed
    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(ValueError, match=f"lambda_min must lie in \\(0, 1\\], not {bad}"):
            ImpedanceRLS(0.01, lambda_min=bad)


def test_one_update_by_hand():
    """The scalar RLS step with forgetting (Fortescue et al. 1981), written out:
    phi = (dx, dx_prev), S = lambda + phi P phi', K = P phi' / S, e = f + f_prev - phi theta,
    theta += K e, P = (P - K phi P) / lambda, lambda' = clip(1 - lambda e^2 / S / sigma0)."""
    p0, sigma0 = 10.0, 500.0
    rls = ImpedanceRLS(0.1, sigma0=sigma0, lambda_min=0.5, p0=p0, theta0=(1.0, -2.0))
    rls.update(0.0, {"f": np.array([3.0]), "dx": np.array([0.5])})  # only remembered
    out = rls.update(0.1, {"f": np.array([4.0]), "dx": np.array([0.2])})
    phi, theta, P = np.array([0.2, 0.5]), np.array([1.0, -2.0]), p0 * np.eye(2)
    S = 1.0 + phi @ P @ phi
    K = P @ phi / S
    e = 4.0 + 3.0 - phi @ theta
    theta = theta + K * e
    lam = np.clip(1 - e ** 2 / S / sigma0, 0.5, 1.0)
    assert lam < 1  # the forgetting acts
    a1, a2 = theta
    assert out["b_e"][0] == pytest.approx(0.1 * (a1 - a2) / 4, rel=1e-12)
    assert out["k_e"][0] == pytest.approx((a1 + a2) / 2, rel=1e-12)
    assert out["lambda"][0] == pytest.approx(lam, rel=1e-12)
    np.testing.assert_allclose(rls.P, P - np.outer(K, phi @ P), rtol=1e-12)


def test_three_axes_identify_one_isotropic_impedance():
    T = 1e-3
    t = np.arange(0, 3, T)
    dx = np.column_stack([0.03 * np.sin(2 * np.pi * f * t) for f in (0.7, 1.3, 2.9)])
    f = np.column_stack([limb_force(15.0, 400.0, dx[:, i], T) for i in range(3)])
    rls = ImpedanceRLS(T, sigma0=np.inf, lambda_min=1.0, axes=3)
    for k in range(len(t)):
        out = rls.update(k * T, {"f": f[k], "dx": dx[k]})
    # As for one axis (rel 1e-4): the prior theta0 = 0 of weight 1/p0 is not forgotten, and
    # b_e = T (a1 - a2) / 4 is a small difference of a1, a2 ~ 2 b_e / T = 3e4, which magnifies it.
    assert (out["b_e"][0], out["k_e"][0]) == pytest.approx((15.0, 400.0), rel=1e-4)


def test_at_rest_the_covariance_is_bounded_at_twice_p0():
    """The hand at rest (no excitation) while the force sensor is noisy: the prediction errors
    hold lambda at lambda_min, so P would grow as lambda^-k; covariance limiting caps its
    trace at 2 p0."""
    rls = ImpedanceRLS(0.01, sigma0=1e-6, lambda_min=0.9, p0=100.0)
    noise = np.random.default_rng(0).normal(size=300)
    for k in range(300):
        out = rls.update(k * 0.01, {"f": noise[k:k + 1], "dx": np.zeros(1)})
    assert out["lambda"][0] == 0.9
    assert np.trace(rls.P) == pytest.approx(200.0, rel=1e-12)
    assert np.all(np.linalg.eigvalsh(rls.P) > 0)


def test_instrumental_variables_remove_the_closed_loop_bias_of_least_squares():
    """A hand pushed by a known perturbation p and by the limb's own motor noise d: the
    measured limb force f = k x + b x' + d, and x moves with d (closed loop), so least squares
    is biased; with p as the instrument the estimate is the limb's."""
    T, fine, b_e, k_e, m = 0.01, 1e-4, 15.0, 400.0, 2.0
    t = np.arange(0, 60, fine)
    rng = np.random.default_rng(1)
    p = sum(2.0 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6.3)) for f in (2.1, 3.3, 4.7, 6.1, 7.9))
    d = sum(3.0 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6.3)) for f in (1.3, 2.7, 5.3, 9.1))
    x, v, force = np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t))
    for k in range(len(t) - 1):  # m x'' = p - f (semi-implicit Euler, fine step)
        force[k] = k_e * x[k] + b_e * v[k] + d[k]
        v[k + 1] = v[k] + fine * (p[k] - force[k]) / m
        x[k + 1] = x[k] + fine * v[k + 1]
    force[-1] = k_e * x[-1] + b_e * v[-1] + d[-1]
    every = int(round(T / fine))
    samples = [{"f": np.array([force[k]]), "dx": np.array([x[k]]), "z": np.array([p[k]])}
               for k in range(0, len(t), every)]
    plain, iv = ImpedanceRLS(T, sigma0=1e9, lambda_min=1.0), ImpedanceRLS(T, sigma0=1e9, lambda_min=1.0, instrument=True)
    for k, inputs in enumerate(samples):
        ls_out = plain.update(k * T, {"f": inputs["f"], "dx": inputs["dx"]})
        iv_out = iv.update(k * T, inputs)
    assert ls_out["b_e"][0] < 0.5 * b_e and ls_out["k_e"][0] < 0.97 * k_e  # biased by the noise
    assert iv_out["k_e"][0] == pytest.approx(k_e, rel=0.01)  # (Tustin at 100 Hz: 0.4 % low)
    assert iv_out["b_e"][0] == pytest.approx(b_e, rel=0.02)
