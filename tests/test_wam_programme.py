"""Study B's programme: the training-adaptation model, the calibration's reference dose, and
the Dask-fanned programme with resume."""

import json

import numpy as np
import pytest

from cosim.atomic import ResultFileError
from studies import wam_calibration
from studies.wam_patients import PATIENTS
from studies.wam_programme import CYCLES, SECTIONS_PER_DAY, training_days
from studies.wam_training import R_MIN, Adaptation, TrainingState, reach_impulse

R1 = PATIENTS["R1"]
ADAPT = Adaptation(k1=0.05, alpha=0.3, v_post=0.6, n_ref=3360)


def test_impulse_counts_only_challenging_loads_and_overload_most():
    assert reach_impulse(0.2, True) == 0.0 and reach_impulse(R_MIN, True) == 0.0
    assert reach_impulse(0.65, True) == pytest.approx(0.5)
    assert reach_impulse(0.3, False) == 1.0  # a failed reach was a maximal effort


def test_strength_dips_after_a_hard_day_then_rises():
    state = TrainingState(R1, ADAPT)
    state.record(0, [(1.2, False)] * 30)  # an overload session
    strength = [state.strength(d) for d in range(1, 60)]
    assert min(strength[:6]) < R1.F_max  # fatigue first (k2 = 2 k1, tau2 = 7 d)
    assert max(strength[10:]) > R1.F_max  # then fitness (tau1 = 42 d)
    easy = TrainingState(R1, ADAPT)
    for day in training_days(4):
        easy.record(day, [(0.2, True)] * 30)  # too easy: no stimulus, no change
    assert easy.strength(28) == R1.F_max


def banister(F_pre, k1, daily_impulse: dict, days: int) -> np.ndarray:
    """F_max on days 0..days-1, written apart from studies.wam_training as the two first-order
    filters of Banister et al. (1975): fitness g and fatigue h, each day decaying by
    exp(-1/tau) after that day's impulse, g(d+1) = exp(-1/42) (g(d) + w(d)), h likewise with
    tau = 7 d; F = F_pre + k1 g - 2 k1 h (k2 = 2 k1)."""
    g = h = 0.0
    out = []
    for d in range(days):
        out.append(F_pre + k1 * g - 2 * k1 * h)
        w = daily_impulse.get(d, 0.0)
        g, h = np.exp(-1 / 42) * (g + w), np.exp(-1 / 7) * (h + w)
    return np.array(out)


def test_strength_is_banisters_fitness_fatigue_filter():
    """An irregular schedule: loads below the 30 % threshold (no impulse), above it, and failed
    reaches (a maximal effort, impulse 1)."""
    state = TrainingState(R1, ADAPT)
    sessions = {0: [(0.65, True)] * 20, 2: [(0.2, True)] * 30, 3: [(0.9, True)] * 5 + [(0.9, False)] * 5,
                9: [(0.5, True)] * 12, 30: [(1.1, False)] * 8}
    impulses = {0: 20 * 0.35 / 0.7, 2: 0.0, 3: 5 * 0.6 / 0.7 + 5, 9: 12 * 0.2 / 0.7, 30: 8.0}
    for day, reaches in sessions.items():
        state.record(day, reaches)
    expected = banister(R1.F_max, ADAPT.k1, impulses, 80)
    np.testing.assert_allclose([state.strength(d) for d in range(80)], expected, rtol=1e-12)
    # A period's contribution is the same filter fed with that period's impulses only.
    early = {d: w for d, w in impulses.items() if d <= 13}
    np.testing.assert_allclose([state.contribution(d, until=13) for d in range(80)],
                               banister(0.0, ADAPT.k1, early, 80), rtol=1e-12, atol=1e-15)
    assert state.contribution(10, since=14) == 0.0  # later days do not act earlier


def test_practice_makes_smoother_and_faster_up_to_the_calibrated_values():
    state = TrainingState(R1, ADAPT)
    qualities, speeds = [], []
    for day in training_days(16):
        state.record(day, [(0.65, True)] * (2 * CYCLES * SECTIONS_PER_DAY))
        qualities.append(state.quality())
        speeds.append(state.free_speed())
    assert np.all(np.diff(qualities) > 0) and np.all(np.diff(speeds) > 0)
    assert state.practised == ADAPT.n_ref and speeds[-1] == pytest.approx(ADAPT.v_post)


