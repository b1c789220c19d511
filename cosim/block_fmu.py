"""A Python controller block as an FMI 2.0 Co-Simulation FMU, and back.

:func:`export_block` builds the FMU with pythonfmu: its resources hold the slave
(``cosim/fmi_python/rehab_block.py``), ``block.json`` (ports, sample time, what the code
imports) and ``block.pkl`` — the block with its current state (an ILC block carries the
feed-forward it has learnt so far), pickled by cloudpickle *by value* for the block's own
package and rehab-cosim's (``cosim``, ``controllers``, ``studies``), so the FMU runs under any
FMI 2.0 master without rehab-cosim installed; numpy, pythonfmu's runtime and cloudpickle are
all it needs besides what the block's code imports from other installed packages. Each
port becomes scalar variables ``port[1]``, ``port[2]``, ... (``in.port[1]`` and ``out.port[1]``
for a port name used both ways, :func:`variable_names`); the stepping semantics are those
of ``Master(algorithm="jacobi")`` (the slave's docstring).

:func:`restore_block` gives the block back from such an FMU (``cosim.ssp.load`` uses it, so a
saved system runs in rehab-cosim exactly as before it was saved): from a second pickle,
``block_ref.pkl``, that refers to the classes by name, so that they are rehab-cosim's (and
the user's) own classes where it is loaded, not copies.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import json
import pickle
import shutil
import sys
import tempfile
import zipfile
from importlib import import_module, resources
from pathlib import Path
from xml.etree import ElementTree

import cloudpickle

from .blocks import Block
from .port_types import canonical_type, kind_of

__all__ = ["BlockExportError", "export_block", "restore_block", "is_block_fmu", "variable_names"]

MARKER = "rehab-cosim block"
OWN_PACKAGES = ("cosim", "controllers", "studies")
_KINDS = ("float", "int", "bool", "string")


class BlockExportError(ValueError):
    """A block cannot be exported as an FMU: names the block and the reason."""


def export_block(block: Block, name: str, path: str | Path, by_value: tuple[str, ...] = ()) -> Path:
    """Write ``block`` as the FMU ``path``; ``name`` is its component name (in messages and the
    model identifier). ``by_value``: more top-level packages whose code the FMU carries."""
    if not isinstance(block, Block):
        raise BlockExportError(f"{name!r} is a {type(block).__name__}, not a Block")
    spec = {"marker": MARKER, "model_identifier": _identifier(name),
            "description": f"rehab-cosim block {name!r} ({type(block).__module__}."
                           f"{type(block).__qualname__})",
            "class": f"{type(block).__module__}.{type(block).__qualname__}",
            "sample_time": block.sample_time, "feedthrough": bool(block.feedthrough),
            "inputs": _ports(block, name, "input"), "outputs": _ports(block, name, "output")}
    packages = {*OWN_PACKAGES, type(block).__module__.partition(".")[0], *by_value}
    data = _pickled(block, name, packages)
    spec["requires"] = _requirements(data, name, packages)
    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="rehab-block-") as tmp, _installed_pythonfmu() as FmuBuilder:
        tmp = Path(tmp)
        script = tmp / "rehab_block.py"
        script.write_bytes(resources.files("cosim").joinpath("fmi_python", "rehab_block.py").read_bytes())
        (tmp / "block.json").write_text(json.dumps(spec, indent=1))
        (tmp / "block.pkl").write_bytes(data)
        (tmp / "block_ref.pkl").write_bytes(cloudpickle.dumps(block, protocol=pickle.DEFAULT_PROTOCOL))
        carried = _installed("cloudpickle")  # (not a copy a block FMU run here brought along)
        try:
            built = FmuBuilder.build_FMU(script, dest=tmp / "out", project_files=[
                tmp / "block.json", tmp / "block.pkl", tmp / "block_ref.pkl", carried])
        finally:
            if str(tmp) in sys.path:  # the builder imported the slave from here
                sys.path.remove(str(tmp))
        _list_initial_unknowns(built)
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(built), path)
    return path


def _list_initial_unknowns(fmu: Path) -> None:
    """Add the ``ModelStructure/InitialUnknowns`` that pythonfmu leaves out: FMI 2.0 requires
    every output (all ours are ``initial="calculated"``) to be listed there, and
    ``fmpy.validate_fmu`` rejects the FMU without it. A block's initial outputs depend on no
    input (``dependencies=""``)."""
    with zipfile.ZipFile(fmu) as z:
        entries = [(info, z.read(info)) for info in z.infolist()]
    for i, (info, data) in enumerate(entries):
        if info.filename == "modelDescription.xml":
            root = ElementTree.fromstring(data)
            structure = root.find("ModelStructure")
            outputs = structure.find("Outputs")
            initial = ElementTree.Element("InitialUnknowns")
            for unknown in ([] if outputs is None else outputs):
                ElementTree.SubElement(initial, "Unknown", index=unknown.get("index"), dependencies="")
            if len(initial):
                structure.append(initial)  # (after Outputs and Derivatives, as the schema orders them)
            entries[i] = (info, ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True))
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in entries:
            z.writestr(info, data)


def _installed(package: str) -> Path:
    """The folder of ``package`` as its installed distribution has it."""
    return Path(importlib.metadata.distribution(package).locate_file(package))


@contextlib.contextmanager
def _installed_pythonfmu():
    """pythonfmu's builder from the installed distribution. Once a pythonfmu FMU has run in
    this process, ``import pythonfmu`` can give the copy inside that FMU (its resources
    folder is on sys.path), which has no binaries to build with: the modules such an FMU
    loaded are set aside while building, and put back after (its instances still use them)."""
    root = _installed("pythonfmu")
    ours = ("pythonfmu", "rehab_block")  # the slave module of a block FMU run here, too

    def modules():
        return {n: m for n, m in sys.modules.items() if n.partition(".")[0] in ours}

    loaded = modules()
    foreign = "pythonfmu" in loaded and Path(loaded["pythonfmu"].__file__).parent != root
    for name in loaded:
        del sys.modules[name]
    if foreign:
        sys.path.insert(0, str(root.parent))
    try:
        yield import_module("pythonfmu.builder").FmuBuilder
    finally:
        if foreign:
            sys.path.remove(str(root.parent))
        for name in modules():
            del sys.modules[name]
        sys.modules.update(loaded)


def is_block_fmu(path: str | Path) -> bool:
    """True if ``path`` is an FMU written by :func:`export_block`."""
    try:
        with zipfile.ZipFile(path) as z:
            return json.loads(z.read("resources/block.json")).get("marker") == MARKER
    except (KeyError, OSError, ValueError, zipfile.BadZipFile):
        return False


def restore_block(path: str | Path) -> Block:
    """The block an FMU written by :func:`export_block` carries, with its saved state."""
    with zipfile.ZipFile(path) as z:
        spec = json.loads(z.read("resources/block.json"))
        try:
            block = pickle.loads(z.read("resources/block_ref.pkl"))
        except (ImportError, AttributeError) as exc:
            raise BlockExportError(f"{path}: the block's class {spec['class']} cannot be imported "
                                   f"here ({exc}); install the package it comes from") from None
    if not isinstance(block, Block):
        raise BlockExportError(f"{path}: block_ref.pkl holds a {type(block).__name__}, not a Block")
    return block


def _identifier(name: str) -> str:
    return "".join(c if c.isalnum() or c == "_" else "_" for c in f"block_{name}")


def variable_names(block: Block, direction: str) -> dict[str, list[str]]:
    """The FMU variables of each ``direction`` ("inputs" or "outputs") port of ``block``."""
    both = set(block.inputs) & set(block.outputs)
    prefix = "in." if direction == "inputs" else "out."
    return {port: [f"{prefix if port in both else ''}{port}[{i + 1}]" for i in range(size)]
            for port, size in getattr(block, direction).items()}


def _ports(block: Block, name: str, direction: str) -> dict[str, dict]:
    types = getattr(block, f"{direction}_types")
    out = {}
    for port, names in variable_names(block, f"{direction}s").items():
        kind = kind_of(canonical_type(types[port]))
        if kind not in _KINDS:
            raise BlockExportError(f"block {name!r}: {direction} port {port!r} carries {kind} "
                                   "values, which FMI 2.0 has no type for")
        out[port] = {"kind": kind, "names": names}
    return out


def _pickled(block: Block, name: str, packages: set[str]) -> bytes:
    registered = []
    for package in sorted(packages):
        module = sys.modules.get(package)  # not imported: the block's code does not use it
        if module is not None and package != "__main__" \
                and not cloudpickle.cloudpickle._is_registered_pickle_by_value(module):
            cloudpickle.register_pickle_by_value(module)
            registered.append(module)
    try:
        return cloudpickle.dumps(block, protocol=pickle.DEFAULT_PROTOCOL)
    except Exception as exc:
        raise BlockExportError(f"block {name!r} ({type(block).__name__}) cannot be exported: its "
                               f"state does not pickle: {type(exc).__name__}: {exc}") from None
    finally:
        for module in registered:
            cloudpickle.unregister_pickle_by_value(module)


class _ModuleRecorder(pickle.Unpickler):
    """Loads a pickle and notes every module it imports a name from."""

    def __init__(self, data: bytes):
        super().__init__(io.BytesIO(data))
        self.modules: set[str] = set()

    def find_class(self, module, name):
        self.modules.add(module)
        return super().find_class(module, name)


def _requirements(data: bytes, name: str, carried: set[str]) -> dict[str, str]:
    """Installed distributions (with versions) whose modules the pickle imports by name; a
    module that is neither standard nor from an installed distribution is an error."""
    recorder = _ModuleRecorder(data)
    recorder.load()
    distributions = importlib.metadata.packages_distributions()
    required = {}
    for top in sorted({m.partition(".")[0] for m in recorder.modules} - carried - {"cloudpickle"}):
        if top in sys.stdlib_module_names or top.startswith("_"):
            continue
        if top not in distributions:
            raise BlockExportError(f"block {name!r} needs the module {top!r}, which is neither a "
                                   "standard module nor part of an installed distribution: "
                                   f"export it with the block (by_value=({top!r},))")
        dist = distributions[top][0]
        required[dist] = importlib.metadata.version(dist)
    return required
