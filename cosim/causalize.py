"""DAE → explicit ODE ``x' = f(t, x, u, p)``, ``y = g(t, x, u, p)`` as CasADi Functions.

The unknowns of the DAE residual (the derivatives ``der(x)`` and the algebraic variables)
are sorted into block-lower-triangular form (Dulmage–Mendelsohn, ``Sparsity.btf``) and the
blocks are solved in order:

* a scalar block linear in its unknown is solved symbolically;
* a larger linear block is *torn*: equations whose unknown has a constant, non-zero
  coefficient are solved one after the other, the remaining unknowns (tear variables,
  derivatives preferred) are found from the small linear system that is left. For a
  Newton–Euler arm model the tear variables are the joint accelerations and that system's
  matrix is the mass matrix ``M(q)``;
* a nonlinear block is solved at run time by CasADi's Newton rootfinder (``newton`` in the
  CasADi model, ``fast_newton`` with its residual checked in the FMU's generated C).

A model with events has discrete variables ``d``: :class:`GeneratedFunctions` holds every
function over ``(t, x, u, p, d)`` with the event functions, the start of the FMU's C code;
initial equations beyond start values give the initial states by a Newton solve.

Higher-index systems are first reduced (:mod:`cosim.index_reduction`, after
:mod:`cosim.state_aliases`); structurally singular ones are rejected with the equations and
variables at fault.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from .modelica import DAE, ModelicaError
from .index_reduction import reduce_index
from .state_aliases import merge_aliased_states

__all__ = ["CausalizationError", "BLTBlock", "GeneratedFunctions", "ExplicitODE", "causalize"]


class CausalizationError(ModelicaError):
    """The DAE cannot be brought into explicit ODE form (singular or high-index)."""


@dataclass(frozen=True)
class BLTBlock:
    """One block of the block-lower-triangular form."""

    kind: str
    """``"explicit"`` (scalar, linear), ``"linear"`` (torn, linear) or ``"nonlinear"``."""
    variables: tuple[str, ...]
    tear: tuple[str, ...] = ()
    """Tear variables of a torn block (the unknowns of its residual linear system)."""

    @property
    def size(self) -> int:
        return len(self.variables)


@dataclass
class GeneratedFunctions:
    """What the FMU's C code is generated from: the model over ``(t, x, u, p, d)``, ``d`` its
    discrete variables (none for a continuous model; see :mod:`cosim.modelica_events`), its
    event functions, and nonlinear loops solved by a code-generatable Newton iteration.
    ``f``, ``g`` and ``algebraics`` also give :attr:`loop_error` (so that C shares one solve)."""

    f: ca.Function
    g: ca.Function
    algebraics: ca.Function
    d0: ca.Function
    """Start values of the discrete variables, from the parameters."""
    indicators: ca.Function
    """``(t, x, u, p, d) -> [a - b; 1 + |a| + |b|]``: each relation's indicator, then its scale."""
    update: ca.Function
    """One event iteration step ``(t, x, u, p, d, samples, initial) -> (x, d)``."""
    samples: ca.Function
    """``p -> (start, interval)`` of each ``sample()``."""
    loop_error: ca.Function
    """Largest residual of a nonlinear loop's solution, relative to its equation's scale
    (0 without loops): above :data:`LOOP_TOLERANCE`, Newton did not converge."""
    relation_ops: list[int] = field(default_factory=list)
    relation_flags: list[int] = field(default_factory=list)
    exported: int = 0
    """The first ``exported`` discrete variables are the model's; the rest are flags."""
    assertions: ca.Function | None = None
    """``(t, x, u, p, d) -> hold``: each assertion's condition (0 where it fails)."""
    messages: list[str] = field(default_factory=list)
    """Each assertion's message."""
    start_states: ca.Function | None = None
    """``p -> x``: the states' start values (with initial equations, the guesses)."""
    initial_states: ca.Function | None = None
    """With initial equations: ``(t, x, u, p) -> (x0, error)``, the states that satisfy them
    (Newton's method from ``x``, whose fixed states it keeps), and its relative residual."""
    free_states: list[int] = field(default_factory=list)
    """The states the initial equations determine (the others keep their start values)."""

    @property
    def n_discrete(self) -> int:
        return self.d0.size1_out(0)

    @property
    def n_samples(self) -> int:
        return self.samples.size1_out(0)


