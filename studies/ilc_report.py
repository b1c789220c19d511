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

import importlib
import json
import math
import time
import tomllib
from pathlib import Path

import control
import numpy as np

from controllers.ilc_design import inversion_design, lead_design, norm_optimal, q_filter_design
from cosim import __version__
from cosim.analysis.fmu_linearize import LinearizationError, linearize_fmu
from cosim.analysis.linearize import discretize
from cosim.atomic import write_atomic
from cosim.blocks import PDController, Sum, Table
from cosim.errors import UsageError, close_matches
from cosim.master import Master, Wiring
from cosim.plant import Plant, PlantError, PortMap, chosen_interface

from .report_page import Page, gain_limits, number, pyplot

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


def cosimulate(config: ReportConfig, fmu: Path, law, times: np.ndarray, reference: np.ndarray) -> dict:
    """Every iteration through the master: {"error": r - y, "output": y} (iterations,
    samples, outputs) and {"input": the learnt feed-forward} (iterations, samples, inputs);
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
    from tqdm import tqdm

    master = Master(w, h, record=["plant.y", "learning.u"], progress=False)
    outputs, inputs = [], []
    for _ in tqdm(range(config.iterations), desc="co-simulating", unit="trial", disable=None, leave=False):
        result = master.run_trial(config.duration)
        outputs.append(result["plant.y"].reshape(len(reference), n))
        inputs.append(result["learning.u"].reshape(len(reference), -1))
    master.close()
    outputs = np.array(outputs)
    return {"error": reference - outputs, "output": outputs, "input": np.array(inputs)}


MODEL_AGREEMENT = 0.5
"""Predicted and co-simulated error norms further apart than this (relative) are flagged."""
NORM_OPTIMAL_VERDICT = "the error 2-norm falls at every trial on the model (norm-optimal ILC is monotone by construction)"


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
    runs = cosimulate(config, fmu, chosen.law, times, reference)
    errors = runs["error"]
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
    summary["units"] = units(fmu, config)
    write_report_page(summary, config, chosen, times, reference, runs, out_dir)
    return summary


def units(fmu: Path, config: ReportConfig) -> dict:
    """The FMU's units of the tracked outputs and the learnt inputs ("" where it gives none)."""
    from fmpy import read_model_description

    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}

    def unit(name):
        v = variables.get(name)
        declared = getattr(v, "declaredType", None)
        return (getattr(v, "unit", None) or getattr(declared, "unit", None) or "") if v else ""

    return {"outputs": [unit(n) for n in config.outputs], "inputs": [unit(n) for n in config.inputs]}


def _label(names: list[str], units: list[str]) -> str:
    shown = sorted({u for u in units if u})
    return ", ".join(names[:3]) + ("..." if len(names) > 3 else "") + (f" / {', '.join(shown)}" if shown else "")


def write_report_page(summary: dict, config: ReportConfig, chosen, times, reference, runs, out_dir: Path) -> Path:
    """report.html with its figures (figures/*.png, .svg, .pdf) in ``out_dir``."""
    a, d = chosen.analysis, summary["design"]
    verdict = d.get("verdict", NORM_OPTIMAL_VERDICT)
    fits = max(summary["relative_difference"]) <= MODEL_AGREEMENT
    page = Page(f"ILC convergence report: {summary['plant']}",
                f"{config.law} law, {config.iterations} trials of {number(config.duration)} s at a "
                f"{number(config.step * 1e3)} ms step; rehab-cosim {__version__}", out_dir)
    page.paragraph(f"Verdict: the law {verdict}. Suggested: {summary['suggestion']}.",
                   "verdict" if (a is None or a.monotonic) and fits else "verdict warn")
    page.heading("Configuration")
    page.table(["quantity", "value", "meaning"], _configuration_rows(summary, config, chosen), notes={2})
    page.heading("Analysis on the linear model")
    page.table(["quantity", "value", "meaning"], _analysis_rows(summary, a), numeric={1}, notes={2})
    page.heading("Error norm per trial")
    unit = _label(config.outputs, summary["units"]["outputs"]).partition(" / ")[2]
    page.paragraph("||e||_2 = (sum over the trial's samples t_k and tracked outputs j of "
                   f"e_j(t_k)^2)^(1/2), e = r - y{f', in {unit}' if unit else ''}; the prediction "
                   "runs the linear model from the first trial's co-simulated error.")
    page.figure(_norm_figure(summary), "error_norm", "Predicted and co-simulated error 2-norm per trial.")
    page.table(["trial", "predicted ||e||_2", "co-simulated ||e||_2", "relative difference"],
               [[k + 1, p, c, r] for k, (p, c, r) in enumerate(zip(summary["predicted_error_norm"],
                                                                    summary["cosimulated_error_norm"],
                                                                    summary["relative_difference"]))],
               numeric={0, 1, 2, 3})
    frequency = _frequency_figure(summary, config, chosen)
    if frequency is not None:
        page.heading("Frequency domain")
        page.figure(*frequency)
    page.heading("Trajectories")
    page.figure(_trajectory_figure(summary, config, times, reference, runs), "trajectories",
                "Reference and output, tracking error and learnt input over the trial, for the "
                "first, a middle and the last trial (first output and input channel).")
    return page.write()


