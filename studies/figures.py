"""Writing the studies' figures: headless matplotlib, PNG files written atomically."""

from __future__ import annotations

import io
from pathlib import Path

from cosim.atomic import write_atomic

__all__ = ["FigureWriter"]


class FigureWriter:
    """``save(fig, name)`` writes ``out_dir/name`` and remembers the name in :attr:`names`."""

    def __init__(self, out_dir: Path, rect=None):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.plt, self.out_dir, self.rect = plt, Path(out_dir), rect
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.names: list[str] = []

    def save(self, fig, name: str) -> None:
        fig.tight_layout(**({"rect": self.rect} if self.rect else {}))
        buffer = io.BytesIO()
        fig.savefig(buffer, dpi=110, format="png")
        write_atomic(self.out_dir / name, buffer.getvalue())
        self.plt.close(fig)
        self.names.append(name)