@dataclass
class ExplicitODE:
    """A model in explicit state-space form, with CasADi Functions of ``(t, x, u, p)``."""

    dae: DAE
    f: ca.Function
    """``x' = f(t, x, u, p)``."""
    g: ca.Function
    """``y = g(t, x, u, p)``, in the order of :attr:`output_names`."""
    algebraics: ca.Function
    """Every algebraic variable, ``z = algebraics(t, x, u, p)``."""
    x0: ca.Function
    """Start values of the states as a function of the parameters."""
    blocks: list[BLTBlock] = field(default_factory=list)
    generated: GeneratedFunctions | None = None
    """The functions over the discrete variables too, for code generation (:attr:`f`,
    :attr:`g` and :attr:`algebraics` read relations literally, the model's discrete
    variables at their start values)."""

    @property
    def name(self) -> str:
        return self.dae.name

    @property
    def state_names(self) -> list[str]:
        return [v.name for v in self.dae.states]

    @property
    def input_names(self) -> list[str]:
        return [v.name for v in self.dae.inputs]

    @property
    def output_names(self) -> list[str]:
        return list(self.dae.outputs)

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.dae.parameters]

    def parameters(self, **overrides: float) -> np.ndarray:
        """Default parameter vector, with values overridden by name (``exo.b_joint[1]``...)."""
        p = self.dae.parameter_values()
        index = {name: k for k, name in enumerate(self.parameter_names)}
        for name, value in overrides.items():
            if name not in index:
                self.dae.parameter(name)  # raises with close matches, or for calculated ones
                raise KeyError(f"{self.name}: parameter {name!r} is calculated from others; "
                               "set the parameters it is computed from instead")
            p[index[name]] = value
        return p

    def rhs(self, t: float, x, u, p) -> np.ndarray:
        """Numeric ``f`` as a flat numpy array."""
        return np.asarray(self.f(t, x, u, p), dtype=float).ravel()


def causalize(dae: DAE) -> ExplicitODE:
    """Bring ``dae`` into explicit ODE form; see the module docstring for the method."""
    dae = reduce_index(merge_aliased_states(dae))
    unknowns = [*dae.derivatives, *[v.symbol for v in dae.algebraics]]
    names = [s.name() for s in unknowns]
    w = ca.vertcat(*unknowns)
    r = dae.residual
    incidence = ca.jacobian(r, w).sparsity()
    _check_structure(dae, incidence, names)

    guesses = _algebraic_guesses(dae)
    steps = [_solve_block(r, w, names, eqs, cols, len(dae.states), guesses)
             for eqs, cols in _blocks(incidence)]
    return _assemble(dae, steps, w)


# ------------------------------------------------------------------------- structure


def _check_structure(dae: DAE, incidence: ca.Sparsity, names: list[str]) -> None:
    rows, cols = incidence.get_triplet()
    n = incidence.size1()
    free_eqs = sorted(set(range(n)) - set(rows))
    if free_eqs:
        shown = "; ".join(_equation_text(dae, k) for k in free_eqs[:3])
        raise CausalizationError(
            f"{dae.name}: {len(free_eqs)} equation(s) contain no derivative or algebraic "
            f"unknown, only states, inputs and parameters: {shown}. Such a constraint on the "
            "states makes the DAE high-index, and index reduction could not resolve it: check "
            "the equation, or write the model in minimal coordinates (e.g. joint angles)."
        )
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    match = maximum_bipartite_matching(graph, perm_type="column")
    unmatched_eqs = [k for k in range(n) if match[k] < 0]
    if unmatched_eqs:
        matched_cols = set(match[match >= 0])
        lost = [names[c] for c in range(n) if c not in matched_cols]
        shown = "; ".join(_equation_text(dae, k) for k in unmatched_eqs[:3])
        raise CausalizationError(
            f"{dae.name}: the DAE is structurally singular: no equation is left to determine "
            f"{', '.join(lost[:6])}, while equation(s) {shown} over-determine the others. "
            "Check for a missing or duplicated equation, or a high-index constraint."
        )


def _equation_text(dae: DAE, k: int, limit: int = 80) -> str:
    text = str(dae.residual[k])
    return f"#{k + 1} 0 = {text if len(text) <= limit else text[:limit] + '...'}"


