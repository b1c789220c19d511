"""Study A: nonlinear ILC versus PID-type ILC on the 5-DOF exoskeleton under patient spasm.

The paper's setup (SPEC study A, seeds/000): desired trajectory
q_dj(t) = 1/(2j) + 1/4 sum_k j/(jk+1) sin(k w t + pi j/(2k)), gains K_p = diag(10,20,10,10,10),
K_i = diag(5,2.4,3,4,3), K_d = diag(3,4,3,5,4), alpha = 0.7, beta = 1, delta = 0.01, spasm on
joint 1 from T0 = 10 s with b_1 = 1 - exp(-(t - T0)/10), 20 iterations, trials of 20 s at 1 ms.

It runs as a user would: the arm and the patient are separate FMUs (our exporter's), coupled
by the master; the controller sees the measured angle only (velocity from a filtered
differentiator) and drives the arm through a safety supervisor (torque limits, limit switches).

    rehab-cosim study exo-nilc [--iterations N] [--start paper|aligned|both] [--duration S]
                               [--spasm slow|sudden|none] [--out DIR]
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from controllers import NILC, PIDILC, SafetySupervisor, Saturation, VelocityEstimator
from controllers.norm_optimal import NormOptimalILC
from cosim.atomic import write_atomic
from cosim.blocks import Table
from cosim.export import build
from cosim.fmu_tools import joint_limits, start_values
from cosim.interrupt import deferred
from cosim.lockstep import Lockstep
from cosim.parallel import run_parallel
from cosim.master import CosimulationError, Master, Wiring, trial_steps
from cosim.plant import Plant, PortMap

from .exo_nilc_result import summary_with_schema, write_traces

__all__ = ["StudyConfig", "desired_trajectory", "initial_state", "learning_law", "velocity_estimator",
           "run_controller", "run_study"]

N = 5
SPASM_SIGMA = {"slow": 0.1, "sudden": 50.0}
SELECTED_ITERATIONS = (1, 2, 5, 10, 20)


@dataclass
class StudyConfig:
    iterations: int = 20
    duration: float = 20.0
    step: float = 1e-3
    start: str = "aligned"
    spasm: str = "slow"
    kp: list = field(default_factory=lambda: [10, 20, 10, 10, 10])
    ki: list = field(default_factory=lambda: [5, 2.4, 3, 4, 3])
    kd: list = field(default_factory=lambda: [3, 4, 3, 5, 4])
    alpha: float = 0.7
    beta: float = 1.0
    delta: float = 0.01
    T0: float = 10.0
    omega: float = 1.0
    cutoff_hz: float = 30.0
    u_max: float = 100.0
    drive_inertia: float = 0.05
    q_filter_hz: float | None = None
    form: str = "current"
    learn_from: str = "applied"
    """"applied": learn from the torque the arm received (after the safety supervisor's
    clipping and limit-switch cuts); "command": from the law's own output."""
    fmi_version: int = 2
    fmu_dir: str | None = None
    controllers: list = field(default_factory=lambda: ["nilc", "ilc"])
    """Which laws run: "nilc", "ilc" (the paper's two) and "norm-optimal" (designed here)."""
    norm_optimal_s: list = field(default_factory=lambda: [1e-4, 2e-4, 3e-4, 3e-4, 3e-4])
    """Norm-optimal input-change weight S per joint (Q = 1 per joint; rad and N m): smaller
    learns faster and trusts the model more (docs/study_a.md)."""

    def __post_init__(self):
        """Refuse what cannot run, before anything is built (ValueError naming the field)."""
        trial_steps(self.duration, self.step)  # (a WiringError, a ValueError, for the rest)
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1, not {self.iterations}")
        if not (math.isfinite(self.drive_inertia) and self.drive_inertia >= 0):
            raise ValueError(f"drive-inertia must be a finite number >= 0, not {self.drive_inertia}")
        for name in ("u_max", "cutoff_hz", "omega"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name.replace('_', '-')} must be a finite number > 0, not {getattr(self, name)}")
        nyquist = 0.5 / self.step
        if self.q_filter_hz is not None and not 0 < self.q_filter_hz < nyquist:
            raise ValueError(f"the Q-filter cut-off (--q-filter) must lie between 0 and {nyquist:g} Hz "
                             f"(half the sampling rate), not {self.q_filter_hz:g}")


