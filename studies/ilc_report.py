"""Convergence report for any plant and learning law, from a TOML file
(``rehab-cosim report convergence CONFIG.toml``).

It linearises the plant FMU (or the FMU built from a Modelica class) at its initial state,
closes the feedback around it, designs the learning block, analyses it (lifted and frequency
checks, the failing band and the design that would fix it), co-simulates the iterations
through the master with the FMU itself, and writes report.html (self-contained) and
summary.json: the predicted error norm of every iteration beside the co-simulated one.

The file (paths relative to it; docs/ilc.md has a full example)::

    [plant]
    fmu = "plant.fmu"            # or: modelica = "Exoskeleton5DOF"
    inputs = ["torque_1"]        # the inputs the learnt (and feedback) input drives
    outputs = ["angle_1"]        # the tracked outputs
    rates = ["rate_1"]           # their rates, if the feedback has a D term
    interface = "auto"           # auto | cs | me
    feedthrough = false          # default: false when the linearised D is 0, else the FMU's
    [plant.start]                # start values and parameters (optional)
    damping = 0.5

    [reference]                  # one of: a sine per output, a CSV, a Python function
    sine = { amplitude = 0.2, frequency_hz = 1.0 }
    # csv = "reference.csv"      # columns: time, then one per output
    # function = "package.module:function"   # f(t) -> one value per output

    [feedback]                   # optional: u = u_ff + kp (r - y) + kd (r' - y')
    kp = [10.0]
    kd = [1.0]

    [learning]
    law = "p-type"               # p-type | inversion | norm-optimal
    gain = 20.0                  # p-type: default from the frequency condition (controllers.ilc_design.default_gain)
    lead = 1                     # p-type: default the relative degree
    q_filter_hz = 5.0            # p-type, inversion: zero-phase Q, or "auto" (from the analysis)
    S = 1e-6                     # norm-optimal: weights Q, S, R
    delta = 0.2                  # the multiplicative model error the robustness is stated for

    [trial]
    duration = 2.0
    step = 1e-3
    iterations = 10
"""

from __future__ import annotations

import base64
import html
import importlib
import io
import json
import math
import time
import tomllib
from pathlib import Path

import control
import numpy as np

from controllers.ilc_design import inversion_design, lead_design, norm_optimal, q_filter_design
from cosim.analysis.fmu_linearize import LinearizationError, linearize_fmu
from cosim.analysis.linearize import discretize
from cosim.atomic import write_atomic
from cosim.blocks import PDController, Sum, Table
from cosim.errors import UsageError, close_matches
from cosim.master import Master, Wiring
from cosim.plant import Plant, PlantError, PortMap, chosen_interface

__all__ = ["ReportConfig", "ReportConfigError", "load_config", "run_report"]

LAWS = ("p-type", "inversion", "norm-optimal")


class ReportConfigError(UsageError):
    """The TOML file cannot describe a report: names the file and the entry."""


