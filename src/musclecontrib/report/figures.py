"""Figures of the individual contributions (METHOD.md §§7–8; Moissenet et al. 2017,
Figs. 1–7).

- :func:`plot_force_contributions`: one force over the mean gait cycle (0–100 %): the
  force itself as a grey area, its main muscular contributors (and gravity when it is
  one of them) in distinct colours, the motion remainder dashed and its support part
  (the ground wrench no contributor can take, carried to the prescribed pelvis) dotted,
  the foot-off as a vertical line, the contributors listed to the right of the axes.
- :func:`plot_contribution_panels`: a grid of those, grouped as the paper's Figs. 2–7
  (:data:`FIGURE_GROUPS`: ground reaction; hip; knee; patellofemoral; ankle; bones);
  :func:`plot_paper_figures` gives one figure per group.
- :func:`plot_comparison_panels`: Fig. 1-style panels (vertical ground reaction,
  total tibiofemoral contact, hip superior–inferior contact): the force, the sum of
  the muscles' and gravity's contributions and the motion remainder with its support
  part, i.e. how much of the force the method assigns.
- :func:`write_paper_figures`: the set ``analyse --figures`` writes (each through
  :func:`~musclecontrib.report.drawing.save_figure`: PNG, SVG or PDF by suffix,
  written atomically).

Every figure is a :class:`matplotlib.figure.Figure` with an Agg canvas (pyplot and its
global state are not used). Figures made from the synthetic trial are marked
"synthetic data". The drawing helpers these figures share (canvas, fixed-layout axes,
side legend, axis texts, saving) are :mod:`musclecontrib.report.drawing`;
``save_figure``, ``legend_labels`` and ``LEGEND_GID`` stay importable from here.

Speed (``analyse --figures``; ``benchmarks/bench_figures.py``): the panels are laid out
with fixed margins in inches, not by a layout engine (which drew every PNG twice and
measured every tick label); each panel's legend is drawn beside it as one line
collection and one text per label (:func:`~musclecontrib.report.drawing.legend_labels`),
not with ``Axes.legend``; and the canvas draws each text with one FreeType call per
string, rasterised once per string, size and resolution
(:class:`~musclecontrib.report.drawing._WholeStringTextRenderer`) instead of matplotlib
3.11's glyph-by-glyph path. Same content and resolution (120 dpi) as before.

Data and conventions
--------------------
Inputs are the per-muscle contributions
(:func:`musclecontrib.contributions.muscle_contributions`; per-line contributions are
pooled here) and the :class:`~musclecontrib.stage_data.DynamicsOutput` they come from.
Curves are means over ``dyn.cycles`` (:func:`~musclecontrib.contributions.mean_cycle`,
101 points). Forces are in body weights (BW); ground-reaction moments about the CoP in
BW·LL (LL = leg length; BW·m when the subject's leg length is unknown), as
:func:`musclecontrib.results.contribution_summary`. Ground-reaction components are the
ground-on-foot force and moment at the CoP by lab axis (``grf_x`` … ``grm_z``), plus
``grf_vertical`` and ``free_moment`` (about the upward vertical); the joint forces
are named by :data:`musclecontrib.optimisation.FORCE_LABELS` (signs of
:data:`musclecontrib.results.FORCE_DESCRIPTIONS`), plus ``tibiofemoral_total``
(medial + lateral). The main contributors are
:func:`~musclecontrib.contributions.top_contributors` of the muscles and gravity
against the maximum of the force's mean curve (METHOD.md §8), exactly as
``contribution_summary`` ranks them; the motion remainder is drawn, never ranked.

The grey area is the force as the pipeline gives it: the measured ground reaction
(zero in swing) or the optimisation's joint force. By closure (METHOD.md §7) it equals
the sum of all contributions, motion included.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox, blended_transform_factory
from numpy.typing import ArrayLike, NDArray

from musclecontrib.contributions import GRAVITY, MOTION, Contributions
from musclecontrib.errors import MuscleContribError
from musclecontrib.force_curves import (
    ForceCurves,
    available_forces,
    force_curves,
    muscle_level,
)
from musclecontrib.report.drawing import (
    _TOTAL_COLOUR,
    _axis_text,
    _hline0,
    _legend_width_in,
    _new_figure,
    _place,
    _root,
    _side_legend,
    _vline,
    legend_labels,
    save_figure,
)

# public here before the drawing helpers moved to report.drawing
from musclecontrib.report.drawing import LEGEND_GID as LEGEND_GID
from musclecontrib.synthetic import SYNTHETIC_SOURCE

if TYPE_CHECKING:
    from musclecontrib.stage_data import DynamicsOutput

__all__ = [
    "COMPARISON_FORCES",
    "FIGURE_GROUPS",
    "ForceCurves",
    "available_forces",
    "force_curves",
    "legend_labels",
    "plot_comparison_panels",
    "plot_contribution_panels",
    "plot_force_contributions",
    "plot_paper_figures",
    "save_figure",
    "write_paper_figures",
]

#: The paper's grouping of the forces into figures (Figs. 2–7): key → (heading, forces).
FIGURE_GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "ground_reaction": ("Ground reaction (cf. Fig. 2)", ("grf_x", "grf_y", "grf_z", "grm_x", "grm_y", "grm_z")),
    "hip": (
        "Hip (cf. Fig. 3)",
        ("hip_contact_anterior_posterior", "hip_contact_superior_inferior", "hip_contact_medial_lateral"),
    ),
    "knee": (
        "Knee: tibiofemoral contact and ligaments (cf. Fig. 4)",
        ("tibiofemoral_medial", "tibiofemoral_lateral", "acl", "pcl"),
    ),
    "patellofemoral": (
        "Patellofemoral joint (cf. Fig. 5)",
        (
            "patellofemoral_anterior_posterior",
            "patellofemoral_superior_inferior",
            "patellofemoral_medial_lateral",
            "patellar_tendon",
        ),
    ),
    "ankle": (
        "Ankle: contact and ligaments (cf. Fig. 6)",
        (
            "ankle_contact_anterior_posterior",
            "ankle_contact_superior_inferior",
            "ankle_contact_medial_lateral",
            "tical",
            "cafil",
        ),
    ),
    "bones": ("Bones (cf. Fig. 7)", ("femur_bone", "patella_bone", "tibia_bone")),
}

#: The forces of :func:`plot_comparison_panels` (Fig. 1), in panel order.
COMPARISON_FORCES: tuple[str, ...] = ("grf_vertical", "tibiofemoral_total", "hip_contact_superior_inferior")

_COMPARISON_TITLES = {
    "grf_vertical": "Vertical ground reaction force",
    "tibiofemoral_total": "Tibiofemoral contact, medial + lateral",
    "hip_contact_superior_inferior": "Hip contact, superior–inferior",
}

#: Colours of the contributors (distinct from the grey of the force and the motion).
_PALETTE: tuple[str, ...] = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#bcbd22",
    "#17becf",
    "#000080",
    "#808000",
    "#00a3a8",
    "#8b4513",
    "#ff1493",
    "#2e8b57",
    "#daa520",
    "#4b0082",
    "#a0522d",
)
_LINESTYLES: tuple[Any, ...] = ("-", (0, (5, 1.5, 1, 1.5)), (0, (1, 1)))
_GRAVITY_STYLE: tuple[str, Any] = ("black", "-.")
_MOTION_STYLE: dict[str, Any] = {"color": "0.25", "linestyle": "--", "linewidth": 1.1}
_SUPPORT_STYLE: dict[str, Any] = {"color": "0.45", "linestyle": (0, (1, 1.2)), "linewidth": 1.1}
MOTION_LABEL = "motion (not assigned)"
#: Legend label of the motion's part that no contributor can take.
SUPPORT_LABEL = "of which support to the pelvis"
_A4_WIDTH_IN = 8.27
_SYNTHETIC_GID = "synthetic-mark"


# ----------------------------------------------------------------------------- styles
def _label(name: str) -> str:
    return MOTION_LABEL if name == MOTION else name.replace("_", " ")


def _assign_styles(panels: Sequence[Sequence[str]]) -> dict[str, tuple[str, Any]]:
    """Colour and line style per contributor, the same in every panel of a figure and
    distinct within each panel (greedy colouring of the "shares a panel" graph, most
    frequent contributors first)."""
    first: dict[str, int] = {}
    count: Counter[str] = Counter()
    neighbours: dict[str, set[str]] = {}
    for names in panels:
        muscles = [n for n in names if n not in (GRAVITY, MOTION)]
        for n in muscles:
            first.setdefault(n, len(first))
            count[n] += 1
            neighbours.setdefault(n, set()).update(m for m in muscles if m != n)
    index: dict[str, int] = {}
    for n in sorted(first, key=lambda m: (-count[m], first[m])):
        used = {index[m] for m in neighbours[n] if m in index}
        k = 0
        while k in used:
            k += 1
        index[n] = k
    styles = {
        n: (_PALETTE[k % len(_PALETTE)], _LINESTYLES[(k // len(_PALETTE)) % len(_LINESTYLES)]) for n, k in index.items()
    }
    styles[GRAVITY] = _GRAVITY_STYLE
    return styles


# ---------------------------------------------------------------------------- layout
# The figures are laid out with fixed margins in inches (no constrained layout): the
# layout engine made every PNG draw twice and measured every tick label and legend
# entry to place the axes, 60–75 % of the time of ``analyse --figures``. The margins
# below hold the tick labels, axis labels and titles at the font sizes used here; the
# legends' width is measured once per figure from the longest label.
_LEFT_IN = 0.6  # y tick labels and the y label
_BOTTOM_IN = 0.38  # x tick labels and the x label
_TITLE_IN = 0.22  # axes title
_TOP_IN = 0.45  # the figure's two-line title
_HEADING_IN = 0.3  # a group's heading (all groups in one figure)
_ROW_IN = 2.05  # one row of panels
_GAP_IN = 0.1  # between a legend and the next column


_HEADING_GID = "heading"


def _reuse(fig: Figure, width_in: float, height_in: float, n_axes: int) -> tuple[Figure, list[Axes]]:
    """Prepare a figure of :func:`_panels` for new panels: resized, its headings and
    synthetic mark removed (the title is set again), and its first ``n_axes`` axes
    emptied of every artist, their data limits forgotten; the other axes removed.
    Returns the figure and the axes to reuse, in order."""
    fig.set_size_inches(width_in, height_in)
    for text in [t for t in fig.texts if t.get_gid() in (_HEADING_GID, _SYNTHETIC_GID)]:
        text.remove()
    axes = list(fig.axes)
    for ax in axes[n_axes:]:
        ax.remove()
    for ax in axes[:n_axes]:
        for artist in [*ax.lines, *ax.collections, *ax.patches, *ax.texts, *ax.images, *ax.artists, *ax.tables]:
            artist.remove()
        ax.dataLim.set_points(Bbox.null().get_points())
        ax.ignore_existing_data_limits = True
        ax.set_autoscale_on(True)
    return fig, axes[:n_axes]


def _is_synthetic(dyn: DynamicsOutput) -> bool:
    return Path(dyn.kinematics.trial.source) == SYNTHETIC_SOURCE


def _mark_synthetic(fig: Figure, dyn: DynamicsOutput) -> None:
    if _is_synthetic(dyn) and not any(t.get_gid() == _SYNTHETIC_GID for t in fig.texts):
        fig.text(
            0.005,
            0.995,
            "synthetic data",
            ha="left",
            va="top",
            color="tab:red",  # a corner no legend uses
            fontsize=8,
            fontweight="bold",
            gid=_SYNTHETIC_GID,
        )


def _info(dyn: DynamicsOutput, n_cycles: int) -> str:
    source = Path(dyn.kinematics.trial.source)
    name = "synthetic walking trial" if _is_synthetic(dyn) else source.name
    cycles = f"mean of {n_cycles} cycle" + ("s" if n_cycles != 1 else "")
    return f"{name} · {dyn.kinematics.subject.side} limb · {cycles} · method of Moissenet et al. (2017)"


def _draw_force(ax: Axes, fc: ForceCurves, styles: Mapping[str, tuple[str, Any]], *, fontsize: float = 7.0) -> None:
    x = fc.percent
    ax.fill_between(
        x, 0.0, fc.total, color=_TOTAL_COLOUR, linewidth=0.0, zorder=1, label=f"force, {fc.total_label}", gid="total"
    )
    _hline0(ax, color="0.55", linewidth=0.5, zorder=1.5)
    entries: list[tuple[str, dict[str, Any] | None]] = [(f"force, {fc.total_label}", None)]
    for name in fc.main:
        colour, style = styles.get(name, (_PALETTE[0], "-"))
        ax.plot(
            x,
            fc.curve(name),
            color=colour,
            linestyle=style,
            linewidth=1.3,
            zorder=3,
            label=_label(name),
            gid=f"contributor:{name}",
        )
        entries.append((_label(name), {"color": colour, "linestyle": style, "linewidth": 1.3}))
    ax.plot(x, fc.motion, zorder=2.5, label=MOTION_LABEL, gid="motion", **_MOTION_STYLE)
    ax.plot(x, fc.support, zorder=2.4, label=SUPPORT_LABEL, gid="support", **_SUPPORT_STYLE)
    entries += [(MOTION_LABEL, _MOTION_STYLE), (SUPPORT_LABEL, _SUPPORT_STYLE)]
    if fc.foot_off_percent is not None:
        _vline(ax, fc.foot_off_percent, color="0.35", linestyle=":", linewidth=0.9, zorder=2, gid="foot_off")
        ax.text(
            fc.foot_off_percent + 1.0,
            0.98,
            "foot off",
            transform=blended_transform_factory(ax.transData, ax.transAxes),
            ha="left",
            va="top",
            fontsize=fontsize - 1.5,
            color="0.35",
        )
    ax.set_xlim(0.0, 100.0)
    _axis_text(ax, fc.title, "gait cycle (%)", fc.unit, fontsize)
    _side_legend(ax, entries, fontsize - 1.0)


def plot_force_contributions(
    pooled: Contributions,
    dyn: DynamicsOutput,
    force: str,
    *,
    n_top: int = 6,
    ax: Axes | None = None,
) -> Figure:
    """One force and its main contributors over the mean gait cycle (Figs. 2–7 style).

    Parameters
    ----------
    pooled
        Per-muscle contributions (:func:`~musclecontrib.contributions.muscle_contributions`).
    dyn
        The static optimisation output they were computed from.
    force
        Readable force name (:func:`available_forces`): a value of
        :data:`~musclecontrib.optimisation.FORCE_LABELS`, ``grf_x/y/z``,
        ``grm_x/y/z``, ``grf_vertical``, ``free_moment`` or ``tibiofemoral_total``.
    n_top
        Main contributors on each side (METHOD.md §8: 6 positive, 6 negative).
    ax
        Axes to draw into (its figure needs room on the right for the legend);
        default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The (root) figure drawn into, with an Agg canvas when created here. The grey
        area (gid ``"total"``) is the force, each main contributor a line with gid
        ``"contributor:<name>"``, the motion remainder the dashed line ``"motion"``,
        the foot-off the vertical line ``"foot_off"``.
    """
    fc = force_curves(pooled, dyn, force, n_top=n_top)
    styles = _assign_styles([fc.main])
    if ax is None:
        width, height = 6.3, 3.4
        fig = _new_figure(width, height)
        legend = _legend_width_in(fig, _legend_labels(fc), 7.0)
        ax = _place(
            fig,
            _LEFT_IN + 0.05,
            _BOTTOM_IN + 0.05,
            width - _LEFT_IN - 0.05 - legend - 0.15,
            height - _BOTTOM_IN - 0.05 - _TITLE_IN - 0.3,
        )
        fig.suptitle(_info(dyn, fc.n_cycles), fontsize=7, color="0.3", y=1.0 - 0.06 / height, va="top")
    else:
        fig = _root(ax.figure)
    _draw_force(ax, fc, styles, fontsize=8.0)
    _mark_synthetic(fig, dyn)
    return fig


def _blocks(forces: Sequence[str] | str | None) -> list[tuple[str | None, tuple[str, ...]]]:
    if forces is None:
        return [(heading, names) for heading, names in FIGURE_GROUPS.values()]
    if isinstance(forces, str):
        if forces in FIGURE_GROUPS:
            return [FIGURE_GROUPS[forces]]
        return [(None, (forces,))]
    names = tuple(forces)
    if not names:
        raise MuscleContribError("figures: no force to draw (empty list)")
    return [(None, names)]


def plot_contribution_panels(
    pooled: Contributions,
    dyn: DynamicsOutput,
    forces: Sequence[str] | str | None = None,
    *,
    title: str | None = None,
    n_top: int = 6,
    ncols: int = 2,
) -> Figure:
    """A grid of :func:`plot_force_contributions` panels, A4 wide.

    Parameters
    ----------
    pooled, dyn
        As :func:`plot_force_contributions`.
    forces
        ``None`` (default): all 25 forces grouped as the paper's Figs. 2–7
        (:data:`FIGURE_GROUPS`, one headed block per group); a key of
        :data:`FIGURE_GROUPS` (one group); or a list of readable force names.
    title
        Figure title (default: what, from which trial, how many cycles).
    n_top
        Main contributors on each side.
    ncols
        Panels per row.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per force (``fig.axes`` in the order drawn), contributors coloured
        the same in every panel; 8.27 in (A4) wide.
    """
    return _panels(pooled, dyn, forces, title=title, n_top=n_top, ncols=ncols)


def _panels(
    pooled: Contributions,
    dyn: DynamicsOutput,
    forces: Sequence[str] | str | None,
    *,
    title: str | None,
    n_top: int,
    ncols: int,
    reuse: Figure | None = None,
) -> Figure:
    """:func:`plot_contribution_panels`, drawn into ``reuse`` (a figure this function
    made) when given: its axes are kept, emptied and moved (:func:`_reuse`), which
    saves re-creating their ticks."""
    if not isinstance(ncols, (int, np.integer)) or ncols < 1:
        raise MuscleContribError(f"figures: ncols must be a positive integer, got {ncols!r}")
    pooled = muscle_level(pooled, dyn)
    blocks = [
        (heading, [force_curves(pooled, dyn, f, n_top=n_top) for f in names]) for heading, names in _blocks(forces)
    ]
    styles = _assign_styles([fc.main for _, curves in blocks for fc in curves])
    rows = [-(-len(curves) // ncols) for _, curves in blocks]
    headed = len(blocks) > 1
    heights = [
        r * _ROW_IN + (_HEADING_IN if heading and headed else 0.0) for r, (heading, _) in zip(rows, blocks, strict=True)
    ]
    width, height = _A4_WIDTH_IN, sum(heights) + _TOP_IN
    n_panels = sum(len(curves) for _, curves in blocks)
    fig, pool = (_new_figure(width, height), []) if reuse is None else _reuse(reuse, width, height, n_panels)
    legend = _legend_width_in(fig, [t for _, curves in blocks for fc in curves for t in _legend_labels(fc)], 6.0)
    cell = width / ncols
    axes_width = cell - _LEFT_IN - 0.02 * cell - legend - _GAP_IN
    top = height - _TOP_IN
    for (heading, curves), n_rows in zip(blocks, rows, strict=True):
        if heading and headed:
            fig.text(
                0.01,
                (top - 0.04) / height,
                heading,
                fontsize=9,
                fontweight="bold",
                ha="left",
                va="top",
                gid=_HEADING_GID,
            )
            top -= _HEADING_IN
        for i, fc in enumerate(curves):
            r, c = divmod(i, ncols)
            cell_top = top - r * _ROW_IN
            ax = _place(
                fig,
                c * cell + _LEFT_IN,
                cell_top - _ROW_IN + _BOTTOM_IN,
                axes_width,
                _ROW_IN - _BOTTOM_IN - _TITLE_IN,
                pool.pop(0) if pool else None,
            )
            _draw_force(ax, fc, styles, fontsize=7.0)
        top -= n_rows * _ROW_IN
    n_cycles = len(dyn.cycles)
    head = title or "Contributions to the ground reaction and to the joint contact, ligament and bone forces"
    fig.suptitle(
        f"{head}{' (synthetic data)' if _is_synthetic(dyn) else ''}\n{_info(dyn, n_cycles)}",
        fontsize=9,
        y=1.0 - 0.04 / height,
        va="top",
    )
    _mark_synthetic(fig, dyn)
    return fig


def _legend_labels(fc: ForceCurves) -> list[str]:
    return [f"force, {fc.total_label}", *(_label(n) for n in fc.main), MOTION_LABEL, SUPPORT_LABEL]


def plot_paper_figures(pooled: Contributions, dyn: DynamicsOutput, *, n_top: int = 6) -> dict[str, Figure]:
    """One :func:`plot_contribution_panels` figure per group of :data:`FIGURE_GROUPS`
    (the paper's Figs. 2–7), keyed like it."""
    pooled = muscle_level(pooled, dyn)
    return {
        key: plot_contribution_panels(pooled, dyn, key, title=heading, n_top=n_top)
        for key, (heading, _) in FIGURE_GROUPS.items()
    }


def write_paper_figures(
    pooled: Contributions, dyn: DynamicsOutput, folder: str | Path, *, dpi: float = 120.0, n_top: int = 6
) -> dict[str, Path]:
    """Write what ``analyse --figures`` writes: ``comparison.png``
    (:func:`plot_comparison_panels`, Fig. 1) and ``<group>.png`` for each of
    :data:`FIGURE_GROUPS` (:func:`plot_paper_figures`, Figs. 2–7), atomically. The
    six groups are drawn one after the other into one figure whose axes are reused
    (the same pixels as :func:`plot_paper_figures`' figures, tested).

    Returns
    -------
    dict
        ``"comparison"`` and the group keys → the PNG written.
    """
    folder = Path(folder)
    pooled = muscle_level(pooled, dyn)
    written = {"comparison": save_figure(plot_comparison_panels(pooled, dyn), folder / "comparison.png", dpi=dpi)}
    fig: Figure | None = None  # one figure for the six groups: its axes (and their ticks) are reused
    for key, (heading, _) in FIGURE_GROUPS.items():
        fig = _panels(pooled, dyn, key, title=heading, n_top=n_top, ncols=2, reuse=fig)
        written[key] = save_figure(fig, folder / f"{key}.png", dpi=dpi)
    return written


def _paper_curve(key: str, value: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if isinstance(value, tuple) and len(value) == 2:
        x, y = (np.asarray(v, dtype=float).reshape(-1) for v in value)
    else:
        y = np.asarray(value, dtype=float).reshape(-1)
        x = np.linspace(0.0, 100.0, y.size)
    if x.size != y.size or y.size < 2 or not np.all(np.isfinite(x)):
        raise MuscleContribError(
            f"figures: paper curve {key!r} must be values on 0–100 % or (percent, values) of equal "
            f"lengths ≥ 2, got {x.size} and {y.size} points"
        )
    return x, y


def plot_comparison_panels(
    pooled: Contributions,
    dyn: DynamicsOutput,
    *,
    paper: Mapping[str, ArrayLike | tuple[ArrayLike, ArrayLike]] | None = None,
    paper_label: str = "published",
) -> Figure:
    """Fig. 1-style panels: how much of three forces the method assigns.

    For the vertical ground reaction, the total tibiofemoral contact (medial + lateral)
    and the hip superior–inferior contact (:data:`COMPARISON_FORCES`): the force
    (measured, or estimated by the optimisation), the sum of the muscles' and
    gravity's contributions, and the motion remainder (the part not assigned), over
    the mean gait cycle, BW. Each panel states the peaks of the three.

    Parameters
    ----------
    pooled, dyn
        As :func:`plot_force_contributions`.
    paper
        Optional reference curves to overlay, keyed by :data:`COMPARISON_FORCES`:
        values on 0–100 % (evenly spaced) or ``(percent, values)``, BW.
    paper_label
        Legend label of the reference curves.

    Returns
    -------
    matplotlib.figure.Figure
        Three axes; the legend below them.
    """
    paper = dict(paper or {})
    unknown = sorted(set(paper) - set(COMPARISON_FORCES))
    if unknown:
        raise MuscleContribError(f"figures: paper curves for {unknown}; expected keys among {list(COMPARISON_FORCES)}")
    references = {k: _paper_curve(k, v) for k, v in paper.items()}
    pooled = muscle_level(pooled, dyn)
    width, height, legend_in, left_in = _A4_WIDTH_IN, 3.3, 0.3, _LEFT_IN
    fig = _new_figure(width, height)
    cell = width / len(COMPARISON_FORCES)
    axes = [
        _place(
            fig,
            k * cell + left_in,
            legend_in + _BOTTOM_IN + 0.05,
            cell - left_in - 0.15,
            height - legend_in - _BOTTOM_IN - 0.05 - _TITLE_IN - 0.42,
        )
        for k in range(len(COMPARISON_FORCES))
    ]
    handles: dict[str, Any] = {}
    n_cycles = len(dyn.cycles)
    for ax, force in zip(axes, COMPARISON_FORCES, strict=True):
        fc = force_curves(pooled, dyn, force)
        x = fc.percent
        assigned, motion = fc.assigned, fc.motion
        lines = {
            "force (GRF measured, joint forces estimated)": ax.plot(
                x, fc.total, color="black", linewidth=1.8, gid="total"
            )[0],
            "muscles + gravity (assigned)": ax.plot(x, assigned, color="tab:blue", linewidth=1.5, gid="assigned")[0],
            MOTION_LABEL: ax.plot(x, motion, gid="motion", **(_MOTION_STYLE | {"linewidth": 1.4}))[0],
            SUPPORT_LABEL: ax.plot(x, fc.support, gid="support", **(_SUPPORT_STYLE | {"linewidth": 1.4}))[0],
        }
        ax.fill_between(x, 0.0, assigned, color="tab:blue", alpha=0.12, linewidth=0.0)
        if force in references:
            px, py = references[force]
            lines[paper_label] = ax.plot(px, py, color="tab:orange", linestyle=(0, (1, 1)), linewidth=1.6, gid="paper")[
                0
            ]
        _hline0(ax, color="0.55", linewidth=0.5)
        if fc.foot_off_percent is not None:
            _vline(ax, fc.foot_off_percent, color="0.35", linestyle=":", linewidth=0.9, gid="foot_off")
        handles.update(lines)

        def peak(y: NDArray[np.float64]) -> float:
            finite = np.where(np.isfinite(y), y, 0.0)
            return float(finite[np.argmax(np.abs(finite))])

        total_peak = peak(fc.total)
        share = abs(peak(motion)) / abs(total_peak) if total_peak else float("nan")
        # In the swing part of the cycle (upper right), where these forces are small.
        ax.text(
            0.98,
            0.97,
            f"peaks ({fc.unit})\nforce {total_peak:.2f}\nassigned {peak(assigned):.2f}\n"
            f"motion {peak(motion):.2f}\n({100 * share:.0f} % of force)\nsupport {peak(fc.support):.2f}",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=6,
            color="0.2",
            gid="peaks",
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.5},
        )
        ax.set_xlim(0.0, 100.0)
        _axis_text(ax, _COMPARISON_TITLES[force], "gait cycle (%)", fc.unit, 8.0)
        ax.tick_params(labelsize=6.5)
    fig.legend(
        list(handles.values()),
        list(handles.keys()),
        loc="lower center",
        bbox_to_anchor=(0.5, 0.0),
        ncols=len(handles),
        frameon=False,
        fontsize=7,
    )
    head = "What the method assigns to muscles and gravity (cf. Fig. 1)"
    fig.suptitle(
        f"{head}{' (synthetic data)' if _is_synthetic(dyn) else ''}\n{_info(dyn, n_cycles)}",
        fontsize=8.5,
        y=1.0 - 0.04 / height,
        va="top",
    )
    _mark_synthetic(fig, dyn)
    return fig
