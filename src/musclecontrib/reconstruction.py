"""Markers missing from a walking trial, reconstructed from the static trial.

A lab may track a segment with a cluster (or a wand) in the walking trial and palpate
its anatomical landmarks in the static trial only. Each missing landmark is then
carried by the rigid motion of the segment's other points: per frame, the rotation R
and translation t that best map the static positions s_k of the segment's points
present in both trials onto their walking positions m_k (least squares,
min Σ_k |R s_k + t − m_k|², Söderkvist & Wedin 1993, J Biomech 26:1473–1477; the SVD
solution of Kabsch 1976, Acta Cryst A32:922–923), and the landmark is R·s + t.

At least three non-collinear points are needed per frame; frames with fewer stay NaN.
The fit residual (RMS of |R s_k + t − m_k| over the points used) is reported per
segment and frame: it measures the skin and cluster deformation the reconstruction
ignores. Vectorised over frames (one batched 3×3 SVD).

Lab frame, metres. The static trial is used as its per-marker mean (NaN-aware).

**Clusters the protocol does not name** (:func:`assign_markers`): a marker present in
both trials that the protocol does not know is given to a segment in two steps. In the
static trial, it goes to the segments whose skeleton (the lines joining the segment's
known points there: landmarks, tracking markers, joint centres) passes within
:data:`MAX_SEGMENT_DISTANCE_M` of it, nearest first. In the walking trial, it must stay
rigid with that segment: the RMS over frames and over the segment's other points present
in the walking trial (its measured markers and the other markers given to it) of the
change of their distance from the static trial's must be at most
:data:`RIGID_TOLERANCE_M`; the least rigid marker of a segment is dropped and the test
repeated until every remaining one passes. A marker far from every segment, nearest a
segment of the other limb, or rigid with none is not used, and the report says why.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import MissingMarkerError
from musclecontrib.trial import Trial

#: Fewest points of a segment that define its rigid motion.
MIN_POINTS = 3

#: Farthest a marker may sit from a segment's skeleton in the static trial to be
#: given to it, m: a cluster or wand stands off the bone by soft tissue and its base
#: (5-15 cm at the thigh); upper-body markers lie farther from every leg segment.
MAX_SEGMENT_DISTANCE_M = 0.15

#: Largest RMS change of a marker's distances to a segment's other points, from the
#: static trial to the walking trial, for it to count as rigid with the segment, m.
#: Soft-tissue artefact moves thigh markers relative to the bone by about 1 cm RMS in
#: walking (Leardini et al. 2005, Gait Posture 21:212-225); a marker on the
#: neighbouring segment changes distance by several cm as the joint flexes.
RIGID_TOLERANCE_M = 0.01


def rigid_fit(
    reference_m: NDArray[np.float64], moving_m: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Least-squares rigid transform of reference points onto moving points, per frame.

    Parameters
    ----------
    reference_m
        ``(k, 3)`` points in the reference (static) pose, m.
    moving_m
        ``(n_frames, k, 3)`` the same points in each frame, m; NaN where missing.

    Returns
    -------
    rotation, translation, rms_m
        ``(n, 3, 3)`` proper rotations, ``(n, 3)`` translations (m) with
        ``moving ≈ rotation @ reference + translation``, and ``(n,)`` RMS residual over
        the points present (m). NaN in frames with fewer than :data:`MIN_POINTS` points
        present or with (nearly) collinear points.
    """
    ref = np.asarray(reference_m, dtype=float)
    mov = np.asarray(moving_m, dtype=float)
    present = np.all(np.isfinite(mov), axis=-1) & np.all(np.isfinite(ref), axis=-1)[None, :]
    weight = present.astype(float)
    count = weight.sum(axis=1)
    safe = np.maximum(count, 1.0)[:, None]
    mov0 = np.where(present[..., None], mov, 0.0)
    ref_b = np.where(present[..., None], ref[None], 0.0)
    c_ref = ref_b.sum(axis=1) / safe
    c_mov = mov0.sum(axis=1) / safe
    a = (ref_b - c_ref[:, None]) * weight[..., None]
    b = (mov0 - c_mov[:, None]) * weight[..., None]
    h = np.einsum("nki,nkj->nij", a, b)  # Σ (s − s̄)(m − m̄)ᵀ
    u, sigma, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("nji,nkj->nik", vt, u)))  # det(V Uᵀ)
    d = np.where(d == 0, 1.0, d)
    diag = np.ones((len(mov), 3))
    diag[:, 2] = d
    rotation = np.einsum("nji,nj,nkj->nik", vt, diag, u)  # V diag Uᵀ
    translation = c_mov - np.einsum("nij,nj->ni", rotation, c_ref)
    fitted = np.einsum("nij,kj->nki", rotation, ref) + translation[:, None]
    sq = np.where(present, np.sum((fitted - mov0) ** 2, axis=-1), 0.0)
    rms = np.sqrt(sq.sum(axis=1) / safe[:, 0])
    # Collinear points leave the rotation about their line undefined: the second
    # singular value of the spread vanishes.
    scale = np.maximum(sigma[:, 0], 1e-300)
    bad = (count < MIN_POINTS) | (sigma[:, 1] < 1e-6 * scale)
    rotation[bad] = np.nan
    translation[bad] = np.nan
    rms[bad] = np.nan
    return rotation, translation, rms


