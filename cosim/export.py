"""Explicit ODE → FMI 2.0 / 3.0 FMU, Co-Simulation and Model Exchange.

The model-specific C code is generated (CasADi code generation of f, g, the locals, the
start values, the calculated parameters and forward directional derivatives (CasADi's AD,
behind ``fmi*GetDirectionalDerivative``), plus ``model.c`` with the variable table and
``model_config.h`` with the sizes); the FMI functions, the instance core and the integrators
are hand-written and generic (``cosim/fmi_c``), like the Modelica Association's
Reference-FMUs separate ``model.c`` from ``fmi2Functions.c``. gcc compiles the lot into the
FMU's shared library; the C sources travel inside the archive so the FMU can be rebuilt on
another platform. One binary serves both interfaces; ``interfaces`` decides which the
model description declares (and which the instantiate functions accept). In Co-Simulation
the embedded integrator steps; in Model Exchange the importer integrates the derivatives.

Example
-------
>>> from cosim.export import build
>>> result = build("Exoskeleton5DOF", fmi_version=3, out_dir="fmus")   # doctest: +SKIP
>>> result.path                                                        # doctest: +SKIP
PosixPath('fmus/fmi3/Exoskeleton5DOF.fmu')
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import platform
import shutil
import subprocess
import tempfile
import time
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from .atomic import write_atomic
from .causalize import LOOP_TOLERANCE, ExplicitODE, causalize
from .model_description import FmuInterface, fmu_interface, model_description_xml
from .modelica import load
from .paths import c_sources_path, cache_dir, library_path

__all__ = ["ExportError", "BuildResult", "DEFAULT_MODELS", "build", "export_fmu",
           "default_port_map"]

DEFAULT_MODELS = ("Exoskeleton5DOF", "PatientLimb5", "ExoPatient", "WAM4DOF", "VirtualPatient")
C_DIR = c_sources_path()
GENERIC_SOURCES = ("fmu_core.c", "fmu_core.h", "integrators.c")
FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
INTERFACES = ("cs", "me")
"""Co-Simulation, Model Exchange: what ``build(interfaces=)`` takes (default both)."""
#: Python modules whose change changes the FMU (part of the content hash).
EXPORTER_MODULES = ("modelica.py", "causalize.py", "export.py", "model_description.py", "units.py")


class ExportError(RuntimeError):
    """The FMU could not be built (no C compiler, the generated code did not compile, or a
    name or text of the model cannot be carried into C, XML and TOML)."""


_CLASS_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
# XML 1.0 cannot carry these at all; names (which become C strings, TOML keys and CSV
# headers) must not contain any control character.
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
_CONTROL = re.compile("[\x00-\x1f\x7f]")


def check_representable(ode: ExplicitODE) -> None:
    """Refuse, naming it, a class name, variable name or text the FMU cannot represent.

    Class names must be plain (unquoted) dotted identifiers: they are written into C
    comments and file names. Variable names may be quoted Modelica identifiers but without
    control characters; descriptions and units must be valid XML text."""
    if not _CLASS_NAME.fullmatch(ode.name):
        raise ExportError(f"cannot export class {ode.name!r}: FMUs are built only from classes "
                          "named by plain identifiers (letters, digits, _ and dots)")
    dae = ode.dae
    for v in (*dae.all_variables(), *dae.parameters, *dae.calculated):
        if _CONTROL.search(v.name):
            raise ExportError(f"{ode.name}: variable name {v.name!r} contains a control character")
        for what in ("description", "unit"):
            text = getattr(v, what, "") or ""
            if _NOT_XML.search(text):
                raise ExportError(f"{ode.name}: the {what} of {v.name!r} contains a character "
                                  f"XML cannot carry: {text!r}")
    if _NOT_XML.search(dae.description or ""):
        raise ExportError(f"{ode.name}: the class description contains a character XML cannot carry")


@dataclass(frozen=True)
class BuildResult:
    model: str
    fmi_version: int
    path: Path
    rebuilt: bool
    seconds: float


def build(model: str, fmi_version: int = 2, out_dir: str | Path | None = None,
          source: str | Path | None = None, force: bool = False,
          interfaces: tuple[str, ...] = INTERFACES) -> BuildResult:
    """Build ``out_dir/fmi<version>/<model>.fmu`` unless an up-to-date one is there.

    Up to date means: built from the same Modelica sources, the same exporter code and
    the same CasADi, pymoca and gcc versions (a content hash, stored beside the FMU).
    Without ``out_dir`` the FMU goes to the per-user cache, in a folder named by that
    hash (:func:`default_fmu_dir`), so installs of different versions never share one.
    """
    start = time.perf_counter()
    source = Path(source) if source else library_path()
    identifier = model.split(".")[-1]
    interfaces = _check_interfaces(interfaces)
    digest = _content_hash(model, fmi_version, source, interfaces)
    out_dir = Path(out_dir) if out_dir is not None else default_fmu_dir(digest)
    path = out_dir / f"fmi{fmi_version}" / f"{identifier}.fmu"
    stamp = path.with_name(path.name + ".hash")
    fresh = path.exists() and path.with_suffix(".toml").exists() and stamp.exists()
    if not force and fresh and stamp.read_text().strip() == digest:
        return BuildResult(model, fmi_version, path, False, time.perf_counter() - start)
    ode = causalize(load(source, model))
    token = "{" + str(uuid.UUID(digest[:32])) + "}"
    export_fmu(ode, path, fmi_version, identifier, token, interfaces)
    write_atomic(path.with_suffix(".toml"), default_port_map(ode))
    write_atomic(stamp, digest + "\n")
    return BuildResult(model, fmi_version, path, True, time.perf_counter() - start)


def default_fmu_dir(digest: str) -> Path:
    """Where :func:`build` puts an FMU of this content hash when no ``out_dir`` is given."""
    return cache_dir() / "fmu" / digest[:16]


def _check_interfaces(interfaces) -> tuple[str, ...]:
    chosen = tuple(i for i in INTERFACES if i in interfaces)
    if not chosen or set(interfaces) - set(INTERFACES):
        raise ValueError(f"interfaces must be some of {INTERFACES}, not {tuple(interfaces)}")
    return chosen


def export_fmu(ode: ExplicitODE, path: str | Path, fmi_version: int = 2,
               identifier: str | None = None, token: str | None = None,
               interfaces: tuple[str, ...] = INTERFACES) -> Path:
    """Write ``ode`` as an FMU with the given ``interfaces`` ("cs", "me") to ``path``
    (atomically) and return the path."""
    if fmi_version not in (2, 3):
        raise ValueError(f"FMI version must be 2 or 3, not {fmi_version}")
    interfaces = _check_interfaces(interfaces)
    path = Path(path)
    identifier = identifier or ode.name.split(".")[-1]
    if not identifier.isidentifier():
        raise ValueError(f"model identifier {identifier!r} is not a valid C identifier")
    token = token or "{" + str(uuid.uuid4()) + "}"
    check_representable(ode)
    interface = fmu_interface(ode)
    with tempfile.TemporaryDirectory(prefix="rehab-cosim-fmu-") as tmp:
        sources = Path(tmp) / "sources"
        sources.mkdir()
        _write_sources(ode, interface, sources, fmi_version, identifier, token, interfaces)
        binary = Path(tmp) / "binaries" / _platform_dir(fmi_version) / f"{identifier}.so"
        binary.parent.mkdir(parents=True)
        _compile(sources, binary, fmi_version)
        names = sorted(p.name for p in sources.iterdir())
        xml = model_description_xml(ode, interface, fmi_version, identifier, token, names,
                                    interfaces)
        (Path(tmp) / "modelDescription.xml").write_bytes(xml)
        if fmi_version == 3:
            (sources / "buildDescription.xml").write_bytes(_build_description(identifier, names))
        archive = Path(tmp) / "model.fmu"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
            for file in sorted(Path(tmp).rglob("*")):
                if file.is_file() and file != archive:
                    zf.write(file, file.relative_to(tmp).as_posix())
        write_atomic(path, archive.read_bytes())
    return path


def default_port_map(ode: ExplicitODE) -> str:
    """A port map (TOML) with one port per top-level input and output array of the model."""
    def ports(names):
        groups: dict[str, list[str]] = {}
        for n in names:
            groups.setdefault(n.split("[")[0], []).append(n)
        lines = []
        for base, members in groups.items():
            expected = [f"{base}[{i + 1}]" for i in range(len(members))]
            value = _toml_string(f"{base}[1:{len(members)}]") if members == expected else \
                "[" + ", ".join(_toml_string(m) for m in members) + "]"
            key = base if re.fullmatch(r"[A-Za-z0-9_-]+", base) else _toml_string(base)
            lines.append(f"{key} = {value}")
        return "\n".join(lines)

    return (f"# Port map of {ode.name} (written by rehab-cosim build)\n"
            f"[inputs]\n{ports(ode.input_names)}\n\n[outputs]\n{ports(ode.output_names)}\n")


def _toml_string(text: str) -> str:
    """A TOML basic string (its escapes are JSON's)."""
    return json.dumps(text, ensure_ascii=False)


# --------------------------------------------------------------------------- generated C


def _casadi_functions(ode: ExplicitODE, interface: FmuInterface) -> list[ca.Function]:
    """The model's functions, named as model.c calls them; every one over the discrete
    variables ``d`` too (none for a continuous model). f, y and z also give the largest
    relative residual of a nonlinear loop's Newton solution."""
    gen = ode.generated
    # MX where Newton's method is in the graph (one solve shared by every output), else SX.
    sym = ca.MX if gen.f.is_a("MXFunction") else ca.SX
    t, x, u, p = (sym.sym(n, ode.f.size1_in(k)) for k, n in enumerate(("t", "x", "u", "p")))
    d = sym.sym("d", gen.n_discrete)
    args = [t, x, u, p, d]
    (xdot, f_error), (y, y_error), (z, z_error) = gen.f(*args), gen.g(*args), gen.algebraics(*args)
    calculated = ode.dae.calculated
    c_expr = ca.vertcat(*[q.expression for q in calculated]) if calculated else ca.SX(0, 1)
    c = ca.Function("cg_c", [ode.dae.parameter_vector()], [c_expr])
    dx, du = sym.sym("dx", x.numel()), sym.sym("du", u.numel())
    known, seed = ca.vertcat(x, u), ca.vertcat(dx, du)
    empty = sym(0, 1)
    y_out = y[interface.output_rows] if interface.output_rows else empty
    s, init = sym.sym("s", gen.n_samples), sym.sym("init")
    return [
        ca.Function("cg_f", args, [xdot, f_error]),
        ca.Function("cg_y", args, [y_out, y_error]),
        ca.Function("cg_z", args, [z[interface.local_rows] if interface.local_rows else empty, z_error]),
        ca.Function("cg_x0", [p], [gen.start_states(p)]),
        ca.Function("cg_d0", [p], [gen.d0(p)]),
        ca.Function("cg_c", [p], [c(p)]),
        ca.Function("cg_jvp", [*args, dx, du],
                    [ca.jtimes(xdot, known, seed), ca.jtimes(y_out, known, seed)]),
        ca.Function("cg_ind", args, [gen.indicators(*args)]),
        ca.Function("cg_upd", [*args, s, init], list(gen.update(*args, s, init))),
        ca.Function("cg_smp", [p], list(gen.samples(p))),
        ca.Function("cg_asrt", args, [gen.assertions(*args)]),
        ca.Function("cg_init", [t, x, u, p], list(gen.initial_states(t, x, u, p)) if gen.initial_states
                    else [x, sym(0)]),
    ]


def _write_sources(ode, interface, sources: Path, fmi_version, identifier, token, interfaces) -> None:
    functions = _casadi_functions(ode, interface)
    cg = ca.CodeGenerator("model_casadi.c", {"with_header": True, "casadi_int": "long long int",
                                             "casadi_real": "double"})
    for fn in functions:
        cg.add(fn)
    cg.generate(str(sources) + os.sep)
    sizes = {
        "NX": len(ode.state_names), "NU": len(ode.input_names), "NP": len(ode.parameter_names),
        "NY": len(interface.output_rows), "NZ": len(interface.local_rows),
        "NC": len(ode.dae.calculated), "NVARS": len(interface.variables),
        "ND": ode.generated.n_discrete, "NR": len(ode.generated.relation_ops),
        "NS": ode.generated.n_samples, "HAS_INITIAL_EQUATIONS": int(ode.generated.initial_states is not None),
        "NA": len(ode.generated.messages),
        "SZ_ARG": max(fn.sz_arg() for fn in functions), "SZ_RES": max(fn.sz_res() for fn in functions),
        "SZ_W": max(fn.sz_w() for fn in functions), "SZ_IW": max(fn.sz_iw() for fn in functions),
    }
    sizes.update(HAS_CS=int("cs" in interfaces), HAS_ME=int("me" in interfaces))
    (sources / "model_config.h").write_text(_model_config(ode, identifier, token, sizes))
    (sources / "model.c").write_text(_model_c(ode, interface))
    for name in GENERIC_SOURCES + (f"fmi{fmi_version}Functions.c",):
        shutil.copy(C_DIR / name, sources / name)
    for name in FMI_HEADERS[fmi_version]:
        shutil.copy(C_DIR / "include" / name, sources / name)


def _c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8): printable ASCII as is (with \\, " and ?
    escaped: no trigraphs), every other byte octal-escaped."""
    def char(byte: int) -> str:
        c = chr(byte)
        if c in '\\"?':
            return "\\" + c
        return c if 32 <= byte < 127 else f"\\{byte:03o}"
    return '"' + "".join(char(b) for b in text.encode("utf-8")) + '"'


def _model_config(ode: ExplicitODE, identifier: str, token: str, sizes: dict) -> str:
    lines = [f"/* Generated by rehab-cosim for {ode.name}. Do not edit. */",
             "#ifndef MODEL_CONFIG_H", "#define MODEL_CONFIG_H",
             f"#define MODEL_IDENTIFIER {_c_string(identifier)}",
             f"#define MODEL_INSTANTIATION_TOKEN {_c_string(token)}",
             "#define MODEL_DEFAULT_TOLERANCE 1e-6"]
    lines += [f"#define MODEL_{key} {value}" for key, value in sizes.items()]
    lines += ["#endif", ""]
    return "\n".join(lines)


_KIND = {"time": "VAR_TIME", "state": "VAR_STATE", "derivative": "VAR_DERIVATIVE",
         "input": "VAR_INPUT", "output": "VAR_OUTPUT", "parameter": "VAR_PARAMETER",
         "calculated": "VAR_CALCULATED", "local": "VAR_LOCAL", "solver": "VAR_SOLVER",
         "substeps": "VAR_SUBSTEPS", "discrete": "VAR_DISCRETE", "indicator": "VAR_INDICATOR"}


def _doubles(values) -> str:
    return ", ".join(repr(float(v)) for v in values) or "0.0"


def _ints(values) -> str:
    return ", ".join(str(int(v)) for v in values) or "0"


def _strings(values) -> str:
    return ", ".join(_c_string(v) for v in values) or "0"


def _model_c(ode: ExplicitODE, interface: FmuInterface) -> str:
    rows = ",\n".join(
        f"    {{{_KIND[v.kind]}, {v.index}, {int(v.variability == 'tunable')}, {_c_string(v.name)}}}"
        for v in interface.variables)
    return f"""/* Generated by rehab-cosim for {ode.name}. Do not edit.
 * The variable table (index = value reference), defaults, and calls of the CasADi code. */
