"""Modelica front end: a Modelica class → a CasADi DAE in residual form.

pymoca parses and flattens the Modelica source and translates it into CasADi MX
expressions; this module checks the source for constructs outside the supported subset
(``docs/modelica-subset.md``), patches two gaps of pymoca's CasADi backend that our models
need, and rebuilds the result as a scalar :class:`DAE` over SX symbols, with every
parameter, unit and description attached.

Example
-------
>>> from cosim.modelica import load, library_path
>>> dae = load(library_path(), "Exoskeleton5DOF")
>>> [v.name for v in dae.inputs][:2]
['u[1]', 'u[2]']
"""

from __future__ import annotations

import copy
import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import close_matches
from .modelica_events import RELATIONS, EventPass, Events
from .paths import library_path

__all__ = ["ModelicaError", "UnsupportedConstruct", "Variable", "Parameter", "DAE", "load", "library_path"]


class ModelicaError(ValueError):
    """A Modelica model could not be loaded. The message names the file, class and construct."""


class UnsupportedConstruct(ModelicaError):
    """The model uses a construct the compiler does not take yet (the message names the file,
    line where it can be found, and the construct); the command line exits 2 for it."""


@dataclass(frozen=True)
class Variable:
    """One scalar model variable (state, algebraic, input or output)."""

    name: str
    symbol: ca.SX
    unit: str = ""
    description: str = ""
    start: ca.SX = field(default_factory=lambda: ca.SX(0.0))
    """Start value, an expression in the (independent) parameters."""


@dataclass(frozen=True)
class Parameter:
    """One scalar parameter. ``expression`` is set for a calculated parameter."""

    name: str
    symbol: ca.SX
    value: float
    unit: str = ""
    description: str = ""
    expression: ca.SX | None = None
    """For a calculated parameter: its value as an expression in the free parameters."""


@dataclass
class DAE:
    """A flat, scalar, semi-explicit-or-implicit DAE ``0 = F(t, x, der(x), z, u, p)``."""

    name: str
    source: Path
    time: ca.SX
    states: list[Variable]
    derivatives: list[ca.SX]
    """Symbols for ``der(x)``, in the order of :attr:`states`."""
    algebraics: list[Variable]
    inputs: list[Variable]
    outputs: list[str]
    """Names of the output variables (each a state, algebraic or input)."""
    parameters: list[Parameter]
    """Free (tunable) parameters, in declaration order."""
    calculated: list[Parameter]
    """Parameters bound to expressions of other parameters; eliminated from the equations."""
    structural: dict[str, int]
    """Integer parameters fixing array sizes; their values are built into the equations."""
    residual: ca.SX
    description: str = ""
    discrete: list[Variable] = field(default_factory=list)
    """Discrete-time variables (constant between events): those assigned in when-equations,
    then the relation and condition flags of :attr:`events`."""
    events: Events | None = None
    """The model's events (None for a purely continuous model)."""
    initial: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    """Initial equations ``0 = G(t, x, der(x), z, u, p)`` beyond start values: with them, the
    states not fixed are unknowns of the initialisation (their starts are guesses)."""
    fixed: list[bool] = field(default_factory=list)
    """Per state: ``fixed = true`` given."""
    assertions: list[tuple[ca.SX, str]] = field(default_factory=list)
    """``assert(condition, message)``: the condition (non-zero: holds) and the message."""

    def variable(self, name: str) -> Variable:
        """The state, algebraic or input called ``name``."""
        for v in itertools.chain(self.states, self.algebraics, self.inputs):
            if v.name == name:
                return v
        raise KeyError(_unknown(name, [v.name for v in self.all_variables()], "variable", self.name))

    def parameter(self, name: str) -> Parameter:
        """The free or calculated parameter called ``name``."""
        for p in itertools.chain(self.parameters, self.calculated):
            if p.name == name:
                return p
        names = [p.name for p in itertools.chain(self.parameters, self.calculated)]
        raise KeyError(_unknown(name, names, "parameter", self.name))

    def all_variables(self) -> list[Variable]:
        return [*self.states, *self.algebraics, *self.inputs]

    def parameter_values(self) -> np.ndarray:
        """Default values of the free parameters, in the order of :attr:`parameters`."""
        return np.array([p.value for p in self.parameters], dtype=float)

    def parameter_vector(self) -> ca.SX:
        return ca.vertcat(*[p.symbol for p in self.parameters])

    def discrete_vector(self) -> ca.SX:
        return ca.vertcat(*[v.symbol for v in self.discrete]) if self.discrete else ca.SX(0, 1)


def load(source: str | Path, class_name: str) -> DAE:
    """Load ``class_name`` from a Modelica file or package directory into a :class:`DAE`.

    ``class_name`` may be fully qualified (``RehabLib.ExoPatient``) or relative to the
    package in ``source`` (``ExoPatient``). Raises :class:`ModelicaError` for a syntax error,
    an unknown class or a construct outside the supported subset.
    """
    source = Path(source)
    files = _modelica_files(source)
    tree, conditional = _parse(files)
    _indexed_bindings_as_expressions(tree)
    qualified = _resolve_class(tree, class_name, source)
    where = f"{source}: class {qualified}"
    flat = _flatten(tree, qualified, where)
    _check_no_conditional_components(tree, qualified, flat.classes[qualified], conditional)
    _symbols_as_references(flat.classes[qualified])
    _package_constants(tree, flat.classes[qualified], qualified)
    _enumerations_as_integers(tree, flat.classes[qualified])
    for cls in flat.classes.values():  # CasADi names a function by an identifier: P.f as P_f
        if cls.type == "function":
            cls.name = cls.name.replace(".", "_")
    _resolve_end(flat.classes[qualified], where)
    _expand_array_literals(flat.classes[qualified])
    _algorithm_as_equations(flat.classes[qualified], files, qualified, where)
    _initial_values_as_starts(flat.classes[qualified])
    _unroll_loops_with_relations(flat.classes[qualified], where)
    events = _event_pass(flat.classes[qualified], files, qualified, where)
    _check_supported(flat, tree, qualified, where, files)
    model = _generate(flat, qualified, where, events)
    _check_size(model, where)
    return _to_dae(model, flat.classes[qualified], qualified, source, where, events)


# ----------------------------------------------------------------------------- parsing


def _modelica_files(source: Path) -> list[Path]:
    if source.is_dir():
        files = sorted(source.rglob("*.mo"))
        if not files:
            raise ModelicaError(f"{source}: no Modelica (.mo) files in this directory")
        return files
    if not source.is_file():
        raise ModelicaError(f"{source}: no such Modelica file or package directory")
    return [source]


MAX_NESTING = 100
"""The deepest nesting of brackets the front end takes (pymoca's parser recurses per level:
5,000 levels took 17 s to fail, 50,000 two and a half minutes)."""
_NESTING_TOKENS = re.compile(r'"(?:\\.|[^"\\])*"|//[^\n]*|/\*.*?\*/|[(\[{]|[)\]}]', re.S)


