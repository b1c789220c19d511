"""Controller blocks of study A, alone (no FMU): saturation, ILC, velocity estimate, safety."""

import numpy as np
import pytest
from scipy.signal import butter, filtfilt

from controllers import ILC, NILC, PIDILC, SafetySupervisor, Saturation, VelocityEstimator

SAT = Saturation(alpha=0.7, beta=1.0, delta=0.01)


def test_f_matches_eq9_piecewise():
    a, d, b = 0.7, 0.01, 1.0
    assert SAT.f(0.005) == pytest.approx(d ** (a - 1) * 0.005)
    assert SAT.f(-0.3) == pytest.approx(-(0.3 ** a))
    assert SAT.f(2.5) == pytest.approx(b ** a) and SAT.f(-7) == pytest.approx(-(b ** a))
    x = np.linspace(-3, 3, 10001)
    assert np.all(np.diff(SAT.f(x)) >= 0)  # Lemma 1: f is monotonically increasing
    assert np.max(np.abs(SAT.f(x))) <= SAT.bound + 1e-15  # |f| <= beta^alpha


@pytest.mark.parametrize("sat", [SAT, Saturation(0.4, 0.5, 0.05), Saturation(1.0, 2.0, 0.1)])
def test_F_is_continuous_with_derivative_f(sat):
    for x0 in (sat.delta, -sat.delta, sat.beta, -sat.beta):
        left, right = sat.F(x0 - 1e-12), sat.F(x0 + 1e-12)
        assert right - left == pytest.approx(0.0, abs=1e-10)  # continuous at the breakpoints
    x = np.concatenate([np.linspace(-2 * sat.beta, 2 * sat.beta, 4001), [sat.delta * 0.5]])
    h = 1e-6
    numeric = (sat.F(x + h) - sat.F(x - h)) / (2 * h)
    away = np.min(np.abs(np.abs(x)[:, None] - [sat.delta, sat.beta]), axis=1) > 2 * h
    np.testing.assert_allclose(numeric[away], sat.f(x)[away], rtol=1e-6, atol=1e-8)
    assert sat.F(0.0) == 0.0 and np.all(sat.F(x) >= 0)


def test_papers_eq8_constants_are_not_continuous():
    """The constant printed in eq. 8, (alpha-1) delta^alpha / (2 alpha), breaks continuity at delta."""
    a, d = 0.7, 0.01
    printed_middle = d ** (a + 1) / (a + 1) + (a - 1) * d ** a / (2 * a)
    inner = d ** (a - 1) * d ** 2 / 2
    assert abs(printed_middle - inner) > 1e-3
    assert SAT.F(d + 1e-13) == pytest.approx(inner, rel=1e-9)


def test_lemma1_properties_1_and_3():
    x = np.linspace(-5, 5, 20001)
    x = x[x != 0]
    assert np.all(SAT.F(x) > 0) and SAT.F(0.0) == 0.0 and SAT.f(0.0) == 0.0  # property 1
    ratio = SAT.F(x) / SAT.f(x) ** 2  # property 3: F >= kappa f^2 > 0
    assert ratio.min() == pytest.approx(SAT.kappa, rel=1e-9) and SAT.kappa > 0


def test_lemma1_kappa1():
    x = np.concatenate([np.linspace(-5, 5, 20001), [1e-6, -1e-6]])
    x = x[x != 0]
    ratio = x * SAT.f(x) / SAT.f(x) ** 2
    assert ratio.min() == pytest.approx(SAT.kappa1, rel=1e-9)  # attained inside |x| <= delta
    assert SAT.kappa1 == pytest.approx(0.01 ** 0.3)


@pytest.mark.parametrize("alpha, delta, beta", [(0.0, 0.01, 1.0), (1.01, 0.01, 1.0), (2.0, 0.01, 1.0),
                                                (0.7, 0.0, 1.0), (0.7, 1.01, 2.0), (0.7, 2.0, 3.0),
                                                (0.7, 0.01, 0.005), (0.7, 0.01, 0.01)])
def test_saturation_rejects_parameters_outside_eq9s_ranges(alpha, delta, beta):
    """Eq. 9 needs alpha, delta in (0, 1] and beta > delta."""
    with pytest.raises(ValueError, match="beta > delta"):
        Saturation(alpha=alpha, beta=beta, delta=delta)


def test_saturation_accepts_the_closed_ends_of_its_ranges():
    linear = Saturation(alpha=1.0, beta=2.0, delta=1.0)  # alpha = delta = 1: f is the identity up to beta
    np.testing.assert_allclose(linear.f([-3.0, -0.5, 0.5, 1.5]), [-2.0, -0.5, 0.5, 1.5])


