"""The ``rehab-cosim`` command line."""

from __future__ import annotations

import argparse
import json
import math
import sys
from itertools import groupby
from pathlib import Path

from . import __version__
from .atomic import ResultFileError, write_atomic
from .causalize import ExplicitODE, causalize
from .errors import UsageError
from .export import DEFAULT_MODELS, ExportError, build
from .fmu_tools import SimulationSettings, fmu_summary, format_fmu_summary, simulate, write_csv
from .interrupt import terminate_as_interrupt
from .master import CosimulationError, WiringError
from .modelica import ModelicaError, load
from .paths import cache_dir, library_path
from .plant import PlantError

DESCRIPTION = """\
rehab-cosim: Modelica/FMU co-simulation for rehabilitation-robot control research.

The arm and patient models are the RehabLib Modelica package shipped with rehab-cosim
(`rehab-cosim inspect ExoPatient` shows one; --source takes your own). rehab-cosim compiles them
(pymoca front end -> CasADi -> explicit ODE) for analysis, and exports them as FMI 2.0 and
3.0 Co-Simulation FMUs (generated C + embedded integrator, compiled with gcc).
"""

EPILOG = """\
examples:
  rehab-cosim inspect Exoskeleton5DOF
  rehab-cosim build --out fmus           # the default FMUs, FMI 2.0 and 3.0, into fmus/fmi2, fmus/fmi3
  rehab-cosim build ExoPatient --fmi 3   # into the per-user cache; prints the path
  rehab-cosim inspect ExoPatient --json > exopatient.json
  rehab-cosim inspect MyArm --source path/to/MyArm.mo
  rehab-cosim inspect fmus/fmi3/ExoPatient.fmu            # any FMU file
  rehab-cosim simulate fmus/fmi2/ExoPatient.fmu --stop-time 20 --step 0.001 \
      --input torques.csv --output result.csv --set patient.spasm.sigma[1]=50
  rehab-cosim study exo-nilc             # study A: NILC vs PID-type ILC (about 2 minutes)
  rehab-cosim study wam-section --patient R3 --resistance 5
  rehab-cosim study wam-programme --weeks 1 --patients R1,R3
"""


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        with terminate_as_interrupt():
            return args.run(args)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ModelicaError, ExportError, PlantError, WiringError, CosimulationError, FileNotFoundError,
            ConnectionError, ResultFileError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted before anything had finished: no results were written", file=sys.stderr)
        return 130


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, not {text!r}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, not {text!r}")
    return value


def _positive_float(text: str) -> float:
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, not {text!r}")
    return value


