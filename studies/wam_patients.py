"""Virtual patients of study B (Table 2) and how their reach follows strength and resistance.

Each preset sets the VirtualPatient FMU's physiological parameters. The pre-training values
come from Table 3's "pre" column: the strength capacity F_max is the largest resistance
overcome. Table 3's mean speed is taken as the speed while training, i.e. against about 60 % of
the strength (the first-section rule), which sets the unresisted speed through the
force-velocity relation below. Movement quality (which scales
the motor noise) is ordered like the measured smoothness S_m (R1 smoothest, R3 jerkiest);
its values are provisional until the programme calibration (issue 8) fits them.

The intended duration of a reach follows the force-velocity relation of multi-joint limb
movements, which is close to linear (Jaric 2015, Int J Sports Med 36:699): v = v_free (1 - r),
r = resistance / F_max. A patient
cued slower than ``SLOWEST`` (or resisted beyond F_max) is cued at that pace and may not
complete the reach: the section reports it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["PATIENTS", "PatientPreset", "reach_duration"]

SLOWEST = 0.03
"""Slowest cued mean speed, m/s."""


@dataclass(frozen=True)
class PatientPreset:
    name: str
    F_max: float
    """Strength capacity, N (Table 3, largest resistance overcome, pre)."""
    free_speed: float
    """Mean speed of an unresisted reach, m/s (Table 3's pre speed / (1 - 0.6))."""
    quality: float
    """Movement quality, 1 smooth .. 0 jerky (provisional, ordered like Table 3's S_m)."""
    sex: str
    age: int
    mrc: str
    side: str

    def parameters(self) -> dict[str, float]:
        """The VirtualPatient FMU parameters this preset sets."""
        return {"F_max": self.F_max, "quality": self.quality}

    def describe(self) -> dict:
        return asdict(self)


PATIENTS = {
    "R1": PatientPreset("R1", 22.0, 0.18 / 0.4, 0.6, "F", 58, "4+", "left"),
    "R2": PatientPreset("R2", 15.0, 0.11 / 0.4, 0.3, "M", 52, "4-", "right"),
    "R3": PatientPreset("R3", 9.0, 0.09 / 0.4, 0.2, "M", 60, "3+", "left"),
    "R4": PatientPreset("R4", 12.0, 0.10 / 0.4, 0.35, "F", 62, "4-", "right"),
}


def reach_duration(patient: PatientPreset, resistance: float, distance: float) -> float:
    """Intended duration (s) of a reach over ``distance`` (m) against ``resistance`` (N)."""
    if resistance < 0 or distance <= 0:
        raise ValueError(f"resistance must be >= 0 and distance > 0, not {resistance}, {distance}")
    r = resistance / patient.F_max
    speed = patient.free_speed * max(1 - r, 0.0)
    return distance / max(speed, SLOWEST)