def desired_trajectory(t, omega: float = 1.0):
    """q_d(t) and its rate, arrays of shape (len(t), 5)."""
    t = np.atleast_1d(np.asarray(t, float))[:, None]
    j = np.arange(1, N + 1)[None, :]
    q = 1 / (2 * j) + 0 * t
    qd = 0 * q
    for k in (1, 2, 3):
        phase = k * omega * t + np.pi * j / (2 * k)
        q = q + 0.25 * j / (j * k + 1) * np.sin(phase)
        qd = qd + 0.25 * j / (j * k + 1) * k * omega * np.cos(phase)
    return q, qd


def initial_state(config: StudyConfig) -> tuple[np.ndarray, np.ndarray]:
    """The arm's q(0), q'(0): on the trajectory ("aligned", Assumption 1) or the paper's
    q0 = 0, q0' = 2 pi."""
    if config.start == "paper":
        return np.zeros(N), np.full(N, 2 * np.pi)
    if config.start != "aligned":
        raise ValueError(f"start must be 'paper' or 'aligned', not {config.start!r}")
    q0, qd0 = desired_trajectory(0.0, config.omega)
    return q0.ravel(), qd0.ravel()


def _plants(config: StudyConfig):
    paths = {m: build(m, config.fmi_version, config.fmu_dir).path for m in ("Exoskeleton5DOF", "PatientLimb5")}
    arm_ports = PortMap.from_toml(paths["Exoskeleton5DOF"].with_suffix(".toml"))
    q0, qd0 = initial_state(config)
    # the initial state as parameters (the FMU starts its states from them), which any
    # master can set; an output's start value is not (libcosim ignores it, for one)
    arm_ports.parameters.update({f"q_start[{i + 1}]": float(np.ravel(q0)[i]) for i in range(N)})
    arm_ports.parameters.update({f"qd_start[{i + 1}]": float(np.ravel(qd0)[i]) for i in range(N)})
    arm_ports.parameters.update({f"J_drive[{i + 1}]": config.drive_inertia for i in range(N)})
    patient_ports = PortMap.from_toml(paths["PatientLimb5"].with_suffix(".toml"))
    patient_ports.parameters["spasm.T0"] = config.T0
    if config.spasm == "none":
        patient_ports.parameters["spasm.amplitude[1]"] = 0.0
    elif config.spasm in SPASM_SIGMA:
        patient_ports.parameters["spasm.sigma[1]"] = SPASM_SIGMA[config.spasm]
    else:
        raise ValueError(f"spasm must be slow, sudden or none, not {config.spasm!r}")
    arm = Plant(paths["Exoskeleton5DOF"], arm_ports, name="arm", tolerance=1e-8)
    return arm, Plant(paths["PatientLimb5"], patient_ports, name="patient"), paths


@dataclass(frozen=True)
class StudyRig:
    """One law's closed loop, built: the wiring, the safety supervisor (its events and
    clipping count are read after each trial) and the desired trajectory per sample."""

    wiring: Wiring
    safety: SafetySupervisor
    q_d: np.ndarray


def _wiring(config: StudyConfig, controller, arm: Plant, patient: Plant, q_min, q_max) -> StudyRig:
    h = config.step
    times = np.arange(0.0, config.duration + h / 2, h)
    q_d, qd_d = desired_trajectory(times, config.omega)
    w = Wiring()
    w.add("arm", arm)
    w.add("patient", patient)
    w.add("ref", Table(times, q_d, h))
    w.add("ref_rate", Table(times, qd_d, h))
    w.add("velocity", velocity_estimator(config))
    w.add("ilc", controller)
    supervisor = w.add("safety", SafetySupervisor(q_min, q_max, config.u_max, h))
    for src, dst in (("ref.y", "ilc.q_d"), ("ref_rate.y", "ilc.qd_d"), ("arm.q", "ilc.q"),
                     ("arm.q", "velocity.q"), ("velocity.qd", "ilc.qd"), ("ilc.u", "safety.u"),
                     ("arm.q", "safety.q"), ("safety.u", "arm.u"), ("arm.q", "patient.q"),
                     ("arm.qd", "patient.qd"), ("patient.tau", "arm.tau_ext")):
        w.connect(src, dst)
    return StudyRig(w, supervisor, q_d)


