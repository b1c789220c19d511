"""The console's two Bokeh pages: the live section (``/``) and the replay of finished results
(``/replay``). Each browser tab is its own Bokeh document reading the one shared
:class:`studies.console.session.Session` every 200 ms; closing a tab changes nothing else."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
from bokeh.layouts import column, row
from bokeh.models import (Button, ColumnDataSource, DataRange1d, DataTable, Div, NumberFormatter, Range1d,
                          Select, TableColumn, TextInput)
from bokeh.plotting import figure

from ..wam_patients import PATIENTS
from .session import CONTROLLERS, ConsoleError, Session

__all__ = ["live_page", "replay_page"]

EVERY = 10
"""Plotted samples: every 10th of the 2 ms loop (50 points per second per line)."""
REFRESH_MS = 200
"""How often a page takes the new samples: 5 Hz is fluid to watch, and each refresh of each
page takes time from the section's thread (docs/console.md: lag)."""


PLOT_WIDTH = 430
"""Two columns of plots beside the controls fit a 1366 px screen."""


def _plot(title: str, y_label: str, **kwargs):
    p = figure(title=title, height=230, width=PLOT_WIDTH, x_axis_label=kwargs.pop("x_label", "time / s"),
               y_axis_label=y_label, tools="pan,wheel_zoom,box_zoom,reset,save", **kwargs)
    p.toolbar.logo = None
    return p


def _waiting(plots: dict) -> None:
    """Fixed ranges while a plot has no data ({plot: (x span, y span or None)}): with none,
    Bokeh draws a plot without axes."""
    for plot, (x, y) in plots.items():
        plot.x_range = DataRange1d(start=x[0], end=x[1])
        if y is not None:
            plot.y_range = DataRange1d(start=y[0], end=y[1])


def _following(plots: dict) -> None:
    """Ranges that follow the data again (a y span of None stays as the plot has it)."""
    for plot, (_, y) in plots.items():
        plot.x_range = DataRange1d()
        if y is not None:
            plot.y_range = DataRange1d()


