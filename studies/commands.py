"""The studies' commands (cosim.study plug-ins, registered in pyproject.toml): options with
their defaults from each study's config, the run, the printed summary. The studies
themselves are imported when a command runs, so ``rehab-cosim --help`` stays quick."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import MISSING, fields, replace
from pathlib import Path

from cosim.arguments import (finite_float, non_negative_float, output_directory, output_file, positive_float,
                             positive_int)
from cosim.atomic import write_atomic
from cosim.errors import UsageError
from cosim.study import Command

__all__ = ["EXO_NILC", "WAM_SECTION", "WAM_PROGRAMME", "WAM_SENSITIVITY", "CALIBRATE", "CHECK_GAINS", "REPORT"]


def _defaults(config_class) -> dict:
    """A config dataclass's declared defaults, by field name (the one place they are written;
    before __post_init__ resolves any, e.g. a patient-dependent resistance)."""
    return {f.name: f.default_factory() if f.default is MISSING else f.default
            for f in fields(config_class)}


def _names(text: str, allowed, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in allowed]
    if unknown or not names:
        raise UsageError(f"unknown {what} {', '.join(unknown) or '(none given)'}; choose from {', '.join(allowed)}")
    return names


def _gains(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"gains must be comma-separated numbers, not {text!r}") from None
    if len(values) != 5:
        raise UsageError(f"need 5 gains, got {len(values)} in {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"gains must be finite numbers, not {text!r}")
    return values


def _programme_options(parser, patients: str, weeks: int, out: str) -> None:
    """Which of study B's patients, for how long, where the programmes run, which
    calibration they use and where they are written, with these defaults."""
    parser.add_argument("--patients", default=patients, help=f"comma-separated (default {patients})")
    parser.add_argument("--weeks", type=positive_int, default=weeks, help=f"programme length (default {weeks})")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="Dask scheduler (tcp://host:8786); default: a local cluster")
    parser.add_argument("--workers", type=positive_int, default=2, metavar="N", help="local cluster workers (default 2)")
    parser.add_argument("--calibration", type=Path, default=None, metavar="FILE",
                        help="patients' calibration (default: the shipped one; see calibrate)")
    parser.add_argument("--out", type=output_directory, default=Path(out), help="output directory")


def _keeping_sections(out: Path, run):
    """``run()``; on Ctrl-C, if programme sections were finished in ``out``, a summary that
    says how many (they are kept, and the same command resumes after them)."""
    try:
        return run()
    except KeyboardInterrupt:
        kept = len(list(Path(out).glob("*/*/section_*.json")))
        if not kept:
            raise
        return {"interrupted": True, "sections_kept": kept}


def _print_interrupted(summary: dict, out: Path) -> int:
    print(f"\ninterrupted: {summary['sections_kept']} finished sections are kept in {out}; "
          "the same command resumes after them", file=sys.stderr)
    return 130


def _reading_options(parser) -> None:
    """Study B's open readings (studies.wam_readings), each an option with its default first."""
    from studies.wam_readings import CHOICES

    helps = {"fbar_res": "reaches eq. 1's mean overcome resistance averages",
             "eq1": "eq. 1's fuzzy output as the increment of u_f or u_f itself",
             "trigger_rule": "fire on a change of b or k, or of both",
             "trigger_reference": "the change against the previous window or the last firing's",
             "training": "strength adaptation: fitness-fatigue or Busso's variable dose-response"}
    for name, choices in CHOICES.items():
        parser.add_argument("--" + name.replace("_", "-"), choices=choices, default=choices[0],
                            help=f"{helps[name]} (default {choices[0]})")


def _readings(args):
    from studies.wam_readings import CHOICES, Readings

    return Readings(**{name: getattr(args, name) for name in CHOICES})


def _export_option(parser, what: str) -> None:
    parser.add_argument("--export-ssp", type=output_file, default=None, metavar="FILE.ssp",
                        help=f"write {what} as an SSP archive that other masters run (the Python "
                             "blocks as FMUs; docs/ssp.md), then stop")


def _print_export(summary: dict) -> int:
    print(f"wrote {summary['exported']}, stepped Jacobi as other masters step it (run it with "
          f"`rehab-cosim simulate {summary['exported']}`, or with any SSP master: docs/ssp.md)")
    return 0


