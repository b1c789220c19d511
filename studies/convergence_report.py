"""Convergence report for study A's learning laws (``rehab-cosim report convergence``).

For each joint, the exoskeleton model (the same Modelica source as the FMUs, with the
study's drive inertia) is linearised at the mean posture of the desired trajectory
(holding torque = gravity), decoupled, and discretised with an exact ZOH at 1 ms. The
learning law of study A in its current-trial form, u_{k+1} = Q (u_k + C e_{k+1}), is the law
u_{k+1} = Q (u_k + L e_k) of cosim.analysis.ilc with the plant P_cl = P / (1 + C P) (the
feedback closes the loop around the plant) and L = C, learning from the error at the same
instant (shift 0); in the previous-trial form the plant is P itself and the shift the law's.
Q is the study's zero-phase Q-filter if it ran with one (``q_filter_hz``), else 1:

    C(z) = s K_p + K_i + s K_i h / (z - 1) + K_d H_v(z)

with H_v the velocity estimator's filter and s = 1 for the PID-type ILC, s = delta^(alpha-1)
(the saturation's slope for small errors) for NILC — taken from the study's own blocks
(``ILC.linear_law``, ``VelocityEstimator.transfer_function``), not re-typed here. Then
T = 1 - L P_cl = 1 / (1 + C P).
The report shows |T| against 1/|Q|, the Nyquist curve of T, the lifted verdicts, and the
predicted error norm over iterations beside the co-simulated one from study A.

Along the trajectory: the same law on the coupled MIMO closed loop linearised at every
sample of q_d (LTV, :func:`studies.exo_linear.closed_loop_along`; current-trial form, no
Q-filter), its lifted sigma_max (:mod:`cosim.analysis.ltv`) and predicted error norms per
joint, beside the mean-posture ones: where the two predictions agree with each other and
with the co-simulation, the mean-posture model is good enough.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import control
import numpy as np

from cosim.atomic import write_atomic
from cosim.analysis import ltv
from cosim.analysis.ilc import analyze
from cosim.parallel import run_parallel
from cosim.study_result import stamped

from .exo_linear import arm_along, closed_loop_along, joint_plants, learning_operator, learning_operators
from .exo_nilc import (StudyConfig, desired_trajectory, learning_law, mean_posture, run_controllers,
                       velocity_estimator)
from .exo_nilc_result import StartRun, StudyAResult
from .report_page import Page, gain_limits, number, pyplot

__all__ = ["analyse_study", "write_report"]

LAWS = ("ilc", "nilc")
JOINTS = ["shoulder abduction", "shoulder flexion", "elbow flexion", "forearm supination", "wrist flexion"]


def study_run(study_dir: Path | None) -> StartRun | None:
    """The aligned start of a study A run in ``study_dir``, if there is one (a directory
    with another kind or version of result is an error, cosim.study_result.SchemaError)."""
    if study_dir is None or not (study_dir / "summary.json").exists():
        return None
    return StudyAResult.load(study_dir).starts.get("aligned")


def _cosimulated(config: StudyConfig, run: StartRun | None, study_dir) -> dict:
    """{kind: (iteration-1 error trace, per-iteration error norms, source)} for both laws, from
    study A's aligned start in ``run`` or co-simulated here (the laws in lockstep)."""
    if run is not None:
        return {kind: (run.laws[kind].errors[1], run.laws[kind].rms_error * np.sqrt(len(run.time)),
                       f"study run in {study_dir}") for kind in LAWS}
    runs = run_controllers(config, list(LAWS))
    return {kind: (r["traces"][1]["error"], np.array(r["rms_error"]) * np.sqrt(len(r["time"])),
                   "co-simulated for this report") for kind, r in runs.items()}


def along_trajectory(config: StudyConfig, law, estimator, e1: np.ndarray, iterations: int,
                     arm=None) -> dict:
    """The law on the arm linearised along q_d (LTV, MIMO): lifted rho and sigma_max of the
    error operator, and the predicted error norm per iteration and joint. ``arm``: the arm
    along q_d (:func:`studies.exo_linear.arm_along`), if the caller has it already."""
    samples = len(e1)
    q, qd = desired_trajectory(config.step * np.arange(samples), config.omega)
    G = closed_loop_along(config, law, estimator, q, qd, arm)
    L = learning_operators(law, estimator)
    tic = time.perf_counter()
    sigma = ltv.error_operator_sigma_max(G, L, samples)
    return {"spectral_radius": ltv.spectral_radius(G, L), "lifted_sigma_max": sigma,
            "sigma_time_s": time.perf_counter() - tic,
            "predicted_norm": ltv.predict(G, L, e1, iterations)}


