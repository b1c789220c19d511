"""Study B's fuzzy systems and hierarchical resistance control (eqs. 1, 5-7)."""

import numpy as np
import pytest

from controllers.fuzzy import LABELS, TRIGGER_RULES, UPPER_RULES, FuzzyMap, trigger_controller, upper_supervisor
from controllers.progressive import (ImpedanceTrigger, ProgressiveResistance, first_section_resistance,
                                     trigger_decision)

# Centroid of each output set on [-1.5, 1.5]: shoulders at +-1.25, inner triangles at +-0.75, 0.
CENTROID = {"NB": -1.25, "NS": -0.75, "ZE": 0.0, "PS": 0.75, "PB": 1.25}


@pytest.mark.parametrize("system, table", [(upper_supervisor(), UPPER_RULES), (trigger_controller(), TRIGGER_RULES)])
def test_output_at_each_rule_centre_is_the_rules(system, table):
    for i, x in enumerate(system.centres(0)):
        for j, y in enumerate(system.centres(1)):
            out = system(x, y)
            expected = CENTROID[table[i][j]]
            if expected:
                assert np.sign(out) == np.sign(expected), (LABELS[i], LABELS[j], out)
            # Only that rule fires at a centre: its set's centroid, to two steps (0.01) of
            # the 301-point output grid the centroid is computed on.
            assert out == pytest.approx(expected, abs=0.02), (LABELS[i], LABELS[j])


def test_upper_supervisor_rule_table_is_spec():
    # SPEC's row for dvbar = PS: PS PS ZE PS PS; a few cells by value.
    s = upper_supervisor()
    for dvbar, dfres, label in ((0.75, -5.0, "PS"), (-1.5, -5.0, "NB"), (1.5, 5.0, "PB"), (-1.5, 5.0, "NB")):
        assert s(dvbar, dfres) == pytest.approx(CENTROID[label], abs=0.02)  # as above
    assert s(0.75, 0.0) == pytest.approx(0.0, abs=1e-9)


def test_surfaces_are_monotone_where_the_rules_are():
    # Every column of SPEC's table is non-decreasing in dvbar: so is the surface.
    _, _, Z = upper_supervisor().surface(41)
    assert np.diff(Z, axis=1).min() > -1e-9
    _, _, Z = trigger_controller().surface(41)  # our table: non-decreasing in db and dk
    assert np.diff(Z, axis=0).min() > -1e-9 and np.diff(Z, axis=1).min() > -1e-9
    assert Z[-1, -1] == pytest.approx(1.25, abs=0.02) and Z[0, 0] == pytest.approx(-1.25, abs=0.02)  # PB, NB


def test_fuzzy_inputs_are_clipped_and_checked():
    s = upper_supervisor()
    assert s(10.0, 50.0) == pytest.approx(s(1.5, 5.0))
    with pytest.raises(ValueError, match="finite"):
        s(np.nan, 0.0)
    with pytest.raises(ValueError, match="unknown labels"):
        FuzzyMap((0, 1), (0, 1), (0, 1), [["XX"] * 5] * 5)


def test_trigger_bands_and_upper_bound_rejection():
    assert trigger_decision(7.9, 39.9) == "quiet"
    assert trigger_decision(8.0, 0.0) == "fired" and trigger_decision(-20.0, 0.0) == "fired"
    assert trigger_decision(0.0, 40.0) == "fired" and trigger_decision(0.0, -65.0) == "fired"
    assert trigger_decision(20.1, 0.0) == "rejected" and trigger_decision(0.0, -65.1) == "rejected"
    assert trigger_decision(10.0, 70.0) == "rejected"  # an outlier in either vetoes


def test_trigger_and_rule_needs_both_changes_in_their_bands():
    assert trigger_decision(8.0, 0.0, rule="and") == "quiet" and trigger_decision(0.0, 40.0, rule="and") == "quiet"
    assert trigger_decision(-8.0, 40.0, rule="and") == "fired"
    assert trigger_decision(10.0, 70.0, rule="and") == "rejected"


