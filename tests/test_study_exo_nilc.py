"""Study A end to end through the FMUs and the master, and Theorem 1's gain check."""

import json

import numpy as np
import pytest

from cosim.cli import main
from cosim.study_result import SchemaError
from serial_chain_reference import Chain
from studies.exo_nilc import StudyConfig, desired_trajectory, run_controller, run_controllers
from studies.exo_nilc_result import StudyAResult

N = 5


def test_desired_trajectory_is_the_papers():
    t = 1.3
    q, qd = desired_trajectory([t])
    for j in range(1, N + 1):
        expected = 1 / (2 * j) + 0.25 * sum(j / (j * k + 1) * np.sin(k * t + np.pi * j / (2 * k))
                                            for k in (1, 2, 3))
        assert q[0, j - 1] == pytest.approx(expected, rel=1e-14)
    h = 1e-6
    numeric = (desired_trajectory([t + h])[0] - desired_trajectory([t - h])[0]) / (2 * h)
    np.testing.assert_allclose(qd, numeric, rtol=1e-7)


def test_study_command_writes_figures_and_summary(fmus, tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["study", "exo-nilc", "--iterations", "2", "--duration", "11", "--start", "aligned",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["start"] == "aligned"
    for kind in ("nilc", "ilc"):
        c = summary["controllers"][kind]
        assert np.array(c["rms_error"]).shape == (2, N) and np.array(c["max_error"]).shape == (2, N)
        assert len(c["monotonic"]) == N
    assert len(summary["final_rms_ratio_nilc_over_ilc"]) == N
    assert isinstance(summary["limit_events"], list) and summary["wall_time_s"] > 0
    for name in summary["figures"]:
        assert (out / name).stat().st_size > 10_000
    assert {"fig2_tracking_aligned.png", "fig3_error_ilc_aligned.png", "fig4_error_nilc_aligned.png",
            "error_vs_iteration_aligned.png"} <= set(summary["figures"])
    assert "wall time" in capsys.readouterr().out


@pytest.fixture(scope="module")
def q_filtered_runs(fmus):
    config = StudyConfig(start="aligned", q_filter_hz=1.0)
    return run_controllers(config, ["nilc", "ilc"])  # (in lockstep, as the study runs them)


def test_learning_reduces_the_error_from_iteration_1_to_20(q_filtered_runs):
    """The paper's gains, aligned start, with the Q-filter that docs/study_a.md explains."""
    for kind, run in q_filtered_runs.items():
        rms = np.array(run["rms_error"])
        assert len(rms) == 20
        total = np.linalg.norm(rms, axis=1)
        assert total[-1] < total[0] / 10, kind
        assert np.all(rms[-1, :3] < rms[0, :3] / 10), kind  # shoulder and elbow joints
    nilc, ilc = (np.array(q_filtered_runs[k]["rms_error"][-1]) for k in ("nilc", "ilc"))
    assert np.all(nilc < ilc)  # NILC ends below the linear ILC on every joint, as the paper says


@pytest.mark.slow
def test_papers_law_learns_at_first_then_diverges(fmus):
    """Without a Q-filter the error falls for a few iterations, then grows (docs/study_a.md)."""
    runs = run_controllers(StudyConfig(start="aligned"), ["nilc", "ilc"])
    for kind, run in runs.items():
        total = np.linalg.norm(np.array(run["rms_error"]), axis=1)
        best = int(total.argmin())
        assert total[best] < total[0] / 3 and 1 <= best <= 8, kind
        assert total[-1] > 2 * total[best], kind


def test_check_gains_reports_margins_and_a_violation(exo_dae, tmp_path, capsys):
    out = tmp_path / "gains.json"
    assert main(["check-gains", "--kp", "1,1,1,1,40", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    result = json.loads(out.read_text())
    kappa1 = 0.01 ** 0.3
    assert result["kappa1"] == pytest.approx(kappa1)
    lam_max = result["bounds"]["lambda_M"]
    c15 = result["conditions"]["15"]
    # By hand: K_p > 2 lambda_M / kappa_1 fails for K_p = 1 and holds for K_p = 40.
    assert c15["required"] == pytest.approx(2 * lam_max / kappa1)
    assert c15["margin"] == pytest.approx([1 - 2 * lam_max / kappa1] * 4 + [40 - 2 * lam_max / kappa1])
    assert c15["satisfied"] == [False, False, False, False, True]
    assert "VIOLATED" in printed and not result["all_satisfied"]
    c17 = result["conditions"]["17"]
    assert c17["required"] == pytest.approx(0.01 ** -0.3 * lam_max + result["bounds"]["C_M"])
    # The bound comes from the compiled model; check it against the independent derivation.
    chain = Chain.from_dae(exo_dae, {f"J_drive[{i + 1}]": 0.05 for i in range(N)})
    worst = np.array(result["bounds"]["lambda_M_at"])
    M = chain.mass_matrix(worst) + np.diag(chain.j_drive)
    assert np.linalg.eigvalsh(M)[-1] == pytest.approx(lam_max, rel=1e-9)
    rng = np.random.default_rng(0)
    lo = [exo_dae.parameter(f"q_min[{i + 1}]").value for i in range(N)]
    hi = [exo_dae.parameter(f"q_max[{i + 1}]").value for i in range(N)]
    sampled = max(np.linalg.eigvalsh(chain.mass_matrix(q) + np.diag(chain.j_drive))[-1]
                  for q in rng.uniform(lo, hi, (300, N)))
    assert sampled <= lam_max * (1 + 1e-9)


def test_convergence_report_against_a_study_run(fmus, tmp_path, capsys):
    study = tmp_path / "study"
    assert main(["study", "exo-nilc", "--iterations", "3", "--duration", "11", "--start", "aligned",
                 "--out", str(study)]) == 0
    out = tmp_path / "report"
    assert main(["report", "convergence", "--study-dir", str(study), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["horizon"] == 11001
    html = (out / "report.html").read_text()
    for kind in ("ilc", "nilc"):
        joints = summary["laws"][kind]
        assert [j["joint"] for j in joints] == [1, 2, 3, 4, 5]
        for j in joints:
            predicted, cosimulated = np.array(j["predicted_norm"]), np.array(j["cosimulated_norm"])
            assert len(predicted) == len(cosimulated) == 3
            # The report flags a joint whose last co-simulated error is not within a factor
            # of 2 of its linear prediction (its criterion); the flag must tell the truth.
            departs = not 0.5 < cosimulated[-1] / predicted[-1] < 2
            assert ("departs from the linearisation" in j["verdict"]) == departs
            if kind == "ilc" and j["joint"] in (1, 2):
                # Iterations 2 and 3 are the recursion's prediction, not the shared first
                # trial: for the heavy, least-coupled joints under the linear law it holds
                # (docs/study_a.md) within the same factor of 2.
                assert np.all((cosimulated[1:] / predicted[1:] > 0.5) & (cosimulated[1:] / predicted[1:] < 2))
            assert j["lifted_sigma_max"] <= j["freq_sup"] * (1 + 1e-9)
            assert not j["monotonic"] and j["q_cutoff_hz"]  # |T| > 1 in a band (docs/study_a.md)
        assert "study run in" in html and html.count("<img") >= 10
    assert "joint 1:" in printed and "analysis" in printed
    # The typed result both sides share: what the study wrote, read back by name.
    result = StudyAResult.load(study)
    aligned = result.starts["aligned"]
    assert set(aligned.laws) == {"nilc", "ilc"} and aligned.laws["nilc"].errors[1].shape == (11001, N)
    assert np.allclose(aligned.laws["nilc"].rms_error, result.summary["controllers"]["nilc"]["rms_error"])
    assert summary["schema"] == {"name": "rehab-cosim/convergence-report", "version": 1}
    # A result of an older version is refused with what to do, not a KeyError in the report.
    old = json.loads((study / "summary.json").read_text())
    old["schema"]["version"] = 0
    (study / "summary.json").write_text(json.dumps(old))
    assert main(["report", "convergence", "--study-dir", str(study), "--out", str(tmp_path / "r2")]) == 1
    assert "version 0; this rehab-cosim reads version 1: run the study again" in capsys.readouterr().err
    del old["schema"]
    (study / "summary.json").write_text(json.dumps(old))
    with pytest.raises(SchemaError, match="without a schema version"):
        StudyAResult.load(study)


def test_a_trial_on_the_trajectory_starts_without_a_derivative_kick(fmus):
    """Aligned start: the arm starts at q_d(0), q_d'(0) and so does the velocity estimate,
    so the first command is the stored feed-forward alone (0 in trial 1, u_1(0) = 0 after)."""
    config = StudyConfig(iterations=2, duration=0.5, fmu_dir=str(fmus[("Exoskeleton5DOF", 2)].path.parent.parent))
    run = run_controller(config, "nilc")
    for iteration in (1, 2):
        assert np.max(np.abs(run["traces"][iteration]["u"][0])) <= 1e-9, iteration


def test_the_divergence_condition_is_where_the_sensitivity_exceeds_one():
    """K_d^2 < 2 K_P' J  =>  max |S| > 1 (hand case and random gains), and the quartic's sign
    decides |S| > 1 at every frequency (checked on a grid against S computed directly)."""
    from studies.theorem1 import sensitivity_peak

    peak, hz = sensitivity_peak(15.0, 5.0, 3.0, 0.5)  # 9 < 15: high-frequency amplification
    assert peak > 1.05
    peak, _ = sensitivity_peak(15.0, 5.0, 3.0, 0.2)  # 9 > 6 and 225 > 30: |S| <= 1 everywhere
    assert peak <= 1.0 + 1e-12
    rng = np.random.default_rng(1)
    w = 2 * np.pi * np.logspace(-2, 3, 2000)
    for _ in range(200):
        P, I, D, J = rng.uniform(0.1, 30), rng.uniform(0.1, 10), rng.uniform(0.1, 6), rng.uniform(0.01, 1.5)
        s = 1j * w
        above = np.abs(J * s ** 3 / (J * s ** 3 + D * s ** 2 + P * s + I)) > 1
        quartic = (D ** 2 - 2 * P * J) * w ** 4 + (P ** 2 - 2 * I * D) * w ** 2 + I ** 2
        assert np.array_equal(above, quartic < 0)
        if D ** 2 < 2 * P * J:
            assert sensitivity_peak(P, I, D, J)[0] > 1


def test_the_report_takes_the_law_from_the_study_blocks():
    """C(z) the report analyses, built from the study's NILC / ILC and velocity blocks,
    equals eq. 10's terms written out by hand: s K_p + K_i + s K_i h/(z - 1) + K_d H_v(z)."""
    import control

    from controllers import Saturation
    from studies.exo_linear import learning_operator
    from studies.exo_nilc import learning_law, velocity_estimator

    config = StudyConfig()
    h, estimator = config.step, velocity_estimator(config)
    hv = control.tf(estimator.b, estimator.a, h)
    z = np.exp(2j * np.pi * np.logspace(-2, 2.6, 50) * h)
    for kind, slope in (("ilc", 1.0), ("nilc", Saturation().slope_at_zero)):
        law = learning_law(config, kind)
        for j in range(5):
            kp, ki, kd = config.kp[j], config.ki[j], config.kd[j]
            by_hand = slope * kp + ki + slope * ki * h / (z - 1) + kd * hv(z)
            np.testing.assert_allclose(learning_operator(law, estimator, j)(z), by_hand, rtol=1e-9)  # polynomial round-off


def test_convergence_report_analyses_the_q_filter_the_study_ran_with(fmus):
    """The report takes Q from the study's own law block: |Q|^2 |T| over frequency, with the
    zero-phase filter in the predictions (previously Q was left out)."""
    from dataclasses import replace

    from studies.convergence_report import analyse_study

    fmu_dir = str(fmus[("Exoskeleton5DOF", 2)].path.parent.parent)
    base = StudyConfig(iterations=2, duration=1.0, fmu_dir=fmu_dir)
    plain, filtered = (analyse_study(replace(base, q_filter_hz=q)) for q in (None, 1.0))
    for a, b in zip(plain["laws"]["ilc"]["rows"], filtered["laws"]["ilc"]["rows"]):
        ra, rb = a["result"], b["result"]
        high = ra.frequencies_hz > 10.0
        assert np.all(rb.gain[high] < 1e-3 * ra.gain[high])  # |Q(10 Hz)|^2 ~ 1e-4
        assert rb.freq_sup < ra.freq_sup
        assert not np.allclose(a["predicted_norm"][1:], b["predicted_norm"][1:])
