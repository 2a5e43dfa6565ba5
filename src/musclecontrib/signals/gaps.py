"""Gaps in marker trajectories: found, reported and filled by not-a-knot cubic
splines (METHOD.md §8; longer gaps are an error naming marker and frames).

Part of :mod:`musclecontrib.signals` (see its docstring for the conventions).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from musclecontrib.constants import DEFAULT_MAX_GAP_FRAMES
from musclecontrib.errors import (
    GapTooLongError,
    MissingMarkerError,
)
from musclecontrib.signals.common import SignalError, _frames_text, _true_runs, _where
from musclecontrib.trial import Trial


def find_gaps(x: ArrayLike) -> list[tuple[int, int]]:
    """Runs of missing frames of a trajectory.

    Parameters
    ----------
    x
        Samples, time along axis 0: ``(n_frames,)``, ``(n_frames, 3)`` or any
        ``(n_frames, ...)``. A frame is missing when any of its values is NaN or
        infinite.

    Returns
    -------
    list of (int, int)
        Half-open ``(start, stop)`` frame runs, in time order: ``x[start:stop]`` is
        missing, ``x[start - 1]`` and ``x[stop]`` (when they exist) are not.

    Examples
    --------
    >>> find_gaps([0.0, np.nan, np.nan, 3.0, np.nan])
    [(1, 3), (4, 5)]
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        raise SignalError("find_gaps needs an array with time along axis 0, got a scalar")
    missing = ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
    return _true_runs(missing)


GapPosition = Literal["interior", "leading", "trailing"]


@dataclass(frozen=True)
class Gap:
    """One run of missing frames of one marker.

    Attributes
    ----------
    marker
        Marker label.
    start_frame, stop_frame
        Half-open run of missing frames ``[start_frame, stop_frame)``.
    position
        ``"interior"`` (valid frames on both sides), ``"leading"`` (from frame 0) or
        ``"trailing"`` (to the last frame).
    filled
        Whether :func:`fill_gaps` filled it (only interior gaps can be filled).
    """

    marker: str
    start_frame: int
    stop_frame: int
    position: GapPosition
    filled: bool

    @property
    def n_frames(self) -> int:
        """Number of missing frames."""
        return self.stop_frame - self.start_frame


@dataclass(frozen=True)
class GapReport:
    """What :func:`fill_gaps` found and did.

    Leading and trailing gaps (a marker not yet or no longer seen at the start or end of
    the trial) cannot be interpolated: they stay NaN and are listed here, so that later
    stages can crop the trial to :meth:`valid_range`.

    Attributes
    ----------
    source
        File the markers came from (for messages).
    n_frames
        Number of frames.
    max_gap_frames
        Longest interior gap that was allowed to be filled, frames.
    gaps
        Every gap of every marker, by marker then time.
    missing_markers
        Markers that are missing in every frame (nothing to fill; left NaN).
    """

    source: str
    n_frames: int
    max_gap_frames: int
    gaps: tuple[Gap, ...]
    missing_markers: tuple[str, ...]

    @property
    def filled(self) -> tuple[Gap, ...]:
        """The interior gaps that were filled."""
        return tuple(g for g in self.gaps if g.filled)

    @property
    def unfilled(self) -> tuple[Gap, ...]:
        """The gaps left NaN: leading, trailing, and long interior ones (``long_gaps="keep"``)."""
        return tuple(g for g in self.gaps if not g.filled)

    @property
    def long_gaps(self) -> tuple[Gap, ...]:
        """Interior gaps longer than :attr:`max_gap_frames`, left NaN (``long_gaps="keep"``)."""
        return tuple(g for g in self.gaps if g.position == "interior" and not g.filled)

    def gap_free_stretches(self) -> list[tuple[int, int]]:
        """Half-open frame ranges ``[start, stop)`` that no long interior gap touches, in
        time order (the whole trial when there is none)."""
        cut = np.zeros(self.n_frames, dtype=bool)
        for gap in self.long_gaps:
            cut[gap.start_frame : gap.stop_frame] = True
        return [(int(a), int(b)) for a, b in _true_runs(~cut)]

    def valid_range(self, labels: Sequence[str] | None = None) -> tuple[int, int]:
        """Frames where the markers have no leading or trailing gap.

        Parameters
        ----------
        labels
            Markers to consider; default all markers except the entirely missing ones.

        Returns
        -------
        (int, int)
            Half-open ``(start, stop)``; empty (``start == stop``) when the markers
            are never all present together.

        Raises
        ------
        MissingMarkerError
            When one of ``labels`` is missing in every frame.
        """
        if labels is not None:
            absent = [m for m in labels if m in self.missing_markers]
            if absent:
                raise MissingMarkerError(
                    f"{_where(self.source)}marker(s) {', '.join(map(repr, absent))} missing in every frame"
                )
        wanted = None if labels is None else set(labels)
        start, stop = 0, self.n_frames
        for gap in self.gaps:
            if wanted is not None and gap.marker not in wanted:
                continue
            if gap.position == "leading":
                start = max(start, gap.stop_frame)
            elif gap.position == "trailing":
                stop = min(stop, gap.start_frame)
        return start, max(start, stop)

    def summary(self) -> str:
        """One line: how many gaps were filled and what is left."""
        parts = [f"{len(self.filled)} gap(s) filled"]
        if self.unfilled:
            parts.append(f"{len(self.unfilled)} leading/trailing gap(s) left NaN")
        if self.missing_markers:
            parts.append(f"missing markers: {', '.join(self.missing_markers)}")
        return f"{_where(self.source)}" + "; ".join(parts)


