"""Hybrid Modelica: when-equations, reinit, pre, sample and the relations that generate events.

The front end's pass for the discrete part of a model (Modelica Language Specification 3.6,
chapter 8.5-8.6, "Events and Synchronization"), with the semantics of its crossing functions:

- every relation ``a < b`` (also ``<=``, ``>``, ``>=``) outside ``noEvent()`` and outside
  functions becomes a *relation flag*, a discrete variable held constant while the solver
  integrates, and an *event indicator* ``a - b``. An event happens where the relation's
  literal value would differ from its flag; the flag is then updated;
- a variable assigned in a ``when``-equation is a *discrete* variable, constant between
  events; ``pre(v)`` is its value before the event iteration step;
- at an event, the *update* ``(x, d) -> (x', d')`` is iterated to a fixed point (the event
  iteration): relation flags take their literal values, each ``when`` branch whose condition
  became true (its edge) assigns its discrete variables and reinitialises its states
  (``reinit``), an ``elsewhen`` branch only if no earlier branch of its clause fires;
- ``sample(start, interval)`` is a time event: the FMU computes its ticks itself;
  ``initial()`` is true in the event iteration at the end of initialisation, where the
  other conditions take their values without firing.

The pass works on pymoca's flat AST before pymoca's CasADi generator runs (which has no
when-equations), and during it (relations, ``pre`` and ``sample`` become symbols); the
result, :class:`Events`, is expressed in the DAE's symbols by :meth:`EventPass.to_sx`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

__all__ = ["Events", "EventPass", "RELATIONS"]

RELATIONS = ("<", "<=", ">", ">=")
"""The relations that generate events, in the order of their codes in the generated C."""


@dataclass
class Events:
    """The discrete part of a DAE, in the DAE's symbols (``d`` are its discrete variables)."""

    indicators: ca.SX
    """One event indicator per relation flag: ``a - b`` of relation ``a op b``."""
    scales: ca.SX
    """Each indicator's scale, ``1 + |a| + |b|`` (for Model Exchange's hysteresis)."""
    relation_ops: list[int]
    """Each indicator's relation, an index into :data:`RELATIONS`."""
    relation_flags: list[int]
    """Index into the discrete variables of each indicator's flag."""
    update_x: ca.SX
    """The states after one event iteration step (``reinit``)."""
    update_d: ca.SX
    """The discrete variables after one event iteration step."""
    sample_flags: ca.SX
    """Symbols: 1 where ``sample`` k ticks at this event."""
    initial_flag: ca.SX
    """Symbol: 1 in the event iteration at the end of initialisation (``initial()``)."""
    sample_start: ca.SX
    sample_interval: ca.SX
    """Each ``sample``'s start and interval, expressions of the parameters."""
    exported: int
    """The first ``exported`` discrete variables are the model's own (the rest are flags)."""

    @property
    def n_indicators(self) -> int:
        return self.indicators.numel()


@dataclass
class _When:
    conditions: list
    """AST condition of each branch (when, elsewhen, ...)."""
    bodies: list
    """Per branch: ("assign", name, rhs AST) and ("reinit", name, expr AST)."""


@dataclass
class _Relation:
    op: str
    lhs: ca.MX
    rhs: ca.MX
    flag: ca.MX


