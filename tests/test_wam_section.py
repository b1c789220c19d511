"""Study B, one section: the blocks around the WAM, the estimator on the virtual patient's
FMU, full against zero gravity compensation, and a patient too weak for the resistance."""

import json

import numpy as np
import pytest

from controllers import ImpedanceRLS
from controllers.arm import NullSpaceHold, ResistanceController
from controllers.cue import ReachingCue
from cosim.causalize import causalize
from cosim.cli import main as cli
from cosim.modelica import library_path, load
from fmu_driver import Driver
from studies.wam_patients import PATIENTS
from studies.wam_section import POSTURE, SectionConfig, _arm, main, maximal_resistance, run_section

A = np.array([0.45, -0.15, 0.25])
B = np.array([0.45, 0.15, 0.35])


@pytest.fixture(scope="module")
def arm():
    return _arm()


def test_cue_is_the_patients_intended_path_and_feedforward():
    patient = causalize(load(library_path(), "VirtualPatient"))
    T_move, pause = 1.3, 0.4
    p = patient.parameters(T_move=T_move, T_pause=pause, F_anticipated=8.0,
                           **{f"x_A[{k + 1}]": A[k] for k in range(3)}, **{f"x_B[{k + 1}]": B[k] for k in range(3)})
    names = [n.name for n in patient.dae.algebraics]
    cue = ReachingCue(A, B, T_move, pause, 1e-3, load=8.0)
    for t in np.linspace(0, 3 * cue.cycle, 157):
        z = np.asarray(patient.algebraics(t, [0, 0], np.zeros(6), p)).ravel()
        intended = [z[names.index(f"{v}[{k}]")] for v in ("x_int", "v_int", "F_ff") for k in (1, 2, 3)]
        out = cue.update(t, {})
        np.testing.assert_allclose(np.r_[out["x"], out["v"], out["F_load"]], intended, atol=1e-12)


def test_inverse_kinematics_reaches_the_target_or_says_why(arm):
    target = arm.hand_position(POSTURE) + np.array([0.0, -0.15, -0.05])
    q = arm.inverse_kinematics(target, POSTURE, fixed=2)
    np.testing.assert_allclose(arm.hand_position(q), target, atol=1e-10)
    assert q[2] == POSTURE[2]
    with pytest.raises(ValueError, match="out of reach"):
        arm.inverse_kinematics(np.array([2.0, 0.0, 0.0]), POSTURE, fixed=2)


def test_null_space_hold_never_pushes_the_hand(arm):
    hold = NullSpaceHold(arm, POSTURE, kp=20.0, kd=2.0, sample_time=1e-3)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = POSTURE + rng.normal(scale=0.2, size=4)
        u = hold.update(0.0, {"q": q, "qd": rng.normal(size=4)})["u"]
        hand_force = np.linalg.lstsq(arm.jacobian_transpose(q), u, rcond=None)[0]
        assert np.linalg.norm(arm.jacobian_transpose(q) @ hand_force) < 1e-9 * max(1.0, np.linalg.norm(u))
        assert np.linalg.norm(u) > 0


def test_resistance_stays_within_its_torque_share(arm):
    share = np.array([5.0, 4.0, 3.0, 3.0])
    ctrl = ResistanceController(arm, 1e-3, tau_limit=share)
    out = ctrl.update(0.0, {"q": POSTURE, "v": np.array([0.0, 0.3, 0.1]), "f_cmd": np.array([60.0])})
    torque = arm.jacobian_transpose(POSTURE) @ out["F"]
    assert np.all(np.abs(torque) <= share * (1 + 1e-12)) and ctrl.limited == 1
    assert out["F"] @ np.array([0.0, 0.3, 0.1]) < 0  # still against the motion
    assert np.linalg.norm(out["F"]) < 60.0  # cut below the 60 N commanded


def drive_patient(fmus, K, B_damp, quality=1.0, T=0.01, seconds=12.0, change_at=6.0, lambda_min=0.98):
    """The patient FMU held still at A (x_B = x_A, impedance independent of activation), the
    hand moved by a known multi-sine; RLS on its force and the deflection A - x."""
    d = Driver(str(fmus[("VirtualPatient", 2)].path))
    d.instantiate()
    still = {**{f"x_A[{k + 1}]": A[k] for k in range(3)}, **{f"x_B[{k + 1}]": A[k] for k in range(3)}}
    d.initialize(tolerance=1e-10, values={**still, "K_active": 0.0, "B_active": 0.0, "K_rest": K[0],
                                          "B_rest": B_damp[0], "quality": quality, "F_max": 500.0})
    rls = ImpedanceRLS(T, sigma0=50.0, lambda_min=lambda_min, axes=3)
    freq = np.array([[0.7, 1.9, 3.1], [1.1, 2.3, 0.5], [0.9, 2.9, 1.6]])
    estimates = []
    for k in range(int(round(seconds / T))):
        t = k * T
        if abs(t - change_at) < T / 2:
            d.set({"K_rest": K[1], "B_rest": B_damp[1]})
        dx = 0.02 * np.sin(2 * np.pi * freq * t).sum(axis=1)
        dv = 0.02 * (2 * np.pi * freq * np.cos(2 * np.pi * freq * t)).sum(axis=1)
        d.set({**{f"x[{i + 1}]": A[i] + dx[i] for i in range(3)}, **{f"v[{i + 1}]": dv[i] for i in range(3)}})
        force = np.array(d.get([f"F[{i + 1}]" for i in range(3)]))
        out = rls.update(t, {"f": force, "dx": -dx})
        estimates.append((out["b_e"][0], out["k_e"][0]))
        d.step(t, T)
    d.free()
    return np.array(estimates)


