"""cosim.analysis: linearisation against the FMU, ILC convergence against hand-computed cases
and against the co-simulation."""

from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.signal import butter, freqz

from cosim.analysis.ilc import analyze, markov, q_filter, relative_degree, shifted
from cosim.analysis.linearize import Linearizer, discretize, joint
from cosim.blocks import Table
from cosim.causalize import causalize
from cosim.export import build
from cosim.master import Master, Wiring
from cosim.modelica import load
from cosim.plant import Plant
from controllers import PIDILC
from fmu_driver import Driver

MODELS = Path(__file__).parent / "models"


def first_order(a, b):
    return control.tf([b], [1, -a], 1.0)


@pytest.mark.parametrize("a, b, gamma, rho, sup, monotonic, asymptotic", [
    (0.5, 0.5, 1.0, 0.5, 2 / 3, True, True),      # T(z) = 0.5 (z - 1) / (z - 0.5)
    (0.9, 1.0, 0.5, 0.5, 4.0, False, True),       # |T(1)| = |1 - 0.5 / 0.1| = 4
    (0.5, 1.0, 2.5, 1.5, None, False, False),     # |1 - gamma b| = 1.5: diverges
])
def test_first_order_p_type_by_hand(a, b, gamma, rho, sup, monotonic, asymptotic):
    """P = b / (z - a), learning u_{k+1}(t) = u_k(t) + gamma e_k(t + 1)."""
    P = first_order(a, b)
    result = analyze(P, control.tf([gamma], [1], 1.0), horizon=2000)
    assert result.shift == 1
    assert result.spectral_radius == pytest.approx(rho, rel=1e-12)  # |1 - gamma b|
    if sup is not None:
        assert result.freq_sup == pytest.approx(sup, rel=1e-6)
        assert 0.95 * sup <= result.lifted_sigma_max <= sup * (1 + 1e-9)
    assert result.monotonic is monotonic and result.asymptotic is asymptotic


def test_lifted_operator_equals_the_dense_matrix():
    a, b, gamma, n = 0.9, 1.0, 0.5, 60
    result = analyze(first_order(a, b), control.tf([gamma], [1], 1.0), horizon=n)
    t = np.r_[1 - gamma * b, -gamma * b * a ** np.arange(1, n)]  # Markov parameters by hand
    dense = np.array([[t[i - j] if i >= j else 0.0 for j in range(n)] for i in range(n)])
    np.testing.assert_allclose(result._T[:, 0, 0], t, rtol=1e-12, atol=1e-15)
    assert result.lifted_sigma_max == pytest.approx(np.linalg.svd(dense, compute_uv=False)[0], rel=1e-8)
    e1 = np.random.default_rng(0).normal(size=n)
    # The law learns from e(t + 1): the first sample, which no input reaches, stays.
    reached = dense[:n - 1, :n - 1]
    expected = [np.hypot(e1[0], np.linalg.norm(np.linalg.matrix_power(reached, k) @ e1[1:]))
                for k in range(8)]
    np.testing.assert_allclose(result.predict(e1, 8), expected, rtol=1e-9)
    # Asymptotic, not monotonic: a large transient growth before the decay.
    assert max(expected) > 3 * expected[0]