def live_page(session: Session):
    """A function that builds one tab's document."""

    def build(doc):
        traces = ColumnDataSource({k: [] for k in ("t", "y", "z", "speed", "f_cmd", "f_applied", "b_e", "k_e")},
                                  name="traces")
        cue = ColumnDataSource({"y": [], "z": []}, name="cue")
        targets = ColumnDataSource({"y": [], "z": [], "label": []})
        reaches = ColumnDataSource({k: [] for k in ("reach", "cycle", "completed", "S_m", "speed_cm_s", "force_N")},
                                   name="reaches")
        patient = Select(title="Virtual patient", value="R1", options=list(PATIENTS), name="patient")
        controller = Select(title="Controller", value="hierarchical", options=list(CONTROLLERS), name="controller")
        resistance = TextInput(title="Resistance, N (fixed controller, or a change while running)",
                               value="", name="resistance")
        cycles = Select(title="Cycles", value="15", options=[str(k) for k in range(1, 16)], name="cycles", width=80)
        buttons = {label: Button(label=label, name=label.lower().replace(" ", "-"), width=110)
                   for label in ("Start", "Pause", "Resume", "Stop", "Set resistance")}
        buttons["Start"].button_type, buttons["Stop"].button_type = "success", "danger"
        notice = Div(text="", name="notice", styles={"color": "#a00"})
        status = Div(text="", name="status", width=440)
        safety = Div(text="", name="safety", width=440)
        events = Div(text="", name="events", width=440)

        path = _plot("Hand path in the plane of the reach", "height z / m", x_label="sideways y / m",
                     match_aspect=True)
        path.line("y", "z", source=traces, color="#1f77b4")
        path.scatter("y", "z", source=targets, size=14, marker="square", color="#2ca02c")
        path.text("y", "z", "label", source=targets, x_offset=8)
        path.scatter("y", "z", source=cue, size=10, color="#d62728", legend_label="cue")
        speed = _plot("Hand speed", "m/s", name="speed-plot")
        speed.line("t", "speed", source=traces)
        force = _plot("Resistance", "N")
        force.line("t", "f_cmd", source=traces, color="#d62728", legend_label="commanded")
        force.line("t", "f_applied", source=traces, color="#1f77b4", legend_label="applied")
        # The estimator's start-up transient reaches -1e4 N/m: the initial view is the
        # physiological range (zoom out, or reset, to see all of it).
        impedance = _plot("Bio-impedance estimates (start-up transient off-scale)",
                          "b_e / N s/m, k_e / N/m", y_range=Range1d(-50, 400))
        impedance.line("t", "b_e", source=traces, color="#9467bd", legend_label="b_e")
        impedance.line("t", "k_e", source=traces, color="#8c564b", legend_label="k_e")
        one_decimal = NumberFormatter(format="0.0")
        table = DataTable(source=reaches, height=180, width=440, name="reach-table", index_position=None,
                          columns=[TableColumn(field=f, title=t, **({"formatter": one_decimal} if decimals else {}))
                                   for f, t, decimals in (("reach", "reach", False), ("cycle", "cycle", False),
                                                          ("completed", "completed", False), ("S_m", "S_m", True),
                                                          ("speed_cm_s", "speed cm/s", True),
                                                          ("force_N", "force N", True))])
        cursor = {"sample": 0, "reaches": 0, "section": None, "following": False}
        idle = {path: ((-0.4, 0.4), (-0.2, 0.6)), speed: ((0, 30), (0, 0.5)), force: ((0, 30), (0, 20)),
                impedance: ((0, 30), None)}
        _waiting(idle)

        def act(request):
            try:
                request()
                notice.text = ""
            except ConsoleError as exc:
                notice.text = f"Refused: {html.escape(str(exc))}"
            refresh()

        def value():
            text = resistance.value.strip()
            try:
                return None if text == "" else float(text)
            except ValueError:
                return text  # refused by the session, with its reason

        buttons["Start"].on_click(lambda: act(lambda: session.start(patient.value, controller.value, value(),
                                                                   int(cycles.value))))
        buttons["Pause"].on_click(lambda: act(session.pause))
        buttons["Resume"].on_click(lambda: act(session.resume))
        buttons["Stop"].on_click(lambda: act(lambda: session.stop()))
        buttons["Set resistance"].on_click(lambda: act(lambda: session.set_resistance(value())))

        def refresh():
            s = session.status()
            if cursor["section"] != session.section_id:  # a new section
                for source in (traces, cue, reaches, targets):
                    source.data = {k: [] for k in source.data}
                cursor.update(sample=0, reaches=0, section=session.section_id)
                if cursor["following"]:
                    _waiting(idle)
                    cursor["following"] = False
            if session.setup is not None and not targets.data["y"]:
                a, b = session.setup.x_A, session.setup.x_B
                targets.data = {"y": [a[1], b[1]], "z": [a[2], b[2]], "label": ["A", "B"]}
            new = session.traces(cursor["sample"], EVERY)
            if new["t"] and not cursor["following"]:
                _following(idle)
                cursor["following"] = True
            if new["t"]:
                p, v, F = (np.array(new[k]) for k in ("p", "v", "F"))
                traces.stream({"t": new["t"], "y": p[:, 1].tolist(), "z": p[:, 2].tolist(),
                               "speed": np.linalg.norm(v, axis=1).tolist(),
                               "f_cmd": [f[0] for f in new["f_cmd"]],
                               "f_applied": np.linalg.norm(F, axis=1).tolist(),
                               "b_e": [b[0] for b in new["b_e"]], "k_e": [k[0] for k in new["k_e"]]})
                cursor["sample"] += len(new["t"]) * EVERY
                last = new["cue"][-1]
                cue.data = {"y": [last[1]], "z": [last[2]]}
            fresh = s["reaches"][cursor["reaches"]:]
            if fresh:
                reaches.stream({k: [r[k] if r[k] is not None else float("nan") for r in fresh]
                                for k in reaches.data})
                cursor["reaches"] = len(s["reaches"])
            for div, text in ((status, _status_html(s)), (safety, f"<b>Safety:</b> {html.escape(s['safety'])}"),
                              (events, _events_html(s))):
                if div.text != text:  # every change is a message to the browser
                    div.text = text

        doc.add_root(row(
            column(row(patient, controller, cycles), resistance,
                   row(*(buttons[k] for k in ("Start", "Pause", "Resume", "Stop"))),
                   buttons["Set resistance"], notice, status, safety, events, table),
            column(path, speed), column(force, impedance)))
        doc.title = "rehab-cosim therapist console"
        refresh()
        doc.add_periodic_callback(refresh, REFRESH_MS)

    return build


