"""The constraint rows of the joints (METHOD.md §3), written on the constraint builder:
rigid bodies, the spherical hip, the tibiofemoral parallel mechanism, the
patellofemoral hinge and tendon, and the parallel or universal ankle.

Each row's scale and sign make its multiplier the named force (the conventions are
:mod:`musclecontrib.model.joints`'s module docstring); the constants come from
:class:`~musclecontrib.model.joint_parameters.JointParameters`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.constraints import ConstraintBuilder, ConstraintRow, LinearExpr, dot_form
from musclecontrib.model.contact_trajectories import add_polynomial_contact_rows
from musclecontrib.model.joint_parameters import AnkleModel, JointParameters
from musclecontrib.model.segments import (
    DYNAMIC_SEGMENTS,
    RIGID_ROW_SUFFIXES,
    Origin,
    SegmentGeometry,
    direction_matrix,
    direction_n_from_scs,
    interpolation_matrix,
    n_from_scs,
    segment_slice,
)

_AXES = ("x", "y", "z")


def _perpendicular_pair(axis: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Two unit vectors orthogonal to ``axis`` and to each other (right-handed with it)."""
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, axis)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


class LimbExpressions:
    """Affine expressions of segment-fixed points and directions for the builder."""

    def __init__(self, builder: ConstraintBuilder, segments: Mapping[str, SegmentGeometry]) -> None:
        self.b = builder
        self.seg = segments

    def _block(self, segment: str, coefficients: NDArray[np.float64]) -> LinearExpr:
        if segment == "pelvis":
            return self.b.prescribed(0, coefficients)
        return self.b.free(segment_slice(segment).start, coefficients)

    def point_n(self, segment: str, n: ArrayLike) -> LinearExpr:
        return self._block(segment, interpolation_matrix(n))

    def direction_n(self, segment: str, n: ArrayLike) -> LinearExpr:
        return self._block(segment, direction_matrix(n))

    def point(self, segment: str, s: ArrayLike, origin: Origin = "proximal") -> LinearExpr:
        return self.point_n(segment, n_from_scs(self.seg[segment], s, origin))

    def direction(self, segment: str, d: ArrayLike) -> LinearExpr:
        return self.direction_n(segment, direction_n_from_scs(self.seg[segment], d))

    def axis(self, segment: str, k: int) -> LinearExpr:
        return self.direction(segment, np.eye(3)[k])

    def u(self, segment: str) -> LinearExpr:
        return self.direction_n(segment, (1.0, 0.0, 0.0))

    def v(self, segment: str) -> LinearExpr:
        return self.direction_n(segment, (0.0, 1.0, 0.0))

    def w(self, segment: str) -> LinearExpr:
        return self.direction_n(segment, (0.0, 0.0, 1.0))


def _rigid_rows(ex: LimbExpressions, segment: str) -> None:
    g = ex.seg[segment]
    L = g.length_m
    u, v, w = ex.u(segment), ex.v(segment), ex.w(segment)
    pairs = {
        "uu": (u, u, -1.0),
        "uv": (u, v, -L * np.cos(g.gamma_rad)),
        "uw": (u, w, -np.cos(g.beta_rad)),
        "vv": (v, v, -(L**2)),
        "vw": (v, w, -L * np.cos(g.alpha_rad)),
        "ww": (w, w, -1.0),
    }
    for suffix in RIGID_ROW_SUFFIXES:
        a, b, const = pairs[suffix]
        name = f"{segment}.rigid.{suffix}"
        if suffix == "vv":
            row = ConstraintRow(
                name,
                "rigid_body",
                "bone",
                (segment,),
                f"{segment} bone force along rP − rD (N): positive = compression, negative = traction",
                "N",
            )
            ex.b.add(row, dot_form(a, b), const, scale=1.0 / (2.0 * L))
        else:
            row = ConstraintRow(
                name,
                "rigid_body",
                "rigid",
                (segment,),
                f"{segment} rigid-body multiplier ({suffix}), no force scale",
                "-",
            )
            ex.b.add(row, dot_form(a, b), const)