class ExoNilc(Command):
    name = "exo-nilc"
    help = "study A: NILC vs PID-type ILC on the exoskeleton"
    description = "Study A: nonlinear ILC versus PID-type ILC on the 5-DOF exoskeleton under patient spasm."

    def add_arguments(self, parser):
        from studies.exo_nilc import StudyConfig

        d = _defaults(StudyConfig)
        parser.add_argument("--iterations", type=positive_int, default=d["iterations"],
                            help=f"ILC iterations (default {d['iterations']})")
        parser.add_argument("--start", choices=["paper", "aligned", "both"], default="both",
                            help="initial state: the paper's q0 = 0, q0' = 2 pi, or on the trajectory "
                                 "(Assumption 1); default both")
        parser.add_argument("--duration", type=positive_float, default=d["duration"],
                            help=f"trial length in s (default {d['duration']:g})")
        parser.add_argument("--spasm", choices=["slow", "sudden", "none"], default=d["spasm"],
                            help="spasm onset: slow (sigma 0.1/s, the paper's), sudden (50/s), none")
        parser.add_argument("--drive-inertia", type=non_negative_float, default=d["drive_inertia"],
                            help=f"reflected drive inertia per joint, kg m2 (default {d['drive_inertia']:g}; "
                                 "see docs/study_a.md)")
        parser.add_argument("--q-filter", type=positive_float, default=d["q_filter_hz"], metavar="HZ",
                            help="zero-phase Q-filter cut-off of the learning (not in the paper; default off)")
        parser.add_argument("--learn-from", choices=["applied", "command"], default=d["learn_from"],
                            help="learn from the torque the arm received after the safety "
                                 "supervisor (applied, the default) or from the law's own command")
        parser.add_argument("--controllers", default=",".join(d["controllers"]), metavar="LIST",
                            help="comma-separated laws: nilc, ilc (the paper's two, the default) "
                                 "and norm-optimal (designed from the linearised arm; docs/ilc.md)")
        parser.add_argument("--workers", type=positive_int, default=2, metavar="N",
                            help="processes for the starts (default 2; each start's laws are "
                                 "stepped together in one)")
        parser.add_argument("--out", type=output_directory, default=Path("out/exo-nilc"), help="output directory")
        _export_option(parser, "the first trial's closed loop (NILC; the aligned start unless "
                               "--start paper)")

    def config_from_args(self, args):
        from studies.exo_nilc import CONTROLLERS, StudyConfig

        return StudyConfig(iterations=args.iterations, duration=args.duration, spasm=args.spasm,
                           drive_inertia=args.drive_inertia, q_filter_hz=args.q_filter,
                           learn_from=args.learn_from,
                           controllers=_names(args.controllers, CONTROLLERS, "controllers"))

    def run(self, config, args):
        from studies.exo_nilc import export_ssp, main

        if args.export_ssp:
            start = "paper" if args.start == "paper" else "aligned"
            return {"exported": str(export_ssp(replace(config, start=start), args.export_ssp))}
        return main(config, ["aligned", "paper"] if args.start == "both" else [args.start], args.out,
                    workers=args.workers)

    def print_summary(self, summary, args):
        if "exported" in summary:
            return _print_export(summary)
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
        if summary.get("failures"):
            from studies.exo_nilc import describe_failures

            print(f"\nerror: {describe_failures(summary['failures'])}\nthe finished iterations are in "
                  f"{args.out / 'summary.json'} (its \"failures\" say which)", file=sys.stderr)
            return 1
        if summary.get("interrupted"):
            print(f"\ninterrupted: the finished iterations are in {args.out / 'summary.json'} "
                  "(marked \"interrupted\": true)", file=sys.stderr)
            return 130
        print(f"\nwrote {args.out / 'summary.json'} and figures in {args.out}; wall time "
              f"{summary.get('wall_time_s'):.1f} s")
        return 0