@dataclass
class EventPass:
    """What the pass collects from one flat class; see the module docstring."""

    refuse: callable
    whens: list[_When] = field(default_factory=list)
    discrete: list[str] = field(default_factory=list)
    literal_nodes: set = field(default_factory=set)
    relations: list[_Relation] = field(default_factory=list)
    pres: list[tuple[ca.MX, ca.MX]] = field(default_factory=list)
    samples: list[tuple[ca.MX, ca.MX, ca.MX]] = field(default_factory=list)
    initial: ca.MX = field(default_factory=lambda: ca.MX.sym("$initial"))
    translated: dict = field(default_factory=dict)
    assertions: list = field(default_factory=list)
    """``assert(condition, message)`` equations: (condition AST, message)."""

    @property
    def hybrid(self) -> bool:
        return bool(self.whens or self.relations)

    # ------------------------------------------------------------------- before pymoca

    def extract(self, flat_class) -> None:
        """Take the when-equations out of ``flat_class`` and make their targets discrete
        (pymoca sees them as parameters, so that no continuous equation is wanted for them);
        the expressions to translate go to ``flat_class.event_probes``, which pymoca's
        generator walks like the rest of the class."""
        from pymoca import ast

        kept, probes = [], []
        for eq in flat_class.equations:
            if isinstance(eq, ast.Function) and eq.name == "assert":
                self.assertions.append((eq.arguments[0], _message(eq.arguments[1:], self.refuse)))
                probes.append(eq.arguments[0])
                continue
            if not isinstance(eq, ast.WhenEquation):
                kept.append(eq)
                continue
            when = _When(list(eq.conditions), [])
            for block in eq.blocks:
                body = []
                for item in block:
                    body.append(self._body_item(item, flat_class))
                when.bodies.append(body)
            probes += [*when.conditions, *[b[2] for body in when.bodies for b in body]]
            self.whens.append(when)
        flat_class.equations = kept
        for name in self.discrete:
            symbol = flat_class.symbols[name]
            symbol.prefixes = [*symbol.prefixes, "parameter"]
            symbol.value = symbol.start
        self._mark_literal(flat_class)
        flat_class.event_probes = probes

    def _body_item(self, item, flat_class):
        from pymoca import ast

        if isinstance(item, ast.Function) and item.name == "reinit" and len(item.arguments) == 2:
            target = item.arguments[0]
            if not _plain_ref(target) or target.name not in flat_class.symbols:
                self.refuse("reinit of anything but a state variable")
            return ("reinit", target.name, item.arguments[1])
        if isinstance(item, ast.Function) and item.name in ("assert", "terminate"):
            self.refuse(f"{item.name}() in a when-equation")
        if isinstance(item, ast.Equation) and _plain_ref(item.left) and item.left.name in flat_class.symbols:
            symbol = flat_class.symbols[item.left.name]
            if _declared_scalar(symbol) is False:
                self.refuse(f"when-equation assigning the array {item.left.name}")
            if {"parameter", "constant", "input"} & set(symbol.prefixes):
                self.refuse(f"when-equation assigning {item.left.name}, which is not a variable")
            if item.left.name not in self.discrete:
                self.discrete.append(item.left.name)
            return ("assign", item.left.name, item.right)
        self.refuse("in a when-equation, anything but 'v = expression' of a scalar variable and "
                    "reinit(x, expression)")

    def _mark_literal(self, flat_class) -> None:
        """Relations inside noEvent(), smooth() and when-bodies are literal: no event."""
        from pymoca import ast

        def visit(node, inside):
            if isinstance(node, list):
                for n in node:
                    visit(n, inside)
                return
            if not isinstance(node, ast.Node):
                return
            if isinstance(node, ast.Expression):
                op = _op_name(node)
                if inside and op in RELATIONS:
                    self.literal_nodes.add(id(node))
                inside = inside or op in ("noEvent", "smooth")
            for value in vars(node).values():
                if isinstance(value, (list, ast.Node)):
                    visit(value, inside)

        visit([flat_class.equations, [w.conditions for w in self.whens]], False)
        # A when-body is evaluated at events only, an assertion after steps: no events.
        visit([[b[2] for w in self.whens for body in w.bodies for b in body],
               [condition for condition, _ in self.assertions]], True)

    # ------------------------------------------------------------------- inside pymoca

    def translate(self, gen, tree, op: str, operands: list):
        """The MX of an event operator or relation, or None to leave it to pymoca."""
        in_function = gen.current_class.type == "function"
        if op in RELATIONS and len(operands) == 2 and not in_function and id(tree) not in self.literal_nodes:
            lhs, rhs = (ca.MX(o) for o in operands)
            if not self._varies(gen, ca.vertcat(lhs, rhs)):
                return None
            if lhs.numel() != 1 or rhs.numel() != 1:
                self.refuse("a relation between arrays", r"[<>]")
            if gen.for_loops:
                self.refuse("a relation inside a for-equation (it would generate one event per "
                            "element; write the equations out, or wrap it in noEvent())", r"\bfor\b")
            flag = ca.MX.sym(f"$relation{len(self.relations) + 1}")
            self.relations.append(_Relation(op, lhs, rhs, flag))
            return flag
        if op == "noEvent" and len(operands) == 1:
            return operands[0]
        if op == "smooth" and len(operands) == 2:
            return operands[1]
        if op == "homotopy" and len(operands) == 2:  # (MLS 3.7.4.4: a tool may use the actual)
            return operands[0]
        if op == "pre" and len(operands) == 1:
            return self._pre(ca.MX(operands[0]))
        if op == "edge" and len(operands) == 1:
            b = ca.MX(operands[0])
            return b * (1 - self._pre(b))
        if op == "change" and len(operands) == 1:
            v = ca.MX(operands[0])
            return v != self._pre(v)
        if op == "sample" and len(operands) == 2:
            start, interval = (ca.MX(o) for o in operands)
            if self._varies(gen, ca.vertcat(start, interval)):
                self.refuse("sample() with a start or interval that is not a parameter expression",
                            r"\bsample\s*\(")
            flag = ca.MX.sym(f"$sample{len(self.samples) + 1}")
            self.samples.append((start, interval, flag))
            return flag
        if op == "initial" and not operands:
            return self.initial
        if op in RELATIONS:
            return None  # (literal: pymoca translates it)
        self.refuse(f"{op}() with {len(operands)} argument(s)", rf"\b{op}\s*\(")

    def _pre(self, operand: ca.MX) -> ca.MX:
        if operand.numel() != 1:
            self.refuse("pre() of an array", r"\bpre\s*\(")
        symbol = ca.MX.sym(f"$pre{len(self.pres) + 1}")
        self.pres.append((symbol, operand))
        return symbol

    def _varies(self, gen, expr: ca.MX) -> bool:
        """True if ``expr`` involves time or a continuous variable (not only parameters,
        constants and discrete variables, which change only at events)."""
        for s in ca.symvar(expr):
            name = s.name()
            if name.startswith("$"):
                continue
            symbol = gen.current_class.symbols.get(name)
            if name == "time" or symbol is None or not {"parameter", "constant"} & set(symbol.prefixes):
                return True
        return False

    def translate_probes(self, gen, flat_class) -> None:
        """After pymoca's walk: the MX of every when condition and body expression, and of
        every assertion's condition (a bare reference is looked up in ``flat_class``)."""
        nodes = [condition for condition, _ in self.assertions]
        for w in self.whens:
            nodes += [*w.conditions, *[b[2] for body in w.bodies for b in body]]
        gen.entered_classes.append(flat_class)
        try:
            for node in nodes:
                self.translated[id(node)] = ca.MX(gen.get_mx(node))
        finally:
            gen.entered_classes.pop()

    def _when_updates(self, mx_to_sx, resolve, init, discrete, states):
        """The when-branches in order: each fires on the rising edge of its condition (an
        ``elsewhen`` only if no earlier branch of its clause fires; at initialisation only
        through ``initial()``); returns the discrete variables' and states' new values (by
        name: (symbol, value)) and the condition flags with their new values."""
        d_env: dict[str, tuple] = {}
        x_env: dict[str, tuple] = {}
        by_name = {v.name: v for v in discrete}
        state_by_name = {v.name: v for v in states}
        condition_vars = []
        for w in self.whens:
            earlier = ca.SX(0)
            for condition, body in zip(w.conditions, w.bodies):
                c = resolve(mx_to_sx([self.translated[id(condition)]])[0], d_env) != 0
                at_init = c * (1 - ca.substitute(c, init, 0))
                flag = ca.SX.sym(f"$condition{len(condition_vars) + 1}")
                condition_vars.append(((flag, "when condition"), c))
                fire = ca.if_else(init, at_init, c * (1 - flag)) * (1 - earlier)
                earlier = earlier + fire
                for kind, name, node in body:
                    value = resolve(mx_to_sx([self.translated[id(node)]])[0], {**d_env, **x_env})
                    if kind == "reinit" and name not in state_by_name:
                        self.refuse(f"reinit({name}, ...) of a variable that is not a state")
                    env = d_env if kind == "assign" else x_env
                    sym = (by_name if kind == "assign" else state_by_name)[name].symbol
                    env[name] = (sym, ca.if_else(fire, value, env.get(name, (sym, sym))[1]))
        return d_env, x_env, condition_vars

    def assertions_sx(self, mx_to_sx) -> list[tuple[ca.SX, str]]:
        """Each ``assert(condition, message)`` as (condition, message); the condition is
        literal (an assertion generates no event)."""
        if not self.assertions:
            return []
        conditions = mx_to_sx([self.translated[id(c)] for c, _ in self.assertions])
        return [(c, message) for c, (_, message) in zip(conditions, self.assertions)]

    # ------------------------------------------------------------------- into the DAE

    def symbols(self) -> list[ca.MX]:
        """The scalar MX symbols this pass introduced (to be given SX twins)."""
        return [self.initial, *[r.flag for r in self.relations], *[p for p, _ in self.pres],
                *[s[2] for s in self.samples]]

    def to_sx(self, mx_to_sx, sx_of, discrete: list, states: list) -> tuple[Events, list[tuple]]:
        """:class:`Events` in SX. ``mx_to_sx`` converts MX expressions, ``sx_of`` maps an
        introduced MX symbol to its SX symbol; ``discrete`` are the model's discrete
        Variables (in :attr:`discrete` order), ``states`` its states. Returns the events and
        the flags (symbol, description) to append to the discrete variables."""
        pre_syms = [sx_of(p) for p, _ in self.pres]
        pre_vals = mx_to_sx([o for _, o in self.pres]) if self.pres else []
        flags = [sx_of(r.flag) for r in self.relations]
        sides = mx_to_sx([e for r in self.relations for e in (r.lhs, r.rhs)])
        lhs, rhs = sides[0::2], sides[1::2]
        literal = [_relation(r.op, a, b) for r, a, b in zip(self.relations, lhs, rhs)]
        flag_vars = [(s, "relation flag") for s in flags]

        def resolve(sx, env):
            """A when expression at this event iteration step: new relation values, the
            values assigned so far, pre() as the value before the step."""
            if flags:
                sx = ca.substitute(sx, ca.vertcat(*flags), ca.vertcat(*literal))
            if env:  # name -> (symbol, its value so far)
                symbols, values = zip(*env.values())
                sx = ca.substitute(sx, ca.vertcat(*symbols), ca.vertcat(*values))
            if pre_syms:
                sx = ca.substitute(sx, ca.vertcat(*pre_syms), ca.vertcat(*pre_vals))
            return sx

        init = sx_of(self.initial)
        d_env, x_env, condition_vars = self._when_updates(mx_to_sx, resolve, init, discrete, states)
        update_d = [d_env.get(v.name, (None, v.symbol))[1] for v in discrete]
        update_d += literal + [c for _, c in condition_vars]
        update_x = [x_env.get(v.name, (None, v.symbol))[1] for v in states]
        samples = mx_to_sx([e for s in self.samples for e in s[:2]]) if self.samples else []
        events = Events(
            indicators=_column([a - b for a, b in zip(lhs, rhs)]),
            scales=_column([1 + ca.fabs(a) + ca.fabs(b) for a, b in zip(lhs, rhs)]),
            relation_ops=[RELATIONS.index(r.op) for r in self.relations],
            relation_flags=[len(discrete) + k for k in range(len(flags))],
            update_x=_column(update_x),
            update_d=_column(update_d),
            sample_flags=_column([sx_of(s[2]) for s in self.samples]),
            initial_flag=init,
            sample_start=_column(samples[0::2]),
            sample_interval=_column(samples[1::2]),
            exported=len(discrete),
        )
        return events, flag_vars + [v for v, _ in condition_vars]


def _message(arguments, refuse) -> str:
    """An assertion's message: a string literal (a level argument is ignored)."""
    from pymoca import ast

    if arguments and isinstance(arguments[0], ast.Primary) and isinstance(arguments[0].value, str):
        return arguments[0].value.strip('"')
    refuse("assert() with a message that is not a string literal", r"\bassert\s*\(")


def _column(items) -> ca.SX:
    return ca.vertcat(*items) if len(items) else ca.SX(0, 1)


def _relation(op: str, a, b):
    return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[op]


def _op_name(node) -> str:
    from pymoca import ast

    op = node.operator
    return op.name if isinstance(op, ast.ComponentRef) else op


def _plain_ref(node) -> bool:
    from pymoca import ast

    return isinstance(node, ast.ComponentRef) and not node.child and \
        all(i is None for level in node.indices for i in level)


def _declared_scalar(symbol) -> bool:
    from pymoca import ast

    return all(isinstance(d, ast.Primary) and d.value is None
               for level in symbol.dimensions for d in level)