def _point_rows(
    ex: LimbExpressions,
    prefix: str,
    joint: str,
    kind: str,
    frame: str,
    proximal: LinearExpr,
    distal: LinearExpr,
    segments: tuple[str, ...],
    who: str,
) -> None:
    """Three rows ``X_k·(r_proximal − r_distal)``: λ = force of the distal on the proximal
    segment, components in ``frame``'s SCS."""
    diff = proximal - distal
    for k, c in enumerate(_AXES):
        row = ConstraintRow(
            f"{prefix}.{c}",
            joint,
            kind,
            segments,
            f"{c.upper()} component (N) of the force of {who}, {frame} SCS",
            "N",
            frame,
            c,
        )
        ex.b.add(row, dot_form(ex.axis(frame, k), diff))


def _distance_row(ex: LimbExpressions, row: ConstraintRow, a: LinearExpr, b: LinearExpr, length_m: float) -> None:
    """``φ = −(|a − b|² − d²)/(2d)``: λ = tension (N)."""
    d = a - b
    ex.b.add(row, dot_form(d, d), -(length_m**2), scale=-1.0 / (2.0 * length_m))


def _ligament(
    ex: LimbExpressions,
    name: str,
    joint: str,
    kind: str,
    seg_a: str,
    a: LinearExpr,
    seg_b: str,
    b: LinearExpr,
    length_m: float,
    label: str,
) -> None:
    row = ConstraintRow(
        name,
        joint,
        kind,
        (seg_a, seg_b),
        f"{label} tension (N), ≥ 0 when it pulls its insertions together (isometric, length {length_m * 1e3:.2f} mm)",
        "N",
    )
    _distance_row(ex, row, a, b, length_m)


def _hip_rows(ex: LimbExpressions, hip_centre_n: NDArray[np.float64]) -> None:
    hip = ex.point_n("pelvis", hip_centre_n)
    _point_rows(
        ex,
        "hip.contact",
        "hip",
        "spherical",
        "thigh",
        hip,
        ex.point_n("thigh", (0.0, 0.0, 0.0)),
        ("pelvis", "thigh"),
        "the femur on the pelvis (compression: Y > 0)",
    )


def _knee_rows(ex: LimbExpressions, p: JointParameters, knee: NDArray[np.float64]) -> None:
    normal = ex.direction("shank", knee.T @ np.array([0.0, 1.0, 0.0]))
    # (side, femoral condyle, tibial contact, sphere radius) of each fixed-sphere contact
    fixed: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float], float], ...] = (
        ("medial", p.femur_medial_condyle, p.tibia_medial_contact, p.medial_radius_m),
        ("lateral", p.femur_lateral_condyle, p.tibia_lateral_contact, p.lateral_radius_m),
    )
    if p.tibiofemoral_polynomials is not None:
        add_polynomial_contact_rows(ex, p.tibiofemoral_polynomials, knee)
        fixed = ()
    for side, condyle, contact, radius in fixed:
        diff = ex.point("thigh", condyle, "distal") - ex.point("shank", knee.T @ np.asarray(contact), "proximal")
        row = ConstraintRow(
            f"knee.{side}_contact",
            "knee",
            "contact",
            ("thigh", "shank"),
            f"tibiofemoral {side} contact force (N) along the tibial plateau "
            f"normal, ≥ 0 in compression (sphere radius {radius * 1e3:.2f} mm)",
            "N",
            "shank",
            "y",
        )
        # φ = d·n − (R/2)(n·n + 1): equal to d·n − R on the manifold (n·n = 1), and its
        # gradient in n is d − R·n, so that the force acts at the contact point without a
        # spurious component along the normal's own length (which would load the bone row)
        ex.b.add(row, dot_form(diff, normal) - 0.5 * radius * dot_form(normal, normal), -0.5 * radius)
    for lig, fem, tib, length in (
        ("acl", p.femur_acl, p.tibia_acl, p.acl_length_m),
        ("pcl", p.femur_pcl, p.tibia_pcl, p.pcl_length_m),
        ("mcl", p.femur_mcl, p.tibia_mcl, p.mcl_length_m),
    ):
        _ligament(
            ex,
            f"knee.{lig}",
            "knee",
            "ligament",
            "thigh",
            ex.point("thigh", fem, "distal"),
            "shank",
            ex.point("shank", knee.T @ np.asarray(tib), "proximal"),
            length,
            lig.upper(),
        )