def test_lifted_sigma_max_of_a_coupled_non_symmetric_mimo_law_equals_the_dense_svd():
    """A 2x2 plant with cross-coupling in A, B and C and a non-symmetric learning gain: the
    lifted operator's blocks T_0 = I - L C B, T_k = -L C A^k B (shift 1) written out densely,
    against the power iteration (which applies T and its adjoint without forming them)."""
    A = np.array([[0.8, 0.3], [-0.1, 0.6]])
    B = np.array([[1.0, 0.5], [0.0, 1.0]])
    C = np.array([[1.0, 0.0], [0.4, 1.0]])
    gain = np.array([[0.3, 0.1], [0.0, 0.2]])
    n, dt = 40, 0.01
    result = analyze(control.ss(A, B, C, np.zeros((2, 2)), dt), control.ss([], [], [], gain, dt),
                     horizon=n)
    assert result.shift == 1
    blocks = [np.eye(2) - gain @ C @ B] + [-gain @ C @ np.linalg.matrix_power(A, k) @ B
                                           for k in range(1, n)]
    dense = np.zeros((2 * n, 2 * n))
    for i in range(n):
        for j in range(i + 1):
            dense[2 * i:2 * i + 2, 2 * j:2 * j + 2] = blocks[i - j]
    assert not np.allclose(dense, dense.T)
    assert result.lifted_sigma_max == pytest.approx(np.linalg.svd(dense, compute_uv=False)[0], rel=1e-6)
    e = np.random.default_rng(1).normal(size=(n, 2))
    np.testing.assert_allclose(result.apply(e).ravel(), dense @ e.ravel(), rtol=1e-10, atol=1e-12)
    # The error itself follows I - P_s L (not I - L P_s: they do not commute), from its
    # second sample (the law learns from e(t + 1)).
    error_blocks = [np.eye(2) - C @ B @ gain] + [-C @ np.linalg.matrix_power(A, k) @ B @ gain
                                                 for k in range(1, n - 1)]
    on_error = np.zeros((2 * (n - 1), 2 * (n - 1)))
    for i in range(n - 1):
        for j in range(i + 1):
            on_error[2 * i:2 * i + 2, 2 * j:2 * j + 2] = error_blocks[i - j]
    expected = [np.hypot(np.linalg.norm(e[0]), np.linalg.norm(np.linalg.matrix_power(on_error, k) @ e[1:].ravel()))
                for k in range(4)]
    np.testing.assert_allclose(result.predict(e, 4), expected, rtol=1e-9)
    # Frequency response by hand: T(z) = I - L z C (zI - A)^-1 B, its largest singular value.
    z = np.exp(2j * np.pi * result.frequencies_hz * dt)
    by_hand = [np.linalg.svd(np.eye(2) - gain @ (zk * C @ np.linalg.solve(zk * np.eye(2) - A, B)),
                             compute_uv=False)[0] for zk in z]
    np.testing.assert_allclose(result.gain, by_hand, rtol=1e-9)
    assert result.frequencies_hz[-1] == pytest.approx(0.5 / dt) and result.freq_sup == pytest.approx(max(by_hand), rel=1e-12)


def test_failing_band_and_restoring_q_filter():
    # T(1) = 1 - 1.2 / 1.5 = 0.2, T(-1) = 1 - 1.2 / 0.5 = -1.4: fails at high frequency only.
    P = first_order(-0.5, 1.0)
    result = analyze(P, control.tf([1.2], [1], 1.0), horizon=500)
    (low, high), = result.failing_band_hz
    assert high == pytest.approx(0.5) and 0.1 < low < 0.5
    assert result.freq_sup == pytest.approx(1.4, rel=1e-6)
    assert result.q_cutoff_hz is not None and result.q_cutoff_hz <= low
    # A law failing at zero frequency cannot be rescued by a low-pass Q.
    assert analyze(first_order(0.9, 1.0), control.tf([0.5], [1], 1.0), horizon=100).q_cutoff_hz is None


def test_restoring_cutoff_is_the_largest_on_its_grid_that_brings_qt_below_one():
    """Checked with scipy.signal.freqz apart from the analysis: the zero-phase Q of that cut-off
    (|Q|^2) times |T| stays below 1 everywhere, and the next cut-off up (x 1.25) does not."""
    dt = 0.01
    P = control.tf([1.0], [1, 0.5], dt)
    result = analyze(P, control.tf([1.2], [1], dt), horizon=500)
    fc, f = result.q_cutoff_hz, result.frequencies_hz

    def worst(cutoff):
        w, H = freqz(*butter(2, min(cutoff, 0.49 / dt), fs=1 / dt), worN=f, fs=1 / dt)
        return np.max(np.abs(H) ** 2 * result.gain)

    assert worst(fc) < 1.0 <= worst(1.25 * fc)


def resonant_law(horizon=400, zeta=0.02):
    """P: a 2 Hz oscillator with damping ratio zeta sampled at 10 ms; L = 0.1. |T| = |1 - L z P|
    exceeds 1 in a band from just below the resonance to just below Nyquist."""
    w = 2 * np.pi * 2.0
    P = discretize(control.ss(control.tf([w * w], [1, 2 * zeta * w, w * w])), 0.01)
    return P, analyze(P, control.tf([0.1], [1], 0.01), horizon=horizon)


