"""Registration of a source muscle geometry (TLEM 2.0, Delp 1990) onto the subject.

Each *source bone* (a :class:`~musclecontrib.model.geometry.SourceSegment`) is mapped
onto the segment coordinate system (SCS) of the model segment it moves with by a
similarity transform

    s = k · R · p + t

with ``p`` a point in the source bone frame (m), ``s`` its coordinates in the model
segment's SCS relative to ``rP`` (m; n-coordinates follow as ``n = B⁻¹ s``), ``k`` an
isotropic scale, ``R`` a rotation and ``t`` a translation. Source bones that move with
the same model segment and have no point of their own to fit (TLEM talus; Delp
calcaneus and toes) are *hosted*: expressed in a host bone's frame through the source
joints at the source's reference pose (where the frames are parallel), then registered
with the host's transform.

Method, and why
---------------
The subject's landmarks are **skin markers**, 1–2 cm off the bony landmarks of the
source, and the offsets are largely systematic: markers on the epicondyles, malleoli
and metatarsal heads are wider than the bone by the soft tissue on both sides; the
posterior calcaneus marker is not the plantar heel point of TLEM; the toolbox's
posterior pelvic marker is the mid-PSIS. A free anisotropic least-squares fit would
turn these offsets into scale factors (the knee would be ~30 % too wide). So:

1. **Anchor** (exact): the segment's proximal joint centre of the model (pelvis: the
   right hip centre; thigh: the hip centre ``rP``; shank: the knee centre ``rP``; foot:
   the ankle centre ``rP``; patella: the patellofemoral hinge point) is matched
   exactly, so that the muscles crossing a joint are placed around the model's own
   joint centre.
2. **Scale** (isotropic, from joint centres): the ratio of the distance between two
   joint centres in the subject and in the source: thigh hip–knee, shank knee–ankle
   (the model's ``L``), pelvis the distance between the hip centres, foot the distance
   from the ankle centre to the metatarsal heads along the foot's long axis, patella
   the hinge-to-apex distance of the model's patella. Joint centres come from
   regressions and midpoints of symmetric markers, which the skin offsets do not bias;
   distances between skin markers are not used (they are biased by the soft tissue).
   Isotropic per-segment scaling is the default of TLEM-based models (length–mass
   scaling).
3. **Rotation** (weighted least squares, Wahba/Kabsch, about the anchor): the
   distal joint centre with weight ``joint_weight`` (default 100: it is matched to a
   fraction of a millimetre), the bony landmarks that both sides have with weight 1
   (symmetric pairs such as the epicondyles cancel their soft-tissue offsets in the
   rotation), a few *directions* (TLEM foot: heel → metatarsal heads and 1st → 5th
   metatarsal head, which are not biased by the plantar position of TLEM's foot
   points; TLEM patella: the hinge axis), plus a weak prior (``rotation_prior_m2``)
   towards the identity (both the sources and the SCS are X anterior, Y proximal,
   Z lateral) or, for the tibia and the Delp talus, towards the transpose of the model's
   knee or ankle *alignment* (:mod:`musclecontrib.model.joints`: the orientation of
   the distal SCS relative to the proximal one at the joint's reference pose, identity
   by default), which only decides rotations that no correspondence constrains (Delp,
   which has no landmarks: the rotation about each long axis, and the pelvic tilt).
   The proximal tibia is deliberately *not* fitted to the fibular head and tibial
   tuberosity: the model's knee (METHOD.md §3) places the tibial plateau, the
   ligaments and the patellar tendon in the shank SCS through that alignment, and the
   knee muscles' tibial insertions must stay consistent with it. TLEM's tibia frame
   is proximal (condyles) while the shank SCS is malleolar: the tibia is **twisted**
   about its long axis, linearly from 0 at the knee to the angle that best aligns
   TLEM's malleoli with the subject's at the ankle (≈ −32° with identity alignments:
   TLEM's tibial torsion), so that the ankle muscles' retromalleolar via points sit
   around the subject's malleoli. Delp's tibia, which has no malleoli, is twisted in
   the same way by the knee alignment's axial rotation, from its prior ``A_kneeᵀ`` at
   the knee to the shank SCS at the ankle: Delp's tibia and talus frames are parallel
   at its reference pose, and so are, at the ankle, the shank SCS and the talus' prior
   (``A_ankleᵀ`` in the foot SCS). A rigid tibia rotated by ``A_kneeᵀ`` would turn the
   retromalleolar points and the tibial origins of the ankle muscles by the whole
   knee alignment (≈ 22° on gait2.mat) relative to the foot and its insertions, and
   give those muscles ankle moments (inversion–eversion, axial) that the ankle's
   ligaments cannot carry in tension (infeasible static optimisation).
4. **Residuals** of every correspondence (including the ones only reported) are kept
   in the report, per segment in mm: they measure the skin-to-bone offsets plus the
   shape mismatch between the source and the subject.

Per geometry:

- TLEM 2.0: pelvis → pelvis (ASIS, PSIS or mid-PSIS; the left hip centre mirrored
  about the mid-plane of the ASIS), femur → thigh (hip and knee centres, epicondyles),
  patella → patella (hinge point, patellar-ligament origin ↔ ``rD_patella``, hinge
  axis), tibia → shank (knee and ankle centres, twist from the malleoli; fibular
  head and tibial tuberosity reported), foot (and talus) → foot (directions; the
  plantar contact points of TLEM ↔ calcaneus and metatarsal markers reported). The
  greater trochanter is reported, not fitted (a skin marker over a large, soft
  prominence; TLEM's femoral anteversion cannot be changed by a rigid rotation).
- Delp 1990: pelvis (both hip centres; the frame origin, documented as the mid-ASIS,
  is only reported), femur_r → thigh (hip, knee), tibia_r → shank (knee, ankle),
  talus_r with calcn_r and toes_r → foot (ankle; the metatarsophalangeal joint is
  only reported and gives the scale). Delp has no patella; the quadriceps are
  re-routed to the model's patella by :mod:`musclecontrib.model.muscles`.

Examples
--------
>>> from musclecontrib.model.geometry import load_geometry
>>> registration = register_geometry(subject, load_geometry("tlem2"))  # doctest: +SKIP
>>> registration.bones["tibia"].rms_mm  # doctest: +SKIP
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry import MuscleGeometry
from musclecontrib.model.subject import SubjectModel

__all__ = [
    "BoneRegistration",
    "Correspondence",
    "GeometryRegistration",
    "register_geometry",
    "source_origin_in",
    "subject_targets",
]

CorrespondenceKind = Literal["joint", "landmark", "direction", "report"]
#: How the TLEM pelvis is oriented about the anchored right hip centre (see
#: :func:`register_geometry`): ``"directions"`` (default) the directions of the
#: anterior superior iliac spines' axis and of the posterior → anterior spines; ``"points"``
#: the spines' positions (least squares about the hip centre; before 2026-12).
PelvisFit = Literal["directions", "points"]

#: Length that turns a direction correspondence into the equivalent of a landmark at
#: this distance from the anchor (m).
_DIRECTION_LEVER_M = 0.1


@dataclass(frozen=True)
class Correspondence:
    """A source point (or direction) and its subject counterpart, with its fit.

    Attributes
    ----------
    label
        What is matched (e.g. ``'lateral_epicondyle'``, ``'knee centre'``).
    kind
        ``'joint'`` (joint centre, weight ``joint_weight``), ``'landmark'`` (bony
        landmark ↔ skin marker, weight 1), ``'direction'`` (unit directions) or
        ``'report'`` (not fitted, residual only).
    weight
        Weight in the rotation fit (0 for ``'report'``).
    source
        ``(3,)`` point (m) or unit direction in the host source frame.
    target
        ``(3,)`` point in the model segment's SCS relative to ``rP`` (m) or unit
        direction in the SCS.
    residual
        Distance (m) between the registered source point and the target, or the angle
        (rad) between the registered direction and the target for a direction.
    """

    label: str
    kind: CorrespondenceKind
    weight: float
    source: NDArray[np.float64]
    target: NDArray[np.float64]
    residual: float = float("nan")

    @property
    def is_direction(self) -> bool:
        """True for a direction correspondence."""
        return self.kind == "direction"


@dataclass(frozen=True, eq=False)
class BoneRegistration:
    """The similarity transform of one host source bone onto a model segment.

    ``s = scale · rotation · p + translation`` maps a point ``p`` (host source frame, m)
    to SCS coordinates ``s`` relative to ``rP`` of ``model_segment`` (m).

    Attributes
    ----------
    host
        Source bone whose frame is registered (e.g. ``'tibia'``, ``'talus_r'``).
    model_segment
        Model segment (``'pelvis'``, ``'thigh'``, ``'patella'``, ``'shank'``, ``'foot'``).
    hosted
        ``{source segment: (3,) origin in the host frame, m}`` of every source bone that
        uses this transform (the host itself with a zero offset).
    scale
        Isotropic scale (subject / source), dimensionless.
    rotation
        ``(3, 3)`` rotation, source axes → SCS axes.
    translation
        ``(3,)`` SCS coordinates of the host frame origin, relative to ``rP``, m.
    anchor
        Label of the exactly matched point.
    scale_from
        How the scale was measured.
    correspondences
        All correspondences with their residuals.
    twist_rad
        Twist about the source long axis at its distal end, rad (0: rigid). A point at
        the fraction ``h`` (clipped to [0, 1]) of the way from :attr:`twist_origin` to
        the distal end is first rotated by ``h·twist_rad`` about :attr:`twist_axis`
        (TLEM tibia: replaces the source's tibial torsion by the subject's).
    twist_origin
        ``(3,)`` proximal point of the twist axis, host frame, m.
    twist_axis
        ``(3,)`` unit axis, proximal → distal, host frame.
    twist_length_m
        Distance from the proximal to the distal end of the twist axis, m.
    """

    host: str
    model_segment: str
    hosted: Mapping[str, NDArray[np.float64]]
    scale: float
    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    anchor: str
    scale_from: str
    correspondences: tuple[Correspondence, ...]
    twist_rad: float = 0.0
    twist_origin: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    twist_axis: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, -1.0, 0.0]))
    twist_length_m: float = 1.0

    def untwisted(self, points: ArrayLike) -> NDArray[np.float64]:
        """Host-frame points ``(..., 3)`` after the twist (identity when rigid), m."""
        p = np.asarray(points, dtype=float)
        if self.twist_rad == 0.0:
            return p
        rel = p - self.twist_origin
        h = np.clip((rel @ self.twist_axis) / self.twist_length_m, 0.0, 1.0)
        return self.twist_origin + _rotate_about(rel, self.twist_axis, self.twist_rad * h)

    def to_scs(self, points: ArrayLike, segment: str | None = None) -> NDArray[np.float64]:
        """SCS coordinates (relative to ``rP``, m) of points of a hosted source bone.

        Parameters
        ----------
        points
            ``(..., 3)`` points in the frame of ``segment`` (default: the host), m.
        segment
            A source bone of :attr:`hosted`.

        Returns
        -------
        ndarray of shape ``(..., 3)``
        """
        p = np.asarray(points, dtype=float) + self.hosted[segment or self.host]
        return self.scale * self.untwisted(p) @ self.rotation.T + self.translation

    def directions_to_scs(self, directions: ArrayLike) -> NDArray[np.float64]:
        """SCS components of directions given in a hosted source frame (``(..., 3)``).

        Directions are not twisted (the bones that carry wrapping axes are rigid)."""
        return np.asarray(directions, dtype=float) @ self.rotation.T

    @property
    def rotation_deg(self) -> float:
        """Angle of :attr:`rotation` (deviation from the identity prior), degrees."""
        cosine = np.clip(0.5 * (np.trace(self.rotation) - 1.0), -1.0, 1.0)
        return float(np.degrees(np.arccos(cosine)))

    def _residuals(self, kinds: tuple[str, ...]) -> NDArray[np.float64]:
        return np.array([c.residual for c in self.correspondences
                         if c.kind in kinds and not c.is_direction])

    @property
    def rms_mm(self) -> float:
        """RMS distance (mm) over the landmark and reported point correspondences
        (NaN when there are none)."""
        r = self._residuals(("landmark", "report"))
        return float(1e3 * np.sqrt(np.mean(r**2))) if r.size else float("nan")

    @property
    def max_mm(self) -> float:
        """Largest residual (mm) over all point correspondences (NaN when none)."""
        r = self._residuals(("joint", "landmark", "report"))
        return float(1e3 * np.max(r)) if r.size else float("nan")

    @property
    def joint_residual_mm(self) -> float:
        """Largest residual (mm) of the fitted joint centres (0 when only the anchor)."""
        r = self._residuals(("joint",))
        return float(1e3 * np.max(r)) if r.size else 0.0

    def summary(self) -> dict[str, Any]:
        """JSON-ready description: scale, rotation, residuals per correspondence."""
        return {
            "model_segment": self.model_segment,
            "source_segments": list(self.hosted),
            "anchor": self.anchor,
            "scale": round(self.scale, 4),
            "scale_from": self.scale_from,
            "rotation_deg": round(self.rotation_deg, 2),
            "twist_deg": round(float(np.degrees(self.twist_rad)), 2),
            "rms_mm": _round_or_none(self.rms_mm, 1),
            "max_mm": _round_or_none(self.max_mm, 1),
            "joint_residual_mm": round(self.joint_residual_mm, 2),
            "residuals": {
                c.label: {
                    "kind": c.kind,
                    ("deg" if c.is_direction else "mm"): round(
                        float(np.degrees(c.residual) if c.is_direction else 1e3 * c.residual), 1
                    ),
                }
                for c in self.correspondences
            },
        }


def _round_or_none(value: float, digits: int) -> float | None:
    return None if not np.isfinite(value) else round(float(value), digits)


@dataclass(frozen=True, eq=False)
class GeometryRegistration:
    """A source geometry registered onto one subject.

    Attributes
    ----------
    geometry_name
        ``'tlem2'`` or ``'delp1990'``.
    subject_source
        What the subject model was built from.
    bones
        :class:`BoneRegistration` per host source bone.
    segment_host
        ``{source segment: host}`` for every registered source bone.
    segment_geometry_B_inv
        ``{model segment: (3, 3) B⁻¹}`` of the subject's segments (SCS → n-coordinates).
    notes
        Remarks (source bones without a counterpart, choices made).
    """

    geometry_name: str
    subject_source: str
    bones: Mapping[str, BoneRegistration]
    segment_host: Mapping[str, str]
    segment_geometry_B_inv: Mapping[str, NDArray[np.float64]]
    notes: tuple[str, ...] = field(default=())

    def bone(self, segment: str) -> BoneRegistration:
        """The registration that places source bone ``segment``."""
        try:
            return self.bones[self.segment_host[segment]]
        except KeyError:
            raise ModelError(
                f"{self.geometry_name}: source segment {segment!r} is not registered "
                f"(registered: {', '.join(sorted(self.segment_host))})"
            ) from None

    def model_segment(self, segment: str) -> str:
        """Model segment that source bone ``segment`` moves with."""
        return self.bone(segment).model_segment

    def to_scs(self, segment: str, points: ArrayLike) -> NDArray[np.float64]:
        """SCS coordinates (from ``rP``, m) of points ``(..., 3)`` of source bone ``segment``."""
        return self.bone(segment).to_scs(points, segment)

    def to_n(self, segment: str, points: ArrayLike) -> NDArray[np.float64]:
        """n-coordinates ``(..., 3)`` in the model segment of points of source bone ``segment``."""
        bone = self.bone(segment)
        return bone.to_scs(points, segment) @ self.segment_geometry_B_inv[bone.model_segment].T

    def direction_to_n(self, segment: str, directions: ArrayLike) -> NDArray[np.float64]:
        """n-coordinates (direction interpolation) of directions of source bone ``segment``."""
        bone = self.bone(segment)
        return bone.directions_to_scs(directions) @ self.segment_geometry_B_inv[bone.model_segment].T

    def scale(self, segment: str) -> float:
        """Isotropic scale applied to source bone ``segment``."""
        return self.bone(segment).scale

    def residuals_mm(self) -> dict[str, float]:
        """RMS landmark residual (mm) per host bone (NaN where no landmark is fitted or reported)."""
        return {name: bone.rms_mm for name, bone in self.bones.items()}

    def summary(self) -> dict[str, Any]:
        """JSON-ready registration report."""
        return {
            "geometry": self.geometry_name,
            "subject": self.subject_source,
            "method": "per bone: anchor at the model's proximal joint centre, isotropic scale "
                      "from joint-centre distances, rotation by weighted least squares on "
                      "joint centres (weight 100), landmarks (1) and directions, weak prior "
                      "towards the source axes",
            "bones": {name: bone.summary() for name, bone in self.bones.items()},
            "notes": list(self.notes),
        }


# --------------------------------------------------------------------------------------
# Subject targets
# --------------------------------------------------------------------------------------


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
        ``foot``: ``rP`` (zero) and ``rD``; the SCS axes ``axis_x``, ``axis_y``, ``axis_w`` (the segment's w),
        ``axis_z`` (unit directions); every marker landmark of the segment by its role; pelvis ``hip_right``, ``hip_left``, ``mid_asis`` (when both ASIS are
        known) and ``mid_psis``; patella ``hinge`` (patellofemoral hinge point) and the
        unit ``hinge_axis``.
    """
    model = subject.model
    out: dict[str, dict[str, NDArray[np.float64]]] = {}
    for segment in ("pelvis", "thigh", "patella", "shank", "foot"):
        b = model.segments[segment].B
        targets = {"rP": np.zeros(3), "rD": b @ np.array([0.0, -1.0, 0.0]),
                   "axis_x": np.array([1.0, 0.0, 0.0]), "axis_y": np.array([0.0, 1.0, 0.0]),
                   "axis_z": np.array([0.0, 0.0, 1.0])}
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
    out["patella"]["hinge"] = np.asarray(params.patella_hinge, dtype=float)
    axis = np.asarray(params.patella_axis, dtype=float)
    out["patella"]["hinge_axis"] = axis / np.linalg.norm(axis)
    return out


