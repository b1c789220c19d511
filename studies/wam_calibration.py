"""One-off calibration of the virtual patients R1-R4 to Table 3, kept apart from the
controllers (``rehab-cosim calibrate`` writes a calibration file, by default
``out/calibration/wam_patients.json``; the programme only reads one, by default the
calibration shipped in ``studies/data/wam_patients.json``).

Pre-training state, per patient, through the same assessment the programme uses:
F_max = Table 3's pre max force; the unresisted speed and the movement quality are solved
(Brent, alternately, two rounds) so that the assessment's mean speed and S_m equal Table 3's.

Adaptation rates, per patient, against a *reference dose* that is neither controller: every
reach of every section completed at 65 % of the current strength (the clinical
prescription). k1 (strength per impulse) is then closed-form in the impulse-response model;
the post-training speed and quality are solved like the pre state with Table 3's post
values and F_max = its post max force, and the practice exponent alpha follows from the
quality after the reference programme's reaches. A controller that delivers a different
dose gets a different outcome: the controllers are compared, not fitted.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from cosim.atomic import ResultFileError, read_json, write_atomic
from cosim.paths import package_path

from .wam_assessment import assess_movement
from .wam_protocol import CYCLES, SECTIONS_PER_DAY, TABLE3, training_days
from .wam_patients import PATIENTS, PatientPreset
from .wam_training import K2_OVER_K1, N0, R_MIN, TAU_SENSITIVITY, Adaptation, impulse_response, strength_change

__all__ = ["CALIBRATION", "REFERENCE_LOAD", "busso_adaptation", "calibrate", "load_calibration"]

#: The shipped calibration (package data; never written: ``calibrate`` writes elsewhere).
CALIBRATION = package_path("studies", "data", "wam_patients.json")
REFERENCE_LOAD = 0.65



def _fit_state(preset: PatientPreset, target: dict, arm, fmu_dir: str | None, log) -> tuple[PatientPreset, dict]:
    """Unresisted speed and quality so that the assessment hits the target speed and S_m."""
    def measured(p):
        m = assess_movement(p, arm, fmu_dir)
        return m["speed_cm_s"]["mean"] or 0.0, m["S_m"]["mean"]

    for _ in range(2):
        speed_gap = lambda v: measured(replace(preset, free_speed=v))[0] - target["speed_cm_s"][0]
        preset = replace(preset, free_speed=brentq(speed_gap, 0.03, 2.0, xtol=1e-3))
        sm_gap = lambda q: np.log(measured(replace(preset, quality=q))[1] or 1e9) - np.log(target["S_m"][0])
        low, high = sm_gap(0.0), sm_gap(1.0)
        quality = 1.0 if high > 0 else 0.0 if low < 0 else brentq(sm_gap, 0.0, 1.0, xtol=1e-3)
        preset = replace(preset, quality=quality)
        log(f"{preset.name}: free speed {preset.free_speed:.3f} m/s, quality {quality:.3f}")
    speed, s_m = measured(preset)
    return preset, {"speed_cm_s": speed, "S_m": s_m}


def _reference_impulses(weeks: int = 16) -> dict:
    """Training day -> impulse of the reference programme (every reach completed at
    REFERENCE_LOAD of the current strength)."""
    reaches = 2 * CYCLES * SECTIONS_PER_DAY
    return {float(d): reaches * (REFERENCE_LOAD - R_MIN) / (1 - R_MIN) for d in training_days(weeks)}


def busso_adaptation(adaptation: Adaptation, weeks: int = 16) -> Adaptation:
    """The patient's adaptation under Busso's variable dose-response model
    (studies.wam_training): k3 such that under the reference dose the fatigue gain settles at
    K2_OVER_K1 k1 (steady state of k2 = k3 w / (1 - exp(-spacing/tau3)) for an impulse w every
    ``spacing`` days), and k1 such that the reference programme ends at the same post
    strength as the fitness-fatigue calibration."""
    impulses = _reference_impulses(weeks)
    days = sorted(impulses)
    spacing, w = days[1] - days[0], impulses[days[0]]
    k3_per_k1 = K2_OVER_K1 * (1 - np.exp(-spacing / TAU_SENSITIVITY)) / w
    post_day = 7 * weeks
    unit = replace(adaptation, k1=1.0, k3=k3_per_k1)
    factor = strength_change(impulses, post_day, unit, "busso")
    k1 = adaptation.k1 * reference_impulse_factor(weeks)[0] / factor
    return replace(adaptation, k1=float(k1), k3=float(k1 * k3_per_k1))


def reference_impulse_factor(weeks: int = 16) -> tuple[float, int]:
    """sum_i w_i (exp(-D_i/tau1) - k2/k1 exp(-D_i/tau2)) per unit k1 for the reference dose,
    seen on the post-assessment day, and the reference programme's reaches."""
    impulses = _reference_impulses(weeks)
    factor = sum(w * impulse_response(7 * weeks - d) for d, w in impulses.items())
    return float(factor), 2 * CYCLES * SECTIONS_PER_DAY * len(impulses)


def calibrate(arm, fmu_dir: str | None, path: str | Path, patients=tuple(PATIENTS), log=print) -> dict:
    """Calibrate the patients and write the calibration to ``path``; patients not refitted
    keep their entries from ``path`` if it exists, else from the shipped calibration."""
    path = Path(path)
    factor, n_ref = reference_impulse_factor()
    previous = read_json(path if path.exists() else CALIBRATION)["patients"]
    result = {"reference": {"load": REFERENCE_LOAD, "reaches": n_ref, "impulse_factor": factor},
              "patients": previous}
    for name in patients:
        table = TABLE3[name]
        base = replace(PATIENTS[name], F_max=float(table["pre"]["max_force_N"][0]))
        pre, pre_fit = _fit_state(base, table["pre"], arm, fmu_dir, log)
        post_base = replace(pre, F_max=float(table["post"]["max_force_N"][0]))
        post, post_fit = _fit_state(post_base, table["post"], arm, fmu_dir, log)
        k1 = (post.F_max - pre.F_max) / factor
        gain = (1 - post.quality) / (1 - pre.quality) if pre.quality < 1 else 1.0
        alpha = max(-np.log(max(gain, 1e-9)) / np.log(1 + n_ref / N0), 0.0)
        result["patients"][name] = {
            "pre": {"F_max": pre.F_max, "free_speed": pre.free_speed, "quality": pre.quality},
            "adaptation": {"k1": k1, "alpha": alpha, "v_post": post.free_speed, "n_ref": n_ref},
            "post_state": {"F_max": post.F_max, "free_speed": post.free_speed, "quality": post.quality},
            "assessment_at_fit": {"pre": pre_fit, "post": post_fit}, "table3": table}
    write_atomic(path, json.dumps(result, indent=1))
    return result


def load_calibration(name: str, path: str | Path | None = None):
    """(pre-training preset, Adaptation) of a calibrated patient, from ``path`` (default:
    the shipped calibration)."""
    from .wam_training import Adaptation

    path = Path(path) if path is not None else CALIBRATION
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run `rehab-cosim calibrate --out {path}` first")
    data = read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("patients"), dict):
        raise ResultFileError(f"{path}: not a calibration file (no \"patients\"; `rehab-cosim calibrate` "
                              "writes one)")
    data = data["patients"]
    if name not in data:
        raise ResultFileError(f"patient {name!r} is not calibrated in {path} (have {', '.join(data) or 'none'})")
    entry = data[name]
    try:
        return replace(PATIENTS[name], **entry["pre"]), Adaptation(**entry["adaptation"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ResultFileError(f"{path}: patient {name!r}'s calibration is malformed ({exc})") from None