def fill_gaps(
    markers_m: ArrayLike,
    labels: Sequence[str],
    *,
    max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES,
    source: str = "",
    rate_hz: float | None = None,
    long_gaps: Literal["raise", "keep"] = "raise",
) -> tuple[np.ndarray, GapReport]:
    """Fill the interior gaps of marker trajectories with cubic splines.

    Each marker is interpolated by a :class:`scipy.interpolate.CubicSpline` with
    not-a-knot end conditions through **all** its valid frames, evaluated at the missing
    frames of its interior gaps. The interpolating spline keeps the measured samples
    unchanged, is C² across the gap, and its influence decays fast away from each knot,
    so a gap is filled from the frames around it. Not-a-knot (rather than natural) end
    conditions make the spline reproduce any cubic polynomial exactly: a trajectory
    that is a cubic of time is filled without error.

    A frame is missing for a marker when any of its coordinates is NaN (or infinite);
    then all three are replaced. Leading and trailing gaps cannot be interpolated and
    stay NaN (see :class:`GapReport`); markers missing in every frame stay NaN and are
    listed in :attr:`GapReport.missing_markers`.

    Parameters
    ----------
    markers_m
        Marker positions, ``(n_frames, n_markers, 3)``, m; NaN where missing. Not
        modified.
    labels
        Marker labels, ``n_markers`` of them (used in the report and in errors).
    max_gap_frames
        Longest interior gap that may be filled, frames.
    source
        File the markers came from, named in errors.
    rate_hz
        Sampling rate, Hz; when given, errors also give the gap's times.
    long_gaps
        ``"raise"``: an interior gap longer than ``max_gap_frames`` is an error;
        ``"keep"``: it stays NaN, reported as an unfilled interior gap
        (:attr:`GapReport.long_gaps`), and the marker's other gaps are filled.

    Returns
    -------
    filled_m : numpy.ndarray
        A new array, ``(n_frames, n_markers, 3)``, m, with the interior gaps filled.
    report : GapReport
        Every gap found, whether it was filled, and the entirely missing markers.

    Raises
    ------
    GapTooLongError
        When an interior gap is longer than ``max_gap_frames``; the message lists
        every such gap with its marker and frames (and times when ``rate_hz`` is given).
    SignalError
        When the array does not have the shape ``(n_frames, len(labels), k)``.

    Examples
    --------
    >>> t = np.arange(20.0)
    >>> x = np.stack([t**3, t, 0 * t], axis=1)[:, None, :]
    >>> x[5:8] = np.nan
    >>> filled, report = fill_gaps(x, ["M"], max_gap_frames=5)
    >>> bool(np.allclose(filled[5:8, 0, 0], t[5:8] ** 3))
    True
    """
    x = np.array(markers_m, dtype=float)  # a copy: the input is never modified
    if x.ndim != 3 or x.shape[1] != len(labels):
        raise SignalError(
            f"{_where(source)}markers must be (n_frames, n_markers={len(labels)}, 3), got shape {x.shape}"
        )
    if max_gap_frames < 0:
        raise SignalError(f"max_gap_frames must be >= 0, got {max_gap_frames}")
    if long_gaps not in ("raise", "keep"):
        raise SignalError(f"long_gaps must be 'raise' or 'keep', got {long_gaps!r}")
    n_frames = x.shape[0]
    missing = ~np.isfinite(x).all(axis=2)  # (n_frames, n_markers)
    gaps: list[Gap] = []
    too_long: list[str] = []
    entirely_missing: list[str] = []
    for j, label in enumerate(labels):
        column = missing[:, j]
        if not column.any():
            continue
        if column.all():
            entirely_missing.append(str(label))
            continue
        fill_frames: list[np.ndarray] = []
        for start, stop in _true_runs(column):
            if start == 0:
                gaps.append(Gap(str(label), start, stop, "leading", False))
            elif stop == n_frames:
                gaps.append(Gap(str(label), start, stop, "trailing", False))
            elif stop - start > max_gap_frames:
                if long_gaps == "keep":
                    gaps.append(Gap(str(label), start, stop, "interior", False))
                    continue
                too_long.append(
                    f"marker {label!r} has a gap of {stop - start} frames at {_frames_text(start, stop, rate_hz)}"
                )
            else:
                gaps.append(Gap(str(label), start, stop, "interior", True))
                fill_frames.append(np.arange(start, stop))
        if fill_frames and not too_long:
            from scipy.interpolate import CubicSpline  # here: scipy.interpolate is slow to import

            valid = np.flatnonzero(~column)
            spline = CubicSpline(valid, x[valid, j, :], axis=0, bc_type="not-a-knot")
            frames = np.concatenate(fill_frames)
            x[frames, j, :] = spline(frames)
    if too_long:
        shown = too_long[:5]
        more = f"; and {len(too_long) - 5} more" if len(too_long) > 5 else ""
        raise GapTooLongError(
            f"{_where(source)}" + "; ".join(shown) + more + f" — longer than the "
            f"{max_gap_frames} frames that may be filled by cubic splines (raise the "
            "maximum gap with --max-gap FRAMES, KinematicsSettings.max_gap_frames in Python, "
            "or fill it in the capture software)"
        )
    report = GapReport(
        source=str(source),
        n_frames=n_frames,
        max_gap_frames=int(max_gap_frames),
        gaps=tuple(gaps),
        missing_markers=tuple(entirely_missing),
    )
    return x, report


def fill_trial_gaps(trial: Trial, *, max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES) -> tuple[Trial, GapReport]:
    """:func:`fill_gaps` on a trial's markers; returns a new trial and the report."""
    filled, report = fill_gaps(
        trial.markers_m,
        trial.marker_labels,
        max_gap_frames=max_gap_frames,
        source=str(trial.source),
        rate_hz=trial.point_rate_hz,
    )
    return trial.with_markers(filled), report
