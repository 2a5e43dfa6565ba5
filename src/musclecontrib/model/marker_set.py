"""From a protocol's markers to the model's landmarks, joint centres and natural
coordinates (METHOD.md §2), for every kind of protocol.

- :func:`complete_trial`: the walking trial's missing landmarks reconstructed from the
  static trial (:mod:`musclecontrib.reconstruction`), optional landmarks that are
  absent noted with their substitute, alternative markers noted;
- :func:`segment_landmarks`: per frame, the iliac spines, both hip centres, the
  epicondyles, the malleoli, the heel and the forefoot of a right (or mirrored) limb:
  markers for an anatomical-landmark protocol (IOR: Harrington hip centre), joint
  centres and virtual landmarks by the Conventional Gait Model rules for Plug-in-Gait
  (:mod:`musclecontrib.model.plug_in_gait`);
- :func:`built_q`: the natural coordinates of foot, shank, thigh and pelvis from them.

Lab frame, metres; vectorised over frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import MissingMarkerError, MissingSubjectDataError, ModelError
from musclecontrib.model import landmarks as lm
from musclecontrib.model.plug_in_gait import (
    davis_hip_centres,
    foot_lateral_direction,
    pig_landmarks,
)
from musclecontrib.protocol import MARKER_SEGMENTS, Protocol, SubjectMeasurements
from musclecontrib.reconstruction import (
    LandmarkReport,
    MarkerAssignment,
    SegmentReconstruction,
    assign_markers,
    present_in,
    reconstruct_segment,
    with_markers_added,
)
from musclecontrib.trial import Side, Trial

Array = NDArray[np.float64]

#: Role given to an alternative marker in the model (SACR standing for both PSIS).
ALTERNATIVE_ROLES: dict[str, str] = {"SACR": "sacrum", "V.Sacral": "sacrum"}


def _pelvis_labels(trial: Trial, protocol: Protocol) -> dict[str, str]:
    """``{role: label}`` of the four spines, an alternative marker where a spine is absent."""
    out = {}
    for role, label in protocol.segment_labels("pelvis", "right").items():
        alternative = protocol.alternative_label("pelvis", role, "right")
        if not present_in(trial, label) and alternative is not None and present_in(trial, alternative):
            label = alternative
        out[role] = label
    return out


def pelvis_spines(trial: Trial, protocol: Protocol) -> tuple[Array, Array, Array, Array]:
    """ASIS right, ASIS left, PSIS right, PSIS left of the trial (lab sides), ``(n, 3)``."""
    labels = _pelvis_labels(trial, protocol)
    asis_right, asis_left, psis_right, psis_left = (
        trial.marker(labels[r]) for r in ("asis_right", "asis_left", "psis_right", "psis_left")
    )
    return asis_right, asis_left, psis_right, psis_left


def inter_asis_m(reference: Trial, protocol: Protocol, measurements: SubjectMeasurements | None) -> float:
    """ASIS distance for the Davis hip rule: measured, else the reference trial's mean, m."""
    if measurements is not None and measurements.inter_asis_m is not None:
        return measurements.inter_asis_m
    ar, al, _, _ = pelvis_spines(reference, protocol)
    distance = np.linalg.norm(ar - al, axis=1)
    if not np.isfinite(distance).any():
        raise ModelError(f"{reference.source}: no frame with both ASIS markers for the ASIS distance")
    return float(np.nanmean(distance))


#: Hip-centre rules: ``"protocol"`` (the protocol's own: Harrington et al. 2007 for an
#: anatomical-landmark protocol, Davis et al. 1991 for Plug-in-Gait) or ``"harrington"``
#: (Harrington for every protocol: of the predictive methods the most accurate against
#: imaging, Sangeux et al. 2014, Gait Posture 40:20–25, where Davis's was less so).
HipCentreRule = Literal["protocol", "harrington"]


def hip_centres(
    trial: Trial,
    protocol: Protocol,
    measurements: SubjectMeasurements | None,
    asis_distance_m: float | None,
    rule: HipCentreRule = "protocol",
) -> tuple[Array, Array]:
    """Right and left hip centres of the trial in the lab (sides as in the trial), m.

    Harrington et al. (2007) for an anatomical-landmark protocol or ``rule =
    "harrington"`` (:func:`musclecontrib.model.landmarks.hip_joint_centre_harrington`,
    pelvic width and depth per frame); Davis et al. (1991) for Plug-in-Gait.
    """
    if rule not in ("protocol", "harrington"):
        raise ModelError(f"unknown hip-centre rule {rule!r}; expected 'protocol' or 'harrington'")
    spines = pelvis_spines(trial, protocol)
    if protocol.kind == "plug-in-gait" and rule == "protocol":
        if measurements is None or asis_distance_m is None:
            raise MissingSubjectDataError(f"{trial.source}: the Plug-in-Gait hip centre needs the subject measurements")
        return davis_hip_centres(*spines, measurements, asis_distance_m)
    try:
        right = lm.hip_joint_centre_harrington(*spines, side="right")
    except ModelError as error:
        labels = ", ".join(_pelvis_labels(trial, protocol).values())
        raise ModelError(f"{trial.source}: {error} (markers {labels})") from None
    return right, lm.hip_joint_centre_harrington(*spines, side="left")


