"""Study B, the 16-week programme for one virtual patient under one controller.

Protocol (SPEC study B): a training day every other day, 2 sections a day, 15 cycles a
section; pre and post assessment (studies.wam_assessment). The first section's resistance
is 60 % of the best of 10 maximal tests (10 noise seeds). Then either

- ``hierarchical``: the upper level (eq. 1) sets each section's base resistance from the
  last two sections' mean speed and overcome resistance, the lower level (eqs. 5-7) adds the
  impedance-triggered resistance inside the section; or
- ``constant``: the first section's resistance throughout (the practice the paper improves on).

Between days the patient adapts (studies.wam_training); within a day, the second section
starts with the first one's fatigue, recovered over a ``REST_S`` rest. The pre assessment and
the maximal tests are the patient's, shared by both controllers (``<out>/<patient>/``); every
section is written to ``<out>/<patient>/<controller>/section_NNN.json`` (atomically) with
everything needed to resume, so an interrupted run continues after the last finished section.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from controllers.fuzzy import upper_supervisor
from controllers.progressive import ProgressiveResistance, first_section_resistance
from cosim.atomic import read_json, write_atomic

from .wam_assessment import assess
from .wam_calibration import busso_adaptation, load_calibration
from .wam_programme_report import write_report
from .wam_protocol import CYCLES, FIRST_FRACTION, MAX_TESTS, REST_S, SECTIONS_PER_DAY, training_days
from .wam_section import SectionConfig, _arm, maximal_resistance, mean_resistance_overcome, run_section
from .wam_readings import Readings
from .wam_training import TrainingState

__all__ = ["CONTROLLERS", "CYCLES", "SECTIONS_PER_DAY", "ProgrammeConfig", "training_days", "patient_baseline",
           "run_programme"]

CONTROLLERS = ("hierarchical", "constant")
MAX_BARS = 8
"""More programmes than this share one progress bar."""


@dataclass
class ProgrammeConfig:
    patient: str
    controller: str = "hierarchical"
    weeks: int = 16
    out_dir: str = "out/wam-programme"
    fmu_dir: str | None = None
    max_tests: int = MAX_TESTS
    """Maximal tests before the first section (the paper's 10)."""
    max_sections: int | None = None
    """Stop after this many sections (for tests and benchmarks); None runs the protocol."""
    readings: Readings = field(default_factory=Readings)
    """The open readings (studies.wam_readings); only those that matter to the controller are kept."""

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, not {self.controller!r}")
        if self.weeks < 1:
            raise ValueError("weeks must be >= 1")
        self.readings = self.readings.for_controller(self.controller)

    @property
    def directory(self) -> Path:
        """``<out>/<patient>/<controller>``, with ``+<readings>`` if any is not the default."""
        tag = self.readings.tag()
        return Path(self.out_dir) / self.patient / (f"{self.controller}+{tag}" if tag else self.controller)

    def sections(self) -> list[tuple[int, int]]:
        """(day, section of the day) of every training section."""
        every = [(d, k) for d in training_days(self.weeks) for k in range(SECTIONS_PER_DAY)]
        return every[:self.max_sections] if self.max_sections else every


def _cached(path: Path, compute):
    if path.exists():
        return read_json(path)
    value = compute()
    write_atomic(path, json.dumps(value, indent=1))
    return value


def _first_resistance(preset, arm, fmu_dir: str | None, count: int) -> dict:
    """60 % of the best of ``count`` maximal tests; the tests differ by the motor-noise seed."""
    rng = np.random.default_rng(7)
    tests = []
    for _ in range(count):
        phases = {f"noise_phase[{k + 1}]": float(rng.uniform(0, 2 * np.pi)) for k in range(4)}
        config = SectionConfig(patient=preset.name, preset=preset, patient_overrides=phases, fmu_dir=fmu_dir)
        tests.append(maximal_resistance(config, tolerance=0.5, arm=arm)["max_resistance_N"])
    return {"max_tests_N": tests, "fraction": FIRST_FRACTION,
            "f_first_N": first_section_resistance(tests, FIRST_FRACTION)}


def _recovery_rate(fmu_dir: str | None) -> float:
    """The VirtualPatient's fatigue recovery rate (1/s), from its FMU."""
    from cosim.export import build
    from cosim.fmu_tools import start_values

    return start_values(build("VirtualPatient", 2, fmu_dir).path)["recovery_rate"]


def _section_means(reaches: list[dict], fbar_res: str = "moving") -> tuple[float, float]:
    """Mean speed (cm/s) over all reaches of the section, and the resistance it overcame (N,
    :func:`studies.wam_section.mean_resistance_overcome` by the ``fbar_res`` reading)."""
    return (100 * float(np.mean([r["mean_speed_m_s"] for r in reaches])),
            mean_resistance_overcome(reaches, fbar_res))


def training_state(calibration, model: str) -> TrainingState:
    """The patient before training under the ``model`` reading of adaptation."""
    pre, adaptation = calibration
    return TrainingState(pre, busso_adaptation(adaptation) if model == "busso" else adaptation, model=model)


def patient_baseline(config: ProgrammeConfig, calibration) -> dict:
    """The pre assessment and the maximal tests before the first section: one patient's,
    shared by its programmes under every controller, cached in ``<out>/<patient>/``."""
    directory = Path(config.out_dir) / config.patient
    directory.mkdir(parents=True, exist_ok=True)
    pre_state, arm = calibration[0], _arm()
    pre = _cached(directory / "pre.json", lambda: assess(pre_state, arm, config.fmu_dir, keep_traces=True))
    first = _cached(directory / "first_section.json",
                    lambda: _first_resistance(pre_state, arm, config.fmu_dir, config.max_tests))
    return {"pre": pre, "first_section": first}


def run_programme(config: ProgrammeConfig, calibration, baseline: dict | None = None) -> dict:
    """Run (or resume) the programme; returns pre, first-section and post results and the
    per-section records. ``calibration`` = (pre-training preset, Adaptation); ``baseline``
    from :func:`patient_baseline` (computed here if not given)."""
    directory = config.directory
    directory.mkdir(parents=True, exist_ok=True)
    arm = _arm()
    state = training_state(calibration, config.readings.training)
    baseline = baseline or patient_baseline(config, calibration)
    pre, first = baseline["pre"], baseline["first_section"]
    upper = ProgressiveResistance(upper_supervisor(), first["f_first_N"], accumulate=config.readings.eq1 == "accumulated")
    u_v, fatigue, records, run_here = 0.0, 0.0, [], 0
    recovery = np.exp(-_recovery_rate(config.fmu_dir) * REST_S)
    for index, (day, k) in enumerate(config.sections()):
        path = directory / f"section_{index + 1:03d}.json"
        if path.exists():
            record = read_json(path)
        else:
            record = _run_section(config, state, upper, first["f_first_N"], (day, k), u_v,
                                  fatigue * recovery if k else 0.0, arm)
            record.update(index=index + 1, day=day, section_of_day=k + 1)
            write_atomic(path, json.dumps(record, indent=1))
            run_here += 1
        state.restore(record["training_state"])
        upper.f_ini, upper.u_f = record["upper"]["f_ini"], record["upper"]["u_f"]
        upper.history = list(record["upper"]["history"])
        u_v, fatigue = record["u_v"], record["fatigue_end"]
        records.append(record)
    post_day = 7 * config.weeks
    post = _cached(directory / f"post_after_{len(records):03d}_sections.json",
                   lambda: assess(state.preset(post_day), arm, config.fmu_dir, keep_traces=True))
    return {"patient": config.patient, "controller": config.controller, "weeks": config.weeks,
            "readings": asdict(config.readings), "pre": pre, "first_section": first, "post": post, "sections": records,
            "sections_run": run_here, "strength_post_model_N": state.strength(post_day),
            "strength_gain_post_N": {"weeks 1-2": state.contribution(post_day, until=13),
                                     "after week 2": state.contribution(post_day, since=14)}}


def _run_section(config, state, upper, f_first, when, u_v, fatigue, arm) -> dict:
    day, _ = when
    preset = state.preset(day)
    resistance = upper.f_ini if config.controller == "hierarchical" else f_first
    controller = "triggered" if config.controller == "hierarchical" else "constant"
    readings = config.readings
    section = SectionConfig(patient=config.patient, preset=preset, resistance=round(resistance, 3),
                            cycles=CYCLES, controller=controller, u_v=u_v, fatigue_start=fatigue,
                            trigger_rule=readings.trigger_rule, trigger_reference=readings.trigger_reference,
                            fmu_dir=config.fmu_dir)
    summary = run_section(section, arm=arm)
    reaches = [r for c in summary["cycles"] for r in c["reaches"]]
    state.record(day, [(r["mean_resistance_N"] / preset.F_max, r["completed"]) for r in reaches])
    vbar, fbar = _section_means(reaches, readings.fbar_res)
    if config.controller == "hierarchical":
        upper.end_of_section(vbar, fbar)
    else:
        upper.history.append({"f_ini": resistance, "vbar_cm_s": vbar, "fbar_res_N": fbar})
    trigger = summary.get("trigger", {"events": [], "u_v": u_v, "f_trig": 0.0})
    scores = [r["S_m"] for r in reaches if r["S_m"] is not None]
    return {"patient_state": preset.describe(), "resistance_N": resistance,
            "completed_cycles": summary["completed_cycles"], "vbar_cm_s": vbar, "fbar_res_N": fbar,
            "mean_impedance": summary["mean_impedance_while_moving"], "fatigue_end": summary["fatigue_end"],
            "trigger_events": trigger["events"], "u_v": trigger["u_v"], "f_trig_end": trigger["f_trig"],
            "S_m_mean": float(np.mean(scores)) if scores else None,
            "training_state": state.to_dict(),
            "upper": {"f_ini": upper.f_ini, "u_f": upper.u_f, "history": list(upper.history)}}


def _timed(function, *args) -> dict:
    """``function(*args)`` on a Dask worker (which loads the FMUs itself), with its wall time.
    BLAS runs on one thread: the workers are the parallelism (cosim.parallel says why)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    wall = time.perf_counter()
    result = function(*args)
    result["wall_time_s"] = time.perf_counter() - wall
    return result


def _connect(scheduler: str | None, workers: int):
    """A Dask client to ``scheduler``, or to a new local cluster (returned too, to close).
    The local cluster (scheduler, workers, dashboard) listens on loopback only: its dashboard
    has no login."""
    from dask.distributed import Client, LocalCluster

    cluster = None if scheduler else LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                  host="127.0.0.1", dashboard_address="127.0.0.1:0")
    try:
        return Client(scheduler or cluster), cluster
    except (OSError, ValueError, TypeError) as exc:  # a time-out; an address it cannot parse
        if cluster is not None:
            cluster.close()
        raise ConnectionError(f"no Dask scheduler answered at {scheduler}: {exc}; start one with "
                              "`dask scheduler` (and `dask worker ADDRESS` on each machine), or leave "
                              "out --scheduler for a local cluster") from exc


def _run_on_dask(client, configs: list[ProgrammeConfig], calibration: dict) -> tuple[list[dict], dict]:
    """Run one baseline task per patient, then one programme task per config; follow them
    with a progress bar each. Returns the programme results in ``configs`` order and the
    baselines' wall times.

    A programme reads its patient's baseline from the files the baseline task cached
    (``out_dir`` is shared with the workers, as the section files are): handed the baseline
    future instead, Dask would send each programme to the worker holding it and run them
    in that order, not in ``configs``'. Free of dependencies they start in ``configs`` order."""
    from tqdm import tqdm

    any_config = {c.patient: c for c in configs}  # a baseline depends on the patient only
    baselines = {p: client.submit(_timed, patient_baseline, c, calibration[p], pure=False)
                 for p, c in any_config.items()}
    baseline_wall = {p: f.result()["wall_time_s"] for p, f in baselines.items()}  # waits; raises a worker's exception
    futures = [client.submit(_timed, run_programme, c, calibration[c.patient], pure=False) for c in configs]
    # a bar per programme, or one for all of them when there are many (a sweep of readings)
    groups = [[c] for c in configs] if len(configs) <= MAX_BARS else [configs]
    names = [f"{g[0].patient} {g[0].directory.name}" if len(g) == 1 else f"{len(g)} programmes" for g in groups]
    bars = [tqdm(total=sum(len(c.sections()) for c in g), desc=n, unit="section", position=i, disable=None)
            for i, (g, n) in enumerate(zip(groups, names))]

    def show_progress():  # from the section files on disk
        for bar, group, name in zip(bars, groups, names):
            finished = sum(min(len(list(c.directory.glob("section_*.json"))), len(c.sections())) for c in group)
            if bar.disable and finished != bar.n:  # not a terminal: one line per section
                print(f"{name}: {finished}/{bar.total} sections", flush=True)
            bar.n = finished
            bar.refresh()

    try:
        while not all(f.done() for f in futures):
            show_progress()
            for f in futures:
                if f.status == "error":
                    f.result()  # raises the worker's exception here
            time.sleep(1.0)
        show_progress()
    finally:
        for bar in bars:
            bar.close()
    return [f.result() for f in futures], baseline_wall


def run_programmes(configs: list[ProgrammeConfig], calibration_file: str | Path | None = None,
                   scheduler: str | None = None, workers: int = 2) -> tuple[list[dict], dict]:
    """Run (or resume) ``configs`` on Dask: their results in order, and the wall times (total,
    per programme, sections run now, the baselines')."""
    from cosim.export import build

    patients = sorted({c.patient for c in configs})
    calibration = {name: load_calibration(name, calibration_file) for name in patients}  # fails before any cluster starts
    for model in ("WAM4DOF", "VirtualPatient"):
        build(model, 2, configs[0].fmu_dir)  # once here; the workers find them up to date
    wall = time.perf_counter()
    client, cluster = _connect(scheduler, workers)
    try:
        results, baseline_wall = _run_on_dask(client, configs, calibration)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    names = [f"{r['patient']} {c.directory.name}" for r, c in zip(results, configs)]
    return results, {"total": time.perf_counter() - wall, "workers": workers if not scheduler else None,
                     "per_programme": {n: r["wall_time_s"] for n, r in zip(names, results)},
                     "sections_run": {n: r["sections_run"] for n, r in zip(names, results)},
                     "baseline_per_patient": baseline_wall}


def main(patients: list[str], weeks: int, out_dir: str | Path, scheduler: str | None = None,
         workers: int = 2, controllers=CONTROLLERS, fmu_dir: str | None = None,
         calibration_file: str | Path | None = None, **options) -> dict:
    """Fan the programmes out over Dask (a local cluster unless ``scheduler`` is given), with
    a progress bar per patient and controller; write the report and summary.json (to
    :func:`report_directory`). The patients come from ``calibration_file`` (default: the
    shipped calibration); ``options`` go to every ProgrammeConfig (e.g. ``readings``)."""
    readings = options.get("readings", Readings())
    configs = [ProgrammeConfig(p, c, weeks, str(out_dir), fmu_dir, **options) for p in patients for c in controllers]
    results, wall = run_programmes(configs, calibration_file, scheduler, workers)
    report_dir = report_directory(out_dir, readings)
    summary = write_report(results, report_dir)
    summary["readings"] = asdict(readings)
    summary["wall_time_s"] = wall
    write_atomic(report_dir / "summary.json", json.dumps(summary, indent=1))
    return summary


def report_directory(out_dir: str | Path, readings: Readings) -> Path:
    """Where the report of a run under ``readings`` goes: ``out_dir`` for the defaults, else
    ``out_dir/report+<readings>`` (so runs under other readings do not overwrite it)."""
    tag = readings.tag()
    return Path(out_dir) / f"report+{tag}" if tag else Path(out_dir)