CONTROLLERS = ("nilc", "ilc", "norm-optimal")


def learning_law(config: StudyConfig, kind: str):
    """The study's learning block: 'nilc' (eq. 10), 'ilc' (its linear counterpart) or
    'norm-optimal' (the PID-type law's feedback plus a norm-optimal feed-forward designed
    from the arm linearised along the desired trajectory)."""
    args = (config.kp, config.ki, config.kd, config.step, config.duration)
    options = {"form": config.form, "q_filter_hz": config.q_filter_hz}
    if kind == "nilc":
        return NILC(*args, saturation=Saturation(config.alpha, config.beta, config.delta), **options)
    if kind == "ilc":
        return PIDILC(*args, **options)
    if kind == "norm-optimal":
        return NormOptimalILC(*args, design=norm_optimal_design(config))
    raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, not {kind!r}")


def mean_posture(config: StudyConfig) -> np.ndarray:
    """The mean of q_d over a period of its slowest harmonic (the convergence report's
    operating point)."""
    return desired_trajectory(np.linspace(0, 2 * np.pi / config.omega, 2001), config.omega)[0].mean(axis=0)


def norm_optimal_design(config: StudyConfig):
    """The norm-optimal design for study A: the closed loop of the PID-type law's feedback
    around the arm, linearised along q_d (LTV), Q = 1 and S = ``norm_optimal_s`` per joint."""
    from cosim.analysis.norm_optimal import design

    from .exo_linear import closed_loop_along

    samples = int(round(config.duration / config.step)) + 1
    q, qd = desired_trajectory(config.step * np.arange(samples + 1), config.omega)
    model = closed_loop_along(config, learning_law(config, "ilc"), velocity_estimator(config), q, qd)
    return design(model, samples, Q=1.0, S=np.diag(config.norm_optimal_s), dt=config.step)


def velocity_estimator(config: StudyConfig) -> VelocityEstimator:
    return VelocityEstimator(N, config.step, config.cutoff_hz, initial_state(config)[1])


def run_controller(config: StudyConfig, kind: str, progress=None) -> dict:
    """All iterations of one controller ('nilc', 'ilc' or 'norm-optimal'): metrics and
    selected traces."""
    return run_controllers(config, [kind], progress)[kind]