class WamSection(Command):
    name = "wam-section"
    help = "study B: one resistance-training section on the WAM"
    description = ("Study B, one training section (15 cycles) on the Barrett WAM: a virtual patient "
                   "reaches back and forth against constant resistance while the limb's "
                   "bio-impedance is estimated online.")

    def add_arguments(self, parser):
        from studies.wam_section import SectionConfig

        d = _defaults(SectionConfig)
        parser.add_argument("--patient", choices=["R1", "R2", "R3", "R4"], default=d["patient"],
                            help=f"virtual patient (Table 2; default {d['patient']})")
        parser.add_argument("--resistance", type=non_negative_float, default=d["resistance"], metavar="N",
                            help="constant resistance in N (default 60%% of the patient's strength)")
        parser.add_argument("--gravity", choices=["full", "zero", "both"], default=d["gravity"],
                            help=f"gravity compensation of the WAM (default {d['gravity']}); both runs "
                                 "one section each and compares the estimated impedance (SPEC Fig. 7)")
        parser.add_argument("--cycles", type=positive_int, default=d["cycles"],
                            help=f"repetition cycles (default {d['cycles']})")
        parser.add_argument("--perturbation", type=non_negative_float, default=d["perturbation"], metavar="N",
                            help="RMS of a 2-8 Hz multisine force that excites the limb for the impedance "
                                 f"estimator (default {d['perturbation']:g}, as the paper; 4 N makes the "
                                 "damping identifiable)")
        parser.add_argument("--instrumental", action="store_true",
                            help="estimate the impedance by instrumental variables with the perturbation "
                                 "as the instrument (needs --perturbation; removes the closed-loop bias "
                                 "of least squares, docs/study_b.md)")
        parser.add_argument("--out", type=output_directory, default=Path("out/wam-section"), help="output directory")
        _export_option(parser, "the section's closed loop (full gravity compensation unless "
                               "--gravity zero)")

    def config_from_args(self, args):
        from studies.wam_section import SectionConfig

        if args.instrumental and not args.perturbation > 0:
            raise UsageError("--instrumental needs --perturbation N > 0 (the perturbation is its instrument)")
        return SectionConfig(patient=args.patient, resistance=args.resistance, cycles=args.cycles,
                             perturbation=args.perturbation, rls_instrument=args.instrumental)

    def run(self, config, args):
        from studies.wam_section import export_ssp, main

        if args.export_ssp:
            gravity = "zero" if args.gravity == "zero" else "full"
            return {"exported": str(export_ssp(replace(config, gravity=gravity), args.export_ssp))}
        return main(config, ["full", "zero"] if args.gravity == "both" else [args.gravity], args.out)

    def print_summary(self, summary, args):
        if "exported" in summary:
            return _print_export(summary)
        gravities = ["full", "zero"] if args.gravity == "both" else [args.gravity]
        sections = summary.get("sections", {gravities[0]: summary})
        first = next(iter(sections.values()))
        print(f"\npatient {args.patient}, resistance {first['config']['resistance']:g} N, cued reach "
              f"{first['cued_reach_duration_s']:.2f} s")
        for gravity, s in sections.items():
            z = s["mean_impedance_while_moving"]
            speed = "n/a" if s["mean_speed_cm_s"] is None else f"{s['mean_speed_cm_s']:.1f} cm/s"
            m = s["model_impedance_while_moving"]
            model = "" if m["K_N_m"] is None else f" (model: {m['B_N_s_m']:.1f}, {m['K_N_m']:.0f})"
            estimate = "" if z["k_e_N_m"] is None else f", b_e {z['b_e_N_s_m']:.1f} N s/m, k_e {z['k_e_N_m']:.0f} N/m"
            print(f"  {gravity:4s} gravity: {s['completed_cycles']}/{args.cycles} cycles completed, "
                  f"mean speed {speed}{estimate}{model}")
            if "warning" in s:
                print(f"  warning: {s['warning']}")
        if "gravity_comparison" in summary:
            comparison = summary["gravity_comparison"]
            if comparison["comparable"]:
                print("  zero vs full compensation: " + ", ".join(
                    f"{k.split('_')[0]} {'higher' if v else 'NOT higher'}"
                    for k, v in comparison["higher_with_zero"].items()))
            else:
                print(f"  zero vs full compensation not comparable: {comparison['why_not']} "
                      "(try a lower --resistance)")
        if summary.get("interrupted"):
            print(f"interrupted: the finished sections ({', '.join(sections)}) are in "
                  f"{args.out / 'summary.json'} (marked \"interrupted\": true)", file=sys.stderr)
            return 130
        print(f"wrote {args.out / 'summary.json'} and figures in {args.out}")
        return 0