# --------------------------------------------------------------------------------------
# Source frames: hosted bones through the joints at the reference pose
# --------------------------------------------------------------------------------------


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
        raise ModelError(
            f"{geometry.name}: no joint path from source segment {host!r} to {segment!r}"
        )
    return seen[segment]


def _joint_centre(geometry: MuscleGeometry, segment: str, name: str) -> NDArray[np.float64]:
    seg = geometry.segments[segment]
    if name not in seg.joint_centres:
        raise ModelError(
            f"{geometry.name}: segment {segment!r} has no joint centre {name!r} "
            f"(has {sorted(seg.joint_centres)})"
        )
    return np.asarray(seg.joint_centres[name], dtype=float)


def _joint_axis(geometry: MuscleGeometry, segment: str, name: str) -> NDArray[np.float64]:
    seg = geometry.segments[segment]
    if name not in seg.joint_axes:
        raise ModelError(f"{geometry.name}: segment {segment!r} has no joint axis {name!r}")
    axis = np.asarray(seg.joint_axes[name], dtype=float)
    axis = axis / np.linalg.norm(axis)
    return axis if axis[2] >= 0.0 else -axis  # lateral, like the model's axes


def _landmark(geometry: MuscleGeometry, segment: str, name: str) -> NDArray[np.float64]:
    return np.asarray(geometry.segments[segment].landmark(name), dtype=float)