def _blocks(incidence: ca.Sparsity) -> list[tuple[list[int], list[int]]]:
    """Blocks (equation rows, unknown columns) in an order in which they can be solved."""
    _, rowperm, colperm, rowblock, colblock, _, _ = incidence.btf()
    blocks = [(list(rowperm[rowblock[k]:rowblock[k + 1]]), list(colperm[colblock[k]:colblock[k + 1]]))
              for k in range(len(rowblock) - 1)]
    rows, cols = incidence.get_triplet()
    for order in (blocks, blocks[::-1]):
        block_of = {c: b for b, (_, bc) in enumerate(order) for c in bc}
        eq_block = {e: b for b, (be, _) in enumerate(order) for e in be}
        if all(block_of[c] <= eq_block[e] for e, c in zip(rows, cols)):
            return order
    raise CausalizationError("internal error: the block triangular form is not triangular")


# --------------------------------------------------------------------------- blocks


@dataclass
class _Assign:
    """Unknowns given explicitly by expressions of earlier unknowns and (t, x, u, p)."""

    symbols: list[ca.SX]
    definitions: list[ca.SX]
    block: BLTBlock


@dataclass
class _Implicit:
    """Unknowns defined implicitly by ``0 = residual``, solved by Newton's method."""

    symbols: list[ca.SX]
    residual: ca.SX
    guess: list[float]
    block: BLTBlock


def _algebraic_guesses(dae: DAE) -> dict[str, float]:
    """Start values of the algebraic variables at default parameters: Newton's first guess."""
    if not dae.algebraics:
        return {}
    starts = ca.Function("z0", [dae.parameter_vector()], [_vector(dae.algebraics, lambda v: v.start)])
    values = np.asarray(starts(dae.parameter_values()), dtype=float).ravel()
    return {v.name: float(x) for v, x in zip(dae.algebraics, values)}


def _solve_block(r, w, names, eqs, cols, n_derivatives, guesses):
    res = r[eqs]
    unknowns = [w[c] for c in cols]
    var_names = tuple(names[c] for c in cols)
    jac = ca.jacobian(res, ca.vertcat(*unknowns))
    if ca.depends_on(jac, ca.vertcat(*unknowns)):
        guess = [guesses.get(n, 0.0) for n in var_names]
        return _Implicit(unknowns, res, guess, BLTBlock("nonlinear", var_names))
    if len(cols) == 1:
        definition = -ca.substitute(res, unknowns[0], 0) / jac
        return _Assign(unknowns, [ca.simplify(definition)], BLTBlock("explicit", var_names))
    return _tear(res, unknowns, jac, var_names, is_derivative=[c < n_derivatives for c in cols])


def _tear(res, unknowns, jac, var_names, is_derivative):
    """Solve a linear block by tearing: sequential assignments plus a small dense solve."""
    n = len(unknowns)
    incidence = [set() for _ in range(n)]  # unknowns (local indices) in each equation
    for e, v in zip(*jac.sparsity().get_triplet()):
        incidence[e].add(v)

    def pivot(e: int, v: int) -> bool:
        c = jac[e, v]
        return c.is_constant() and float(ca.evalf(c)) != 0.0

    unknown = set(range(n))
    remaining = list(range(n))
    assigned: list[tuple[int, int]] = []  # (equation, unknown)
    tears: list[int] = []
    residual_eqs: list[int] = []
    while remaining:
        progress = False
        for e in list(remaining):
            open_vars = incidence[e] & unknown
            if not open_vars:
                residual_eqs.append(e)
                remaining.remove(e)
                progress = True
            elif len(open_vars) == 1 and pivot(e, v := next(iter(open_vars))):
                assigned.append((e, v))
                unknown.discard(v)
                remaining.remove(e)
                progress = True
        if not progress:
            tears.append(_choose_tear(unknown, remaining, incidence, is_derivative))
            unknown.discard(tears[-1])

    # Each assignment is v = -(res_e with v = 0) / coefficient, in terms of earlier unknowns.
    a_syms = [unknowns[v] for _, v in assigned]
    a_defs = [-ca.substitute(res[e], unknowns[v], 0) / jac[e, v] for e, v in assigned]
    t_syms = [unknowns[v] for v in tears]
    torn = res[residual_eqs] if residual_eqs else ca.SX(0, 1)
    if a_syms:
        _, (torn,) = ca.substitute_inplace(a_syms, list(a_defs), [torn], False)
    t_vec = ca.vertcat(*t_syms)
    matrix = ca.jacobian(torn, t_vec)
    offset = ca.substitute(torn, t_vec, ca.DM.zeros(len(t_syms)))
    solution = -offset / matrix if len(t_syms) == 1 else ca.solve(matrix, -offset)
    block = BLTBlock("linear", var_names, tuple(var_names[v] for v in tears))
    return _Assign([*t_syms, *a_syms], [*ca.vertsplit(solution), *a_defs], block)


