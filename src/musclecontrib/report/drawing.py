"""The shared drawing helpers of the report's figures: a fast Agg canvas, fixed-layout
axes, reference lines, a side legend, axis texts, and saving.

- :func:`_new_figure`: a :class:`matplotlib.figure.Figure` with this module's Agg
  canvas, whose renderer draws each plain text with one FreeType call per string,
  rasterised once per string, size and resolution (:class:`_WholeStringTextRenderer`),
  instead of matplotlib 3.11's glyph-by-glyph path; pyplot and its global state are not
  used.
- :func:`_place`: an axes at a rectangle given in inches (fixed margins, no layout
  engine); :func:`_legend_width_in`: the width a side legend of some labels needs.
- :func:`_side_legend`: a legend right of an axes, drawn as one line collection and one
  text per label (not with ``Axes.legend``), read back by :func:`legend_labels`;
  :func:`_axis_text`: title, axis labels and tick labels at fixed positions;
  :func:`_hline0`, :func:`_vline`: reference lines that leave the data limits alone.
- :func:`save_figure`: PNG, SVG or PDF by suffix, written atomically.

Sizes are in inches (figure), points (fonts, legend offsets) and pixels (the
rasterised texts). The contribution figures that use these helpers are
:mod:`musclecontrib.report.figures`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure, SubFigure
from matplotlib.font_manager import FontProperties, findfont, get_font
from matplotlib.ft2font import FT2Font
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.transforms import Affine2D, ScaledTranslation

from musclecontrib.errors import MuscleContribError
from musclecontrib.io.writers import write_atomic

__all__ = ["LEGEND_GID", "legend_labels", "save_figure"]

#: Grey of the force's area (and of its handle in :func:`_side_legend`).
_TOTAL_COLOUR = "0.82"
_HANDLE_LENGTH = 2.2


class _WholeStringTextRenderer(RendererAgg):
    """Agg renderer that draws each plain (non-math) text with one FreeType call for
    the whole string (lay out, rasterise, blend: as matplotlib's Agg backend did up to
    3.10) instead of matplotlib 3.11's glyph-by-glyph path, which took ~90 % of the
    drawing time of these figures and about 2.5× longer than this one. It gives up what
    the per-glyph path adds: per-glyph font fallback and OpenType shaping of complex
    scripts; the labels here are Latin text (and ``·``, ``–``, ``≥``) in one font.
    Math text, and any text when this matplotlib lacks the calls used here, goes the
    standard way."""

    def draw_text(
        self, gc: Any, x: float, y: float, s: str, prop: Any, angle: float, ismath: Any = False, mtext: Any = None
    ) -> None:
        # matplotlib's backend_agg is not annotated: its calls are untyped (no-untyped-call)
        if ismath or not _WHOLE_STRING_TEXT:
            super().draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)  # type: ignore[no-untyped-call]
            return
        hinting = get_hinting_flag()  # type: ignore[no-untyped-call]
        text = _rasterised_text(
            findfont(prop), prop.get_size_in_points(), self.dpi, s, hinting, bool(gc.get_antialiased())
        )
        theta = math.radians(angle)
        x = round(x + text.x_offset + text.descent * math.sin(theta))
        y = round(y + text.y_offset + text.descent * math.cos(theta))
        self._renderer.draw_text_image(text.image, x, y + 1, angle, gc)

    def get_text_width_height_descent(self, s: str, prop: Any, ismath: Any) -> tuple[float, float, float]:
        if ismath or not _WHOLE_STRING_TEXT:
            metrics: tuple[float, float, float] = super().get_text_width_height_descent(  # type: ignore[no-untyped-call]
                s, prop, ismath
            )
            return metrics
        # Measured with the anti-aliased rasterising, which drawing then finds cached.
        hinting = get_hinting_flag()  # type: ignore[no-untyped-call]
        text = _rasterised_text(findfont(prop), prop.get_size_in_points(), self.dpi, s, hinting, True)
        return text.width, text.height, text.descent


class _Text(NamedTuple):
    """A string laid out and rasterised by FreeType, pixels."""

    image: np.ndarray
    x_offset: float
    y_offset: float
    width: float
    height: float
    descent: float


@lru_cache(maxsize=4096)
def _rasterised_text(font_file: str, size_pt: float, dpi: float, s: str, flags: Any, antialiased: bool) -> _Text:
    """A string rasterised unrotated at the origin (FreeType, one call), with its bitmap
    offset, extent and descent. Cached: tick labels, axis labels and legend entries
    repeat across panels and figures (the bitmap does not depend on where it is drawn:
    positions are rounded to whole pixels)."""
    font = get_font(font_file)
    font.clear()
    font.set_size(size_pt, dpi)
    font.set_text(s, 0.0, flags=flags)
    w, h = font.get_width_height()
    font.draw_glyphs_to_bitmap(antialiased=antialiased)
    image = np.array(font.get_image(), copy=True)  # Agg reads it (and needs it writeable); never changed
    xo, yo = font.get_bitmap_offset()
    return _Text(image, xo / 64.0, yo / 64.0, w / 64.0, h / 64.0, font.get_descent() / 64.0)


#: Whether :class:`_WholeStringTextRenderer` can use its FreeType calls here.
_WHOLE_STRING_TEXT = all(
    hasattr(FT2Font, name)
    for name in (
        "set_text",
        "draw_glyphs_to_bitmap",
        "get_image",
        "get_bitmap_offset",
        "get_descent",
        "get_width_height",
    )
)


class _Canvas(FigureCanvasAgg):
    """The Agg canvas of this module's figures: its renderer is a
    :class:`_WholeStringTextRenderer` (the same pixels but the texts' fine placement)."""

    def get_renderer(self) -> RendererAgg:
        renderer: RendererAgg = super().get_renderer()  # type: ignore[no-untyped-call]  # backend_agg: unannotated
        if _WHOLE_STRING_TEXT and type(renderer) is RendererAgg and hasattr(renderer, "_renderer"):
            renderer.__class__ = _WholeStringTextRenderer
        return renderer


def _new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in))
    _Canvas(fig)
    return fig