#include "fmu_core.h"
#include "model_casadi.h"

const VarInfo model_variables[MODEL_NVARS] = {{
{rows}
}};

const double model_parameter_defaults[MODEL_NP + 1] = {{{_doubles(ode.parameters())}}};
const double model_input_starts[MODEL_NU + 1] = {{{_doubles([0.0] * len(ode.input_names))}}};
const int model_relation_ops[MODEL_NR + 1] = {{{_ints(ode.generated.relation_ops)}}};
const int model_relation_flags[MODEL_NR + 1] = {{{_ints(ode.generated.relation_flags)}}};
const char* const model_assertion_messages[MODEL_NA + 1] = {{{_strings(ode.generated.messages)}}};

int model_assertions(double t, const double* x, const double* u, const double* p, const double* d,
                     double* hold, double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{&t, x, u, p, d}};
    double* res[MODEL_SZ_RES] = {{hold}};
    return cg_asrt(arg, res, iw, w, 0);
}}

typedef int (*CasadiFunction)(const double** arg, double** res, long long* iw, double* w, int mem);

/* fn over (t, x, u, p, d) into out: 0, fn's failure, or MODEL_LOOP_FAILED if a nonlinear
 * loop's Newton iteration left a residual (fn's second output) above the tolerance. */
static int loop_checked(CasadiFunction fn, double t, const double* x, const double* u,
                        const double* p, const double* d, double* out, double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{&t, x, u, p, d}};
    double loop_error = 0.0;
    double* res[MODEL_SZ_RES] = {{out, &loop_error}};
    int rc = fn(arg, res, iw, w, 0);
    if (rc != 0) return rc;
    return (loop_error <= {LOOP_TOLERANCE!r}) ? 0 : MODEL_LOOP_FAILED;
}}

