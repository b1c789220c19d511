"""Learning laws for any plant: the learning block's own operators, the designs, the zero-phase
Q-filter in the analysis, and the TOML report on a plant nobody here wrote (pythonfmu's)."""

import json
import shutil
from pathlib import Path

import control
import numpy as np
import pytest

from controllers.ilc_design import inversion_design, lead_design, norm_optimal, q_filter_design
from controllers.learning import LearningFeedforward
from cosim.analysis.ilc import analyze, analyze_law, markov, shifted
from cosim.cli import main
from studies.ilc_report import ReportConfigError, run_report

DT = 1e-3
# A damped mass-spring at 1 ms (relative degree 1, minimum phase).
PLANT = control.c2d(control.tf([1.0], [0.05, 0.5, 10.0]), DT)


def lifted(sys, n):
    h = markov(sys, n)[:, 0, 0]
    return np.array([[h[i - j] if i >= j else 0.0 for j in range(n)] for i in range(n)])


def run_law_on_model(law, P, e1, trials):
    """The block's own learn() between trials, the plant as its lifted matrix (shift aligned)."""
    n = law.horizon
    Ps = lifted(P, n)
    e, u, norms = e1.copy(), np.zeros((n, 1)), [np.linalg.norm(e1)]
    for _ in range(trials - 1):
        new = law.learn(u, e)
        e = e - Ps @ (new - u)
        u = new
        norms.append(np.linalg.norm(e))
    return np.array(norms)


def test_a_zero_phase_q_filter_is_analysed_as_the_block_runs_it():
    """Short trial: lifted rho and sigma of Q'Q (I - L P_s) against the dense matrices; the
    prediction against the block's own learning (filtfilt) on the lifted plant, to 1e-9."""
    n = 120
    law = LearningFeedforward(5.0, DT, n, lead=1, q_filter_hz=20.0)
    result = analyze_law(PLANT, law)
    Q = lifted(law.operators.Q, n)
    T = np.eye(n) - 5.0 * lifted(shifted(PLANT, 1), n)
    dense = Q.T @ Q @ T
    assert result.spectral_radius == pytest.approx(np.abs(np.linalg.eigvals(dense)).max(), rel=1e-9)
    assert result.lifted_sigma_max == pytest.approx(np.linalg.svd(dense, compute_uv=False)[0], rel=1e-9)
    z = np.exp(2j * np.pi * result.frequencies_hz * DT)
    by_hand = np.abs(law.operators.Q(z)) ** 2 * np.abs(1 - 5.0 * z * PLANT(z))
    np.testing.assert_allclose(result.gain, by_hand, rtol=1e-9, atol=1e-15)
    e1 = np.sin(np.linspace(0, 3, n))[:, None]
    np.testing.assert_allclose(result.predict(e1, 6), run_law_on_model(law, PLANT, e1, 6), rtol=1e-9)
    # The same numbers through analyze itself: one source for the law.
    direct = analyze(PLANT, law.operators.L, law.operators.Q, n, 1, zero_phase=True)
    assert direct.lifted_sigma_max == result.lifted_sigma_max


def test_plant_inversion_learns_everything_reachable_in_one_trial():
    n = 400
    d = inversion_design(PLANT, n)
    assert d.analysis.spectral_radius < 1e-9 and d.analysis.freq_sup < 1e-9 and d.analysis.monotonic
    e1 = np.random.default_rng(3).normal(size=(n, 1))
    norms = d.analysis.predict(e1, 3)
    assert norms[1] == pytest.approx(abs(e1[0, 0]), rel=1e-6)  # only the unreachable first sample
    assert d.robust == pytest.approx(0.2, rel=1e-6)  # |1 - (1 + Delta)| = |Delta|
    non_minimum_phase = control.c2d(control.tf([-0.1, 1.0], [1.0, 1.0]), 0.01)
    with pytest.raises(ValueError, match="not minimum phase"):
        inversion_design(non_minimum_phase, 100)


def test_q_filter_design_restores_monotonic_convergence_from_the_failing_band():
    plain = LearningFeedforward(5.0, DT, 2001, lead=1)
    before = analyze_law(PLANT, plain)
    assert before.freq_sup > 1.0 and before.failing_band_hz[0][0] > 0
    d = q_filter_design(PLANT, plain)
    assert d.law.q_filter_hz == pytest.approx(before.q_cutoff_hz)
    assert d.law.q_filter_hz < before.failing_band_hz[0][0] * (1 + 1e-12)
    assert d.analysis.freq_sup < 1.0 and d.analysis.monotonic and d.summary()["robust_no_growth"]
    with pytest.raises(ValueError, match="fails at zero frequency"):
        q_filter_design(PLANT, LearningFeedforward(30.0, DT, 2001, lead=1))  # |1 - 30 x 0.1| = 2


