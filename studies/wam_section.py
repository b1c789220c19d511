"""Study B, one training section: a virtual patient reaches against constant resistance on
the Barrett WAM while the bio-impedance of the limb is estimated online.

The loop (split FMUs coupled by the master at 2 ms, the WAM's 500 Hz servo rate):

    WAM4DOF.p, v  -> VirtualPatient.x, v       the hand moves with the end effector
    VirtualPatient.F -> WAM4DOF.F_ext           the hand pushes on the force sensor
    GravityCompensation + NullSpaceHold -> SafetySupervisor -> WAM.u
    ResistanceController.f_res -> WAM.f_res     the WAM renders the resistance (servo loop)
    ReachingCue.x - WAM.p = dx,  VirtualPatient.F - ReachingCue.F_load = f  -> ImpedanceRLS -> b_e, k_e

The displacement the estimator sees is the hand's deflection from the cued path on the
training screen (the patient reaches along the cue), on all three axes with one isotropic
impedance; the force is the sensor's less the push the cue asks against the anticipated
resistance (the patient's feedforward), i.e. the limb's impedance response. The patient cannot push harder than F_max; a reach that does not get within
``TARGET_TOLERANCE`` of its target before the next one is cued is reported as incomplete.

    rehab-cosim study wam-section [--patient R1..R4] [--resistance N] [--gravity full|zero]
                                  [--cycles 15] [--out DIR]
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from controllers import ImpedanceRLS, SafetySupervisor
from controllers.arm import ArmModel, ForcePerturbation, GravityCompensation, NullSpaceHold, ResistanceController
from controllers.cue import ReachingCue
from controllers.fuzzy import trigger_controller
from controllers.progressive import ONSET, ImpedanceTrigger
from cosim.analysis.movement import ldlj, smoothness_sm, sparc
from cosim.atomic import write_atomic, write_npz
from cosim.blocks import Constant, Sum
from cosim.causalize import causalize
from cosim.export import build
from cosim.fmu_tools import joint_limits, start_values
from cosim.interrupt import deferred
from cosim.master import Master, Wiring
from cosim.modelica import library_path, load
from cosim.plant import Plant, PortMap

from .wam_patients import PATIENTS, PatientPreset, reach_duration

__all__ = ["SectionConfig", "run_section", "reach_measures"]

GRAVITY = {"full": 1.0, "zero": 0.0}
POSTURE = np.array([0.0, 0.6, 0.0, 1.6])
"""WAM posture at the centre of the reach (hand at 0.665, 0, 0.253 m)."""
REACH_DIRECTION = np.array([0.0, np.cos(np.pi / 6), np.sin(np.pi / 6)])
"""From A to B: sideways and 30 degrees up, so the patient lifts the arm (SPEC Fig. 7)."""
TAU_MAX = np.array([25.0, 20.0, 15.0, 15.0])
TARGET_TOLERANCE = 0.03
"""A reach is complete when the hand gets this close (m) to its target."""


@dataclass
class SectionConfig:
    patient: str = "R1"
    resistance: float | None = None
    """Constant resistance, N; default 60 % of the patient's strength (the first-section rule)."""
    gravity: str = "full"
    cycles: int = 15
    distance: float = 0.3
    pause: float = 0.5
    step: float = 2e-3
    """Master step, s: the WAM's 500 Hz servo rate; converged (tests/test_wam_section.py
    compares with 0.5 ms)."""
    v_smooth: float = 0.01
    """Hand speed over which the resistance fades in, m/s (rendered inside the WAM FMU)."""
    rls_sigma0: float = 50.0
    rls_lambda_min: float = 0.98
    rls_step: float = 0.01
    rls_p0: float = 1e8
    controller: str = "constant"
    """constant: the resistance stays; triggered: the impedance-triggered lower level."""
    u_v: float = 0.0
    """The triggered controller's coefficient at the section's start."""
    preset: PatientPreset | None = None
    """The patient as they are today (default: PATIENTS[patient], pre-training)."""
    fatigue_start: float = 0.0
    perturbation: float = 0.0
    """RMS of a multisine force the WAM adds to excite the limb for the estimator, N (0: off)."""
    trigger_rule: str = "or"
    trigger_reference: str = "previous"
    """The triggered controller's readings (controllers.progressive; studies.wam_readings)."""
    rls_instrument: bool = False
    """Estimate by instrumental variables with the perturbation as the instrument (needs
    ``perturbation`` > 0): free of the bias the limb's own motor noise gives least squares
    in closed loop (docs/study_b.md)."""
    patient_overrides: dict = field(default_factory=dict)
    fmi_version: int = 2
    fmu_dir: str | None = None

    def __post_init__(self):
        if self.patient not in PATIENTS:
            raise ValueError(f"unknown patient {self.patient!r}; choose from {', '.join(PATIENTS)}")
        if self.controller not in ("constant", "triggered"):
            raise ValueError(f"controller must be constant or triggered, not {self.controller!r}")
        if self.gravity not in GRAVITY:
            raise ValueError(f"gravity must be full or zero, not {self.gravity!r}")
        if self.resistance is None:
            self.resistance = round(0.6 * self.patient_now.F_max, 2)
        if self.rls_instrument and not self.perturbation > 0:
            raise ValueError("rls_instrument needs a perturbation (its instrument): set perturbation > 0")
        if self.resistance < 0 or self.cycles < 1:
            raise ValueError("resistance must be >= 0 N and cycles >= 1")

    @property
    def patient_now(self) -> PatientPreset:
        return self.preset or PATIENTS[self.patient]