def test_rls_recovers_the_virtual_patients_impedance_and_tracks_a_step(fmus):
    T, change = 0.01, 600
    est = drive_patient(fmus, K=(300.0, 450.0), B_damp=(12.0, 20.0), T=T)
    before, after = est[change - 1], est[-1]
    # Noise-free: only the forgetting lag is left; 5 % is the settling band used below.
    assert before == pytest.approx([12.0, 300.0], rel=0.05)
    assert after == pytest.approx([20.0, 450.0], rel=0.05)
    def settle(est):  # samples after the step until the estimate stays within 5 %
        error = np.abs(est[change:] / [20.0, 450.0] - 1).max(axis=1)
        late = np.flatnonzero(error > 0.05)
        return int(late[-1]) + 1 if len(late) else 0
    # Old data keep a weight of at least lambda_min^k after k samples, and the 12 -> 20 N s/m
    # step leaves an error of 0.4 x that weight: within 5 % needs 0.98^k <= 0.125, k >= 103.
    # With no forgetting (lambda = 1) the 600 old samples weigh 600 / (600 + k): k >= 4200,
    # beyond the 600 samples left in the run.
    assert np.log(0.125) / np.log(0.98) <= settle(est) < 600
    fixed = drive_patient(fmus, K=(300.0, 450.0), B_damp=(12.0, 20.0), T=T, lambda_min=1.0)
    assert np.abs(fixed[-1] / [20.0, 450.0] - 1).max() > 0.05  # still off at the end


def test_motor_noise_degrades_the_estimate_gracefully(fmus):
    clean = drive_patient(fmus, K=(300.0, 300.0), B_damp=(12.0, 12.0))
    noisy = drive_patient(fmus, K=(300.0, 300.0), B_damp=(12.0, 12.0), quality=0.0)  # 30 % noise
    truth = np.array([12.0, 300.0])
    error = lambda est: np.abs(est[300:] / truth - 1)  # after the first 3 s
    # Clean: the model is exactly the regression f = b v + k x, so only round-off and the
    # first-order-hold of the FMU step remain (well under 1 %).
    assert error(clean).max() < 0.01
    assert error(noisy).mean() > error(clean).mean()
    # 30 % multiplicative force noise over an effective window of (1 + lambda) / (1 - lambda)
    # = 99 samples spreads a well-excited estimate by about 0.3 sqrt(1 / 99) = 3 %: the mean
    # may be 4x that, the worst of 900 correlated samples 12x. lambda = 0.95: 4.8 %, 12x is 0.6.
    assert np.all(error(noisy).mean(axis=0) < 0.12) and np.all(error(noisy).max(axis=0) < 0.35)
    # Fast forgetting under the same noise: worse, but bounded (P stays positive definite).
    fast = drive_patient(fmus, K=(300.0, 300.0), B_damp=(12.0, 12.0), quality=0.0, lambda_min=0.95)
    assert np.all(np.isfinite(fast)) and np.all(error(fast).max(axis=0) < 0.6)


