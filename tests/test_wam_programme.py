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


def busso(F_pre, k1, k3, daily_impulse: dict, days: int) -> np.ndarray:
    """F_max on days 0..days-1 by Busso's (2003) variable dose-response, written apart from
    studies.wam_training as three first-order filters: fitness g (tau1 = 42 d), the fatigue
    sensitivity s (tau3 = 2.3 d, today's impulse included) that sets today's fatigue gain
    k2 = k3 s, and the fatigue H (tau2 = 7 d) fed with k2 w; F = F_pre + k1 g - H."""
    g = s = H = 0.0
    out = []
    for d in range(days):
        out.append(F_pre + k1 * g - H)
        w = daily_impulse.get(d, 0.0)
        s = np.exp(-1 / 2.3) * s + w
        g, H = np.exp(-1 / 42) * (g + w), np.exp(-1 / 7) * (H + k3 * s * w)
    return np.array(out)


def test_busso_model_is_the_variable_dose_response_filter():
    adaptation = Adaptation(k1=0.05, alpha=0.3, v_post=0.6, n_ref=3360, k3=0.002)
    state = TrainingState(R1, adaptation, model="busso")
    impulses = {0: 10.0, 2: 25.0, 3: 4.0, 9: 30.0, 30: 8.0}
    for day, w in impulses.items():
        state.impulses[day] = w
    np.testing.assert_allclose([state.strength(d) for d in range(80)],
                               np.maximum(busso(R1.F_max, 0.05, 0.002, impulses, 80), 0.2 * R1.F_max), rtol=1e-12)
    with pytest.raises(ValueError, match="training model"):
        TrainingState(R1, adaptation, model="banister")


def test_busso_calibration_agrees_at_the_reference_dose_and_penalises_more():
    """Under the reference dose both models end at the same strength and k2 settles at 2 k1;
    a doubled dose gains exactly twice as much in the linear model, less in Busso's, and a
    tripled one less than the reference dose (the inverted U)."""
    ff = Adaptation(k1=0.05, alpha=0.3, v_post=0.6, n_ref=3360)
    bu = wam_calibration.busso_adaptation(ff)
    per_day = 2 * CYCLES * SECTIONS_PER_DAY * (wam_calibration.REFERENCE_LOAD - 0.3) / 0.7
    gains = {}
    for model, adaptation in (("fitness-fatigue", ff), ("busso", bu)):
        for dose in (1, 2, 3):
            state = TrainingState(R1, adaptation, model=model)
            state.impulses = {float(d): dose * per_day for d in training_days(16)}
            gains[model, dose] = state.contribution(112)
    assert gains["busso", 1] == pytest.approx(gains["fitness-fatigue", 1], rel=1e-9)
    assert gains["fitness-fatigue", 2] == pytest.approx(2 * gains["fitness-fatigue", 1], rel=1e-12)
    assert gains["busso", 2] < 1.5 * gains["busso", 1] and gains["busso", 3] < gains["busso", 1]
    s = sum(per_day * np.exp(-(110 - d) / 2.3) for d in training_days(16) if d <= 110)
    assert bu.k3 * s == pytest.approx(2 * bu.k1, rel=1e-6)


def test_the_readings_of_fbar_res():
    from studies.wam_section import mean_resistance_overcome

    reaches = [{"mean_resistance_N": 10.0, "movement_time_s": 1.0, "completed": True},
               {"mean_resistance_N": 6.0, "movement_time_s": 1.2, "completed": False},
               {"mean_resistance_N": 0.0, "movement_time_s": 0.0, "completed": False}]
    assert mean_resistance_overcome(reaches) == 8.0  # the reaches in which the hand moved
    assert mean_resistance_overcome(reaches, "all") == pytest.approx(16 / 3)
    assert mean_resistance_overcome(reaches, "completed") == 10.0
    assert mean_resistance_overcome(reaches[2:], "completed") == 0.0
    with pytest.raises(ValueError, match="definition"):
        mean_resistance_overcome(reaches, "best")