class WamProgramme(Command):
    name = "wam-programme"
    help = "study B: the 16-week programme, hierarchical vs constant"
    description = ("Study B's 16-week training programme for the virtual patients under the "
                   "hierarchical fuzzy controller and the constant-resistance baseline, fanned out "
                   "over Dask; resumes an interrupted run. Needs the patients' calibration "
                   "(rehab-cosim calibrate; shipped).")

    def add_arguments(self, parser):
        _programme_options(parser, "R1,R2,R3,R4", 16, "out/wam-programme")
        parser.add_argument("--controllers", default="hierarchical,constant",
                            help="comma-separated: hierarchical, constant (default both)")
        _reading_options(parser)

    def config_from_args(self, args):
        from studies.wam_patients import PATIENTS
        from studies.wam_programme import CONTROLLERS

        return (_names(args.patients, PATIENTS, "patient"),
                _names(args.controllers, CONTROLLERS, "controller"), _readings(args))

    def run(self, config, args):
        from studies.wam_programme import main

        patients, controllers, readings = config
        return _keeping_sections(args.out, lambda: main(patients, args.weeks, args.out, args.scheduler, args.workers,
                                                        controllers, calibration_file=args.calibration,
                                                        readings=readings))

    def print_summary(self, summary, args):
        if summary.get("interrupted"):
            return _print_interrupted(summary, args.out)
        print(f"\n{'patient':8s}{'controller':14s}{'measure':14s}{'pre':>8s}{'post':>8s}{'paper post':>12s}  improved")
        fmt = lambda v, none="n/a": none if v is None else f"{v:.1f}"
        for r in summary["table3"]:
            print(f"{r['patient']:8s}{r['controller']:14s}{r['measure']:14s}{fmt(r['pre']):>8s}{fmt(r['post']):>8s}"
                  f"{r['paper_post']:>12g}  {r['improved']}")
        unmeasured = "n/a (no completed reach)"
        for c in summary["controller_comparison"]:
            print(f"{c['patient']} {c['measure']}: hierarchical {fmt(c['hierarchical'], unmeasured)} vs constant "
                  f"{fmt(c['constant'], unmeasured)} -> hierarchical {'better' if c['hierarchical_better'] else 'not better'}")
        wall = summary["wall_time_s"]
        for name, seconds in wall["baseline_per_patient"].items():
            print(f"wall time {name} pre assessment and maximal tests (shared by its programmes): {seconds:.0f} s")
        for name, seconds in wall["per_programme"].items():
            print(f"wall time {name}: {seconds:.0f} s ({wall['sections_run'][name]} sections run now; "
                  f"any others were resumed from {args.out})")
        print(f"wall time, all {len(wall['per_programme'])} programmes: {wall['total']:.0f} s")
        from studies.wam_programme import report_directory

        report = report_directory(args.out, _readings(args))
        print(f"wrote {report / 'summary.json'}, table3.md and figures in {report}")
        return 0


class WamSensitivity(Command):
    name = "wam-sensitivity"
    help = "study B: the verdict under every open reading of the paper"
    description = ("Study B's programme under every combination of the paper's open readings "
                   "(studies/wam_readings.py: eq. 1's mean resistance and output, the trigger's rule "
                   "and reference, the training model), hierarchical against constant resistance; "
                   "writes sensitivity.md and sensitivity.json. Resumes like wam-programme.")

    def add_arguments(self, parser):
        _programme_options(parser, "R1", 4, "out/wam-sensitivity")

    def config_from_args(self, args):
        from studies.wam_patients import PATIENTS

        return _names(args.patients, PATIENTS, "patient")

    def run(self, patients, args):
        from studies.wam_sensitivity import main

        return _keeping_sections(args.out, lambda: main(patients, args.weeks, args.out, args.scheduler, args.workers,
                                                        calibration_file=args.calibration))

    def print_summary(self, summary, args):
        if summary.get("interrupted"):
            return _print_interrupted(summary, args.out)
        print((args.out / "sensitivity.md").read_text())
        print(f"wall time: {summary['wall_time_s']['total']:.0f} s; wrote {args.out / 'sensitivity.json'}")
        return 0