def _check_nesting(path: Path, text: str) -> None:
    """ModelicaError, in one pass over the text, where brackets (outside strings and comments)
    nest deeper than :data:`MAX_NESTING`."""
    depth = 0
    for token in _NESTING_TOKENS.finditer(text):
        c = token.group()
        if c in "([{":
            depth += 1
            if depth > MAX_NESTING:
                line = text.count("\n", 0, token.start()) + 1
                raise ModelicaError(f"{path}:{line}: brackets nested more than {MAX_NESTING} deep; "
                                    "the front end takes at most that (split the expression)")
        elif c in ")]}":
            depth -= 1


def _parse(files: list[Path]):
    """The files parsed into one tree, and the conditional components of each file."""
    from pymoca import parser

    tree, conditional = None, {}
    for path in files:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelicaError(f"{path}: cannot read the file as UTF-8 text: {exc}") from None
        _check_nesting(path, text)
        try:
            parsed = parser.parse(text)
        except parser.ModelicaSyntaxError as exc:
            line = (exc.text or "").rstrip()
            raise ModelicaError(
                f"{path}:{exc.lineno}:{exc.offset}: Modelica syntax error: {exc.msg}\n    {line}"
            ) from None
        except Exception as exc:  # pymoca raises bare exceptions for some grammar it lacks
            raise ModelicaError(f"{path}: pymoca cannot parse this file: {exc}") from None
        _check_end_names(text, path)
        conditional[path] = _conditional_components(text)
        if parsed is None:
            continue
        tree = parsed if tree is None else (tree.extend(parsed) or tree)
    return tree, conditional


_TOKEN = re.compile(r"""//[^\n]*|/\*.*?\*/|"(?:\\.|[^"\\])*"|'(?:\\.|[^'\\])*'|[A-Za-z_][A-Za-z0-9_]*|\S""",
                    re.DOTALL)
_CLASS_KEYWORDS = {"model", "block", "class", "package", "record", "connector", "function", "type",
                   "operator"}
_CLASS_PREFIXES = _CLASS_KEYWORDS | {"extends"}  # operator record, class extends ...


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*|'[^']*'")


def _check_end_names(text: str, path: Path) -> None:
    """``model A ... end B;`` is an error (pymoca does not check end names).

    A scan of the tokens (comments and strings skipped): a class keyword not inside an
    argument list opens a class, unless it is a short definition (``type T = Real``);
    ``end NAME;`` closes the innermost one and must name it."""
    tokens, lines, line, position = [], [], 1, 0
    for match in _TOKEN.finditer(text):
        line += text.count("\n", position, match.start())
        position = match.start()
        if not match.group().startswith(("//", "/*", '"')):
            tokens.append(match.group())
            lines.append(line)
    open_classes: list[str] = []
    k = 0
    while k < len(tokens) - 1:
        word, before = tokens[k], tokens[k - 1] if k else ";"
        if word in _CLASS_KEYWORDS and before not in ("(", ",", "end", "=", "."):
            j = k + 1
            while j < len(tokens) and tokens[j] in _CLASS_PREFIXES:
                j += 1
            if j + 1 < len(tokens) and tokens[j + 1] != "=":
                open_classes.append(tokens[j])
            k = j + 1
            continue
        closes = _NAME.fullmatch(tokens[k + 1]) and tokens[k + 1] not in ("if", "for", "when", "while")
        if word == "end" and closes and open_classes:  # (not x[end], x[2:end])
            name = open_classes.pop()
            if tokens[k + 1] != name:
                raise ModelicaError(f"{path}:{lines[k]}: 'end {tokens[k + 1]};' closes class {name!r}")
            k += 2
            continue
        k += 1


_SECTIONS = {"equation": "equations", "algorithm": "equations", "public": "elements",
             "protected": "elements"}


def _conditional_components(text: str) -> list[tuple[str, str, int]]:
    """The components declared with a condition (``Sub b(k = 1) if use_b;``) in ``text``, as
    (enclosing class, component, line): in an element section, a declaration with an ``if``
    outside brackets that is not an if-expression (no ``then`` after it)."""
    found, statement, lines, line, position = [], [], [], 1, 0
    section, classes, expect_name = "elements", [], False
    for match in _TOKEN.finditer(text):
        line += text.count("\n", position, match.start())
        position = match.start()
        token = match.group()
        if token.startswith(("//", "/*", '"')):
            continue
        if expect_name and token not in _CLASS_PREFIXES:
            classes.append(token)
            expect_name = False
            continue
        if token in _SECTIONS:
            section = _SECTIONS[token]
            statement, lines = [], []
            continue
        if token in _CLASS_KEYWORDS and (not statement or statement[-1] not in ("(", ",", "=", ".", "end")):
            section, statement, lines, expect_name = "elements", [], [], True
            continue
        if token != ";":
            statement.append(token)
            lines.append(line)
            continue
        if section == "elements" and statement and statement[0] != "end" and classes:
            depth = 0
            for k, word in enumerate(statement):
                depth += (word in ("(", "[", "{")) - (word in (")", "]", "}"))
                if depth == 0 and word == "if" and "then" not in statement[k:]:
                    names = [w for w, d in _depths(statement[:k]) if d == 0 and _NAME.fullmatch(w)]
                    if names:
                        found.append((classes[-1], names[-1], lines[k]))
                    break
        if statement[:1] == ["end"] and len(statement) == 2 and classes and statement[1] == classes[-1]:
            classes.pop()
            section = "elements"  # back in the enclosing class's elements
        elif "=" in statement[:2] and classes and len(statement) >= 1 and section == "elements" \
                and statement[0] == "=":  # a short class definition (type T = Real ...;)
            classes.pop()
        statement, lines = [], []
    return found


def _depths(tokens):
    depth = 0
    for word in tokens:
        if word in ("(", "[", "{"):
            depth += 1
            continue
        if word in (")", "]", "}"):
            depth -= 1
            continue
        yield word, depth


def _indexed_bindings_as_expressions(tree) -> None:
    """``Real a = x[1];``: pymoca 0.12's flattening drops the subscript of a binding that is
    a bare reference (``a = x``, an unbalanced model); the same reference as the expression
    ``+x[1]`` keeps it."""
    from pymoca import ast

    def visit(cls):
        for symbol in cls.symbols.values():
            for argument in getattr(symbol.class_modification, "arguments", []):
                modification = argument.value
                values = getattr(modification, "modifications", None)
                if values and isinstance(values[0], ast.ComponentRef) and \
                        any(i is not None for level in values[0].indices for i in level):
                    values[0] = ast.Expression(operator="+", operands=[values[0]])
        for inner in cls.classes.values():
            visit(inner)

    visit(tree)


def _check_no_conditional_components(tree, qualified: str, flat_class, conditional: dict) -> None:
    """UnsupportedConstruct naming file and line where the class contains a component that
    a class it uses (itself, what it extends, its components' classes, and theirs) declares
    with a condition: pymoca would keep the component whatever the condition."""
    used = _used_classes(tree, qualified)
    segments = {part for name in flat_class.symbols for part in name.split(".")[:-1]}
    for path, components in conditional.items():
        for cls, name, line in components:
            if cls in used and name in segments:
                raise UnsupportedConstruct(
                    f"{path}:{line}: unsupported construct: conditional component {name} "
                    "(declared with 'if'); declare it unconditionally, or leave it out")