def test_the_reference_dose_reaches_the_calibrated_strength():
    """The calibration's closed-form factor (sum of the kernel over the reference programme)
    against Banister's filter run day by day; then k1 from it gives the target strength."""
    factor, reaches = wam_calibration.reference_impulse_factor(16)
    assert reaches == 2 * CYCLES * SECTIONS_PER_DAY * 56  # 56 training days, every other day
    per_day = 2 * CYCLES * SECTIONS_PER_DAY * (wam_calibration.REFERENCE_LOAD - 0.3) / 0.7
    filtered = banister(0.0, 1.0, {d: per_day for d in range(0, 112, 2)}, 113)[112]
    assert factor == pytest.approx(filtered, rel=1e-12)
    target = 67.6
    adaptation = Adaptation(k1=(target - R1.F_max) / filtered, alpha=0.3, v_post=0.6, n_ref=reaches)
    state = TrainingState(R1, adaptation)
    for day in training_days(16):
        state.record(day, [(wam_calibration.REFERENCE_LOAD, True)] * (2 * CYCLES * SECTIONS_PER_DAY))
    assert state.strength(7 * 16) == pytest.approx(target, rel=1e-12)


@pytest.mark.slow  # 90 s; .ci/run runs it after the default suite
def test_programme_runs_on_dask_and_resumes(fmus, tmp_path, capsys):
    from studies.wam_programme import ProgrammeConfig, main

    calibration = tmp_path / "patients.json"
    calibration.write_text(json.dumps({"patients": {"R3": {
        "pre": {"F_max": 9.0, "free_speed": 0.2, "quality": 0.3},
        "adaptation": {"k1": 0.05, "alpha": 0.3, "v_post": 0.3, "n_ref": 3360}}}}))
    fmu_dir = str(fmus[("WAM4DOF", 2)].path.parent.parent)
    out = tmp_path / "programme"
    options = dict(fmu_dir=fmu_dir, max_tests=1, calibration_file=calibration)
    main(["R3"], 1, out, workers=2, max_sections=1, **options)
    first = out / "R3" / "hierarchical" / "section_001.json"
    stamp = first.stat().st_mtime_ns
    capsys.readouterr()
    summary = main(["R3"], 1, out, workers=2, max_sections=2, **options)
    assert first.stat().st_mtime_ns == stamp  # the finished section was not redone
    assert "R3 constant: 2/2 sections" in capsys.readouterr().out  # progress, not on a terminal
    for controller in ("hierarchical", "constant"):
        sections = sorted((out / "R3" / controller).glob("section_*.json"))
        assert [s.name for s in sections] == ["section_001.json", "section_002.json"]
        record = json.loads(sections[1].read_text())
        assert record["day"] == 0 and record["section_of_day"] == 2 and record["fatigue_end"] > 0
    rows = {(r["controller"], r["measure"]): r for r in summary["table3"]}
    assert rows[("constant", "max force N")]["paper_pre"] == 9
    assert len(summary["controller_comparison"]) == 3
    assert set(summary["wall_time_s"]["per_programme"]) == {"R3 hierarchical", "R3 constant"}
    assert summary["wall_time_s"]["sections_run"] == {"R3 hierarchical": 1, "R3 constant": 1}
    assert set(summary["wall_time_s"]["baseline_per_patient"]) == {"R3"}
    assert (out / "R3" / "pre.json").exists() and not (out / "R3" / "constant" / "pre.json").exists()
    for name in ("table3.md", "fig6_base_resistance.png", "fuzzy_surfaces.png", "fig10_11_paths_and_speed.png",
                 "training_course.png"):
        assert (out / name).stat().st_size > 0
    json.loads((out / "summary.json").read_text())
    broken = out / "R3" / "constant" / "section_002.json"
    broken.write_text('{"patient_state": ')  # e.g. hand-edited
    with pytest.raises(ResultFileError, match="section_002.json: not a readable result file"):
        main(["R3"], 1, out, workers=1, max_sections=2, **options)
    with pytest.raises(ValueError, match="controller"):
        ProgrammeConfig("R3", "pid")


def test_programme_command_rejects_bad_input_with_a_clear_message(tmp_path, capsys):
    import dask

    from cosim.cli import main

    with pytest.raises(SystemExit):
        main(["study", "wam-programme", "--weeks", "0", "--out", str(tmp_path)])
    assert "--weeks: must be a whole number >= 1" in capsys.readouterr().err
    assert main(["study", "wam-programme", "--patients", "R9", "--out", str(tmp_path)]) == 2
    assert "unknown patient R9" in capsys.readouterr().err
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code = main(["study", "wam-programme", "--patients", "R1", "--weeks", "1", "--out", str(tmp_path),
                     "--scheduler", "tcp://127.0.0.1:9"])
    assert code == 1 and "no Dask scheduler answered at tcp://127.0.0.1:9" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written