def _choose_tear(unknown, remaining, incidence, is_derivative) -> int:
    """Tear a derivative if one is open (accelerations of mechanisms), else the most used unknown."""
    counts = Counter(v for e in remaining for v in incidence[e] & unknown)
    return max(counts, key=lambda v: (is_derivative[v], counts[v], -v))


# ------------------------------------------------------------------------- assembly


def _assemble(dae: DAE, steps, w) -> ExplicitODE:
    implicit = any(isinstance(s, _Implicit) for s in steps)
    if implicit:
        args = _mx_arguments(dae)
        w_values, _ = _values_mx(dae, steps, ca.vertsplit(w), args, "newton")
        w_code, loop_error = _values_mx(dae, steps, ca.vertsplit(w), args, "fast_newton")
    else:
        args = (dae.time, _vector(dae.states), _vector(dae.inputs), dae.parameter_vector(),
                dae.discrete_vector())
        syms = [s for step in steps for s in step.symbols]
        defs = [d for step in steps for d in step.definitions]
        _, w_values = ca.substitute_inplace(syms, defs, ca.vertsplit(w), False)
        w_code, loop_error = w_values, ca.DM(0)
    t, x, u, p, d = args

    starts = _vector(dae.states, lambda v: v.start)
    d_starts = _vector(dae.discrete, lambda v: v.start)
    if ca.depends_on(ca.vertcat(starts, d_starts),
                     ca.vertcat(dae.time, *[v.symbol for v in dae.all_variables()])):
        raise CausalizationError(f"{dae.name}: start values may depend on parameters only")
    x0 = ca.Function("x0", [dae.parameter_vector()], [starts], ["p"], ["x0"])

    generated = _generated(dae, args, w, _outputs(dae, args, w_code), loop_error)
    generated.start_states = x0
    if dae.initial.numel():
        x0, generated.initial_states = _initialization(dae, w, generated)
    outputs = _outputs(dae, args, w_values)
    names = ["t", "x", "u", "p"]
    view = ca.Function("d_view", [t, x, u, p], [_continuous_view(generated, t, x, u, p)])
    if dae.discrete:
        outputs = {k: ca.substitute(v, d, view(t, x, u, p)) for k, v in outputs.items()}
    f = ca.Function("f", [t, x, u, p], [outputs["xdot"]], names, ["xdot"])
    g = ca.Function("g", [t, x, u, p], [outputs["y"]], names, ["y"])
    z = ca.Function("z", [t, x, u, p], [outputs["z"]], names, ["z"])
    ode = ExplicitODE(dae, f, g, z, x0, [s.block for s in steps], generated)
    _check_finite_defaults(ode)
    _check_residual(ode, w, view)
    return ode