def _used_classes(tree, qualified: str) -> set[str]:
    """Simple names of the classes ``qualified`` uses, found by their last name segment."""
    by_name: dict[str, list] = {}

    def index(cls):
        for name, inner in cls.classes.items():
            by_name.setdefault(name, []).append(inner)
            index(inner)

    index(tree)
    start = qualified.rpartition(".")[2]
    used, pending = set(), [start]
    while pending:
        name = pending.pop()
        if name in used:
            continue
        used.add(name)
        for cls in by_name.get(name, []):
            for extends in getattr(cls, "extends", []):
                pending.append(str(getattr(extends.component, "name", "")).rpartition(".")[2])
            for symbol in cls.symbols.values():
                type_name = getattr(symbol.type, "name", symbol.type)
                pending.append(str(type_name).rpartition(".")[2])
    return used


def _class_names(tree, prefix: str = "") -> list[str]:
    names = []
    for name, cls in tree.classes.items():
        full = f"{prefix}{name}"
        names.append(full)
        names.extend(_class_names(cls, full + "."))
    return names


def _resolve_class(tree, class_name: str, source: Path) -> str:
    names = _class_names(tree)
    if class_name in names:
        return class_name
    suffix = [n for n in names if n.endswith("." + class_name)]
    if len(suffix) == 1:
        return suffix[0]
    if len(suffix) > 1:
        raise ModelicaError(f"{source}: class name {class_name!r} is ambiguous: {', '.join(suffix)}")
    raise ModelicaError(_unknown(class_name, names, "class", str(source)))


