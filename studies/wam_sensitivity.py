"""How study B's verdict (hierarchical against constant resistance) moves with the paper's
open readings (studies.wam_readings): the programme under every combination, the post
assessment of each hierarchical programme against the constant-resistance programme under
the same training model, per patient and measure.

    rehab-cosim study wam-sensitivity [--patients R1] [--weeks 4] [--out DIR]

Programmes that cannot differ run once (the constant baseline uses no reading of the
hierarchical controller), and every programme resumes from its section files like
``wam-programme``; ``DIR/sensitivity.json`` and ``DIR/sensitivity.md`` hold the table,
``DIR/sensitivity.png`` draws it.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from cosim.atomic import write_atomic

from .wam_programme import CONTROLLERS, ProgrammeConfig, run_programmes
from .wam_programme_report import MEASURES, compare_controllers, outcome_table
from .wam_readings import CHOICES, Readings, every_reading

__all__ = ["sensitivity_configs", "verdicts", "main"]


def sensitivity_configs(patients, weeks: int, out_dir, readings=None, fmu_dir=None, **options) -> list[ProgrammeConfig]:
    """One programme per patient, controller and reading that matters to it, patient by
    patient (a run stopped part-way has whole patients done)."""
    configs = {}
    for patient in patients:
        for reading in readings or every_reading():
            for controller in CONTROLLERS:
                c = ProgrammeConfig(patient, controller, weeks, str(out_dir), fmu_dir, readings=reading, **options)
                configs.setdefault(c.directory, c)
    return list(configs.values())


def verdicts(results: list[dict]) -> list[dict]:
    """Per hierarchical reading and patient: the post measures of both controllers, and in
    how many of them the hierarchical controller ends better."""
    rows = {(r["patient"], r["controller"], Readings(**r["readings"])): r for r in results}
    out = []
    for (patient, controller, readings), result in rows.items():
        if controller != "hierarchical":
            continue
        base = rows[(patient, "constant", readings.for_controller("constant"))]
        missing = {"hierarchical": None, "constant": None, "hierarchical_better": None}  # no post value
        measures = {label: dict(missing) for label, _ in MEASURES.values()}
        for c in compare_controllers(outcome_table([result, base])):
            measures[c["measure"]] = {k: c[k] for k in missing}
        sections = result["sections"]
        out.append({"readings": asdict(readings), "patient": patient, "measures": measures,
                    "hierarchical_better": sum(bool(m["hierarchical_better"]) for m in measures.values()),
                    "f_ini_end_N": sections[-1]["upper"]["f_ini"] if sections else None,
                    "strength_post_N": {"hierarchical": result["strength_post_model_N"],
                                        "constant": base["strength_post_model_N"]},
                    "trigger_fired": sum(e["decision"] == "fired" for s in sections for e in s["trigger_events"])})
    return out


def _markdown(rows: list[dict], weeks: int) -> str:
    patients = sorted({r["patient"] for r in rows})
    head = " | ".join(CHOICES)
    lines = [f"Hierarchical against constant resistance after {weeks} weeks: in how many of the three post "
             "measures (S_m, speed, max force) the hierarchical controller ends better; its base resistance "
             "at the end; the model strength after (hierarchical / constant); trigger firings.", "",
             f"| {head} | " + " | ".join(f"{p}: better / f_ini N / strength N / fired" for p in patients) + " |",
             "|" + "---|" * (len(CHOICES) + len(patients))]
    by_reading = {}
    for r in rows:
        by_reading.setdefault(tuple(r["readings"].values()), {})[r["patient"]] = r
    for reading, per_patient in by_reading.items():
        cells = []
        for p in patients:
            r = per_patient.get(p)
            cells.append("n/a" if r is None else
                         f"{r['hierarchical_better']}/3 / {r['f_ini_end_N']:.1f} / "
                         f"{r['strength_post_N']['hierarchical']:.1f} vs {r['strength_post_N']['constant']:.1f} / "
                         f"{r['trigger_fired']}")
        lines.append("| " + " | ".join(reading) + " | " + " | ".join(cells) + " |")
    lines.append("")
    for controller in ("hierarchical", "constant"):
        count = sum(m[controller] is None and m["hierarchical_better"] is not None
                    for r in rows for m in r["measures"].values())
        if count:
            lines.append(f"In {count} comparisons the {controller} controller's patient completed no reach of the "
                         "post assessment (no S_m, no speed): the other is counted better (not in the figure).")
    total = sum(r["hierarchical_better"] for r in rows)
    lines += [f"Hierarchical better in {total} of {3 * len(rows)} comparisons "
              f"({len(by_reading)} readings x {len(patients)} patients x 3 measures). By reading:", ""]
    for name, values in CHOICES.items():
        counts = []
        for value in values:
            chosen = [r for r in rows if r["readings"][name] == value]
            if chosen:
                counts.append(f"{value} {sum(r['hierarchical_better'] for r in chosen)}/{3 * len(chosen)}")
        lines.append(f"- {name}: " + ", ".join(counts))
    return "\n".join(lines) + "\n"


def write_figure(rows: list[dict], out_dir: Path) -> str:
    """sensitivity.png: per reading and measure, how much better (+) or worse (-) the
    hierarchical controller ends than the constant baseline, % of the baseline."""
    from .figures import FigureWriter

    writer = FigureWriter(out_dir)
    readings = list(dict.fromkeys(tuple(r["readings"].values()) for r in rows))
    patients = sorted({r["patient"] for r in rows})
    fig, axes = writer.plt.subplots(1, len(MEASURES), figsize=(11, 1.5 + 0.2 * len(readings)), sharey=True)
    for ax, (label, better) in zip(axes, MEASURES.values()):
        for marker, patient in zip("os^D", patients):
            y, x = [], []
            for r in rows:
                m = r["measures"][label]
                if r["patient"] == patient and m["hierarchical"] is not None and m["constant"]:
                    gain = (m["hierarchical"] - m["constant"]) / abs(m["constant"])
                    y.append(readings.index(tuple(r["readings"].values())))
                    x.append(100 * (-gain if better == "lower" else gain))
            ax.scatter(x, y, marker=marker, label=patient)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel(f"{label}: hierarchical better by, %")
    axes[0].set_yticks(range(len(readings)), [" ".join(v[:3] for v in reading) for reading in readings], fontsize=7)
    axes[0].invert_yaxis()
    axes[-1].legend(fontsize=8)
    fig.suptitle("Hierarchical against constant resistance, by reading (" + ", ".join(CHOICES) + ")", fontsize=9)
    writer.save(fig, "sensitivity.png")
    return "sensitivity.png"


def main(patients: list[str], weeks: int, out_dir: str | Path, scheduler: str | None = None, workers: int = 2,
         readings=None, calibration_file=None, **options) -> dict:
    """Run (or resume) every programme of the sweep; write sensitivity.json and sensitivity.md."""
    out_dir = Path(out_dir)
    configs = sensitivity_configs(patients, weeks, out_dir, readings, **options)
    results, wall = run_programmes(configs, calibration_file, scheduler, workers)
    rows = verdicts(results)
    summary = {"weeks": weeks, "patients": list(patients), "rows": rows,
               "hierarchical_better": sum(r["hierarchical_better"] for r in rows), "comparisons": 3 * len(rows),
               "wall_time_s": wall}
    summary["figure"] = write_figure(rows, out_dir)
    write_atomic(out_dir / "sensitivity.md", _markdown(rows, weeks))
    write_atomic(out_dir / "sensitivity.json", json.dumps(summary, indent=1))
    return summary