class ReportConfig:
    """A parsed and checked report TOML (see the module docstring)."""

    KEYS = {"plant": {"fmu", "modelica", "inputs", "outputs", "rates", "interface", "feedthrough", "start"},
            "reference": {"sine", "csv", "function"}, "feedback": {"kp", "kd"},
            "learning": {"law", "gain", "lead", "q_filter_hz", "delta", "Q", "S", "R"},
            "trial": {"duration", "step", "iterations"}}

    def __init__(self, data: dict, path: Path):
        self.path, self.base = path, path.parent
        self.data = data
        self._check_keys()
        plant, trial = self._table("plant"), self._table("trial")
        self.learning, self.feedback = self._table("learning"), data.get("feedback")
        self.inputs, self.outputs = self._names(plant, "inputs"), self._names(plant, "outputs")
        self.rates = self._names(plant, "rates") if "rates" in plant else []
        self.interface = plant.get("interface", "auto")
        self.start = dict(plant.get("start", {}))
        self.feedthrough = plant.get("feedthrough")
        if self.feedthrough is not None and not isinstance(self.feedthrough, bool):
            self.fail("[plant] feedthrough must be true or false")
        if ("fmu" in plant) == ("modelica" in plant):
            self.fail("[plant] needs one of fmu = \"...\" or modelica = \"Class\"")
        self.fmu = self.base / plant["fmu"] if "fmu" in plant else None
        self.modelica = plant.get("modelica")
        self.duration = self._number(trial, "duration", "trial")
        self.step = self._number(trial, "step", "trial")
        self.iterations = int(self._number(trial, "iterations", "trial", integer=True))
        if not 0 < self.step <= self.duration:
            self.fail("[trial] needs 0 < step <= duration")
        self.law = self.learning.get("law", "p-type")
        if self.law not in LAWS:
            self.fail(f"[learning] law must be one of {', '.join(LAWS)}, not {self.law!r}")
        self.delta = self._number(self.learning, "delta", "learning", default=0.2)
        self.reference = self._table("reference")
        if self.feedback is not None:
            if "kd" in self.feedback and len(self.rates) != len(self.outputs):
                self.fail("[feedback] kd needs [plant] rates, one per output")

    def _check_keys(self) -> None:
        """A misspelt table or entry is named as such (not reported as a missing one)."""
        for key in self.data:
            if key not in self.KEYS:
                self._unknown(key, self.KEYS, "table")
        for table, known in self.KEYS.items():
            entries = self.data.get(table)
            for key in entries if isinstance(entries, dict) else ():
                if key not in known:
                    self._unknown(key, known, "entry", f"[{table}] ")

    def _unknown(self, key: str, known, what: str, where: str = "") -> None:
        close = close_matches(key, known, n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else f" ({', '.join(sorted(known))})"
        self.fail(f"{where}has an unknown {what} {key!r}{hint}")

    @property
    def samples(self) -> int:
        return int(round(self.duration / self.step)) + 1

    def fail(self, message: str):
        raise ReportConfigError(f"{self.path}: {message}")

    def _table(self, name: str) -> dict:
        table = self.data.get(name)
        if not isinstance(table, dict):
            self.fail(f"missing [{name}] table")
        return table

    def _names(self, table: dict, key: str) -> list[str]:
        names = table.get(key)
        if isinstance(names, str):
            names = [names]
        if not names or not all(isinstance(n, str) for n in names):
            self.fail(f"[plant] {key} must be a list of FMU variable names")
        return names

    def _number(self, table: dict, key: str, where: str, default=None, integer: bool = False):
        value = table.get(key, default)
        if value is None:
            self.fail(f"[{where}] needs {key}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or value <= 0 or (integer and int(value) != value):
            self.fail(f"[{where}] {key} must be a positive {'integer' if integer else 'number'}, not {value!r}")
        return value

    def gains(self, key: str) -> np.ndarray:
        values = np.atleast_1d(np.asarray(self.feedback.get(key, [0.0] * len(self.outputs)), float))
        if values.size != len(self.outputs) or not np.isfinite(values).all():
            self.fail(f"[feedback] {key} needs one finite number per output")
        return values


def load_config(path: str | Path) -> ReportConfig:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ReportConfigError(f"{path}: cannot read the report configuration: {exc}") from None
    return ReportConfig(data, path)


# ---------------------------------------------------------------------- the pieces
def plant_fmu(config: ReportConfig, out_dir: Path) -> Path:
    if config.fmu is not None:
        if not config.fmu.exists():
            config.fail(f"[plant] fmu {config.fmu} not found")
        return config.fmu
    from cosim.export import build

    return build(config.modelica, 2, out_dir / "fmu").path


def reference_samples(config: ReportConfig, times: np.ndarray) -> np.ndarray:
    """The reference on the trial's samples, (samples, outputs)."""
    ref, n = config.reference, len(config.outputs)
    if sum(k in ref for k in ("sine", "csv", "function")) != 1:
        config.fail("[reference] needs exactly one of sine, csv, function")
    if "sine" in ref:
        s = ref["sine"]
        a, f, offset = (np.broadcast_to(np.asarray(s.get(k, d), float), (n,))
                        for k, d in (("amplitude", 1.0), ("frequency_hz", 1.0), ("offset", 0.0)))
        values = offset + a * np.sin(2 * np.pi * f * times[:, None])
    elif "csv" in ref:
        path = config.base / ref["csv"]
        try:
            table = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        except (OSError, ValueError) as exc:
            config.fail(f"[reference] cannot read {path}: {exc}")
        if table.shape[1] != n + 1:
            config.fail(f"[reference] {path.name} has {table.shape[1]} columns; time and {n} are needed")
        values = np.column_stack([np.interp(times, table[:, 0], table[:, 1 + j]) for j in range(n)])
    else:
        module, _, name = str(ref["function"]).partition(":")
        try:
            function = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError, ValueError) as exc:
            config.fail(f"[reference] function {ref['function']!r} cannot be imported: {exc}")
        values = np.array([np.atleast_1d(np.asarray(function(t), float)) for t in times])
    values = np.asarray(values, float).reshape(len(times), -1)
    if values.shape[1] != n or not np.isfinite(values).all():
        config.fail(f"[reference] must give {n} finite value(s) per sample")
    return values


def interface(config: ReportConfig, fmu: Path) -> str:
    """The one interface ("cs" or "me") both the linearisation and the co-simulation go
    through: the TOML's; for "auto", Model Exchange for a model built here (exact Jacobians),
    else the plant's own choice (CS if offered). A CS FMU's embedded solver and our ME
    integrator are different discretisations of the model: linearised through one and
    co-simulated through the other, a linear plant looked as if it departed from its model."""
    if config.modelica is not None and config.interface == "auto":
        return "me"
    try:
        return chosen_interface(fmu, config.interface)
    except PlantError as exc:
        config.fail(f"[plant] {exc}")


def model(config: ReportConfig, fmu: Path) -> control.StateSpace:
    """The discrete model from the learnt input to the tracked outputs, feedback closed
    (``config.interface`` resolved by :func:`interface`)."""
    try:
        sys = linearize_fmu(fmu, config.inputs, config.outputs + config.rates, interface=config.interface,
                            step=config.step, samples=config.samples)  # (CS: the trial's Markov parameters)
    except LinearizationError as exc:
        config.fail(f"[plant] {exc}")
    identified = sys
    sys = sys if sys.isdtime(strict=True) else discretize(sys, config.step)
    if config.feedthrough is None and not np.any(sys.D):
        config.feedthrough = False  # the outputs do not depend on the inputs at the same instant
    n = len(config.outputs)
    if config.feedback is not None:
        K = np.hstack([np.diag(config.gains("kp")), np.diag(config.gains("kd")) if config.rates else
                       np.zeros((n, 0))])
        if len(config.inputs) != n:
            config.fail("[feedback] needs as many plant inputs as outputs")
        sys = control.feedback(sys, control.ss([], [], [], K, config.step))
    model = control.ss(sys.A, sys.B, sys.C[:n], sys.D[:n], config.step)
    model.markov_error = getattr(identified, "markov_error", 0.0)  # (identified through CS)
    return model


def design(config: ReportConfig, G: control.StateSpace):
    """The learning law the TOML asks for, as a :class:`controllers.ilc_design.Design`."""
    law, n = config.learning, config.samples
    q = law.get("q_filter_hz")
    cutoff = None if q in (None, "auto") else float(q)
    try:
        if config.law == "norm-optimal":
            return norm_optimal(G, n, law.get("Q", 1.0), law.get("S", 1e-6), law.get("R", 0.0), config.delta)
        if config.law == "inversion":
            d = inversion_design(G, n, float(law.get("gain", 1.0)), cutoff, config.delta)
        else:
            gain = law.get("gain")
            d = lead_design(G, n, None if gain is None else np.asarray(gain, float), law.get("lead"),
                            cutoff, config.delta)
        return q_filter_design(G, d.law, config.delta) if q == "auto" else d
    except (ValueError, TypeError) as exc:
        config.fail(f"[learning] {exc}")


def cosimulate(config: ReportConfig, fmu: Path, law, times: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Error r - y of every iteration through the master, (iterations, samples, outputs);
    ``reference`` sampled at ``times``."""
    n, h = len(config.outputs), config.step
    ports = PortMap(inputs={"u": config.inputs},
                    outputs={"y": config.outputs, **({"yd": config.rates} if config.rates else {})},
                    start=config.start, feedthrough=config.feedthrough)
    w = Wiring()
    w.add("plant", Plant(fmu, ports, interface=config.interface))
    w.add("reference", Table(times, reference, h))
    w.add("learning", law)
    w.connect("reference.y", "learning.r")
    w.connect("plant.y", "learning.y")
    if config.feedback is None:
        w.connect("learning.u", "plant.u")
    else:
        rate = np.gradient(reference, h, axis=0)
        w.add("reference_rate", Table(times, rate, h))
        w.add("feedback", PDController(config.gains("kp"), config.gains("kd"), h, n))
        w.add("sum", Sum(n, h))
        for src, dst in [("reference.y", "feedback.r"), ("reference_rate.y", "feedback.r_dot"),
                         ("plant.y", "feedback.y"), ("feedback.u", "sum.a"), ("learning.u", "sum.b"),
                         ("sum.y", "plant.u")]:
            w.connect(src, dst)
        w.connect("plant.yd" if config.rates else "reference_rate.y", "feedback.y_dot")
    master = Master(w, h, record=["plant.y"], progress=False)
    errors = []
    for _ in range(config.iterations):
        result = master.run_trial(config.duration)
        errors.append(reference - result["plant.y"].reshape(len(reference), n))
    return np.array(errors)


MODEL_AGREEMENT = 0.5
"""Predicted and co-simulated error norms further apart than this (relative) are flagged."""
NORM_OPTIMAL_VERDICT = "norm-optimal: the error 2-norm falls at every trial on the model"


def suggestion(analysis, predicted: np.ndarray, cosimulated: np.ndarray, difference: np.ndarray) -> str:
    """Which design would fix a failing law, and whether the model can be trusted
    (``difference``: |predicted - co-simulated| / co-simulated per iteration)."""
    worst = int(np.argmax(difference))
    if difference[worst] > MODEL_AGREEMENT:
        return (f"first make the model fit: at iteration {worst + 1} the co-simulated error norm is "
                f"{cosimulated[worst]:.3g} against {predicted[worst]:.3g} predicted, so the plant "
                "departs from its linearisation at the initial state (linearise where it operates, "
                "close more of it by feedback, or weight the law more cautiously: a larger S)")
    return _fix(analysis)


def _fix(analysis) -> str:
    if analysis is None or analysis.monotonic:
        return "none needed: the law converges monotonically on the model"
    if analysis.freq_sup < 1.0:
        return ("the law converges in the long-trial sense but its lifted sigma_max is above 1: "
                "expect a transient; norm-optimal ILC converges monotonically")
    if analysis.q_cutoff_hz is not None:
        return (f"a zero-phase Q-filter at {analysis.q_cutoff_hz:.3g} Hz (q_filter_hz = \"auto\") "
                "restores |Q|^2 |T| < 1, giving up learning above it; or norm-optimal ILC")
    return ("the law fails at zero frequency, where no low-pass Q-filter helps: lower the gain, "
            "or use plant inversion (minimum-phase models) or norm-optimal ILC")


# ---------------------------------------------------------------------- the report
def run_report(config_path: str | Path, out_dir: str | Path) -> dict:
    """Build, analyse, co-simulate and write report.html + summary.json; returns the summary."""
    start = time.perf_counter()
    config = load_config(config_path)
    out_dir = Path(out_dir)
    fmu = plant_fmu(config, out_dir)
    config.interface = interface(config, fmu)
    G = model(config, fmu)
    chosen = design(config, G)
    times = np.arange(config.samples) * config.step
    reference = reference_samples(config, times)
    errors = cosimulate(config, fmu, chosen.law, times, reference)
    e1 = errors[0]
    if chosen.analysis is not None:
        predicted = chosen.analysis.predict(e1, config.iterations)
    else:
        predicted = chosen.law.design.predict(e1, config.iterations)
    cosimulated = np.linalg.norm(errors.reshape(config.iterations, -1), axis=1)
    difference = np.abs(predicted - cosimulated) / np.maximum(cosimulated, 1e-300)
    a = chosen.analysis
    summary = {
        "config": str(config.path), "plant": str(fmu.name), "law": config.law,
        "interface": config.interface,
        "q_filter_hz": getattr(chosen.law, "q_filter_hz", None),
        "lead": chosen.law.design.shift if config.law == "norm-optimal" else chosen.law.lead,
        "model": {"states": G.nstates, "inputs": G.ninputs, "outputs": G.noutputs, "dt": config.step},
        "design": chosen.summary(),
        "failing_band_hz": a.failing_band_hz if a is not None else [],
        "suggestion": suggestion(a, predicted, cosimulated, difference),
        "predicted_error_norm": predicted.tolist(),
        "cosimulated_error_norm": cosimulated.tolist(),
        "relative_difference": difference.tolist(),
        "wall_time_s": time.perf_counter() - start,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "summary.json", json.dumps(summary, indent=1))
    write_atomic(out_dir / "report.html", _html(summary, a))
    return summary


def _figure(summary: dict, analysis) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = 2 if analysis is not None else 1
    fig, axes = plt.subplots(1, panels, figsize=(6 * panels, 3.6), squeeze=False)
    it = np.arange(1, len(summary["predicted_error_norm"]) + 1)
    ax = axes[0, 0]
    ax.semilogy(it, summary["predicted_error_norm"], "o-", ms=3, label="predicted (linear model)")
    ax.semilogy(it, summary["cosimulated_error_norm"], "s--", ms=3, label="co-simulated (FMU)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("||e||_2")
    ax.legend(fontsize=7)
    if analysis is not None:
        ax = axes[0, 1]
        f = analysis.frequencies_hz
        ax.loglog(f[1:], analysis.gain[1:], label="|Q|-weighted |T|, T = 1 - L P")
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_xlabel("frequency / Hz")
        ax.legend(fontsize=7)
    for axis in axes.ravel():
        axis.grid(alpha=0.3, which="both")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode()


def _html(summary: dict, analysis) -> str:
    d = summary["design"]
    rows = "".join(f"<tr><td>{k + 1}</td><td>{p:.6g}</td><td>{c:.6g}</td><td>{r:.2%}</td></tr>"
                   for k, (p, c, r) in enumerate(zip(summary["predicted_error_norm"],
                                                     summary["cosimulated_error_norm"],
                                                     summary["relative_difference"])))
    verdict = d.get("verdict", NORM_OPTIMAL_VERDICT)
    band = ", ".join(f"{a:.3g}-{b:.3g} Hz" for a, b in summary["failing_band_hz"]) or "none"
    facts = "".join(f"<li>{html.escape(k)}: {html.escape(str(v))}</li>" for k, v in d.items())
    return "\n".join([
        "<html><head><meta charset='utf-8'><title>ILC convergence report</title></head><body>",
        f"<h1>ILC convergence report: {html.escape(summary['plant'])}, {html.escape(summary['law'])}</h1>",
        f"<p><b>{html.escape(verdict)}.</b> Failing band: {band}. Suggested: "
        f"{html.escape(summary['suggestion'])}.</p>",
        f"<ul>{facts}</ul>",
        f"<img src='data:image/png;base64,{_figure(summary, analysis)}'/>",
        "<table border='1'><tr><th>iteration</th><th>predicted ||e||</th><th>co-simulated ||e||</th>"
        f"<th>difference</th></tr>{rows}</table>",
        "</body></html>"])