def _status_html(s: dict) -> str:
    rt = s["realtime"] or {}
    stalls = rt.get("stalls", 0)
    lag = (f"lag {1e3 * rt['mean_lag_s']:.1f} ms mean, {1e3 * rt['max_lag_s']:.1f} ms worst"
           + (f" (at t = {rt['worst_at_s']:.3g} s; {stalls} stall(s) caught up)" if stalls and rt.get("kept_up", True) else "")
           + ("" if rt.get("kept_up", True) else " — the simulation cannot keep up with the "
              "wall clock: it runs as fast as it can")) if rt else ""
    therapist = s["therapist_resistance_N"]
    return (f"<b>{html.escape(s['state'])}</b>: {html.escape(s['message'])}<br>"
            f"patient {s['patient'] or '-'}, controller {s['controller'] or '-'}, "
            f"t = {s['time_s']:.1f} s, cycle {s['cycle']} of {s['cycles']}, "
            f"completed reaches {s['completed_reaches']} of {2 * s['cycles']}<br>"
            f"resistance {s['resistance_N'] if s['resistance_N'] is not None else '-'} N"
            + (f", therapist's {therapist:g} N" if therapist is not None else "")
            + (f" (WAM limit {s['robot_limit_N']:.1f} N)" if s["robot_limit_N"] else "")
            + (f"<br>{lag}" if lag else ""))


def _events_html(s: dict) -> str:
    b, k = s["trigger_bands"]["b"], s["trigger_bands"]["k"]
    rows = "".join(f"<li>t = {e['time']:.1f} s, window {e['window']}: Δb = {e['db']:.2f}, "
                   f"Δk = {e['dk']:.2f} → <b>{e['decision']}</b></li>" for e in s["trigger_events"])
    return (f"<b>Impedance trigger</b> (bands: Δb in {b}, Δk in {k}):"
            f"<ul>{rows or '<li>no window compared yet</li>'}</ul>")


# ---------------------------------------------------------------------- replay
def replay_page(root: Path):
    """A function that builds the replay document of the results under ``root``."""

    def build(doc):
        parts = [f"<h2>Replay of {html.escape(root.name)}</h2>"]
        summary = _read(root / "summary.json")
        if summary and "table3" in summary:
            parts.append(_table3_html(summary["table3"]))
        parts += [_figure_html(path) for path in sorted(root.glob("*.png"))]
        programmes = sorted({p.parent for p in root.glob("*/*/section_*.json")})
        for directory in programmes:
            parts.append(_programme_html(root, directory))
        doc.add_root(Div(text="".join(parts), name="replay", width=1100))
        if programmes:
            doc.add_root(_programme_course(root, programmes))
        sections = sorted(root.glob("section_*/summary.json"))
        if sections:
            doc.add_root(_section_browser(root, sections))
        doc.title = f"rehab-cosim replay: {root.name}"

    return build