def _configuration_rows(summary: dict, config: ReportConfig, chosen) -> list[list]:
    law = chosen.law
    rows = [["plant", f"{summary['plant']} ({'Co-Simulation' if config.interface == 'cs' else 'Model Exchange'})",
             "linearised and co-simulated through this one interface"],
            ["learnt input(s)", _label(config.inputs, summary["units"]["inputs"]), "the FMU inputs the law drives"],
            ["tracked output(s)", _label(config.outputs, summary["units"]["outputs"]), "the FMU outputs it tracks"],
            ["linear model", f"{summary['model']['states']} states, sampled at {number(config.step * 1e3)} ms",
             "from the learnt input to the tracked output, feedback closed"]]
    if config.feedback is not None:
        kp, kd = (", ".join(number(v) for v in config.gains(k)) for k in ("kp", "kd"))
        rows.append(["feedback", f"kp = {kp}; kd = {kd}", "u = u_ff + kp (r - y) + kd (r' - y')"])
    if config.law == "norm-optimal":
        rows.append(["weights", f"Q = {number(config.learning.get('Q', 1.0))}, S = {number(config.learning.get('S', 1e-6))}, "
                                f"R = {number(config.learning.get('R', 0.0))}",
                     "minimises Q ||e_{k+1}||^2 + S ||u_{k+1} - u_k||^2 + R ||u_{k+1}||^2 each trial"])
    else:
        gain = np.atleast_2d(law.operators.L.D) if law.operators.L.nstates == 0 else None
        rows.append(["gain", ", ".join(number(v) for v in gain.ravel()) if gain is not None else
                     f"a system of {law.operators.L.nstates} states",
                     "given in the TOML" if "gain" in config.learning else "default: from the frequency-domain condition"])
    rows.append(["lead", f"{summary['lead']} sample(s) = {number(summary['lead'] * config.step * 1e3)} ms",
                 "the law learns from the error this far ahead"])
    q = summary["q_filter_hz"]
    rows.append(["Q-filter", f"{number(q)} Hz (2nd-order Butterworth, zero phase)" if q else "none",
                 "learning above the cut-off is given up for convergence"])
    rows.append(["model error for robustness", f"|Delta| <= {number(config.delta)}", "multiplicative: plant = model (1 + Delta)"])
    return rows


def _analysis_rows(summary: dict, a) -> list[list]:
    d = summary["design"]
    robust = ("per-trial factor of the error at the worst frequency for any model error within the "
              "bound; at most 1: no frequency grows. Exactly 1: at that frequency the law does not "
              "learn (the model's gain is negligible there), so the error neither grows nor falls")
    rows = [["robust factor", d.get("robust_factor"), robust]]
    if a is None:
        return rows
    band = ", ".join(f"{number(lo, 3)}-{number(hi, 3)} Hz" for lo, hi in a.failing_band_hz) or "none"
    return [["spectral radius of T (lifted)", a.spectral_radius, "below 1: the error converges over trials (in the end)"],
            ["sigma_max of T (lifted)", a.lifted_sigma_max, "below 1: every trial reduces the error norm (monotonic)"],
            ["sup over frequency of |Q|^2 |T|", a.freq_sup, "below 1: monotonic for long trials; T = 1 - L z^lead P"],
            ["failing band", band, "frequencies where |Q|^2 |T| >= 1: errors there grow each trial"],
            ["converges monotonically", bool(a.monotonic), ""],
            ["converges asymptotically", bool(a.asymptotic), ""], *rows]


