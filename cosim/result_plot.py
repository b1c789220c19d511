"""The plot of a ``rehab-cosim simulate`` result: every numeric output against time, one panel
per output variable (an array's elements in one panel), as PNG and SVG."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .atomic import write_atomic
from .port_types import kind_of

MAX_PANELS = 24
"""Outputs beyond this many are left out of the plot (and said so in its title)."""


def plot_result(result, stem: Path) -> list[Path]:
    """Write ``stem``.png and ``stem``.svg; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    numeric = [(n, np.asarray(c, float).reshape(len(result.time), -1))
               for n, c, t in zip(result.names, result.columns, result.types)
               if kind_of(t) in ("float", "int", "bool")]
    shown = numeric[:MAX_PANELS]
    cols = 1 if len(shown) <= 4 else 2
    rows = max(1, -(-len(shown) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 1.9 * rows + 0.8), sharex=True, squeeze=False)
    for ax, (name, values) in zip(axes.ravel(), shown):
        for j in range(values.shape[1]):
            ax.plot(result.time, values[:, j], lw=1.0, label=f"{name}[{j + 1}]" if values.shape[1] > 1 else None)
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
        if values.shape[1] > 1:
            ax.legend(fontsize=6, ncol=min(values.shape[1], 5))
    for ax in axes.ravel()[len(shown):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time / s")
    left_out = len(numeric) - len(shown)
    fig.suptitle(f"{stem.name}" + (f" ({left_out} more outputs in the CSV)" if left_out else ""), fontsize=9)
    fig.tight_layout()
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    for path in paths:
        buffer = io.BytesIO()
        fig.savefig(buffer, format=path.suffix[1:], dpi=110)
        write_atomic(path, buffer.getvalue())
    plt.close(fig)
    return paths
