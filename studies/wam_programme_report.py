"""The report of study B's programme: Table 3 beside the paper, figures like Figs. 6, 8-11,
the fuzzy control surfaces and the training course (strength, resistance and speed per
section); built from the programme results (which come from the per-section files, so a
resumed run reports the same)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controllers.fuzzy import trigger_controller, upper_supervisor
from controllers.progressive import B_BAND, K_BAND
from cosim.atomic import write_atomic

from .figures import FigureWriter

from .wam_protocol import TABLE3

__all__ = ["compare_controllers", "outcome_table", "write_report"]

MEASURES = {"S_m": ("S_m", "lower"), "speed_cm_s": ("speed cm/s", "higher"), "max_force_N": ("max force N", "higher")}


def _value(assessment: dict, key: str):
    if key == "max_force_N":  # what the patient overcame: the WAM's applied force when it capped it
        test = assessment["max_force_N"]
        return test["applied_N"] if test["robot_limited"] else test["max_resistance_N"]
    return assessment[key]["mean"]


def outcome_table(results: list[dict]) -> list[dict]:
    """Per patient, controller and measure: ours pre/post, the paper's, and how they compare."""
    rows = []
    for r in results:
        paper = TABLE3[r["patient"]]
        for key, (label, better) in MEASURES.items():
            pre, post = _value(r["pre"], key), _value(r["post"], key)
            p_pre, p_post = paper["pre"][key][0], paper["post"][key][0]
            improved = None if pre is None or post is None else bool(post < pre if better == "lower" else post > pre)
            rows.append({"patient": r["patient"], "controller": r["controller"], "measure": label,
                         "pre": pre, "post": post, "paper_pre": p_pre, "paper_post": p_post,
                         "improved": improved, "paper_direction": better,
                         "relative_difference_post": None if post is None else (post - p_post) / p_post,
                         "robot_limited": bool(key == "max_force_N" and r["post"]["max_force_N"]["robot_limited"])})
    return rows


def _markdown(rows: list[dict]) -> str:
    fmt = lambda v: "n/a" if v is None else f"{v:.1f}"
    lines = ["| patient | controller | measure | pre (ours / paper) | post (ours / paper) | post vs paper | improved |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        diff = "n/a" if r["relative_difference_post"] is None else f"{100 * r['relative_difference_post']:+.0f} %"
        flag = " (robot-limited)" if r["robot_limited"] else ""
        lines.append(f"| {r['patient']} | {r['controller']} | {r['measure']} | {fmt(r['pre'])} / {r['paper_pre']:g} "
                     f"| {fmt(r['post'])}{flag} / {r['paper_post']:g} | {diff} | {r['improved']} |")
    return "\n".join(lines) + "\n"


def write_report(results: list[dict], out_dir: Path) -> dict:
    rows = outcome_table(results)
    write_atomic(out_dir / "table3.md", _markdown(rows))
    comparison = compare_controllers(rows)
    return {"table3": rows, "controller_comparison": comparison,
            "direction_matches_paper": {f"{r['patient']} {r['controller']} {r['measure']}": r["improved"] for r in rows},
            "figures": write_figures(results, out_dir),
            "programmes": [{k: r[k] for k in ("patient", "controller", "weeks", "first_section")}
                           | {"strength_post_model_N": r["strength_post_model_N"],
                              "strength_gain_post_N": r["strength_gain_post_N"],
                              "trigger_decisions": _decisions(r)} for r in results]}


def _decisions(result: dict) -> dict:
    counts = {"fired": 0, "quiet": 0, "rejected": 0}
    for s in result["sections"]:
        for e in s["trigger_events"]:
            counts[e["decision"]] += 1
    return counts


def compare_controllers(rows: list[dict]) -> list[dict]:
    """Post-training outcome of the hierarchical controller against the constant baseline.
    A patient who completed no reach of the post assessment has no S_m or speed: the other
    controller's patient, who did, is the better one on that measure."""
    out = []
    by = {(r["patient"], r["controller"], r["measure"]): r for r in rows}
    for (patient, controller, measure), r in by.items():
        base = by.get((patient, "constant", measure))
        if controller != "hierarchical" or base is None or (r["post"] is None and base["post"] is None):
            continue
        lower = MEASURES[[k for k, v in MEASURES.items() if v[0] == measure][0]][1] == "lower"
        if r["post"] is None or base["post"] is None:
            better = base["post"] is None
        else:
            better = r["post"] < base["post"] if lower else r["post"] > base["post"]
        out.append({"patient": patient, "measure": measure, "hierarchical": r["post"], "constant": base["post"],
                    "hierarchical_better": bool(better)})
    return out


def write_figures(results: list[dict], out_dir: Path) -> list[str]:
    writer = FigureWriter(out_dir)
    plt, save, names = writer.plt, writer.save, writer.names

    hier = [r for r in results if r["controller"] == "hierarchical"]
    if hier:
        save(_per_section(plt, hier, ("base resistance f_ini / N", lambda s: s["resistance_N"]),
                          ("coefficient u_f", lambda s: s["upper"]["u_f"])), "fig6_base_resistance.png")

        fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)  # Fig. 8
        for r in hier:
            events = [(s["index"], e) for s in r["sections"] for e in s["trigger_events"]]
            x = [i + 0.33 * (e["window"] - 2) for i, e in events]
            for ax, key in ((axes[0], "db"), (axes[1], "dk")):
                line, = ax.plot(x, [e[key] for _, e in events], ".", ms=3, label=r["patient"])
                fired = [(xi, e[key]) for xi, (_, e) in zip(x, events) if e["decision"] == "fired"]
                if fired:
                    ax.plot(*zip(*fired), "o", mfc="none", color=line.get_color(), ms=6)
        for ax, band, label in ((axes[0], B_BAND, "db / (N s/m)"), (axes[1], K_BAND, "dk / (N/m)")):
            for sign in (1, -1):
                ax.axhspan(sign * band[0], sign * band[1], color="orange", alpha=0.2)
            ax.set_ylabel(label)
        _grid_and_legend(axes)
        axes[0].set_title("Window-to-window impedance changes; bands shaded, fired triggers circled", fontsize=9)
        axes[1].set_xlabel("training section")
        save(fig, "fig8_impedance_triggers.png")

        save(_per_section(plt, hier, ("triggered resistance f_trig / N", lambda s: s["f_trig_end"]),
                          ("coefficient u_v", lambda s: s["u_v"])), "fig9_triggered_resistance.png")

    patients = sorted({r["patient"] for r in results})
    save(_training_course(plt, results, patients), "training_course.png")
    fig, axes = plt.subplots(2, len(patients), figsize=(3.2 * len(patients), 6), squeeze=False)  # Figs. 10-11
    for j, patient in enumerate(patients):
        r = next(x for x in results if x["patient"] == patient)
        for when, style in (("pre", "C0"), ("post", "C3")):
            trace = r[when].get("trace")
            if not trace:
                continue
            p = np.asarray(trace["p"])
            axes[0, j].plot(p[:, 1], p[:, 2], color=style, label=when)
            axes[1, j].plot(trace["time"], 100 * np.asarray(trace["speed"]), color=style, label=when)
        axes[0, j].set_title(f"{patient} ({r['controller']})", fontsize=9)
        axes[0, j].set_xlabel("y / m")
        axes[0, j].set_ylabel("z / m")
        axes[1, j].set_xlabel("time / s")
        axes[1, j].set_ylabel("speed / (cm/s)")
    _grid_and_legend(axes)
    save(fig, "fig10_11_paths_and_speed.png")
    write_surfaces(save, plt)
    return names


