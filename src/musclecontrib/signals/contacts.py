"""Force-plate contacts: loaded intervals of each plate and the foot that made them.

Part of :mod:`musclecontrib.signals` (see its docstring for the conventions).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from musclecontrib.signals.common import (
    _SIDES,
    DEFAULT_FOOT_MARKERS,
    SignalError,
    _foot_labels,
    _horizontal,
    _horizontal_basis,
    _inside_convex_polygon,
    _nanmedian,
    _true_runs,
    _unit_vertical,
)
from musclecontrib.trial import Side, Trial


def contact_intervals(loaded: ArrayLike, *, min_frames: int = 1) -> list[tuple[int, int]]:
    """Runs of loaded frames of one force plate.

    Parameters
    ----------
    loaded
        Boolean ``(n_frames,)``: the plate is loaded (e.g. :meth:`ForcePlate.loaded`).
    min_frames
        Shorter runs (spikes) are dropped.

    Returns
    -------
    list of (int, int)
        Half-open ``(start, end)``: ``loaded[start:end]`` is all True. ``start`` is the
        first loaded frame (the foot strike when ``start > 0``), ``end`` the first
        unloaded frame (the foot off when ``end < n_frames``).

    Examples
    --------
    >>> contact_intervals(np.array([0, 1, 1, 0, 0, 1], dtype=bool))
    [(1, 3), (5, 6)]
    """
    mask = np.asarray(loaded)
    if mask.ndim != 1:
        raise SignalError(f"loaded must be a 1-D boolean array, got shape {mask.shape}")
    if mask.dtype != bool:
        raise SignalError(f"loaded must be boolean, got dtype {mask.dtype}")
    return [(a, b) for a, b in _true_runs(mask) if b - a >= min_frames]


@dataclass(frozen=True)
class PlateContact:
    """One contact of a foot with one force plate.

    Attributes
    ----------
    plate_index
        Index of the plate in :attr:`Trial.plates`.
    start_frame, end_frame
        Half-open run of loaded frames (see :func:`contact_intervals`).
    side
        Foot that made the contact: the plate's :attr:`ForcePlate.foot` when the file
        states it (then ``mixed`` is False and ``foot_on_plate`` True), otherwise the
        side whose foot markers are closest, in the horizontal plane, to the CoP over
        the contact (median over frames of the
        distance from the CoP to the nearest marker of that foot); None when no foot
        marker is visible during the contact.
    right_distance_m, left_distance_m
        Those median distances for each foot, m (inf when not visible).
    mixed
        The nearest foot changes in more than 10 % of the contact's frames: both feet
        on the plate (or an ambiguous contact). Its events are not used.
    foot_on_plate
        All markers of the foot lie inside the plate's outline (horizontal plane,
        median positions over the middle third of the contact). A necessary condition
        for the foot to be wholly on the plate.
    foot_strike_frame
        ``start_frame``, or None when the plate is loaded from the first frame (the
        strike was not recorded).
    foot_off_frame
        ``end_frame``, or None when the plate is loaded up to the last frame.
    """

    plate_index: int
    start_frame: int
    end_frame: int
    side: Side | None
    right_distance_m: float
    left_distance_m: float
    mixed: bool
    foot_on_plate: bool
    foot_strike_frame: int | None
    foot_off_frame: int | None

    @property
    def clean(self) -> bool:
        """One foot, wholly on the plate (as far as the markers tell)."""
        return self.side is not None and not self.mixed and self.foot_on_plate


def plate_contacts(
    trial: Trial,
    *,
    foot_marker_labels: Mapping[str, Sequence[str]] = DEFAULT_FOOT_MARKERS,
    min_contact_s: float = 0.1,
) -> list[PlateContact]:
    """Every contact on every force plate, with the foot that made it.

    Parameters
    ----------
    trial
        The trial (plates at the marker rate, markers in m, lab frame).
    foot_marker_labels
        Foot markers per side, ``{"right": (...), "left": (...)}``.
    min_contact_s
        Loaded runs shorter than this are ignored (spikes), s.

    Returns
    -------
    list of PlateContact
        By plate, then time.

    Raises
    ------
    MissingMarkerError
        When a foot marker is absent from the trial.
    """
    vertical = _unit_vertical(trial)
    basis = _horizontal_basis(vertical)
    feet = {s: _foot_labels(foot_marker_labels, s, trial.source) for s in _SIDES}
    markers = {s: np.stack([trial.marker(m) for m in feet[s]], axis=1) for s in _SIDES}
    n_frames = trial.n_frames
    min_frames = max(1, int(round(min_contact_s * trial.point_rate_hz)))
    contacts: list[PlateContact] = []
    for index, plate in enumerate(trial.plates):
        for start, end in contact_intervals(plate.loaded(vertical), min_frames=min_frames):
            cop = plate.cop_m[start:end]  # (m, 3)
            nearest = {}
            for s in _SIDES:
                offset = _horizontal(markers[s][start:end] - cop[:, None, :], vertical)
                distance = np.linalg.norm(offset, axis=2)  # (m, k)
                distance = np.where(np.isfinite(distance), distance, np.inf)
                nearest[s] = distance.min(axis=1)  # (m,)
            usable = np.isfinite(cop).all(axis=1) & (np.isfinite(nearest["right"]) | np.isfinite(nearest["left"]))
            median = {s: float(np.median(nearest[s][usable])) if usable.any() else math.inf for s in _SIDES}
            side: Side | None
            if plate.foot is not None:
                # the file says whose load this is (OpenSim ExternalLoads): all of it
                side, mixed, on_plate = plate.foot, False, True
            elif not np.isfinite(min(median.values())):
                side, mixed, on_plate = None, False, False
            else:
                side = "right" if median["right"] <= median["left"] else "left"
                other: Side = "left" if side == "right" else "right"
                switched = nearest[other][usable] < nearest[side][usable]
                mixed = bool(switched.mean() > 0.1)
                third = max(1, (end - start) // 3)
                middle = markers[side][start + third : end - third]
                if middle.shape[0] == 0:
                    middle = markers[side][start:end]
                position = _nanmedian(middle, axis=0)  # (k, 3)
                on_plate = bool(_inside_convex_polygon(position @ basis.T, plate.corners_m @ basis.T).all())
            contacts.append(
                PlateContact(
                    plate_index=index,
                    start_frame=start,
                    end_frame=end,
                    side=side,
                    right_distance_m=median["right"],
                    left_distance_m=median["left"],
                    mixed=mixed,
                    foot_on_plate=on_plate,
                    foot_strike_frame=start if start > 0 else None,
                    foot_off_frame=end if end < n_frames else None,
                )
            )
    return contacts