def _arm() -> ArmModel:
    return ArmModel(causalize(load(library_path(), "WAM4DOF")))


def _targets(arm: ArmModel, distance: float):
    centre = arm.hand_position(POSTURE)
    offset = distance / 2 * REACH_DIRECTION
    x_a, x_b = centre - offset, centre + offset
    return x_a, x_b, arm.inverse_kinematics(x_a, POSTURE, fixed=2)


@dataclass(frozen=True)
class SectionSetup:
    """Where a section's reaches go and how long they take: targets A and B (m), the arm's
    posture at A, the cued reach duration and cycle (s), the patient model's impedance
    parameters (K_rest, K_active, B_rest, B_active)."""

    x_A: np.ndarray
    x_B: np.ndarray
    q_A: np.ndarray
    T_move: float
    cycle: float
    impedance: dict


@dataclass(frozen=True)
class SectionRig:
    """A section's closed loop, built: the wiring, the blocks the study reads back after a
    run (the safety supervisor, the resistance controller, the impedance trigger if the
    controller is triggered) and the setup."""

    wiring: Wiring
    safety: SafetySupervisor
    resistance: ResistanceController
    trigger: ImpedanceTrigger | None
    setup: SectionSetup


def _wiring(config: SectionConfig, arm: ArmModel, therapist=None) -> SectionRig:
    """The section's closed loop; ``therapist``: a block with input ``f_in`` (the controller's
    resistance command) and output ``f`` (what the WAM renders), put between the two (the
    console's override)."""
    h, patient = config.step, config.patient_now
    x_a, x_b, q_a = _targets(arm, config.distance)
    T_move = round(reach_duration(patient, config.resistance, config.distance) / h) * h
    paths = {m: build(m, config.fmi_version, config.fmu_dir).path for m in ("WAM4DOF", "VirtualPatient")}
    wam_ports = PortMap.from_toml(paths["WAM4DOF"].with_suffix(".toml"))
    wam_ports.parameters.update({f"q_start[{i + 1}]": float(q_a[i]) for i in range(4)})
    wam_ports.parameters["v_smooth"] = config.v_smooth
    patient_ports = PortMap.from_toml(paths["VirtualPatient"].with_suffix(".toml"))
    patient_ports.parameters.update({f"x_A[{k + 1}]": float(x_a[k]) for k in range(3)})
    patient_ports.parameters.update({f"x_B[{k + 1}]": float(x_b[k]) for k in range(3)})
    patient_ports.parameters.update({"T_move": T_move, "T_pause": config.pause,
                                     "F_anticipated": config.resistance,  # felt from the first cycle on
                                     **patient.parameters(), **config.patient_overrides})
    patient_ports.start["fatigue"] = config.fatigue_start
    patient_ports.outputs.update(fatigue=["fatigue"], activation=["activation"])
    w = Wiring()
    w.add("wam", Plant(paths["WAM4DOF"], wam_ports, name="wam", tolerance=1e-8))
    w.add("patient", Plant(paths["VirtualPatient"], patient_ports, name="patient", tolerance=1e-8))
    w.add("cue", ReachingCue(x_a, x_b, T_move, config.pause, h, load=config.resistance))
    w.add("gravity", GravityCompensation(arm, GRAVITY[config.gravity], h))
    resistance = w.add("resistance", ResistanceController(arm, h, config.v_smooth, _torque_share(arm, config, q_a)))
    cycle = 2 * (T_move + config.pause)
    command = "f_cmd" if config.controller == "triggered" else "y"  # the resistance block's output
    if config.controller == "triggered":
        w.add("f_cmd", ImpedanceTrigger(trigger_controller(), config.resistance, cycle, config.rls_step,
                                        u_v=config.u_v, rule=config.trigger_rule,
                                        reference=config.trigger_reference))
    else:
        w.add("f_cmd", Constant([config.resistance], h))
    w.add("posture", NullSpaceHold(arm, q_a, kp=20.0, kd=2.0, sample_time=h))
    w.add("torque", Sum(4, h))
    w.add("deflection", Sum(3, config.rls_step, signs=(1, -1)))  # the estimator's inputs, at its rate
    w.add("impedance_force", Sum(3, config.rls_step, signs=(1, -1)))
    w.add("rls", ImpedanceRLS(config.rls_step, sigma0=config.rls_sigma0, lambda_min=config.rls_lambda_min,
                              p0=config.rls_p0, axes=3, instrument=config.rls_instrument))
    safety = w.add("safety", SafetySupervisor(*joint_limits(start_values(paths["WAM4DOF"]), 4), TAU_MAX, h))
    for src, dst in (("wam.p", "patient.x"), ("wam.v", "patient.v"), ("patient.F", "wam.F_ext"),
                     ("wam.q", "gravity.q"), ("wam.q", "resistance.q"), ("wam.v", "resistance.v"),
                     ("resistance.f_res", "wam.f_res"),
                     ("wam.q", "posture.q"), ("wam.qd", "posture.qd"), ("gravity.u", "torque.a"),
                     ("posture.u", "torque.b"), ("torque.y", "safety.u"), ("wam.q", "safety.q"),
                     ("safety.u", "wam.u"), ("cue.x", "deflection.a"), ("wam.p", "deflection.b"),
                     ("deflection.y", "rls.dx"), ("patient.F", "impedance_force.a"),
                     ("cue.F_load", "impedance_force.b"), ("impedance_force.y", "rls.f")):
        w.connect(src, dst)
    if therapist is None:
        w.connect(f"f_cmd.{command}", "resistance.f_cmd")
    else:
        w.add("therapist", therapist)
        w.connect(f"f_cmd.{command}", "therapist.f_in")
        w.connect("therapist.f", "resistance.f_cmd")
    w.add("perturbation", ForcePerturbation(arm, config.perturbation, h))
    for src, dst in (("wam.q", "perturbation.q"), ("perturbation.u", "wam.tau_ext")):
        w.connect(src, dst)
    if config.rls_instrument:
        w.connect("perturbation.F", "rls.z")
    if config.controller == "triggered":
        for src, dst in (("rls.b_e", "f_cmd.b_e"), ("rls.k_e", "f_cmd.k_e"), ("wam.v", "f_cmd.v")):
            w.connect(src, dst)
    patient_start = start_values(paths["VirtualPatient"])
    impedance = {name: patient_ports.parameters.get(name, patient_start[name])
                 for name in ("K_rest", "K_active", "B_rest", "B_active")}
    trigger = w.components["f_cmd"] if config.controller == "triggered" else None
    return SectionRig(w, safety, resistance, trigger, SectionSetup(x_a, x_b, q_a, T_move, cycle, impedance))


