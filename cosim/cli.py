"""The ``rehab-cosim`` command line."""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from itertools import groupby
from pathlib import Path

from . import __version__
from .arguments import finite_float, output_directory, output_file, positive_float, positive_int
from .atomic import ResultFileError, write_atomic
from .block_fmu import BlockExportError
from .causalize import ExplicitODE, causalize
from .errors import UsageError
from .export import DEFAULT_MODELS, ExportError, build
from .fmu_tools import SimulationSettings, fmu_summary, format_fmu_summary, simulate, write_csv
from .interrupt import stoppable_when_stuck, terminate_as_interrupt
from .isolated_plant import DEFAULT_STEP_TIMEOUT
from .master import ALGORITHMS, CosimulationError, WiringError
from .modelica import ModelicaError, UnsupportedConstruct, load
from .paths import cache_dir, library_path
from .plant import PlantError
from .ssp import SSPError
from .study import Command, registered

DESCRIPTION = """\
rehab-cosim: Modelica/FMU co-simulation for rehabilitation-robot control research.

The arm and patient models are the RehabLib Modelica package shipped with rehab-cosim
(`rehab-cosim inspect ExoPatient` shows one; --source takes your own). rehab-cosim compiles them
(pymoca front end -> CasADi -> explicit ODE) for analysis, and exports them as FMI 2.0 and
3.0 FMUs, Co-Simulation (embedded integrator) and Model Exchange (generated C, compiled with
gcc). The master runs any FMI 2.0/3.0 FMU, CS or ME, against Python controller blocks.
"""

EPILOG = """\
examples:
  rehab-cosim inspect Exoskeleton5DOF
  rehab-cosim build --out fmus           # the default FMUs, FMI 2.0 and 3.0, into fmus/fmi2, fmus/fmi3
  rehab-cosim build ExoPatient --fmi 3   # into the per-user cache; prints the path
  rehab-cosim inspect ExoPatient --json > exopatient.json
  rehab-cosim inspect MyArm --source path/to/MyArm.mo
  rehab-cosim inspect fmus/fmi3/ExoPatient.fmu            # any FMU file
  rehab-cosim validate fmus/fmi3/ExoPatient.fmu           # or an .ssp: what is wrong, before running it
  rehab-cosim simulate fmus/fmi2/ExoPatient.fmu --stop-time 20 --step 0.001 \\
      --input torques.csv --output result.csv --set patient.spasm.sigma[1]=50
  rehab-cosim study exo-nilc             # study A: NILC vs PID-type ILC (20-40 s on 2 cores)
  rehab-cosim study exo-nilc --controllers nilc,ilc,norm-optimal   # and a designed law
  rehab-cosim study exo-nilc --export-ssp exo.ssp  # the closed loop as SSP, for other masters
  rehab-cosim simulate exo.ssp --output exo.csv    # any SSP 1.0 system
  rehab-cosim study wam-section --patient R3 --resistance 5
  rehab-cosim study wam-programme --weeks 1 --patients R1,R3
  rehab-cosim report convergence my_plant.toml   # ILC analysis + co-simulation of your own FMU and law
  rehab-cosim console                    # the therapist console in a browser (prints its URL)
"""


def main(argv: list[str] | None = None) -> int:
    try:
        with terminate_as_interrupt(), stoppable_when_stuck():  # (from the start: plug-ins load for seconds)
            argv = sys.argv[1:] if argv is None else list(argv)
            parser = _parser(named=set(argv))
            args = parser.parse_args(argv)
            if not getattr(args, "command", None):
                parser.print_help()
                return 2
            return args.run(args)
    except BrokenPipeError as exc:
        if not _stdout_closed():  # (a connection of the run's, not our reader)
            print(f"error: {exc}", file=sys.stderr)
            return 1
        # The reader went away (`rehab-cosim inspect X | head`): end quietly, as cat does.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # (no second error at exit)
        return 141
    except (UsageError, SSPError, UnsupportedConstruct) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ModelicaError, ExportError, PlantError, WiringError, CosimulationError, ConnectionError,
            ResultFileError, BlockExportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # the machine's refusal (a full disk, a permission): named with its file
        print(f"error: {_os_error(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted before anything had finished: no results were written", file=sys.stderr)
        return 130