def analyse_study(config: StudyConfig, study_dir: Path | None = None, along: bool = True,
                  workers: int = 2) -> dict:
    """Per-joint convergence of both learning laws, with predictions against co-simulation.

    With a study run in ``study_dir``, its configuration (gains, trial, drive inertia,
    Q-filter) is analysed and compared; otherwise ``config`` is co-simulated here.
    ``along``: also the LTV analysis along the trajectory (:func:`along_trajectory`). The
    two laws are analysed in ``workers`` processes (cosim.parallel)."""
    from dataclasses import fields, replace

    start = time.perf_counter()
    run = study_run(study_dir)
    if run is not None:
        known = {f.name for f in fields(StudyConfig)}
        config = replace(config, **{k: v for k, v in run.config.items() if k in known})
    cosimulated = _cosimulated(config, run, study_dir)
    tic = time.perf_counter()
    q_mean = mean_posture(config)
    plants = joint_plants(config, q_mean)
    samples = int(round(config.duration / config.step)) + 1
    laws = {kind: learning_law(config, kind) for kind in LAWS}
    arm = None  # the arm along q_d, the same for both laws (computed before the workers start)
    if along and any(law.form == "current" and law.q_filter is None for law in laws.values()):
        arm = arm_along(config, *desired_trajectory(config.step * np.arange(samples), config.omega))

    def analyse_law(kind, report):
        return _law_analysis(config, laws[kind], plants, samples, cosimulated[kind], arm)

    results, interrupted = run_parallel(analyse_law, [(kind,) for kind in LAWS], workers)
    if interrupted or None in results:
        raise KeyboardInterrupt("the convergence analysis was interrupted")
    return {"operating_point": q_mean.tolist(), "horizon": samples, "laws": dict(zip(LAWS, results)),
            "analysis_time_s": time.perf_counter() - tic, "total_time_s": time.perf_counter() - start}


def _law_analysis(config: StudyConfig, law, plants, samples: int, cosimulated, arm) -> dict:
    """One law: each joint at the mean posture and, with ``arm``, along the trajectory."""
    e1, cosim_norms, source = cosimulated
    estimator = velocity_estimator(config)
    rows = []
    for j, P in enumerate(plants):
        C = learning_operator(law, estimator, j)
        # current form: P / (1 + C P), from the feed-forward to the angle
        plant = control.feedback(P, C) if law.form == "current" else P
        result = analyze(plant, C, law.q_filter_system, horizon=samples, shift=law.shift, zero_phase=True)
        rows.append({"joint": j + 1, "name": JOINTS[j], "result": result,
                     "predicted_norm": result.predict(e1[:, j], len(cosim_norms)),
                     "cosimulated_norm": cosim_norms[:, j]})
    out = {"rows": rows, "cosimulation": source}
    if arm is not None and law.form == "current" and law.q_filter is None:
        out["ltv"] = along_trajectory(config, law, estimator, e1, len(cosim_norms), arm)
    return out


def _verdict(row) -> str:
    r = row["result"]
    band = ", ".join(f"{a:.2g}-{b:.2g} Hz" for a, b in r.failing_band_hz[:3]) or "none"
    text = (f"{row['name']}: |T| peaks at {r.freq_sup:.3g} (errors in {band} grow each iteration); "
            f"{r.verdict}.")
    if r.spectral_radius >= 1 - 1e-12:
        text += (" The lifted spectral radius is 1: the law learns from the error at the same "
                 "instant, so the error at the start of a trial is never learnt away.")
    if r.q_cutoff_hz:
        text += f" A zero-phase Q-filter below {r.q_cutoff_hz:.2g} Hz restores |QT| < 1."
    ratio = row["cosimulated_norm"][-1] / row["predicted_norm"][-1]
    if not 0.5 < ratio < 2:
        text += (f" The co-simulated error at the last iteration is {ratio:.2g} x the linear "
                 "prediction: the nonlinear arm departs from the linearisation here.")
    return text