def test_velocity_estimator_differentiates_a_sinusoid():
    h, w = 1e-3, 2 * np.pi * 0.5
    est = VelocityEstimator(1, h, cutoff_hz=30)
    est.reset()
    t = np.arange(0, 4, h)
    v = np.array([est.update(tk, {"q": np.array([np.sin(w * tk)])})["qd"][0] for tk in t])
    late = t > 1.0
    # First-order filter: gain 1/sqrt(1 + (w/wc)^2), lag atan(w/wc)/w.
    wc = 2 * np.pi * 30
    expected = w * np.cos(w * t - np.arctan(w / wc)) / np.sqrt(1 + (w / wc) ** 2)
    np.testing.assert_allclose(v[late], expected[late], atol=2e-3 * w)
    assert abs(v[0]) < 1e-12  # no derivative kick at the start


def test_velocity_estimator_rolls_off_noise():
    h = 1e-3
    est = VelocityEstimator(1, h, cutoff_hz=30)
    rng = np.random.default_rng(0)
    noise = 1e-4 * rng.normal(size=5000)
    v = np.array([est.update(k * h, {"q": np.array([n])})["qd"][0] for k, n in enumerate(noise)])
    raw = np.diff(noise) / h
    assert np.std(v) < 0.3 * np.std(raw)


def test_supervisor_cuts_torque_at_a_limit_and_records_it():
    sup = SafetySupervisor([-1, -1], [1, 1], u_max=5.0, sample_time=1e-3)
    sup.reset()
    out = sup.update(0.0, {"u": np.array([3.0, 9.0]), "q": np.array([0.0, 0.5])})["u"]
    np.testing.assert_array_equal(out, [3.0, 5.0])  # torque limit
    out = sup.update(0.001, {"u": np.array([3.0, 2.0]), "q": np.array([1.2, 0.5])})["u"]
    np.testing.assert_array_equal(out, [0.0, 2.0])  # joint 1 beyond its upper limit: cut
    sup.update(0.002, {"u": np.array([3.0, 2.0]), "q": np.array([1.3, 0.5])})
    assert sup.events == [{"time": 0.001, "joint": 1, "angle": 1.2, "limit": "upper"}]  # once per trip
    out = sup.update(0.003, {"u": np.array([3.0, 2.0]), "q": np.array([0.9, -1.5])})["u"]
    np.testing.assert_array_equal(out, [3.0, 0.0])
    assert sup.events[-1]["joint"] == 2 and sup.events[-1]["limit"] == "lower"
    assert sup.saturated == 1
    sup.reset()
    assert sup.events == [] and sup.saturated == 0


def test_ilc_current_form_stores_applied_input_and_learns():
    h = 0.01
    ctrl = PIDILC(kp=[0.5], ki=[0.0], kd=[0.0], sample_time=h, duration=1.0)
    ctrl.reset()
    u0 = ctrl.update(0.0, {"q_d": np.array([1.0]), "qd_d": np.zeros(1), "q": np.zeros(1), "qd": np.zeros(1)})["u"]
    assert u0 == pytest.approx([0.5])  # feed-forward 0 plus K_p e
    ctrl.reset()
    u1 = ctrl.update(0.0, {"q_d": np.array([1.0]), "qd_d": np.zeros(1), "q": np.array([0.5]), "qd": np.zeros(1)})["u"]
    assert u1 == pytest.approx([0.5 + 0.25])  # last trial's applied input plus K_p e


def test_ilc_terms_of_eq10_by_hand():
    """u = u_k + K_p e + K_i e + K_i sum(e) h + K_d e_dot, with a causal left Riemann integral."""
    h = 0.1
    ctrl = PIDILC(kp=[2.0], ki=[0.5], kd=[0.3], sample_time=h, duration=0.3)
    ctrl.reset()
    e, e_dot = [0.2, 0.1, -0.1, 0.05], [1.0, -1.0, 0.5, 0.0]
    integral = 0.0
    for k in range(4):
        u = ctrl.update(k * h, {"q_d": np.array([e[k]]), "qd_d": np.array([e_dot[k]]),
                                "q": np.zeros(1), "qd": np.zeros(1)})["u"][0]
        assert u == pytest.approx(2.0 * e[k] + 0.5 * e[k] + 0.5 * integral + 0.3 * e_dot[k])
        integral += e[k] * h