int model_derivatives(double t, const double* x, const double* u, const double* p, const double* d,
                      double* xdot, double* w, long long* iw) {{
    return loop_checked(cg_f, t, x, u, p, d, xdot, w, iw);
}}

int model_outputs(double t, const double* x, const double* u, const double* p, const double* d,
                  double* y, double* w, long long* iw) {{
    return loop_checked(cg_y, t, x, u, p, d, y, w, iw);
}}

int model_locals(double t, const double* x, const double* u, const double* p, const double* d,
                 double* z, double* w, long long* iw) {{
    return loop_checked(cg_z, t, x, u, p, d, z, w, iw);
}}

int model_start_states(const double* p, double* x0, double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{p}};
    double* res[MODEL_SZ_RES] = {{x0}};
    return cg_x0(arg, res, iw, w, 0);
}}

int model_initial_states(double t, const double* x, const double* u, const double* p, double* x0,
                         double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{&t, x, u, p}};
    double error = 0.0;
    double* res[MODEL_SZ_RES] = {{x0, &error}};
    int rc = cg_init(arg, res, iw, w, 0); /* (before error is read) */
    return rc != 0 ? rc : (error <= {LOOP_TOLERANCE!r}) ? 0 : MODEL_INIT_FAILED;
}}

int model_start_discrete(const double* p, double* d0, double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{p}};
    double* res[MODEL_SZ_RES] = {{d0}};
    return cg_d0(arg, res, iw, w, 0);
}}

