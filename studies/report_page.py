"""The HTML page of an analysis report: one style, tables of quantities with units and
definitions, and figures embedded (PNG) and saved beside the page as PNG, SVG and PDF.

The page is self-contained (the PNGs are inlined); ``figures/NAME.svg`` and ``.pdf`` beside
it are the vector forms for a paper. Numbers are shown to four significant digits
(:func:`number`), booleans as yes/no.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

from cosim.atomic import write_atomic

__all__ = ["Page", "number", "pyplot", "gain_limits"]

STYLE = """
body { font-family: "Helvetica Neue", Arial, sans-serif; color: #1d2327; max-width: 1100px;
       margin: 2em auto; padding: 0 1.5em; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: .2em; } h2 { font-size: 1.25em; margin-top: 1.8em;
     border-bottom: 1px solid #d0d7de; padding-bottom: .2em; }
.subtitle { color: #57606a; margin-top: 0; }
.verdict { padding: .8em 1.1em; border-left: 6px solid #1a7f37; background: #f0f7f2; }
.verdict.warn { border-color: #bf3989; background: #fbf0f6; }
table { border-collapse: collapse; margin: .8em 0 1.2em; font-size: .93em; }
th, td { padding: .3em .9em; border-bottom: 1px solid #e1e4e8; text-align: left; vertical-align: top; }
th { background: #f6f8fa; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.note { color: #57606a; font-size: .92em; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; border: 1px solid #e1e4e8; }
figcaption { color: #57606a; font-size: .9em; margin-top: .3em; }
figcaption a { color: #0969da; }
"""


def number(value, digits: int = 4) -> str:
    """A number for a reader: ``digits`` significant digits, yes/no for a bool, "-" for None."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    return f"{value:.{digits}g}"


def pyplot():
    """matplotlib's pyplot on the Agg back end (reports are written without a display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def gain_limits(values) -> tuple[float, float]:
    """y limits for a convergence factor over frequency: the line 1 and the values' range,
    at most four decades below the larger of 1 and their peak (not down to 1e-40)."""
    top = max(float(values.max()), 1.0)
    return max(float(values.min()) / 2, 1e-4 * top), 2 * top


class Page:
    """An HTML report page being written into ``out_dir`` (figures under ``figures/``)."""

    def __init__(self, title: str, subtitle: str, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
                      f"</title><style>{STYLE}</style></head><body>", f"<h1>{html.escape(title)}</h1>",
                      f"<p class='subtitle'>{html.escape(subtitle)}</p>"]

    def heading(self, text: str) -> None:
        self.parts.append(f"<h2>{html.escape(text)}</h2>")

    def paragraph(self, text: str, css: str | None = None) -> None:
        """A paragraph of plain text (escaped); ``css``: its class."""
        attr = f" class='{css}'" if css else ""
        self.parts.append(f"<p{attr}>{html.escape(text)}</p>")

    def table(self, header: list[str], rows: list[list], numeric: set[int] = frozenset(),
              notes: set[int] = frozenset()) -> None:
        """Columns in ``numeric`` are right-aligned (values through :func:`number`), those in
        ``notes`` set as explanations."""
        head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        body = []
        for row in rows:
            cells = []
            for k, value in enumerate(row):
                css = " class='num'" if k in numeric else " class='note'" if k in notes else ""
                text = number(value) if k in numeric and not isinstance(value, str) else str(value)
                cells.append(f"<td{css}>{html.escape(text)}</td>")
            body.append("<tr>" + "".join(cells) + "</tr>")
        self.parts.append(f"<table><tr>{head}</tr>{''.join(body)}</table>")

    def figure(self, fig, name: str, caption: str) -> None:
        """Save ``fig`` as figures/NAME.png, .svg and .pdf; embed the PNG with ``caption``."""
        import matplotlib.pyplot as plt

        data = {}
        for fmt in ("png", "svg", "pdf"):
            buffer = io.BytesIO()
            fig.savefig(buffer, format=fmt, dpi=130 if fmt == "png" else None, bbox_inches="tight")
            data[fmt] = buffer.getvalue()
            write_atomic(self.out_dir / "figures" / f"{name}.{fmt}", data[fmt])
        plt.close(fig)
        png = base64.b64encode(data["png"]).decode()
        links = ", ".join(f"<a href='figures/{name}.{fmt}'>{fmt.upper()}</a>" for fmt in ("svg", "pdf", "png"))
        self.parts.append(f"<figure><img alt='{html.escape(name)}' src='data:image/png;base64,{png}'/>"
                          f"<figcaption>{html.escape(caption)} ({links})</figcaption></figure>")

    def write(self, name: str = "report.html") -> Path:
        return write_atomic(self.out_dir / name, "\n".join(self.parts + ["</body></html>"]))
