"""Study B's open readings: where the paper's text fits more than one implementation, each
reading as an option, so that a verdict can be shown under every one of them.

- ``fbar_res``: which reaches eq. 1's "mean of the actual resistance the limb could
  overcome" averages (studies.wam_section.mean_resistance_overcome);
- ``eq1``: the upper fuzzy system's output as the increment of u_f (``accumulated``) or as
  u_f itself (``direct``) (controllers.progressive.ProgressiveResistance);
- ``trigger_rule``: fire on a change of b *or* k, or of both (``and``);
- ``trigger_reference``: the change against the previous window or the last firing's;
- ``training``: the patient's strength adaptation, fitness-fatigue or Busso's variable
  dose-response (studies.wam_training).

The first value of each is the default the programme runs.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, fields

from controllers.progressive import TRIGGER_REFERENCES, TRIGGER_RULES

from .wam_section import FBAR_DEFINITIONS
from .wam_training import TRAINING_MODELS

__all__ = ["CHOICES", "Readings", "every_reading"]

CHOICES = {"fbar_res": FBAR_DEFINITIONS, "eq1": ("accumulated", "direct"), "trigger_rule": TRIGGER_RULES,
           "trigger_reference": TRIGGER_REFERENCES, "training": TRAINING_MODELS}


@dataclass(frozen=True)
class Readings:
    fbar_res: str = CHOICES["fbar_res"][0]
    eq1: str = CHOICES["eq1"][0]
    trigger_rule: str = CHOICES["trigger_rule"][0]
    trigger_reference: str = CHOICES["trigger_reference"][0]
    training: str = CHOICES["training"][0]

    def __post_init__(self):
        for name, value in asdict(self).items():
            if value not in CHOICES[name]:
                raise ValueError(f"reading {name} must be one of {', '.join(CHOICES[name])}, not {value!r}")

    def for_controller(self, controller: str) -> Readings:
        """The readings that matter to ``controller`` (the others at their defaults), so that
        programmes that cannot differ share one run: the constant-resistance baseline uses
        only the training model."""
        if controller == "hierarchical":
            return self
        return Readings(training=self.training)

    def tag(self) -> str:
        """'' for the defaults, else the non-default readings, e.g. 'fbar_res-all+training-busso'."""
        default = Readings()
        return "+".join(f"{f.name}-{getattr(self, f.name)}" for f in fields(self)
                        if getattr(self, f.name) != getattr(default, f.name))


def every_reading() -> list[Readings]:
    """Every combination of the readings."""
    return [Readings(*values) for values in itertools.product(*CHOICES.values())]