def _initialization(dae: DAE, w, generated: GeneratedFunctions):
    """The initial states from the initial equations: a Newton solve for the states not
    fixed (as many as there are initial equations, chosen by a matching), the rest at their
    start values. Returns ``x0(p)`` (at t = 0 and zero inputs; raises where Newton fails)
    and the generatable ``(t, x, u, p) -> (x0, error)`` for the FMU."""
    n_eq, free = dae.initial.numel(), [k for k, fixed in enumerate(dae.fixed) if not fixed]
    if n_eq > len(free):
        raise CausalizationError(f"{dae.name}: the initialisation is over-determined: {n_eq} initial "
                                 f"equation(s) for {len(free)} state(s) not fixed")
    G = ca.Function("G", [dae.time, _vector(dae.states), _vector(dae.inputs), dae.parameter_vector(),
                          dae.discrete_vector(), w], [dae.initial])
    t, x, u, p = (ca.MX.sym(n, k) for n, k in (("t", 1), ("x", len(dae.states)),
                                               ("u", len(dae.inputs)), ("p", len(dae.parameters))))
    known = ca.vertcat(t, x, u, p)

    def residual_of(unknown, chosen):
        state = ca.vertcat(*[unknown[chosen.index(k)] if k in chosen else x[k] for k in range(len(dae.states))])
        d = generated.d0(p)
        xdot, _ = generated.f(t, state, u, p, d)
        z, _ = generated.algebraics(t, state, u, p, d)
        return state, G(t, state, u, p, d, ca.vertcat(xdot, z))

    every = ca.MX.sym("x_free", len(free))
    free = _matched_states(dae, free, ca.jacobian(residual_of(every, free)[1], every).sparsity())
    generated.free_states = free
    unknown = ca.MX.sym("x_free", len(free))
    _, residual = residual_of(unknown, free)
    solved = {}
    for plugin in ("newton", "fast_newton"):
        options = {"abstol": 1e-12, "max_iter": 50}
        options.update({"error_on_fail": True} if plugin == "newton" else
                       {"abstolStep": 1e-14, "error_on_fail": False})
        solve = ca.rootfinder(f"initial_{plugin}", plugin,
                              ca.Function("init", [unknown, known], [residual]), options)
        x_free = solve(x[free], known)
        values = ca.vertcat(*[x_free[free.index(k)] if k in free else x[k] for k in range(len(dae.states))])
        scale = 1 + ca.mmax(ca.fabs(ca.jacobian(residual, unknown) @ unknown))
        error = ca.Function("init_error", [unknown, known], [ca.mmax(ca.fabs(residual)) / scale])
        solved[plugin] = (values, error(x_free, known))
    at_zero = ca.Function("x0_at", [t, x, u, p], [solved["newton"][0]])
    guess = generated.start_states(p)
    x0 = ca.Function("x0", [p], [at_zero(0, guess, ca.DM.zeros(u.numel()), p)], ["p"], ["x0"])
    initial_states = ca.Function("initial_states", [t, x, u, p], list(solved["fast_newton"]),
                                 ["t", "x", "u", "p"], ["x0", "error"])
    return x0, initial_states


def _matched_states(dae: DAE, free: list[int], sparsity: ca.Sparsity) -> list[int]:
    """The free states the initial equations determine, one per equation (a matching on how
    the equations, through the model's, depend on them); the others keep their starts."""
    n_eq = dae.initial.numel()
    rows, cols = sparsity.get_triplet()
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_eq, len(free)))
    match = maximum_bipartite_matching(graph, perm_type="column")
    if (match < 0).any():
        k = int(np.flatnonzero(match < 0)[0])
        raise CausalizationError(f"{dae.name}: the initial equations do not determine the states: "
                                 f"initial equation 0 = {dae.initial[k]} has no state left to fix "
                                 "(the others are fixed, or taken by other initial equations)")
    return sorted(free[c] for c in match)


def _outputs(dae: DAE, args, w_values) -> dict:
    """Derivatives, outputs and algebraic variables from the unknowns' values."""
    _, x, u, _, d = args
    n_x = len(dae.states)
    value_of = dict(zip((v.name for v in dae.algebraics), w_values[n_x:]))
    value_of.update(zip((v.name for v in dae.states), ca.vertsplit(x)))
    value_of.update(zip((v.name for v in dae.inputs), ca.vertsplit(u)))
    value_of.update(zip((v.name for v in dae.discrete), ca.vertsplit(d)))
    return {"xdot": ca.vertcat(*w_values[:n_x]), "y": ca.vertcat(*[value_of[n] for n in dae.outputs]),
            "z": ca.vertcat(*w_values[n_x:]), "w": ca.vertcat(*w_values)}


def _continuous_view(generated: GeneratedFunctions, t, x, u, p):
    """The discrete variables as the CasADi model's own f, g and z see them: relations
    literal (as if in noEvent), the model's discrete variables at their start values."""
    d = generated.d0(p)
    flags = generated.relation_flags
    if not flags:
        return d
    no_samples = ca.DM.zeros(generated.n_samples)
    for _ in range(2):  # a relation on a variable that depends on another relation's flag
        _, d_next = generated.update(t, x, u, p, d, no_samples, 0)
        d = ca.vertcat(*[d_next[k] if k in flags else d[k] for k in range(d.numel())])
    return d


