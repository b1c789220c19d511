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
