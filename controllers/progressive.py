"""Study B's hierarchical resistance control (SPEC study B, eqs. 1 and 5-7).

Upper level, once per training section i (:class:`ProgressiveResistance`, eq. 1):

    f_ini(i+1) = f_ini(i) + u_f |fbar_res(i) - fbar_res(i-1)|,   u_f += du_f(dvbar, dfbar_res)

Lower level, inside a section (:class:`ImpedanceTrigger`, eqs. 5-7): every 5 cycles the mean
estimated damping and stiffness of the window are compared with the previous window's;
when the change lies in a trigger band (8 <= |db| <= 20 or 40 <= |dk| <= 65, and neither
beyond its upper bound, which marks a disturbance, not the limb), u_v += du_v(db, dk) and

    f_trig(j+1) = f_trig(j) + u_v |vbar(j) - vbar(j-1)|

The training resistance is f_ini + f_trig (never below 0). The coefficients u_f and u_v
start at 0 (the paper does not give them), so the fuzzy rules alone set the first
direction; u_v carries over between sections, f_trig restarts at 0 with every section
(the upper level has folded the section's outcome into f_ini).

Where the paper's text allows more than one reading, the default is the one above and the
others are options (studies.wam_readings measures how the verdict moves with them):
eq. 1's fuzzy output as the increment of u_f (``accumulate=True``) or as u_f itself; the
trigger on a change of b *or* k (``rule="or"``) or of both; the change against the
previous window (``reference="previous"``) or against the window of the last firing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.blocks import Block

from .fuzzy import FuzzyMap

__all__ = ["B_BAND", "K_BAND", "first_section_resistance", "trigger_decision",
           "ProgressiveResistance", "ImpedanceTrigger"]

B_BAND = (8.0, 20.0)
"""Trigger band of the change of mean damping |db|, N s/m."""
K_BAND = (40.0, 65.0)
"""Trigger band of the change of mean stiffness |dk|, N/m."""
ONSET = 0.02
"""Hand speed (m/s) above which a sample counts towards the window's mean speed."""


def first_section_resistance(max_tests, fraction: float = 0.6) -> float:
    """60-65 % of the largest of the maximal-load tests (clinical progressive resistance)."""
    if not 0.6 <= fraction <= 0.65:
        raise ValueError(f"the first section uses 60-65 % of the maximal load, not {100 * fraction:g} %")
    tests = np.asarray(max_tests, float)
    if tests.size == 0 or not np.all(np.isfinite(tests)) or np.any(tests < 0):
        raise ValueError(f"maximal-load tests must be finite and non-negative, not {max_tests}")
    return float(fraction * tests.max())


TRIGGER_RULES = ("or", "and")
TRIGGER_REFERENCES = ("previous", "firing")


def trigger_decision(db: float, dk: float, b_band=B_BAND, k_band=K_BAND, rule: str = "or") -> str:
    """'rejected' if either change is beyond its band's upper bound, 'fired' if either
    (``rule="and"``: both) lies in its band, else 'quiet'."""
    if abs(db) > b_band[1] or abs(dk) > k_band[1]:
        return "rejected"
    in_b, in_k = abs(db) >= b_band[0], abs(dk) >= k_band[0]
    if (in_b and in_k) if rule == "and" else (in_b or in_k):
        return "fired"
    return "quiet"


@dataclass
class ProgressiveResistance:
    """The upper-level supervisor (eq. 1): sets each section's base resistance."""

    supervisor: FuzzyMap
    f_ini: float
    u_f: float = 0.0
    history: list = field(default_factory=list)
    accumulate: bool = True
    """The fuzzy output is the increment du_f of u_f (True) or u_f itself (False)."""

    def end_of_section(self, mean_speed_cm_s: float, mean_resistance_N: float) -> float:
        """Record section i's mean speed and overcome resistance; return f_ini(i+1)."""
        if not (np.isfinite(mean_speed_cm_s) and np.isfinite(mean_resistance_N)):
            raise ValueError(f"section means must be finite, not {mean_speed_cm_s}, {mean_resistance_N}")
        entry = {"f_ini": self.f_ini, "u_f": self.u_f, "vbar_cm_s": mean_speed_cm_s,
                 "fbar_res_N": mean_resistance_N}
        if self.history:
            dv = mean_speed_cm_s - self.history[-1]["vbar_cm_s"]
            df = mean_resistance_N - self.history[-1]["fbar_res_N"]
            du = self.supervisor(dv, df)
            self.u_f = self.u_f + du if self.accumulate else du
            self.f_ini = max(self.f_ini + self.u_f * abs(df), 0.0)
            entry.update(dvbar=dv, dfbar_res=df, du_f=du)
        self.history.append(entry)
        return self.f_ini