# --------------------------------------------------------------------------------------
# Recipes
# --------------------------------------------------------------------------------------


@dataclass
class _Pair:
    label: str
    kind: CorrespondenceKind
    source: NDArray[np.float64]
    target: str | tuple[str, str]  # a target name, or (head, tail) for a direction
    weight: float = 1.0
    twist: bool = False  # fits the twist about the long axis, not the rotation
    unless: str = ""  # skipped when the subject has this target (a fallback pair)


@dataclass
class _Recipe:
    host: str
    model_segment: str
    hosted: tuple[str, ...]
    anchor_label: str
    anchor_source: NDArray[np.float64]
    anchor_target: str
    scale_source: tuple[NDArray[np.float64], NDArray[np.float64]]
    scale_target: tuple[str, str]
    scale_axis: tuple[NDArray[np.float64], tuple[str, str]] | None
    scale_label: str
    pairs: list[_Pair]
    twist_axis: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    prior: str | None = None  # joint whose alignment gives the prior rotation (Aᵀ)
    prior_twist: bool = False  # twist (about twist_axis) undoes the prior's axial rotation distally


def _tlem_recipes(g: MuscleGeometry, pelvis_fit: PelvisFit = "directions") -> list[_Recipe]:
    recipes: list[_Recipe] = []
    # pelvis: right hip centre at the origin; left hip mirrored about the ASIS mid-plane
    r_asis, l_asis = _landmark(g, "pelvis", "right_asis"), _landmark(g, "pelvis", "left_asis")
    r_psis, l_psis = _landmark(g, "pelvis", "right_psis"), _landmark(g, "pelvis", "left_psis")
    spines = [
        ("asis_right", r_asis, "asis_right"), ("asis_left", l_asis, "asis_left"),
        ("psis_right", r_psis, "psis_right"), ("psis_left", l_psis, "psis_left"),
        ("mid_psis", 0.5 * (r_psis + l_psis), "mid_psis"),
    ]
    if pelvis_fit == "points":
        pelvis_pairs = [_Pair(label, "landmark", src, tgt) for label, src, tgt in spines]
    else:  # the orientation of the spines' frame; their positions only reported
        pelvis_pairs = [
            _Pair("ASIS axis (left → right)", "direction", _unit(r_asis - l_asis),
                  ("asis_right", "asis_left")),
            _Pair("PSIS → ASIS", "direction",
                  _unit(0.5 * (r_asis + l_asis) - 0.5 * (r_psis + l_psis)), ("mid_asis", "mid_psis")),
            *[_Pair(label, "report", src, tgt) for label, src, tgt in spines],
        ]
    hip = _joint_centre(g, "pelvis", "hip")
    mid_z = 0.5 * (r_asis[2] + l_asis[2])
    hip_left = hip * np.array([1.0, 1.0, -1.0]) + np.array([0.0, 0.0, 2.0 * mid_z])
    recipes.append(_Recipe(
        "pelvis", "pelvis", ("pelvis",), "right hip centre", hip, "hip_right",
        (hip, hip_left), ("hip_right", "hip_left"), None, "distance between the hip centres",
        [
            _Pair("left hip centre", "joint", hip_left, "hip_left"),
            *pelvis_pairs,
        ],
    ))
    # femur -> thigh
    f_hip = _joint_centre(g, "femur", "hip")
    recipes.append(_Recipe(
        "femur", "thigh", ("femur",), "hip centre", f_hip, "rP",
        (f_hip, np.zeros(3)), ("rP", "rD"), None, "hip centre to mid-epicondyles",
        [
            _Pair("knee centre (mid-epicondyles)", "joint", np.zeros(3), "rD"),
            _Pair("lateral_epicondyle", "landmark", _landmark(g, "femur", "lateral_epicondyle"),
                  "lateral_epicondyle"),
            _Pair("medial_epicondyle", "landmark", _landmark(g, "femur", "medial_epicondyle"),
                  "medial_epicondyle"),
            _Pair("greater_trochanter", "report", _landmark(g, "femur", "greater_trochanter"),
                  "greater_trochanter"),
        ],
    ))
    # patella: hinge point, patellar-ligament origin (apex) and hinge axis
    pf = _joint_centre(g, "patella", "patellofemoral")
    ligament = next((lig for lig in g.ligaments if lig.ligament == "patellar_ligament"), None)
    if ligament is None:
        raise ModelError(f"{g.name}: no patellar_ligament among the ligaments")
    apex = next(np.asarray(p.xyz, dtype=float) for p in ligament.points if p.segment == "patella")
    recipes.append(_Recipe(
        "patella", "patella", ("patella",), "patellofemoral hinge point", pf, "hinge",
        (pf, apex), ("hinge", "rD"), None, "hinge point to patellar-ligament origin",
        [
            _Pair("patellar ligament origin (rD)", "joint", apex, "rD"),
            _Pair("hinge axis", "direction", _joint_axis(g, "patella", "patellofemoral"),
                  ("hinge_axis", "")),
        ],
    ))
    # tibia -> shank: knee centre = femur origin in the tibia frame at the reference pose
    knee = source_origin_in(g, "femur", "tibia")
    recipes.append(_Recipe(
        "tibia", "shank", ("tibia",), "knee centre (mid-epicondyles)", knee, "rP",
        (knee, np.zeros(3)), ("rP", "rD"), None, "knee centre to mid-malleoli",
        [
            _Pair("ankle centre (mid-malleoli)", "joint", np.zeros(3), "rD"),
            _Pair("lateral_malleolus", "landmark", _landmark(g, "tibia", "lateral_malleolus"),
                  "lateral_malleolus", twist=True),
            _Pair("medial_malleolus", "landmark", _landmark(g, "tibia", "medial_malleolus"),
                  "medial_malleolus", twist=True),
            _Pair("fibular_head", "report", _landmark(g, "tibia", "fibular_head"), "fibular_head"),
            _Pair("tibial_tuberosity", "report", _landmark(g, "tibia", "tibial_tuberosity"),
                  "tibial_tuberosity"),
        ],
        twist_axis=(knee, np.zeros(3)), prior="knee",
    ))
    # foot (and talus) -> foot: ankle centre = tibia origin (mid-malleoli) in the foot frame
    ankle = source_origin_in(g, "tibia", "foot")
    first = _landmark(g, "foot", "first_metatarsal_contact")
    fifth = _landmark(g, "foot", "fifth_metatarsal_contact")
    second = _landmark(g, "foot", "second_metatarsal_contact")
    heel = _landmark(g, "foot", "heel_contact")
    mid = 0.5 * (first + fifth)
    recipes.append(_Recipe(
        "foot", "foot", ("foot", "talus"), "ankle centre (mid-malleoli)", ankle, "rP",
        (ankle, mid), ("rP", "rD"), (_unit(mid - heel), ("rD", "calcaneus")),
        "distance from the ankle centre to the metatarsal heads along the heel → metatarsal "
        "heads direction",
        [
            _Pair("heel to metatarsal heads", "direction", _unit(mid - heel), ("rD", "calcaneus")),
            _Pair("first to fifth metatarsal head", "direction", _unit(fifth - first),
                  ("fifth_metatarsal_head", "first_metatarsal_head")),
            # Without metatarsal-head markers (the Grand Challenge toolbox files), the
            # foot's w is that direction by the toolbox's definition (METHOD.md §2).
            _Pair("first to fifth metatarsal head ↔ foot w", "direction", _unit(fifth - first),
                  ("axis_w", ""), unless="fifth_metatarsal_head"),
            _Pair("metatarsal heads (rD) / plantar contacts", "report", mid, "rD"),
            _Pair("calcaneus / heel contact", "report", heel, "calcaneus"),
            _Pair("first_metatarsal_head / contact", "report", first, "first_metatarsal_head"),
            _Pair("second_metatarsal_head / contact", "report", second, "second_metatarsal_head"),
            _Pair("fifth_metatarsal_head / contact", "report", fifth, "fifth_metatarsal_head"),
        ],
    ))
    return recipes