def cluster_candidates(walk: Trial, static: Trial, protocol: Protocol, max_gap_frames: int) -> list[str]:
    """Markers of the walking trial that the protocol does not name, present in the
    static trial, whose gaps in the walking trial can be filled (none longer than
    ``max_gap_frames`` inside the recording): those that may track a segment."""
    known = set(protocol.all_markers())
    out = []
    for label in walk.marker_labels:
        if label in known or not present_in(walk, label) or not present_in(static, label):
            continue
        missing = ~np.all(np.isfinite(walk.marker(label)), axis=1)
        valid = np.flatnonzero(~missing)
        inner = missing[valid[0] : valid[-1] + 1]
        edges = np.diff(np.concatenate([[0], inner.astype(np.int8), [0]]))
        runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        if runs.size == 0 or runs.max() <= max_gap_frames:
            out.append(label)
    return out


def _assign_clusters(
    walk: Trial,
    static: Trial,
    protocol: Protocol,
    side: Side,
    measurements: SubjectMeasurements | None,
    hip_rule: HipCentreRule,
) -> tuple[MarkerAssignment, ...]:
    """The segment each marker the protocol does not name tracks (both trials have it)."""
    known_labels = set(protocol.all_markers())
    candidates = [
        label
        for label in walk.marker_labels
        if label not in known_labels and present_in(walk, label) and present_in(static, label)
    ]
    if not candidates:
        return ()
    other: Side = "left" if side == "right" else "right"
    try:
        asis = inter_asis_m(static, protocol, measurements) if protocol.kind == "plug-in-gait" else None
        hips = hip_centres(static, protocol, measurements, asis, hip_rule)
        hip = {"right": np.nanmean(hips[0], axis=0), "left": np.nanmean(hips[1], axis=0)}
    except (ModelError, MissingMarkerError, MissingSubjectDataError):
        hip = {}
    skeletons: dict[str, list[Array]] = {}
    known: dict[str, list[str]] = {}
    for limb, prefix in ((side, ""), (other, f"{other} ")):
        for segment in MARKER_SEGMENTS:
            if segment == "pelvis" and prefix:
                continue
            labels = protocol.segment_markers(segment, "right" if segment == "pelvis" else limb)
            present = [label for label in labels if present_in(static, label)]
            nodes = [np.nanmean(static.marker(label), axis=0) for label in present]
            if segment == "thigh" and limb in hip:
                nodes.append(hip[limb])
            skeletons[prefix + segment] = nodes
            if not prefix:
                known[segment] = [label for label in present if present_in(walk, label)]
    return assign_markers(walk, static, candidates, skeletons, known, used_segments=MARKER_SEGMENTS)