def _generated(dae: DAE, args, w, outputs, loop_error) -> GeneratedFunctions:
    """The functions over ``(t, x, u, p, d)`` the FMU is generated from."""
    names = ["t", "x", "u", "p", "d"]
    args = list(args)
    symbolic = ca.SX if isinstance(args[0], ca.SX) else ca.MX
    ev = dae.events
    n_samples = ev.sample_flags.numel() if ev else 0
    s, init = symbolic.sym("s", n_samples), symbolic.sym("init")
    if ev:
        event_args = [dae.time, _vector(dae.states), _vector(dae.inputs), dae.parameter_vector(),
                      dae.discrete_vector(), w, ev.sample_flags, ev.initial_flag]
        events = ca.Function("events", event_args, [ca.vertcat(ev.indicators, ev.scales), ev.update_x,
                                                    ev.update_d])
        indicators, x_next, d_next = events(*args, outputs["w"], s, init)
        start, interval = ev.sample_start, ev.sample_interval
    else:
        indicators, x_next, d_next = symbolic(0, 1), args[1], args[4]
        start = interval = ca.SX(0, 1)  # (over the parameters' SX symbols, as the events')
    conditions = ca.vertcat(*[c for c, _ in dae.assertions]) if dae.assertions else ca.SX(0, 1)
    assertions = ca.Function("a", [dae.time, _vector(dae.states), _vector(dae.inputs),
                                   dae.parameter_vector(), dae.discrete_vector(), w], [conditions])
    return GeneratedFunctions(
        assertions=ca.Function("assertions", args, [assertions(*args, outputs["w"])], names, ["hold"]),
        messages=[m for _, m in dae.assertions],
        f=ca.Function("f", args, [outputs["xdot"], loop_error], names, ["xdot", "loop_error"]),
        g=ca.Function("g", args, [outputs["y"], loop_error], names, ["y", "loop_error"]),
        algebraics=ca.Function("z", args, [outputs["z"], loop_error], names, ["z", "loop_error"]),
        d0=ca.Function("d0", [dae.parameter_vector()], [_vector(dae.discrete, lambda v: v.start)]),
        indicators=ca.Function("indicators", args, [indicators], names, ["indicators"]),
        update=ca.Function("update", [*args, s, init], [x_next, d_next],
                           [*names, "samples", "initial"], ["x_next", "d_next"]),
        samples=ca.Function("samples", [dae.parameter_vector()], [start, interval],
                            ["p"], ["start", "interval"]),
        loop_error=ca.Function("loop_error", args, [loop_error], names, ["error"]),
        relation_ops=list(ev.relation_ops) if ev else [],
        relation_flags=list(ev.relation_flags) if ev else [],
        exported=ev.exported if ev else 0)


def _vector(variables, attribute=lambda v: v.symbol):
    return ca.vertcat(*[attribute(v) for v in variables]) if variables else ca.SX(0, 1)


def _mx_arguments(dae: DAE):
    return (ca.MX.sym("t"), ca.MX.sym("x", len(dae.states)), ca.MX.sym("u", len(dae.inputs)),
            ca.MX.sym("p", len(dae.parameters)), ca.MX.sym("d", len(dae.discrete)))


LOOP_TOLERANCE = 1e-8
"""A nonlinear loop's residual at its Newton solution above this, relative to the scale of its
equations (``1 + |J w|``), is a failed solve."""