def _parser() -> argparse.ArgumentParser:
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
    build_cmd.add_argument("--out", type=Path, default=None,
                           help="output directory; FMUs go to OUT/fmi2, OUT/fmi3 (default: the "
                                f"per-user cache, {cache_dir() / 'fmu'}/<content hash>)")
    build_cmd.add_argument("--source", type=Path, default=None,
                           help="Modelica file or package directory (default: the shipped RehabLib)")
    build_cmd.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build_cmd.add_argument("--interface", choices=["cs", "me", "both"], default="both",
                           help="FMI interfaces the FMU offers (default both)")
    build_cmd.set_defaults(run=_build)

    sim = sub.add_parser(
        "simulate", help="run any FMU (Co-Simulation or Model Exchange) alone through the master",
        description="Run one FMU with no controller. Inputs come from a CSV file (FMI "
                    "cross-check layout: a 'time' column, then one column per input variable; "
                    "continuous inputs are interpolated linearly between rows, a repeated time "
                    "is a step, discrete inputs are held); all numeric outputs go to the "
                    "output CSV. A Model Exchange FMU is integrated with CVODE (SUNDIALS, "
                    "as shipped with FMPy), with time, state and step events.")
    sim.add_argument("fmu", type=Path, help="the .fmu file")
    sim.add_argument("--start-time", type=_finite_float, default=None, help="default: the FMU's default experiment, else 0")
    sim.add_argument("--stop-time", type=_finite_float, default=None, help="default: the FMU's default experiment, else start + 1")
    sim.add_argument("--step", type=_positive_float, default=None, help="communication step (default: the FMU's, else 1/500 of the run)")
    sim.add_argument("--tolerance", type=_positive_float, default=None,
                     help="relative tolerance: passed to a CS FMU, CVODE's for ME (default 1e-5)")
    sim.add_argument("--interface", choices=["auto", "cs", "me"], default="auto",
                     help="FMI interface: cs (Co-Simulation), me (Model Exchange), auto (CS if "
                          "the FMU offers it, else ME; the default)")
    sim.add_argument("--input", type=Path, default=None, help="input CSV")
    sim.add_argument("--input-hold", action="store_true",
                     help="hold every input between CSV rows instead of interpolating")
    sim.add_argument("--output", type=Path, default=None, help="output CSV (default: <fmu name>_out.csv)")
    sim.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="set a parameter or start value before initialisation (repeatable)")
    sim.set_defaults(run=_simulate)

    study = sub.add_parser("study", help="run a study (exo-nilc, wam-section, wam-programme)",
                           description="Run a study end to end through the FMUs and the master; "
                                       "writes figures and summary.json.")
    studies = study.add_subparsers(dest="name", required=True, metavar="STUDY")
    exo = studies.add_parser("exo-nilc", help="study A: NILC vs PID-type ILC on the exoskeleton",
                             description="Study A: nonlinear ILC versus PID-type ILC on the 5-DOF "
                                         "exoskeleton under patient spasm.")
    exo.add_argument("--iterations", type=_positive_int, default=20, help="ILC iterations (default 20)")
    exo.add_argument("--start", choices=["paper", "aligned", "both"], default="both",
                     help="initial state: the paper's q0 = 0, q0' = 2 pi, or on the trajectory "
                          "(Assumption 1); default both")
    exo.add_argument("--duration", type=_positive_float, default=20.0, help="trial length in s (default 20)")
    exo.add_argument("--spasm", choices=["slow", "sudden", "none"], default="slow",
                     help="spasm onset: slow (sigma 0.1/s, the paper's), sudden (50/s), none")
    exo.add_argument("--drive-inertia", type=_finite_float, default=0.05,
                     help="reflected drive inertia per joint, kg m2 (default 0.05; see docs/study_a.md)")
    exo.add_argument("--q-filter", type=_positive_float, default=None, metavar="HZ",
                     help="zero-phase Q-filter cut-off of the learning (not in the paper; default off)")
    exo.add_argument("--out", type=Path, default=Path("out/exo-nilc"), help="output directory")
    exo.set_defaults(run=_study)
    wam = studies.add_parser("wam-section", help="study B: one resistance-training section on the WAM",
                             description="Study B, one training section (15 cycles) on the Barrett WAM: "
                                         "a virtual patient reaches back and forth against constant "
                                         "resistance while the limb's bio-impedance is estimated online.")
    wam.add_argument("--patient", choices=["R1", "R2", "R3", "R4"], default="R1",
                     help="virtual patient (Table 2; default R1)")
    wam.add_argument("--resistance", type=_finite_float, default=None, metavar="N",
                     help="constant resistance in N (default 60%% of the patient's strength)")
    wam.add_argument("--gravity", choices=["full", "zero", "both"], default="full",
                     help="gravity compensation of the WAM (default full); both runs one section "
                          "each and compares the estimated impedance (SPEC Fig. 7)")
    wam.add_argument("--cycles", type=_positive_int, default=15, help="repetition cycles (default 15)")
    wam.add_argument("--perturbation", type=_finite_float, default=0.0, metavar="N",
                     help="RMS of a 2-8 Hz multisine force that excites the limb for the impedance "
                          "estimator (default 0, as the paper; 4 N makes the damping identifiable)")
    wam.add_argument("--out", type=Path, default=Path("out/wam-section"), help="output directory")
    wam.set_defaults(run=_wam_section)
    prog = studies.add_parser("wam-programme", help="study B: the 16-week programme, hierarchical vs constant",
                              description="Study B's 16-week training programme for the virtual patients "
                                          "under the hierarchical fuzzy controller and the constant-resistance "
                                          "baseline, fanned out over Dask; resumes an interrupted run. Needs "
                                          "the patients' calibration (rehab-cosim calibrate; shipped).")
    prog.add_argument("--patients", default="R1,R2,R3,R4", help="comma-separated (default R1,R2,R3,R4)")
    prog.add_argument("--controllers", default="hierarchical,constant",
                      help="comma-separated: hierarchical, constant (default both)")
    prog.add_argument("--weeks", type=_positive_int, default=16, help="programme length (default 16)")
    prog.add_argument("--scheduler", default=None, metavar="ADDRESS",
                      help="Dask scheduler (tcp://host:8786); default: a local cluster")
    prog.add_argument("--workers", type=_positive_int, default=2, help="local cluster workers (default 2)")
    prog.add_argument("--calibration", type=Path, default=None, metavar="FILE",
                      help="patients' calibration (default: the shipped one; see calibrate)")
    prog.add_argument("--out", type=Path, default=Path("out/wam-programme"), help="output directory")
    prog.set_defaults(run=_wam_programme)

    calib = sub.add_parser("calibrate", help="calibrate study B's virtual patients to Table 3",
                           description="Fit the virtual patients' pre-training state and adaptation rates "
                                       "(studies/wam_calibration.py) and write them to --out; "
                                       "wam-programme --calibration FILE uses them.")
    calib.add_argument("--patients", default="R1,R2,R3,R4", help="comma-separated (default all)")
    calib.add_argument("--out", type=Path, default=Path("out/calibration/wam_patients.json"),
                       help="calibration file to write (default out/calibration/wam_patients.json); "
                            "patients not refitted keep their entries")
    calib.set_defaults(run=_calibrate)

    gains = sub.add_parser("check-gains", help="check Theorem 1's gain conditions (study A)",
                           description="Evaluate the sufficient conditions (15), (17), (18) of study "
                                       "A's Theorem 1 for given gains, with lambda(M) and C_M bounded "
                                       "over the exoskeleton's joint workspace from its CasADi model.")
    for name, default in (("kp", "10,20,10,10,10"), ("ki", "5,2.4,3,4,3"), ("kd", "3,4,3,5,4")):
        gains.add_argument(f"--{name}", default=default, help=f"diagonal gains (default {default})")
    gains.add_argument("--alpha", type=_finite_float, default=0.7)
    gains.add_argument("--beta", type=_finite_float, default=1.0)
    gains.add_argument("--delta", type=_finite_float, default=0.01)
    gains.add_argument("--drive-inertia", type=_finite_float, default=0.05, help="kg m2 per joint (default 0.05)")
    gains.add_argument("--out", type=Path, default=None, help="write the result as JSON here")
    gains.set_defaults(run=_check_gains)

    report = sub.add_parser("report", help="write an analysis report (convergence: ILC convergence)",
                            description="Per joint: the learning law's error operator T = 1 - L P "
                                        "over frequency and its Nyquist curve, lifted-system verdicts, "
                                        "and the predicted error norm over iterations beside the "
                                        "co-simulated one; report.html and summary.json.")
    report.add_argument("kind", choices=["convergence"])
    report.add_argument("--study", choices=["exo-nilc"], default="exo-nilc")
    report.add_argument("--study-dir", type=Path, default=Path("out/exo-nilc"),
                        help="a study run to compare with (default out/exo-nilc; co-simulated if absent)")
    report.add_argument("--out", type=Path, default=Path("out/convergence"), help="output directory")
    report.set_defaults(run=_report)
    return parser