def dense_lifted(h):
    """The block lower-triangular Toeplitz matrix of Markov parameters h (n, p, m)."""
    n, p, m = h.shape
    dense = np.zeros((n * p, n * m))
    for k in range(n):  # the k-th block diagonal
        for i in range(k, n):
            dense[i * p:(i + 1) * p, (i - k) * m:(i - k + 1) * m] = h[k]
    return dense


def test_restoring_cutoff_search_steps_below_the_first_failing_frequency():
    """At the resonance |T| rises to 2.8 right after it first crosses 1, so a Q cut at the first
    failing frequency (|Q|^2 = 1/2 there) is not enough: the search must step down."""
    P, result = resonant_law()
    f, gain = result.frequencies_hz, result.gain
    first_failing = f[np.argmax(gain >= 1.0)]
    fc = result.q_cutoff_hz
    assert fc is not None and fc < first_failing / 1.2

    def worst(cutoff):  # sup |Q|^2 |T| with scipy's own frequency response of the Butterworth
        w, H = freqz(*butter(2, cutoff, fs=100.0), worN=f, fs=100.0)
        return np.max(np.abs(H) ** 2 * gain)

    assert worst(fc) < 1.0 <= worst(1.25 * fc)


def test_failing_band_edges_are_the_last_failing_grid_points():
    """The band ends inside the grid (below Nyquist): its edges fail, their neighbours do not."""
    _, result = resonant_law()
    f, gain = result.frequencies_hz, result.gain
    (low, high), = result.failing_band_hz
    i, j = np.searchsorted(f, low), np.searchsorted(f, high)
    assert f[i] == low and f[j] == high and j < len(f) - 1
    assert gain[i] >= 1.0 and gain[j] >= 1.0 and gain[i - 1] < 1.0 and gain[j + 1] < 1.0
    assert np.all(gain[i:j + 1] >= 1.0)


def test_freq_sup_finds_the_top_of_a_sharp_resonance():
    """The peak of |T| for a zeta = 0.02 resonance, found by a bounded scalar search on T(z)
    written by hand (apart from the analysis): freq_sup equals it to 1e-9, where the grid
    maximum alone is 0.3 % low (spacing 12 mHz near 2 Hz against a half-width of 40 mHz)."""
    P, result = resonant_law()
    Pz = control.tf(P)

    def minus_gain(f):
        z = np.exp(2j * np.pi * f * 0.01)
        return -abs(1 - 0.1 * z * Pz(z))

    f_peak = result.frequencies_hz[np.argmax(result.gain)]
    true_peak = -minimize_scalar(minus_gain, bounds=(f_peak - 0.1, f_peak + 0.1), method="bounded",
                                 options={"xatol": 1e-9}).fun
    assert result.freq_sup == pytest.approx(true_peak, rel=1e-9)
    assert result.gain.max() < true_peak * (1 - 1e-3)  # what the refinement adds
    assert result.lifted_sigma_max <= result.freq_sup  # a finite trial never exceeds the sup


def test_lifted_sigma_max_of_a_resonant_law_equals_the_dense_svd():
    """Close top singular values (a long trial of a sharp resonance): the Lanczos result equals
    the dense SVD to 1e-9, where a power iteration stalls about 1e-4 short."""
    _, result = resonant_law(horizon=800)
    dense = dense_lifted(result._T)
    assert result.lifted_sigma_max == pytest.approx(np.linalg.svd(dense, compute_uv=False)[0], rel=1e-9)


def test_a_law_that_learns_nothing_never_converges():
    """L = 0: T = I. The error repeats exactly: rho = sigma = sup = 1, neither verdict holds,
    the whole range fails, and no Q can help (it fails at zero frequency)."""
    result = analyze(first_order(0.5, 1.0), control.tf([0.0], [1], 1.0), horizon=50)
    for value in (result.spectral_radius, result.lifted_sigma_max, result.freq_sup):
        assert value == pytest.approx(1.0, rel=1e-12)
    assert not result.asymptotic and not result.monotonic
    assert result.failing_band_hz == [(0.0, 0.5)] and result.q_cutoff_hz is None
    assert result.verdict.startswith("does not converge")