def _read(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _table3_html(rows: list[dict]) -> str:
    body = "".join(
        f"<tr><td>{r['patient']}</td><td>{r['controller']}</td><td>{html.escape(r['measure'])}</td>"
        f"<td>{r['pre']:.1f} / {r['paper_pre']}</td><td>{r['post']:.1f} / {r['paper_post']}</td>"
        f"<td>{100 * r['relative_difference_post']:+.0f} %</td><td>{'yes' if r['improved'] else 'no'}</td></tr>"
        for r in rows)
    return ("<h3>Table 3: pre and post training, ours against the paper</h3>"
            "<table id='table3' border='1' cellpadding='3'><tr><th>patient</th><th>controller</th>"
            "<th>measure</th><th>pre (ours / paper)</th><th>post (ours / paper)</th>"
            f"<th>post vs paper</th><th>improved</th></tr>{body}</table>")


def _figure_html(path: Path) -> str:
    """A figure the results directory holds, served by the console's API (api/replay/NAME)."""
    name = html.escape(path.name)
    return (f"<figure><img src='api/replay/{name}' alt='{name}' style='max-width:1080px'/>"
            f"<figcaption>{html.escape(path.stem.replace('_', ' '))}</figcaption></figure>")


def _programme_html(root: Path, directory: Path) -> str:
    """Section by section: base resistance, speed, S_m, strength, trigger decisions."""
    rows = []
    for path in sorted(directory.glob("section_*.json")):
        r = _read(path) or {}
        decisions = ", ".join(e.get("decision", "?") for e in r.get("trigger_events", [])) or "-"
        strength = _strength(r)
        rows.append(f"<tr><td>{r.get('index', path.stem)}</td><td>{r.get('day', '')}</td>"
                    f"<td>{_fmt(r.get('resistance_N'))}</td><td>{_fmt(r.get('vbar_cm_s'))}</td>"
                    f"<td>{_fmt(r.get('S_m_mean'))}</td><td>{_fmt(strength)}</td><td>{decisions}</td></tr>")
    name = " ".join(directory.relative_to(root).parts)
    return (f"<h3>{html.escape(name)}</h3><table border='1' cellpadding='2'><tr><th>section</th>"
            "<th>day</th><th>base resistance N</th><th>speed cm/s</th><th>S_m</th><th>strength N</th>"
            f"<th>trigger</th></tr>{''.join(rows)}</table>")


def _programme_course(root: Path, programmes: list[Path]):
    """Pick a programme: its base resistance, speed and strength section by section."""
    names = [" ".join(d.relative_to(root).parts) for d in programmes]
    pick = Select(title="Programme", value=names[0], options=names, name="programme")
    source = ColumnDataSource({"section": [], "resistance": [], "speed": [], "strength": []},
                              name="programme-course")
    plot = _plot("Section by section", "N, cm/s", x_label="section")
    plot.line("section", "resistance", source=source, color="#d62728", legend_label="base resistance N")
    plot.line("section", "speed", source=source, color="#1f77b4", legend_label="mean speed cm/s")
    plot.line("section", "strength", source=source, color="#2ca02c", legend_label="strength N")

    def show(name: str):
        records = [_read(p) or {} for p in sorted(programmes[names.index(name)].glob("section_*.json"))]
        nan = float("nan")
        source.data = {"section": list(range(1, len(records) + 1)),
                       "resistance": [r.get("resistance_N", nan) for r in records],
                       "speed": [r.get("vbar_cm_s", nan) for r in records],
                       "strength": [_strength(r) or nan for r in records]}

    pick.on_change("value", lambda attr, old, new: show(new))
    show(names[0])
    return column(pick, plot)


def _strength(record: dict):
    state = record.get("patient_state", {})
    return state.get("F_max_N", state.get("F_max"))


def _fmt(value) -> str:
    return f"{value:.1f}" if isinstance(value, (int, float)) else "-"


def _section_browser(root: Path, sections: list[Path]):
    """Finished console sections: pick one to see its traces."""
    names = [p.parent.name for p in sections]
    pick = Select(title="Section", value=names[-1], options=names, name="section")
    source = ColumnDataSource({"t": [], "f_cmd": [], "speed": []}, name="replay-traces")
    info = Div(text="", width=520)
    speed = _plot("Hand speed", "m/s")
    speed.line("t", "speed", source=source)
    force = _plot("Commanded resistance", "N")
    force.line("t", "f_cmd", source=source, color="#d62728")

    def show(name: str):
        directory = root / name
        summary = _read(directory / "summary.json") or {}
        with np.load(directory / "traces.npz") as tr:
            source.data = {"t": tr["time"].tolist(), "f_cmd": tr["therapist.f"][:, 0].tolist(),
                           "speed": np.linalg.norm(tr["wam.v"], axis=1).tolist()}
        reaches = summary.get("reaches", [])
        info.text = (f"<b>{html.escape(name)}</b>: {html.escape(summary.get('config', {}).get('patient', '?'))}, "
                     f"{html.escape(str(summary.get('controller')))}, {sum(r['completed'] for r in reaches)} of "
                     f"{len(reaches)} reaches completed")

    pick.on_change("value", lambda attr, old, new: show(new))
    show(names[-1])
    return column(pick, info, row(speed, force))
