"""The points that a registration matches: the subject's targets and the source's points.

Part of :mod:`musclecontrib.model.registration`. :func:`subject_targets` gives, per model
segment, the subject's joint centres, landmarks (from its markers) and axes in the
segment's SCS relative to ``rP`` (m; axes as unit directions); :func:`source_origin_in`
and the helpers below read the source geometry's joint centres, joint axes and bony
landmarks in a source bone's frame (m), following the source joints at the source's
reference pose (where its frames are parallel) for the bones hosted by another.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry import MuscleGeometry
from musclecontrib.model.subject import SubjectModel

__all__ = ["source_origin_in", "subject_targets"]


def subject_targets(subject: SubjectModel) -> dict[str, dict[str, NDArray[np.float64]]]:
    """Points (and directions) of the subject's segments, SCS coordinates from ``rP``, m.

    Parameters
    ----------
    subject
        The subject model.

    Returns
    -------
    dict
        ``{segment: {name: (3,)}}`` for ``pelvis``, ``thigh``, ``patella``, ``shank``,
        ``foot``: ``rP`` (zero) and ``rD``; the SCS axes ``axis_x``, ``axis_y``, ``axis_w`` (the
        segment's w), ``axis_z`` (unit directions); every marker landmark of the segment by its
        role; pelvis ``hip_right``, ``hip_left``, ``mid_asis`` (when both ASIS are known) and
        ``mid_psis``; patella ``hinge`` (patellofemoral hinge point, or the source centre of
        :attr:`~musclecontrib.model.joints.JointParameters.patella_source_centre`) and the
        unit ``hinge_axis``.
    """
    model = subject.model
    out: dict[str, dict[str, NDArray[np.float64]]] = {}
    for segment in ("pelvis", "thigh", "patella", "shank", "foot"):
        b = model.segments[segment].B
        targets = {
            "rP": np.zeros(3),
            "rD": b @ np.array([0.0, -1.0, 0.0]),
            "axis_x": np.array([1.0, 0.0, 0.0]),
            "axis_y": np.array([0.0, 1.0, 0.0]),
            "axis_z": np.array([0.0, 0.0, 1.0]),
        }
        w = b @ np.array([0.0, 0.0, 1.0])
        targets["axis_w"] = w / np.linalg.norm(w)
        for role, n in subject.landmark_n(segment).items():
            targets[role] = b @ np.asarray(n, dtype=float)
        out[segment] = targets
    pel = out["pelvis"]
    b_pel = model.segments["pelvis"].B
    hip_n = np.asarray(model.hip_centre_n, dtype=float)
    pel["hip_right"] = b_pel @ hip_n
    # The left hip is the right one mirrored in the pelvis' mid-sagittal plane, the SCS
    # XY plane through rP (rP and rD lie in it by construction). Not the point
    # reflection through rD: that equals the mirror only when the hip centre and rD
    # share their X and Y, which files whose thigh rP was defined apart from the pelvis
    # (the Grand Challenge toolbox files: 11 and 22 mm apart) do not; the reflection
    # then skews the pelvis (scale 1.31 instead of 1.06, 10° of axial rotation).
    pel["hip_left"] = pel["hip_right"] * np.array([1.0, 1.0, -1.0])
    if "asis_right" in pel and "asis_left" in pel:
        pel["mid_asis"] = 0.5 * (pel["asis_right"] + pel["asis_left"])
    if "psis_right" in pel and "psis_left" in pel:
        pel["mid_psis"] = 0.5 * (pel["psis_right"] + pel["psis_left"])
    params = model.parameters
    # the source patella is anchored at the hinge point, or where the mechanism's
    # derivation put the source's own patellofemoral centre when it fitted the hinge
    # elsewhere (musclecontrib.model.registration.patellofemoral)
    centre = params.patella_hinge if params.patella_source_centre is None else params.patella_source_centre
    out["patella"]["hinge"] = np.asarray(centre, dtype=float)
    axis = np.asarray(params.patella_axis, dtype=float)
    out["patella"]["hinge_axis"] = axis / np.linalg.norm(axis)
    return out


def source_origin_in(geometry: MuscleGeometry, segment: str, host: str) -> NDArray[np.float64]:
    """Origin of source bone ``segment`` in the frame of ``host`` at the source's reference
    pose (frames parallel), following the source joints.

    Parameters
    ----------
    geometry
        The source geometry.
    segment, host
        Source bones (e.g. ``'foot'`` and ``'tibia'``).

    Returns
    -------
    ndarray of shape (3,)
        m, in the host frame.

    Raises
    ------
    ModelError
        If no chain of source joints links the two bones.
    """
    if segment == host:
        return np.zeros(3)
    edges: dict[str, list[tuple[str, NDArray[np.float64]]]] = {}
    for joint in geometry.joints.values():
        offset = np.asarray(joint.reference_child_origin(), dtype=float)
        edges.setdefault(joint.parent, []).append((joint.child, offset))
        edges.setdefault(joint.child, []).append((joint.parent, -offset))
    seen = {host: np.zeros(3)}
    queue = deque([host])
    while queue:
        current = queue.popleft()
        for nxt, offset in edges.get(current, []):
            if nxt not in seen:
                seen[nxt] = seen[current] + offset
                queue.append(nxt)
    if segment not in seen:
        raise ModelError(f"{geometry.name}: no joint path from source segment {host!r} to {segment!r}")
    return seen[segment]


def _joint_centre(geometry: MuscleGeometry, segment: str, name: str) -> NDArray[np.float64]:
    seg = geometry.segments[segment]
    if name not in seg.joint_centres:
        raise ModelError(
            f"{geometry.name}: segment {segment!r} has no joint centre {name!r} (has {sorted(seg.joint_centres)})"
        )
    return np.asarray(seg.joint_centres[name], dtype=float)


def _joint_axis(geometry: MuscleGeometry, segment: str, name: str) -> NDArray[np.float64]:
    seg = geometry.segments[segment]
    if name not in seg.joint_axes:
        raise ModelError(f"{geometry.name}: segment {segment!r} has no joint axis {name!r}")
    axis = np.asarray(seg.joint_axes[name], dtype=float)
    axis = axis / np.linalg.norm(axis)
    lateral: NDArray[np.float64] = axis if axis[2] >= 0.0 else -axis  # lateral, like the model's axes
    return lateral


def _landmark(geometry: MuscleGeometry, segment: str, name: str) -> NDArray[np.float64]:
    return np.asarray(geometry.segments[segment].landmark(name), dtype=float)


def _unit(x: NDArray[np.float64]) -> NDArray[np.float64]:
    norm = float(np.linalg.norm(x))
    if norm <= 1e-12:
        raise ModelError("registration: a direction between coincident points")
    return x / norm