def test_an_exact_inverse_law_removes_the_error_in_one_trial():
    """P = 2 z^-1, L = 1/2 with the one-sample lead: T = 0, the second trial has no error."""
    result = analyze(control.tf([2.0], [1, 0], 1.0), control.tf([0.5], [1], 1.0), horizon=50)
    assert result.spectral_radius == result.lifted_sigma_max == result.freq_sup == 0.0
    assert result.monotonic and result.failing_band_hz == [] and result.q_cutoff_hz is None
    e1 = np.random.default_rng(2).normal(size=50)
    # Only the first sample, which no input reaches, is left.
    np.testing.assert_allclose(result.predict(e1, 3), [np.linalg.norm(e1), abs(e1[0]), abs(e1[0])],
                               rtol=1e-12)


def test_small_gains_are_measured_to_relative_precision():
    """A scaled-down coupled 2x2 law (Q = 1e-4 I): sigma_max scales with it exactly."""
    A = np.array([[0.8, 0.3], [-0.1, 0.6]])
    P = control.ss(A, np.eye(2), np.array([[1.0, 0.0], [0.4, 1.0]]), np.zeros((2, 2)), 0.01)
    L = control.ss([], [], [], np.array([[0.3, 0.1], [0.0, 0.2]]), 0.01)
    full = analyze(P, L, horizon=40)
    small = analyze(P, L, Q=control.ss([], [], [], 1e-4 * np.eye(2), 0.01), horizon=40)
    sigma = np.linalg.svd(dense_lifted(full._T), compute_uv=False)[0]
    assert small.lifted_sigma_max == pytest.approx(1e-4 * sigma, rel=1e-9)
    assert full.lifted_sigma_max == pytest.approx(sigma, rel=1e-9)