def complete_trial(
    walk: Trial,
    static: Trial | None,
    protocol: Protocol,
    side: Side,
    measurements: SubjectMeasurements | None = None,
    hip_rule: HipCentreRule = "protocol",
) -> tuple[Trial, LandmarkReport]:
    """The walking trial with its missing landmarks reconstructed from the static trial.

    A landmark of the protocol (pelvis and the analysed limb) that the walking trial
    lacks (absent, or NaN in every frame) but the static trial has is carried by the
    rigid motion of its segment's other points present in both trials: the segment's
    other protocol markers (and its tracking markers), and for the thigh the hip centre,
    computed from the (completed) pelvis, and the markers the protocol does not name
    that track the segment (:func:`musclecontrib.reconstruction.assign_markers`: near
    it in the static trial, rigid with it in the walking trial). Required landmarks
    that can be neither found nor reconstructed raise; absent optional ones are
    reported with their substitute.

    Parameters
    ----------
    walk, static
        The trials (original sides; markers prepared), static None when there is none.
    protocol
        The marker protocol.
    side
        The analysed limb.
    measurements
        Plug-in-Gait measurements (original sides), or None.
    hip_rule
        The hip-centre rule (:data:`HipCentreRule`).

    Returns
    -------
    Trial, LandmarkReport
    """
    reconstructed: list[SegmentReconstruction] = []
    substitutes: list[dict[str, str]] = []
    alternatives: list[dict[str, str]] = []
    asis_distance = None
    clusters = _assign_clusters(walk, static, protocol, side, measurements, hip_rule) if static is not None else ()
    tracked: dict[str | None, list[str]] = {c.segment: [] for c in clusters}
    for c in clusters:
        if c.segment is not None:
            tracked[c.segment].append(c.label)
    for segment in MARKER_SEGMENTS:
        labels_side: Side = "right" if segment == "pelvis" else side
        roles = protocol.segment_labels(segment, labels_side)
        missing = [label for label in roles.values() if not present_in(walk, label)]
        if static is not None:
            to_rebuild = [label for label in missing if present_in(static, label)]
        else:
            to_rebuild = []
        if to_rebuild and static is not None:  # (to_rebuild is empty without a static trial)
            walk_extra = static_extra = None
            if segment == "thigh" and static is not None:
                index = 0 if side == "right" else 1
                if protocol.kind == "plug-in-gait":
                    asis_distance = inter_asis_m(static, protocol, measurements)
                walk_hip = hip_centres(walk, protocol, measurements, asis_distance, hip_rule)[index]
                static_hip = hip_centres(static, protocol, measurements, asis_distance, hip_rule)[index]
                walk_extra = {"hip centre": walk_hip}
                static_extra = {"hip centre": np.nanmean(static_hip, axis=0)}
            positions, segment_report = reconstruct_segment(
                walk,
                static,
                segment,
                to_rebuild,
                list(protocol.segment_markers(segment, labels_side)) + tracked.get(segment, []),
                walk_extra=walk_extra,
                static_extra=static_extra,
            )
            walk = with_markers_added(walk, positions)
            reconstructed.append(segment_report)
        for role, label in roles.items():
            if present_in(walk, label):
                continue
            alternative = protocol.alternative_label(segment, role, labels_side)
            if alternative is not None and present_in(walk, alternative):
                alternatives.append({"label": label, "segment": segment, "role": role, "marker": alternative})
            elif protocol.is_optional(segment, role):
                substitutes.append(
                    {"label": label, "segment": segment, "role": role, "substitute": protocol.substitute(segment, role)}
                )
    missing = protocol.missing_required(walk, side)
    if missing and static is None:
        protocol.check(walk, side)  # names the static-only landmarks when those are all that lack
    if missing:
        because = "" if static is None else f" nor in the static trial {static.source} with enough other markers"
        raise MissingMarkerError(
            f"{walk.source}: the {protocol.name} protocol needs markers missing from the file{because}: "
            f"{', '.join(missing)} (rename labels with --marker-map FILE, or give a static trial that has them)"
        )
    report = LandmarkReport(
        reconstructed=tuple(reconstructed),
        substitutes=tuple(substitutes),
        alternatives=tuple(alternatives),
        measurements=None if measurements is None else measurements.to_dict(),
        clusters=clusters,
    )
    return walk, report


@dataclass(frozen=True, eq=False)
class SegmentLandmarks:
    """The landmarks that build the segments of a right (or mirrored) limb, lab frame,
    m, each ``(n_frames, 3)``.

    ``foot_lateral`` is None when the forefoot has two metatarsal heads (w from the
    first to the fifth); for a heel–toe foot (Plug-in-Gait) it is None too and the foot
    takes its w from the shank's ankle axis (:func:`built_q`). ``virtual`` holds the
    virtual landmarks by segment (Plug-in-Gait's epicondyles and malleoli).
    """

    spines: tuple[Array, Array, Array, Array]
    hip_right: Array
    hip_left: Array
    lateral_epicondyle: Array
    medial_epicondyle: Array
    lateral_malleolus: Array
    medial_malleolus: Array
    heel: Array
    first_metatarsal: Array | None
    fifth_metatarsal: Array | None
    toe: Array | None
    virtual: dict[str, dict[str, Array]]