def _torque_share(arm: ArmModel, config: SectionConfig, q_a) -> np.ndarray:
    """Torque left for the resistance: the limits less the gravity compensation (at the
    reach's start) and a 1 N m reserve for the posture hold."""
    return TAU_MAX - GRAVITY[config.gravity] * np.abs(arm.gravity(q_a)) - 1.0


RECORD = ["wam.p", "wam.v", "patient.F", "patient.fatigue", "patient.activation", "resistance.F", "rls.b_e", "rls.k_e",
          "rls.lambda", "safety.u", "cue.x"]


def export_ssp(config: SectionConfig, path: str | Path) -> Path:
    """The section's closed loop (WAM, patient, every block; the section's length) as an SSP,
    stepped Jacobi, as other masters step it (the section itself runs Gauss-Seidel)."""
    from cosim.ssp import save

    rig = _wiring(config, _arm())
    duration = round(config.cycles * rig.setup.cycle / config.step) * config.step
    return save(rig.wiring, path, config.step, duration, algorithm="jacobi",
                name=f"wam_section_{config.patient}")


def simulate_section(config: SectionConfig, arm: ArmModel | None = None, progress=None,
                     reaches: int | None = None) -> dict:
    """Co-simulate the section (or its first ``reaches`` reaches); the recorded traces and
    the setup. ``progress(t, duration)`` is called as the simulation advances."""
    rig = _wiring(config, arm or _arm())
    cycle = rig.setup.cycle
    master = Master(rig.wiring, config.step, record=RECORD, progress=False)
    try:
        duration = round((reaches or 2 * config.cycles) * cycle / 2 / config.step) * config.step
        tick = (lambda t: progress(t, duration)) if progress else None
        result = master.run_trial(duration, progress=tick)
    finally:
        master.close()
    traces = {name: result[name] for name in RECORD}
    traces["time"] = result.time
    out = {"traces": traces, "setup": rig.setup, "cycle": cycle, "limit_events": rig.safety.events,
           "saturated_samples": rig.safety.saturated, "resistance_limited_samples": rig.resistance.limited}
    if rig.trigger is not None:
        out["trigger"] = {"events": rig.trigger.events, "u_v": rig.trigger.u_v, "f_trig": rig.trigger.f_trig}
    return out


