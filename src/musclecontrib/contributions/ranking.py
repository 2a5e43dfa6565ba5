"""Muscles from lines of action, mean cycles and the ranking of contributors (METHOD.md §8).

:func:`pool_contributions` sums lines of action into groups (muscles); :func:`cycle_curves`
and :func:`mean_cycle` time-normalise a per-frame quantity to 0–100 % of the cycle;
:func:`top_contributors` keeps the largest positive and negative contributors of a force.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.constants import CYCLE_POINTS
from musclecontrib.contributions.core import Contributions
from musclecontrib.errors import MuscleContribError
from musclecontrib.signals import Cycle, time_normalise

if TYPE_CHECKING:
    from musclecontrib.stage_data import DynamicsOutput

__all__ = [
    "RANKING_FLOOR_BW",
    "cycle_curves",
    "mean_cycle",
    "muscle_contributions",
    "pool_contributions",
    "ranking_scale",
    "top_contributors",
]


def pool_contributions(contrib: Contributions, pooling: ArrayLike, names: Sequence[str]) -> Contributions:
    """Sum the lines of action into groups (muscles), keeping gravity and motion.

    Parameters
    ----------
    contrib
        Per-line contributions (:func:`compute_contributions`).
    pooling
        ``(n_groups, n_lines)`` 0/1 matrix
        (:meth:`~musclecontrib.model.geometry.MuscleGeometry.pooling_matrix`).
    names
        ``(n_groups,)`` group names.

    Returns
    -------
    Contributions
        Contributors: the groups (kind ``"muscle"``), gravity, motion. Sums over all
        contributors are unchanged; a NaN line makes its group NaN.
    """
    p = np.asarray(pooling, dtype=float)
    lines = np.array([k == "line" for k in contrib.contributor_kinds])
    n_lines = int(lines.sum())
    if p.ndim != 2 or p.shape[1] != n_lines or len(names) != p.shape[0]:
        raise MuscleContribError(
            f"contributions: pooling matrix {p.shape} and {len(names)} names do not fit {n_lines} lines of action"
        )
    rest = ~lines
    # the lines come first (compute_contributions' order): a slice is a view, a mask a copy
    chosen: slice | NDArray[np.bool_] = slice(0, n_lines) if lines[:n_lines].all() else lines

    def pool(values: NDArray[np.float64], axis_tail: bool) -> NDArray[np.float64]:
        if axis_tail:  # (n, n_c, k)
            pooled = p @ values[:, chosen]
        else:  # (n, n_c); stacked per frame: BLAS rounds a 2-D gemm's rows by its row count
            pooled = (values[:, None, chosen] @ p.T)[:, 0]
        return np.concatenate([pooled, values[:, rest]], axis=1)

    residual_lines = (np.abs(contrib.equation_residual_n[:, None, chosen]) @ p.T)[:, 0]
    return replace(
        contrib,
        contributor_names=(
            *tuple(names),
            *(n for n, keep in zip(contrib.contributor_names, rest, strict=True) if keep),
        ),
        contributor_kinds=(
            *(("muscle",) * p.shape[0]),
            *(k for k, keep in zip(contrib.contributor_kinds, rest, strict=True) if keep),
        ),
        wrench=pool(contrib.wrench, True),
        free_moment_nm=pool(contrib.free_moment_nm, False),
        inertial_wrench=None if contrib.inertial_wrench is None else pool(contrib.inertial_wrench, True),
        forces_n=pool(contrib.forces_n, True),
        equation_residual_n=np.concatenate([residual_lines, contrib.equation_residual_n[:, rest]], axis=1),
    )


def muscle_contributions(contrib: Contributions, dyn: DynamicsOutput) -> Contributions:
    """Per-muscle contributions (METHOD.md §8): lines pooled by
    ``dyn.paths.geometry.pooling_matrix("muscle")``, named by ``geometry.muscle_names``."""
    geometry = dyn.paths.geometry
    return pool_contributions(contrib, geometry.pooling_matrix("muscle"), geometry.muscle_names)


# -------------------------------------------------------------------------- reporting
#: Smallest force maximum (BW, or BW·LL for moments) that :func:`ranking_scale` uses.
#: METHOD.md §8 keeps contributors above 10 % of the force's maximum; for a force that
#: is ≈ 0 over the cycle (a slack ligament; the horizontal moments about the CoP,
#: zero by definition) that threshold is ≈ 0 and every contributor would be listed.
#: Below 0.01 BW the threshold is therefore 1e-3 BW (our addition).
RANKING_FLOOR_BW: float = 0.01


def ranking_scale(force_max: float) -> float:
    """The force maximum used for ranking: ``max(force_max, RANKING_FLOOR_BW)``."""
    return max(float(force_max), RANKING_FLOOR_BW)


def cycle_curves(
    values: ArrayLike, frames: ArrayLike, cycles: Sequence[Cycle], *, n_points: int = CYCLE_POINTS
) -> NDArray[np.float64]:
    """A per-frame quantity time-normalised to 0–100 % on each cycle.

    Parameters and errors as :func:`mean_cycle`.

    Returns
    -------
    ndarray
        ``(n_cycles, n_points, ...)``.
    """
    arr = np.asarray(values, dtype=float)
    fr = np.asarray(frames, dtype=np.intp)
    if not cycles:
        raise MuscleContribError("contributions: no cycle to average")

    def position(frame: int) -> int | None:  # the last index of the frame, as a dict of fr would give
        where = np.flatnonzero(fr == frame)
        return int(where[-1]) if where.size else None

    curves = []
    for c in cycles:
        start, end = position(c.start_frame), position(c.end_frame)
        if start is None or end is None or end - start != c.end_frame - c.start_frame:
            raise MuscleContribError(
                f"contributions: cycle of frames {c.start_frame}–{c.end_frame} is not among the analysed frames"
            )
        curves.append(time_normalise(arr, start, end, n_points=n_points))
    return np.stack(curves)


def mean_cycle(
    values: ArrayLike, frames: ArrayLike, cycles: Sequence[Cycle], *, n_points: int = CYCLE_POINTS
) -> NDArray[np.float64]:
    """Mean over cycles of a per-frame quantity, time-normalised to 0–100 %.

    Parameters
    ----------
    values
        ``(n, ...)`` over the analysed frames.
    frames
        ``(n,)`` their trial frame indices (``Contributions.frames``).
    cycles
        The cycles to average (``DynamicsOutput.cycles``); each must lie inside
        ``frames`` as a contiguous run.
    n_points
        Points per cycle.

    Returns
    -------
    ndarray
        ``(n_points, ...)``.
    """
    mean: NDArray[np.float64] = np.mean(cycle_curves(values, frames, cycles, n_points=n_points), axis=0)
    return mean


def top_contributors(
    mean_curves: ArrayLike,
    names: Sequence[str],
    force_max: float,
    *,
    n_top: int = 6,
    threshold_fraction: float = 0.1,
) -> dict[str, list[dict[str, Any]]]:
    """The largest positive and negative contributors to one force (METHOD.md §8).

    Reading of "the 6 largest positive and 6 largest negative contributors, keeping
    only those whose maximum contribution exceeds 10 % of the maximum of the force":
    a contributor is *positive* when its largest value over the mean cycle,
    ``max_t C(t)``, exceeds ``threshold_fraction · force_max``; positives are ranked by
    that value, largest first. It is *negative* when ``−min_t C(t)`` exceeds the same
    threshold; negatives are ranked by their most negative value. A contributor can be
    both. ``force_max`` is the maximum of |force| over the mean cycle (the caller
    passes it; with closure it is ``max_t |Σ_c C(t)|`` over all contributors). NaN
    points are ignored; an all-NaN contributor is never listed.

    Parameters
    ----------
    mean_curves
        ``(n_points, n_c)`` mean-cycle contributions (``cycle_percent``, contributor).
    names
        ``(n_c,)`` contributor names.
    force_max
        The force's maximum magnitude over the mean cycle (same unit as the curves).
    n_top
        Number of contributors kept on each side.
    threshold_fraction
        Fraction of ``force_max`` a peak must exceed.

    Returns
    -------
    dict
        ``{"positive": [...], "negative": [...]}``, each entry
        ``{"name", "peak", "cycle_percent"}`` (peak value with its sign and where it
        occurs, 0–100 %).
    """
    curves = np.asarray(mean_curves, dtype=float)
    if curves.ndim != 2 or curves.shape[1] != len(names):
        raise MuscleContribError(
            f"top_contributors: mean_curves must be (cycle_percent, {len(names)}), got {curves.shape}"
        )
    fmax = float(force_max)
    if not np.isfinite(fmax) or fmax < 0:
        raise MuscleContribError(f"top_contributors: force_max must be a finite non-negative number, got {force_max!r}")
    percent = np.linspace(0.0, 100.0, curves.shape[0])
    threshold = threshold_fraction * fmax
    valid = np.any(np.isfinite(curves), axis=0)
    filled_hi = np.where(np.isfinite(curves), curves, -np.inf)
    filled_lo = np.where(np.isfinite(curves), curves, np.inf)
    hi_at, lo_at = np.argmax(filled_hi, axis=0), np.argmin(filled_lo, axis=0)
    hi = np.where(valid, filled_hi[hi_at, np.arange(curves.shape[1])], -np.inf)
    lo = np.where(valid, filled_lo[lo_at, np.arange(curves.shape[1])], np.inf)

    def entries(order: NDArray[np.intp], values: NDArray[np.float64], at: NDArray[np.intp]) -> list[dict[str, Any]]:
        return [
            {"name": str(names[k]), "peak": float(values[k]), "cycle_percent": float(percent[at[k]])}
            for k in order[:n_top]
        ]

    pos = np.flatnonzero(hi > threshold)
    neg = np.flatnonzero(-lo > threshold)
    pos = pos[np.argsort(-hi[pos], kind="stable")]
    neg = neg[np.argsort(lo[neg], kind="stable")]
    return {"positive": entries(pos, hi, hi_at), "negative": entries(neg, lo, lo_at)}