def _inspect(args) -> int:
    if args.model.endswith(".fmu"):
        summary = fmu_summary(args.model)
        print(json.dumps(summary, indent=2, default=str) if args.json else format_fmu_summary(summary))
        return 0
    ode = causalize(load(args.source or library_path(), args.model))
    summary = model_summary(ode)
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def _simulate(args) -> int:
    values = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--set {item!r}: expected NAME=VALUE")
        values[name.strip()] = value  # converted by the variable's type (integers exactly)
    settings = SimulationSettings(args.start_time, args.stop_time, args.step, args.tolerance,
                                  values, args.input, args.input_hold, args.interface)
    out = args.output or Path(f"{args.fmu.stem}_out.csv")
    if out.is_dir():
        raise UsageError(f"--output {out}: is a directory; give a file name")
    result = simulate(args.fmu, settings)
    write_csv(out, result.names, result.time, result.columns, result.types)
    time = result.time
    print(f"{out}: {len(time)} rows, {len(result.names)} outputs, t = {time[0]:g} .. {time[-1]:g}")
    if result.terminated:
        print(f"note: the FMU asked to terminate: the run ends at t = {result.terminated['time']:g} "
              f"({result.terminated['reason']})")
    return 0


def _build(args) -> int:
    for model in args.models or DEFAULT_MODELS:
        for version in sorted(set(args.fmi or (2, 3))):
            interfaces = ("cs", "me") if args.interface == "both" else (args.interface,)
            result = build(model, version, args.out, args.source, args.force, interfaces)
            state = f"built in {result.seconds:.1f} s" if result.rebuilt else "up to date"
            print(f"{result.path}  (FMI {version}.0, {state})")
    return 0


