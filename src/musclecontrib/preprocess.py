"""Preparing a trial for the model: side selection (mirroring), gap filling, filtering.

The model is written for a right limb (METHOD.md §1). A left limb is analysed by
mirroring the whole trial through a vertical plane of the lab and swapping the ``L_``
and ``R_`` labels, so that the left limb *is* a right limb in the mirrored lab.
Forces mirror as vectors, moments as pseudo-vectors.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from musclecontrib.signals.emg import swap_emg_channel_side
from musclecontrib.trial import ForcePlate, Side, Trial

#: Side prefixes of the marker labels (right, left) of the default protocol.
DEFAULT_SIDE_PREFIXES: tuple[str, str] = ("R_", "L_")


def mediolateral_axis(trial: Trial, asis_labels: tuple[str, str] = ("R_IAS", "L_IAS")) -> np.ndarray:
    """The horizontal lab axis (a unit basis vector) closest to the pelvis's left-right line.

    Uses the anterior iliac spines ``asis_labels`` (right, left) when present, else the
    lab axis that is neither vertical nor the main direction of travel of the markers.
    """
    vertical = np.asarray(trial.vertical, dtype=float)
    candidates = [np.eye(3)[i] for i in range(3) if abs(vertical[i]) < 0.5]
    right, left = asis_labels
    if (
        trial.has_marker(right)
        and trial.has_marker(left)
        and np.isfinite(trial.marker(right) - trial.marker(left)).any()
    ):
        across = np.nanmean(trial.marker(right) - trial.marker(left), axis=0)
    else:
        travel = np.nanmean(np.diff(np.nanmean(trial.markers_m, axis=1), axis=0), axis=0)
        across = np.cross(vertical, travel)
    scores = [abs(float(axis @ across)) for axis in candidates]
    return np.asarray(candidates[int(np.argmax(scores))])


def swap_side_label(label: str, prefixes: tuple[str, str] = DEFAULT_SIDE_PREFIXES) -> str:
    """The label of the other side's marker: ``prefixes`` = (right, left), e.g. ``R_FLE`` ↔ ``L_FLE``."""
    right, left = prefixes
    if label.startswith(right):
        return left + label[len(right) :]
    if label.startswith(left):
        return right + label[len(left) :]
    return label


def mirror_trial(
    trial: Trial,
    side_prefixes: tuple[str, str] = DEFAULT_SIDE_PREFIXES,
    asis_labels: tuple[str, str] = ("R_IAS", "L_IAS"),
) -> Trial:
    """Mirror a trial through the lab's sagittal plane and swap left/right labels.

        Positions and forces are reflected (``S·x``), moments as pseudo-vectors
        (``−S·M``), with ``S`` the reflection of the mediolateral lab axis
        (:func:`mediolateral_axis`). Events and EMG labels swap sides (every way a label
    names its leg: :func:`musclecontrib.signals.emg.swap_emg_channel_side`). Body-fixed data of
        the toolbox format (``segment_q``) are not mirrored: that format is right-limb only.
        ``side_prefixes`` are the protocol's label prefixes (``("R", "L")`` for
        Plug-in-Gait: ``RKNE`` ↔ ``LKNE``); ``asis_labels`` its anterior iliac spines.
    """
    axis = mediolateral_axis(trial, asis_labels)
    reflection = np.eye(3) - 2.0 * np.outer(axis, axis)
    plates = tuple(
        ForcePlate(
            name=plate.name,
            force_n=plate.force_n @ reflection.T,
            cop_m=plate.cop_m @ reflection.T,
            free_moment_nm=-(plate.free_moment_nm @ reflection.T),
            corners_m=plate.corners_m @ reflection.T,
            threshold_n=plate.threshold_n,
            plate_type=plate.plate_type,
            foot=None if plate.foot is None else ("left" if plate.foot == "right" else "right"),
        )
        for plate in trial.plates
    )
    events = tuple(replace(event, side="left" if event.side == "right" else "right") for event in trial.events)

    def swapped(per_side: dict[str, float]) -> dict[str, float]:
        return {("left" if k == "right" else "right"): v for k, v in per_side.items()}

    subject = replace(
        trial.subject,
        leg_length_m=swapped(trial.subject.leg_length_m),
        knee_width_m=swapped(trial.subject.knee_width_m),
        ankle_width_m=swapped(trial.subject.ankle_width_m),
    )
    return replace(
        trial,
        marker_labels=tuple(swap_side_label(label, side_prefixes) for label in trial.marker_labels),
        markers_m=trial.markers_m @ reflection.T,
        plates=plates,
        events=events,
        emg_labels=tuple(swap_emg_channel_side(label) for label in trial.emg_labels),
        subject=subject,
    )


def as_right_limb(
    trial: Trial,
    side: Side,
    side_prefixes: tuple[str, str] = DEFAULT_SIDE_PREFIXES,
    asis_labels: tuple[str, str] = ("R_IAS", "L_IAS"),
) -> Trial:
    """The trial seen so that the requested limb is a right limb (mirrored for ``"left"``;
    arguments of :func:`mirror_trial`)."""
    return trial if side == "right" else mirror_trial(trial, side_prefixes, asis_labels)
