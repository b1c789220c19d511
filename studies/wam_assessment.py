"""Pre- and post-training assessment of study B (Table 3's measures), on the FMUs.

- Movement: ``TRIALS`` = 5 reaches against ``RESISTANCE`` = 5 N (the pre-training load of
  the paper's Fig. 10), each scored by S_m (eq. 8) and mean speed; mean and standard error
  over the trials, as Table 3 reports them.
- Largest resistance overcome: the maximal-resistance test (bisection on single reaches).
"""

from __future__ import annotations

import numpy as np

from .wam_patients import PatientPreset
from .wam_section import SectionConfig, all_reaches, maximal_resistance, simulate_section

__all__ = ["RESISTANCE", "TRIALS", "assess_movement", "assess"]

RESISTANCE = 5.0
TRIALS = 5


def _mean_se(values) -> dict:
    values = np.asarray([v for v in values if v is not None], float)
    if values.size == 0:
        return {"mean": None, "se": None, "n": 0}
    se = float(values.std(ddof=1) / np.sqrt(values.size)) if values.size > 1 else 0.0
    return {"mean": float(values.mean()), "se": se, "n": int(values.size)}


def assess_movement(preset: PatientPreset, arm, fmu_dir: str | None, keep_traces: bool = False) -> dict:
    """S_m and mean speed (cm/s) over the assessment trials."""
    config = SectionConfig(patient=preset.name, preset=preset, resistance=RESISTANCE, cycles=3, fmu_dir=fmu_dir)
    run = simulate_section(config, arm, reaches=TRIALS)
    reaches = all_reaches(run)
    done = [r for r in reaches if r["completed"]]
    out = {"resistance_N": RESISTANCE, "completed_trials": len(done),
           "S_m": _mean_se(r["S_m"] for r in done),
           "speed_cm_s": _mean_se(100 * r["mean_speed_m_s"] for r in done)}
    if keep_traces:
        tr, half = run["traces"], run["cycle"] / 2
        first = tr["time"] < half
        out["trace"] = {"time": tr["time"][first].tolist(), "p": tr["wam.p"][first].tolist(),
                        "speed": np.linalg.norm(tr["wam.v"][first], axis=1).tolist()}
    return out


def assess(preset: PatientPreset, arm, fmu_dir: str | None, keep_traces: bool = False) -> dict:
    """Table 3's three measures for the patient as they are."""
    out = assess_movement(preset, arm, fmu_dir, keep_traces)
    test = maximal_resistance(SectionConfig(patient=preset.name, preset=preset, fmu_dir=fmu_dir), arm=arm)
    out["max_force_N"] = {k: test[k] for k in ("max_resistance_N", "applied_N", "robot_limited")}
    return out