int model_indicators(double t, const double* x, const double* u, const double* p, const double* d,
                     double* ind, double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{&t, x, u, p, d}};
    double* res[MODEL_SZ_RES] = {{ind}};
    return cg_ind(arg, res, iw, w, 0);
}}

int model_update(double t, const double* x, const double* u, const double* p, const double* d,
                 const double* samples, double initial, double* x_next, double* d_next,
                 double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{&t, x, u, p, d, samples, &initial}};
    double* res[MODEL_SZ_RES] = {{x_next, d_next}};
    return cg_upd(arg, res, iw, w, 0);
}}

int model_samples(const double* p, double* start, double* interval, double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{p}};
    double* res[MODEL_SZ_RES] = {{start, interval}};
    return cg_smp(arg, res, iw, w, 0);
}}

int model_calculated_parameters(const double* p, double* c, double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{p}};
    double* res[MODEL_SZ_RES] = {{c}};
    return cg_c(arg, res, iw, w, 0);
}}

int model_directional(double t, const double* x, const double* u, const double* p, const double* d,
                      const double* dx, const double* du, double* dxdot, double* dy,
                      double* w, long long* iw) {{
    const double* arg[MODEL_SZ_ARG] = {{&t, x, u, p, d, dx, du}};
    double* res[MODEL_SZ_RES] = {{dxdot, dy}};
    return cg_jvp(arg, res, iw, w, 0);
}}
"""


def _build_description(identifier: str, names: list[str]) -> bytes:
    files = "\n".join(f'      <SourceFile name="{n}"/>' for n in names if n.endswith(".c"))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{identifier}">
    <SourceFileSet language="C99">
{files}
    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
""".encode()


