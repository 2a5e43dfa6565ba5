"""Shared pieces of the signal modules: the default protocol's foot and pelvis
markers, the signal error, runs of frames and the geometry helpers on a trial.

Part of :mod:`musclecontrib.signals` (see its docstring for the conventions).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import numpy as np

from musclecontrib.errors import (
    MuscleContribError,
)
from musclecontrib.trial import Side, Trial

#: Foot markers of the default (IOR) protocol per side: heel (calcaneus) first, then the
#: forefoot markers (1st, 2nd and 5th metatarsal heads).
DEFAULT_FOOT_MARKERS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "right": ("R_FCC", "R_FM1", "R_FM2", "R_FM5"),
        "left": ("L_FCC", "L_FM1", "L_FM2", "L_FM5"),
    }
)


#: Pelvis markers of the default protocol (anterior and posterior iliac spines).
DEFAULT_PELVIS_MARKERS: tuple[str, ...] = ("R_IAS", "L_IAS", "R_IPS", "L_IPS")

_SIDES: tuple[Side, Side] = ("right", "left")


class SignalError(MuscleContribError, ValueError):
    """A signal or a filter setting that cannot be processed (NaN, cut-off, shape)."""


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``(start, stop)`` runs where a 1-D boolean array is True."""
    padded = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    steps = np.diff(padded.astype(np.int8))
    starts = np.flatnonzero(steps == 1)
    stops = np.flatnonzero(steps == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def _where(source: str) -> str:
    return f"{source}: " if source else ""


def _frames_text(start: int, stop: int, rate_hz: float | None) -> str:
    """'frames 120–135 (t = 1.200–1.350 s)' for the half-open run (start, stop)."""
    text = f"frames {start}–{stop - 1}" if stop - start > 1 else f"frame {start}"
    if rate_hz:
        text += f" (t = {start / rate_hz:.3f}–{(stop - 1) / rate_hz:.3f} s)"
    return text


def _unit_vertical(trial: Trial) -> np.ndarray:
    v = np.asarray(trial.vertical, dtype=float)
    norm = float(np.linalg.norm(v))
    if not np.isfinite(norm) or norm == 0:
        raise SignalError(f"{trial.source}: the trial's vertical {v} is not a direction")
    return v / norm


def _horizontal(vectors: np.ndarray, vertical: np.ndarray) -> np.ndarray:
    """Projection of ``(..., 3)`` vectors onto the horizontal plane."""
    return np.asarray(vectors - (vectors @ vertical)[..., None] * vertical)


def _horizontal_basis(vertical: np.ndarray) -> np.ndarray:
    """Two orthonormal horizontal axes, ``(2, 3)``."""
    helper = np.eye(3)[int(np.argmin(np.abs(vertical)))]
    e1 = np.cross(vertical, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(vertical, e1)
    return np.stack([e1, e2])


def _nanmean_markers(trial: Trial, labels: Sequence[str]) -> np.ndarray:
    """Mean position of the given markers per frame, ignoring missing ones, ``(n, 3)``."""
    stacked = np.stack([trial.marker(label) for label in labels], axis=1)  # (n, k, 3)
    finite = np.isfinite(stacked).all(axis=2)
    total = np.where(finite[..., None], stacked, 0.0).sum(axis=1)
    count = finite.sum(axis=1)[:, None]
    return np.asarray(np.divide(total, count, out=np.full(total.shape, np.nan), where=count > 0))


def _nanmedian(a: np.ndarray, axis: int = 0) -> np.ndarray:
    """Median ignoring NaN; NaN (without a warning) where a slice has no finite value."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="All-NaN slice encountered", category=RuntimeWarning)
        median: np.ndarray = np.nanmedian(a, axis=axis)  # an array: callers pass (k, ...) arrays
        return median


def _inside_convex_polygon(points_2d: np.ndarray, corners_2d: np.ndarray) -> np.ndarray:
    """Whether 2-D points ``(k, 2)`` lie inside (or on) a convex polygon ``(m, 2)``."""
    centre = corners_2d.mean(axis=0)
    angles = np.arctan2(corners_2d[:, 1] - centre[1], corners_2d[:, 0] - centre[0])
    ring = corners_2d[np.argsort(angles)]  # counter-clockwise
    edges = np.roll(ring, -1, axis=0) - ring  # (m, 2)
    rel = points_2d[:, None, :] - ring[None, :, :]  # (k, m, 2)
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
    return np.asarray(np.all(cross >= -1e-12, axis=1) & np.isfinite(points_2d).all(axis=1))


def _check_side(side: str) -> Side:
    if side not in _SIDES:
        raise SignalError(f"side must be 'right' or 'left', got {side!r}")
    return side


def _foot_labels(foot_marker_labels: Mapping[str, Sequence[str]], side: str, source: object) -> tuple[str, ...]:
    labels = tuple(foot_marker_labels.get(side, ()))
    if not labels:
        raise SignalError(f"{source}: no foot markers given for the {side} side")
    return labels