def reach_measures(t, p, v, f_res, start, window, target, origin) -> dict:
    """Measures of one reach cued at ``start`` (lasting ``window`` s) from ``origin`` to ``target``.

    Movement = the samples between the first and the last where the hand speed exceeds
    ``ONSET``; mean resistance overcome = mean |F_res| over it."""
    inside = (t >= start) & (t < start + window)
    t, p, v, f_res = t[inside], p[inside], v[inside], f_res[inside]
    speed = np.linalg.norm(v, axis=1)
    moving = np.flatnonzero(speed > ONSET)
    distance_left = float(np.min(np.linalg.norm(p - target, axis=1)))
    out = {"start": float(start), "completed": bool(distance_left <= TARGET_TOLERANCE),
           "closest_to_target_m": distance_left,
           "progress": float(1 - np.linalg.norm(p[-1] - target) / np.linalg.norm(target - origin))}
    if len(moving) < 10:
        return {**out, "movement_time_s": 0.0, "path_m": 0.0, "mean_speed_m_s": 0.0,
                "mean_resistance_N": 0.0, "S_m": None, "sparc": None, "ldlj": None}
    seg = slice(moving[0], moving[-1] + 1)
    duration = float(t[seg][-1] - t[seg][0])
    path = float(np.trapezoid(speed[seg], t[seg]))
    fs = 1 / float(np.median(np.diff(t)))
    return {**out, "movement_time_s": duration, "path_m": path, "mean_speed_m_s": path / duration,
            "mean_resistance_N": float(np.mean(np.linalg.norm(f_res[seg], axis=1))),
            "S_m": smoothness_sm(t[seg], p[seg]), "sparc": sparc(speed[seg], fs),
            "ldlj": ldlj(t[seg], speed[seg])}


FBAR_DEFINITIONS = ("moving", "all", "completed")


def mean_resistance_overcome(reaches: list[dict], definition: str = "moving") -> float:
    """f_res of a section (eq. 1's "mean of the actual resistance the limb could overcome"):
    the mean, over the reaches in which the hand moved, of |F_res| while it moved. A reach in
    which it stalled overcame no resistance and is left out (counting it as 0 N would make a
    stall look like a lighter load); a section with no movement at all overcame 0 N. The one
    definition the section summary, the programme and eq. 1 use.

    The other readings, for the sensitivity study (studies.wam_readings): ``"all"`` averages
    every reach, a stall counted as 0 N; ``"completed"`` only the reaches that reached
    their target."""
    if definition not in FBAR_DEFINITIONS:
        raise ValueError(f"definition must be one of {FBAR_DEFINITIONS}, not {definition!r}")
    counted = {"moving": lambda r: r["movement_time_s"] > 0, "all": lambda r: True,
               "completed": lambda r: r["completed"]}[definition]
    forces = [r["mean_resistance_N"] for r in reaches if counted(r)]
    return float(np.mean(forces)) if forces else 0.0