def _training_course(plt, results: list[dict], patients: list[str]):
    """Per patient, both controllers: the model's strength against the base resistance, and the
    section's mean speed, section by section (why the outcomes differ)."""
    fig, axes = plt.subplots(2, len(patients), figsize=(3.2 * len(patients), 6), squeeze=False, sharex=True)
    for j, patient in enumerate(patients):
        for k, r in enumerate(x for x in results if x["patient"] == patient):
            colour = f"C{k}"
            sections = r["sections"]
            axes[0, j].plot([s["patient_state"]["F_max"] for s in sections], color=colour,
                            label=f"strength ({r['controller']})")
            axes[0, j].plot([s["resistance_N"] for s in sections], "--", color=colour,
                            label=f"base resistance ({r['controller']})")
            axes[1, j].plot([s["vbar_cm_s"] for s in sections], color=colour, label=r["controller"])
        axes[0, j].set_title(patient, fontsize=9)
        axes[0, j].set_ylabel("force / N")
        axes[1, j].set_ylabel("section mean speed / (cm/s)")
        axes[1, j].set_xlabel("training section")
    _grid_and_legend(axes, fontsize=6)
    return fig


def _per_section(plt, results: list[dict], *panels):
    """One panel per (label, value of a section record), a line per patient (Figs. 6 and 9)."""
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 6), sharex=True)
    for ax, (label, value) in zip(axes, panels):
        for r in results:
            ax.plot([value(s) for s in r["sections"]], label=r["patient"])
        ax.set_ylabel(label)
    _grid_and_legend(axes)
    axes[-1].set_xlabel("training section")
    return fig


def _grid_and_legend(axes, fontsize: int = 7) -> None:
    for ax in np.ravel(axes):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=fontsize)


def write_surfaces(save, plt) -> str:
    """Both fuzzy control surfaces as contour maps."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, system in zip(axes, (upper_supervisor(), trigger_controller())):
        X, Y, Z = system.surface(41)
        contour = ax.contourf(X, Y, Z, levels=np.linspace(-1.5, 1.5, 13), cmap="RdBu_r")
        ax.set_xlabel(system.names[0])
        ax.set_ylabel(system.names[1])
        ax.set_title(f"{system.names[2]}({system.names[0]}, {system.names[1]})", fontsize=9)
        fig.colorbar(contour, ax=ax)
    save(fig, "fuzzy_surfaces.png")
    return "fuzzy_surfaces.png"
