"""Gait events: foot strikes from the plates, and foot strikes and foot offs from
the markers (Zeni et al. 2008, refined by the foot's speed).

Part of :mod:`musclecontrib.signals` (see its docstring for the conventions).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike

from musclecontrib.signals.common import (
    DEFAULT_FOOT_MARKERS,
    DEFAULT_PELVIS_MARKERS,
    SignalError,
    _check_side,
    _foot_labels,
    _horizontal,
    _nanmean_markers,
    _true_runs,
    _unit_vertical,
)
from musclecontrib.signals.contacts import PlateContact, plate_contacts
from musclecontrib.trial import Side, Trial

#: Which frame of a plate's loading is the foot strike (docs/gait_events.md):
#:
#: - ``"last_unloaded"`` (default): the last frame at or below the threshold before the
#:   contact, the frame of the loading instant or the one just before it. The
#:   convention of BTK's ``VerticalGroundReactionForceGaitEventDetector`` (Barre &
#:   Armand 2014, Comput Methods Programs Biomed 114:80-87; the last sample "lower than
#:   the threshold" left of the force's maximum), and the one the Vicon Nexus events of
#:   the reference data follow: over the 4 plate strikes of the two C3D trials with
#:   events it lies 0-1 frame from the file's (mean 0.75).
#: - ``"first_loaded"``: the first frame above the threshold (this package before
#:   issue 20.4): 1-2 frames after the file's (mean 1.75) on the same strikes.
#:
#: The foot off is the first frame at or below the threshold after the contact in both
#: (BTK's convention too).
PlateStrike = Literal["last_unloaded", "first_loaded"]

PLATE_STRIKES: tuple[str, ...] = get_args(PlateStrike)


def _check_plate_strike(rule: str) -> None:
    if rule not in PLATE_STRIKES:
        raise SignalError(f"plate_strike must be one of {', '.join(PLATE_STRIKES)}, got {rule!r}")


def plate_strike_frame(contact: PlateContact, rule: PlateStrike = "last_unloaded") -> int | None:
    """The foot-strike frame of a plate contact under ``rule`` (:data:`PlateStrike`);
    None when the plate is loaded from the first frame (no strike recorded)."""
    _check_plate_strike(rule)
    if contact.foot_strike_frame is None:
        return None
    return contact.foot_strike_frame - 1 if rule == "last_unloaded" else contact.foot_strike_frame


@dataclass(frozen=True)
class PlateEvents:
    """Gait events of one side found from the force plates.

    Attributes
    ----------
    side
        ``"right"`` or ``"left"``.
    foot_strike_frames
        Sorted frames of the foot strikes of that side that land on a plate, ``(k,)``.
    foot_off_frames
        Sorted frames of the foot offs from a plate, ``(j,)``.
    contacts
        The (unmixed) plate contacts of that side.
    """

    side: Side
    foot_strike_frames: np.ndarray
    foot_off_frames: np.ndarray
    contacts: tuple[PlateContact, ...]


def detect_foot_strikes_from_plates(
    trial: Trial,
    side: Side,
    *,
    foot_marker_labels: Mapping[str, Sequence[str]] = DEFAULT_FOOT_MARKERS,
    min_contact_s: float = 0.1,
    strike: PlateStrike = "last_unloaded",
) -> PlateEvents:
    """Foot strikes and foot offs of one side on the force plates.

    Each plate contact (:func:`plate_contacts`) is given to the foot whose markers are
    closest to the CoP in the horizontal plane (defined by :attr:`Trial.vertical`).
    The foot strike is the last unloaded frame before the contact (``strike``, see
    :data:`PlateStrike`), the foot off the contact's first
    unloaded frame; a contact loaded from the first frame has no recorded strike, one
    loaded to the last frame no recorded foot off. Contacts of both feet on one plate
    (``mixed``) give no event. The load threshold is the plate's
    :attr:`ForcePlate.threshold_n`.

    Parameters
    ----------
    trial
        The trial.
    side
        ``"right"`` or ``"left"``.
    foot_marker_labels
        Foot markers per side.
    min_contact_s
        Shorter loaded runs are ignored, s.
    strike
        ``"last_unloaded"`` or ``"first_loaded"`` (:data:`PlateStrike`).

    Returns
    -------
    PlateEvents
        Strike and foot-off frames of that side (possibly empty).
    """
    side = _check_side(side)
    _check_plate_strike(strike)
    contacts = tuple(
        c
        for c in plate_contacts(trial, foot_marker_labels=foot_marker_labels, min_contact_s=min_contact_s)
        if c.side == side and not c.mixed
    )
    frames = (plate_strike_frame(c, strike) for c in contacts)
    strikes = sorted(f for f in frames if f is not None)
    offs = sorted(c.foot_off_frame for c in contacts if c.foot_off_frame is not None)
    return PlateEvents(
        side=side,
        foot_strike_frames=np.array(strikes, dtype=int),
        foot_off_frames=np.array(offs, dtype=int),
        contacts=contacts,
    )


@dataclass(frozen=True)
class MarkerEvents:
    """Gait events of one side found from the markers.

    Attributes
    ----------
    side
        ``"right"`` or ``"left"``.
    foot_strike_frames, foot_off_frames
        Sorted event frames, ``(k,)``.
    walking_direction
        Horizontal unit vector of progression used, ``(3,)``.
    walking_speed_m_s
        Mean walking speed used for the speed thresholds, m/s.
    """

    side: Side
    foot_strike_frames: np.ndarray
    foot_off_frames: np.ndarray
    walking_direction: np.ndarray
    walking_speed_m_s: float


def _extrema(signal: np.ndarray, distance_frames: int) -> np.ndarray:
    """Local maxima in the upper half of the signal's range, at least ``distance`` apart.

    Searched in each run of finite samples (at least 3 long).
    """
    from scipy.signal import find_peaks  # here: scipy.signal costs ~0.3 s to import (it loads scipy.stats)

    finite = np.isfinite(signal)
    if finite.sum() < 3:
        return np.zeros(0, dtype=int)
    level = 0.5 * (np.min(signal[finite]) + np.max(signal[finite]))
    found: list[np.ndarray] = []
    for start, stop in _true_runs(finite):
        if stop - start < 3:
            continue
        peaks, _ = find_peaks(signal[start:stop], height=level, distance=distance_frames)
        found.append(peaks + start)
    return np.sort(np.concatenate(found)) if found else np.zeros(0, dtype=int)


def _speed(position: np.ndarray, rate_hz: float) -> np.ndarray:
    """Norm of the central-difference velocity of ``(n, 3)`` positions, m/s."""
    if position.shape[0] < 2:
        return np.full(position.shape[0], np.nan)
    return np.asarray(np.linalg.norm(np.gradient(position, 1.0 / rate_hz, axis=0), axis=1))


def detect_events_from_markers(
    trial: Trial,
    side: Side,
    *,
    foot_marker_labels: Mapping[str, Sequence[str]] = DEFAULT_FOOT_MARKERS,
    pelvis_marker_labels: Sequence[str] = DEFAULT_PELVIS_MARKERS,
    min_stride_s: float = 0.5,
    heel_speed_fraction: float = 0.5,
    forefoot_speed_fraction: float = 0.8,
    walking_direction: ArrayLike | None = None,
    walking_speed_m_s: float | None = None,
) -> MarkerEvents:
    """Foot strikes and foot offs of one side from the foot and pelvis markers.

    Two steps, for overground walking:

    1. **Zeni et al. (2008)** coordinate method finds one candidate per stride: along
       the horizontal walking direction, a foot strike is a maximum of the heel's
       position relative to the pelvis centre (mean of the pelvis markers), a foot off
       a minimum of the forefoot's (mean of the foot markers after the heel).
    2. **Refinement by foot speed**, as proposed by Bonci et al. (2022) with
       thresholds scaled to the walking speed v: the foot strike is the first frame
       after the candidate (and before the next foot-off candidate) at which the heel's
       3-D speed falls below ``heel_speed_fraction``·v; the foot off is the frame after
       the last one, between the previous strike candidate and the candidate, at which
       the forefoot's 3-D speed is still below ``forefoot_speed_fraction``·v.
       Candidates with no such crossing in the recording (typically a strike in the
       last frames) are dropped.

    Zeni et al. used a sacrum marker; the mean of the pelvis markers used here differs
    from it by an offset fixed in the pelvis, which moves the extrema negligibly.
    Strikes whose Zeni maximum falls before the first frame (a strike in the first
    few frames) are not found.

    Zeni's maxima alone come early at slow walking speeds (8–10 frames at 0.4 m/s on the
    Schreiber trial, against the force plates); the refinement brings the strikes
    within 1–4 frames of the file's events on that trial, and the foot offs within 2
    frames of the plates' unloading. Only heel strikers are handled (the strike is
    found from the heel).

    The walking direction is the horizontal displacement of the pelvis centre from its
    first to its last valid frame, the walking speed that displacement over the
    elapsed time (treadmill trials need both given explicitly).

    Parameters
    ----------
    trial
        The trial; markers in m, gaps filled (NaN frames give no events).
    side
        ``"right"`` or ``"left"``.
    foot_marker_labels
        Foot markers per side; the **first is the heel** marker, the others forefoot
        markers.
    pelvis_marker_labels
        Pelvis markers; their mean is the pelvis centre.
    min_stride_s
        Smallest time between two strikes (or two foot offs) of the same side, s.
    heel_speed_fraction, forefoot_speed_fraction
        Speed thresholds as fractions of the walking speed (0.5 and 0.8 in Bonci et al.).
    walking_direction
        Horizontal direction of progression ``(3,)`` (default from the pelvis).
    walking_speed_m_s
        Walking speed, m/s (default from the pelvis).

    Returns
    -------
    MarkerEvents
        Strike and foot-off frames of that side.

    Raises
    ------
    MissingMarkerError
        When a foot or pelvis marker is absent.
    SignalError
        When the walking direction cannot be found (the pelvis travels less than
        0.3 m) or the foot has no forefoot marker.
    """
    side = _check_side(side)
    source = trial.source
    rate = trial.point_rate_hz
    vertical = _unit_vertical(trial)
    labels = _foot_labels(foot_marker_labels, side, source)
    if len(labels) < 2:
        raise SignalError(
            f"{source}: the {side} foot needs a heel marker and at least one forefoot "
            f"marker for event detection, got {labels}"
        )
    pelvis = _nanmean_markers(trial, pelvis_marker_labels)
    heel = trial.marker(labels[0])
    forefoot = _nanmean_markers(trial, labels[1:])
    valid = np.flatnonzero(np.isfinite(pelvis).all(axis=1))
    if walking_direction is None or walking_speed_m_s is None:
        if valid.size < 2:
            raise SignalError(f"{source}: the pelvis markers are never visible")
        displacement = _horizontal(pelvis[valid[-1]] - pelvis[valid[0]], vertical)
        travelled = float(np.linalg.norm(displacement))
        if travelled < 0.3:
            raise SignalError(
                f"{source}: the pelvis travels only {travelled:.3f} m, too little to find "
                "the walking direction and speed (give them explicitly for treadmill trials)"
            )
    if walking_direction is None:
        direction = displacement / travelled
    else:
        direction = _horizontal(np.asarray(walking_direction, dtype=float), vertical)
        length = float(np.linalg.norm(direction))
        if not np.isfinite(length) or length < 1e-9:
            raise SignalError(f"{source}: walking_direction {walking_direction} has no horizontal component")
        direction = direction / length
    if walking_speed_m_s is None:
        speed = travelled / ((valid[-1] - valid[0]) / rate)
    else:
        speed = float(walking_speed_m_s)
    distance = max(1, int(round(min_stride_s * rate)))
    strike_candidates = _extrema((heel - pelvis) @ direction, distance)
    off_candidates = _extrema(-((forefoot - pelvis) @ direction), distance)
    heel_slow = _speed(heel, rate) < heel_speed_fraction * speed
    forefoot_slow = _speed(forefoot, rate) < forefoot_speed_fraction * speed
    n = heel.shape[0]

    strikes: list[int] = []
    for k in strike_candidates:
        later_offs = off_candidates[off_candidates > k]
        stop = int(later_offs[0]) if later_offs.size else n
        hits = np.flatnonzero(heel_slow[k:stop])
        if hits.size:
            strikes.append(int(k + hits[0]))
    offs: list[int] = []
    for k in off_candidates:
        earlier = strike_candidates[strike_candidates < k]
        begin = int(earlier[-1]) if earlier.size else 0
        hits = np.flatnonzero(forefoot_slow[begin : k + 1])
        if hits.size and begin + hits[-1] + 1 <= k:
            offs.append(int(begin + hits[-1] + 1))
    return MarkerEvents(
        side=side,
        foot_strike_frames=np.array(sorted(set(strikes)), dtype=int),
        foot_off_frames=np.array(sorted(set(offs)), dtype=int),
        walking_direction=direction,
        walking_speed_m_s=float(speed),
    )