class Calibrate(Command):
    name = "calibrate"
    help = "calibrate study B's virtual patients to Table 3"
    description = ("Fit the virtual patients' pre-training state and adaptation rates "
                   "(studies/wam_calibration.py) and write them to --out; wam-programme "
                   "--calibration FILE uses them.")

    def add_arguments(self, parser):
        parser.add_argument("--patients", default="R1,R2,R3,R4", help="comma-separated (default all)")
        parser.add_argument("--out", type=output_file, default=Path("out/calibration/wam_patients.json"),
                            help="calibration file to write (default out/calibration/wam_patients.json); "
                                 "patients not refitted keep their entries")

    def config_from_args(self, args):
        from studies.wam_patients import PATIENTS

        return _names(args.patients, PATIENTS, "patient")

    def run(self, patients, args):
        from studies.wam_calibration import calibrate
        from studies.wam_section import _arm

        return calibrate(_arm(), None, args.out, patients)

    def print_summary(self, result, args):
        for name, entry in result["patients"].items():
            print(f"{name}: pre {entry['pre']}, adaptation {entry['adaptation']}")
        print(f"wrote {args.out}; use it with: rehab-cosim study wam-programme --calibration {args.out}")
        return 0


class CheckGains(Command):
    name = "check-gains"
    help = "check Theorem 1's gain conditions (study A)"
    description = ("Evaluate the sufficient conditions (15), (17), (18) of study A's Theorem 1 for "
                   "given gains, with lambda(M) and C_M bounded over the exoskeleton's joint "
                   "workspace from its CasADi model.")

    def add_arguments(self, parser):
        from studies.exo_nilc import StudyConfig

        d = _defaults(StudyConfig)
        for name in ("kp", "ki", "kd"):
            default = ",".join(f"{g:g}" for g in d[name])
            parser.add_argument(f"--{name}", default=default, help=f"diagonal gains (default {default})")
        for name in ("alpha", "beta", "delta"):
            parser.add_argument(f"--{name}", type=finite_float, default=d[name],
                                help=f"saturation parameter (default {d[name]:g})")
        parser.add_argument("--drive-inertia", type=non_negative_float, default=d["drive_inertia"],
                            help=f"kg m2 per joint (default {d['drive_inertia']:g})")
        parser.add_argument("--out", type=output_file, default=None, help="write the result as JSON here")

    def config_from_args(self, args):
        from controllers import Saturation

        return (_gains(args.kp), _gains(args.ki), _gains(args.kd)), Saturation(args.alpha, args.beta, args.delta)

    def run(self, config, args):
        from studies.theorem1 import check_exoskeleton

        gains, saturation = config
        return check_exoskeleton(*gains, saturation, args.drive_inertia)

    def print_summary(self, result, args):
        b = result["bounds"]
        print(f"lambda_m(M) = {b['lambda_m']:.4g}, lambda_M(M) = {b['lambda_M']:.4g} kg m2, "
              f"C_M = {b['C_M']:.4g} kg m2, kappa_1 = {result['kappa1']:.4g}")
        for name, c in result["conditions"].items():
            verdict = "  ".join(f"{'ok ' if ok else 'VIOLATED'}({m:+.3g})" for ok, m in zip(c["satisfied"], c["margin"]))
            print(f"({name}) {c['text']}\n      required {c['required']:.4g}: {verdict}")
        print("all conditions satisfied" if result["all_satisfied"] else "some conditions are violated")
        sens = result["sensitivity"]
        print(f"\n(divergence) {sens['text']}; J = M_jj along the trajectory:")
        print("      J range (kg m2): " + "  ".join(f"{a:.3g}-{b:.3g}" for a, b in
                                                zip(sens["inertia_min"], sens["inertia_max"])))
        for law, c in sens["laws"].items():
            verdict = "  ".join(f"{'DIVERGES' if bad else 'ok'}({m:+.3g})" for bad, m in zip(c["diverges"], c["margin"]))
            peaks = "  ".join(f"{row[0]:.2f}-{row[1]:.2f}" for row in c["peak_S"])
            print(f"  {law:5s} K_d^2 - 2 K_P' J_min: {verdict}\n        peak |S| at J_min-J_max: {peaks}")
        if args.out:
            write_atomic(args.out, json.dumps(result, indent=1, default=float))
            print(f"wrote {args.out}")
        return 0