def _study(args) -> int:
    from studies.exo_nilc import StudyConfig, main as run

    config = StudyConfig(iterations=args.iterations, duration=args.duration, spasm=args.spasm,
                         drive_inertia=args.drive_inertia, q_filter_hz=args.q_filter)
    starts = ["aligned", "paper"] if args.start == "both" else [args.start]
    summary = run(config, starts, args.out)
    per_start = summary.get("starts", {summary.get("start"): summary})
    for start, s in per_start.items():
        print(f"\nstart = {start}: RMS error per joint (rad), first -> last iteration")
        for kind, c in s["controllers"].items():
            if not c["rms_error"]:
                continue
            first, last = c["rms_error"][0], c["rms_error"][-1]
            print(f"  {kind:5s} " + "  ".join(f"{a:.2e}->{b:.2e}" for a, b in zip(first, last)))
        if "final_rms_ratio_nilc_over_ilc" in s:
            print("  final RMS NILC / ILC: " + "  ".join(f"{r:.2f}" for r in s["final_rms_ratio_nilc_over_ilc"]))
        trips = {k: sum(e["controller"] == k for e in s["limit_events"]) for k in s["controllers"]}
        print("  limit-switch trips: " + ", ".join(f"{k} {n}" for k, n in trips.items()))
    wall = summary.get("wall_time_s")
    if summary.get("interrupted"):
        print(f"\ninterrupted: the finished iterations are in {args.out / 'summary.json'} "
              "(marked \"interrupted\": true)", file=sys.stderr)
        return 130
    print(f"\nwrote {args.out / 'summary.json'} and figures in {args.out}; wall time {wall:.1f} s")
    return 0


def _wam_section(args) -> int:
    from studies.wam_section import SectionConfig, main as run

    config = SectionConfig(patient=args.patient, resistance=args.resistance, cycles=args.cycles,
                           perturbation=args.perturbation)
    gravities = ["full", "zero"] if args.gravity == "both" else [args.gravity]
    summary = run(config, gravities, args.out)
    sections = summary.get("sections", {gravities[0]: summary})
    print(f"\npatient {config.patient}, resistance {config.resistance:g} N, cued reach "
          f"{next(iter(sections.values()))['cued_reach_duration_s']:.2f} s")
    for gravity, s in sections.items():
        z = s["mean_impedance_while_moving"]
        speed = "n/a" if s["mean_speed_cm_s"] is None else f"{s['mean_speed_cm_s']:.1f} cm/s"
        m = s["model_impedance_while_moving"]
        model = "" if m["K_N_m"] is None else f" (model: {m['B_N_s_m']:.1f}, {m['K_N_m']:.0f})"
        estimate = "" if z["k_e_N_m"] is None else f", b_e {z['b_e_N_s_m']:.1f} N s/m, k_e {z['k_e_N_m']:.0f} N/m"
        print(f"  {gravity:4s} gravity: {s['completed_cycles']}/{config.cycles} cycles completed, "
              f"mean speed {speed}{estimate}{model}")
        if "warning" in s:
            print(f"  warning: {s['warning']}")
    if "gravity_comparison" in summary:
        comparison = summary["gravity_comparison"]
        if comparison["comparable"]:
            print("  zero vs full compensation: " + ", ".join(
                f"{k.split('_')[0]} {'higher' if v else 'NOT higher'}" for k, v in comparison["higher_with_zero"].items()))
        else:
            print(f"  zero vs full compensation not comparable: {comparison['why_not']} "
                  "(try a lower --resistance)")
    if summary.get("interrupted"):
        print(f"interrupted: the finished sections ({', '.join(sections)}) are in "
              f"{args.out / 'summary.json'} (marked \"interrupted\": true)", file=sys.stderr)
        return 130
    print(f"wrote {args.out / 'summary.json'} and figures in {args.out}")
    return 0


def _names(text: str, allowed, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in allowed]
    if unknown or not names:
        raise UsageError(f"unknown {what} {', '.join(unknown) or '(none given)'}; choose from {', '.join(allowed)}")
    return names