def _legend_width_in(fig: Figure, labels: Sequence[str], fontsize: float) -> float:
    """Width of a right-hand legend of these labels (its frame's padding, handle and
    the widest label), inches, from the Agg renderer's text metrics."""
    renderer = cast(_Canvas, fig.canvas).get_renderer()  # this module's figures have a _Canvas (_new_figure)
    prop = FontProperties(size=fontsize)
    metrics = renderer.get_text_width_height_descent  # backend_agg's methods are not annotated: untyped calls
    widest = max((metrics(t, prop, ismath=False)[0] for t in labels), default=0.0)  # type: ignore[no-untyped-call]
    return widest / fig.dpi + (0.4 + _HANDLE_LENGTH + 0.8) * fontsize / 72.0


def _place(
    fig: Figure, left_in: float, bottom_in: float, width_in: float, height_in: float, ax: Axes | None = None
) -> Axes:
    """An axes (new, or ``ax`` moved) at a rectangle given in inches from the figure's
    lower left corner."""
    w, h = fig.get_size_inches()
    rect = (left_in / w, bottom_in / h, max(width_in, 0.3) / w, max(height_in, 0.3) / h)
    if ax is None:
        return fig.add_axes(rect)
    ax.set_position(rect)
    return ax


def _root(fig: Figure | SubFigure) -> Figure:
    for _ in range(32):  # subfigures nest; .figure is the parent or the root
        if not isinstance(fig, SubFigure):
            return fig
        fig = fig.figure
    raise MuscleContribError("figures: cannot find the root figure of these axes")


def _hline0(ax: Axes, **style: Any) -> Line2D:
    """The line y = 0 across the axes (as ``axhline``, without its data-limit update:
    y = 0 is already in every panel's limits, the grey area starts there)."""
    line = Line2D([0.0, 1.0], [0.0, 0.0], transform=ax.get_yaxis_transform(), **style)
    ax.add_artist(line)
    return line


def _vline(ax: Axes, x: float, **style: Any) -> Line2D:
    """A vertical line at data x over the axes' height (as ``axvline``, without its
    data-limit update: x is within the fixed 0–100 % limits)."""
    line = Line2D([x, x], [0.0, 1.0], transform=ax.get_xaxis_transform(), **style)
    ax.add_artist(line)
    return line


#: gid of the texts and handles of :func:`_side_legend`.
LEGEND_GID = "legend"