def reach_number(index: int, t, p, v, f_res, setup: SectionSetup) -> dict:
    """:func:`reach_measures` of reach ``index`` (0-based) of a section: alternately A to B
    and B to A, each half a cycle long."""
    half = setup.cycle / 2
    target, origin = (setup.x_B, setup.x_A) if index % 2 == 0 else (setup.x_A, setup.x_B)
    return reach_measures(t, p, v, f_res, index * half, half, target, origin)


def all_reaches(run: dict) -> list[dict]:
    """Measures of every simulated reach, alternately A to B and B to A."""
    tr, setup = run["traces"], run["setup"]
    return [reach_number(r, tr["time"], tr["wam.p"], tr["wam.v"], tr["resistance.F"], setup)
            for r in range(int(round(tr["time"][-1] / (run["cycle"] / 2))))]


def cycle_measures(run: dict) -> list[dict]:
    """Per cycle: both reaches (A to B, B to A) and their means."""
    every = all_reaches(run)
    cycles = []
    for c in range(len(every) // 2):
        reaches = every[2 * c:2 * c + 2]
        keys = ("movement_time_s", "path_m", "mean_speed_m_s", "mean_resistance_N")
        cycles.append({"cycle": c + 1, "completed": all(r["completed"] for r in reaches),
                       **{k: float(np.mean([r[k] for r in reaches])) for k in keys}, "reaches": reaches})
    return cycles


def run_section(config: SectionConfig, out_dir: str | Path | None = None, progress=None,
                arm: ArmModel | None = None) -> dict:
    """Simulate, measure, and (with ``out_dir``) write figures; the section summary."""
    wall = time.perf_counter()
    run = simulate_section(config, arm, progress=progress)
    cycles = cycle_measures(run)
    tr = run["traces"]
    moving = np.linalg.norm(tr["wam.v"], axis=1) > ONSET
    done = [c for c in cycles if c["completed"]]
    summary = {
        "config": asdict(config),
        "patient": config.patient_now.describe(),
        "cued_reach_duration_s": run["setup"].T_move,
        "targets_m": {"A": run["setup"].x_A.tolist(), "B": run["setup"].x_B.tolist()},
        "cycles": cycles,
        "completed_cycles": len(done),
        "completed": len(done) == config.cycles,
        "mean_speed_cm_s": 100 * float(np.mean([c["mean_speed_m_s"] for c in done])) if done else None,
        "mean_resistance_N": mean_resistance_overcome([r for c in cycles for r in c["reaches"]]),
        "mean_impedance_while_moving": {
            "b_e_N_s_m": float(np.mean(tr["rls.b_e"][moving])) if moving.any() else None,
            "k_e_N_m": float(np.mean(tr["rls.k_e"][moving])) if moving.any() else None},
        "model_impedance_while_moving": _model_impedance(run["setup"].impedance, tr["patient.activation"][moving]),
        "limit_events": run["limit_events"],
        "saturated_samples": run["saturated_samples"],
        "resistance_limited_samples": run["resistance_limited_samples"],
        "fatigue_end": float(tr["patient.fatigue"][-1, 0]),
        **({"trigger": run["trigger"]} if "trigger" in run else {}),
    }
    if run["resistance_limited_samples"]:
        summary["note"] = (f"the WAM's torque limits capped the resistance in {run['resistance_limited_samples']} "
                           "samples; mean_resistance_N is the force actually applied")
    if not summary["completed"]:
        summary["warning"] = (f"patient {config.patient} completed {len(done)} of {config.cycles} cycles "
                              f"against {config.resistance} N (strength {config.patient_now.F_max:.1f} N); "
                              "the mean speed is over completed cycles only, the mean resistance "
                              "over the reaches in which the hand moved")
    summary["wall_time_s"] = time.perf_counter() - wall
    summary["interrupted"] = False
    if out_dir is not None:
        from .wam_section_figures import write_figures

        with deferred(raise_after=False) as stop:  # a finished section's files are written whole
            summary["figures"] = write_figures(run, cycles, Path(out_dir), config)
            summary["traces"] = write_npz(Path(out_dir) / f"traces_{config.patient}_{config.gravity}.npz",
                                          run["traces"]).name
        summary["interrupted"] = bool(stop)  # while writing: the section is kept, the run stops
    return summary


def _model_impedance(p: dict, activation) -> dict:
    """The patient model's own mean damping and stiffness over the samples (for comparison)."""
    if len(activation) == 0:
        return {"B_N_s_m": None, "K_N_m": None}
    a = float(np.mean(activation))
    return {"B_N_s_m": p["B_rest"] + p["B_active"] * a, "K_N_m": p["K_rest"] + p["K_active"] * a}


def maximal_resistance(config: SectionConfig, tolerance: float = 0.5, arm: ArmModel | None = None) -> dict:
    """The maximal-resistance test: the largest resistance (N) against which the patient
    completes a reach from A to B, found by bisection on single reaches (completion falls
    monotonically with resistance) to within ``tolerance`` N. ``applied_N`` is the mean force
    the WAM actually applied in that reach; ``robot_limited`` says its torque limits capped it."""
    from dataclasses import replace

    arm = arm or _arm()
    strength = config.patient_now.F_max
    probes = []

    def completes(resistance):
        run = simulate_section(replace(config, resistance=resistance), arm, reaches=1)
        reach = all_reaches(run)[0]
        probes.append({"resistance_N": resistance, "completed": reach["completed"],
                       "applied_N": reach["mean_resistance_N"],
                       "robot_limited": run["resistance_limited_samples"] > 0})
        return reach["completed"]

    low, high = 0.0, 2.0 * strength
    if completes(low):
        while high - low > tolerance:
            middle = (low + high) / 2
            low, high = (middle, high) if completes(middle) else (low, middle)
    best = max((p for p in probes if p["completed"]), key=lambda p: p["resistance_N"], default=None)
    return {"max_resistance_N": low, "applied_N": best["applied_N"] if best else 0.0,
            "robot_limited": bool(best and best["robot_limited"]), "probes": probes}


def _comparison(sections: dict) -> dict:
    """Full against zero gravity compensation (SPEC Fig. 7): the mean estimated impedance."""
    full, zero = (sections[g]["mean_impedance_while_moving"] for g in ("full", "zero"))
    comparable = all(sections[g]["completed"] for g in ("full", "zero"))
    model = {g: sections[g]["model_impedance_while_moving"] for g in ("full", "zero")}
    return {"full": full, "zero": zero, "model": model, "comparable": comparable,
            **({} if comparable else {"why_not": "a section was not completed: its estimate describes "
                                                "a failed movement, not the trained limb"}),
            "higher_with_zero": {k: bool(zero[k] > full[k]) for k in full if full[k] is not None
                                 and zero[k] is not None}}


def main(config: SectionConfig, gravities: list[str], out_dir: str | Path) -> dict:
    """One section per gravity setting with a progress bar; summary.json, traces, figures."""
    import json
    from dataclasses import replace

    from tqdm import tqdm

    out_dir = Path(out_dir)
    sections = {}
    try:
        for gravity in gravities:
            cfg = replace(config, gravity=gravity)
            with tqdm(desc=f"{cfg.patient} {gravity} gravity", unit="s sim", disable=None,
                      bar_format="{desc}: {n:.0f}/{total:.0f} s simulated [{elapsed}<{remaining}]") as bar:
                def progress(t, duration, bar=bar):
                    bar.total, bar.n = duration, t
                    bar.refresh()

                sections[gravity] = run_section(cfg, out_dir, progress)
            if sections[gravity]["interrupted"]:
                break
    except KeyboardInterrupt:
        if not sections:
            raise
    if len(gravities) == 1:
        summary = sections[gravities[0]]
    else:
        summary = {"sections": sections,
                   "interrupted": len(sections) < len(gravities)
                   or any(s["interrupted"] for s in sections.values())}
        if set(sections) == {"full", "zero"}:
            summary["gravity_comparison"] = _comparison(sections)
    with deferred():
        write_atomic(out_dir / "summary.json", json.dumps(summary, indent=1))
    return summary