def test_nilc_terms_of_eq10_by_hand_in_every_region_of_f():
    """Eq. 10 with K_i != 0, worked by hand with alpha = 1/2, delta = 0.04, beta = 1, so that
    f(x) = 5 x (|x| <= 0.04), sqrt|x| sgn x (0.04 < |x| < 1), sgn x (|x| >= 1):

        terms_k = K_p f(x1_k) + K_i x1_k + K_i h sum_{j<k} f(x1_j) + K_d x2_k

    The linear, the power and the saturated region each appear once; the integral term
    (accumulating f(x1), not x1) shows from the second sample on."""
    kp, ki, kd, h = 2.0, 3.0, 0.5, 0.1
    ctrl = NILC([kp], [ki], [kd], h, 0.3, saturation=Saturation(alpha=0.5, beta=1.0, delta=0.04))
    ctrl.reset()
    x1 = [0.02, 0.25, -4.0, 0.0]         # f(x1) = 0.1, 0.5, -1, 0
    x2 = [0.1, -0.2, 0.0, 0.0]
    by_hand = [2 * 0.1 + 3 * 0.02 + 0.5 * 0.1,                   # 0.31
               2 * 0.5 + 3 * 0.25 + 3 * 0.1 * 0.1 + 0.5 * -0.2,  # 1.68
               2 * -1 + 3 * -4 + 3 * 0.1 * (0.1 + 0.5),          # -13.82
               3 * 0.1 * (0.1 + 0.5 - 1)]                         # -0.12
    applied = []
    q, qd = np.array([0.3]), np.array([-0.7])  # x1 = q_d - q, x2 = qd_d - qd
    for k in range(4):
        u = ctrl.update(k * h, {"q_d": q + x1[k], "qd_d": qd + x2[k], "q": q, "qd": qd})["u"][0]
        assert u == pytest.approx(by_hand[k], rel=1e-12), k
        applied.append(u)
    ctrl.reset()  # current form: the next trial starts from the input just applied
    u = ctrl.update(0.0, {"q_d": np.zeros(1), "qd_d": np.zeros(1), "q": np.zeros(1), "qd": np.zeros(1)})["u"][0]
    assert u == pytest.approx(applied[0], rel=1e-12)


def test_ilc_previous_form_and_nilc_saturation():
    h = 0.01
    ctrl = NILC([2.0], [0.0], [0.0], h, 1.0, saturation=SAT, form="previous")
    ctrl.reset()
    inputs = {"q_d": np.array([0.5]), "qd_d": np.zeros(1), "q": np.zeros(1), "qd": np.zeros(1)}
    assert ctrl.update(0.0, inputs)["u"] == pytest.approx([0.0])  # open loop in the running trial
    ctrl.reset()
    assert ctrl.update(0.0, inputs)["u"] == pytest.approx(2.0 * SAT.f(0.5))  # learnt from the last one


def test_q_filter_removes_high_frequency_learning():
    h = 1e-3
    ctrl = PIDILC([1.0], [0.0], [0.0], h, 1.0, q_filter_hz=5.0)
    ctrl.reset()
    t = np.arange(0, 1.0 + h / 2, h)
    for k, tk in enumerate(t):
        e = np.sin(2 * np.pi * 1 * tk) + np.sin(2 * np.pi * 100 * tk)
        ctrl.update(tk, {"q_d": np.array([e]), "qd_d": np.zeros(1), "q": np.zeros(1), "qd": np.zeros(1)})
    ctrl.reset()
    learnt = ctrl.feedforward[:, 0]
    spectrum = np.abs(np.fft.rfft(learnt))
    freqs = np.fft.rfftfreq(len(learnt), h)
    assert spectrum[np.argmin(np.abs(freqs - 100))] < 0.01 * spectrum[np.argmin(np.abs(freqs - 1))]


def _trial(ctrl, errors, h):
    """One trial: the error sequence as q_d with q = 0 (x2 = 0); returns the applied inputs."""
    ctrl.reset()
    return np.array([ctrl.update(k * h, {"q_d": np.atleast_1d(e), "qd_d": np.zeros(np.size(e)),
                                         "q": np.zeros(np.size(e)), "qd": np.zeros(np.size(e))})["u"]
                     for k, e in enumerate(errors)])


def test_ilc_defaults_are_eq10s_current_trial_form_without_shift():
    ctrl = ILC([1.0], [0.0], [0.0], 0.1, 1.0)
    assert ctrl.form == "current" and ctrl.shift == 0 and ctrl.saturation is None
    assert ctrl.feedforward.shape == (11, 1) and ctrl.trials == 0
    _trial(ctrl, [0.5], 0.1)
    _trial(ctrl, [0.0], 0.1)  # applies the 0.5 learnt, adds nothing
    ctrl.reset()
    assert ctrl.trials == 3 and ctrl.feedforward[0, 0] == pytest.approx(0.5)