def _figure(row):
    plt = pyplot()
    r = row["result"]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    f, gain = r.frequencies_hz, r.gain
    keep = f >= 1.0 / (r.horizon * r.dt)  # (the lowest frequency a trial resolves)
    axes[0].loglog(f[keep], gain[keep], label="|Q|^2 |T|, T = 1 - L P")
    for lo, hi in r.failing_band_hz:
        axes[0].axvspan(max(lo, f[keep][0]), hi, color="#bf3989", alpha=0.12, lw=0)
    axes[0].axhline(1.0, color="k", ls="--", lw=0.8, label="1")
    values = gain[keep][gain[keep] > 0]
    axes[0].set_ylim(*gain_limits(values))
    axes[0].set_xlabel("frequency / Hz")
    axes[0].legend(fontsize=7)
    resp = np.asarray(r.response)
    axes[1].plot(resp.real, resp.imag, lw=1, label="T(e^{jw})")
    th = np.linspace(0, 2 * np.pi, 400)
    axes[1].plot(np.cos(th), np.sin(th), "k--", lw=0.8, label="unit circle")
    axes[1].set_aspect("equal", adjustable="datalim")
    axes[1].set_xlabel("Re T")
    axes[1].set_ylabel("Im T")
    axes[1].legend(fontsize=7)
    it = np.arange(1, len(row["predicted_norm"]) + 1)
    axes[2].semilogy(it, row["predicted_norm"], "o-", ms=3, label="predicted (linearised)")
    axes[2].semilogy(it, row["cosimulated_norm"], "s--", ms=3, label="co-simulated")
    axes[2].set_xlabel("iteration")
    axes[2].set_ylabel("error 2-norm / rad")
    axes[2].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def _ltv_section(page: Page, law: dict) -> None:
    """Mean posture against along the trajectory: sigma_max and the last iteration's error."""
    t = law["ltv"]
    page.paragraph(f"Along the trajectory (LTV, coupled joints): lifted spectral radius "
                   f"{number(t['spectral_radius'], 6)}, lifted sigma_max {number(t['lifted_sigma_max'])} "
                   f"(computed in {number(t['sigma_time_s'], 2)} s). Error 2-norm at the last iteration, in rad:")
    page.table(["joint", "sigma_max, mean posture (SISO)", "predicted, mean posture",
                "predicted, along the trajectory", "co-simulated"],
               [[r["joint"], r["result"].lifted_sigma_max, r["predicted_norm"][-1], t["predicted_norm"][-1, k],
                 r["cosimulated_norm"][-1]] for k, r in enumerate(law["rows"])], numeric={0, 1, 2, 3, 4})


def write_report(analysis: dict, out_dir: Path) -> dict:
    """report.html (self-contained; figures also under figures/ as PNG, SVG and PDF) and
    summary.json in ``out_dir``; returns the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    label = {"ilc": "PID-type ILC", "nilc": "NILC (small-error slope)"}
    page = Page("ILC convergence report: study A",
                f"the exoskeleton's five joints, horizon {analysis['horizon']} samples; analysis "
                f"{number(analysis['analysis_time_s'], 2)} s", out_dir)
    page.paragraph("Each joint is linearised at the mean posture "
                   f"{', '.join(number(q, 3) for q in analysis['operating_point'])} rad (the holding "
                   "torque cancelling gravity) and sampled at the study's step. T = 1 - L P maps one "
                   "iteration's error to the next: |Q|^2 |T| < 1 at every frequency means every "
                   "iteration reduces the error; the lifted spectral radius below 1 means it "
                   "converges in the end. The error 2-norm is (sum over the trial's samples of "
                   "e(t_k)^2)^(1/2), in rad.")
    summary = {"operating_point": analysis["operating_point"], "horizon": analysis["horizon"],
               "analysis_time_s": analysis["analysis_time_s"],
               "total_time_s": analysis["total_time_s"], "laws": {}}
    for kind, law in analysis["laws"].items():
        page.heading(label[kind])
        page.paragraph(f"Co-simulated error: {law['cosimulation']}.")
        joints = []
        for row in law["rows"]:
            r = row["result"]
            verdict = _verdict(row)
            page.paragraph(f"Joint {row['joint']}, {verdict}",
                           "verdict" if r.monotonic else "verdict warn")
            page.table(["spectral radius (lifted)", "sigma_max (lifted)", "sup |Q|^2 |T|", "Q cut-off that restores it / Hz"],
                       [[r.spectral_radius, r.lifted_sigma_max, r.freq_sup, r.q_cutoff_hz]], numeric={0, 1, 2, 3})
            page.figure(_figure(row), f"{kind}_joint{row['joint']}",
                        f"{label[kind]}, joint {row['joint']}: |Q|^2 |T| over frequency (shaded where "
                        "errors grow), the Nyquist curve of T, and the error norm per iteration.")
            joints.append({"joint": row["joint"], "spectral_radius": r.spectral_radius,
                           "lifted_sigma_max": r.lifted_sigma_max, "freq_sup": r.freq_sup,
                           "asymptotic": r.asymptotic, "monotonic": r.monotonic,
                           "failing_band_hz": r.failing_band_hz, "q_cutoff_hz": r.q_cutoff_hz,
                           "predicted_norm": row["predicted_norm"].tolist(),
                           "cosimulated_norm": row["cosimulated_norm"].tolist(), "verdict": verdict})
        summary["laws"][kind] = joints
        if "ltv" in law:
            _ltv_section(page, law)
            summary.setdefault("along_trajectory", {})[kind] = {
                k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in law["ltv"].items()}
    page.write()
    write_atomic(out_dir / "summary.json", json.dumps(stamped(summary, "rehab-cosim/convergence-report", 1), indent=1))
    return summary
