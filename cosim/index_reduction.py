"""Structural index reduction: Pantelides' algorithm with Mattsson and Söderlind's dummy
derivatives.

A DAE whose equations constrain its states (two inertias joined rigidly, each with its own
speed; a mass whose position is prescribed; a pendulum in Cartesian coordinates) has no
matching of equations to the unknowns ``der(x)`` and algebraic variables: it is of higher
index. The pass, on the scalar DAE:

1. **Pantelides** (C. C. Pantelides, "The consistent initialization of differential-algebraic
   systems", SIAM J. Sci. Stat. Comput. 9(2), 1988): match each equation to a highest
   derivative by augmenting paths; where none is found, differentiate the equations the
   search visited (CasADi's symbolic derivative, ``d/dt e = sum de/ds s' + de/dt``) and give
   the variables it visited one more derivative, until every equation is matched.
2. **Dummy derivatives** (S. E. Mattsson and G. Söderlind, "Index reduction in
   differential-algebraic equations using dummy derivatives", SIAM J. Sci. Comput. 14(3),
   1993): from the most differentiated equations down, choose as many of their highest
   derivatives as there are equations, with a non-singular Jacobian at the start values, and
   make them algebraic; where several choices qualify, the one whose index-1 system is best
   conditioned there (a static state selection). The variables whose derivatives remain are
   the states.

The result is an index-1 DAE for the causalizer, with all the original and the
differentiated equations. What it does not take: a constraint that would need an input's
derivative, a second-order state (a derivative that would itself have to be integrated),
models with events.
"""

from __future__ import annotations

import dataclasses
import itertools

import casadi as ca
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from .modelica import DAE, ModelicaError, Variable

__all__ = ["IndexReductionError", "reduce_index", "is_index_one"]

MAX_DIFFERENTIATIONS = 5
"""Differentiations of one equation before the pass gives up (a pendulum needs 2)."""
MAX_CHOICES = 200
"""Choices of dummy derivatives compared (by the conditioning of the result) at most."""


class IndexReductionError(ModelicaError):
    """The DAE is of higher index and this pass cannot reduce it; the message says why."""


def is_index_one(dae: DAE) -> bool:
    """Whether every equation can be matched to its own derivative or algebraic unknown."""
    unknowns = [*dae.derivatives, *[v.symbol for v in dae.algebraics]]
    n = dae.residual.numel()
    if n != len(unknowns) or n == 0:
        return True  # (the causalizer reports an unbalanced model)
    rows, cols = ca.jacobian(dae.residual, ca.vertcat(*unknowns)).sparsity().get_triplet()
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    return bool((maximum_bipartite_matching(graph, perm_type="column") >= 0).all())


@dataclasses.dataclass
class _Var:
    symbol: ca.SX
    name: str
    order: int
    parent: int | None = None
    derivative: int | None = None
    start: ca.SX = dataclasses.field(default_factory=lambda: ca.SX(0))
    unit: str = ""
    description: str = ""


def _matchable(dae: DAE) -> bool:
    """Whether the equations can be matched to the variables, a state and its derivative
    counting as one: Pantelides' precondition (else the DAE is structurally singular, and
    the causalizer says which variables no equation determines)."""
    n = dae.residual.numel()
    columns = [ca.vertcat(v.symbol, d) for v, d in zip(dae.states, dae.derivatives)]
    columns += [v.symbol for v in dae.algebraics]
    if n != len(columns):
        return False
    rows, cols = [], []
    for c, column in enumerate(columns):
        depends = sorted(set(ca.jacobian(dae.residual, column).sparsity().get_triplet()[0]))
        rows += depends
        cols += [c] * len(depends)
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    return bool((maximum_bipartite_matching(graph, perm_type="column") >= 0).all())


def reduce_index(dae: DAE) -> DAE:
    """``dae`` unchanged if it is of index 1 (or structurally singular: the causalizer reports
    that), else its index-1 form; see the module docstring."""
    if is_index_one(dae) or not _matchable(dae):
        return dae
    if dae.events is not None:
        raise IndexReductionError(f"{dae.name}: the DAE is of higher index and has events; index "
                                  "reduction of hybrid models is not supported")
    problem = _Problem(dae)
    problem.pantelides()
    dummies = problem.dummy_derivatives()
    return problem.reduced(dummies)