def _values_mx(dae: DAE, steps, unknowns, args, plugin: str):
    """The unknowns' values over MX ``args`` when Newton's method is needed, and the largest
    relative residual of a loop's solution. ``plugin`` "newton" raises where Newton fails
    (the CasADi model); "fast_newton" can be generated as C (the FMU), its failure is seen
    in that residual."""
    value = {dae.time.name(): args[0]}
    for group, vec in ((dae.states, args[1]), (dae.inputs, args[2]), (dae.parameters, args[3]),
                       (dae.discrete, args[4])):
        value.update({v.symbol.name(): vec[k] for k, v in enumerate(group)})

    errors = []
    options = {"abstol": 1e-12, "max_iter": 50}
    if plugin == "newton":
        options["error_on_fail"] = True
    else:
        options.update(abstolStep=1e-14, error_on_fail=False)
    for n, step in enumerate(steps):
        if isinstance(step, _Assign):  # (a torn block's assignments use its tear variables)
            _, explicit = ca.substitute_inplace(step.symbols, list(step.definitions),
                                                list(step.definitions), False)
            exprs = ca.vertcat(*explicit)
        else:
            exprs = step.residual
        deps = [s for s in ca.symvar(exprs) if s.name() in value]
        dep_sx = ca.vertcat(*deps) if deps else ca.SX(0, 1)
        dep_mx = ca.vertcat(*[value[s.name()] for s in deps]) if deps else ca.MX(0, 1)
        if isinstance(step, _Assign):
            out = ca.Function(f"block{n}", [dep_sx], [exprs])(dep_mx)
        else:
            unknown = ca.vertcat(*step.symbols)
            residual = ca.Function(f"block{n}", [unknown, dep_sx], [exprs])
            solver = ca.rootfinder(f"newton{n}", plugin, residual, options)
            out = solver(ca.DM(step.guess), dep_mx)
            scale = 1 + ca.fabs(ca.jacobian(exprs, unknown) @ unknown)
            relative = ca.Function(f"loop{n}", [unknown, dep_sx], [ca.mmax(ca.fabs(exprs) / scale)])
            errors.append(relative(out, dep_mx))
        value.update({s.name(): out[k] for k, s in enumerate(step.symbols)})
    loop_error = ca.mmax(ca.vertcat(*errors)) if errors else ca.MX(0)
    return [value[s.name()] for s in unknowns], loop_error


RESIDUAL_TOLERANCE = 1e-8
"""Relative: the DAE residual at the explicit ODE's solution, against the equations' scale."""


def _check_residual(ode: ExplicitODE, w, view: ca.Function) -> None:
    """The explicit ODE put back into the flattened DAE, 0 = F(t, x, der(x), z, u, p), at
    random points near the start values: any |F| above ``RESIDUAL_TOLERANCE`` times the
    scale of its equation is an error of the causalisation (a wrong block solution), never
    passed on to an FMU. Points where the model cannot be evaluated are skipped."""
    dae = ode.dae
    t, x, u, p = dae.time, _vector(dae.states), _vector(dae.inputs), dae.parameter_vector()
    r, d = dae.residual, dae.discrete_vector()
    F = ca.Function("F", [t, x, u, p, d, w], [r, ca.jacobian(r, w) @ w])
    rng = np.random.default_rng(0)
    p0 = ode.parameters()
    x0 = np.asarray(ode.x0(p0), float).ravel()
    for _ in range(3):
        xs = x0 * (1 + 0.1 * rng.standard_normal(x0.size)) + 0.1 * rng.standard_normal(x0.size)
        us, ts = 0.1 * rng.standard_normal(len(dae.inputs)), float(rng.uniform(0, 1))
        try:
            ws = np.concatenate([ode.rhs(ts, xs, us, p0), np.asarray(ode.algebraics(ts, xs, us, p0), float).ravel()])
            ds = view(ts, xs, us, p0)  # as ode.f sees the discrete variables
            residual, scale = (np.abs(np.asarray(v, float).ravel()) for v in F(ts, xs, us, p0, ds, ws))
        except RuntimeError:
            continue
        if not (np.isfinite(ws).all() and np.isfinite(residual).all()):
            continue
        bad = np.flatnonzero(residual > RESIDUAL_TOLERANCE * (1.0 + scale))
        if bad.size:
            k = int(bad[0])
            raise CausalizationError(
                f"{ode.name}: internal error: the explicit ODE does not satisfy equation "
                f"{_equation_text(dae, k)} (residual {residual[k]:.3g}); please report it")


def _check_finite_defaults(ode: ExplicitODE) -> None:
    """Catch a division by zero or similar at the model's default point early."""
    p = ode.parameters()
    try:
        value = ode.rhs(0.0, ode.x0(p), np.zeros(len(ode.input_names)), p)
    except RuntimeError:
        return  # a rootfinder may legitimately fail at an arbitrary point; the FMU reports it
    bad = [f"der({ode.state_names[k]})" for k in np.flatnonzero(~np.isfinite(value))]
    if bad:
        raise CausalizationError(
            f"{ode.name}: the explicit ODE is not finite at the start values with default "
            f"parameters and zero inputs ({', '.join(bad[:5])}); a block may be singular there"
        )