def _delp_recipes(g: MuscleGeometry, pelvis_fit: PelvisFit = "directions") -> list[_Recipe]:
    hip = _joint_centre(g, "pelvis", "hip")
    hip_left = _joint_centre(g, "pelvis", "hip_left")
    knee = source_origin_in(g, "tibia_r", "femur_r")
    ankle = source_origin_in(g, "talus_r", "tibia_r")
    mtp = source_origin_in(g, "toes_r", "talus_r")
    return [
        _Recipe(
            "pelvis", "pelvis", ("pelvis",), "right hip centre", hip, "hip_right",
            (hip, hip_left), ("hip_right", "hip_left"), None, "distance between the hip centres",
            [
                _Pair("left hip centre", "joint", hip_left, "hip_left"),
                _Pair("frame origin / mid_asis", "report", np.zeros(3), "mid_asis"),
            ],
        ),
        _Recipe(
            "femur_r", "thigh", ("femur_r",), "hip centre", np.zeros(3), "rP",
            (np.zeros(3), knee), ("rP", "rD"), None, "hip centre to knee centre",
            [_Pair("knee centre", "joint", knee, "rD")],
        ),
        _Recipe(
            "tibia_r", "shank", ("tibia_r",), "knee centre", np.zeros(3), "rP",
            (np.zeros(3), ankle), ("rP", "rD"), None, "knee centre to ankle centre",
            [_Pair("ankle centre", "joint", ankle, "rD")], prior="knee",
            twist_axis=(np.zeros(3), ankle), prior_twist=True,
        ),
        _Recipe(
            "talus_r", "foot", ("talus_r", "calcn_r", "toes_r"), "ankle centre", np.zeros(3), "rP",
            (np.zeros(3), mtp), ("rP", "rD"), (np.array([1.0, 0.0, 0.0]), ("axis_x", "")),
            "anterior (X) distance from the ankle to the metatarsophalangeal joint",
            [_Pair("metatarsophalangeal joint / metatarsal heads (rD)", "report", mtp, "rD")],
            prior="ankle",
        ),
    ]


