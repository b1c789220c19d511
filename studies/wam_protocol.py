"""Study B's training protocol, written once: the section and programme schedule, the
first-section rule, and the paper's Table 3 (the measured pre/post results the virtual
patients are calibrated to and compared with)."""

from __future__ import annotations

__all__ = ["CYCLES", "SECTIONS_PER_DAY", "MAX_TESTS", "FIRST_FRACTION", "REST_S", "TABLE3",
           "training_days"]

CYCLES = 15
"""Reach cycles (there and back) per training section."""
SECTIONS_PER_DAY = 2
MAX_TESTS = 10
"""Maximal-load tests before the first section."""
FIRST_FRACTION = 0.6
"""The first section's resistance: 60 % of the maximal load (controllers.progressive)."""
REST_S = 180.0
"""Rest between a day's two sections (2-3 min between sets: ACSM position stand 2009)."""


def training_days(weeks: int) -> list[int]:
    """Every other day over ``weeks`` weeks, from day 0."""
    return list(range(0, 7 * weeks, 2))


TABLE3 = {  # (mean, s.e.): S_m, speed cm/s, max force N; pre and post (SPEC study B)
    "R1": {"pre": {"S_m": (258, 32.24), "speed_cm_s": (18, 3.269), "max_force_N": (22, 3.57)},
           "post": {"S_m": (103, 21.57), "speed_cm_s": (32, 1.97), "max_force_N": (67.6, 3.65)}},
    "R2": {"pre": {"S_m": (722, 76.11), "speed_cm_s": (11, 1.379), "max_force_N": (15, 2.25)},
           "post": {"S_m": (214, 35.24), "speed_cm_s": (25, 3.16), "max_force_N": (52.8, 2.78)}},
    "R3": {"pre": {"S_m": (847, 83.90), "speed_cm_s": (9, 2.325), "max_force_N": (9, 1.21)},
           "post": {"S_m": (291, 29.23), "speed_cm_s": (18, 1.59), "max_force_N": (39, 4.47)}},
    "R4": {"pre": {"S_m": (695, 52.26), "speed_cm_s": (10, 2.38), "max_force_N": (12, 2.36)},
           "post": {"S_m": (196, 30.14), "speed_cm_s": (26, 3.16), "max_force_N": (45, 4.74)}},
}
