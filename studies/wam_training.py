"""How a virtual patient changes between training sessions (study B's 16-week programme).

Strength follows the fitness-fatigue impulse-response model (Banister et al. 1975; Busso
2003): every training day d_i leaves an impulse w_i, and on day d

    F_max(d) = F_max,pre + k1 sum_i w_i exp(-(d - d_i)/tau1) - k2 sum_i w_i exp(-(d - d_i)/tau2)

with tau1 = 42 days, tau2 = 7 days and k2 = 2 k1 (Banister's classic values): a hard day
lowers strength for about six days, then raises it. The impulse of a day counts its
reaches by their relative load r = resistance / F_max: a completed reach adds
(r - R_MIN)+ / (1 - R_MIN), so loads below R_MIN = 30 % of strength do not train strength
(the too-easy case stalls and, through tau1, detrains); a reach the patient could not
complete is a maximal effort and adds 1 (overload: much fatigue for a little fitness).

Practice makes movements smoother and faster by the power law of practice (Newell and
Rosenbloom 1981): after n completed reaches the movement quality is
1 - (1 - q_pre)(1 + n/N0)^(-alpha) and the unresisted speed
v_pre + (v_post - v_pre) P(n)/P(n_ref), P(n) = 1 - (1 + n/N0)^(-SPEED_EXPONENT).

k1, alpha and v_post are per-patient calibration constants (studies.wam_calibration); the
speed's exponent is fixed at a typical 0.4.

``model="busso"``: Busso's (2003) variable dose-response. The fatigue gain is no longer a
constant k2 but grows with the recent training load,

    k2(d_i) = k3 sum_{d_j <= d_i} w_j exp(-(d_i - d_j)/tau3),   tau3 = TAU_SENSITIVITY,

and each impulse's fatigue term is k2(d_i) w_i exp(-(d - d_i)/tau2): a heavy block of
training makes every further session more fatiguing (overreaching), a light one less. The
time constants tau1, tau2 stay those above, so that the two models differ only in this;
k3 is set so that under the calibration's reference dose k2 settles at K2_OVER_K1 k1 (the
two models agree there), and k1 is recalibrated to the same post strength
(studies.wam_calibration.busso_adaptation).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .wam_patients import PatientPreset

__all__ = ["TAU_FITNESS", "TAU_FATIGUE", "K2_OVER_K1", "TAU_SENSITIVITY", "TRAINING_MODELS", "R_MIN", "N0",
           "Adaptation", "TrainingState", "impulse_response", "reach_impulse", "strength_change"]

TAU_FITNESS = 42.0
TAU_FATIGUE = 7.0
K2_OVER_K1 = 2.0
TAU_SENSITIVITY = 2.3
"""tau3 of Busso's model, days: how long a session keeps the next ones more fatiguing
(a few days in Busso 2003's fits)."""
TRAINING_MODELS = ("fitness-fatigue", "busso")
R_MIN = 0.3
N0 = 100.0
"""Reaches over which practice starts to pay (the power law's offset)."""
SPEED_EXPONENT = 0.4


@dataclass(frozen=True)
class Adaptation:
    """A patient's calibrated adaptation constants."""

    k1: float
    """Strength gain per unit impulse, N."""
    alpha: float
    """Exponent of the power law of practice for the movement quality (0: no change)."""
    v_post: float
    """Unresisted speed after n_ref practised reaches, m/s."""
    n_ref: float
    """Reaches of the calibration's reference programme."""
    k3: float = 0.0
    """Busso's fatigue-sensitivity gain per unit impulse, N (model "busso" only)."""


def impulse_response(days_since) -> float:
    """Strength change per unit k1 and unit impulse, ``days_since`` days after the impulse."""
    return np.exp(-days_since / TAU_FITNESS) - K2_OVER_K1 * np.exp(-days_since / TAU_FATIGUE)


def reach_impulse(relative_load: float, completed: bool) -> float:
    """Training impulse of one reach at ``relative_load`` = resistance / strength."""
    if not completed:
        return 1.0
    return max(relative_load - R_MIN, 0.0) / (1 - R_MIN)


def strength_change(impulses: dict, day: float, adaptation: Adaptation, model: str = "fitness-fatigue",
                    since: float = 0.0, until: float = np.inf) -> float:
    """What the ``impulses`` (training day -> impulse) of the days in [since, until] before
    ``day`` add to F_max on ``day``, under ``model``."""
    counted = [(d, w) for d, w in impulses.items() if since <= d <= until and d < day]
    if model == "busso":
        def fatigue_gain(d_i):  # k2(d_i): k3 times the load up to and including d_i, decayed with tau3
            return adaptation.k3 * sum(w * np.exp(-(d_i - d) / TAU_SENSITIVITY) for d, w in impulses.items() if d <= d_i)

        return sum(w * (adaptation.k1 * np.exp(-(day - d) / TAU_FITNESS)
                        - fatigue_gain(d) * np.exp(-(day - d) / TAU_FATIGUE)) for d, w in counted)
    return adaptation.k1 * sum(w * impulse_response(day - d) for d, w in counted)


@dataclass
class TrainingState:
    """A virtual patient during the programme: the pre-training preset, the calibrated
    adaptation, and what training has done so far (impulses per day, reaches practised)."""

    pre: PatientPreset
    adaptation: Adaptation
    impulses: dict = field(default_factory=dict)
    """Training day -> impulse."""
    practised: int = 0
    """Completed reaches so far."""
    model: str = "fitness-fatigue"
    """TRAINING_MODELS: the fitness-fatigue model or Busso's variable dose-response."""

    def __post_init__(self):
        if self.model not in TRAINING_MODELS:
            raise ValueError(f"training model must be one of {TRAINING_MODELS}, not {self.model!r}")

    def strength(self, day: float) -> float:
        """F_max on ``day`` (impulses of earlier days only)."""
        return max(self.pre.F_max + self.contribution(day), 0.2 * self.pre.F_max)

    def contribution(self, day: float, since: float = 0.0, until: float = np.inf) -> float:
        """What the impulses of the training days in [since, until] add to F_max on ``day``
        (the contributions of disjoint periods add up; in Busso's model each impulse's
        fatigue gain comes from the whole history before it)."""
        return strength_change(self.impulses, day, self.adaptation, self.model, since, until)

    @staticmethod
    def _practice(n: float) -> float:
        return 1 - (1 + n / N0) ** -SPEED_EXPONENT

    def quality(self) -> float:
        return 1 - (1 - self.pre.quality) * (1 + self.practised / N0) ** -self.adaptation.alpha

    def free_speed(self) -> float:
        a = self.adaptation
        return self.pre.free_speed + (a.v_post - self.pre.free_speed) * self._practice(self.practised) / self._practice(a.n_ref)

    def preset(self, day: float) -> PatientPreset:
        """The patient as they come to training on ``day``."""
        return replace(self.pre, F_max=self.strength(day), quality=self.quality(), free_speed=self.free_speed())

    def record(self, day: float, reaches: list[tuple[float, bool]]) -> None:
        """Add a session's reaches, each (relative load, completed)."""
        self.impulses[day] = self.impulses.get(day, 0.0) + sum(reach_impulse(r, c) for r, c in reaches)
        self.practised += sum(1 for _, c in reaches if c)

    def to_dict(self) -> dict:
        return {"impulses": {str(d): w for d, w in self.impulses.items()}, "practised": self.practised}

    def restore(self, data: dict) -> None:
        self.impulses = {float(d): float(w) for d, w in data["impulses"].items()}
        self.practised = int(data["practised"])