# ------------------------------------------------------------------------- compile, hash


def _platform_dir(fmi_version: int) -> str:
    machine = platform.machine().lower()
    system = platform.system().lower()
    if system != "linux":
        raise ExportError(f"building FMUs on {platform.system()} is not supported yet (Linux only)")
    if fmi_version == 2:
        return {"x86_64": "linux64", "amd64": "linux64", "i686": "linux32"}.get(machine, f"{machine}-linux")
    return {"amd64": "x86_64"}.get(machine, machine) + "-linux"


def _compiler() -> str:
    cc = os.environ.get("CC", "gcc")
    if not shutil.which(cc):
        raise ExportError(f"C compiler {cc!r} not found: install gcc (apt-get install gcc) "
                          "or set CC")
    return cc


def _compile(sources: Path, binary: Path, fmi_version: int) -> None:
    c_files = sorted(str(p) for p in sources.glob("*.c"))
    cmd = [_compiler(), "-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden",
           "-Wall", "-Wno-unused-parameter", "-Wno-unused-variable", "-Wno-unused-function",
           f"-I{sources}", *c_files, "-o", str(binary), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise ExportError(f"gcc failed building {binary.name} (FMI {fmi_version}):\n{result.stderr[-4000:]}")


def _content_hash(model: str, fmi_version: int, source: Path, interfaces: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    h.update(f"{model}\0{fmi_version}\0{'+'.join(interfaces)}\0{ca.__version__}\0"
             f"{_tool_versions()}\0".encode())
    files = sorted(source.rglob("*.mo")) if source.is_dir() else [source]
    here = Path(__file__).resolve().parent
    files += [here / m for m in EXPORTER_MODULES] + sorted(p for p in C_DIR.rglob("*") if p.is_file())
    for file in files:
        h.update(file.name.encode() + b"\0" + file.read_bytes() + b"\0")
    return h.hexdigest()


def _tool_versions() -> str:
    import pymoca

    try:
        gcc = subprocess.run([_compiler(), "--version"], capture_output=True, text=True).stdout
    except ExportError:
        gcc = "no compiler"
    return f"pymoca {pymoca.__version__}; {gcc.splitlines()[0] if gcc else ''}"