def test_siso_response_is_the_complex_frequency_response_from_zero_to_nyquist():
    result = analyze(first_order(0.5, 0.5), control.tf([1.0], [1], 1.0), horizon=100)
    f = result.frequencies_hz
    assert f[0] == 0.0 and f[-1] == 0.5 and np.all(np.diff(f) > 0)
    z = np.exp(2j * np.pi * f)
    np.testing.assert_allclose(result.response, 1 - 0.5 * z / (z - 0.5), rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(result.gain, np.abs(result.response), rtol=1e-12)


def test_a_given_shift_is_used_not_the_relative_degree():
    """shift=0 on a relative-degree-1 plant: T_0 = 1 - L h_0 = 1 (h_0 = 0), so rho = 1."""
    result = analyze(first_order(0.5, 1.0), control.tf([0.5], [1], 1.0), horizon=100, shift=0)
    assert result.shift == 0 and result.spectral_radius == pytest.approx(1.0, rel=1e-12)
    assert not result.asymptotic


def test_q_filter_enters_the_error_operator_as_q_times_t():
    P, L = first_order(0.9, 1.0), control.tf([0.5], [1], 1.0)
    plain, Q = analyze(P, L, horizon=200), q_filter(0.05, 1.0)
    filtered = analyze(P, L, Q=Q, horizon=200)
    z = np.exp(2j * np.pi * filtered.frequencies_hz)
    T = 1 - 0.5 * z / (z - 0.9)  # 1 - L z P, by hand
    np.testing.assert_allclose(filtered.gain, np.abs(Q(z) * T), rtol=1e-9, atol=1e-12)
    # The law fails at zero frequency (|T(1)| = 4), which a low-pass Q passes unchanged.
    assert filtered.freq_sup == pytest.approx(plain.freq_sup, rel=1e-12) == 4.0
    assert filtered.dt == 1.0 and filtered.shift == 1
    b, a = butter(2, 0.05, fs=1.0)
    assert filtered.spectral_radius == pytest.approx(b[0] / a[0] * (1 - 0.5), rel=1e-12)  # Q_0 T_0


def test_analysis_refuses_mismatched_or_continuous_systems_by_name():
    P = first_order(0.5, 1.0)
    with pytest.raises(ValueError, match="^P must be a discrete-time system with a numeric sample time$"):
        analyze(control.tf([1.0], [1.0, 1.0]), control.tf([1.0], [1]))
    with pytest.raises(ValueError, match="^P must be a discrete-time system with a numeric sample time$"):
        analyze(control.tf([1.0], [1.0, 0.5], True), control.tf([1.0], [1], True))  # dt unspecified
    with pytest.raises(ValueError, match="L has sample time 0.5, P has 1.0"):
        analyze(P, control.tf([1.0], [1], 0.5))
    with pytest.raises(ValueError, match="Q has sample time 0.5, P has 1.0"):
        analyze(P, control.tf([1.0], [1], 1.0), Q=control.tf([1.0], [1], 0.5))


def test_relative_degree_and_markov():
    P = control.tf([1.0], [1, -1.5, 0.56], 0.01)  # two poles: relative degree 2
    assert relative_degree(P) == 2
    assert markov(P, 3)[2, 0, 0] == pytest.approx(1.0)
    # The test for zero is relative to the system's own scale, not absolute.
    tiny = control.ss(P) * 1e-20
    assert relative_degree(tiny) == 2 and shifted(tiny, 2).dt == 0.01
    with pytest.raises(ValueError, match="cannot shift by 3: the system's relative degree is lower"):
        shifted(tiny, 3)
    with pytest.raises(ValueError, match="^the system's first 1000 Markov parameters are all zero$"):
        relative_degree(control.ss([[0.5]], [[0.0]], [[1.0]], [[0.0]], 0.01))


def test_markov_parameters_of_non_square_and_static_systems():
    """Two outputs, one input: h_k = C A^(k-1) B of shape (2, 1); a static gain: h_0 = D, then 0."""
    A, B, C = np.array([[0.5]]), np.array([[2.0]]), np.array([[1.0], [3.0]])
    h = markov(control.ss(A, B, C, np.array([[0.1], [0.2]]), 1.0), 4)
    assert h.shape == (4, 2, 1)
    np.testing.assert_allclose(h[:, :, 0], [[0.1, 0.2], [2.0, 6.0], [1.0, 3.0], [0.5, 1.5]])
    static = markov(control.ss([], [], [], np.array([[1.0, 2.0]]), 1.0), 3)
    np.testing.assert_array_equal(static, [[[1.0, 2.0]], [[0.0, 0.0]], [[0.0, 0.0]]])


def test_shifted_system_has_the_markov_parameters_moved_forward():
    P = control.tf([1.0, 0.3], [1, -1.2, 0.5, -0.1], 0.01)  # relative degree 2
    np.testing.assert_allclose(markov(shifted(P, 2), 6)[:, 0, 0], markov(P, 8)[2:, 0, 0], rtol=1e-12)


def test_apply_keeps_a_single_channel_one_dimensional():
    result = analyze(first_order(0.5, 1.0), control.tf([0.5], [1], 1.0), horizon=20)
    assert result.apply(np.ones(20)).shape == (20,)


def test_q_filter_is_a_second_order_butterworth():
    """|Q(e^{jw})|^2 = 1 / (1 + (f / fc)^4): 1/2 at the cut-off, 1/17 at twice it."""
    Q = q_filter(5.0, 1e-3)
    assert Q.dt == 1e-3 and len(Q.den[0][0]) == 3
    for f, power in ((5.0, 0.5), (10.0, 1 / 17), (0.0, 1.0)):
        assert abs(Q(np.exp(2j * np.pi * f * 1e-3))) ** 2 == pytest.approx(power, rel=1e-2 if f else 1e-12)


def test_mimo_and_large_horizon():
    """5 decoupled joints and a 2x2 plant at N = 20,000 samples (a study A trial) complete;
    the spectral radius of the MIMO law is |1 - 500 (1 - e^-h)| by hand."""
    for j in range(5):
        P = discretize(control.ss([[0, 1], [0, -0.5 - j]], [[0], [1 / (0.1 + 0.05 * j)]],
                                  [[1, 0]], [[0]]), 1e-3)
        result = analyze(P, control.tf([2.0e3], [1], 1e-3), horizon=20_000)
        assert result.horizon == 20_000 and np.isfinite(result.lifted_sigma_max)
    mimo = discretize(control.ss(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))), 1e-3)
    result = analyze(mimo, control.ss([], [], [], 500 * np.eye(2), 1e-3), horizon=20_000)
    assert result.spectral_radius == pytest.approx(abs(1 - 500 * (1 - np.exp(-1e-3))), rel=1e-9)