def test_readings_name_their_programme_and_the_sweep_runs_each_once(tmp_path):
    from studies.wam_programme import ProgrammeConfig, report_directory
    from studies.wam_readings import Readings, every_reading
    from studies.wam_sensitivity import sensitivity_configs

    assert ProgrammeConfig("R1").directory.name == "hierarchical"
    busso = Readings(training="busso", trigger_rule="and")
    assert ProgrammeConfig("R1", readings=busso).directory.name == "hierarchical+trigger_rule-and+training-busso"
    assert ProgrammeConfig("R1", "constant", readings=busso).directory.name == "constant+training-busso"
    assert report_directory(tmp_path, Readings()) == tmp_path  # a run under other readings keeps its own report
    assert report_directory(tmp_path, busso) == tmp_path / "report+trigger_rule-and+training-busso"
    assert len(every_reading()) == 48
    configs = sensitivity_configs(["R1", "R2"], 4, tmp_path)
    assert len(configs) == 2 * (48 + 2)  # the constant baseline once per training model
    assert len({c.directory for c in configs}) == len(configs)
    assert [c.patient for c in configs] == ["R1"] * 50 + ["R2"] * 50  # stopped part-way, whole patients are done
    with pytest.raises(ValueError, match="eq1 must be one of accumulated, direct"):
        Readings(eq1="sum")


def _assessment(s_m, speed, force):
    return {"S_m": {"mean": s_m}, "speed_cm_s": {"mean": speed},
            "max_force_N": {"max_resistance_N": force, "applied_N": force, "robot_limited": False}}


def test_verdicts_compare_each_hierarchical_reading_with_the_constant_baseline(tmp_path):
    from dataclasses import asdict

    from studies.wam_readings import Readings
    from studies.wam_sensitivity import _markdown, verdicts, write_figure

    def result(controller, readings, post, f_ini=5.0):
        return {"patient": "R1", "controller": controller, "readings": asdict(readings),
                "pre": _assessment(258, 18, 22), "post": _assessment(*post), "strength_post_model_N": post[2],
                "sections": [{"upper": {"f_ini": f_ini}, "trigger_events": [{"decision": "fired"}]}]}

    busso = Readings(training="busso")
    rows = verdicts([result("hierarchical", Readings(), (100, 25, 20)), result("constant", Readings(), (90, 26, 24)),
                     result("hierarchical", busso, (80, 27, 25)), result("constant", busso, (90, 26, 24))])
    by = {r["readings"]["training"]: r for r in rows}
    assert by["fitness-fatigue"]["hierarchical_better"] == 0 and by["busso"]["hierarchical_better"] == 3
    assert by["busso"]["measures"]["S_m"] == {"hierarchical": 80, "constant": 90, "hierarchical_better": True}
    assert by["busso"]["trigger_fired"] == 1 and by["busso"]["f_ini_end_N"] == 5.0
    # the baseline's patient completed no reach of the post assessment: no S_m, no speed
    unmeasured = verdicts([result("hierarchical", busso, (80, 27, 25)), result("constant", busso, (None, None, 2))])[0]
    assert unmeasured["hierarchical_better"] == 3
    assert unmeasured["measures"]["speed cm/s"] == {"hierarchical": 27, "constant": None, "hierarchical_better": True}
    assert "In 2 comparisons the constant controller's patient completed no reach" in _markdown([unmeasured], 4)
    assert (tmp_path / write_figure(rows, tmp_path)).stat().st_size > 0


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
    with pytest.raises(SystemExit):
        main(["study", "wam-programme", "--training", "banister", "--out", str(tmp_path)])
    assert "invalid choice: 'banister' (choose from 'fitness-fatigue', 'busso')" in capsys.readouterr().err
    assert main(["study", "wam-sensitivity", "--patients", "R1,R0", "--out", str(tmp_path)]) == 2
    assert "unknown patient R0" in capsys.readouterr().err
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code = main(["study", "wam-programme", "--patients", "R1", "--weeks", "1", "--out", str(tmp_path),
                     "--scheduler", "tcp://127.0.0.1:9"])
    assert code == 1 and "no Dask scheduler answered at tcp://127.0.0.1:9" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("command, module", [("wam-programme", "studies.wam_programme"),
                                             ("wam-sensitivity", "studies.wam_sensitivity")])
def test_programme_commands_interrupted_keep_their_sections(tmp_path, capsys, monkeypatch, command, module):
    import importlib

    from cosim.cli import main

    def interrupted(*args, **kwargs):
        finished = tmp_path / "R1" / "hierarchical" / "section_001.json"
        finished.parent.mkdir(parents=True)
        finished.write_text("{}")
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib.import_module(module), "main", interrupted)
    assert main(["study", command, "--patients", "R1", "--out", str(tmp_path)]) == 130
    assert "interrupted: 1 finished sections are kept" in capsys.readouterr().err