def run_controllers(config: StudyConfig, kinds: list[str], progress=None) -> dict[str, dict]:
    """All iterations of several controllers at one start, their trials in the masters' native
    loops one after the other, or else stepped together (cosim.lockstep; each computes what
    it would alone): {kind: metrics and traces}.
    ``progress(kind, iteration)`` after each finished iteration of each."""
    if config.learn_from not in ("applied", "command"):
        raise ValueError(f"learn_from must be 'applied' or 'command', not {config.learn_from!r}")
    controllers = {kind: learning_law(config, kind) for kind in kinds}
    runs = {kind: {"rms_error": [], "max_error": [], "limit_events": [], "saturated_samples": [],
                   "traces": {}, "interrupted": False} for kind in kinds}
    masters = []
    try:
        supervisors = {}
        for kind, controller in controllers.items():
            arm, patient, paths = _plants(config)
            q_min, q_max = joint_limits(start_values(paths["Exoskeleton5DOF"]), N)
            rig = _wiring(config, controller, arm, patient, q_min, q_max)
            supervisors[kind], q_d = rig.safety, rig.q_d
            masters.append(Master(rig.wiring, config.step, record=["arm.q", "safety.u"], progress=False,
                                  keep_trials=False))
        lockstep = Lockstep(masters) if len(masters) > 1 and not all(m.runs_natively for m in masters) else None
        active = dict(zip(kinds, masters))
        for iteration in range(1, config.iterations + 1):
            if lockstep is not None and len(active) < len(lockstep.masters):
                lockstep = None  # (a law has failed: the lockstep steps all of them; the others go on alone)
            results = _trial(config, active, lockstep, runs, iteration)
            for kind in [k for k in active if k not in results]:
                del active[kind]
            for kind, result in list(results.items()):
                try:
                    _learn(config, controllers[kind], result, iteration)
                except CosimulationError as exc:
                    _failed(runs[kind], iteration, exc)
                    del results[kind], active[kind]
            with deferred():  # an iteration is recorded whole or not at all
                for kind, result in results.items():
                    _record(runs[kind], config, supervisors[kind], q_d, result, iteration)
            if progress:
                for kind in results:
                    progress(kind, iteration)
            if not active:
                break
    except KeyboardInterrupt:
        for run in runs.values():
            run["interrupted"] = True
    finally:
        for master in masters:
            master.close()
    for kind, out in runs.items():
        _finish(config, kind, controllers[kind], out)
    return runs


def _trial(config: StudyConfig, active: dict, lockstep, runs: dict, iteration: int) -> dict:
    """One trial of each active law: {kind: result} of those that finished. A law whose
    trial failed is marked so in its run (``runs[kind]["failed"]``) and left out; when one
    fails in ``lockstep``, the others' trial is run again without it, each alone."""
    if lockstep is not None:
        try:
            return dict(zip(active, lockstep.run_trial(config.duration)))
        except CosimulationError as exc:
            instance = getattr(exc, "instance", None)
            failed = list(active) if instance is None else [list(active)[instance]]
            for kind in failed:
                _failed(runs[kind], iteration, exc)
            return _trial(config, {k: m for k, m in active.items() if k not in failed}, None, runs, iteration)
    results = {}
    for kind, master in active.items():
        try:
            results[kind] = master.run_trial(config.duration)
        except CosimulationError as exc:
            _failed(runs[kind], iteration, exc)
    return results


def _failed(run: dict, iteration: int, exc: CosimulationError) -> None:
    run["failed"] = {"iteration": iteration, "time_s": exc.time, "component": exc.component,
                     "variable": exc.variable, "message": str(exc)}


def _learn(config: StudyConfig, controller, result, iteration: int) -> None:
    """Hand the law the torque the arm received (``learn_from="applied"``)."""
    if "terminated" in result.metadata:  # a swapped-in plant may end a trial early
        stop = result.metadata["terminated"]
        raise CosimulationError(f"iteration {iteration} ended early at t = {stop['time']:g} "
                                f"({stop['reason']}); learning needs whole trials",
                                stop["plant"], "", stop["time"])
    if config.learn_from == "applied":
        controller.use_applied_input(result["safety.u"])


def _record(out: dict, config: StudyConfig, supervisor, q_d, result, iteration: int) -> None:
    error = q_d - result["arm.q"]
    out["rms_error"].append(np.sqrt(np.mean(error ** 2, axis=0)).tolist())
    out["max_error"].append(np.max(np.abs(error), axis=0).tolist())
    out["limit_events"] += [{"iteration": iteration, **e} for e in supervisor.events]
    out["saturated_samples"].append(supervisor.saturated)
    if iteration in SELECTED_ITERATIONS or iteration == config.iterations:
        out["traces"][iteration] = {"error": error, "q": result["arm.q"], "u": result["safety.u"]}