# --------------------------------------------------------- against the model and the FMU

def test_linearisation_matches_fmu_finite_differences(fmus, exo):
    lin = Linearizer(exo)
    x0 = np.r_[0.4, 0.6, -0.3, 0.2, 0.1, 0.5, -0.2, 0.3, 0.1, -0.4]
    u0 = np.r_[1.0, -0.5, 0.3, 0.1, 0.05, np.zeros(5)]
    h, steps, du = 1e-3, 10, 1e-4
    sys_d = discretize(lin.linearize(x0, u0), h)
    d = Driver(str(fmus[("Exoskeleton5DOF", 2)].path)).instantiate()
    d.initialize(tolerance=1e-12, values={f"q[{i + 1}]": x0[i] for i in range(5)}
                 | {f"qd[{i + 1}]": x0[5 + i] for i in range(5)})
    start = d.state()
    names = [f"q[{i + 1}]" for i in range(5)] + [f"qd[{i + 1}]" for i in range(5)]
    u_vr = [d.vr[f"u[{i + 1}]"] for i in range(5)] + [d.vr[f"tau_ext[{i + 1}]"] for i in range(5)]

    def run(u):
        d.restore(start)
        ys = []
        for k in range(steps):
            d.set_real(u_vr, list(u))
            d.step(k * h, h)
            ys.append(d.get(names))
        return np.array(ys)

    nominal = np.vstack([x0, run(u0)])  # states at t_0 .. t_steps
    ltv = lin.along(np.arange(steps) * h, nominal[:-1], [u0] * steps, h)
    for j in (0, 2, 4):  # torque on shoulder abduction, elbow, wrist
        e = np.zeros(10)
        e[j] = du
        fd = (run(u0 + e) - run(u0 - e)) / (2 * du)
        x_lti, x_ltv, lti, varying = np.zeros(10), np.zeros(10), [], []
        for k in range(steps):  # the linear responses to a held input step
            x_lti = sys_d.A @ x_lti + sys_d.B[:, j]
            x_ltv = ltv[k].A @ x_ltv + ltv[k].B[:, j]
            lti.append(sys_d.C @ x_lti)
            varying.append(ltv[k].C @ x_ltv)
        lti, varying = np.array(lti), np.array(varying)
        scale = np.abs(fd).max()
        lti_error, ltv_error = np.abs(fd - lti).max() / scale, np.abs(fd - varying).max() / scale
        # At the operating point, the first step agrees to 0.3 % of the response ...
        assert np.abs(fd[0] - lti[0]).max() < 3e-3 * np.abs(fd[0]).max()
        # ... along the trajectory the LTV linearisation (one per sample, exact ZOH) to 0.3 %,
        # while the frozen LTI one drifts (here 0.5-1.6 %) as the arm leaves the point.
        assert ltv_error < 3e-3 and ltv_error < 0.2 * lti_error < 0.01
    d.free()


def test_joint_extraction():
    sys = control.ss(np.arange(16.0).reshape(4, 4), np.eye(4)[:, :2], np.eye(4)[:2], np.zeros((2, 2)))
    s1 = joint(sys, 1, 2)
    np.testing.assert_array_equal(s1.A, [[5, 7], [13, 15]])