def _patellofemoral_rows(ex: LimbExpressions, p: JointParameters, knee: NDArray[np.float64]) -> None:
    femur_point = ex.point("thigh", p.femur_hinge, "distal")
    patella_point = ex.point("patella", p.patella_hinge, "proximal")
    _point_rows(
        ex,
        "patellofemoral.hinge",
        "patellofemoral",
        "hinge_point",
        "patella",
        femur_point,
        patella_point,
        ("thigh", "patella"),
        "the patella on the femur (compression: X < 0)",
    )
    patella_axis = ex.direction("patella", p.patella_axis)
    for j, e in enumerate(_perpendicular_pair(p.femur_axis), start=1):
        row = ConstraintRow(
            f"patellofemoral.axis.{j}",
            "patellofemoral",
            "hinge_axis",
            ("thigh", "patella"),
            "hinge-axis alignment moment (N·m), not a force of interest",
            "N·m",
        )
        ex.b.add(row, dot_form(patella_axis, ex.direction("thigh", e)))
    _ligament(
        ex,
        "patellar_tendon",
        "patellofemoral",
        "tendon",
        "patella",
        ex.point_n("patella", (0.0, -1.0, 0.0)),
        "shank",
        ex.point("shank", knee.T @ np.asarray(p.tibia_tendon), "proximal"),
        p.patellar_tendon_length_m,
        "patellar tendon",
    )


def _ankle_rows(
    ex: LimbExpressions, p: JointParameters, ankle: AnkleModel, universal_angle_rad: float, foot: NDArray[np.float64]
) -> None:
    who = "the foot (talus) on the tibia (compression: Y > 0)"
    t = np.asarray(p.ankle_points_offset_m, dtype=float)

    def shank_point(s: Sequence[float]) -> LinearExpr:
        return ex.point("shank", np.asarray(s) + t, "distal")

    def foot_point(s: Sequence[float]) -> LinearExpr:
        return ex.point("foot", foot.T @ (np.asarray(s) + t), "proximal")

    if ankle == "parallel":
        _point_rows(
            ex,
            "ankle.contact",
            "ankle",
            "spherical",
            "foot",
            shank_point(p.shank_sphere_centre),
            foot_point(p.foot_sphere_centre),
            ("shank", "foot"),
            who,
        )
        _ligament(
            ex,
            "ankle.tical",
            "ankle",
            "ligament",
            "foot",
            foot_point(p.foot_tical),
            "shank",
            shank_point(p.shank_tical),
            p.tical_length_m,
            "tibio-calcaneal ligament",
        )
        _ligament(
            ex,
            "ankle.cafil",
            "ankle",
            "ligament",
            "foot",
            foot_point(p.foot_cafil),
            "shank",
            shank_point(p.shank_cafil),
            p.cafil_length_m,
            "calcaneo-fibular ligament",
        )
    elif ankle == "universal":
        _point_rows(
            ex,
            "ankle.contact",
            "ankle",
            "spherical",
            "foot",
            shank_point((0.0, 0.0, 0.0)),
            foot_point((0.0, 0.0, 0.0)),
            ("shank", "foot"),
            who,
        )
        row = ConstraintRow(
            "ankle.universal",
            "ankle",
            "angle",
            ("shank", "foot"),
            f"universal-joint moment (N·m) keeping ∠(w_shank, u_foot) = {np.degrees(universal_angle_rad):.2f}°",
            "N·m",
        )
        ex.b.add(row, dot_form(ex.w("shank"), ex.u("foot")), -np.cos(universal_angle_rad))
    else:
        raise ModelError(f"unknown ankle model {ankle!r}; expected 'parallel' or 'universal'")


def add_limb_rows(
    ex: LimbExpressions,
    hip_centre_n: NDArray[np.float64],
    parameters: JointParameters,
    ankle: AnkleModel,
    universal_angle_rad: float,
    alignment: Mapping[str, NDArray[np.float64]],
) -> None:
    """Write every row of the limb on ``ex``'s builder: the rigid-body rows of each
    dynamic segment, then the hip, knee, patellofemoral and ankle rows (this order is
    the model's row order)."""
    for seg in DYNAMIC_SEGMENTS:
        _rigid_rows(ex, seg)
    _hip_rows(ex, hip_centre_n)
    _knee_rows(ex, parameters, alignment["knee"])
    _patellofemoral_rows(ex, parameters, alignment["knee"])
    _ankle_rows(ex, parameters, ankle, universal_angle_rad, alignment["ankle"])
