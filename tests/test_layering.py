"""The layers: cosim (the toolchain) imports neither studies nor controllers; controllers do
not import studies; no module imports itself back through others; studies reach the CLI only
as plug-ins (cosim.study) and every registered one loads."""

import ast
from pathlib import Path

from cosim.study import Command, registered

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("cosim", "controllers", "studies")


def imports(path: Path) -> set[str]:
    """The project modules ``path`` imports (absolute names), anywhere in the file."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}
    modules = {".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
               for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    return {name for name in found if name in modules}


def module_graph() -> dict[str, set[str]]:
    graph = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            graph[name] = imports(path)
    return graph


def test_the_toolchain_does_not_import_what_is_built_on_it():
    graph = module_graph()
    for module, deps in graph.items():
        top = module.split(".")[0]
        allowed = {"cosim": {"cosim"}, "controllers": {"cosim", "controllers"},
                   "studies": {"cosim", "controllers", "studies"}}[top]
        bad = sorted(d for d in deps if d.split(".")[0] not in allowed)
        assert not bad, f"{module} imports {bad}"


def test_no_import_circle():
    graph = module_graph()

    def reaches(start, target, seen):
        for nxt in graph.get(start, ()):
            if nxt == target:
                return True
            if nxt not in seen:
                seen.add(nxt)
                if reaches(nxt, target, seen):
                    return True
        return False

    circles = [m for m in graph if reaches(m, m, set())]
    assert not circles, f"modules in an import circle: {circles}"


def test_the_block_name_means_one_thing():
    defining = [str(p.relative_to(ROOT)) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")
                if any(isinstance(n, ast.ClassDef) and n.name == "Block"
                       for n in ast.walk(ast.parse(p.read_text())))]
    assert defining == ["cosim/blocks.py"], defining


def test_every_registered_study_command_loads():
    studies = {c.name for c in registered("study")}
    commands = {c.name for c in registered("command")}
    assert {"exo-nilc", "wam-section", "wam-programme"} <= studies
    assert {"check-gains", "report", "calibrate"} <= commands
    assert all(isinstance(c, Command) for c in registered("study") + registered("command"))