def test_predicted_error_norms_match_the_cosimulation(tmp_path):
    """A linear joint's rate under P-type learning with a time shift: prediction = co-simulation.

    The rate has relative degree one (CB = h/J); learning u_{k+1}(t) = u_k(t) + g e_k(t + 1)."""
    source = MODELS / "LinearJoint.mo"
    fmu = build("LinearJoint", 2, tmp_path, source=source).path
    ode = causalize(load(source, "LinearJoint"))
    h, duration, gamma, iterations = 1e-3, 2.0, 0.6, 8
    P_full = discretize(Linearizer(ode).linearize([0, 0], [0]), h)
    P = control.ss(P_full.A, P_full.B, P_full.C[1:], P_full.D[1:], h)  # u -> qd
    times = np.arange(0, duration + h / 2, h)
    reference = 0.5 * np.sin(np.pi * times / duration) ** 2
    w = Wiring()
    w.add("plant", Plant(fmu, tolerance=1e-12))
    w.add("ref", Table(times, reference, h))
    w.add("zero", Table([0.0], [0.0], h))
    w.add("ilc", PIDILC([gamma], [0.0], [0.0], h, duration, form="previous", shift=1))
    for src, dst in (("ref.y", "ilc.q_d"), ("zero.y", "ilc.qd_d"), ("plant.qd", "ilc.q"),
                     ("zero.y", "ilc.qd"), ("ilc.u", "plant.u")):
        w.connect(src, dst)
    master = Master(w, h, record=["plant.qd"])
    simulated = []
    first = None
    for _ in range(iterations):
        e = reference - master.run_trial(duration)["plant.qd"][:, 0]
        first = e if first is None else first
        simulated.append(np.linalg.norm(e))
    master.close()
    result = analyze(P, control.tf([gamma], [1], h), horizon=len(times) - 1, shift=1)
    # The lifted recursion acts on e(t_1 .. t_N); e(t_0) = 0 (the trial starts on the reference).
    predicted = result.predict(first[1:], iterations)
    print("predicted", predicted.round(6), "simulated", np.round(simulated, 6), result.verdict)
    np.testing.assert_allclose(simulated, predicted, rtol=1e-6)
    assert result.monotonic and simulated[-1] < 0.1 * simulated[0]


def test_ltv_lifted_operators_and_sigma_max_against_dense_matrices():
    """A random time-varying 2x2 model over 80 samples: the passes equal the dense lifted
    matrix and its transpose; sigma_max and rho of I - G L (L time-invariant, by FFT) equal
    the dense ones; the prediction is the dense recursion."""
    from cosim.analysis import ltv

    rng = np.random.default_rng(4)
    n = 80
    A, B = rng.normal(size=(n, 3, 3)) * 0.3, rng.normal(size=(n, 3, 2))
    C, D = rng.normal(size=(n, 2, 3)), rng.normal(size=(n, 2, 2)) * 0.1
    dense = np.zeros((2 * n, 2 * n))
    for t in range(n):
        dense[2 * t:2 * t + 2, 2 * t:2 * t + 2] = D[t]
        phi = B[t]
        for s in range(t + 1, n):
            dense[2 * s:2 * s + 2, 2 * t:2 * t + 2] = C[s] @ phi
            phi = A[s] @ phi
    u = rng.normal(size=(n, 2))
    np.testing.assert_allclose(ltv.simulate((A, B, C, D), u).ravel(), dense @ u.ravel(), atol=1e-12)
    np.testing.assert_allclose(ltv.adjoint((A, B, C, D), u).ravel(), dense.T @ u.ravel(), atol=1e-12)
    L = control.ss([[0.5]], [[0.2, 0.1]], [[1.0], [0.3]], [[0.3, 0.0], [0.1, 0.2]], 1.0)
    L_dense = np.zeros((2 * n, 2 * n))
    h = markov(L, n)
    for i in range(n):
        for j in range(i + 1):
            L_dense[2 * i:2 * i + 2, 2 * j:2 * j + 2] = h[i - j]
    E = np.eye(2 * n) - dense @ L_dense
    G = (A, B, C, D)
    assert ltv.error_operator_sigma_max(G, L, n, tol=1e-10) == pytest.approx(
        np.linalg.svd(E, compute_uv=False)[0], rel=1e-8)
    rho = max(np.abs(np.linalg.eigvals(E[2 * t:2 * t + 2, 2 * t:2 * t + 2])).max() for t in range(n))
    assert ltv.spectral_radius(G, L) == pytest.approx(rho, rel=1e-12)
    e1 = rng.normal(size=(n, 2))
    expected = [np.linalg.norm((np.linalg.matrix_power(E, k) @ e1.ravel()).reshape(n, 2), axis=0)
                for k in range(4)]
    np.testing.assert_allclose(ltv.predict(G, L, e1, 4), expected, rtol=1e-9)