def _finish(config: StudyConfig, kind: str, controller, out: dict) -> None:
    """The norm-optimal design's forecast; time, q_d and monotonicity."""
    if kind == "norm-optimal" and 1 in out["traces"]:  # the design's own forecast, from trial 1
        samples = len(out["traces"][1]["error"])
        out["predicted_error_norm"] = controller.design.predict(
            out["traces"][1]["error"], len(out["rms_error"])).tolist()
        out["cosimulated_error_norm"] = [float(np.sqrt(np.sum(np.square(r)) * samples))
                                         for r in out["rms_error"]]
    out["time"] = np.arange(0.0, config.duration + config.step / 2, config.step)
    out["q_d"] = desired_trajectory(out["time"], config.omega)[0]
    rms = np.array(out["rms_error"])
    out["monotonic"] = [bool(np.all(np.diff(rms[:, j]) <= 1e-12 * rms[0, j])) for j in range(N)] if len(rms) else []


def export_ssp(config: StudyConfig, path: str | Path, kind: str = "nilc") -> Path:
    """The closed loop of the first trial (FMUs, blocks, connections, step) as an SSP, stepped
    Jacobi, as other masters step it (the study itself runs Gauss-Seidel)."""
    from cosim.ssp import save

    arm, patient, paths = _plants(config)
    q_min, q_max = joint_limits(start_values(paths["Exoskeleton5DOF"]), N)
    wiring = _wiring(config, learning_law(config, kind), arm, patient, q_min, q_max).wiring
    return save(wiring, path, config.step, config.duration, algorithm="jacobi",
                name=f"exo_nilc_{kind}_{config.start}")


def run_study(config: StudyConfig, progress=None) -> dict:
    """The configured controllers for one start, until done or interrupted: {kind: run}."""
    return run_controllers(config, config.controllers, progress)


def _summary(config: StudyConfig, runs: dict, wall_time: float) -> dict:
    summary = {
        "start": config.start,
        "spasm": config.spasm,
        "config": asdict(config),
        "controllers": {k: {key: r[key] for key in ("rms_error", "max_error", "monotonic",
                                                    "saturated_samples", "predicted_error_norm",
                                                    "cosimulated_error_norm", "failed") if key in r}
                        for k, r in runs.items()},
        "limit_events": [{"controller": k, **e} for k, r in runs.items() for e in r["limit_events"]],
        "interrupted": any(r["interrupted"] for r in runs.values()),
        "failures": [{"controller": k, "start": config.start, **r["failed"]} for k, r in runs.items()
                     if "failed" in r],
    }
    if all(k in runs and runs[k]["rms_error"] for k in ("nilc", "ilc")):
        nilc, ilc = (np.array(runs[k]["rms_error"][-1]) for k in ("nilc", "ilc"))
        summary["final_rms_ratio_nilc_over_ilc"] = (nilc / ilc).tolist()
        summary["error_reduction_first_to_last"] = {
            k: (np.array(runs[k]["rms_error"][-1]) / np.array(runs[k]["rms_error"][0])).tolist()
            for k in ("nilc", "ilc")}
    summary["wall_time_s"] = wall_time
    return summary


def _save_traces(runs: dict, out_dir: Path, config: StudyConfig) -> str:
    """Error traces of the selected iterations, for the convergence report (npz)."""
    return write_traces(out_dir, config.start, runs)


def _timed_study(config: StudyConfig, report) -> tuple[dict, float]:
    """run_study and its wall time; ``report((kind, iteration))`` after each iteration."""
    started = time.perf_counter()
    runs = run_study(config, lambda kind, iteration: report((kind, iteration)))
    return runs, time.perf_counter() - started