def segment_landmarks(
    trial: Trial,
    protocol: Protocol,
    measurements: SubjectMeasurements | None = None,
    asis_distance_m: float | None = None,
    hip_rule: HipCentreRule = "protocol",
) -> SegmentLandmarks:
    """The landmarks of a right-limb trial (a left limb mirrored beforehand).

    Raises
    ------
    MissingMarkerError
        A required landmark is missing.
    """
    protocol.check(trial, "right")
    spines = pelvis_spines(trial, protocol)
    hip_r, hip_l = hip_centres(trial, protocol, measurements, asis_distance_m, hip_rule)
    labels = {segment: protocol.segment_labels(segment, "right") for segment in MARKER_SEGMENTS}
    marker = trial.marker
    if protocol.kind == "plug-in-gait":
        assert measurements is not None and asis_distance_m is not None
        pig = pig_landmarks(
            spines,
            marker(labels["thigh"]["thigh_wand"]),
            marker(labels["thigh"]["knee"]),
            marker(labels["shank"]["tibia_wand"]),
            marker(labels["shank"]["ankle"]),
            measurements,
            asis_distance_m,
            hips=(hip_r, hip_l),
        )
        return SegmentLandmarks(
            spines=spines,
            hip_right=pig.hip_right,
            hip_left=pig.hip_left,
            lateral_epicondyle=pig.lateral_epicondyle,
            medial_epicondyle=pig.medial_epicondyle,
            lateral_malleolus=pig.lateral_malleolus,
            medial_malleolus=pig.medial_malleolus,
            heel=marker(labels["foot"]["calcaneus"]),
            first_metatarsal=None,
            fifth_metatarsal=None,
            toe=marker(labels["foot"]["second_metatarsal_head"]),
            virtual={
                "thigh": {"lateral_epicondyle": pig.lateral_epicondyle, "medial_epicondyle": pig.medial_epicondyle},
                "shank": {"lateral_malleolus": pig.lateral_malleolus, "medial_malleolus": pig.medial_malleolus},
            },
        )
    return SegmentLandmarks(
        spines=spines,
        hip_right=hip_r,
        hip_left=hip_l,
        lateral_epicondyle=marker(labels["thigh"]["lateral_epicondyle"]),
        medial_epicondyle=marker(labels["thigh"]["medial_epicondyle"]),
        lateral_malleolus=marker(labels["shank"]["lateral_malleolus"]),
        medial_malleolus=marker(labels["shank"]["medial_malleolus"]),
        heel=marker(labels["foot"]["calcaneus"]),
        first_metatarsal=marker(labels["foot"]["first_metatarsal_head"]),
        fifth_metatarsal=marker(labels["foot"]["fifth_metatarsal_head"]),
        toe=None,
        virtual={},
    )


def built_q(marks: SegmentLandmarks) -> dict[str, Array]:
    """Natural coordinates ``{segment: (n_frames, 12)}`` of foot, shank, thigh and pelvis
    (METHOD.md §2; NaN where a landmark is missing).

    A heel–toe foot (Plug-in-Gait: no first and fifth metatarsal heads) has rD at the
    toe marker (placed on the second metatarsal head, between the first and fifth),
    u from the heel to the toe, and w the shank's ankle axis made perpendicular to u
    (:func:`musclecontrib.model.plug_in_gait.foot_lateral_direction`).
    """
    thigh = lm.thigh_q(marks.hip_right, marks.lateral_epicondyle, marks.medial_epicondyle)
    shank = lm.shank_q(thigh[:, 6:9], marks.lateral_malleolus, marks.medial_malleolus)
    if marks.first_metatarsal is not None and marks.fifth_metatarsal is not None:
        foot = lm.foot_q(shank[:, 6:9], marks.heel, marks.first_metatarsal, marks.fifth_metatarsal)
    else:
        assert marks.toe is not None
        u = lm.unit(marks.toe - marks.heel)
        w = foot_lateral_direction(u, shank[:, 9:12])
        foot = lm.natural_q(u, shank[:, 6:9], marks.toe, w)
    pelvis = lm.pelvis_q(*marks.spines, marks.hip_right, marks.hip_left)
    return {"foot": foot, "shank": shank, "thigh": thigh, "pelvis": pelvis}


def model_markers(protocol: Protocol, reference: Trial, walk: Trial) -> dict[str, dict[str, tuple[str, str]]]:
    """``{segment: {label: (segment, role)}}`` of the markers the model tracks: the
    protocol's markers of each segment present in both the reference and the walking
    trial (right-limb labels), an alternative marker in place of an absent landmark."""
    out: dict[str, dict[str, tuple[str, str]]] = {}
    for segment in MARKER_SEGMENTS:
        chosen: dict[str, tuple[str, str]] = {}
        for role, label in protocol.segment_labels(segment, "right").items():
            if present_in(reference, label) and present_in(walk, label):
                chosen[label] = (segment, role)
                continue
            alternative = protocol.alternative_label(segment, role, "right")
            if alternative is not None and present_in(reference, alternative) and present_in(walk, alternative):
                chosen.setdefault(alternative, (segment, ALTERNATIVE_ROLES.get(alternative, alternative.lower())))
        for label in protocol.tracking_labels(segment, "right"):
            if present_in(reference, label) and present_in(walk, label):
                chosen.setdefault(label, (segment, label.lower()))
        out[segment] = chosen
    return out