def _unknown(name: str, known: list[str], what: str, where: str) -> str:
    close = close_matches(name, known, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"{where}: unknown {what} {name!r}{hint}"


def _flatten(tree, qualified: str, where: str):
    from pymoca import ast
    from pymoca.tree import flatten

    try:
        return flatten(tree, ast.ComponentRef.from_string(qualified))
    except Exception as exc:
        raise ModelicaError(f"{where}: cannot flatten the class: {exc}") from None


# ------------------------------------------------------------------ supported subset


def _symbols_as_references(flat_class) -> None:
    """pymoca writes the equation ``f = 0`` of an unconnected flow variable with the variable's
    declaration (a Symbol, which links back into the class tree) as its left side: a plain
    reference to it instead, as in every other equation."""
    from pymoca import ast

    for eq in flat_class.equations:
        for side in ("left", "right"):
            value = getattr(eq, side, None)
            if isinstance(value, ast.Symbol):
                setattr(eq, side, ast.ComponentRef(name=value.name))


def _package_constants(tree, flat_class, qualified: str) -> None:
    """Constants of the packages around the class (``constant Real g = 9.81;`` in its
    package, ``P.Q.c`` by its full name) that the equations use: pymoca 0.12's flattening
    leaves them undeclared. Each becomes a constant of the flat class, by the name used."""
    from pymoca import ast

    def referenced(node, out):
        if isinstance(node, ast.ComponentRef) and not node.child:
            out.add(node.name)
        if isinstance(node, list):
            for item in node:
                referenced(item, out)
        elif isinstance(node, ast.Node) and not isinstance(node, ast.Symbol):
            for value in vars(node).values():
                if isinstance(value, (list, ast.Node)):
                    referenced(value, out)
        return out

    def find(name):
        """The constant ``name`` refers to, from the innermost enclosing package out."""
        parts = qualified.split(".")
        for depth in range(len(parts) - 1, -1, -1):
            path = [*parts[:depth], *name.split(".")]
            cls = tree
            for part in path[:-1]:
                cls = cls.classes.get(part) if cls is not None else None
            symbol = cls.symbols.get(path[-1]) if cls is not None else None
            if symbol is not None and {"constant", "parameter"} & set(symbol.prefixes):
                return symbol
        return None

    pending = referenced([flat_class.equations, flat_class.initial_equations,
                          list(flat_class.symbols.values())], set())
    while pending:
        name = pending.pop()
        if name in flat_class.symbols or name == "time":
            continue
        symbol = find(name)
        if symbol is None:
            continue
        constant = copy.copy(symbol)
        constant.name = name
        for argument in getattr(symbol.class_modification, "arguments", []):  # (= 9.81, unit, ...)
            modification = argument.value
            attribute = getattr(getattr(modification, "component", None), "name", None)
            if attribute in ast.Symbol.ATTRIBUTES and getattr(modification, "modifications", None):
                setattr(constant, attribute, modification.modifications[0])
        flat_class.symbols[name] = constant
        pending |= referenced(constant.value, set()) - set(flat_class.symbols)


def _enumerations_as_integers(tree, flat_class) -> None:
    """Enumeration types as Integer variables and their literals as their ordinals
    (``type Mode = enumeration(Off, On)``: ``Mode.On`` is 2), as the Modelica specification
    defines ``Integer(Mode.On)``; pymoca 0.12 leaves the literals undeclared."""
    from pymoca import ast

    literals: dict[str, dict[str, int]] = {}

    def collect(cls, prefix):
        for name, inner in cls.classes.items():
            full = f"{prefix}{name}"
            values = list(inner.symbols.values())
            if values and all(isinstance(v, ast.EnumerationLiteral) for v in values):
                ordinals = {v.name: v.ordinal for v in values}
                literals[full] = literals[name] = ordinals
            collect(inner, full + ".")

    collect(tree, "")
    if not literals:
        return

    def ordinal(node):
        if not isinstance(node, ast.ComponentRef):
            return None
        if node.child and len(node.child) == 1 and node.name in literals and not node.child[0].child:
            return literals[node.name].get(node.child[0].name)
        enum, _, literal = node.name.rpartition(".")
        return literals.get(enum, {}).get(literal) if not node.child else None

    def replaced(node):
        def literal(n):
            value = ordinal(n)
            return None if value is None else ast.Primary(value=value)
        return _replaced(node, literal)

    for symbol in flat_class.symbols.values():
        if isinstance(symbol.type, str) and symbol.type.split(".")[-1] in literals:
            symbol.type = "Integer"
        for attribute in ast.Symbol.ATTRIBUTES:
            setattr(symbol, attribute, replaced(getattr(symbol, attribute)))
    flat_class.equations = replaced(flat_class.equations)
    flat_class.initial_equations = replaced(flat_class.initial_equations)


def _replaced(node, replacement):
    """``node`` (an AST node or a list of them) with every node for which ``replacement``
    gives a value replaced by it, changed in place below (not into declarations, which link
    back into the class tree)."""
    from pymoca import ast

    new = replacement(node)
    if new is not None:
        return new
    if isinstance(node, list):
        return [_replaced(item, replacement) for item in node]
    if isinstance(node, ast.Node) and not isinstance(node, ast.Symbol):
        for key, item in vars(node).items():
            if isinstance(item, (list, ast.Node)):
                setattr(node, key, _replaced(item, replacement))
    return node


def _resolve_end(flat_class, where: str) -> None:
    """``end`` in a subscript (``x[end]``, ``x[2:end]``, ``x[end - 1]``) as the size of that
    dimension of the variable subscripted (pymoca 0.12 reads it as a variable named end)."""
    from pymoca import ast

    def is_end(node):
        return isinstance(node, ast.ComponentRef) and node.name == "end" and not node.child

    def substituted(node, size):
        return _replaced(node, lambda n: size if is_end(n) else None)

    def size_of(ref, position):
        symbol = flat_class.symbols.get(ref.name)
        dims = symbol.dimensions[-1] if symbol is not None and symbol.dimensions else []
        if position >= len(dims) or (isinstance(dims[position], ast.Primary) and dims[position].value is None):
            raise ModelicaError(f"{where}: 'end' in subscript {position + 1} of {ref.name!r}, which "
                                "has no such dimension")
        return dims[position]

    def visit(node):
        if isinstance(node, list):
            for item in node:
                visit(item)
            return
        if not isinstance(node, ast.Node):
            return
        if isinstance(node, ast.ComponentRef) and node.indices and node.indices[-1]:
            node.indices[-1] = [index if index is None else substituted(index, size_of(node, k))
                                for k, index in enumerate(node.indices[-1])]
        for value in vars(node).values():
            if isinstance(value, (list, ast.Node)):
                visit(value)

    for section in ("equations", "initial_equations", "statements", "initial_statements"):
        visit(getattr(flat_class, section, []))


def _expand_array_literals(flat_class) -> None:
    """``A = [a, b; c, d]`` and ``y = {u, 2*v}`` (a whole variable against an array or matrix
    literal, either side) as one equation per element, ``A[1,1] = a``, ... (pymoca 0.12
    cannot translate the literal); other uses of a literal stay refused."""
    from pymoca import ast

    def elements(array, index=()):
        for k, value in enumerate(array.values, start=1):
            if isinstance(value, ast.Array):
                yield from elements(value, (*index, k))
            else:
                yield (*index, k), value

    expanded = []
    for eq in flat_class.equations:
        sides = (eq.left, eq.right) if isinstance(eq, ast.Equation) else ()
        whole = [s for s in sides if isinstance(s, ast.ComponentRef) and not s.child
                 and all(i is None for level in s.indices for i in level)]
        literal = [s for s in sides if isinstance(s, ast.Array)]
        if len(whole) != 1 or len(literal) != 1:
            expanded.append(eq)
            continue
        ref, array = whole[0], literal[0]
        for index, value in elements(array):
            element = ast.ComponentRef(name=ref.name, indices=[[ast.Primary(value=i) for i in index]])
            expanded.append(ast.Equation(left=element, right=value, comment=getattr(eq, "comment", "")))
    flat_class.equations = expanded


def _initial_values_as_starts(flat_class) -> None:
    """``initial equation x = expr;`` with ``x`` a scalar variable and ``expr`` of parameters
    and constants only: the start value ``expr``, fixed. Other initial equations (steady
    state ``der(x) = 0``, an implicit condition) stay, and are refused with their line."""
    from pymoca import ast

    def constant_only(node):
        if isinstance(node, ast.ComponentRef):
            symbol = flat_class.symbols.get(node.name)
            return symbol is not None and bool({"parameter", "constant"} & set(symbol.prefixes)) \
                and not node.child
        if isinstance(node, list):
            return all(constant_only(n) for n in node)
        if isinstance(node, ast.Node):
            return all(constant_only(v) for v in vars(node).values() if isinstance(v, (list, ast.Node)))
        return True

    kept = []
    for eq in flat_class.initial_equations:
        left = getattr(eq, "left", None)
        symbol = flat_class.symbols.get(left.name) if isinstance(left, ast.ComponentRef) else None
        scalar = symbol is not None and not left.child and all(i is None for lv in left.indices for i in lv) \
            and _declared_dims(symbol) == 0
        if isinstance(eq, ast.Equation) and scalar and constant_only(eq.right) \
                and not {"parameter", "constant"} & set(symbol.prefixes):
            symbol.start, symbol.fixed = eq.right, ast.Primary(value=True)
        else:
            kept.append(eq)
    flat_class.initial_equations = kept


def _algorithm_as_equations(flat_class, files, qualified: str, where: str) -> None:
    """A model's algorithm section as equations: assignments, if/elseif/else and for-loops
    over constant ranges are run symbolically, each variable's last value becoming one
    equation (``y := 2*u; if u > 0 then y := y + x; end if;`` gives
    ``y = if u > 0 then 2*u + x else 2*u``). Anything else in it is refused with its line:
    while-loops, when, calls, a variable read before the algorithm assigns it."""
    from pymoca import ast

    if not flat_class.statements:
        return
    located = _located(files, qualified, "algorithm") or where

    def refuse(what):
        raise UnsupportedConstruct(f"{located}: unsupported construct: {what} in an algorithm section")

    def constant(node, loops):
        if isinstance(node, ast.Primary) and isinstance(node.value, (int, float)):
            return node.value
        if isinstance(node, ast.ComponentRef) and node.name in loops and not node.child:
            return loops[node.name]
        if isinstance(node, ast.Expression) and node.operator in ("+", "-", "*") and node.operands:
            values = [constant(o, loops) for o in node.operands]
            if node.operator == "-" and len(values) == 1:
                return -values[0]
            result = values[0]
            for v in values[1:]:
                result = result + v if node.operator == "+" else result - v if node.operator == "-" else result * v
            return result
        refuse("a subscript or range that is not a constant")

    def key(ref, loops):
        indices = tuple(int(constant(i, loops)) for level in ref.indices for i in level if i is not None)
        return ref.name, indices

    def value(node, env, loops, assigned):
        if isinstance(node, ast.ComponentRef) and not node.child:
            if node.name in loops and not any(i is not None for level in node.indices for i in level):
                return ast.Primary(value=loops[node.name])
            k = key(node, loops)
            if k in env:
                return copy.deepcopy(env[k])
            if k in assigned or (k[0], ()) in assigned:
                refuse(f"{node.name} read before the algorithm assigns it")
            return ast.ComponentRef(name=node.name, indices=[[ast.Primary(value=i) for i in k[1]]] if k[1] else [[None]])
        if isinstance(node, list):
            return [value(n, env, loops, assigned) for n in node]
        if isinstance(node, ast.Node):
            node = copy.copy(node)
            for name, v in vars(node).items():
                if isinstance(v, (list, ast.Node)):
                    setattr(node, name, value(v, env, loops, assigned))
        return node

    def targets(statements, loops, out):
        """The (name, indices) each statement assigns, loops unrolled."""
        for st in statements:
            if isinstance(st, ast.AssignmentStatement):
                if len(st.left) != 1 or not isinstance(st.left[0], ast.ComponentRef):
                    refuse("an assignment of several outputs")
                out.add(key(st.left[0], loops))
            elif isinstance(st, ast.IfStatement):
                for block in st.blocks:
                    targets(block, loops, out)
            elif isinstance(st, ast.ForStatement):
                for i in loop_values(st, loops):
                    targets(st.statements, {**loops, st.indices[0].name: i}, out)
        return out

    def loop_values(st, loops):
        if len(st.indices) != 1 or not isinstance(st.indices[0].expression, ast.Slice):
            refuse("a for-loop over anything but a range")
        r = st.indices[0].expression
        start, stop = constant(r.start, loops), constant(r.stop, loops)
        step = constant(r.step, loops) if r.step is not None else 1
        return range(int(start), int(stop) + (1 if step > 0 else -1), int(step))

    def run(statements, env, loops, assigned):
        for st in statements:
            if isinstance(st, ast.AssignmentStatement):
                env[key(st.left[0], loops)] = value(st.right, env, loops, assigned)
            elif isinstance(st, ast.IfStatement):
                given = list(st.conditions)
                if len(given) == len(st.blocks) and given and given[-1] is True:
                    given.pop()  # (pymoca gives an else branch the condition True)
                conditions = [value(c, env, loops, assigned) for c in given]
                branches = []
                for block in st.blocks:
                    branch = dict(env)
                    run(block, branch, loops, assigned)
                    branches.append(branch)
                if len(branches) == len(conditions):  # no else: the values from before the if
                    branches.append(dict(env))
                for k in set().union(*branches) - set():
                    if all(k in b for b in branches) and any(b[k] is not env.get(k) for b in branches):
                        env[k] = ast.IfExpression(conditions=conditions, expressions=[b[k] for b in branches])
                    elif not all(k in b for b in branches):
                        refuse(f"{k[0]} assigned in some branches of an if only, and not before it")
            elif isinstance(st, ast.ForStatement):
                for i in loop_values(st, loops):
                    run(st.statements, env, {**loops, st.indices[0].name: i}, assigned)
            else:
                refuse(type(st).__name__.replace("Statement", " statement").lower())

    assigned = targets(flat_class.statements, {}, set())
    env: dict = {}
    run(flat_class.statements, env, {}, assigned)
    for (name, indices), expr in env.items():
        left = ast.ComponentRef(name=name, indices=[[ast.Primary(value=i) for i in indices]] if indices else [[None]])
        flat_class.equations.append(ast.Equation(left=left, right=expr))
    flat_class.statements = []


#: Built-in operators pymoca's CasADi backend translates itself, beyond CasADi's math.
_PYMOCA_BUILTINS = {
    "der", "transpose", "sum", "linspace", "fill", "zeros", "ones", "identity",
    "diagonal", "cat", "delay", "_pymoca_interp1d", "_pymoca_interp2d",
    "min", "max", "abs", "and", "or", "not",
}
_OUR_BUILTINS = {"cross", "skew", "product", "atan2"}
"""Built-ins :func:`_generate` translates itself (pymoca 0.12 has none of them)."""
_EVENT_BUILTINS = {"pre", "edge", "change", "sample", "initial", "noEvent", "smooth", "homotopy"}
"""Event operators, translated by :mod:`cosim.modelica_events`."""


def _unroll_loops_with_relations(flat_class, where: str) -> None:
    """A for-equation whose body has a relation as one equation per index value (pymoca 0.12
    translates the body once, for a symbolic index: its relation would be one event for all
    elements). Loops without relations stay loops."""
    from pymoca import ast

    def has_relation(node):
        if isinstance(node, list):
            return any(has_relation(n) for n in node)
        if not isinstance(node, ast.Node):
            return False
        if isinstance(node, ast.Expression):
            op = node.operator.name if isinstance(node.operator, ast.ComponentRef) else node.operator
            if op in ("noEvent", "smooth"):
                return False
            if op in RELATIONS:
                return True
        return any(has_relation(v) for v in vars(node).values() if isinstance(v, (list, ast.Node)))

    def bound(node):
        if isinstance(node, ast.Primary) and isinstance(node.value, (int, float)):
            return int(node.value)
        symbol = flat_class.symbols.get(getattr(node, "name", None)) if isinstance(node, ast.ComponentRef) else None
        value = getattr(symbol, "value", None)
        if isinstance(value, ast.Primary) and isinstance(value.value, (int, float)):
            return int(value.value)
        raise UnsupportedConstruct(f"{where}: unsupported construct: a relation inside a for-equation "
                                   "whose range is not of literal or Integer-parameter bounds")

    def substituted(node, name, value):
        def index(n):
            plain = isinstance(n, ast.ComponentRef) and n.name == name and not n.child
            return ast.Primary(value=value) if plain else None
        return _replaced(node, index)

    def unrolled(equations):
        out = []
        for eq in equations:
            if not (isinstance(eq, ast.ForEquation) and has_relation(eq.equations)):
                out.append(eq)
                continue
            if len(eq.indices) != 1 or not isinstance(eq.indices[0].expression, ast.Slice):
                raise UnsupportedConstruct(f"{where}: unsupported construct: a relation inside a "
                                           "for-equation over anything but a range")
            r = eq.indices[0].expression
            step = bound(r.step) if r.step is not None else 1
            for i in range(bound(r.start), bound(r.stop) + (1 if step > 0 else -1), step):
                out += unrolled([substituted(copy.deepcopy(e), eq.indices[0].name, i) for e in eq.equations])
        return out

    flat_class.equations = unrolled(flat_class.equations)


def _event_pass(flat_class, files, qualified: str, where: str) -> EventPass:
    """The when-equations taken out of the class (see :mod:`cosim.modelica_events`)."""
    def refuse(what, keyword=r"\bwhen\b"):
        located = _line_of(files, qualified, keyword) or where
        raise UnsupportedConstruct(f"{located}: unsupported construct: {what}")

    events = EventPass(refuse)
    events.extract(flat_class)
    return events


def _check_supported(flat, tree, qualified: str, where: str, files: list[Path] = ()) -> None:
    """Raise a ModelicaError naming the first construct outside the supported subset (and
    the file and line of the class's first use of it, when its keyword can be found)."""
    from pymoca import ast
    from pymoca.tree import TreeListener, TreeWalker

    functions = set(_class_names(tree))
    cls = flat.classes[qualified]

    class Finder(TreeListener):
        def __init__(self):
            super().__init__()
            self.problem: str | None = None

        def _found(self, text: str) -> None:
            self.problem = self.problem or text

        def enterWhenStatement(self, tree):
            self._found("when-statement in an algorithm (write a when-equation)")

        def enterAlgorithmSection(self, tree):
            self._found("algorithm section in a model (write equations instead)")

        def enterConnectClause(self, tree):
            pass  # pymoca expands connect() of plain connectors

        def enterEquation(self, tree):
            for side in (tree.left, tree.right):
                if isinstance(side, ast.Array):
                    self._found(
                        "array or matrix literal in an equation other than against a whole "
                        "variable ({...} or [a, b; c, d]); write the element equations out"
                    )

        def enterExpression(self, tree):
            op = tree.operator
            if isinstance(op, ast.ComponentRef):
                op = op.name
            if not isinstance(op, str) or not op[:1].isalpha():
                return
            if op == "delay":  # (pymoca 0.12 makes the delayed value an input of the model)
                self._found("call of the built-in function delay(), which is not supported yet")
            elif "." in op and op not in functions:
                self._found(f"call of the package-qualified function {op}(), which is not "
                            "declared in the sources given")
            elif op not in _PYMOCA_BUILTINS | _OUR_BUILTINS | _EVENT_BUILTINS and not hasattr(ca.MX, op) and op not in functions:
                self._found(f"call of the built-in function {op}(), which is not supported")

    for name, function in flat.classes.items():
        if function.type == "function" and _has_while(function.statements):
            raise UnsupportedConstruct(f"{_located(files, name, 'while') or where}: unsupported "
                                       f"construct: a while-loop in function {name} (write it "
                                       "with a for-loop of a fixed length)")
    for symbol in _class_of(tree, qualified).symbols.values():  # (as written: flattening drops it)
        values = [getattr(argument.value, "modifications", [None])[0]
                  for argument in getattr(symbol.class_modification, "arguments", [])
                  if getattr(getattr(argument.value, "component", None), "name", None) == "value"]
        value = values[0] if values else None
        if isinstance(value, ast.Expression) and isinstance(value.operator, (str, ast.ComponentRef)):
            op = value.operator.name if isinstance(value.operator, ast.ComponentRef) else value.operator
            if _is_record(tree, op):
                raise UnsupportedConstruct(
                    f"{_located(files, qualified, 'record constructor') or where}: unsupported "
                    f"construct: the record constructor {op}(...) as the binding of {symbol.name}; "
                    "give the record's fields as modifiers instead")
    plain = all(isinstance(eq, ast.Equation) for eq in cls.initial_equations)
    if not plain or getattr(cls, "initial_statements", None):
        finder_problem = ("initial equation other than 'expression = expression' (a for-, if- or "
                          "when-equation, an initial algorithm)")
    elif getattr(cls, "statements", None):
        finder_problem = "algorithm section in a model (write equations instead)"
    else:
        finder = Finder()
        TreeWalker().walk(finder, cls)
        finder_problem = finder.problem
    if finder_problem:
        raise UnsupportedConstruct(f"{_located(files, qualified, finder_problem) or where}: unsupported "
                            f"construct: {finder_problem}")


def _has_while(statements) -> bool:
    from pymoca import ast

    for st in statements:
        if isinstance(st, ast.WhileStatement):
            return True
        blocks = getattr(st, "blocks", None) or [getattr(st, "statements", [])]
        if any(_has_while(block) for block in blocks):
            return True
    return False


def _is_record(tree, name: str) -> bool:
    cls = tree
    for part in name.split("."):
        cls = cls.classes.get(part) if cls is not None else None
    if cls is None:  # by its last name, anywhere
        return any(n.rpartition(".")[2] == name.rpartition(".")[2] and _class_of(tree, n).type == "record"
                   for n in _class_names(tree))
    return cls.type == "record"


def _class_of(tree, qualified: str):
    cls = tree
    for part in qualified.split("."):
        cls = cls.classes[part]
    return cls


_KEYWORD_OF = {"initial equation": r"\binitial\s+equation\b", "algorithm": r"\balgorithm\b",
               "while": r"\bwhile\b", "record constructor": r"=\s*[A-Za-z_][\w.]*\s*\(",
               "when-": r"\bwhen\b", "array or matrix literal": r"=\s*[{\[]"}


def _located(files, qualified: str, problem: str) -> str | None:
    """``file:line`` of the construct ``problem`` names, searched from the class's own
    declaration (``model Name``) on; None if that cannot be found."""
    pattern = next((p for key, p in _KEYWORD_OF.items() if problem.startswith(key)), None)
    call = re.match(r"call of the (?:package-qualified |built-in )?function ([\w.]+)\(", problem)
    if call:
        pattern = re.escape(call.group(1)) + r"\s*\("
    return _line_of(files, qualified, pattern) if pattern else None


def _line_of(files, qualified: str, pattern: str) -> str | None:
    """``file:line`` of the first line matching ``pattern`` from the class's own declaration
    (``model Name``) on; None if that cannot be found."""
    name = qualified.rpartition(".")[2]
    for path in files:
        lines = path.read_text(errors="replace").splitlines()
        start = next((k for k, line in enumerate(lines)
                      if re.search(rf"\b(model|block|class|connector|record|function)\s+{re.escape(name)}\b", line)), None)
        if start is None:
            continue
        for k in range(start, len(lines)):
            if re.search(pattern, lines[k].split("//")[0]):
                return f"{path}:{k + 1}"
    return None


# ------------------------------------------------------------------- pymoca backend


def _generate(flat, qualified: str, where: str, events: EventPass):
    """pymoca's CasADi generator with the gaps our models hit mended."""
    from pymoca import ast
    from pymoca.backends.casadi import generator
    from pymoca.backends.casadi._options import _merge_default_options

    class Generator(generator.Generator):
        def exitArray(self, tree):
            # pymoca 0.12 fails on array constructors that reference parameters ({0, 0, g}).
            self.src[tree] = [
                self.get_mx(e) if isinstance(e, (ast.ComponentRef, ast.Symbol)) else self.src[e]
                for e in tree.values
            ]

        def get_derivative(self, s):
            # pymoca 0.12 makes der(p) of a parameter or constant a new unknown (der(L*i)
            # compiled as L*der(i) + L*i) and der(time) one too: they are 0 and 1.
            s = ca.MX(s)
            base = s.dep() if s.is_op(ca.OP_GETNONZEROS) and s.dep().is_symbolic() else s
            if base.is_symbolic():
                if base.name() == "time":
                    return ca.MX.ones(s.size())
                symbol = self.current_class.symbols.get(base.name())
                if symbol is not None and {"parameter", "constant"} & set(symbol.prefixes):
                    return ca.MX.zeros(s.size())
            return super().get_derivative(s)

        def exitExpression(self, tree):
            # pymoca 0.12 maps "/" to MX.__div__, which CasADi >= 3.7 no longer has.
            op = tree.operator.name if isinstance(tree.operator, ast.ComponentRef) else tree.operator
            if isinstance(op, str) and (op in _EVENT_BUILTINS or op in RELATIONS):
                mx = events.translate(self, tree, op, [self.get_mx(o) for o in tree.operands])
                if mx is not None:
                    self.src[tree] = mx
                    return
            if op == "/" and len(tree.operands) == 2:
                lhs, rhs = (ca.MX(self.get_mx(o)) for o in tree.operands)
                self.src[tree] = lhs / rhs
            elif op == "size" and len(tree.operands) == 2:  # size(A, k): A's k-th dimension
                shape = ca.MX(self.get_mx(tree.operands[0])).shape
                k = int(self.get_mx(tree.operands[1]))
                if not 1 <= k <= 2:
                    raise ModelicaError(f"{where}: size(..., {k}) of an array of at most 2 dimensions")
                self.src[tree] = ca.MX(shape[k - 1])
            elif op in ("min", "max") and len(tree.operands) == 1:  # of an array's elements
                array = ca.MX(self.get_mx(tree.operands[0]))
                self.src[tree] = ca.mmax(array) if op == "max" else ca.mmin(array)
            elif op in _OUR_BUILTINS:
                self.src[tree] = _builtin(op, [ca.MX(self.get_mx(o)) for o in tree.operands], where)
            else:
                super().exitExpression(tree)

    try:
        gen = Generator(flat, qualified, _merge_default_options({"check_balanced": False}))
        generator.GeneratorWalker().walk(gen, flat)
        events.translate_probes(gen, flat.classes[qualified])
    except UnsupportedConstruct:
        raise
    except KeyError as exc:
        raise ModelicaError(f"{where}: undeclared name {exc.args[0]!r} in an equation") from None
    except Exception as exc:
        raise ModelicaError(f"{where}: pymoca cannot translate the class: "
                            f"{type(exc).__name__}: {str(exc).strip().splitlines()[0]}") from None
    return gen.model


def _builtin(name: str, args: list, where: str):
    """cross(a, b) and skew(a) of 3-vectors, product(a) of an array's elements, atan2(y, x)."""
    if name in ("cross", "skew") and not all(a.numel() == 3 for a in args):
        raise ModelicaError(f"{where}: {name}() takes 3-vectors")
    if name == "cross" and len(args) == 2:
        return ca.cross(ca.vec(args[0]), ca.vec(args[1]))
    if name == "skew" and len(args) == 1:
        return ca.skew(ca.vec(args[0]))
    if name == "atan2" and len(args) == 2:
        return ca.atan2(args[0], args[1])
    if name == "product" and len(args) == 1:
        result = ca.MX(1)
        for element in ca.vertsplit(ca.vec(args[0])):
            result = result * element
        return result
    raise ModelicaError(f"{where}: {name}() with {len(args)} argument(s)")


# --------------------------------------------------------------- MX model → scalar DAE


def _element_names(name: str, shape: tuple[int, int], declared_dims: int) -> list[str]:
    """Scalar Modelica names of a variable, in CasADi's column-major element order."""
    rows, cols = shape
    if declared_dims == 0:
        return [name]
    if declared_dims == 1:
        return [f"{name}[{i + 1}]" for i in range(rows * cols)]
    return [f"{name}[{i + 1},{j + 1}]" for j in range(cols) for i in range(rows)]


def _declared_dims(symbol) -> int:
    """Number of array dimensions a flattened pymoca symbol was declared with."""
    from pymoca import ast

    # Flattening prepends one entry per enclosing component; scalar entries are Primary(None).
    return sum(1 for d in itertools.chain(*symbol.dimensions)
               if not (isinstance(d, ast.Primary) and d.value is None))


def _attr(symbol, name: str) -> str:
    value = getattr(getattr(symbol, name, None), "value", None)
    return "" if value is None else str(value)


def _as_mx(value, shape: tuple[int, int]) -> ca.MX:
    """A pymoca attribute value (number, nested list, MX) as an MX of ``shape``."""
    if isinstance(value, (list, tuple)):
        rows = [ca.horzcat(*[ca.MX(v) for v in row]) if isinstance(row, (list, tuple))
                else ca.MX(row) for row in value]
        mx = ca.vertcat(*rows)
    else:
        mx = ca.MX(value)
    if mx.numel() == 1 and shape[0] * shape[1] > 1:
        mx = ca.repmat(mx, *shape)
    return ca.reshape(mx, *shape)


class _Symbols:
    """Scalar SX symbols standing in for pymoca's MX variables."""

    def __init__(self, flat_class):
        self.flat_class = flat_class
        self.mx: list[ca.MX] = []
        self.sx: list[ca.SX] = []

    def add(self, mx: ca.MX, derivative_of: str | None = None) -> list[Variable]:
        """Scalar variables for ``mx``; ``derivative_of`` names the state ``mx`` is der() of."""
        name = derivative_of or mx.name()
        ast_symbol = self.flat_class.symbols.get(name)
        dims = _declared_dims(ast_symbol) if ast_symbol is not None else 0
        names = _element_names(name, mx.shape, dims)
        if derivative_of:
            names = [f"der({n})" for n in names]
        if len(names) != mx.numel():
            raise ModelicaError(f"{self.flat_class.name}: cannot name the {mx.numel()} "
                                f"elements of {name} ({len(names)} names)")
        sx = ca.SX(mx.shape[0], mx.shape[1])
        for k, n in enumerate(names):
            sx[k] = ca.SX.sym(n)
        self.mx.append(mx)
        self.sx.append(sx)
        unit = _attr(ast_symbol, "unit") if ast_symbol is not None else ""
        comment = getattr(ast_symbol, "comment", "") or ""
        return [Variable(n, sx[k], unit, comment) for k, n in enumerate(names)]

    def to_sx(self, exprs: list[ca.MX]) -> list[ca.SX]:
        exprs = [ca.MX(e) for e in exprs]
        f = ca.Function("to_sx", self.mx, exprs, {"allow_free": True})
        return [ca.SX(r) for r in f.call(self.sx)]


def _to_dae(model, flat_class, qualified: str, source: Path, where: str, events: EventPass) -> DAE:
    syms = _Symbols(flat_class)
    time = syms.add(model.time)[0].symbol

    order = {name: k for k, name in enumerate(flat_class.symbols)}
    params_mx = sorted([*model.parameters, *model.constants],
                       key=lambda p: order.get(p.symbol.name(), len(order)))
    discrete_mx = [p for p in params_mx if p.symbol.name() in events.discrete]
    params_mx = [p for p in params_mx if p.symbol.name() not in events.discrete]
    discrete = [v for d in discrete_mx for v in syms.add(d.symbol)]
    introduced = {id(mx): syms.add(mx)[0].symbol for mx in events.symbols()}
    structural = {p.symbol.name(): int(p.value) for p in params_mx if p.python_type is int}
    param_vars = {id(p): syms.add(p.symbol) for p in params_mx}
    states = [v for s in model.states for v in syms.add(s.symbol)]
    derivatives = [v.symbol for d, s in zip(model.der_states, model.states)
                   for v in syms.add(d.symbol, derivative_of=s.symbol.name())]
    algebraics = [v for a in model.alg_states for v in syms.add(a.symbol)]
    inputs = [v for i in model.inputs for v in syms.add(i.symbol)]

    def sx_of(values_and_shapes):
        mx = [_as_mx(value, shape) for value, shape in values_and_shapes]
        return [ca.vec(e) for e in syms.to_sx(mx)]

    # Parameter values and state start values, still in terms of all parameters.
    for p in params_mx:
        if isinstance(p.value, float) and np.isnan(p.value):
            raise ModelicaError(f"{where}: parameter {p.symbol.name()} has no value")
    p_values = sx_of([(p.value, p.symbol.shape) for p in params_mx])
    s_values = sx_of([(s.start, s.symbol.shape) for s in model.states])
    a_values = sx_of([(a.start, a.symbol.shape) for a in model.alg_states])
    d_values = sx_of([(_start_or_zero(d.value), d.symbol.shape) for d in discrete_mx])
    residual = ca.vertcat(*[ca.vec(e) for e in syms.to_sx(model.equations)])
    initial = ca.vertcat(*[ca.vec(e) for e in syms.to_sx(model.initial_equations)]) \
        if model.initial_equations else ca.SX(0, 1)
    if events.pres:  # between events, pre(v) is v
        residual = ca.substitute(residual, ca.vertcat(*[introduced[id(p)] for p, _ in events.pres]),
                                 ca.vertcat(*syms.to_sx([o for _, o in events.pres])))

    free, calculated = _split_parameters(params_mx, param_vars, p_values, where)
    bound = calculated + [p for p in free if p.name in structural]
    free = [p for p in free if p.name not in structural]
    fixed_syms = [p.symbol for p in bound]
    fixed_vals = [p.expression if p.expression is not None else ca.SX(p.value) for p in bound]

    def eliminate(expr: ca.SX) -> ca.SX:
        return ca.substitute(expr, ca.vertcat(*fixed_syms), ca.vertcat(*fixed_vals)) if bound else expr

    residual, initial = eliminate(residual), eliminate(initial)

    def with_starts(variables, values):
        starts = ca.vertsplit(eliminate(ca.vertcat(*values))) if values else []
        return [Variable(v.name, v.symbol, v.unit, v.description, s)
                for v, s in zip(variables, starts)]

    states = with_starts(states, s_values)
    algebraics = with_starts(algebraics, a_values)
    discrete = with_starts(discrete, d_values)
    event_sx = None
    if events.hybrid:
        event_sx, flags = events.to_sx(lambda mx: [eliminate(e) for e in syms.to_sx(mx)],
                                       lambda mx: introduced[id(mx)], discrete, states)
        discrete += [Variable(sx.name(), sx, "", text, ca.SX(0)) for sx, text in flags]

    top_outputs = [n for n in model.outputs if "." not in n]
    top_outputs += [n for n in events.discrete if "." not in n and "output" in flat_class.symbols[n].prefixes]
    output_names = [v.name for v in itertools.chain(states, algebraics, inputs, discrete)
                    if v.name.split("[")[0] in top_outputs]
    assertions = [(eliminate(c), m) for c, m in events.assertions_sx(syms.to_sx)]
    dae = DAE(qualified, source, time, states, derivatives, algebraics, inputs, output_names,
              free, calculated, structural, residual, flat_class.comment or "", discrete, event_sx,
              initial, _fixed_states(flat_class, states), assertions)
    _check_residual(dae, where)
    return dae


def _fixed_states(flat_class, states: list[Variable]) -> list[bool]:
    """Per state: whether ``fixed = true`` was given (its start is its initial value)."""
    def fixed(name):
        symbol = flat_class.symbols.get(name.split("[")[0])
        return getattr(getattr(symbol, "fixed", None), "value", None) is True

    return [fixed(v.name) for v in states]


def _start_or_zero(value):
    """A discrete variable's start value; 0 where none is given (pymoca gives NaN)."""
    return 0.0 if value is None or (isinstance(value, float) and np.isnan(value)) else value


def _split_parameters(params_mx, param_vars, p_values, where):
    """Free parameters (numeric values) and calculated ones (expressions of free ones)."""
    # An array bound to an expression of other parameters is calculated as a whole,
    # constant elements included (Modelica binds the array, not its elements).
    free: list[Parameter] = []
    pending: dict[str, tuple[Variable, ca.SX]] = {}
    for p, values in zip(params_mx, p_values):
        elements = list(zip(param_vars[id(p)], ca.vertsplit(values)))
        if all(e.is_constant() for _, e in elements):
            free += [Parameter(v.name, v.symbol, float(ca.evalf(e)), v.unit, v.description)
                     for v, e in elements]
        else:
            pending.update({v.name: (v, e) for v, e in elements})
    free_syms = ca.vertcat(*[p.symbol for p in free]) if free else ca.SX(0, 1)
    # Calculated parameters may depend on each other: substitute until only free ones remain.
    dep_syms = ca.vertcat(*[v.symbol for v, _ in pending.values()]) if pending else ca.SX(0, 1)
    exprs = ca.vertcat(*[e for _, e in pending.values()]) if pending else ca.SX(0, 1)
    for _ in range(len(pending) + 1):
        if not pending or not ca.depends_on(exprs, dep_syms):
            break
        exprs = ca.substitute(exprs, dep_syms, exprs)
    else:
        raise ModelicaError(f"{where}: parameter bindings are circular: {', '.join(pending)}")
    evaluate = ca.Function("p", [free_syms], [exprs])
    defaults = np.array(evaluate(np.array([p.value for p in free]))).ravel() if pending else []
    calculated = [Parameter(v.name, v.symbol, float(val), v.unit, v.description, e)
                  for (v, _), e, val in zip(pending.values(), ca.vertsplit(exprs), defaults)]
    for p in calculated:
        extra = [s for s in ca.symvar(p.expression) if not ca.depends_on(free_syms, s)]
        if extra:
            raise ModelicaError(f"{where}: parameter {p.name} depends on non-parameter "
                                f"{extra[0].name()}")
    return free, calculated


MAX_SCALARS = 100_000
"""Largest model (scalar variables and parameters) the front end accepts."""


def _check_size(model, where: str) -> None:
    groups = {"states": model.states, "algebraic variables": model.alg_states,
              "inputs": model.inputs, "parameters": [*model.parameters, *model.constants]}
    sizes = {name: sum(v.symbol.numel() for v in group) for name, group in groups.items()}
    if sum(sizes.values()) > MAX_SCALARS:
        biggest = max(sizes, key=sizes.get)
        raise ModelicaError(f"{where}: {sum(sizes.values())} scalar variables ({sizes[biggest]} "
                            f"{biggest}), more than the front end's limit of {MAX_SCALARS}")


def _check_residual(dae: DAE, where: str) -> None:
    n_eq = dae.residual.numel()
    n_unknown = len(dae.states) + len(dae.algebraics)
    if n_eq == n_unknown == 0:
        raise ModelicaError(f"{where}: the model has no variables and no equations: nothing to "
                            "simulate")
    if n_eq != n_unknown:
        raise ModelicaError(
            f"{where}: the model is not balanced: {n_eq} scalar equations for {n_unknown} "
            f"unknowns ({len(dae.states)} states, {len(dae.algebraics)} algebraic variables)")
    known = ca.vertcat(dae.time, *[v.symbol for v in dae.all_variables()],
                       *dae.derivatives, dae.parameter_vector(), *[v.symbol for v in dae.discrete])
    known_nodes = {s.element_hash() for s in ca.symvar(known)}  # a set: linear in the model size
    stray = [s.name() for s in ca.symvar(dae.residual) if s.element_hash() not in known_nodes]
    if stray:
        raise ModelicaError(f"{where}: equations use undeclared symbols: {', '.join(stray)}")