class _Problem:
    def __init__(self, dae: DAE):
        self.dae = dae
        self.vars: list[_Var] = []
        for v, d in zip(dae.states, dae.derivatives):
            self.vars.append(_Var(v.symbol, v.name, 0, None, len(self.vars) + 1, v.start, v.unit,
                                  v.description))
            self.vars.append(_Var(d, d.name(), 1, len(self.vars) - 1))
        for v in dae.algebraics:
            self.vars.append(_Var(v.symbol, v.name, 0, None, None, v.start, v.unit, v.description))
        self.index = {v.symbol.element_hash(): k for k, v in enumerate(self.vars)}
        self.inputs = ca.vertcat(*[v.symbol for v in dae.inputs]) if dae.inputs else ca.SX(0, 1)
        self.eqs: list[ca.SX] = [dae.residual[k] for k in range(dae.residual.numel())]
        self.level = [0] * len(self.eqs)
        self.eq_derivative: list[int | None] = [None] * len(self.eqs)
        self.incidence = [self._incidence(e) for e in self.eqs]

    def _incidence(self, eq: ca.SX) -> set[int]:
        return {self.index[s.element_hash()] for s in ca.symvar(eq) if s.element_hash() in self.index}

    def _highest(self, j: int) -> bool:
        return self.vars[j].derivative is None

    # ------------------------------------------------------------------------- Pantelides

    def pantelides(self) -> None:
        self.assign: dict[int, int] = {}  # variable -> equation
        for k in range(len(self.eqs)):
            i = k
            while True:
                self.colored_eqs, self.colored_vars = set(), set()
                if self._augment(i):
                    break
                if self.level[i] >= MAX_DIFFERENTIATIONS:
                    raise IndexReductionError(
                        f"{self.dae.name}: equation 0 = {_text(self.eqs[i])} is still unmatched after "
                        f"{MAX_DIFFERENTIATIONS} differentiations: the DAE is structurally singular")
                for j in sorted(self.colored_vars):
                    self._differentiate_variable(j)
                for e in sorted(self.colored_eqs):
                    self._differentiate_equation(e)
                for j in sorted(self.colored_vars):
                    self.assign[self.vars[j].derivative] = self.eq_derivative[self.assign[j]]
                i = self.eq_derivative[i]

    def _augment(self, i: int) -> bool:
        self.colored_eqs.add(i)
        candidates = [j for j in sorted(self.incidence[i]) if self._highest(j)]
        for j in candidates:
            if j not in self.assign:
                self.assign[j] = i
                return True
        for j in candidates:
            if j not in self.colored_vars:
                self.colored_vars.add(j)
                if self._augment(self.assign[j]):
                    self.assign[j] = i
                    return True
        return False

    def _differentiate_variable(self, j: int) -> None:
        v = self.vars[j]
        symbol = ca.SX.sym(f"der({v.name})")
        self.vars.append(_Var(symbol, symbol.name(), v.order + 1, j))
        v.derivative = len(self.vars) - 1
        self.index[symbol.element_hash()] = len(self.vars) - 1

    def _differentiate_equation(self, e: int) -> None:
        eq = self.eqs[e]
        if self.inputs.numel() and ca.depends_on(eq, self.inputs):
            raise IndexReductionError(
                f"{self.dae.name}: index reduction needs the derivative of the equation 0 = "
                f"{_text(eq)}, which involves an input: the derivative of an input is not known")
        terms = ca.jacobian(eq, self.dae.time)
        for j in sorted(self.incidence[e]):
            if self.vars[j].derivative is None:
                self._differentiate_variable(j)
            terms = terms + ca.jacobian(eq, self.vars[j].symbol) * self.vars[self.vars[j].derivative].symbol
        self.eqs.append(ca.simplify(terms))
        self.level.append(self.level[e] + 1)
        self.eq_derivative.append(None)
        self.eq_derivative[e] = len(self.eqs) - 1
        self.incidence.append(self._incidence(self.eqs[-1]))

    # ------------------------------------------------------------------- dummy derivatives

    def dummy_derivatives(self) -> set[int]:
        """The derivatives made algebraic (Mattsson and Söderlind): level by level, from the
        most differentiated equations down, as many of their highest derivatives as there are
        equations, with a non-singular Jacobian. Where several choices qualify (a pendulum's
        x or y), the one whose index-1 system is best conditioned at the start values."""
        point = self._start_point()
        group = [e for e in range(len(self.eqs)) if self.eq_derivative[e] is None and self.level[e] > 0]
        columns = sorted({j for e in group for j in self.incidence[e]
                          if self._highest(j) and self.vars[j].parent is not None})
        best, best_score = None, (-1, -1.0)
        for dummies in itertools.islice(self._choices(group, columns, point), MAX_CHOICES):
            score = (self._kept_pairs(dummies), self._conditioning(dummies, point))
            if score[1] > 0 and score > best_score:
                best, best_score = dummies, score
        if best is None:
            raise IndexReductionError(f"{self.dae.name}: no dummy derivatives found for the "
                                      "differentiated constraints (their Jacobian is singular at "
                                      "the start values)")
        return best

    def _choices(self, group: list[int], columns: list[int], point):
        """Every admissible choice of dummy derivatives for ``group`` and the levels below."""
        if not group:
            yield set()
            return
        parents = {d: e for e, d in enumerate(self.eq_derivative) if d is not None}
        lower = [parents[e] for e in group if e in parents and self.level[parents[e]] > 0]
        # A derivative of second order or more must be a dummy (no second-order states):
        # such columns first, then the rest.
        for chosen in self._nonsingular_subsets(group, columns, point):
            below = [self.vars[j].parent for j in chosen if self.vars[self.vars[j].parent].parent is not None]
            for rest in self._choices(lower, below, point):
                yield set(chosen) | rest

    def _nonsingular_subsets(self, group, columns, point):
        matrix = self._jacobian([self.eqs[e] for e in group], columns, point)
        required = [c for c, j in enumerate(columns) if self.vars[j].order >= 2]
        optional = [c for c in range(len(columns)) if c not in required]
        n = len(group)
        fixed = required[:n]
        for extra in itertools.combinations(optional, n - len(fixed)):
            chosen = [*fixed, *extra]
            if abs(np.linalg.det(matrix[:, chosen])) > 1e-9:
                yield [columns[c] for c in chosen]

    def _jacobian(self, eqs, columns, point) -> np.ndarray:
        jac = ca.jacobian(ca.vertcat(*eqs), ca.vertcat(*[self.vars[j].symbol for j in columns]))
        symbols = ca.vertcat(*[v.symbol for v in self.vars])
        f = ca.Function("jacobian_at", [symbols, self.dae.time, self.dae.parameter_vector(), self.inputs], [jac])
        values = np.array([point[j] for j in range(len(self.vars))])
        return np.asarray(f(values, 0.0, self.dae.parameter_values(), np.zeros(self.inputs.numel())))

    def _kept_pairs(self, dummies: set[int]) -> int:
        """How many equations ``der(q) = ±v`` keep q and v together (both states or neither):
        a position that stays a state keeps its velocity as a state."""
        def is_state(j):
            return self.vars[j].derivative is not None and self.vars[j].derivative not in dummies

        kept = 0
        for eq, incidence in zip(self.eqs, self.incidence):
            pair = [self.vars[j] for j in incidence]
            if len(pair) == 2 and {v.order for v in pair} == {0, 1}:
                derivative, other = sorted(incidence, key=lambda j: -self.vars[j].order)
                q = self.vars[derivative].parent
                if q is not None and q != other and self.vars[other].parent is None and \
                        is_state(q) == is_state(other):
                    kept += 1
        return kept

    def _conditioning(self, dummies: set[int], point) -> float:
        """Reciprocal condition number of the index-1 system's Jacobian with respect to its
        unknowns at the start values (0 if it is singular, or not first order)."""
        try:
            reduced = self.reduced(dummies)
        except IndexReductionError:
            return 0.0
        unknowns = [*reduced.derivatives, *[v.symbol for v in reduced.algebraics]]
        columns = [self.index[u.element_hash()] for u in unknowns]
        singular = np.linalg.svd(self._jacobian(self.eqs, columns, point), compute_uv=False)
        return float(singular[-1] / singular[0]) if singular[0] > 0 else 0.0

    def _start_point(self) -> dict[int, float]:
        """Values to evaluate Jacobians at: the start values, derivatives 0.1 (not a point
        where a Jacobian is singular by accident)."""
        p = self.dae.parameter_values()
        starts = ca.Function("starts", [self.dae.parameter_vector()],
                             [ca.vertcat(*[v.start for v in self.vars if v.order == 0])])
        values = iter(np.asarray(starts(p), float).ravel())
        return {j: (next(values) if v.order == 0 else 0.1) for j, v in enumerate(self.vars)}

    # --------------------------------------------------------------------------- result

    def reduced(self, dummies: set[int]) -> DAE:
        states, derivatives, algebraics = [], [], []
        for j, v in enumerate(self.vars):
            d = v.derivative
            integrated = d is not None and d not in dummies
            if integrated and v.order > 0:
                raise IndexReductionError(
                    f"{self.dae.name}: index reduction would make {v.name} a state of its own "
                    "(a second-order state); write the model with that derivative as a variable")
            if integrated:
                states.append(self._variable(v))
                derivatives.append(self.vars[d].symbol)
            elif v.parent is None or v.parent is not None and not self._is_state_derivative(j, dummies):
                algebraics.append(self._variable(v))
        n_unknown = len(states) + len(algebraics)
        if n_unknown != len(self.eqs):
            raise IndexReductionError(f"{self.dae.name}: index reduction left {len(self.eqs)} "
                                      f"equations for {n_unknown} unknowns")
        fixed = dict(zip((v.name for v in self.dae.states), self.dae.fixed))
        return dataclasses.replace(self.dae, states=states, derivatives=derivatives,
                                   algebraics=algebraics, residual=ca.vertcat(*self.eqs),
                                   fixed=[fixed.get(v.name, False) for v in states])

    def _is_state_derivative(self, j: int, dummies: set[int]) -> bool:
        parent = self.vars[j].parent
        return self.vars[parent].derivative == j and j not in dummies

    @staticmethod
    def _variable(v: _Var) -> Variable:
        return Variable(v.name, v.symbol, v.unit, v.description, v.start)


def _text(eq: ca.SX, limit: int = 80) -> str:
    text = str(eq)
    return text if len(text) <= limit else text[:limit] + "..."