def _side_legend(ax: Axes, entries: Sequence[tuple[str, Mapping[str, Any] | None]], fontsize: float) -> None:
    """A legend right of the axes, top-aligned with it: one row per entry, its handle
    (``None``: the grey area of the force) then its label.

    Drawn as one :class:`~matplotlib.collections.LineCollection` of the handles, one
    rectangle and one text per label at fixed offsets in points, instead of
    :meth:`Axes.legend`, whose box layout measured every entry at every draw (about
    half the drawing time of the panels). Labels carry gid :data:`LEGEND_GID`, in
    order (:func:`legend_labels`).
    """
    fig = _root(ax.figure)
    # Offsets in points from the anchor (1.02, 1.0) in axes coordinates.
    # ax.transAxes is an affine BboxTransformTo at run time; matplotlib's stubs type it as a Transform
    points = (
        Affine2D().scale(1.0 / 72.0) + fig.dpi_scale_trans + ScaledTranslation(1.02, 1.0, ax.transAxes)  # type: ignore[arg-type]
    )
    row, handle, pad = 1.25 * fontsize, _HANDLE_LENGTH * fontsize, 0.8 * fontsize
    segments, colours, styles, widths = [], [], [], []
    for i, (label, style) in enumerate(entries):
        y = -(i + 0.5) * row
        if style is None:
            ax.add_artist(
                Rectangle(
                    (0.0, y - 0.35 * fontsize),
                    handle,
                    0.7 * fontsize,
                    transform=points,
                    facecolor=_TOTAL_COLOUR,
                    edgecolor="none",
                    clip_on=False,
                    gid=LEGEND_GID,
                )
            )
        else:
            segments.append([(0.0, y), (handle, y)])
            colours.append(style.get("color", "black"))
            styles.append(style.get("linestyle", "-"))
            widths.append(style.get("linewidth", 1.0))
        ax.text(
            handle + pad,
            y,
            label,
            transform=points,
            fontsize=fontsize,
            ha="left",
            va="center_baseline",
            clip_on=False,
            gid=LEGEND_GID,
        )
    if segments:
        ax.add_artist(
            LineCollection(
                segments,
                colors=colours,
                linestyles=styles,
                linewidths=widths,
                transform=points,
                clip_on=False,
                gid=LEGEND_GID,
            )
        )


def legend_labels(ax: Axes) -> list[str]:
    """The labels of a panel's legend, top to bottom (the figures of this module)."""
    return [t.get_text() for t in ax.texts if t.get_gid() == LEGEND_GID]


def _axis_text(ax: Axes, title: str, xlabel: str, ylabel: str, fontsize: float) -> None:
    """Title, axis labels and tick labels at fixed positions: given explicitly, matplotlib
    does not measure the tick labels at every draw to place them."""
    ax.set_title(title, fontsize=fontsize, loc="left", y=1.0, pad=3.0)
    ax.set_xlabel(xlabel, fontsize=fontsize - 0.5)
    ax.set_ylabel(ylabel, fontsize=fontsize - 0.5)
    ax.tick_params(labelsize=fontsize - 1.0)
    fig = ax.figure
    if isinstance(fig, Figure) and fig.get_layout_engine() is None:  # our fixed layout (else: the caller's)
        w_in, h_in = ax.get_position().size * fig.get_size_inches()
        ax.xaxis.set_label_coords(0.5, -0.19 / h_in)  # the label's top, below the tick labels
        ax.yaxis.set_label_coords(-0.42 / w_in, 0.5)  # the label's right edge, left of the tick labels


# ----------------------------------------------------------------------------- saving
#: PNG compression (zlib level): 1 writes twice as fast as Pillow's default 6, for
#: files ~5 % larger (measured on these figures).
_PNG_COMPRESS_LEVEL = 1
_FORMATS: dict[str, tuple[str, dict[str, Any]]] = {
    ".png": ("png", {}),
    ".svg": ("svg", {"Date": None}),
    ".pdf": ("pdf", {"CreationDate": None}),
}


def save_figure(fig: Figure, path: str | Path, *, dpi: float = 200.0) -> Path:
    """Write a figure as PNG, SVG or PDF (by the path's suffix), atomically.

    Parameters
    ----------
    fig
        The figure.
    path
        Destination; its suffix (``.png``, ``.svg``, ``.pdf``, any case) chooses the
        format. Parent folders are created.
    dpi
        Resolution of PNG output (and of raster parts of vector output).

    Returns
    -------
    pathlib.Path
        ``path``. Nothing is left behind when writing fails.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _FORMATS:
        raise MuscleContribError(
            f"figures: cannot write {path}: unknown suffix {path.suffix or '(none)'!r}; use .png, .svg or .pdf"
        )
    fmt, metadata = _FORMATS[suffix]
    extra: dict[str, Any] = {"pil_kwargs": {"compress_level": _PNG_COMPRESS_LEVEL}} if fmt == "png" else {}
    return write_atomic(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi, metadata=metadata or None, **extra))