class ImpedanceTrigger(Block):
    """The lower-level triggered controller as a block: inputs ``b_e``, ``k_e`` (the
    estimator's outputs) and ``v`` (hand velocity); output ``f_cmd`` = f_ini + f_trig, N.

    ``cycle`` is the duration of one training cycle; a window is ``window_cycles`` cycles
    from the section's start, closed at the sample nearest its end (so a section of whole
    windows, 15 cycles = 3 windows, compares 2 + 1 = all three: the first against nothing,
    then two comparisons); a trailing partial window is not compared. :attr:`events` lists
    every window comparison of the section. ``rule`` and ``reference``: see the module's
    readings (the change is measured against the previous window or, with
    ``reference="firing"``, against the window of the section's last firing, or its first)."""

    def __init__(self, controller: FuzzyMap, f_ini: float, cycle: float, sample_time: float,
                 window_cycles: int = 5, u_v: float = 0.0, b_band=B_BAND, k_band=K_BAND,
                 rule: str = "or", reference: str = "previous"):
        super().__init__(inputs={"b_e": 1, "k_e": 1, "v": 3}, outputs={"f_cmd": 1},
                         sample_time=sample_time, feedthrough=False)
        if not cycle > 0 or window_cycles < 1:
            raise ValueError("cycle must be positive and window_cycles >= 1")
        self.controller, self.f_ini, self.u_v = controller, float(f_ini), float(u_v)
        if rule not in TRIGGER_RULES or reference not in TRIGGER_REFERENCES:
            raise ValueError(f"rule must be one of {TRIGGER_RULES} and reference one of {TRIGGER_REFERENCES}, "
                             f"not {rule!r}, {reference!r}")
        self.window = window_cycles * cycle
        self.b_band, self.k_band, self.rule, self.reference = b_band, k_band, rule, reference
        self.reset()

    def reset(self) -> None:
        self.f_trig = 0.0
        self.events: list[dict] = []
        self._index = 0
        self._sums = np.zeros(3)  # b_e, k_e, samples
        self._speed = np.zeros(2)  # speed sum, moving samples
        self._previous = None
        self._base = None  # the impedance the change is measured against

    def _close_window(self, t: float) -> None:
        n = max(self._sums[2], 1)
        means = {"b": self._sums[0] / n, "k": self._sums[1] / n,
                 "vbar_cm_s": 100 * self._speed[0] / max(self._speed[1], 1)}
        decision = None
        if self._previous is not None:
            db, dk = means["b"] - self._base["b"], means["k"] - self._base["k"]
            decision = trigger_decision(db, dk, self.b_band, self.k_band, self.rule)
            event = {"time": t, "window": self._index + 1, "db": db, "dk": dk, "decision": decision}
            if decision == "fired":
                du = self.controller(db, dk)
                self.u_v += du
                self.f_trig += self.u_v * abs(means["vbar_cm_s"] - self._previous["vbar_cm_s"])
                event.update(du_v=du)
            self.events.append({**event, "u_v": self.u_v, "f_trig": self.f_trig})
        if self._base is None or self.reference == "previous" or decision == "fired":
            self._base = means
        self._previous = means
        self._sums[:], self._speed[:] = 0, 0
        self._index += 1

    def update(self, t, inputs):
        # A window ends at the sample nearest its end time: half a sample of slack, so that
        # round-off in t (a section of 15 cycles ends at 3 windows "minus 1e-15") cannot
        # drop the last window's comparison.
        if int((t + 0.5 * self.sample_time) // self.window) > self._index:
            self._close_window(t)
        self._sums += (inputs["b_e"][0], inputs["k_e"][0], 1)
        speed = float(np.linalg.norm(inputs["v"]))
        if speed > ONSET:
            self._speed += (speed, 1)
        return {"f_cmd": np.array([self.resistance])}

    @property
    def resistance(self) -> float:
        return max(self.f_ini + self.f_trig, 0.0)

    def initial_outputs(self):
        return {"f_cmd": np.array([self.resistance])}
