"""Building blocks shared by the HTML reports (:mod:`musclecontrib.report.html`, one
analysis; :mod:`musclecontrib.report.group`, a batch; :mod:`musclecontrib.report.folders`,
both limbs): the page and its CSS, escaped cells and numbers, embedded PNG figures
(matplotlib's Agg canvas, no pyplot), the report's error type."""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from musclecontrib.errors import MuscleContribError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0;color:#1d1d1f;
background:#fafafa;line-height:1.4}
main{max-width:1180px;margin:0 auto;padding:1em 1.5em 3em}
h1{font-size:1.6em;margin:.4em 0 .2em}
h2{font-size:1.25em;margin:1.6em 0 .5em;padding-bottom:.2em;border-bottom:2px solid #d0d4dc}
h3{font-size:1.05em;margin:1.2em 0 .4em}
.banner{background:#b00020;color:#fff;font-weight:700;font-size:1.35em;text-align:center;padding:.6em;letter-spacing:.08em}
.banner small{display:block;font-weight:400;font-size:.6em;letter-spacing:0}
.sub{color:#555;margin:0 0 1em}
table{border-collapse:collapse;margin:.4em 0 1em;background:#fff;font-size:.92em}
th,td{border:1px solid #d0d4dc;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#eef1f6}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.ok{color:#0a7d32;font-weight:600}
.warn{color:#b00020;font-weight:600}
.grid{display:flex;flex-wrap:wrap;gap:1.5em}
.grid>div{flex:1 1 340px}
figure{margin:.6em 0 1.2em;background:#fff;border:1px solid #d0d4dc;padding:.5em}
figure img{display:block;max-width:100%;height:auto;margin:0 auto}
figcaption{color:#555;font-size:.88em;margin-top:.3em}
ol.contrib{margin:0;padding-left:1.4em}
.pos{color:#0b4f9c}
.neg{color:#a34700}
details{background:#fff;border:1px solid #d0d4dc;padding:.4em .8em;margin:.6em 0}
summary{cursor:pointer;font-weight:600}
pre{font-size:.82em;overflow-x:auto;white-space:pre}
footer{color:#777;font-size:.85em;margin-top:3em}
"""


class ReportError(MuscleContribError):
    """The output directory cannot be reported on (missing or unreadable file)."""


# --------------------------------------------------------------------------- helpers


def _e(value: Any) -> str:
    """Escaped text of any value."""
    return html.escape(str(value), quote=True)


def _label(name: str) -> str:
    """Readable name: underscores to spaces."""
    return str(name).replace("_", " ")


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _num(value: Any, fmt: str = ".3g") -> str:
    """Formatted number, or an en dash when missing or not finite (escaped)."""
    if not _finite(value):
        return "–" if value is None else _e(value)
    return _e(format(value, fmt))


def _td(value: Any, fmt: str = ".3g") -> str:
    return f'<td class="num">{_num(value, fmt)}</td>'


def _status(ok: bool, text_ok: str = "ok", text_bad: str = "check") -> str:
    return f'<span class="ok">{_e(text_ok)}</span>' if ok else f'<span class="warn">{_e(text_bad)}</span>'


def _frames_text(frames: Sequence[Any], limit: int = 40) -> str:
    """Escaped list of frame numbers (the first ``limit``), or "none"."""
    if not frames:
        return "none"
    shown = ", ".join(str(f) for f in frames[:limit])
    more = f" … (+{len(frames) - limit})" if len(frames) > limit else ""
    return _e(f"{len(frames)}: {shown}{more}")


def _rows(pairs: Iterable[tuple[str, str]]) -> str:
    """Two-column table body: escaped heading, pre-escaped HTML cell."""
    return "".join(f"<tr><th>{_e(k)}</th><td>{v}</td></tr>" for k, v in pairs)


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _img(png: bytes, alt: str, caption: str) -> str:
    return f'<figure><img alt="{_e(alt)}" src="{_data_uri(png)}"><figcaption>{_e(caption)}</figcaption></figure>'


# --------------------------------------------------------------------------- figures from results.nc


def _new_figure(width_in: float, height_in: float) -> Any:
    # Fixed margins (no constrained layout: it doubles the drawing time of small multiples).
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in))
    FigureCanvasAgg(fig)
    return fig


def _fit(fig: Any, top_in: float = 0.65, bottom_in: float = 0.45) -> None:
    """Margins in inches, whatever the figure's height."""
    height = fig.get_figheight()
    fig.subplots_adjust(
        left=0.08, right=0.98, top=1.0 - top_in / height, bottom=bottom_in / height, hspace=0.55, wspace=0.25
    )


def _png(fig: Any, dpi: int = 100) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def _mark(fig: Any, synthetic: bool, foot_off: float | None) -> None:
    if synthetic:
        fig.text(0.99, 0.005, "SYNTHETIC DATA", ha="right", va="bottom", color="#b00020", fontsize=9, weight="bold")


def _shade(ax: Any, x: np.ndarray, mean: np.ndarray, sd: np.ndarray, label: str, foot_off: float | None) -> None:
    (line,) = ax.plot(x, mean, lw=1.4, label=label)
    if np.any(sd > 0):
        ax.fill_between(x, mean - sd, mean + sd, color=line.get_color(), alpha=0.18, lw=0)
    if foot_off is not None:
        ax.axvline(foot_off, color="0.5", lw=0.8, ls=":")
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.set_xlim(0.0, 100.0)
    ax.tick_params(labelsize=7)


# --------------------------------------------------------------------------- the page


def _page(title: str, body: str, *, banner: str = "", footer: str = "", css: str = "") -> str:
    """A complete, self-contained HTML5 document: ``title`` (escaped here) as the title
    and heading, ``body`` (HTML) and ``footer`` (HTML) under it, ``banner`` (HTML) above,
    ``css`` added to the shared style sheet."""
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{_e(title)}</title><style>{_CSS}{css}</style></head><body>"
        f"{banner}<main><h1>{_e(title)}</h1>"
        '<p class="sub">Muscle contributions to joint contact, ligament and bone forces '
        "(Moissenet, Chèze &amp; Dumas 2017). Forces in body weights (BW); cycles from heel strike to heel strike.</p>"
        f"{body}<footer>{footer}</footer></main></body></html>\n"
    )