class Report(Command):
    name = "report"
    help = "write an analysis report (convergence: ILC convergence, study A's or any plant's)"
    description = ("With CONFIG.toml: linearise the plant it names, design and analyse its learning "
                   "law, co-simulate the iterations, and report the predicted against the "
                   "co-simulated error norms (docs/ilc.md). Without: study A's two laws per joint: "
                   "the error operator T = 1 - L P over frequency, its Nyquist curve, lifted "
                   "verdicts and predictions beside the co-simulated errors. Writes report.html "
                   "and summary.json.")

    def add_arguments(self, parser):
        parser.add_argument("kind", choices=["convergence"])
        parser.add_argument("config", nargs="?", type=Path,
                            help="a report TOML for any plant and law (docs/ilc.md); omit for --study")
        parser.add_argument("--study", choices=["exo-nilc"], default="exo-nilc")
        parser.add_argument("--study-dir", type=Path, default=Path("out/exo-nilc"),
                            help="a study run to compare with (default out/exo-nilc; co-simulated if absent)")
        parser.add_argument("--out", type=output_directory, default=Path("out/convergence"), help="output directory")

    def config_from_args(self, args):
        if args.config is not None:
            from studies.ilc_report import load_config

            return load_config(args.config)
        from studies.exo_nilc import StudyConfig

        return StudyConfig()

    def run(self, config, args):
        if args.config is not None:
            from studies.ilc_report import run_report

            return run_report(config.path, args.out)
        from studies.convergence_report import analyse_study, write_report

        return write_report(analyse_study(config, args.study_dir), args.out)

    def print_summary(self, summary, args):
        if args.config is not None:
            d = summary["design"]
            from studies.ilc_report import NORM_OPTIMAL_VERDICT

            print(f"{summary['plant']}, {summary['law']}: {d.get('verdict', NORM_OPTIMAL_VERDICT)}")
            print(f"  suggested: {summary['suggestion']}")
            for k, (p, c) in enumerate(zip(summary["predicted_error_norm"], summary["cosimulated_error_norm"])):
                print(f"  iteration {k + 1:2d}: ||e|| predicted {p:.4g}, co-simulated {c:.4g}")
            print(f"wrote {args.out / 'report.html'} and summary.json")
            return 0
        for kind, joints in summary["laws"].items():
            print(f"{kind}:")
            for j in joints:
                print(f"  joint {j['joint']}: {j['verdict']}")
        print(f"wrote {args.out / 'report.html'} and summary.json (analysis {summary['analysis_time_s']:.1f} s)")
        return 0


class Console(Command):
    name = "console"
    help = "the therapist console: watch and steer a training section live in a browser"
    description = ("Serves a web page (its URL is printed) from which to pick a virtual patient "
                   "(R1-R4) and a controller, start, pause, resume and stop a study B training "
                   "section and watch it at the pace a patient would do it: hand path, speed, "
                   "commanded and applied resistance, impedance estimates and trigger decisions, "
                   "cycle count and per-reach scores, the safety state; change the resistance "
                   "while it runs. Finished sections are saved under --out. --replay DIR shows "
                   "finished results (a programme's Table 3 and sections, or console sections) at "
                   "/replay. Binds to 127.0.0.1 unless --host says otherwise; Ctrl-C stops.")

    def add_arguments(self, parser):
        parser.add_argument("--port", type=int, default=5006, help="port (0: a free one; default 5006)")
        parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
        parser.add_argument("--out", type=output_directory, default=Path("out/console"),
                            help="where finished sections are saved (default out/console)")
        parser.add_argument("--replay", type=Path, default=None, metavar="DIR",
                            help="results to show at /replay (default: --out)")
        parser.add_argument("--realtime", type=positive_float, default=1.0,
                            help="pace: 1 = real time (default), 10 = ten times faster")

    def config_from_args(self, args):
        if not 0 <= args.port <= 65535:
            raise UsageError(f"--port must lie in 0..65535, not {args.port}")
        if args.replay is not None and not args.replay.is_dir():
            raise UsageError(f"--replay {args.replay}: not a directory")
        return args

    def run(self, config, args):
        from studies.console.server import serve

        return {"exit": serve(args.host, args.port, args.out, args.replay, args.realtime)}

    def print_summary(self, summary, args):
        return summary["exit"]


EXO_NILC, WAM_SECTION, WAM_PROGRAMME, WAM_SENSITIVITY = ExoNilc(), WamSection(), WamProgramme(), WamSensitivity()
CALIBRATE, CHECK_GAINS, REPORT, CONSOLE = Calibrate(), CheckGains(), Report(), Console()
