"""Co-simulation results: named time and signal columns per trial, saved atomically.

The file format is one ``.npz`` archive (open, readable by numpy alone): for trial *k* the
arrays ``trial{k}/time`` and ``trial{k}/<signal>``, plus ``metadata.json``, a JSON document
with the run's and each trial's metadata.
"""

from __future__ import annotations

import csv
import html
import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import write_atomic

__all__ = ["TrialResult", "Results"]


@dataclass
class TrialResult:
    """One trial: ``time`` (n,) and ``signals[name]`` (n, size)."""

    time: np.ndarray
    signals: dict[str, np.ndarray]
    metadata: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no recorded signal {name!r}; recorded: {', '.join(self.signals)}") from None

    def columns(self) -> dict[str, np.ndarray]:
        """``time`` and one column per scalar signal and per element (``arm.q[1]``,
        ``arm.q[2]``, ..., as FMPy names them)."""
        out = {"time": np.asarray(self.time)}
        for name, values in self.signals.items():
            values = np.asarray(values).reshape(len(self.time), -1)
            for j in range(values.shape[1]):
                out[f"{name}[{j + 1}]" if values.shape[1] > 1 else name] = values[:, j]
        return out

    def to_dataframe(self):
        """The :meth:`columns` as a pandas DataFrame (pandas must be installed)."""
        try:
            import pandas
        except ImportError:
            raise ImportError("TrialResult.to_dataframe needs pandas: pip install pandas") from None
        return pandas.DataFrame(self.columns())

    def to_csv(self, path: str | Path) -> Path:
        """The :meth:`columns` as a CSV file (a header row, then one row per sample), atomically."""
        columns = self.columns()
        text = io.StringIO(newline="")
        writer = csv.writer(text)
        writer.writerow(list(columns))
        for row in zip(*(c.tolist() for c in columns.values())):
            writer.writerow([repr(v) if isinstance(v, float) else v for v in row])
        return write_atomic(path, text.getvalue())

    def _repr_html_(self) -> str:
        """A notebook's view: the recorded signals with their sizes and ranges, and the metadata."""
        rows = "".join(
            f"<tr><td>{html.escape(name)}</td><td>{np.asarray(v).reshape(len(self.time), -1).shape[1]}</td>"
            f"<td>{html.escape(str(np.asarray(v).dtype))}</td><td>{_range(v)}</td></tr>"
            for name, v in self.signals.items())
        meta = ", ".join(f"{html.escape(str(k))}: {html.escape(str(v))}" for k, v in self.metadata.items()
                         if not isinstance(v, (dict, list)))
        span = f"t = {self.time[0]:g} .. {self.time[-1]:g} s, {len(self.time)} samples" if len(self.time) else "no samples"
        return (f"<div><b>TrialResult</b>: {span}<br/><small>{meta}</small>"
                "<table><tr><th>signal</th><th>size</th><th>type</th><th>range</th></tr>"
                f"{rows}</table></div>")


@dataclass
class Results:
    """The finished trials of a run, in order."""

    trials: list[TrialResult] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)

    def to_dataframe(self):
        """Every trial's :meth:`TrialResult.columns` in one pandas DataFrame, with a ``trial``
        column (0, 1, ...)."""
        import pandas

        frames = [trial.to_dataframe().assign(trial=k) for k, trial in enumerate(self.trials)]
        return pandas.concat(frames, ignore_index=True) if frames else pandas.DataFrame()

    def _repr_html_(self) -> str:
        last = self.trials[-1]._repr_html_() if self.trials else ""
        return f"<div><b>Results</b>: {len(self.trials)} trial(s); the last:{last}</div>"

    def __len__(self) -> int:
        return len(self.trials)

    def __getitem__(self, k: int) -> TrialResult:
        return self.trials[k]

    def __iter__(self):
        return iter(self.trials)

    def save(self, path: str | Path) -> Path:
        """Write atomically (cosim.atomic): the file is whole or not there."""
        arrays = {}
        for k, trial in enumerate(self.trials):
            arrays[f"trial{k}/time"] = trial.time
            for name, values in trial.signals.items():
                arrays[f"trial{k}/{name}"] = values
        meta = {"run": self.metadata, "trials": [t.metadata for t in self.trials],
                "signals": [list(t.signals) for t in self.trials]}
        archive = io.BytesIO()
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
            for name, values in arrays.items():
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, _storable(values), allow_pickle=False)
                zf.writestr(name + ".npy", buffer.getvalue())
            zf.writestr("metadata.json", json.dumps(meta, indent=1, default=_json_default))
        return write_atomic(path, archive.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "Results":
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("metadata.json"))
            trials = []
            for k, (trial_meta, names) in enumerate(zip(meta["trials"], meta["signals"])):
                read = lambda n: np.lib.format.read_array(io.BytesIO(zf.read(f"trial{k}/{n}.npy")),
                                                        allow_pickle=False)
                trials.append(TrialResult(read("time"), {n: read(n) for n in names}, trial_meta))
        return cls(trials, meta["run"])


def _range(values) -> str:
    values = np.asarray(values)
    if values.size == 0 or values.dtype.kind not in "biuf":
        return ""
    return f"{values.min():.4g} .. {values.max():.4g}"


def _storable(values: np.ndarray) -> np.ndarray:
    """String and Binary signals (object arrays) as unicode arrays, Binary in hex: .npy files
    hold no Python objects (they would need pickle to load)."""
    if values.dtype != object:
        return np.ascontiguousarray(values)

    def text(value) -> str:
        if isinstance(value, (str, bytes)):
            return value if isinstance(value, str) else value.hex()
        raise ValueError(f"a signal value {value!r:.40} is neither a string nor bytes")

    return np.vectorize(text, otypes=[str])(values) if values.size else values.astype(str)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)