def test_a_lead_of_any_length_and_the_default_p_type_gain():
    delay = control.tf([1.0], [1.0] + [0.0] * 50, DT)  # z^-50
    d = lead_design(delay, 300)
    assert d.law.lead == 50 and d.analysis.lifted_sigma_max < 1e-12
    with pytest.raises(ValueError, match="lead must lie"):
        LearningFeedforward(1.0, DT, 10, lead=10)
    with pytest.raises(ValueError, match="sample time"):
        LearningFeedforward(control.tf([1.0], [1.0], 0.01), DT, 10)
    assert norm_optimal(PLANT, 500, S=1e-6).robust <= 1.0 + 1e-9


def test_the_default_p_type_gain_is_safe_on_a_stiff_plant():
    """A stiff mass-spring-damper (m = 1, d = 10, k = 1e4) sampled at 1 ms: 1 / h_1 (about
    2e6) makes the error grow at most frequencies. The default gain lets no frequency grow by
    more than 1 % a trial (the largest that does: just above the resonance, where the lag
    passes 90 degrees) and learns the low ones, checked on python-control's own frequency
    response; by hand its static factor is 1 - gain / k."""
    from controllers.ilc_design import default_gain

    P = control.c2d(control.tf([1.0], [1.0, 10.0, 1e4]), DT)
    h1 = markov(P, 2)[1, 0, 0]
    f = np.linspace(0.0, 500.0, 20001)
    z = np.exp(2j * np.pi * f * DT)
    zP = z * np.asarray(P(z)).ravel()
    assert np.mean(np.abs(1 - zP / h1) >= 1.0) > 0.9
    gain = default_gain(P, 1)[0, 0]
    factor = np.abs(1 - gain * zP)
    assert 1.0095 <= factor.max() <= 1.0101
    assert factor[0] == pytest.approx(1 - gain / 1e4, abs=1e-9) and factor[f <= 5.0].max() < 1.0
    assert lead_design(control.tf([1.0], [1.0] + [0.0] * 5, DT), 50).law.operators.L.D[0, 0] == 1.0


def test_a_model_whose_markov_parameters_overflow_says_so():
    """A linearisation at Coulomb friction's kink (a huge A entry) gave "the first 1000
    Markov parameters are all zero": overflow is now named, with the spectral radius."""
    P = control.ss([[1e200]], [[1.0]], [[1.0]], [[0.0]], DT)
    with pytest.raises(ValueError, match=r"overflow \(h_3 is not finite\).*spectral radius is 1e\+200"):
        lead_design(P, 100)


REPORT_TOML = """
[plant]
fmu = "DecoupledArm.fmu"
inputs = ["torque_1"]
outputs = ["angle_1"]
rates = ["rate_1"]

[reference]
sine = {{ amplitude = 0.2, frequency_hz = 1.0 }}

[feedback]
kp = [10.0]
kd = [1.0]

[learning]
{learning}

[trial]
duration = 1.0
step = 1e-3
iterations = 6
"""


@pytest.fixture
def report_dir(tmp_path, python_plant):
    shutil.copy(python_plant, tmp_path / "DecoupledArm.fmu")
    return tmp_path


@pytest.mark.parametrize("learning", ['law = "p-type"\ngain = 5.0\nlead = 1\nq_filter_hz = "auto"',
                                      'law = "inversion"\ngain = 0.5',
                                      'law = "norm-optimal"\nS = 1e-7'])
def test_the_report_for_a_pythonfmu_plant_predicts_the_cosimulation(report_dir, learning):
    """A CS-only FMU from another exporter: predicted and co-simulated error norms agree at
    every iteration (the plant is linear, so the model is exact but for the impulse
    responses' central differences: measured 1e-10, 7.5e-8 for the inversion)."""
    config = report_dir / "report.toml"
    config.write_text(REPORT_TOML.format(learning=learning))
    summary = run_report(config, report_dir / "out")
    predicted, cosimulated = (np.array(summary[k]) for k in ("predicted_error_norm", "cosimulated_error_norm"))
    np.testing.assert_allclose(predicted, cosimulated, rtol=1e-6)
    assert cosimulated[-1] < 0.8 * cosimulated[0]
    saved = json.loads((report_dir / "out" / "summary.json").read_text())
    assert saved["cosimulated_error_norm"] == summary["cosimulated_error_norm"]
    assert "<img alt='error_norm' src='data:image/png;base64," in (report_dir / "out" / "report.html").read_text()


