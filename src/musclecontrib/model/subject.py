"""The subject-specific lower-limb model, built from a trial's markers.

Two sources:

- **labelled markers** (C3D, protocol of :mod:`musclecontrib.protocol`):
  :func:`build_subject_model`. Joint centres come from the markers
  (:mod:`musclecontrib.model.landmarks`: Harrington hip centre, mid-epicondyles,
  mid-malleoli, mid-metatarsal heads); the constant segment parameters (L, α, β, γ)
  and the marker coordinates in each segment's (u, v, w) basis are the means over
  the static trial when one is given, otherwise over the walking trial's frames.
- **the authors' toolbox format** (segments given by Q, markers grouped by segment
  without labels): :func:`build_subject_model_from_toolbox`. Segment parameters come
  from Q, marker coordinates from the markers' positions in the Q basis, the hip
  centre from the thigh's rP in the pelvis basis, the markers' landmark roles from
  their positions in their segment (:mod:`musclecontrib.model.toolbox_markers`).

Both give a :class:`SubjectModel`: the :class:`~musclecontrib.model.joints.LowerLimbModel`,
the subject's inertial parameters (Dumas et al. 2007) and the per-frame marker-built
natural coordinates that start the kinematics optimisation.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import MissingSubjectDataError, ModelError
from musclecontrib.model import marker_set
from musclecontrib.model.inertia import SegmentInertia, Sex, segment_inertia
from musclecontrib.model.joints import (
    AnkleModel,
    AnklePoints,
    JointParameters,
    LowerLimbModel,
    ankle_points_offset,
    joint_alignment_from_q,
)
from musclecontrib.model.segments import SegmentGeometry, mean_n_from_positions
from musclecontrib.model.toolbox_markers import toolbox_marker_roles
from musclecontrib.preprocess import as_right_limb
from musclecontrib.protocol import Protocol, SubjectMeasurements, load_protocol, subject_measurements
from musclecontrib.trial import Side, Trial

#: Joint alignment choices. METHOD.md §3 gives the knee constants at a reference pose
#: where the thigh and shank SCS are aligned; a marker-built shank SCS (w along the
#: malleoli) carries the tibial torsion (≈ 22° on gait2.mat), so it is not aligned with
#: the thigh's at that pose. ``"none"`` (the pipeline's default) applies them in the
#: marker-built shank SCS as METHOD.md states them, which forces the torsion onto the
#: kinematics (gait2.mat: marker RMS 15.7 mm against 9.7); ``"estimated"`` rotates the
#: tibial constants by the mean out-of-sagittal orientation of the shank SCS relative
#: to the thigh SCS over the reference trial (static, else walking).
JointAlignment = Literal["none", "estimated"]

#: The segments whose marker-built Q start the kinematics (pelvis is prescribed).
BUILT_SEGMENTS: tuple[str, ...] = ("foot", "shank", "thigh", "pelvis")


@dataclass(frozen=True, eq=False)
class SubjectModel:
    """A subject's right (or mirrored left) lower-limb model.

    Attributes
    ----------
    model
        Segments, joints, constraints and markers in natural coordinates.
    side
        The limb analysed (a left limb is mirrored into a right one).
    body_mass_kg
        Body mass, kg.
    sex
        Selects the inertial table (Dumas et al. 2007).
    inertia
        Inertial parameters of foot, shank, patella and thigh, SCS, SI.
    leg_length_m
        Leg length of the side (for moments in BW·LL), m; None when unknown.
    source
        Description of what the model was built from.
    landmark_roles
        ``{marker label: (segment, role)}``: which anatomical landmark each model marker
        is (roles as in the protocol files: ``"lateral_epicondyle"``, ``"asis_right"``…;
        toolbox markers that are not landmarks have roles like ``"lateral_thigh"``).
    virtual_landmarks_n
        ``{segment: {role: n (3,)}}`` landmarks the protocol does not mark but builds
        (Plug-in-Gait's epicondyles and malleoli at ± half the measured widths).
    """

    model: LowerLimbModel
    side: Side
    body_mass_kg: float
    sex: Literal["male", "female"]
    inertia: dict[str, SegmentInertia]
    leg_length_m: float | None
    source: str
    landmark_roles: dict[str, tuple[str, str]]
    virtual_landmarks_n: dict[str, dict[str, NDArray[np.float64]]] = field(default_factory=dict)

    def landmark_n(self, segment: str) -> dict[str, NDArray[np.float64]]:
        """``{role: n-coordinates (3,)}`` of the model markers on one segment, and of its
        virtual landmarks (not tracked: Plug-in-Gait's epicondyles and malleoli)."""
        out = {role: np.asarray(n, dtype=float) for role, n in self.virtual_landmarks_n.get(segment, {}).items()}
        for spec in self.model.markers:
            place = self.landmark_roles.get(spec.label)
            if place is not None and place[0] == segment:
                out[place[1]] = np.asarray(spec.n, dtype=float)
        return out

    @property
    def segment_lengths_m(self) -> dict[str, float]:
        """Lengths L of the segments, m."""
        return {name: float(g.length_m) for name, g in self.model.segments.items()}


@dataclass(frozen=True, eq=False)
class MarkerFrames:
    """Per-frame inputs of the kinematics optimisation, from one (right-limb) trial.

    Attributes
    ----------
    segment_q
        Marker-built natural coordinates ``{segment: (n_frames, 12)}`` of foot, shank,
        thigh and pelvis, lab frame, m.
    markers_m
        ``(n_frames, n_markers, 3)`` measured markers in the order of the model's
        marker labels, m (NaN where missing).
    """

    segment_q: dict[str, NDArray[np.float64]]
    markers_m: NDArray[np.float64]


def right_limb(trial: Trial, side: Side, protocol: Protocol) -> Trial:
    """The trial as a right limb, mirrored with the protocol's side prefixes for ``"left"``."""
    prefixes = (protocol.side_prefix["right"], protocol.side_prefix["left"])
    asis = (protocol.label("pelvis", "asis_right", "right"), protocol.label("pelvis", "asis_left", "right"))
    return as_right_limb(trial, side, prefixes, asis)


def marker_built_q(
    trial: Trial,
    protocol: Protocol,
    measurements: SubjectMeasurements | None = None,
    asis_distance_m: float | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Natural coordinates of foot, shank, thigh and pelvis built from a right-limb trial's
    markers, each ``(n_frames, 12)`` (NaN where a needed marker is missing).

    For an anatomical-landmark protocol the hip centres follow Harrington et al. (2007)
    with the pelvic width and depth of each frame; for Plug-in-Gait the joint centres
    follow the Conventional Gait Model rules (:mod:`musclecontrib.model.plug_in_gait`;
    ``measurements`` and ``asis_distance_m`` then required).
    """
    return marker_set.built_q(marker_set.segment_landmarks(trial, protocol, measurements, asis_distance_m))


def _inertia(sex: Sex, mass_kg: float, segments: Mapping[str, SegmentGeometry]) -> dict[str, SegmentInertia]:
    """Dumas et al. (2007) parameters of the dynamic segments (the pelvis is prescribed:
    its inertia is not needed, and its L here is not [D07]'s pelvis length)."""
    return {
        name: segment_inertia(name, sex, mass_kg, segments[name].length_m)
        for name in ("foot", "shank", "thigh", "patella")
    }


def _sex(trial: Trial, sex: str | None) -> Sex:
    chosen = sex or trial.subject.sex
    if chosen == "male":
        return "male"
    if chosen == "female":
        return "female"
    raise MissingSubjectDataError(
        f"{trial.source}: the subject's sex is unknown ({chosen!r}); it selects the inertial "
        "parameters (Dumas 2007): give --sex male|female, or a subjects CSV's sex column in a batch"
    )


def build_subject_model(
    walk: Trial,
    *,
    side: Side = "right",
    static: Trial | None = None,
    protocol: Protocol | None = None,
    ankle: AnkleModel = "parallel",
    sex: str | None = None,
    joint_alignment: JointAlignment = "none",
    joint_parameters: JointParameters | None = None,
    measurements: SubjectMeasurements | None = None,
    hip_rule: marker_set.HipCentreRule = "protocol",
    ankle_points: AnklePoints = "method",
) -> tuple[SubjectModel, MarkerFrames]:
    """Build the subject model from labelled markers, and the walking trial's MKO inputs.

    The model tracks the protocol's markers present in both trials (an absent optional
    landmark is left out); landmarks missing from the walking trial are reconstructed
    upstream (:func:`musclecontrib.model.marker_set.complete_trial`).

    Parameters
    ----------
    walk
        The walking trial (markers in m, lab frame; gaps filled and filtered upstream).
    side
        Limb to model; ``"left"`` mirrors both trials into a right limb.
    static
        Optional static trial of the same subject: segment parameters and marker
        coordinates are then its means (else the walking trial's means).
    protocol
        Marker protocol (default IOR).
    ankle
        ``"parallel"`` (the paper) or ``"universal"``.
    sex
        Overrides the trial's subject sex.
    joint_alignment
        ``"none"`` (METHOD.md's constants as given) or ``"estimated"`` (see
        :data:`JointAlignment`).
    joint_parameters
        Joint constants (default METHOD.md §3), e.g. with subject-specific tibiofemoral
        contact points (:func:`musclecontrib.model.knee_contact.knee_contact_parameters`).
    measurements
        Subject measurements of a Plug-in-Gait protocol (original sides); None reads
        them from the trials (:func:`musclecontrib.protocol.subject_measurements`).
    hip_rule
        Hip-centre rule (:data:`musclecontrib.model.marker_set.HipCentreRule`).
    ankle_points
        ``"method"`` (METHOD.md's ankle points, from the mid-malleoli) or
        ``"authors_offset"`` (shifted to Delp's talus origin as the authors' toolbox
        does; :func:`musclecontrib.model.joints.ankle_points_offset`).

    Returns
    -------
    SubjectModel, MarkerFrames
        The model, and the walking trial's marker-built coordinates and markers.

    Raises
    ------
    MissingMarkerError
        A landmark the protocol needs is missing from the walking or static trial.
    MissingSubjectDataError
        Body mass or sex unknown.
    """
    protocol = protocol or load_protocol()
    mass = walk.subject.require_mass(walk.source)
    chosen_sex = _sex(walk, sex)
    if protocol.kind == "plug-in-gait" and measurements is None:
        measurements = subject_measurements(walk, static=static)
    right_measurements = None
    if measurements is not None:
        right_measurements = measurements if side == "right" else measurements.mirrored()
    right_walk = right_limb(walk, side, protocol)
    reference = right_limb(static, side, protocol) if static is not None else right_walk
    asis_distance = (
        marker_set.inter_asis_m(reference, protocol, right_measurements) if protocol.kind == "plug-in-gait" else None
    )
    ref_marks = marker_set.segment_landmarks(reference, protocol, right_measurements, asis_distance, hip_rule)
    ref_q = marker_set.built_q(ref_marks)

    segments: dict[str, SegmentGeometry] = {}
    for name in BUILT_SEGMENTS:
        q = ref_q[name]
        good = np.all(np.isfinite(q), axis=1)
        if not good.any():
            absent = [
                label for label in protocol.required_labels("right") if not np.isfinite(reference.marker(label)).any()
            ]
            because = f": markers missing in every frame: {', '.join(absent)}" if absent else ""
            raise ModelError(f"{reference.source}: the {name} cannot be built from the markers in any frame{because}")
        segments[name] = SegmentGeometry.from_q(q[good], name=name)

    tracked = marker_set.model_markers(protocol, reference, right_walk)
    markers: dict[str, list[tuple[str, NDArray[np.float64]]]] = {}
    for segment in ("pelvis", "thigh", "shank", "foot"):
        markers[segment] = [
            (
                label,
                mean_n_from_positions(ref_q[segment], reference.marker(label), label=f"{reference.source}: {label}"),
            )
            for label in tracked[segment]
        ]
    virtual = {
        segment: {
            role: mean_n_from_positions(ref_q[segment], position, label=f"{reference.source}: virtual {role}")
            for role, position in roles.items()
        }
        for segment, roles in ref_marks.virtual.items()
    }
    hip_n = mean_n_from_positions(ref_q["pelvis"], ref_q["thigh"][:, 3:6], label=f"{reference.source}: hip centre")
    model = LowerLimbModel.build(
        segments,
        hip_n,
        markers,
        ankle=ankle,
        alignment=_alignment(joint_alignment, ref_q, segments),
        parameters=_joint_parameters(ankle_points, segments, joint_parameters),
    )

    if reference is not right_walk:
        walk_q = marker_set.built_q(
            marker_set.segment_landmarks(right_walk, protocol, right_measurements, asis_distance, hip_rule)
        )
    else:
        walk_q = ref_q
    marker_array = np.stack([right_walk.marker(label) for label in model.marker_labels], axis=1)
    what = f"{walk.source}" + (f" with static {static.source}" if static is not None else "")
    subject = SubjectModel(
        model=model,
        side=side,
        body_mass_kg=mass,
        sex=chosen_sex,
        inertia=_inertia(chosen_sex, mass, model.segments),
        leg_length_m=walk.subject.leg_length_m.get(side),
        source=what,
        landmark_roles={label: place for segment in tracked.values() for label, place in segment.items()},
        virtual_landmarks_n=virtual,
    )
    return subject, MarkerFrames(segment_q=walk_q, markers_m=marker_array)


def _alignment(
    choice: JointAlignment, q: dict[str, NDArray[np.float64]], segments: dict[str, SegmentGeometry]
) -> dict[str, NDArray[np.float64]] | None:
    if choice == "none":
        return None
    if choice != "estimated":
        raise ModelError(f"unknown joint alignment {choice!r}; expected 'none' or 'estimated'")
    return {"knee": joint_alignment_from_q(q["thigh"], segments["thigh"], q["shank"], segments["shank"])}


def with_ankle_offset(subject: SubjectModel, offset_m: NDArray[np.float64]) -> SubjectModel:
    """The same subject with every ankle point translated by ``offset_m`` (shank SCS at the
    reference pose, m; :attr:`JointParameters.ankle_points_offset_m`), model rebuilt.

    Segments, markers (same order), hip centre, ankle model and alignments are kept.
    """
    t = np.asarray(offset_m, dtype=float).reshape(-1)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ModelError(f"ankle offset must be 3 finite values (m), got {offset_m!r}")
    return with_joint_parameters(
        subject, replace(subject.model.parameters, ankle_points_offset_m=(float(t[0]), float(t[1]), float(t[2])))
    )


def with_joint_parameters(subject: SubjectModel, parameters: JointParameters) -> SubjectModel:
    """The same subject with the joint constants ``parameters``, model rebuilt.

    Segments, markers (same order), hip centre, ankle model and alignments are kept.
    """
    old = subject.model
    markers: dict[str, list[tuple[str, tuple[float, float, float]]]] = {}
    for spec in old.markers:
        markers.setdefault(spec.segment, []).append((spec.label, spec.n))
    model = LowerLimbModel.build(
        old.segments,
        old.hip_centre_n,
        markers,
        ankle=old.ankle,
        parameters=parameters,
        universal_ankle_angle_rad=old.universal_ankle_angle_rad,
        alignment=old.alignment,
    )
    return replace(subject, model=model)


def _joint_parameters(
    ankle_points: str, segments: dict[str, SegmentGeometry], base: JointParameters | None = None
) -> JointParameters:
    """The joint constants (``base``, default METHOD.md §3's) with the ankle points placed as
    ``ankle_points`` says."""
    offset = ankle_points_offset(ankle_points, segments["shank"].length_m)
    return replace(
        base or JointParameters(), ankle_points_offset_m=(float(offset[0]), float(offset[1]), float(offset[2]))
    )


def build_subject_model_from_toolbox(
    trial: Trial,
    *,
    ankle: AnkleModel = "parallel",
    sex: str | None = None,
    joint_alignment: JointAlignment = "none",
    joint_parameters: JointParameters | None = None,
    ankle_points: AnklePoints = "method",
) -> tuple[SubjectModel, MarkerFrames]:
    """Build the model from a trial in the authors' toolbox format (right limb).

    Segment parameters come from the file's Q (trial means), marker coordinates from
    the markers' positions in the Q basis (trial means), the hip centre from the
    thigh's rP in the pelvis basis. Each marker's landmark role comes from where it
    sits in its segment (:func:`~musclecontrib.model.toolbox_markers.toolbox_marker_roles`),
    not from its column in the file; its label is ``"<segment>.<role>"``.
    """
    missing = [name for name in BUILT_SEGMENTS if name not in trial.segment_q]
    if missing:
        raise ModelError(f"{trial.source}: toolbox trial lacks segment Q for {', '.join(missing)}")
    mass = trial.subject.require_mass(trial.source)
    chosen_sex = _sex(trial, sex)
    segments = {name: SegmentGeometry.from_q(trial.segment_q[name], name=name) for name in BUILT_SEGMENTS}
    markers: dict[str, list[tuple[str, NDArray[np.float64]]]] = {}
    arrays: list[NDArray[np.float64]] = []
    for segment in ("pelvis", "thigh", "shank", "foot"):
        group = trial.segment_markers_m.get(segment)
        if group is None or group.shape[1] == 0:
            continue
        n = [
            mean_n_from_positions(
                trial.segment_q[segment], group[:, k], label=f"{trial.source}: {segment} marker {k + 1}"
            )
            for k in range(group.shape[1])
        ]
        roles = toolbox_marker_roles(segment, np.stack(n), segments[segment])
        markers[segment] = [(f"{segment}.{role}", nk) for role, nk in zip(roles, n, strict=True)]
    hip_n = mean_n_from_positions(trial.segment_q["pelvis"], trial.segment_q["thigh"][:, 3:6], label="hip centre")
    model = LowerLimbModel.build(
        segments,
        hip_n,
        markers,
        ankle=ankle,
        alignment=_alignment(joint_alignment, trial.segment_q, segments),
        parameters=_joint_parameters(ankle_points, segments, joint_parameters),
    )
    by_label = {
        label: trial.segment_markers_m[segment][:, k]
        for segment, items in markers.items()
        for k, (label, _) in enumerate(items)
    }
    arrays = [by_label[label] for label in model.marker_labels]
    subject = SubjectModel(
        model=model,
        side="right",
        body_mass_kg=mass,
        sex=chosen_sex,
        inertia=_inertia(chosen_sex, mass, model.segments),
        leg_length_m=trial.subject.leg_length_m.get("right"),
        source=f"{trial.source} (toolbox format)",
        landmark_roles={
            label: (segment, label.split(".", 1)[1]) for segment, items in markers.items() for label, _ in items
        },
    )
    frames = MarkerFrames(
        segment_q={name: np.asarray(trial.segment_q[name], dtype=float) for name in BUILT_SEGMENTS},
        markers_m=np.stack(arrays, axis=1),
    )
    return subject, frames