def feed_windows(trigger, means, window, h, speeds=None):
    """Step ``trigger`` through windows of constant (b_e, k_e) means; its f_cmd per sample."""
    speeds = speeds or [0.1] * len(means)
    resistance = []
    for k in range(int(round(len(means) * window / h))):
        t = k * h
        b, kk = means[int(t // window)]
        v = np.array([0.0, speeds[int(t // window)], 0.0])
        resistance.append(trigger.update(t, {"b_e": np.array([b]), "k_e": np.array([kk]), "v": v})["f_cmd"][0])
    return resistance


def test_trigger_against_the_last_firing_accumulates_slow_drift():
    """k drifts +25 N/m a window: never a firing against the previous window, but against the
    window of the last firing (at first, the first window) it fires every second window."""
    cycle, h = 2.0, 0.01
    means = [(10, 300 + 25 * i) for i in range(6)]
    previous = ImpedanceTrigger(trigger_controller(), f_ini=10.0, cycle=cycle, sample_time=h)
    feed_windows(previous, means, 5 * cycle, h)
    assert [e["decision"] for e in previous.events] == ["quiet"] * 4
    firing = ImpedanceTrigger(trigger_controller(), f_ini=10.0, cycle=cycle, sample_time=h, reference="firing")
    feed_windows(firing, means, 5 * cycle, h)
    assert [e["decision"] for e in firing.events] == ["quiet", "fired", "quiet", "fired"]
    assert [e["dk"] for e in firing.events] == pytest.approx([25, 50, 25, 50])
    with pytest.raises(ValueError, match="reference"):
        ImpedanceTrigger(trigger_controller(), f_ini=10.0, cycle=cycle, sample_time=h, reference="last")


def test_trigger_fires_exactly_when_the_window_means_enter_the_bands():
    cycle, h = 2.0, 0.01
    window = 5 * cycle
    # Window means of (b_e, k_e); the changes compared at the end of windows 2-6:
    # +50 k (fires) | +5 k (quiet) | +90 k (rejected) | -12 b (fires) | +25 b (rejected).
    means = [(10, 300), (10, 350), (10, 355), (10, 445), (-2, 445), (23, 445), (23, 445)]
    trigger = ImpedanceTrigger(trigger_controller(), f_ini=10.0, cycle=cycle, sample_time=h)
    speeds = [0.10, 0.12, 0.13, 0.11, 0.10, 0.12, 0.12]
    resistance = feed_windows(trigger, means, window, h, speeds)
    decisions = [e["decision"] for e in trigger.events]
    assert decisions == ["fired", "quiet", "rejected", "fired", "rejected"]
    assert [e["time"] for e in trigger.events] == pytest.approx([window * i for i in range(2, 7)])
    fired = [e for e in trigger.events if e["decision"] == "fired"]
    assert fired[0]["dk"] == pytest.approx(50.0) and fired[0]["du_v"] > 0  # stiffer: u_v up
    assert fired[1]["db"] == pytest.approx(-12.0) and fired[1]["du_v"] < 0  # less damped: u_v down
    # eq. 7 at the first firing: f_trig = u_v |vbar(2) - vbar(1)| = u_v * 2 cm/s.
    assert fired[0]["f_trig"] == pytest.approx(fired[0]["u_v"] * 2.0)
    assert resistance[0] == 10.0 and resistance[-1] == pytest.approx(10.0 + trigger.f_trig)
    trigger.reset()
    assert trigger.f_trig == 0.0 and trigger.events == [] and trigger.u_v == fired[1]["u_v"]


def test_progressive_resistance_follows_eq_1():
    upper = ProgressiveResistance(upper_supervisor(), f_ini=9.0)
    assert upper.end_of_section(20.0, 9.0) == 9.0  # the first section has nothing to compare
    f2 = upper.end_of_section(21.5, 13.0)  # faster (PB) and stronger (dfres +4 N, PS-PB)
    du = upper_supervisor()(1.5, 4.0)
    assert du > 0.7 and upper.u_f == pytest.approx(du)
    assert f2 == pytest.approx(9.0 + du * 4.0)
    f3 = upper.end_of_section(20.0, 11.0)  # slower and weaker: u_f falls
    assert upper.u_f < du and f3 == pytest.approx(f2 + upper.u_f * 2.0)
    with pytest.raises(ValueError, match="finite"):
        upper.end_of_section(np.nan, 1.0)


def test_eq_1_read_with_the_fuzzy_output_as_u_f_itself():
    upper = ProgressiveResistance(upper_supervisor(), f_ini=9.0, accumulate=False)
    upper.end_of_section(20.0, 9.0)
    f2 = upper.end_of_section(21.5, 13.0)
    f3 = upper.end_of_section(21.5, 11.0)  # as fast, weaker: du_f of (0, -2) replaces u_f
    du = upper_supervisor()(0.0, -2.0)
    assert upper.u_f == pytest.approx(du) and f3 == pytest.approx(f2 + du * 2.0)


def test_first_section_is_60_to_65_percent_of_the_best_maximal_test():
    assert first_section_resistance([10, 12, 11.5], 0.6) == pytest.approx(7.2)
    assert first_section_resistance([10, 12, 11.5], 0.65) == pytest.approx(7.8)
    with pytest.raises(ValueError, match="60-65"):
        first_section_resistance([10], 0.7)


def test_every_whole_window_of_a_section_is_compared_whatever_its_length():
    """15 cycles are 3 windows, 2 comparisons, for any cycle duration: the section's last
    sample (t = 3 windows, up to round-off) closes the third window. Before the fix,
    int(t // window) rounded down at that sample for 36 % of these lengths."""
    h = 2e-3
    for cycle in np.linspace(1.9, 2.6, 71):
        duration = round(15 * cycle / h) * h  # as a section's trial length
        trigger = ImpedanceTrigger(trigger_controller(), f_ini=10.0, cycle=cycle, sample_time=h)
        inputs = {"b_e": np.array([10.0]), "k_e": np.array([300.0]), "v": np.array([0.0, 0.1, 0.0])}
        for k in range(round(duration / h) + 1):
            trigger.update(k * h, inputs)
        assert [e["window"] for e in trigger.events] == [2, 3], cycle
        # A trailing partial window (here half a window more) is not compared.
        for k in range(round(duration / h) + 1, round((duration + 2.5 * cycle) / h) + 1):
            trigger.update(k * h, inputs)
        assert len(trigger.events) == 2, cycle
