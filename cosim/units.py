"""Modelica unit strings ("N.m.s/rad", "kg.m2", "1/s") as SI base-unit exponents.

FMI model descriptions define every unit they use in ``UnitDefinitions`` with its
exponents of the SI base units (and ``rad``); this module parses the unit syntax of the
Modelica specification (section 19.1) for the symbols our models use.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

__all__ = ["BaseUnit", "parse_unit", "derivative_unit"]

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: symbol -> (factor, exponents of BASE)
_SYMBOLS: dict[str, tuple[float, dict[str, int]]] = {
    "1": (1.0, {}),
    "kg": (1.0, {"kg": 1}),
    "g": (1e-3, {"kg": 1}),
    "m": (1.0, {"m": 1}),
    "cm": (1e-2, {"m": 1}),
    "mm": (1e-3, {"m": 1}),
    "s": (1.0, {"s": 1}),
    "ms": (1e-3, {"s": 1}),
    "min": (60.0, {"s": 1}),
    "h": (3600.0, {"s": 1}),
    "A": (1.0, {"A": 1}),
    "K": (1.0, {"K": 1}),
    "mol": (1.0, {"mol": 1}),
    "cd": (1.0, {"cd": 1}),
    "rad": (1.0, {"rad": 1}),
    "deg": (math.pi / 180, {"rad": 1}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}),
    "J": (1.0, {"kg": 1, "m": 2, "s": -2}),
    "W": (1.0, {"kg": 1, "m": 2, "s": -3}),
    "Pa": (1.0, {"kg": 1, "m": -1, "s": -2}),
    "Hz": (1.0, {"s": -1}),
    "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}),
}

_FACTOR = re.compile(r"^([A-Za-z]+|1)(-?\d+)?$")


@dataclass(frozen=True)
class BaseUnit:
    """A unit as factor times a product of SI base units (and rad) with integer exponents."""

    factor: float = 1.0
    exponents: dict[str, int] = field(default_factory=dict)


def _factors(text: str) -> dict[str, int]:
    """'N.m2' -> {'N': 1, 'm': 2}; raises ValueError for anything else."""
    out: dict[str, int] = {}
    for part in text.split("."):
        match = _FACTOR.match(part)
        if not match or match.group(1) not in _SYMBOLS:
            raise ValueError(f"unknown unit factor {part!r}")
        out[match.group(1)] = out.get(match.group(1), 0) + int(match.group(2) or 1)
    return out


def _split(unit: str) -> tuple[dict[str, int], dict[str, int]]:
    numerator, _, denominator = unit.partition("/")
    den = _factors(denominator.strip("()")) if denominator else {}
    return _factors(numerator), den


def parse_unit(unit: str) -> BaseUnit | None:
    """The base-unit form of a Modelica unit string, or None when it is not understood."""
    if not unit:
        return None
    try:
        num, den = _split(unit)
    except ValueError:
        return None
    factor, exponents = 1.0, {}
    for symbols, sign in ((num, 1), (den, -1)):
        for symbol, power in symbols.items():
            f, base = _SYMBOLS[symbol]
            factor *= f ** (sign * power)
            for b, e in base.items():
                exponents[b] = exponents.get(b, 0) + sign * power * e
    return BaseUnit(factor, {b: e for b, e in exponents.items() if e})


def derivative_unit(unit: str) -> str:
    """The unit of the time derivative: 'rad' -> 'rad/s', 'rad/s' -> 'rad/s2', '1' -> '1/s'."""
    if not unit:
        return ""
    try:
        num, den = _split(unit)
    except ValueError:
        return f"({unit})/s" if "/" in unit else f"{unit}/s"
    den["s"] = den.get("s", 0) + 1
    if num.get("s", 0) > 0 and den["s"] > 0:  # cancel s in numerator and denominator
        common = min(num["s"], den["s"])
        num["s"] -= common
        den["s"] -= common
    fmt = lambda d: ".".join(k if e == 1 else f"{k}{e}" for k, e in d.items() if e)
    top = fmt({k: e for k, e in num.items() if k != "1"}) or "1"
    bottom = fmt(den)
    return f"{top}/{bottom}" if bottom else top
