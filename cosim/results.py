"""Co-simulation results: named time and signal columns per trial, saved atomically.

The file format is one ``.npz`` archive (open, readable by numpy alone): for trial *k* the
arrays ``trial{k}/time`` and ``trial{k}/<signal>``, plus ``metadata.json``, a JSON document
with the run's and each trial's metadata.
"""

from __future__ import annotations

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


@dataclass
class Results:
    """The finished trials of a run, in order."""

    trials: list[TrialResult] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)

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
