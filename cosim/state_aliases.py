"""States that are aliases of each other: one kept as the state, the others made algebraic.

Connecting components makes variables equal: ``emf.flange.phi = load.a.phi`` and
``load.phi = load.a.phi`` when a motor's shaft drives a load. If both components
differentiate their own angle (``w = der(flange.phi)``, ``der(phi) = w``), the flat DAE has
two states tied by a constraint, which is high-index as written, although it is only one
state under two names. This pass finds such alias classes through the equations
``a = b``, ``a = -b``, ``a + b = 0`` between variables (union-find with signs), keeps one
state per class, and makes the others algebraic: their ``der()`` becomes ± the kept
state's, and the alias equations, which stay, give their values. It is what Modelica tools
call alias elimination, restricted to what the causalizer cannot do itself.

The state kept is the one with the shortest qualified name (the outermost component),
then the first declared.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from .modelica import DAE, ModelicaError

__all__ = ["merge_aliased_states"]


def merge_aliased_states(dae: DAE) -> DAE:
    """``dae`` with one state per alias class (unchanged if no two states are aliases)."""
    if len(dae.states) < 2:
        return dae
    variables = {v.symbol.element_hash(): v for v in (*dae.states, *dae.algebraics)}
    parent: dict[int, tuple[int, float]] = {}

    def find(key: int) -> tuple[int, float]:
        """The class representative of ``key`` and the sign: key = sign * representative."""
        sign = 1.0
        while key in parent:
            key, s = parent[key]
            sign *= s
        return key, sign

    for k in range(dae.residual.numel()):
        alias = _alias(dae.residual[k], variables)
        if alias:
            (a, b), sign = alias
            (ra, sa), (rb, sb) = find(a), find(b)
            if ra != rb:
                parent[ra] = (rb, sa * sign * sb)  # a = sign b, a = sa ra, b = sb rb

    state_keys = [v.symbol.element_hash() for v in dae.states]
    classes: dict[int, list[int]] = {}
    for key in state_keys:
        classes.setdefault(find(key)[0], []).append(key)
    demoted: dict[int, tuple[int, float]] = {}
    for members in classes.values():
        if len(members) < 2:
            continue
        order = {key: n for n, key in enumerate(state_keys)}
        kept = min(members, key=lambda key: (variables[key].name.count("."), order[key]))
        for key in members:
            if key != kept:
                demoted[key] = (kept, find(key)[1] * find(kept)[1])  # key = sign * kept
    if not demoted:
        return dae
    return _demote(dae, demoted)


def _alias(row: ca.SX, variables: dict) -> tuple[tuple[int, int], float] | None:
    """((a, b), sign) if the equation ``0 = row`` says a = sign * b of two variables."""
    symbols = ca.symvar(row)
    if len(symbols) != 2 or not all(s.element_hash() in variables for s in symbols):
        return None
    pair = ca.vertcat(*symbols)
    coefficients = ca.jacobian(row, pair)
    if not coefficients.is_constant() or not ca.evalf(ca.substitute(row, pair, ca.DM.zeros(2))).is_zero():
        return None
    ca_, cb = (float(c) for c in ca.evalf(coefficients).nonzeros())
    if abs(abs(ca_) - abs(cb)) > 0 or ca_ == 0:
        return None
    return (symbols[0].element_hash(), symbols[1].element_hash()), -cb / ca_


def _demote(dae: DAE, demoted: dict[int, tuple[int, float]]) -> DAE:
    index = {v.symbol.element_hash(): k for k, v in enumerate(dae.states)}
    old = [dae.derivatives[index[key]] for key in demoted]
    new = [sign * dae.derivatives[index[kept]] for kept, sign in demoted.values()]
    keep = [k for k, v in enumerate(dae.states) if v.symbol.element_hash() not in demoted]
    events = dae.events
    if events is not None:
        for key in demoted:
            k = index[key]
            if not ca.is_equal(events.update_x[k], dae.states[k].symbol):
                raise ModelicaError(f"{dae.name}: reinit({dae.states[k].name}, ...) of a state that "
                                    "is an alias of another state; reinit that one instead")
        events = dataclasses.replace(events, update_x=events.update_x[keep] if keep else ca.SX(0, 1))
    return dataclasses.replace(
        dae,
        states=[dae.states[k] for k in keep],
        fixed=[dae.fixed[k] for k in keep] if dae.fixed else [],
        derivatives=[dae.derivatives[k] for k in keep],
        algebraics=[*dae.algebraics, *[dae.states[index[key]] for key in demoted]],
        residual=ca.substitute(dae.residual, ca.vertcat(*old), ca.vertcat(*new)),
        events=events,
    )