@dataclass(frozen=True, eq=False)
class SegmentReconstruction:
    """The reconstruction of one segment's missing landmarks.

    Attributes
    ----------
    segment
        Segment name.
    labels
        Landmarks reconstructed.
    points
        Points of the segment the rigid fit used (markers, and e.g. ``"hip centre"``).
    residual_m
        ``(n_frames,)`` RMS fit residual per frame, m (NaN where the fit failed).
    """

    segment: str
    labels: tuple[str, ...]
    points: tuple[str, ...]
    residual_m: NDArray[np.float64]

    def summary(self) -> dict[str, Any]:
        """JSON-ready: labels, points, residual mean/max in mm, frames without a fit."""
        finite = np.isfinite(self.residual_m)
        return {
            "segment": self.segment,
            "reconstructed": list(self.labels),
            "from": list(self.points),
            "residual_mm": {
                "mean": round(float(np.mean(self.residual_m[finite])) * 1000.0, 3) if finite.any() else None,
                "max": round(float(np.max(self.residual_m[finite])) * 1000.0, 3) if finite.any() else None,
            },
            "frames_without_fit": int((~finite).sum()),
        }


@dataclass(frozen=True, eq=False)
class LandmarkReport:
    """What became of the protocol's landmarks in a trial.

    Attributes
    ----------
    reconstructed
        One entry per segment whose landmarks came from the static trial.
    substitutes
        ``[{"label", "segment", "role", "substitute"}]`` optional landmarks absent.
    alternatives
        ``[{"label", "segment", "role", "marker"}]`` landmarks replaced by an
        alternative marker of the protocol.
    measurements
        The subject measurements used (Plug-in-Gait), JSON-ready, or None.
    clusters
        The markers the protocol does not name, and the segment each tracks
        (:func:`assign_markers`).
    """

    reconstructed: tuple[SegmentReconstruction, ...] = ()
    substitutes: tuple[dict[str, str], ...] = ()
    alternatives: tuple[dict[str, str], ...] = ()
    measurements: dict[str, Any] | None = None
    clusters: tuple["MarkerAssignment", ...] = ()

    def summary(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {
            "reconstructed_from_static": [r.summary() for r in self.reconstructed],
            "optional_absent": [dict(s) for s in self.substitutes],
            "alternatives": [dict(a) for a in self.alternatives],
            "measurements": self.measurements,
            "unnamed_markers": [c.summary() for c in self.clusters],
        }


def _static_mean(static: Trial, label: str) -> NDArray[np.float64]:
    if not static.has_marker(label):
        return np.full(3, np.nan)
    values = static.marker(label)
    finite = np.all(np.isfinite(values), axis=1)
    return values[finite].mean(axis=0) if finite.any() else np.full(3, np.nan)


def present_in(trial: Trial, label: str) -> bool:
    """The trial has the marker with a finite sample in at least one frame."""
    return trial.has_marker(label) and bool(np.isfinite(trial.marker(label)).any())


def reconstruct_segment(
    walk: Trial,
    static: Trial,
    segment: str,
    missing: list[str],
    points: list[str],
    *,
    walk_extra: dict[str, NDArray[np.float64]] | None = None,
    static_extra: dict[str, NDArray[np.float64]] | None = None,
) -> tuple[dict[str, NDArray[np.float64]], SegmentReconstruction]:
    """Reconstruct the ``missing`` landmarks of one segment in every walking frame.

    Parameters
    ----------
    walk, static
        The walking trial and the static trial (same lab units; any lab frames).
    segment
        Segment name (for the report and errors).
    missing
        Labels to reconstruct: present in the static trial.
    points
        Labels of the segment's other markers (those present in both trials are used).
    walk_extra, static_extra
        Further points fixed in the segment, by name: ``(n_walk, 3)`` and ``(3,)``
        (e.g. the hip centre for the thigh).

    Returns
    -------
    positions, report
        ``{label: (n_frames, 3)}`` m, and the fit report.

    Raises
    ------
    MissingMarkerError
        Fewer than three points of the segment are in both trials.
    """
    names: list[str] = []
    refs: list[NDArray[np.float64]] = []
    moves: list[NDArray[np.float64]] = []
    for label in points:
        if label in missing or not present_in(walk, label):
            continue
        ref = _static_mean(static, label)
        if np.all(np.isfinite(ref)):
            names.append(label)
            refs.append(ref)
            moves.append(walk.marker(label))
    for name, position in (walk_extra or {}).items():
        ref = np.asarray((static_extra or {}).get(name, np.full(3, np.nan)), dtype=float)
        if np.all(np.isfinite(ref)):
            names.append(name)
            refs.append(ref)
            moves.append(np.asarray(position, dtype=float))
    if len(names) < MIN_POINTS:
        raise MissingMarkerError(
            f"{walk.source}: {', '.join(missing)} missing; to reconstruct them from the static trial "
            f"{static.source} the {segment} needs at least {MIN_POINTS} other points in both trials, "
            f"it has {len(names)}{': ' + ', '.join(names) if names else ''}"
        )
    rotation, translation, rms = rigid_fit(np.stack(refs), np.stack(moves, axis=1))
    positions = {
        label: np.einsum("nij,j->ni", rotation, _static_mean(static, label)) + translation for label in missing
    }
    return positions, SegmentReconstruction(segment, tuple(missing), tuple(names), rms)


def with_markers_added(trial: Trial, positions: dict[str, NDArray[np.float64]]) -> Trial:
    """A copy of the trial with markers set (replaced when the label exists, else added)."""
    labels = list(trial.marker_labels)
    markers = trial.markers_m
    extra = []
    for label, value in positions.items():
        if label in labels:
            markers = markers.copy() if markers is trial.markers_m else markers
            markers[:, labels.index(label)] = value
        else:
            labels.append(label)
            extra.append(value)
    if extra:
        markers = np.concatenate([markers, np.stack(extra, axis=1)], axis=1)
    return trial.replace(marker_labels=tuple(labels), markers_m=markers)


@dataclass(frozen=True)
class MarkerAssignment:
    """What became of one marker the protocol does not name.

    Attributes
    ----------
    label
        The marker.
    segment
        The segment it tracks (None: not used).
    status
        ``"tracks"``, ``"not rigid"``, ``"far"`` (no segment within
        :data:`MAX_SEGMENT_DISTANCE_M`), ``"other limb"`` or ``"unchecked"`` (its
        segment has no other point in the walking trial).
    distance_m
        Distance to the nearest segment's skeleton in the static trial, m.
    nearest
        That segment.
    deviation_m
        RMS change of its distances to the segment's other points in the walking
        trial, m (None when not computed).
    """

    label: str
    segment: str | None
    status: str
    distance_m: float
    nearest: str | None
    deviation_m: float | None = None

    def summary(self) -> dict[str, Any]:
        """JSON-ready, lengths in mm."""
        return {
            "marker": self.label,
            "segment": self.segment,
            "status": self.status,
            "nearest_segment": self.nearest,
            "static_distance_mm": round(self.distance_m * 1000.0, 1) if np.isfinite(self.distance_m) else None,
            "rigidity_rms_mm": None if self.deviation_m is None else round(self.deviation_m * 1000.0, 2),
        }


def _point_segment_distance(point: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    ab = b - a
    t = float(np.clip((point - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(point - (a + t * ab)))


def skeleton_distance(point: NDArray[np.float64], nodes: list[NDArray[np.float64]]) -> float:
    """Distance from ``point`` to the nearest line segment joining two of ``nodes`` (or
    to the node, with one), m; inf without nodes."""
    nodes = [n for n in nodes if np.all(np.isfinite(n))]
    if not nodes:
        return float("inf")
    if len(nodes) == 1:
        return float(np.linalg.norm(point - nodes[0]))
    return min(
        _point_segment_distance(point, nodes[i], nodes[j]) for i in range(len(nodes)) for j in range(i + 1, len(nodes))
    )


def _distance_deviation(
    target: NDArray[np.float64],
    target_ref: NDArray[np.float64],
    others: list[NDArray[np.float64]],
    others_ref: list[NDArray[np.float64]],
) -> float:
    """RMS over frames and points of |target − other| minus its static value, m."""
    changes = []
    for other, ref in zip(others, others_ref, strict=True):
        d = np.linalg.norm(target - other, axis=1) - float(np.linalg.norm(target_ref - ref))
        changes.append(d[np.isfinite(d)])
    values = np.concatenate(changes) if changes else np.empty(0)
    return float(np.sqrt(np.mean(values**2))) if values.size else float("nan")


def assign_markers(
    walk: Trial,
    static: Trial,
    candidates: list[str],
    skeletons: dict[str, list[NDArray[np.float64]]],
    known: dict[str, list[str]],
    *,
    used_segments: tuple[str, ...],
    max_distance_m: float = MAX_SEGMENT_DISTANCE_M,
    tolerance_m: float = RIGID_TOLERANCE_M,
) -> tuple[MarkerAssignment, ...]:
    """Give each candidate marker the segment it tracks (see the module docstring).

    Parameters
    ----------
    walk, static
        The trials (prepared: gaps filled).
    candidates
        Markers present in both trials that the protocol does not name.
    skeletons
        ``{segment: [static points (3,)]}``, every segment whose markers are known,
        the other limb's included (named differently, e.g. ``"left thigh"``).
    known
        ``{segment: [labels]}``, the protocol's markers of each used segment present in
        both trials (the rigidity reference).
    used_segments
        The segments whose markers the analysis uses (the pelvis and the analysed
        limb); a marker nearest another one is ``"other limb"``.
    max_distance_m, tolerance_m
        :data:`MAX_SEGMENT_DISTANCE_M`, :data:`RIGID_TOLERANCE_M`.

    Returns
    -------
    tuple of MarkerAssignment
        In the order of ``candidates``.
    """
    reference = {label: _static_mean(static, label) for label in candidates}
    options: dict[str, list[tuple[float, str]]] = {}
    outcome: dict[str, MarkerAssignment] = {}
    for label in candidates:
        ranked = sorted((skeleton_distance(reference[label], nodes), name) for name, nodes in skeletons.items())
        ranked = [(d, name) for d, name in ranked if np.isfinite(d)]
        if not ranked or ranked[0][0] > max_distance_m:
            d, name = ranked[0] if ranked else (float("inf"), None)
            outcome[label] = MarkerAssignment(label, None, "far", d, name)
            continue
        if ranked[0][1] not in used_segments:
            outcome[label] = MarkerAssignment(label, None, "other limb", ranked[0][0], ranked[0][1])
            continue
        options[label] = [(d, name) for d, name in ranked if d <= max_distance_m and name in used_segments]
    # Try each marker's segments nearest first; a segment's least rigid marker leaves it
    # (and tries its next segment) until every marker of every segment passes.
    choice = {label: 0 for label in options}
    deviations: dict[str, float] = {}
    for _ in range(len(options) * max(len(used_segments), 1) + 1):
        groups: dict[str, list[str]] = {}
        for label, k in choice.items():
            if k < len(options[label]):
                groups.setdefault(options[label][k][1], []).append(label)
        worst: tuple[float, str] | None = None
        for segment, members in groups.items():
            refs = [lab for lab in known.get(segment, []) if present_in(walk, lab)]
            for label in members:
                others = refs + [m for m in members if m != label]
                if not others:
                    deviations[label] = float("nan")
                    continue
                dev = _distance_deviation(
                    walk.marker(label),
                    reference[label],
                    [walk.marker(o) for o in others],
                    [_static_mean(static, o) for o in others],
                )
                deviations[label] = dev
                if not (dev <= tolerance_m) and np.isfinite(dev) and (worst is None or dev > worst[0]):
                    worst = (dev, label)
        if worst is None:
            break
        choice[worst[1]] += 1
    for label, k in choice.items():
        d0, nearest = options[label][0]
        if k >= len(options[label]):
            outcome[label] = MarkerAssignment(label, None, "not rigid", d0, nearest, deviations.get(label))
            continue
        segment = options[label][k][1]
        dev = deviations.get(label, float("nan"))
        if not np.isfinite(dev):
            outcome[label] = MarkerAssignment(label, None, "unchecked", d0, nearest, None)
        else:
            outcome[label] = MarkerAssignment(label, segment, "tracks", d0, nearest, dev)
    return tuple(outcome[label] for label in candidates)