def _wam_programme(args) -> int:
    from studies.wam_patients import PATIENTS
    from studies.wam_programme import CONTROLLERS, main as run

    patients = _names(args.patients, PATIENTS, "patient")
    controllers = _names(args.controllers, CONTROLLERS, "controller")
    try:
        summary = run(patients, args.weeks, args.out, args.scheduler, args.workers, controllers,
                      calibration_file=args.calibration)
    except KeyboardInterrupt:
        kept = len(list(Path(args.out).glob("*/*/section_*.json")))
        if not kept:
            raise
        print(f"\ninterrupted: {kept} finished sections are kept in {args.out}; the same command "
              "resumes after them", file=sys.stderr)
        return 130
    print(f"\n{'patient':8s}{'controller':14s}{'measure':14s}{'pre':>8s}{'post':>8s}{'paper post':>12s}  improved")
    for r in summary["table3"]:
        fmt = lambda v: "n/a" if v is None else f"{v:.1f}"
        print(f"{r['patient']:8s}{r['controller']:14s}{r['measure']:14s}{fmt(r['pre']):>8s}{fmt(r['post']):>8s}"
              f"{r['paper_post']:>12g}  {r['improved']}")
    for c in summary["controller_comparison"]:
        print(f"{c['patient']} {c['measure']}: hierarchical {c['hierarchical']:.1f} vs constant {c['constant']:.1f} "
              f"-> hierarchical {'better' if c['hierarchical_better'] else 'not better'}")
    wall = summary["wall_time_s"]
    for name, seconds in wall["baseline_per_patient"].items():
        print(f"wall time {name} pre assessment and maximal tests (shared by its programmes): {seconds:.0f} s")
    for name, seconds in wall["per_programme"].items():
        print(f"wall time {name}: {seconds:.0f} s ({wall['sections_run'][name]} sections run now; "
              f"any others were resumed from {args.out})")
    print(f"wall time, all {len(wall['per_programme'])} programmes: {wall['total']:.0f} s")
    print(f"wrote {args.out / 'summary.json'}, table3.md and figures in {args.out}")
    return 0


def _calibrate(args) -> int:
    from studies.wam_calibration import calibrate
    from studies.wam_patients import PATIENTS
    from studies.wam_section import _arm

    result = calibrate(_arm(), None, args.out, _names(args.patients, PATIENTS, "patient"))
    for name, entry in result["patients"].items():
        print(f"{name}: pre {entry['pre']}, adaptation {entry['adaptation']}")
    print(f"wrote {args.out}; use it with: rehab-cosim study wam-programme --calibration {args.out}")
    return 0


def _check_gains(args) -> int:
    from controllers import Saturation
    from studies.theorem1 import check_exoskeleton

    def vector(text):
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            raise UsageError(f"gains must be comma-separated numbers, not {text!r}") from None
        if len(values) != 5:
            raise UsageError(f"need 5 gains, got {len(values)} in {text!r}")
        return values

    result = check_exoskeleton(vector(args.kp), vector(args.ki), vector(args.kd),
                               Saturation(args.alpha, args.beta, args.delta), args.drive_inertia)
    b = result["bounds"]
    print(f"lambda_m(M) = {b['lambda_m']:.4g}, lambda_M(M) = {b['lambda_M']:.4g} kg m2, "
          f"C_M = {b['C_M']:.4g} kg m2, kappa_1 = {result['kappa1']:.4g}")
    for name, c in result["conditions"].items():
        verdict = "  ".join(f"{'ok ' if ok else 'VIOLATED'}({m:+.3g})" for ok, m in zip(c["satisfied"], c["margin"]))
        print(f"({name}) {c['text']}\n      required {c['required']:.4g}: {verdict}")
    print("all conditions satisfied" if result["all_satisfied"] else "some conditions are violated")
    if args.out:
        write_atomic(args.out, json.dumps(result, indent=1, default=float))
        print(f"wrote {args.out}")
    return 0


def _report(args) -> int:
    from studies.convergence_report import analyse_study, write_report
    from studies.exo_nilc import StudyConfig

    summary = write_report(analyse_study(StudyConfig(), args.study_dir), args.out)
    for kind, joints in summary["laws"].items():
        print(f"{kind}:")
        for j in joints:
            print(f"  joint {j['joint']}: {j['verdict']}")
    print(f"wrote {args.out / 'report.html'} and summary.json (analysis {summary['analysis_time_s']:.1f} s)")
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
