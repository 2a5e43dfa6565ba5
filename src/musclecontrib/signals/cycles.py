"""Gait cycles (foot strike to foot strike of the same side) from events, plates
and markers, and the time normalisation to 0–100 % of the cycle.

Part of :mod:`musclecontrib.signals` (see its docstring for the conventions).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike

from musclecontrib.constants import CYCLE_POINTS
from musclecontrib.errors import (
    MissingMarkerError,
    NoContactError,
)
from musclecontrib.signals.common import (
    DEFAULT_FOOT_MARKERS,
    DEFAULT_PELVIS_MARKERS,
    SignalError,
    _check_side,
    _where,
)
from musclecontrib.signals.contacts import PlateContact, plate_contacts
from musclecontrib.signals.events import (
    PlateStrike,
    _check_plate_strike,
    detect_events_from_markers,
    plate_strike_frame,
)
from musclecontrib.trial import Side, Trial

#: Where a detected or read gait event comes from (:attr:`Cycle.event_sources`).
EventSource = Literal["file", "plate", "markers"]

#: How the marker-detected foot strikes are placed when the same foot also lands on a
#: plate in the trial (docs/gait_events.md):
#:
#: - ``"plate_offset"`` (default): shifted by the median difference, in frames, between
#:   that foot's plate strikes and the marker strikes found within the merge tolerance
#:   of them in the same trial; unshifted when the foot has no such pair. The marker
#:   strikes come 0-4 frames early on the reference trials (mean 2.4, over the 10
#:   strikes of the two C3D trials with events), by an amount that depends on the
#:   speed and the marker placement; the trial's own plate events calibrate it, the
#:   principle of Vicon Nexus' "Autocorrelate Events" and of Visual3D's pattern
#:   recognition (Stanhope et al. 1990, Med Biol Eng Comput 28:355-360), which place
#:   the events off the plates from the foot's kinematics at the plate-detected ones
#:   (this is the simplest form of it: a constant offset). Foot offs are not shifted.
#: - ``"as_detected"``: the markers' strikes as found (this package before issue 20.4).
MarkerStrikes = Literal["plate_offset", "as_detected"]

MARKER_STRIKES: tuple[str, ...] = get_args(MarkerStrikes)


def _check_marker_strikes(rule: str) -> None:
    if rule not in MARKER_STRIKES:
        raise SignalError(f"marker_strikes must be one of {', '.join(MARKER_STRIKES)}, got {rule!r}")


_PLATE_STRIKE_TEXT: dict[str, str] = {
    "last_unloaded": "the last frame before the force plate's vertical force exceeds its threshold "
    "(foot strike; BTK's convention) "
    "and the first frame after it falls to it (foot off)",
    "first_loaded": "the first frame the force plate's vertical force exceeds its threshold (foot strike) "
    "and the first frame after it falls to it (foot off)",
}
_MARKER_TEXT = "the markers: heel and toe relative to the pelvis (Zeni et al. 2008), refined by the foot's speed"


def event_source_descriptions(
    plate_strike: PlateStrike = "last_unloaded", marker_strikes: MarkerStrikes = "plate_offset"
) -> dict[str, str]:
    """What each event source (:data:`EventSource`) means under these rules, for the
    summaries (``summary.json``'s ``event_sources``)."""
    _check_plate_strike(plate_strike)
    _check_marker_strikes(marker_strikes)
    markers = _MARKER_TEXT
    if marker_strikes == "plate_offset":
        markers += (
            "; the strikes shifted by the median offset between that foot's plate strikes and the marker "
            "strikes in the same trial, when it has both"
        )
    return {"file": "the trial's events", "plate": _PLATE_STRIKE_TEXT[plate_strike], "markers": markers}


#: What each source means under the default rules, for the summaries.
EVENT_SOURCE_DESCRIPTIONS: dict[str, str] = event_source_descriptions()


def plate_offset_frames(plate_strikes: np.ndarray, marker_strikes: np.ndarray, tolerance: int) -> int | None:
    """Median of ``plate − marker`` over the plate strikes that have a marker strike
    within ``tolerance`` frames (the nearest), rounded to a frame; None without a pair.

    Examples
    --------
    >>> plate_offset_frames(np.array([134]), np.array([130, 377]), 20)
    4
    """
    gaps = []
    for frame in np.asarray(plate_strikes, dtype=int):
        if marker_strikes.size:
            nearest = int(marker_strikes[np.argmin(np.abs(marker_strikes - frame))])
            if abs(nearest - frame) <= tolerance:
                gaps.append(frame - nearest)
    return int(np.rint(np.median(gaps))) if gaps else None


@dataclass(frozen=True)
class Cycle:
    """One gait cycle of one side.

    Attributes
    ----------
    side
        ``"right"`` or ``"left"``.
    start_frame
        Foot strike that starts the cycle (0 %).
    end_frame
        Next foot strike of the same side (100 %); the cycle's frames are
        ``start_frame … end_frame`` inclusive.
    foot_off_frame
        Foot off of the same side between them (end of stance); None when neither
        the events nor the detection give one.
    plate_index
        Index in :attr:`Trial.plates` of the plate that carries the whole stance, or
        None when the stance is not on a single plate (see :func:`stance_plate`).
    events_from
        ``"file"`` when the strikes are the trial's events, ``"detected"`` otherwise.
    event_sources
        Where each of the cycle's events comes from, ``(foot strike, foot off, next
        foot strike)``: ``"file"`` (the trial's events), ``"plate"`` (the plate's
        vertical force crossing its threshold, :attr:`ForcePlate.threshold_n`) or
        ``"markers"`` (Zeni et al. 2008, refined by the foot's speed); None for the
        foot off when there is none, and for all three when not recorded.
    """

    side: Side
    start_frame: int
    end_frame: int
    foot_off_frame: int | None
    plate_index: int | None
    events_from: Literal["file", "detected"]
    event_sources: tuple[EventSource, EventSource | None, EventSource] | None = None

    @property
    def frames(self) -> slice:
        """Slice of the cycle's frames, both strikes included."""
        return slice(self.start_frame, self.end_frame + 1)

    @property
    def stance_fraction(self) -> float | None:
        """Stance duration over cycle duration (None without foot off)."""
        if self.foot_off_frame is None:
            return None
        return (self.foot_off_frame - self.start_frame) / (self.end_frame - self.start_frame)


def cycle_events(cycle: Cycle) -> dict[str, str | None] | None:
    """``{"foot_strike", "foot_off", "next_foot_strike"}``: each event's source
    (:data:`EVENT_SOURCE_DESCRIPTIONS`), for the summaries; None when not recorded."""
    if cycle.event_sources is None:
        return None
    return dict(zip(("foot_strike", "foot_off", "next_foot_strike"), cycle.event_sources, strict=True))


def _event_frames(trial: Trial, side: Side, kind: Literal["foot_strike", "foot_off"]) -> np.ndarray:
    frames = np.rint(trial.events_of(side, kind) * trial.point_rate_hz).astype(int)
    frames = frames[(frames >= 0) & (frames < trial.n_frames)]
    return np.unique(frames)


def _merge(primary: np.ndarray, secondary: np.ndarray, tolerance: int) -> np.ndarray:
    """``primary`` plus the frames of ``secondary`` farther than ``tolerance`` from it."""
    kept = [int(f) for f in secondary if primary.size == 0 or np.min(np.abs(primary - f)) > tolerance]
    return np.unique(np.concatenate([primary.astype(int), np.array(kept, dtype=int)]))


def _stance_plate_index(
    contacts: Sequence[PlateContact],
    side: Side,
    strike: int,
    stance_end: int,
    tolerance: int,
) -> int | None:
    overlapping = [c for c in contacts if c.side == side and c.start_frame < stance_end and c.end_frame > strike]
    if len({c.plate_index for c in overlapping}) != 1 or len(overlapping) != 1:
        return None
    contact = overlapping[0]
    if not contact.clean or abs(contact.start_frame - strike) > tolerance:
        return None
    return contact.plate_index


def stance_plate(
    trial: Trial,
    side: Side,
    cycle: Cycle,
    *,
    foot_marker_labels: Mapping[str, Sequence[str]] = DEFAULT_FOOT_MARKERS,
    strike_tolerance_s: float = 0.05,
) -> int | None:
    """Index of the force plate that carries the stance of a cycle, or None.

    The stance (``cycle.start_frame`` to its foot off, or to ``end_frame`` without one)
    is on a single plate when exactly one plate contact of that side overlaps it, that
    contact starts within ``strike_tolerance_s`` of the foot strike, only that foot
    loads the plate and its markers lie inside the plate's outline
    (:attr:`PlateContact.clean`).

    Parameters
    ----------
    trial
        The trial.
    side
        ``"right"`` or ``"left"``.
    cycle
        The cycle.
    foot_marker_labels
        Foot markers per side.
    strike_tolerance_s
        Largest difference between the foot strike and the plate's loading, s.

    Returns
    -------
    int or None
        Plate index in :attr:`Trial.plates`.
    """
    side = _check_side(side)
    contacts = plate_contacts(trial, foot_marker_labels=foot_marker_labels)
    stance_end = cycle.foot_off_frame if cycle.foot_off_frame is not None else cycle.end_frame
    tolerance = max(1, int(math.ceil(strike_tolerance_s * trial.point_rate_hz)))
    return _stance_plate_index(contacts, side, cycle.start_frame, stance_end, tolerance)


def gait_cycles(
    trial: Trial,
    side: Side,
    *,
    foot_marker_labels: Mapping[str, Sequence[str]] = DEFAULT_FOOT_MARKERS,
    pelvis_marker_labels: Sequence[str] = DEFAULT_PELVIS_MARKERS,
    events: Literal["auto", "file", "detect"] = "auto",
    strike_tolerance_s: float = 0.05,
    merge_tolerance_s: float = 0.2,
    plate_strike: PlateStrike = "last_unloaded",
    marker_strikes: MarkerStrikes = "plate_offset",
) -> list[Cycle]:
    """Full gait cycles of one side: foot strike to next foot strike of the same side.

    Event sources (``events``):

    - ``"auto"`` (default): the trial's events when it has foot strikes of that side,
      otherwise detection;
    - ``"file"``: only the trial's events;
    - ``"detect"``: ignore the trial's events.

    With the file's strikes, foot offs are the file's when it has foot offs of that
    side, otherwise detected (None when the markers needed are absent). Detection combines the force plates
    (:func:`detect_foot_strikes_from_plates`, used where a foot lands on a plate) with
    the markers (:func:`detect_events_from_markers`, for the events off the plates; a
    marker event within ``merge_tolerance_s`` of a plate event is the same event). The
    plate's strike frame follows ``plate_strike``; the marker strikes are shifted by
    the trial's own plate-to-marker offset of that foot under ``marker_strikes``
    (docs/gait_events.md). The foot off of a cycle is the first one strictly between
    its two strikes.

    Parameters
    ----------
    trial
        The trial.
    side
        ``"right"`` or ``"left"``.
    foot_marker_labels
        Foot markers per side (heel first).
    pelvis_marker_labels
        Pelvis markers.
    events
        ``"auto"``, ``"file"`` or ``"detect"``.
    strike_tolerance_s
        Largest difference between a foot strike and the plate's loading for the
        stance to count as on that plate, s (see :func:`stance_plate`).
    merge_tolerance_s
        Plate and marker events closer than this are one event, s.
    plate_strike
        ``"last_unloaded"`` (default) or ``"first_loaded"``: :data:`PlateStrike`.
    marker_strikes
        ``"plate_offset"`` (default) or ``"as_detected"``: :data:`MarkerStrikes`.

    Returns
    -------
    list of Cycle
        In time order; at least one.

    Raises
    ------
    NoContactError
        When the trial has no full cycle of that side (fewer than two foot strikes).
    """
    side = _check_side(side)
    if events not in ("auto", "file", "detect"):
        raise SignalError(f"events must be 'auto', 'file' or 'detect', got {events!r}")
    _check_plate_strike(plate_strike)
    _check_marker_strikes(marker_strikes)
    rate = trial.point_rate_hz
    file_strikes = _event_frames(trial, side, "foot_strike")
    use_file = events == "file" or (events == "auto" and file_strikes.size > 0)
    contacts = plate_contacts(trial, foot_marker_labels=foot_marker_labels) if trial.plates else []

    def detect() -> tuple[np.ndarray, np.ndarray]:
        tolerance = max(1, int(round(merge_tolerance_s * rate)))
        strikes_on_plates = (plate_strike_frame(c, plate_strike) for c in contacts if c.side == side and not c.mixed)
        plate_fs = np.array(sorted(f for f in strikes_on_plates if f is not None), dtype=int)
        plate_fo = np.array(
            sorted(
                c.foot_off_frame for c in contacts if c.side == side and not c.mixed and c.foot_off_frame is not None
            ),
            dtype=int,
        )
        try:
            marker = detect_events_from_markers(
                trial,
                side,
                foot_marker_labels=foot_marker_labels,
                pelvis_marker_labels=pelvis_marker_labels,
            )
            marker_fs, marker_fo = marker.foot_strike_frames, marker.foot_off_frames
        except (MissingMarkerError, SignalError):
            # The markers give no events (a treadmill: the pelvis does not travel; no
            # foot markers): the plates' alone, when they give the strikes.
            if plate_fs.size < 2:
                raise
            marker_fs = marker_fo = np.zeros(0, dtype=int)
        if marker_strikes == "plate_offset":
            offset = plate_offset_frames(plate_fs, marker_fs, tolerance)
            if offset:
                marker_fs = marker_fs + offset
                marker_fs = marker_fs[(marker_fs >= 0) & (marker_fs < trial.n_frames)]
        plate_frames.update(int(f) for f in np.concatenate([plate_fs, plate_fo]))
        return (
            _merge(plate_fs, marker_fs, tolerance),
            _merge(plate_fo, marker_fo, tolerance),
        )

    plate_frames: set[int] = set()  # the detected events that come from a plate
    if use_file:
        strikes, origin = file_strikes, "file"
        offs = _event_frames(trial, side, "foot_off")
        offs_origin = "file"
        if offs.size == 0 and strikes.size >= 2:
            try:
                offs = detect()[1]
                offs_origin = "detected"
            except (MissingMarkerError, SignalError):
                pass  # the cycles keep foot_off_frame=None
    else:
        strikes, offs = detect()
        origin = offs_origin = "detected"

    def source(frame: int | None, from_: str) -> EventSource | None:
        if frame is None:
            return None
        if from_ == "file":
            return "file"
        return "plate" if frame in plate_frames else "markers"

    if strikes.size < 2:
        found = ", ".join(f"{f / rate:.2f}" for f in strikes) or "none"
        raise NoContactError(
            f"{trial.source}: no full {side} gait cycle: it needs two {side} foot strikes, "
            f"found {strikes.size} ({'from the file events' if origin == 'file' else 'detected'}"
            f"; t = {found} s)"
        )
    tolerance = max(1, int(math.ceil(strike_tolerance_s * rate)))
    cycles: list[Cycle] = []
    for start, end in zip(strikes[:-1], strikes[1:], strict=True):
        between = offs[(offs > start) & (offs < end)]
        foot_off = int(between[0]) if between.size else None
        stance_end = foot_off if foot_off is not None else int(end)
        cycles.append(
            Cycle(
                side=side,
                start_frame=int(start),
                end_frame=int(end),
                foot_off_frame=foot_off,
                plate_index=_stance_plate_index(contacts, side, int(start), stance_end, tolerance),
                events_from=origin,  # type: ignore[arg-type]
                event_sources=(
                    source(int(start), origin),
                    source(foot_off, offs_origin),  # type: ignore[arg-type]
                    source(int(end), origin),
                ),
            )
        )
    return cycles


def require_plate_cycles(trial: Trial, side: Side, cycles: Sequence[Cycle]) -> list[Cycle]:
    """The cycles whose stance is on a single force plate, or a clear error.

    Parameters
    ----------
    trial
        The trial the cycles come from (for the message).
    side
        ``"right"`` or ``"left"``.
    cycles
        Cycles from :func:`gait_cycles`.

    Returns
    -------
    list of Cycle
        Those with a ``plate_index`` (at least one).

    Raises
    ------
    NoContactError
        "foot never lands on a force plate" when no cycle has its stance on a plate.
    """
    side = _check_side(side)
    kept = [c for c in cycles if c.side == side and c.plate_index is not None]
    if kept:
        return kept
    rate = trial.point_rate_hz
    spans = ", ".join(f"{c.start_frame / rate:.2f}–{c.end_frame / rate:.2f} s" for c in cycles)
    plates = (
        "the trial has no force plates"
        if not trial.plates
        else (
            f"cycles at t = {spans or 'none'}; a stance counts when one foot alone is wholly on "
            "one plate from its strike"
        )
    )
    raise NoContactError(f"{trial.source}: the {side} foot never lands on a force plate during a full cycle ({plates})")


def cycles_from_events(trial: Trial, side: Side) -> list[Cycle]:
    """Gait cycles of one side from the trial's own events only (no markers needed).

    For trials without labelled foot markers, such as the authors' toolbox format,
    whose reader derives the events of its single cycle from the plate. The stance is
    on plate 0 when the trial has a plate.

    Raises
    ------
    NoContactError
        Fewer than two foot strikes of that side.
    """
    side = _check_side(side)
    strikes = np.round(trial.events_of(side, "foot_strike") * trial.point_rate_hz).astype(int)
    offs = np.round(trial.events_of(side, "foot_off") * trial.point_rate_hz).astype(int)
    if strikes.size < 2:
        raise NoContactError(
            f"{_where(str(trial.source))}fewer than two {side} foot strikes in the file's events: no full cycle"
        )
    cycles = []
    for start, end in zip(strikes[:-1], strikes[1:], strict=True):
        inside = offs[(offs > start) & (offs < end)]
        cycles.append(
            Cycle(
                side,
                int(start),
                int(end),
                int(inside[0]) if inside.size else None,
                0 if trial.plates else None,
                "file",
                ("file", "file" if inside.size else None, "file"),
            )
        )
    return cycles


def time_normalise(
    x: ArrayLike,
    start_frame: int,
    end_frame: int,
    *,
    n_points: int = CYCLE_POINTS,
    axis: int = 0,
    kind: Literal["linear", "cubic"] = "linear",
) -> np.ndarray:
    """Resample the frames ``start_frame … end_frame`` (both included) to 0–100 %.

    Point ``i`` of the result is at frame ``start + i·(end − start)/(n_points − 1)``;
    the first and last points are exactly ``x[start_frame]`` and ``x[end_frame]``.
    Linear interpolation (default) is exact on linear signals, never overshoots and
    keeps a NaN local (it spoils only the points next to it); its error, at most
    h²/8·max|x''| for a frame spacing h, is negligible for 100 Hz gait data. ``"cubic"``
    uses a not-a-knot :class:`~scipy.interpolate.CubicSpline` through the interval's
    frames (needs at least 4 frames and no NaN in them).

    Parameters
    ----------
    x
        Signal, any shape, time along ``axis``. Not modified.
    start_frame, end_frame
        First and last frame of the interval (e.g. two successive foot strikes of the
        same side, :class:`Cycle`), ``0 <= start_frame < end_frame < n_frames``.
    n_points
        Number of points of the result (101 gives 0, 1, …, 100 %).
    axis
        Time axis of ``x``; the result has ``n_points`` along it, other dims preserved.
    kind
        ``"linear"`` or ``"cubic"``.

    Returns
    -------
    numpy.ndarray
        Shape of ``x`` with ``n_points`` along ``axis``.

    Raises
    ------
    SignalError
        On an invalid interval, ``n_points < 2`` or an unknown ``kind``.

    Examples
    --------
    >>> time_normalise(np.arange(11.0), 0, 10, n_points=3)
    array([ 0.,  5., 10.])
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        raise SignalError("time_normalise needs an array, got a scalar")
    n = a.shape[axis]
    start, end = int(start_frame), int(end_frame)
    if not (0 <= start < end < n):
        raise SignalError(
            f"cannot time-normalise frames {start_frame}–{end_frame}: need "
            f"0 <= start < end < {n} (the signal has {n} frames along axis {axis})"
        )
    if int(n_points) != n_points or n_points < 2:
        raise SignalError(f"n_points must be an integer >= 2, got {n_points}")
    moved = np.moveaxis(a, axis, 0)
    positions = np.linspace(start, end, int(n_points))
    if kind == "linear":
        lower = np.minimum(np.floor(positions).astype(int), end - 1)
        weight = (positions - lower).reshape((-1,) + (1,) * (moved.ndim - 1))
        out = (1.0 - weight) * moved[lower] + weight * moved[lower + 1]
        exact = np.flatnonzero(positions == np.rint(positions))
        out[exact] = moved[np.rint(positions[exact]).astype(int)]
    elif kind == "cubic":
        frames = np.arange(start, end + 1)
        if frames.size < 4:
            raise SignalError(f"cubic time normalisation needs at least 4 frames, got {frames.size}")
        segment = moved[start : end + 1]
        if not np.isfinite(segment).all():
            raise SignalError(
                f"cubic time normalisation of frames {start}–{end}: the signal has "
                "missing samples; fill them first or use kind='linear'"
            )
        from scipy.interpolate import CubicSpline  # here: scipy.interpolate is slow to import

        out = CubicSpline(frames, segment, axis=0, bc_type="not-a-knot")(positions)
    else:
        raise SignalError(f"kind must be 'linear' or 'cubic', got {kind!r}")
    return np.moveaxis(out, 0, axis)
