"""The patellofemoral mechanism on TLEM 2.0's patella and patellar ligament (option ``tlem2``).

Part of :mod:`musclecontrib.model.registration`. METHOD.md §3 gives the patellofemoral
mechanism of Sancisi & Parenti-Castelli (2011) [S11]: a hinge between femur and patella
and an isometric patellar tendon (0 DoF, 6 constraints), with constants fitted by S11 on
one specimen. Its tendon's tibial point lies inside the proximal tibia (22 mm posterior
and 21 mm proximal of TLEM 2.0's patellar-ligament insertion on the paper's subject,
docs/paper_gaps.md). :func:`tlem_patellofemoral` re-derives the whole mechanism on the
TLEM 2.0 geometry registered on the subject, keeping its structure (hinge point 3 rows,
hinge axis 2 rows, tendon 1 row):

- **the patella** is TLEM 2.0's, placed where TLEM puts it relative to the femur at its
  reference pose (A6: all frames parallel, patellofemoral centres coincident), carried
  onto the thigh SCS by the femur's registration (:func:`register_geometry`). The model
  patella's SCS is, at the reference pose, parallel to the thigh SCS, with ``rD`` at
  TLEM's patellar-ligament origin (A4) and ``rP`` at ``L = 21 mm`` proximal of it (the
  segment's length and point mass stay METHOD.md's);
- **the tendon** runs from ``rD_patella`` to TLEM's patellar-ligament insertion on the
  tibial tuberosity (A4), registered on the shank; its length is their distance at the
  model's reference pose (the pose where METHOD.md's knee constants hold: thigh and shank
  SCS aligned through the knee alignment, ``rD_thigh = rP_shank``);
- **the hinge axis** is TLEM's patellofemoral axis (A6, the same in femur and patella),
  registered through the femur;
- **the hinge point** is the one free choice. ``"tlem2_a6"`` puts it at TLEM's own
  patellofemoral centre (A6). With the model's knee that mechanism makes the patella
  turn faster than the tibia (on gait2.mat 110° of patellar flexion for 90° of knee
  flexion; the hinge is 8 mm from TLEM's knee axis, so the patella, tendon and tibia move
  nearly as one body), which no measured patellar motion does. ``"tlem2"`` (the default
  of this function) fits the point instead, in the plane normal to the axis (2 unknowns),
  by least squares on the patella's flexion relative to the femur over knee flexion
  0–90° (5° steps, the model's own tibiofemoral motion at otherwise neutral angles): the
  target is the path of METHOD.md's own mechanism on the same subject, i.e. S11's
  mechanism, which S11 fitted to the patellar motion measured on their specimen. The
  fitted point is not TLEM's centre; the registration then anchors TLEM's patella at
  TLEM's centre (:attr:`JointParameters.patella_source_centre`), not at the hinge.

All 6 constraints hold at the reference pose by construction (hinge points coincident,
axes equal, tendon at its length) and the tendon is isometric over any motion (it is a
constraint). Units: m and rad inside; the summaries give mm and degrees. Points of the
femur side are in the thigh SCS from ``rD_thigh``, of the patella in its SCS from
``rP_patella``, of the tibia in the shank SCS from ``rP_shank`` at the joint reference
frame (the model applies the knee alignment ``Aᵀ`` to the tibial constants).
docs/patellofemoral_tlem2.md gives the derivation and the measurements.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry import MuscleGeometry
from musclecontrib.model.joints import JointParameters, LowerLimbModel, Patellofemoral
from musclecontrib.model.poses import pose_at_angles
from musclecontrib.model.registration.fit import register_geometry
from musclecontrib.model.registration.points import _unit, source_origin_in
from musclecontrib.model.segments import scs_axes, segment_slice
from musclecontrib.model.subject import SubjectModel

__all__ = ["PatellofemoralFit", "patella_flexion", "tlem_patellofemoral"]

#: Knee flexion angles of the fit, degrees (0–90° in 5° steps: gait reaches ≈ 65°).
FIT_FLEXION_DEG: tuple[float, ...] = tuple(float(a) for a in range(0, 91, 5))


@dataclass(frozen=True)
class PatellofemoralFit:
    """A patellofemoral mechanism derived on a source geometry, with its fit.

    Attributes
    ----------
    choice
        ``"tlem2"`` (hinge point fitted) or ``"tlem2_a6"`` (TLEM's centre).
    parameters
        The joint constants with the new patellofemoral ones (other fields unchanged).
    source_centre_m
        ``(3,)`` the source's patellofemoral centre registered, thigh SCS from ``rD``, m.
    hinge_m
        ``(3,)`` the mechanism's hinge point, thigh SCS from ``rD``, m.
    flexion_deg
        Knee flexion angles of the fit, degrees.
    target_deg, path_deg
        Patellar flexion relative to the femur about the hinge axis (change from the
        first angle, negative = flexing, degrees): METHOD.md's mechanism (the target) and
        the derived one, at :attr:`flexion_deg`.
    """

    choice: str
    parameters: JointParameters
    source_centre_m: NDArray[np.float64]
    hinge_m: NDArray[np.float64]
    flexion_deg: NDArray[np.float64]
    target_deg: NDArray[np.float64]
    path_deg: NDArray[np.float64]

    @property
    def rms_deg(self) -> float:
        """RMS difference between the derived and the target patellar paths, degrees."""
        return float(np.sqrt(np.mean((self.path_deg - self.target_deg) ** 2)))

    def summary(self) -> dict[str, Any]:
        """JSON-ready description (mm, degrees)."""
        p = self.parameters
        return {
            "patellofemoral": self.choice,
            "hinge_femur_mm": [round(1e3 * v, 2) for v in p.femur_hinge],
            "hinge_from_source_centre_mm": round(float(1e3 * np.linalg.norm(self.hinge_m - self.source_centre_m)), 2),
            "hinge_patella_mm": [round(1e3 * v, 2) for v in p.patella_hinge],
            "axis_nu_delta_rad": [round(v, 4) for v in p.femur_axis_nu_delta_rad],
            "tibia_tendon_mm": [round(1e3 * v, 2) for v in p.tibia_tendon],
            "tendon_length_mm": round(1e3 * p.patellar_tendon_length_m, 2),
            "path_rms_deg": round(self.rms_deg, 3),
            "flexion_deg": [round(float(a), 1) for a in self.flexion_deg],
            "patella_flexion_deg": [round(float(a), 2) for a in self.path_deg],
            "target_patella_flexion_deg": [round(float(a), 2) for a in self.target_deg],
        }


def _axis_angles(axis: NDArray[np.float64]) -> tuple[float, float]:
    """``(ν, δ)`` with ``axis = (sinν, cosν·sinδ, cosν·cosδ)`` (METHOD.md §3)."""
    a = _unit(axis)
    return float(np.arcsin(a[0])), float(np.arctan2(a[1], a[2]))


def _rotation_angle(rel: NDArray[np.float64], axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed angle about unit ``axis`` of rotations ``rel`` ``(n, 3, 3)``, rad."""
    skew = rel - np.swapaxes(rel, 1, 2)
    vee = 0.5 * np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
    angle: NDArray[np.float64] = np.arctan2(vee @ axis, 0.5 * (np.trace(rel, axis1=1, axis2=2) - 1.0))
    return angle


def patella_flexion(model: LowerLimbModel, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The patella's rotation relative to the femur about the femoral hinge axis, change
    from the first pose, rad (negative = flexing), for configurations ``q`` ``(n, 48)``."""
    rt = scs_axes(q[:, segment_slice("thigh")], model.segments["thigh"])
    rp = scs_axes(q[:, segment_slice("patella")], model.segments["patella"])
    rel = np.swapaxes(rt, 1, 2) @ rp  # patella in thigh SCS
    return _rotation_angle(rel @ rel[0].T, model.parameters.femur_axis)


def _hinge_path(
    hinge: NDArray[np.float64],
    axis: NDArray[np.float64],
    apex: NDArray[np.float64],
    tibia: NDArray[np.float64],
    length: float,
    rt: NDArray[np.float64],
    rs: NDArray[np.float64],
    knee_in_thigh: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Patellar rotation about the hinge (rad, 0 at the reference placement) that keeps the
    tendon at ``length``, per pose; NaN where the length cannot be reached.

    ``hinge``, ``axis``, ``apex``: thigh SCS (from ``rD_thigh``); ``tibia``: shank SCS
    (from ``rP_shank``); ``rt``, ``rs`` ``(n, 3, 3)`` SCS axes; ``knee_in_thigh``
    ``(n, 3)``: ``rP_shank − rD_thigh`` in the thigh SCS. Everything is written in the
    thigh SCS: the tibial point there is ``knee_in_thigh + (rtᵀ rs)·tibia``.
    """
    r = apex - hinge
    r_par = axis * (axis @ r)
    r_perp = r - r_par
    t = knee_in_thigh + np.einsum("nij,j->ni", np.swapaxes(rt, 1, 2) @ rs, tibia)
    c = hinge + r_par - t  # (n, 3)
    a_cos = 2.0 * c @ r_perp
    b_sin = 2.0 * c @ np.cross(axis, r_perp)
    rhs = length**2 - np.sum(c * c, axis=1) - r_perp @ r_perp
    amp = np.hypot(a_cos, b_sin)
    phase = np.arctan2(b_sin, a_cos)
    ratio = rhs / np.where(amp > 0, amp, 1.0)
    spread = np.arccos(np.clip(ratio, -1.0, 1.0))
    roots = np.stack([phase + spread, phase - spread], axis=1)
    roots = (roots + np.pi) % (2.0 * np.pi) - np.pi
    # the branch through the reference placement (angle 0 at the first pose), followed
    # along the poses by continuity
    out = np.empty(len(t))
    previous = 0.0
    for k in range(len(t)):  # a few poses of a setup fit, not frames
        k_roots = previous + (roots[k] - previous + np.pi) % (2.0 * np.pi) - np.pi
        out[k] = previous = k_roots[np.argmin(np.abs(k_roots - previous))]
    return np.where(np.abs(ratio) <= 1.0, out, np.nan)


def tlem_patellofemoral(
    subject: SubjectModel,
    geometry: MuscleGeometry,
    choice: Patellofemoral = "tlem2",
    flexion_deg: tuple[float, ...] = FIT_FLEXION_DEG,
) -> PatellofemoralFit:
    """The patellofemoral mechanism on the source's patella and patellar ligament.

    Parameters
    ----------
    subject
        The subject model, with METHOD.md's patellofemoral constants (the target path is
        its mechanism's; its tibiofemoral mechanism and knee alignment are used as they are).
    geometry
        A source geometry with a patella, a ``patellofemoral`` joint (centre and axis) and
        a ``patellar_ligament`` from the patella to the tibia (TLEM 2.0).
    choice
        ``"tlem2"`` (hinge point fitted, see the module docstring) or ``"tlem2_a6"``.
    flexion_deg
        Knee flexion angles of the fit and of the reported paths, degrees (first 0).

    Returns
    -------
    PatellofemoralFit
        Apply :attr:`PatellofemoralFit.parameters` with
        :func:`musclecontrib.model.subject.with_joint_parameters`.

    Raises
    ------
    ModelError
        The geometry lacks the patella, its joint or ligament, or the fit leaves the
        tendon length unreachable at some angle.
    """
    if choice not in ("tlem2", "tlem2_a6"):
        raise ModelError(f"unknown patellofemoral derivation {choice!r}; expected 'tlem2' or 'tlem2_a6'")
    joint = geometry.joints.get("patellofemoral")
    ligament = [lig for lig in geometry.ligaments if lig.ligament == "patellar_ligament"]
    if joint is None or joint.axis is None or "patella" not in geometry.segments or not ligament:
        raise ModelError(
            f"{geometry.name}: no patella with a patellofemoral joint (centre and axis) and "
            "a patellar_ligament (TLEM 2.0 has them)"
        )
    points = {pt.segment: np.asarray(pt.xyz, dtype=float) for pt in ligament[0].points}
    if set(points) != {"patella", "tibia"}:
        raise ModelError(f"{geometry.name}: the patellar ligament must join the patella and the tibia")
    model = subject.model
    if model.parameters.patella_source_centre is not None:
        raise ModelError("tlem_patellofemoral: the subject's patellofemoral mechanism is already a derived one")
    registration = register_geometry(subject, geometry)
    femur, tibia = registration.bones[joint.parent], registration.bones["tibia"]
    to_rd = np.asarray(model.segments["thigh"].B, dtype=float)[:, 1]  # rP → rD is −B[:, 1]
    centre = femur.to_scs(np.asarray(joint.location_in_parent, dtype=float)) + to_rd
    apex = femur.to_scs(source_origin_in(geometry, "patella", joint.parent) + points["patella"]) + to_rd
    axis = _unit(femur.directions_to_scs(np.asarray(joint.axis, dtype=float)))
    axis = axis if axis[2] >= 0.0 else -axis  # lateral, like METHOD.md's axes
    tib = tibia.to_scs(points["tibia"])  # shank SCS from rP, twisted as the muscles' points are
    align = np.asarray(model.alignment["knee"], dtype=float)
    length = float(np.linalg.norm(align.T @ apex - tib))  # at the reference pose

    angles = np.asarray(flexion_deg, dtype=float)
    q, _ = pose_at_angles(model, {"knee_flexion": np.radians(angles)})
    target = patella_flexion(model, q)
    rt = scs_axes(q[:, segment_slice("thigh")], model.segments["thigh"])
    rs = scs_axes(q[:, segment_slice("shank")], model.segments["shank"])
    knee = np.einsum("nji,nj->ni", rt, q[:, segment_slice("shank")][:, 3:6] - q[:, segment_slice("thigh")][:, 6:9])
    e1 = _unit(np.cross(axis, [0.0, 1.0, 0.0]))
    e2 = np.cross(axis, e1)

    def path(shift: NDArray[np.float64]) -> NDArray[np.float64]:
        hinge = centre + shift[0] * e1 + shift[1] * e2
        turn = _hinge_path(hinge, axis, apex, tib, length, rt, rs, knee)
        relative: NDArray[np.float64] = turn - turn[0]
        return relative

    shift = np.zeros(2)
    if choice == "tlem2":
        from scipy.optimize import least_squares  # here: scipy.optimize is slow to import

        def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
            r = path(x) - target
            return np.where(np.isfinite(r), r, np.pi)  # an unreachable length costs a half turn

        # the cost has one valley; a few starts 30 mm apart keep the fit off its edges
        starts = [np.zeros(2)] + [0.03 * np.array([np.cos(a), np.sin(a)]) for a in np.arange(8) * np.pi / 4]
        fits = [least_squares(residual, x0, x_scale=0.01, xtol=1e-12, ftol=1e-12) for x0 in starts]
        shift = min(fits, key=lambda f: f.cost).x
    hinge = centre + shift[0] * e1 + shift[1] * e2
    final = path(shift)
    if not np.all(np.isfinite(final)):
        bad = angles[~np.isfinite(final)]
        raise ModelError(
            f"patellofemoral {choice}: the tendon length cannot be kept at knee flexion "
            f"{', '.join(f'{a:.0f}' for a in bad)}°"
        )
    patella_length = model.segments["patella"].length_m
    to_patella = np.array([0.0, -patella_length, 0.0]) - apex  # thigh SCS from rD → patella SCS from rP
    params = replace(
        model.parameters,
        femur_hinge=_triple(hinge),
        patella_hinge=_triple(hinge + to_patella),
        femur_axis_nu_delta_rad=_axis_angles(axis),
        patella_axis_nu_delta_rad=_axis_angles(axis),
        tibia_tendon=_triple(align @ tib),
        patellar_tendon_length_m=length,
        patella_source_centre=_triple(centre + to_patella),
    )
    return PatellofemoralFit(choice, params, centre, hinge, angles, np.degrees(target), np.degrees(final))


def _triple(v: NDArray[np.float64]) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])