def _stdout_closed() -> bool:
    """Has the reader of our standard output gone (a pipe with no reader reports an error)?"""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(event & select.POLLERR for _, event in poller.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


def _os_error(exc: OSError) -> str:
    """An OSError as a sentence: what failed, on which file; a full disk said plainly."""
    import errno

    where = f" ({exc.filename})" if exc.filename else ""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return (f"no space left on the device{where}: that file was not written; files written "
                "before it are complete (each is written whole or not at all)")
    return f"{exc.strerror or exc}{where}"


def _add_command(subparsers, command: Command, named: set[str]) -> None:
    """A plug-in's subcommand: its options, and its main as what runs. The options only if
    the command line names the command: declaring them imports its study (seconds), which
    ``rehab-cosim --help`` and the other commands do not need."""
    parser = subparsers.add_parser(command.name, help=command.help,
                                   description=command.description or command.help)
    if command.name in named:
        command.add_arguments(parser)
    parser.set_defaults(run=command.main)


def _parser(named: set[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rehab-cosim", description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    inspect = sub.add_parser(
        "inspect", help="show a model's or an FMU's interface, parameters and structure",
        description="For a Modelica class: compile it to an explicit ODE and summarise inputs, "
                    "outputs, states (start values), parameters (value, unit) and the block "
                    "structure the causalizer found. For an .fmu file: FMI version, "
                    "capabilities, default experiment and variables (causality, units).")
    inspect.add_argument("model", help="class name (Exoskeleton5DOF, RehabLib.ExoPatient) or an .fmu file")
    inspect.add_argument("--source", type=Path, default=None,
                         help="Modelica file or package directory (default: the shipped RehabLib)")
    inspect.add_argument("--json", action="store_true", help="print the summary as JSON")
    inspect.set_defaults(run=_inspect)

    build_cmd = sub.add_parser(
        "build", help="export models as FMI FMUs (Co-Simulation and Model Exchange)",
        description="Compile Modelica models into FMI FMUs (generated C code, C sources "
                    "included): Co-Simulation with an embedded Dormand-Prince 5(4) / RK4 "
                    "integrator, Model Exchange with directional derivatives from CasADi's AD. "
                    "An FMU is rebuilt only when its Modelica sources or the exporter changed.")
    build_cmd.add_argument("models", nargs="*", metavar="MODEL",
                           help=f"class names (default: {' '.join(DEFAULT_MODELS)})")
    build_cmd.add_argument("--fmi", type=int, choices=(2, 3), action="append",
                           help="FMI version; repeat for both (default: 2 and 3)")
    build_cmd.add_argument("--out", type=output_directory, default=None,
                           help="output directory; FMUs go to OUT/fmi2, OUT/fmi3 (default: the "
                                f"per-user cache, {cache_dir() / 'fmu'}/<content hash>)")
    build_cmd.add_argument("--source", type=Path, default=None,
                           help="Modelica file or package directory (default: the shipped RehabLib)")
    build_cmd.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build_cmd.add_argument("--interface", choices=["cs", "me", "both"], default="both",
                           help="FMI interfaces the FMU offers (default both)")
    build_cmd.set_defaults(run=_build)

    sim = sub.add_parser(
        "simulate", help="run any FMU (Co-Simulation or Model Exchange) alone, or an SSP system, "
                         "through the master",
        description="Run one FMU with no controller. Inputs come from a CSV file (FMI "
                    "cross-check layout: a 'time' column, then one column per input variable; "
                    "continuous inputs are interpolated linearly between rows, a repeated time "
                    "is a step, discrete inputs are held); all numeric outputs go to the "
                    "output CSV. A Model Exchange FMU is integrated with CVODE (SUNDIALS, "
                    "as shipped with FMPy), with time, state and step events. An SSP system "
                    "(a .ssp archive or a folder holding SystemStructure.ssd) runs its FMUs "
                    "with their connections and parameter bindings instead; every component "
                    "output goes to the CSV (docs/ssp.md).")
    sim.add_argument("fmu", type=Path, metavar="FILE",
                     help="the .fmu file, or an SSP system: a .ssp archive or a folder holding "
                          "SystemStructure.ssd (docs/ssp.md)")
    sim.add_argument("--start-time", type=finite_float, default=None, help="default: the FMU's default experiment, else 0")
    sim.add_argument("--stop-time", type=finite_float, default=None, help="default: the FMU's default experiment, else start + 1")
    sim.add_argument("--step", type=positive_float, default=None, help="communication step (default: the FMU's, else 1/500 of the run)")
    sim.add_argument("--tolerance", type=positive_float, default=None,
                     help="relative tolerance: passed to a CS FMU (default: none passed, the FMU's "
                          "own), CVODE's for ME (default: the FMU's default experiment tolerance, "
                          "else 1e-5)")
    sim.add_argument("--interface", choices=["auto", "cs", "me"], default="auto",
                     help="FMI interface: cs (Co-Simulation), me (Model Exchange), auto (CS if "
                          "the FMU offers it, else ME; the default)")
    sim.add_argument("--isolate", action="store_true",
                     help="run the FMU in a process of its own: a crash or a hang in it is reported "
                          "(with the time) instead of ending this process (each step costs more)")
    sim.add_argument("--step-timeout", type=positive_float, default=None, metavar="S",
                     help=f"with --isolate: the longest an FMI call may take (default {DEFAULT_STEP_TIMEOUT:g} s)")
    sim.add_argument("--input", type=Path, default=None, help="input CSV")
    sim.add_argument("--input-hold", action="store_true",
                     help="hold every input between CSV rows instead of interpolating")
    sim.add_argument("--output", type=output_file, default=None, help="output CSV (default: <fmu name>_out.csv)")
    sim.add_argument("--sweep", action="append", default=[], metavar="NAME=V1,V2,...",
                     help="run once per value of a parameter or start value (repeatable: every "
                          "combination), in parallel; each run's CSV is <output>_<k>.csv and "
                          "<output>_sweep.csv lists the runs with their values")
    sim.add_argument("--workers", type=positive_int, default=None, metavar="N",
                     help="with --sweep: runs at a time (default 2)")
    sim.add_argument("--plot", action="store_true",
                     help="also plot every numeric output against time, into the CSV's name with "
                          ".png (and .svg)")
    sim.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="set a parameter or start value before initialisation (repeatable)")
    sim.add_argument("--algorithm", choices=list(ALGORITHMS), default=None,
                     help="SSP systems: the master algorithm (default: the SSP's annotation, "
                          "else gauss-seidel; docs/master.md)")
    sim.set_defaults(run=_simulate)

    validate = sub.add_parser(
        "validate", help="check an FMU or an SSP system (schema, archive, binaries) without running it",
        description="For an .fmu: the archive (paths, sizes, checksums), FMPy's validation of the "
                    "model description, and whether rehab-cosim can load it here (a binary for "
                    "this platform). For an SSP (.ssp or a folder with SystemStructure.ssd): the "
                    "system as rehab-cosim reads it, and each FMU it holds. Exit status 0 when "
                    "nothing is wrong, 1 when something is (each problem on a line).")
    validate.add_argument("file", type=Path, metavar="FILE", help="an .fmu, a .ssp or an SSP folder")
    validate.set_defaults(run=_validate)

    study = sub.add_parser("study", help="run a study (" + ", ".join(c.name for c in registered("study")) + ")",
                           description="Run a study end to end through the FMUs and the master; "
                                       "writes figures and summary.json. Studies are plug-ins "
                                       "(cosim.study): an installed package adds its own.")
    studies = study.add_subparsers(dest="name", required=True, metavar="STUDY")
    for command in registered("study"):
        _add_command(studies, command, named)
    for command in registered("command"):
        _add_command(sub, command, named)
    return parser


CLASS_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
MAX_CLASS_NAME = 1000


def _class_name(text: str) -> str:
    """A Modelica class name from the command line (UsageError for a path or anything but a
    plain dotted identifier: the exporter puts the name into C, XML and file names)."""
    if len(text) > MAX_CLASS_NAME:
        raise UsageError(f"the class name is {len(text)} characters long; at most {MAX_CLASS_NAME}")
    if text.endswith((".mo", "/")) or Path(text).exists():
        raise UsageError(f"{text!r} is a path, not a class name: give the class, and its file or "
                         "package directory with --source (an FMU file must end in .fmu)")
    if not CLASS_NAME.fullmatch(text):
        raise UsageError(f"{text!r} is not a class name rehab-cosim can build: a dotted identifier "
                         "such as RehabLib.ExoPatient (no quoted names)")
    return text


def _inspect(args) -> int:
    if args.model.endswith(".fmu"):
        summary = fmu_summary(args.model)
        print(json.dumps(summary, indent=2, default=str) if args.json else format_fmu_summary(summary))
        return 0
    ode = causalize(load(args.source or library_path(), _class_name(args.model)))
    summary = model_summary(ode)
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def _validate(args) -> int:
    from .validate import problems

    if not args.file.exists():
        raise UsageError(f"{args.file} not found")
    found = problems(args.file)
    for name, listed in found.items():
        print(f"{name}: " + ("valid" if not listed else f"{len(listed)} problem(s)"))
        for problem in listed:
            print("  - " + problem.strip().replace("\n", "\n    "))
    return 1 if any(found.values()) else 0


def _simulate(args) -> int:
    if args.fmu.suffix.lower() == ".ssp" or args.fmu.is_dir():
        return _simulate_ssp(args)
    if args.algorithm:
        raise UsageError("--algorithm applies to SSP systems; a single FMU has nothing to couple")
    values = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--set {item!r}: expected NAME=VALUE")
        values[name.strip()] = value  # converted by the variable's type (integers exactly)
    if args.step_timeout is not None and not args.isolate:
        raise UsageError("--step-timeout applies with --isolate")
    timeout = (args.step_timeout or DEFAULT_STEP_TIMEOUT) if args.isolate else None
    settings = SimulationSettings(args.start_time, args.stop_time, args.step, args.tolerance,
                                  values, args.input, args.input_hold, args.interface, timeout)
    out = _output(args)
    if args.sweep:
        return _sweep(args, settings, out)
    if args.workers is not None:
        raise UsageError("--workers applies with --sweep")
    return _written(out, simulate(args.fmu, settings), args.plot)


def _sweep(args, settings, out: Path) -> int:
    """One run per combination of the --sweep values, ``args.workers`` at a time."""
    import itertools
    from dataclasses import replace

    from .parallel import run_parallel

    axes = {}
    for item in args.sweep:
        name, sep, values = item.partition("=")
        listed = [v.strip() for v in values.split(",")]
        if not sep or not name.strip() or not all(listed):
            raise UsageError(f"--sweep {item!r}: expected NAME=V1,V2,...")
        if name.strip() in settings.values or name.strip() in axes:
            raise UsageError(f"--sweep {name.strip()!r}: given twice (--set or --sweep)")
        axes[name.strip()] = listed
    combos = [dict(zip(axes, c)) for c in itertools.product(*axes.values())]

    def run(k, combo, report):
        path = out.with_name(f"{out.stem}_{k + 1}{out.suffix}")
        result = simulate(args.fmu, replace(settings, values={**settings.values, **combo}))
        write_csv(path, result.names, result.time, result.columns, result.types)
        if args.plot:
            from .result_plot import plot_result

            plot_result(result, path.with_suffix(""))
        report(str(path))
        return str(path)

    def progress(k, path):
        print(f"run {k + 1} of {len(combos)} ({', '.join(f'{n}={v}' for n, v in combos[k].items())}): {path}",
              flush=True)

    results, interrupted = run_parallel(run, list(enumerate(combos)), args.workers or 2, on_progress=progress)
    index = ["run,file," + ",".join(axes)]
    index += [f"{k + 1},{path},{','.join(c.values())}" for k, (c, path) in enumerate(zip(combos, results))
              if path is not None]
    write_atomic(out.with_name(f"{out.stem}_sweep.csv"), "\n".join(index) + "\n")
    print(f"{out.with_name(out.stem + '_sweep.csv')}: {len(index) - 1} of {len(combos)} runs")
    return 130 if interrupted else 0


def _output(args) -> Path:
    """simulate's output CSV: --output, else <input name>_out.csv."""
    out = args.output or Path(f"{args.fmu.stem}_out.csv")
    if out.is_dir():
        raise UsageError(f"--output {out}: is a directory; give a file name")
    return out


def _written(out: Path, result, plot: bool = False) -> int:
    """Write a simulate result to ``out`` (and its plot) and say what it holds."""
    write_csv(out, result.names, result.time, result.columns, result.types)
    time = result.time
    print(f"{out}: {len(time)} rows, {len(result.names)} outputs, t = {time[0]:g} .. {time[-1]:g}")
    if plot:
        from .result_plot import plot_result

        print("plotted: " + ", ".join(str(p) for p in plot_result(result, out.with_suffix(""))))
    if result.terminated:
        print(f"note: the FMU asked to terminate: the run ends at t = {result.terminated['time']:g} "
              f"({result.terminated['reason']})")
    return 0


def _simulate_ssp(args) -> int:
    from .ssp import simulate as simulate_ssp

    given = [o for o, v in (("--input", args.input), ("--set", args.set), ("--tolerance", args.tolerance),
                            ("--interface", args.interface != "auto"), ("--input-hold", args.input_hold),
                            ("--isolate", args.isolate)) if v]
    if given:
        raise UsageError(f"{', '.join(given)}: for a single FMU; an SSP system takes its parameters "
                         "from its parameter bindings")
    out = _output(args)
    return _written(out, simulate_ssp(args.fmu, args.start_time, args.stop_time, args.step, args.algorithm),
                    args.plot)


def _build(args) -> int:
    for model in [_class_name(m) for m in args.models] or DEFAULT_MODELS:
        for version in sorted(set(args.fmi or (2, 3))):
            interfaces = ("cs", "me") if args.interface == "both" else (args.interface,)
            result = build(model, version, args.out, args.source, args.force, interfaces)
            state = f"built in {result.seconds:.1f} s" if result.rebuilt else "up to date"
            print(f"{result.path}  (FMI {version}.0, {state})")
    return 0


def model_summary(ode: ExplicitODE) -> dict:
    """A JSON-ready description of a compiled model."""
    dae = ode.dae
    p = dae.parameter_values()
    x0 = [float(v) for v in ode.x0(p).full().ravel()] if dae.states else []

    def variables(vs):
        return [{"name": v.name, "unit": v.unit, "description": v.description} for v in vs]

    kinds = {kind: [b for b in ode.blocks if b.kind == kind]
             for kind in ("explicit", "linear", "nonlinear")}
    return {
        "model": dae.name,
        "description": dae.description,
        "source": str(dae.source),
        "inputs": variables(dae.inputs),
        "outputs": [{"name": n, **_unit_description(dae, n)} for n in dae.outputs],
        "states": [{**d, "start": s} for d, s in zip(variables(dae.states), x0)],
        "parameters": [{"name": q.name, "value": q.value, "unit": q.unit,
                        "description": q.description} for q in dae.parameters],
        "calculated_parameters": [{"name": q.name, "value": q.value, "unit": q.unit,
                                   "expression": str(q.expression)} for q in dae.calculated],
        "structural_parameters": dae.structural,
        "structure": {
            "unknowns": len(dae.states) + len(dae.algebraics),
            "derivatives": len(dae.states),
            "algebraics": len(dae.algebraics),
            "blocks": len(ode.blocks),
            "block_sizes": sorted((b.size for b in ode.blocks), reverse=True),
            "explicit_blocks": len(kinds["explicit"]),
            "linear_blocks": [{"size": b.size, "tear": list(b.tear)} for b in kinds["linear"]],
            "nonlinear_blocks": [{"size": b.size, "variables": list(b.variables)}
                                 for b in kinds["nonlinear"]],
            "rhs_instructions": ode.f.n_instructions(),
        },
    }


def _unit_description(dae, name: str) -> dict:
    v = dae.variable(name)
    return {"unit": v.unit, "description": v.description}


def format_summary(s: dict) -> str:
    """The inspect summary as aligned text; arrays are shown one line per array."""
    lines = [f"{s['model']}  ({s['source']})"]
    if s["description"]:
        lines.append(f"  {s['description']}")
    for title, key, value_key in (("Inputs", "inputs", None), ("Outputs", "outputs", None),
                                  ("States", "states", "start"),
                                  ("Parameters", "parameters", "value"),
                                  ("Calculated parameters", "calculated_parameters", "value")):
        rows = s[key]
        lines += ["", f"{title} ({len(rows)} scalars)"]
        lines += _grouped(rows, value_key)
    st = s["structure"]
    lines += ["", "Structure",
              f"  unknowns          {st['unknowns']} ({st['derivatives']} derivatives, "
              f"{st['algebraics']} algebraic)",
              f"  BLT blocks        {st['blocks']}: {st['explicit_blocks']} scalar explicit, "
              f"{len(st['linear_blocks'])} linear torn, {len(st['nonlinear_blocks'])} nonlinear",
              f"  block sizes       {_sizes(st['block_sizes'])}"]
    for b in st["linear_blocks"]:
        lines.append(f"  linear block      {b['size']} unknowns, torn on {len(b['tear'])}: "
                     + ", ".join(b["tear"]))
    for b in st["nonlinear_blocks"]:
        lines.append(f"  nonlinear block   {b['size']} unknowns (Newton): "
                     + ", ".join(b["variables"][:6]))
    lines.append(f"  f(t, x, u, p)     {st['rhs_instructions']} CasADi SX instructions")
    return "\n".join(lines)


def _grouped(rows: list[dict], value_key: str | None) -> list[str]:
    """One line per array: name, values, unit, description."""
    out = []
    for base, group in groupby(rows, key=lambda r: r["name"].split("[")[0]):
        group = list(group)
        name = base + (f"[{len(group)}]" if "[" in group[0]["name"] else "")
        values = ""
        if value_key:
            vals = [f"{r[value_key]:.6g}" for r in group]
            values = vals[0] if len(vals) == 1 else "{" + ", ".join(vals) + "}"
        unit = group[0].get("unit") or ""
        desc = group[0].get("description") or ""
        out.append(f"  {name:<24} {values:<40} {unit:<10} {desc}".rstrip())
    return out


def _sizes(sizes: list[int]) -> str:
    big = [str(n) for n in sizes if n > 1]
    ones = sum(1 for n in sizes if n == 1)
    return ", ".join(big + ([f"{ones} x 1"] if ones else []))


if __name__ == "__main__":
    sys.exit(main())