def main(config: StudyConfig, starts: list[str], out_dir: str | Path, workers: int = 2) -> dict:
    """Run the study for each start with a progress bar; write summary.json, traces, figures.
    With ``workers`` > 1 the starts run in processes of their own (cosim.parallel), each
    start's controllers one after the other in their native loops (cosim.native_loop).

    Ctrl-C (or SIGTERM) stops it: the finished iterations are written, with
    ``"interrupted": true``; if none had finished, nothing is written and KeyboardInterrupt
    propagates."""
    from dataclasses import replace

    from tqdm import tqdm

    from .exo_nilc_figures import write_figures

    out_dir = Path(out_dir)
    total = len(starts) * len(config.controllers) * config.iterations
    finished = {}  # start -> (config, runs, summary)
    lost = []  # the failures of the starts of which no iteration finished
    wall = time.perf_counter()
    configs = [replace(config, start=start) for start in starts]
    with tqdm(total=total, unit="trial", desc="study A", disable=None) as bar:
        def progress(start, kind, iteration):
            bar.set_postfix_str(f"{kind} iteration {iteration}", refresh=False)
            bar.update(1)
            if bar.disable:  # (no terminal: a line a trial, for logs and for whoever waits on it)
                print(f"study A: {start} start, {kind} iteration {iteration} of {config.iterations} "
                      "finished", file=sys.stderr, flush=True)

        if workers > 1 and len(starts) > 1:  # the starts in processes of their own
            timed, _ = run_parallel(_timed_study, [(cfg,) for cfg in configs], workers,
                                    lambda index, event: progress(starts[index], *event), keep_going=True)
        else:
            timed = []
            for cfg in configs:
                timed.append(_timed_study(cfg, lambda event: progress(cfg.start, *event)))
                if any(r["interrupted"] for r in timed[-1][0].values()):
                    break
        for cfg, outcome in zip(configs, timed):
            if isinstance(outcome, BaseException):  # the start's worker died, or set-up failed
                lost.append({"start": cfg.start, "message": f"{type(outcome).__name__}: {outcome}"})
                continue
            runs, seconds = outcome if outcome is not None else ({}, 0.0)
            if any(r["rms_error"] for r in runs.values()):
                finished[cfg.start] = (cfg, runs, _summary(cfg, runs, seconds))
            else:
                lost += [{"start": cfg.start, "controller": k, **r["failed"]} for k, r in runs.items()
                         if "failed" in r]
    if not finished:
        if lost:
            raise StudyFailed(lost)
        raise KeyboardInterrupt("no iteration had finished")
    with deferred(raise_after=False) as stopped:  # traces and summary belong together
        for cfg, runs, s in finished.values():
            s["traces"] = _save_traces(runs, out_dir, cfg)
        summary = _combined(finished, starts, time.perf_counter() - wall, {f["start"] for f in lost})
    try:
        if stopped:
            raise KeyboardInterrupt
        for cfg, runs, s in finished.values():
            s["figures"] = write_figures(runs, out_dir, cfg)
    except KeyboardInterrupt:  # the figures are left unfinished, the summary says so
        summary["interrupted"] = True
        summary["figures_incomplete"] = True
    summary = summary_with_schema(summary)  # (after the figures: a start's summary names them)
    failures = lost + [f for _, _, s in finished.values() for f in s["failures"]]
    if failures:
        summary["failures"] = failures
    with deferred(raise_after=False):  # everything is finished: written whatever arrives
        write_atomic(out_dir / "summary.json", json.dumps(summary, indent=1))
    return summary


def describe_failures(failures: list[dict]) -> str:
    """One line per failed law or start."""
    return "\n".join(f"{f.get('controller', 'every law')} from the {f['start']} start"
                     + (f" failed in iteration {f['iteration']}" if "iteration" in f else " failed")
                     + f": {f['message']}" for f in failures)


class StudyFailed(CosimulationError):
    """Every law failed before any iteration finished (nothing is written)."""

    def __init__(self, failures: list[dict]):
        self.failures = failures
        super().__init__(describe_failures(failures) + "\nno iteration had finished: nothing was written", "")

    def __reduce__(self):
        return type(self), (self.failures,)


def _combined(finished: dict, starts: list[str], wall_time: float, failed: set[str]) -> dict:
    """The one start's summary, or {"starts": {...}} for several."""
    summaries = {start: s for start, (_, _, s) in finished.items()}
    if len(starts) == 1:
        return summaries[starts[0]]
    missing = set(starts) - set(summaries) - failed
    return {"starts": summaries, "wall_time_s": wall_time,
            "interrupted": bool(missing) or any(s["interrupted"] for s in summaries.values())}