def test_ilc_rejects_inconsistent_settings_by_name():
    with pytest.raises(ValueError, match="kp, ki and kd need the same number of joints"):
        ILC([1.0, 2.0], [0.0], [0.0], 0.1, 1.0)
    with pytest.raises(ValueError, match="form must be 'current' or 'previous', not 'next'"):
        ILC([1.0], [0.0], [0.0], 0.1, 1.0, form="next")
    with pytest.raises(ValueError, match="a time shift is defined for the previous-trial form only"):
        ILC([1.0], [0.0], [0.0], 0.1, 1.0, shift=1)
    for cutoff in (0.0, 500.0, 700.0):  # the Nyquist frequency at 1 ms is 500 Hz
        with pytest.raises(ValueError, match=f"Q-filter cut-off {cutoff} Hz must lie below 500 Hz"):
            PIDILC([1.0], [0.0], [0.0], 1e-3, 1.0, q_filter_hz=cutoff)
    assert PIDILC([1.0], [0.0], [0.0], 1e-3, 1.0, q_filter_hz=0.5).q_filter_hz == 0.5


def test_q_filter_is_a_zero_phase_second_order_butterworth():
    """Forward-backward, |Q|^2 = 1 / (1 + (f / fc)^4): at twice the cut-off 1/17."""
    h, fc = 1e-3, 5.0
    ctrl = NILC([1.0], [0.0], [0.0], h, 4.0, saturation=Saturation(1.0, 2.0, 1.0), q_filter_hz=fc)
    assert ctrl.q_filter_hz == fc
    t = np.arange(0, 4.0 + h / 2, h)
    e = 0.1 * np.sin(2 * np.pi * 2 * fc * t)
    _trial(ctrl, e, h)
    ctrl.reset()
    np.testing.assert_allclose(ctrl.feedforward[:, 0], filtfilt(*butter(2, fc, fs=1 / h), e), atol=1e-12)
    middle = slice(1000, 3000)  # away from the filter's start-up at the trial's ends
    assert np.abs(ctrl.feedforward[middle, 0]).max() == pytest.approx(0.1 / 17, rel=0.01)


def test_previous_form_shift_learns_from_later_samples_and_holds_the_last():
    h = 0.1
    ctrl = NILC([1.0, 2.0], [0.0, 0.0], [0.0, 0.0], h, 0.5, saturation=Saturation(1.0, 2.0, 1.0),
                form="previous", shift=2)
    assert ctrl.shift == 2
    errors = [[0.1, 0.2], [0.2, 0.1], [0.3, 0.0], [0.4, -0.1], [0.5, -0.2], [0.6, -0.3]]
    _trial(ctrl, errors, h)
    ctrl.reset()
    terms = np.array(errors) * [1.0, 2.0]
    expected = np.concatenate([terms[2:], terms[-1:], terms[-1:]])  # e_k(t + 2h), held at the end
    np.testing.assert_allclose(ctrl.feedforward, expected, rtol=1e-12)


def test_a_short_trial_learns_nothing_where_it_did_not_run_and_a_long_one_holds():
    h = 0.1
    ctrl = PIDILC([1.0], [0.0], [0.0], h, 1.0, form="previous")
    _trial(ctrl, [0.4, 0.4, 0.4], h)  # 3 of 11 samples
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.feedforward[3:, 0], 0.0)
    assert ctrl.update(2.5, {"q_d": np.zeros(1), "qd_d": np.zeros(1), "q": np.zeros(1),
                             "qd": np.zeros(1)})["u"][0] == ctrl.feedforward[-1, 0]  # past the end


def test_a_feedforward_set_before_the_first_trial_is_applied_in_it():
    """A warm start: the learnt input of an earlier run, given before the master's first reset."""
    ctrl = PIDILC([1.0], [0.0], [0.0], 0.1, 0.2)
    ctrl.feedforward[:] = 0.7
    assert _trial(ctrl, [0.0], 0.1)[0, 0] == 0.7


def test_ilc_learns_from_the_input_the_plant_received():
    """Handed the applied input (a supervisor clipped the command), the next trial's
    feed-forward is that input (current form) or that input plus the trial's terms
    (previous form); not handed one, the law's own command as before."""
    h, duration = 0.1, 0.3
    inputs = {"q_d": np.ones(1), "qd_d": np.zeros(1), "q": np.zeros(1), "qd": np.zeros(1)}
    for form in ("current", "previous"):
        law = PIDILC([2.0], [0.0], [0.0], h, duration, form=form)
        law.reset()
        commands = np.array([law.update(k * h, inputs)["u"] for k in range(4)])
        applied = np.clip(commands, -1.0, 1.0) if form == "current" else np.full((4, 1), -0.5)
        law.use_applied_input(applied)
        law.reset()
        expected = applied if form == "current" else applied + 2.0  # terms: K_p x1 = 2
        np.testing.assert_array_equal(law.feedforward, expected)
    with pytest.raises(ValueError, match=r"applied input of shape \(3, 1\); the trial has \(4, 1\)"):
        law.use_applied_input(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="not finite"):
        law.use_applied_input(np.full((4, 1), np.nan))
