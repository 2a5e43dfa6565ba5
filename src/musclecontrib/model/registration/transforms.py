"""The result of a registration: similarity transforms of source bones onto model segments.

Part of :mod:`musclecontrib.model.registration` (its docstring gives the method).
:class:`BoneRegistration` is the transform ``s = k · R · p + t`` of one host source bone
(with the optional twist about its long axis), :class:`Correspondence` one matched
point or direction with its residual, :class:`GeometryRegistration` the whole geometry
on one subject. Frames and units: ``p`` in the host source bone's frame (m); ``s`` in
the SCS of the model segment, relative to its ``rP`` (m); n-coordinates
``n = B⁻¹ s`` (dimensionless); residuals in m or rad (mm and degrees in the summaries).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError

__all__ = ["BoneRegistration", "Correspondence", "CorrespondenceKind", "GeometryRegistration"]

CorrespondenceKind = Literal["joint", "landmark", "direction", "report"]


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
        return np.array([c.residual for c in self.correspondences if c.kind in kinds and not c.is_direction])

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


def _rotate_about(x: NDArray[np.float64], axis: NDArray[np.float64], angle: ArrayLike) -> NDArray[np.float64]:
    """Rodrigues rotation of vectors ``x (..., 3)`` about the unit ``axis`` by ``angle``
    (rad, broadcast against ``x[..., 0]``)."""
    angle = np.asarray(angle, dtype=float)[..., None]
    cos, sin = np.cos(angle), np.sin(angle)
    along = (x @ axis)[..., None] * axis
    rotated: NDArray[np.float64] = x * cos + np.cross(axis, x) * sin + along * (1.0 - cos)
    return rotated