def _norm_figure(summary: dict):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    it = np.arange(1, len(summary["predicted_error_norm"]) + 1)
    norms = np.concatenate([summary["predicted_error_norm"], summary["cosimulated_error_norm"]])
    plot = ax.semilogy if norms.min() > 0 and norms.max() > 10 * norms.min() else ax.plot
    plot(it, summary["predicted_error_norm"], "o-", ms=4, label="predicted (linear model)")
    plot(it, summary["cosimulated_error_norm"], "s--", ms=4, label="co-simulated (FMU)")
    if plot is ax.plot:
        ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_xlabel("trial")
    ax.set_ylabel("error 2-norm")
    ax.set_xticks(it)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _frequency_figure(summary: dict, config: ReportConfig, chosen):
    """|Q|^2 |T| over the band a trial resolves (1 / duration to Nyquist), the failing band
    shaded; for norm-optimal ILC (SISO) its per-trial factor with and without model error."""
    plt = pyplot()
    a = chosen.analysis
    low, nyquist = 1.0 / config.duration, 0.5 / config.step
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    if a is not None:
        f, gain = a.frequencies_hz, a.gain
        keep = (f >= low) & (f <= nyquist)
        ax.loglog(f[keep], gain[keep], lw=1.4, label="|Q|^2 |T|,  T = 1 - L z^lead P")
        for lo, hi in a.failing_band_hz:
            ax.axvspan(max(lo, low), hi, color="#bf3989", alpha=0.12, lw=0)
        if summary["q_filter_hz"]:
            ax.axvline(summary["q_filter_hz"], color="#57606a", ls=":", lw=1, label="Q cut-off")
        values = gain[keep][np.isfinite(gain[keep]) & (gain[keep] > 0)]
        caption = ("Convergence over frequency: below 1 the error at that frequency falls each "
                   "trial; shaded where it grows.")
    else:
        design = chosen.law.design
        try:
            f = np.geomspace(low, nyquist, 800)
            ax.semilogx(f, design.robust_factor(0.0, f), lw=1.4, label="per-trial factor, exact model")
            ax.semilogx(f, design.robust_factor(config.delta, f), lw=1.4, ls="--",
                        label=f"worst with |Delta| <= {number(config.delta)}")
        except ValueError:
            plt.close(fig)
            return None  # a MIMO or time-varying design has no single frequency response
        values = np.array([0.0, 1.0])
        caption = ("Norm-optimal ILC over frequency: the factor by which each trial scales the "
                   "error at that frequency; 1 where the model's gain is too small to learn.")
    ax.axhline(1.0, color="k", ls="--", lw=0.8)
    if values.size:
        ax.set_ylim(*gain_limits(values))
    ax.set_xlim(low, nyquist)
    ax.set_xlabel("frequency / Hz")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, "frequency", caption


def _trajectory_figure(summary: dict, config: ReportConfig, times, reference, runs):
    plt = pyplot()
    trials = sorted({0, (config.iterations - 1) // 2, config.iterations - 1})
    out_unit = summary["units"]["outputs"][0]
    in_unit = summary["units"]["inputs"][0]
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.2), sharex=True)
    axes[0].plot(times, reference[:, 0], "k", lw=1.6, label="reference")
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(trials)))
    for colour, k in zip(colours, trials):
        label = f"trial {k + 1}"
        axes[0].plot(times, runs["output"][k][:, 0], color=colour, lw=1.0, label=label)
        axes[1].plot(times, runs["error"][k][:, 0], color=colour, lw=1.0, label=label)
        axes[2].plot(times, runs["input"][k][:, 0], color=colour, lw=1.0, label=label)
    for ax, name, unit in ((axes[0], config.outputs[0], out_unit), (axes[1], "error", out_unit),
                           (axes[2], f"learnt {config.inputs[0]}", in_unit)):
        ax.set_ylabel(f"{name}" + (f" / {unit}" if unit else ""))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4)
    axes[2].set_xlabel("time / s")
    fig.tight_layout()
    return fig