_RECIPES = {"tlem2": _tlem_recipes, "delp1990": _delp_recipes}


def _unit(x: NDArray[np.float64]) -> NDArray[np.float64]:
    norm = float(np.linalg.norm(x))
    if norm <= 1e-12:
        raise ModelError("registration: a direction between coincident points")
    return x / norm


def _rotate_about(x: NDArray[np.float64], axis: NDArray[np.float64],
                  angle: ArrayLike) -> NDArray[np.float64]:
    """Rodrigues rotation of vectors ``x (..., 3)`` about the unit ``axis`` by ``angle``
    (rad, broadcast against ``x[..., 0]``)."""
    angle = np.asarray(angle, dtype=float)[..., None]
    cos, sin = np.cos(angle), np.sin(angle)
    along = (x @ axis)[..., None] * axis
    return x * cos + np.cross(axis, x) * sin + along * (1.0 - cos)


def _rotation_fit(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation R maximising tr(Rᵀ M) (proper, det = +1)."""
    u, _, vt = np.linalg.svd(matrix)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _fit(recipe: _Recipe, geometry: MuscleGeometry, targets: Mapping[str, NDArray[np.float64]],
         joint_weight: float, prior_m2: float, prior: NDArray[np.float64]) -> BoneRegistration:
    seg = recipe.model_segment
    what = f"{geometry.name} {recipe.host} → {seg}"
    for name in (recipe.anchor_target, *recipe.scale_target):
        if name not in targets:
            raise ModelError(f"registration {what}: the subject has no {name!r} on the {seg}")
    a_src = recipe.anchor_source
    a_tgt = targets[recipe.anchor_target]
    s0, s1 = recipe.scale_source
    t0, t1 = (targets[n] for n in recipe.scale_target)
    if recipe.scale_axis is None:
        src_len, tgt_len = np.linalg.norm(s1 - s0), np.linalg.norm(t1 - t0)
    else:  # distances along the same anatomical direction in both
        src_dir, (head, tail) = recipe.scale_axis
        if head not in targets or (tail and tail not in targets):
            raise ModelError(f"registration {what}: the subject has no {head!r}/{tail!r} on the {seg}")
        tgt_dir = _unit(targets[head] - (targets[tail] if tail else 0.0))
        src_len, tgt_len = abs((s1 - s0) @ src_dir), abs((t1 - t0) @ tgt_dir)
    if not (src_len > 1e-6 and tgt_len > 1e-6):
        raise ModelError(f"registration {what}: zero length for the scale ({recipe.scale_label})")
    scale = float(tgt_len / src_len)

    used: list[tuple[_Pair, NDArray[np.float64], float]] = []
    matrix = prior_m2 * prior
    for pair in recipe.pairs:
        if pair.unless and pair.unless in targets:
            continue
        if pair.kind == "direction":
            head, tail = pair.target  # type: ignore[misc]
            if head not in targets or (tail and tail not in targets):
                continue
            target = targets[head] - (targets[tail] if tail else 0.0)
            target = _unit(target)
            weight = float(pair.weight)
            matrix += weight * _DIRECTION_LEVER_M**2 * np.outer(target, pair.source)
        else:
            name = pair.target
            if name not in targets:  # type: ignore[operator]
                continue
            if name == "mid_psis" and "psis_right" in targets and "psis_left" in targets:
                continue  # both spines are fitted individually
            target = targets[name]  # type: ignore[index]
            weight = {"joint": joint_weight, "landmark": float(pair.weight), "report": 0.0}[pair.kind]
            matrix += weight * np.outer(target - a_tgt, scale * (pair.source - a_src))
        used.append((pair, target, weight))
        if pair.twist:
            matrix -= weight * np.outer(target - a_tgt, scale * (pair.source - a_src))
    rotation = _rotation_fit(matrix)
    translation = a_tgt - scale * rotation @ a_src
    twist: dict[str, Any] = {}
    if recipe.twist_axis is not None:
        twist = (_prior_twist(recipe, prior) if recipe.prior_twist
                 else _twist_fit(recipe, used, scale, rotation, translation))

    hosted = {name: source_origin_in(geometry, name, recipe.host) for name in recipe.hosted}
    for value in hosted.values():
        value.setflags(write=False)
    rotation.setflags(write=False)
    translation.setflags(write=False)
    bone = BoneRegistration(
        host=recipe.host, model_segment=seg, hosted=hosted, scale=scale, rotation=rotation,
        translation=translation, anchor=recipe.anchor_label, scale_from=recipe.scale_label,
        correspondences=(), **twist,
    )
    correspondences = []
    for pair, target, weight in used:
        if pair.kind == "direction":
            moved = bone.directions_to_scs(pair.source)
            residual = float(np.arccos(np.clip(moved @ target, -1.0, 1.0)))
        else:
            residual = float(np.linalg.norm(bone.to_scs(pair.source) - target))
        correspondences.append(Correspondence(pair.label, pair.kind, weight, pair.source.copy(),
                                              np.asarray(target, dtype=float).copy(), residual))
    return replace(bone, correspondences=tuple(correspondences))


def _twist_fit(recipe: _Recipe, used: list[tuple[_Pair, NDArray[np.float64], float]],
               scale: float, rotation: NDArray[np.float64],
               translation: NDArray[np.float64]) -> dict[str, Any]:
    """Twist about the source long axis that best aligns the ``twist`` landmarks."""
    assert recipe.twist_axis is not None
    origin, distal = recipe.twist_axis
    length = float(np.linalg.norm(distal - origin))
    axis = (distal - origin) / length
    num = den = 0.0
    heights = []
    for pair, target, weight in used:
        if not pair.twist or weight == 0.0:
            continue
        # target back in the (untwisted) source frame
        back = rotation.T @ (target - translation) / scale
        v, w = pair.source - origin, back - origin
        v_perp, w_perp = v - (v @ axis) * axis, w - (w @ axis) * axis
        num += weight * float(np.cross(v_perp, w_perp) @ axis)
        den += weight * float(v_perp @ w_perp)
        heights.append(float(np.clip((v @ axis) / length, 0.0, 1.0)))
    if not heights or max(heights) <= 0.0:
        return {}
    angle = float(np.arctan2(num, den)) / float(np.mean(heights))
    return {"twist_rad": angle, "twist_origin": origin.copy(), "twist_axis": axis,
            "twist_length_m": length}


def _prior_twist(recipe: _Recipe, prior: NDArray[np.float64]) -> dict[str, Any]:
    """Twist about the source long axis that brings the distal end of a bone rotated by
    ``prior`` back to the model segment's SCS (Delp tibia: the knee alignment's axial
    rotation). The angle ``t`` maximises ``tr(prior·Rot(axis, t))``; none for an
    identity prior."""
    assert recipe.twist_axis is not None
    origin, distal = recipe.twist_axis
    length = float(np.linalg.norm(distal - origin))
    axis = (distal - origin) / length
    skew = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    angle = float(np.arctan2(np.trace(prior @ skew), np.trace(prior) - axis @ prior @ axis))
    if angle == 0.0:
        return {}
    return {"twist_rad": angle, "twist_origin": origin.copy(), "twist_axis": axis,
            "twist_length_m": length}


def register_geometry(
    subject: SubjectModel,
    geometry: MuscleGeometry,
    *,
    joint_weight: float = 100.0,
    rotation_prior_m2: float = 1e-4,
    pelvis_fit: PelvisFit = "directions",
) -> GeometryRegistration:
    """Register every source bone of ``geometry`` onto the subject's segments.

    Parameters
    ----------
    subject
        The subject model (its segments' ``B``, its hip centre, its landmark markers).
    geometry
        ``load_geometry("tlem2")`` or ``load_geometry("delp1990")``.
    joint_weight
        Weight of the fitted joint centres relative to a landmark (dimensionless).
    rotation_prior_m2
        Weight of the prior towards the source axes, m² (1e-4 ≈ one landmark 14 mm from
        the anchor): only decides rotations that no correspondence constrains.
    pelvis_fit
        ``"directions"`` (default): the TLEM pelvis is turned about the subject's right
        hip centre so that its ASIS axis and its PSIS → ASIS direction match the
        subject's (the pelvic frame of the markers); the spines' positions are reported.
        ``"points"``: least squares on the spines' positions about the hip centre. When
        the subject's hip centre sits elsewhere relative to the spines than TLEM's
        acetabulum (hip-centre regressions differ by 2–4 cm), ``"points"`` tilts the
        whole TLEM pelvis about the hip (9–16° posteriorly on the example and Grand
        Challenge files) and turns the hip flexors' origins behind the hip: see
        docs/in_vivo.md, "Hip flexors on GC1".

    Returns
    -------
    GeometryRegistration

    Raises
    ------
    ModelError
        For a geometry without a registration recipe, a source bone that moves with no
        model segment, or a subject without the needed points.
    """
    recipe_fn = _RECIPES.get(geometry.name)
    if recipe_fn is None:
        raise ModelError(
            f"no registration recipe for geometry {geometry.name!r}; known: {', '.join(_RECIPES)}"
        )
    if not (joint_weight > 0 and rotation_prior_m2 >= 0):
        raise ModelError("registration: joint_weight must be > 0 and rotation_prior_m2 >= 0")
    if pelvis_fit not in ("directions", "points"):
        raise ModelError(f"registration: pelvis_fit must be 'directions' or 'points', not {pelvis_fit!r}")
    targets = subject_targets(subject)
    bones: dict[str, BoneRegistration] = {}
    host_of: dict[str, str] = {}
    for recipe in recipe_fn(geometry, pelvis_fit):
        prior = (np.asarray(subject.model.alignment[recipe.prior], dtype=float).T
                 if recipe.prior else np.eye(3))
        bone = _fit(recipe, geometry, targets[recipe.model_segment], joint_weight,
                    rotation_prior_m2, prior)
        bones[recipe.host] = bone
        for name in recipe.hosted:
            if geometry.segments[name].model_segment != recipe.model_segment:
                raise ModelError(
                    f"{geometry.name}: source segment {name!r} moves with "
                    f"{geometry.segments[name].model_segment}, not {recipe.model_segment}"
                )
            host_of[name] = recipe.host
    missing = sorted(set(geometry.segments) - set(host_of))
    if missing:
        raise ModelError(f"{geometry.name}: source segments {missing} have no registration")
    notes: list[str] = []
    if geometry.name == "delp1990":
        notes.append("Delp 1990 has no bony landmarks: rotations are the source axes "
                     "(identity prior, or the joint alignments; the tibia twisted by the knee "
                     "alignment's axial rotation); only joint centres are fitted.")
        notes.append("Delp 1990 has no patella: the quadriceps are re-routed to the model's "
                     "patella (see musclecontrib.model.muscles).")
    if geometry.name == "tlem2":
        notes.append("TLEM talus carries no muscle point; it is placed with the foot.")
    b_inv = {name: np.asarray(g.B_inv, dtype=float) for name, g in subject.model.segments.items()}
    return GeometryRegistration(
        geometry_name=geometry.name,
        subject_source=subject.source,
        bones=bones,
        segment_host=host_of,
        segment_geometry_B_inv=b_inv,
        notes=tuple(notes),
    )


def talocrural_offset(subject: SubjectModel, geometry: MuscleGeometry) -> NDArray[np.float64]:
    """Translation of the ankle mechanism onto the geometry's talocrural centre, m.

    The source tibia is registered on the subject's shank (:func:`register_geometry`; the
    registration does not depend on the ankle points) and its ``talocrural`` joint centre
    (TLEM 2.0) expressed in the shank SCS from ``rD_shank``; the returned translation
    moves the model's ankle centre there: the parallel ankle's sphere centre
    (:attr:`~musclecontrib.model.joints.JointParameters.shank_sphere_centre`), or the
    universal ankle's centre (``rD_shank``). Apply it with
    :func:`musclecontrib.model.subject.with_ankle_offset`.

    Raises
    ------
    ModelError
        When the geometry's tibia has no talocrural centre (Delp 1990 has none).
    """
    tibia = geometry.segments.get("tibia")
    if tibia is None or "talocrural" not in tibia.joint_centres:
        raise ModelError(f"{geometry.name}: no tibia with a talocrural joint centre (TLEM 2.0 has one)")
    bone = register_geometry(subject, geometry).bones["tibia"]
    centre = bone.to_scs(bone.untwisted(np.asarray(tibia.joint_centres["talocrural"], dtype=float)))
    shank = subject.model.segments["shank"]
    from_distal = centre + np.asarray(shank.B, dtype=float)[:, 1]  # rD_shank is n = (0, −1, 0)
    model = subject.model
    current = (np.asarray(model.parameters.shank_sphere_centre, dtype=float) if model.ankle == "parallel"
               else np.zeros(3))
    return from_distal - current - np.asarray(model.parameters.ankle_points_offset_m, dtype=float)