@pytest.fixture(scope="module")
def both_gravities(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("wam-section")
    config = SectionConfig(patient="R1", resistance=5.0, cycles=2, perturbation=4.0,
                           fmu_dir=str(fmus[("WAM4DOF", 2)].path.parent.parent))
    return main(config, ["full", "zero"], out), out


def test_zero_gravity_compensation_raises_the_estimated_impedance(both_gravities):
    """SPEC Fig. 7's direction, with the limb excited by a 4 N RMS multisine; the estimates
    against the patient model's own mean impedance (measured: k_e 244 / 528 vs K 223 / 529 N/m,
    b_e 10.2 / 16.4 vs B 10.1 / 22.9 N s/m, full / zero).

    Each estimate must lie close enough to the model that the two conditions stay apart:
    within r of the model with (1 + r) Z_full < (1 - r) Z_zero, i.e. r < (Z_zero - Z_full) /
    (Z_zero + Z_full), computed from the model's own values (about 0.4 for both here)."""
    summary, out = both_gravities
    comparison = summary["gravity_comparison"]
    assert comparison["comparable"]
    assert comparison["higher_with_zero"] == {"b_e_N_s_m": True, "k_e_N_m": True}
    model = comparison["model"]
    for estimated, true in (("k_e_N_m", "K_N_m"), ("b_e_N_s_m", "B_N_s_m")):
        full, zero = model["full"][true], model["zero"][true]
        r = (zero - full) / (zero + full)
        for gravity in ("full", "zero"):
            assert comparison[gravity][estimated] == pytest.approx(model[gravity][true], rel=r)
    for gravity, section in summary["sections"].items():
        assert section["completed"] and section["completed_cycles"] == 2
        assert 4.5 < section["mean_resistance_N"] <= 5.0  # 5 N commanded; applied can only be less (torque-share cuts), 10 % allowed
        assert (out / f"hand_path_R1_{gravity}.png").stat().st_size > 10_000
        assert np.load(out / section["traces"])["wam.p"].shape[1] == 3
    json.loads((out / "summary.json").read_text())


def test_section_measures_are_consistent(both_gravities):
    section = both_gravities[0]["sections"]["full"]
    for cycle in section["cycles"]:
        for reach in cycle["reaches"]:
            assert reach["completed"] and reach["closest_to_target_m"] < 0.03  # TARGET_TOLERANCE (3 cm)
            assert 0.25 < reach["path_m"] < 0.5  # a 0.3 m reach less the slow ends, jiggled by the perturbation
            assert reach["mean_speed_m_s"] == pytest.approx(reach["path_m"] / reach["movement_time_s"])
            assert reach["sparc"] < 0 and reach["ldlj"] < 0 and reach["S_m"] > 0


def test_a_patient_weaker_than_the_resistance_cannot_complete(fmus):
    strength = PATIENTS["R3"].F_max
    config = SectionConfig(patient="R3", resistance=1.5 * strength, cycles=1,
                           fmu_dir=str(fmus[("WAM4DOF", 2)].path.parent.parent))
    summary = run_section(config)
    assert not summary["completed"] and summary["completed_cycles"] == 0
    assert "completed 0 of 1 cycles" in summary["warning"]
    assert summary["mean_speed_cm_s"] is None
    assert all(r["progress"] < 0.8 for r in summary["cycles"][0]["reaches"])
    json.dumps(summary, allow_nan=False)  # no NaN anywhere


def test_maximal_resistance_test_finds_the_patients_strength(fmus, arm):
    config = SectionConfig(patient="R3", fmu_dir=str(fmus[("WAM4DOF", 2)].path.parent.parent))
    result = maximal_resistance(config, tolerance=1.0, arm=arm)
    strength = PATIENTS["R3"].F_max
    assert 0.85 * strength <= result["max_resistance_N"] <= 1.1 * strength
    assert not result["robot_limited"]
    assert [p["completed"] for p in result["probes"]][0]


def test_the_section_step_is_converged(fmus, arm):
    from dataclasses import replace

    from studies.wam_section import all_reaches, simulate_section

    config = SectionConfig(patient="R2", cycles=1, fmu_dir=str(fmus[("WAM4DOF", 2)].path.parent.parent))
    runs = [all_reaches(simulate_section(replace(config, step=h), arm)) for h in (5e-4, config.step)]
    for fine, coarse in zip(*runs):
        for key in ("mean_speed_m_s", "mean_resistance_N", "movement_time_s"):
            assert coarse[key] == pytest.approx(fine[key], rel=0.02), key
        assert coarse["S_m"] == pytest.approx(fine["S_m"], rel=0.05)  # a third derivative: 3.5 % seen


def test_one_definition_of_the_resistance_overcome():
    """Reaches in which the hand moved count with their mean |F_res| while moving; a stalled
    reach (no movement) is left out; a section with no movement overcame 0 N. The programme's
    eq. 1 input is the same function."""
    from studies.wam_programme import _section_means
    from studies.wam_section import mean_resistance_overcome

    reaches = [{"movement_time_s": 1.2, "mean_resistance_N": 12.0, "mean_speed_m_s": 0.2},
               {"movement_time_s": 0.0, "mean_resistance_N": 0.0, "mean_speed_m_s": 0.0},
               {"movement_time_s": 0.9, "mean_resistance_N": 14.0, "mean_speed_m_s": 0.1}]
    assert mean_resistance_overcome(reaches) == 13.0  # not 26 / 3: the stall overcame nothing
    assert _section_means(reaches) == (pytest.approx(10.0), 13.0)
    assert mean_resistance_overcome([reaches[1]]) == 0.0


def test_instrumental_estimation_needs_its_instrument(capsys):
    with pytest.raises(ValueError, match="needs a perturbation"):
        SectionConfig(rls_instrument=True)
    assert cli(["study", "wam-section", "--instrumental"]) == 2
    assert "--instrumental needs --perturbation" in capsys.readouterr().err
