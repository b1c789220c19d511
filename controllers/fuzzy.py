"""The two fuzzy systems of study B's hierarchical resistance control.

Both are two-input Mamdani systems with five sets per variable (NB NS ZE PS PB), evenly
spaced triangles over the universe whose outer two are shoulders (full membership at the
universe's ends; inputs outside the universe are clipped to it), product for "and" and for
the implication (Larsen), max aggregation and centroid defuzzification. With min-clipping
instead, the centroid dips by up to 0.018 between rule centres of a monotone table; with
the product it does not, so a monotone table gives a monotone surface. Memberships and the centroid come from
scikit-fuzzy (``trimf``, ``interp_membership``, ``defuzz``); the inference is the few lines
below, because ``skfuzzy.control`` rebuilds a graph per call and needs networkx.

- :func:`upper_supervisor` — SPEC study B's progressive-resistance rule table: (change of
  mean speed dvbar in cm/s, change of mean overcome resistance dfbar_res in N) -> du_f.
- :func:`trigger_controller` — (db, dk), the change of the mean estimated damping and
  stiffness between 5-cycle windows -> du_v. The paper does not print its table; ours is
  monotone: with the labels as integers -2..2, the output label is that of i + j mapped
  -4,-3 -> NB; -2,-1 -> NS; 0 -> ZE; 1,2 -> PS; 3,4 -> PB, so a stronger limb (positive
  changes) raises u_v, a weaker one lowers it, and equal and opposite changes cancel.
"""

from __future__ import annotations

import numpy as np
import skfuzzy as fuzz

__all__ = ["LABELS", "FuzzyMap", "upper_supervisor", "trigger_controller",
           "UPPER_RULES", "TRIGGER_RULES"]

LABELS = ("NB", "NS", "ZE", "PS", "PB")

UPPER_RULES = (  # rows dvbar NB..PB, columns dfbar_res NB..PB (SPEC study B)
    ("NB", "NS", "NS", "NS", "NB"),
    ("NB", "NS", "ZE", "ZE", "NS"),
    ("NS", "NS", "ZE", "ZE", "PS"),
    ("PS", "PS", "ZE", "PS", "PS"),
    ("PB", "PS", "PS", "PS", "PB"),
)


def _monotone_table():
    out = {-4: "NB", -3: "NB", -2: "NS", -1: "NS", 0: "ZE", 1: "PS", 2: "PS", 3: "PB", 4: "PB"}
    return tuple(tuple(out[i + j] for j in range(-2, 3)) for i in range(-2, 3))


TRIGGER_RULES = _monotone_table()  # rows db NB..PB, columns dk NB..PB


class FuzzyMap:
    """z = F(x, y) by the rule ``table[i][j]`` (row: x's set, column: y's set)."""

    def __init__(self, x_range, y_range, z_range, table, names=("x", "y", "z"), resolution: int = 301):
        if len(table) != 5 or any(len(row) != 5 for row in table):
            raise ValueError("the rule table needs 5 rows of 5 labels")
        unknown = {label for row in table for label in row} - set(LABELS)
        if unknown:
            raise ValueError(f"unknown labels {sorted(unknown)} in the rule table; use {LABELS}")
        self.ranges = [tuple(map(float, r)) for r in (x_range, y_range, z_range)]
        self.names = names
        self.table = tuple(tuple(row) for row in table)
        self.z = np.linspace(*self.ranges[2], resolution)
        self._z_sets = {label: fuzz.trimf(self.z, abc) for label, abc in zip(LABELS, _triangles(self.ranges[2]))}

    def centres(self, axis: int) -> np.ndarray:
        """The peaks of the five sets of input ``axis`` (0: x, 1: y, 2: z)."""
        low, high = self.ranges[axis]
        return np.linspace(low, high, 5)

    def _degrees(self, value: float, axis: int) -> np.ndarray:
        low, high = self.ranges[axis]
        grid = np.linspace(low, high, 401)
        value = float(np.clip(value, low, high))
        return np.array([fuzz.interp_membership(grid, fuzz.trimf(grid, abc), value)
                         for abc in _triangles(self.ranges[axis])])

    def __call__(self, x: float, y: float) -> float:
        if not (np.isfinite(x) and np.isfinite(y)):
            raise ValueError(f"fuzzy inputs must be finite, not {self.names[0]}={x}, {self.names[1]}={y}")
        mx, my = self._degrees(x, 0), self._degrees(y, 1)
        aggregate = np.zeros_like(self.z)
        for i in np.flatnonzero(mx):
            for j in np.flatnonzero(my):
                strength = mx[i] * my[j]
                aggregate = np.maximum(aggregate, strength * self._z_sets[self.table[i][j]])
        return float(fuzz.defuzz(self.z, aggregate, "centroid"))

    def surface(self, n: int = 41):
        """(X, Y, Z) on an n x n grid over the input universes, for plotting."""
        xs, ys = np.linspace(*self.ranges[0], n), np.linspace(*self.ranges[1], n)
        Z = np.array([[self(x, y) for x in xs] for y in ys])
        X, Y = np.meshgrid(xs, ys)
        return X, Y, Z


def _triangles(universe):
    low, high = universe
    c = np.linspace(low, high, 5)
    return [[c[0], c[0], c[1]], [c[0], c[1], c[2]], [c[1], c[2], c[3]], [c[2], c[3], c[4]], [c[3], c[4], c[4]]]


def upper_supervisor() -> FuzzyMap:
    """SPEC's progressive-resistance supervisor: (dvbar cm/s, dfbar_res N) -> du_f."""
    return FuzzyMap((-1.5, 1.5), (-5.0, 5.0), (-1.5, 1.5), UPPER_RULES, ("dvbar", "dfbar_res", "du_f"))


def trigger_controller() -> FuzzyMap:
    """The impedance-triggered controller: (db N s/m, dk N/m) -> du_v, universes up to the
    trigger bands' upper bounds (20 N s/m, 65 N/m)."""
    return FuzzyMap((-20.0, 20.0), (-65.0, 65.0), (-1.5, 1.5), TRIGGER_RULES, ("db", "dk", "du_v"))
