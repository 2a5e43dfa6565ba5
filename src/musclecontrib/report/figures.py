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
- :func:`save_figure`: PNG, SVG or PDF by suffix, written atomically.

Every figure is a :class:`matplotlib.figure.Figure` with an Agg canvas (pyplot and its
global state are not used). Figures made from the synthetic trial are marked
"synthetic data".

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
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure, SubFigure
from matplotlib.transforms import blended_transform_factory
from numpy.typing import ArrayLike, NDArray

from musclecontrib.contributions import GRAVITY, MOTION, Contributions
from musclecontrib.force_curves import (
    ForceCurves,
    available_forces,
    force_curves,
    muscle_level,
)
from musclecontrib.errors import MuscleContribError
from musclecontrib.io.writers import write_atomic
from musclecontrib.synthetic import SYNTHETIC_SOURCE

if TYPE_CHECKING:
    from musclecontrib.stage_data import DynamicsOutput

__all__ = [
    "COMPARISON_FORCES",
    "FIGURE_GROUPS",
    "ForceCurves",
    "available_forces",
    "force_curves",
    "plot_comparison_panels",
    "plot_contribution_panels",
    "plot_force_contributions",
    "plot_paper_figures",
    "save_figure",
]

#: The paper's grouping of the forces into figures (Figs. 2–7): key → (heading, forces).
FIGURE_GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "ground_reaction": ("Ground reaction (cf. Fig. 2)",
                        ("grf_x", "grf_y", "grf_z", "grm_x", "grm_y", "grm_z")),
    "hip": ("Hip (cf. Fig. 3)",
            ("hip_contact_anterior_posterior", "hip_contact_superior_inferior", "hip_contact_medial_lateral")),
    "knee": ("Knee: tibiofemoral contact and ligaments (cf. Fig. 4)",
             ("tibiofemoral_medial", "tibiofemoral_lateral", "acl", "pcl")),
    "patellofemoral": ("Patellofemoral joint (cf. Fig. 5)",
                       ("patellofemoral_anterior_posterior", "patellofemoral_superior_inferior",
                        "patellofemoral_medial_lateral", "patellar_tendon")),
    "ankle": ("Ankle: contact and ligaments (cf. Fig. 6)",
              ("ankle_contact_anterior_posterior", "ankle_contact_superior_inferior",
               "ankle_contact_medial_lateral", "tical", "cafil")),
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
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22",
    "#17becf", "#000080", "#808000", "#00a3a8", "#8b4513", "#ff1493", "#2e8b57", "#daa520",
    "#4b0082", "#a0522d",
)
_LINESTYLES: tuple[Any, ...] = ("-", (0, (5, 1.5, 1, 1.5)), (0, (1, 1)))
_GRAVITY_STYLE: tuple[str, Any] = ("black", "-.")
_MOTION_STYLE = {"color": "0.25", "linestyle": "--", "linewidth": 1.1}
_SUPPORT_STYLE = {"color": "0.45", "linestyle": (0, (1, 1.2)), "linewidth": 1.1}
_TOTAL_COLOUR = "0.82"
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
    styles = {n: (_PALETTE[k % len(_PALETTE)], _LINESTYLES[(k // len(_PALETTE)) % len(_LINESTYLES)])
              for n, k in index.items()}
    styles[GRAVITY] = _GRAVITY_STYLE
    return styles


# ---------------------------------------------------------------------------- drawing
def _new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _root(fig: Figure | SubFigure) -> Figure:
    for _ in range(32):  # subfigures nest; .figure is the parent or the root
        if not isinstance(fig, SubFigure):
            return fig
        fig = fig.figure
    raise MuscleContribError("figures: cannot find the root figure of these axes")


def _is_synthetic(dyn: DynamicsOutput) -> bool:
    return Path(dyn.kinematics.trial.source) == SYNTHETIC_SOURCE


def _mark_synthetic(fig: Figure, dyn: DynamicsOutput) -> None:
    if _is_synthetic(dyn) and not any(t.get_gid() == _SYNTHETIC_GID for t in fig.texts):
        fig.text(0.005, 0.005, "synthetic data", ha="left", va="bottom", color="tab:red",
                 fontsize=8, fontweight="bold", gid=_SYNTHETIC_GID)


def _info(dyn: DynamicsOutput, n_cycles: int) -> str:
    source = Path(dyn.kinematics.trial.source)
    name = "synthetic walking trial" if _is_synthetic(dyn) else source.name
    cycles = f"mean of {n_cycles} cycle" + ("s" if n_cycles != 1 else "")
    return f"{name} · {dyn.kinematics.subject.side} limb · {cycles} · method of Moissenet et al. (2017)"


def _draw_force(ax: Axes, fc: ForceCurves, styles: Mapping[str, tuple[str, Any]], *, fontsize: float = 7.0) -> None:
    x = fc.percent
    ax.fill_between(x, 0.0, fc.total, color=_TOTAL_COLOUR, linewidth=0.0, zorder=1,
                    label=f"force, {fc.total_label}", gid="total")
    ax.axhline(0.0, color="0.55", linewidth=0.5, zorder=1.5)
    for name in fc.main:
        colour, style = styles.get(name, (_PALETTE[0], "-"))
        ax.plot(x, fc.curve(name), color=colour, linestyle=style, linewidth=1.3, zorder=3,
                label=_label(name), gid=f"contributor:{name}")
    ax.plot(x, fc.motion, zorder=2.5, label=MOTION_LABEL, gid="motion", **_MOTION_STYLE)
    ax.plot(x, fc.support, zorder=2.4, label=SUPPORT_LABEL, gid="support", **_SUPPORT_STYLE)
    if fc.foot_off_percent is not None:
        ax.axvline(fc.foot_off_percent, color="0.35", linestyle=":", linewidth=0.9, zorder=2, gid="foot_off")
        ax.text(fc.foot_off_percent + 1.0, 0.98, "foot off",
                transform=blended_transform_factory(ax.transData, ax.transAxes),
                ha="left", va="top", fontsize=fontsize - 1.5, color="0.35")
    ax.set_xlim(0.0, 100.0)
    ax.set_title(fc.title, fontsize=fontsize, loc="left")
    ax.set_xlabel("gait cycle (%)", fontsize=fontsize - 0.5)
    ax.set_ylabel(fc.unit, fontsize=fontsize - 0.5)
    ax.tick_params(labelsize=fontsize - 1.0)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, frameon=False,
              fontsize=fontsize - 1.0, handlelength=2.2, labelspacing=0.25)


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
        fig = _new_figure(6.3, 3.4)
        ax = fig.add_subplot()
        fig.suptitle(_info(dyn, fc.n_cycles), fontsize=7, color="0.3")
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
    if not isinstance(ncols, (int, np.integer)) or ncols < 1:
        raise MuscleContribError(f"figures: ncols must be a positive integer, got {ncols!r}")
    pooled = muscle_level(pooled, dyn)
    blocks = [(heading, [force_curves(pooled, dyn, f, n_top=n_top) for f in names])
              for heading, names in _blocks(forces)]
    styles = _assign_styles([fc.main for _, curves in blocks for fc in curves])
    rows = [-(-len(curves) // ncols) for _, curves in blocks]
    row_in, heading_in = 2.05, 0.3
    heights = [r * row_in + (heading_in if heading else 0.0) for r, (heading, _) in zip(rows, blocks)]
    fig = _new_figure(_A4_WIDTH_IN, sum(heights) + 0.45)
    containers: list[Figure | SubFigure] = (
        [fig] if len(blocks) == 1 else list(fig.subfigures(len(blocks), 1, height_ratios=heights))
    )
    n_cycles = len(dyn.cycles)
    for container, (heading, curves), n_rows in zip(containers, blocks, rows):
        axes = container.subplots(n_rows, ncols, squeeze=False).ravel()
        for ax, fc in zip(axes, curves):
            _draw_force(ax, fc, styles, fontsize=7.0)
        for ax in axes[len(curves):]:
            ax.remove()
        if heading and len(blocks) > 1:
            container.suptitle(heading, fontsize=9, fontweight="bold", x=0.01, ha="left")
    head = title or "Contributions to the ground reaction and to the joint contact, ligament and bone forces"
    fig.suptitle(f"{head}{' (synthetic data)' if _is_synthetic(dyn) else ''}\n{_info(dyn, n_cycles)}", fontsize=9)
    _mark_synthetic(fig, dyn)
    return fig


def plot_paper_figures(pooled: Contributions, dyn: DynamicsOutput, *, n_top: int = 6) -> dict[str, Figure]:
    """One :func:`plot_contribution_panels` figure per group of :data:`FIGURE_GROUPS`
    (the paper's Figs. 2–7), keyed like it."""
    pooled = muscle_level(pooled, dyn)
    return {key: plot_contribution_panels(pooled, dyn, key, title=heading, n_top=n_top)
            for key, (heading, _) in FIGURE_GROUPS.items()}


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
    fig = _new_figure(_A4_WIDTH_IN, 3.3)
    axes = fig.subplots(1, len(COMPARISON_FORCES), squeeze=False)[0]
    handles: dict[str, Any] = {}
    n_cycles = len(dyn.cycles)
    for ax, force in zip(axes, COMPARISON_FORCES):
        fc = force_curves(pooled, dyn, force)
        x = fc.percent
        assigned, motion = fc.assigned, fc.motion
        lines = {
            "force (GRF measured, joint forces estimated)":
                ax.plot(x, fc.total, color="black", linewidth=1.8, gid="total")[0],
            "muscles + gravity (assigned)": ax.plot(x, assigned, color="tab:blue", linewidth=1.5, gid="assigned")[0],
            MOTION_LABEL: ax.plot(x, motion, gid="motion", **(_MOTION_STYLE | {"linewidth": 1.4}))[0],
            SUPPORT_LABEL: ax.plot(x, fc.support, gid="support", **(_SUPPORT_STYLE | {"linewidth": 1.4}))[0],
        }
        ax.fill_between(x, 0.0, assigned, color="tab:blue", alpha=0.12, linewidth=0.0)
        if force in references:
            px, py = references[force]
            lines[paper_label] = ax.plot(px, py, color="tab:orange", linestyle=(0, (1, 1)), linewidth=1.6,
                                         gid="paper")[0]
        ax.axhline(0.0, color="0.55", linewidth=0.5)
        if fc.foot_off_percent is not None:
            ax.axvline(fc.foot_off_percent, color="0.35", linestyle=":", linewidth=0.9, gid="foot_off")
        handles.update(lines)

        def peak(y: NDArray[np.float64]) -> float:
            finite = np.where(np.isfinite(y), y, 0.0)
            return float(finite[np.argmax(np.abs(finite))])

        total_peak = peak(fc.total)
        share = abs(peak(motion)) / abs(total_peak) if total_peak else float("nan")
        # In the swing part of the cycle (upper right), where these forces are small.
        ax.text(0.98, 0.97,
                f"peaks ({fc.unit})\nforce {total_peak:.2f}\nassigned {peak(assigned):.2f}\n"
                f"motion {peak(motion):.2f}\n({100 * share:.0f} % of force)\nsupport {peak(fc.support):.2f}",
                transform=ax.transAxes, ha="right", va="top", fontsize=6, color="0.2", gid="peaks",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.5})
        ax.set_xlim(0.0, 100.0)
        ax.set_title(_COMPARISON_TITLES[force], fontsize=8, loc="left")
        ax.set_xlabel("gait cycle (%)", fontsize=7.5)
        ax.set_ylabel(fc.unit, fontsize=7.5)
        ax.tick_params(labelsize=6.5)
    fig.legend(list(handles.values()), list(handles.keys()), loc="outside lower center",
               ncols=len(handles), frameon=False, fontsize=7)
    head = "What the method assigns to muscles and gravity (cf. Fig. 1)"
    fig.suptitle(f"{head}{' (synthetic data)' if _is_synthetic(dyn) else ''}\n{_info(dyn, n_cycles)}", fontsize=8.5)
    _mark_synthetic(fig, dyn)
    return fig


# ----------------------------------------------------------------------------- saving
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
    return write_atomic(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi, metadata=metadata or None))