MASS_DAMPER = Path(__file__).parent / "data" / "openmodelica" / "Mass_Damper.fmu"
MASS_DAMPER_TOML = """
[plant]
fmu = "Mass_Damper.fmu"
inputs = ["f"]
outputs = ["y"]
{interface}
[reference]
sine = {{ amplitude = 0.01, frequency_hz = 1.0, offset = -0.5 }}

[learning]
law = "p-type"
gain = 5000.0

[trial]
duration = 1.0
step = 1e-3
iterations = 6
"""


@pytest.mark.parametrize("interface, used", [("", "cs"), ('interface = "me"', "me")])
def test_the_report_of_an_openmodelica_fmu_linearises_what_it_cosimulates(tmp_path, interface, used):
    """OpenModelica's linear Mass_Damper offers CS and ME. The report linearised it through
    ME and co-simulated it through CS (whose embedded solver is another discretisation), and
    said the plant departs from its linearisation (67.3 against 10.4). Now both go through
    one interface, named in the summary: measured agreement 4e-4 (CS: ERA at the FMU's 1e-6
    tolerance) and 1.1e-3 (ME: CVODE at that tolerance)."""
    shutil.copy(MASS_DAMPER, tmp_path)
    config = tmp_path / "report.toml"
    config.write_text(MASS_DAMPER_TOML.format(interface=interface))
    summary = run_report(config, tmp_path / "out")
    assert summary["interface"] == used
    np.testing.assert_allclose(summary["predicted_error_norm"], summary["cosimulated_error_norm"], rtol=1e-2)
    assert "zero-phase Q-filter" in summary["suggestion"]  # the true reason: it diverges above the band


def test_the_report_names_a_failing_band_and_the_fix(report_dir, capsys):
    config = report_dir / "report.toml"
    config.write_text(REPORT_TOML.format(learning='law = "p-type"\ngain = 5.0'))
    assert main(["report", "convergence", str(config), "--out", str(report_dir / "cli")]) == 0
    summary = json.loads((report_dir / "cli" / "summary.json").read_text())
    assert summary["failing_band_hz"] and summary["design"]["monotonic"] is False
    assert "zero-phase Q-filter at" in summary["suggestion"]
    assert "suggested: a zero-phase Q-filter" in capsys.readouterr().out


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("[trial]", "[trail]"), r"unknown table 'trail' \(did you mean trial\?\)"),
    (lambda s: s.replace("[trial]\n", ""), r"unknown entry 'duration'"),
    (lambda s: s.replace("outputs =", "outptus ="), r"\[plant\] has an unknown entry 'outptus' \(did you mean outputs\?\)"),
    (lambda s: s.replace('law = "p-type"', 'law = "magic"'), "law must be one of"),
    (lambda s: s.replace("step = 1e-3", "step = -1"), "step must be a positive number"),
    (lambda s: s.replace('"DecoupledArm.fmu"', '"missing.fmu"'), "missing.fmu not found"),
    (lambda s: s.replace('"torque_1"', '"torque_9"'), "no variable 'torque_9'"),
    (lambda s: s.replace('"angle_1"', '"Angle_1"'), r"^[^']*\[plant\] plant 'DecoupledArm': .*'Angle_1'; close matches: angle_1"),
    (lambda s: s.replace("kd = [1.0]", "kd = [1.0, 2.0]"), "kd needs one finite number per output"),
    (lambda s: s.replace("gain = 5.0", "gain = 5.0\nspeed = 3"), "unknown entry 'speed'"),
])
def test_bad_report_configurations_are_named(report_dir, edit, message):
    config = report_dir / "report.toml"
    config.write_text(edit(REPORT_TOML.format(learning='law = "p-type"\ngain = 5.0')))
    with pytest.raises(ReportConfigError, match=message):
        run_report(config, report_dir / "out")
    assert not (report_dir / "out" / "summary.json").exists()


def test_the_report_builds_a_modelica_plant_and_says_when_its_model_does_not_fit(tmp_path):
    """modelica = "Exoskeleton5DOF": the FMU is built for the report; driving only the wrist
    while gravity moves the rest of the arm, the linearisation at the initial state does not
    describe the co-simulation, and the suggestion says so (by the report's own criterion)."""
    config = tmp_path / "arm.toml"
    config.write_text(REPORT_TOML.replace('fmu = "DecoupledArm.fmu"', 'modelica = "Exoskeleton5DOF"')
                      .replace('"torque_1"', '"u[5]"').replace('"angle_1"', '"q[5]"')
                      .replace('"rate_1"', '"qd[5]"').format(learning='law = "norm-optimal"\nS = 1e-6'))
    summary = run_report(config, tmp_path / "out")
    assert (tmp_path / "out" / "fmu").is_dir() and summary["plant"] == "Exoskeleton5DOF.fmu"
    assert summary["model"]["states"] >= 10
    departs = max(summary["relative_difference"]) > 0.5
    assert departs and summary["suggestion"].startswith("first make the model fit")
