"""The joints' constants (METHOD.md §3) and the choices of mechanism, and the joint
alignment and universal-ankle angle estimated from marker-built segments.

The rows these constants enter are :mod:`musclecontrib.model.joint_rows`'s; the model
that holds them is :class:`musclecontrib.model.joints.LowerLimbModel`.

Reference pose and joint alignment
----------------------------------
The constants of METHOD.md §3 are given at a reference pose where the SCS of the
femur, tibia and foot are aligned, ``rD_thigh = rP_shank`` and ``rD_shank = rP_foot``.
Contact radii and ligament lengths are the distances between the point pairs at that
pose (:class:`JointParameters`). The tibial point of the ankle sphere (not given in
METHOD.md) is, by the same rule, the sphere centre's coordinates at the reference pose:
the same SCS coordinates, in the shank SCS from ``rD_shank``.

Marker-based SCS need not be aligned at the anatomical reference pose: the shank's
``w`` along the malleoli carries the tibial torsion (≈ 20° external rotation of the
shank SCS relative to the femur's at extension on the authors' gait2.mat). An optional
*alignment* absorbs this: ``alignment["knee"] = A`` is the orientation of the shank SCS
relative to the thigh SCS at the reference pose (``R_shank = R_thigh·A``); the tibial
constants of the knee (contact points, plateau normal, ligament and patellar-tendon
insertions) are then ``Aᵀ·s`` in the shank SCS. Likewise ``alignment["ankle"]``
(``R_foot = R_shank·A`` at the reference pose) rotates the foot's ankle constants
(parallel ankle). Identity by default (the METHOD.md constants as they are);
:func:`joint_alignment_from_q` estimates one from a trial or static pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.contact_trajectories import TibiofemoralPolynomials
from musclecontrib.model.segments import SegmentGeometry, U, W, scs_axes

AnkleModel = Literal["parallel", "universal"]
#: Where the ankle mechanism's points sit (see :func:`ankle_points_offset`).
AnklePoints = Literal["method", "authors_offset", "tlem_talocrural", "auto"]
ANKLE_POINTS: tuple[str, ...] = ("method", "authors_offset", "tlem_talocrural", "auto")
#: ``"auto"``: the mechanism on the ankle centre of the geometry in use (the geometry's
#: own talocrural centre for TLEM 2.0, Delp's talus origin for Delp 1990).
GEOMETRY_ANKLE_POINTS: dict[str, str] = {"tlem2": "tlem_talocrural", "delp1990": "authors_offset"}


#: The patellofemoral mechanism's constants: ``"method"`` (METHOD.md §3, Sancisi &
#: Parenti-Castelli 2011), ``"tlem2"`` (on TLEM 2.0's patella and patellar ligament
#: registered on the subject, the hinge point fitted to keep METHOD.md's patellar path) or
#: ``"tlem2_a6"`` (the same, the hinge at TLEM 2.0's own patellofemoral centre, unfitted);
#: see :mod:`musclecontrib.model.registration.patellofemoral`.
Patellofemoral = Literal["method", "tlem2", "tlem2_a6"]
PATELLOFEMORAL: tuple[str, ...] = ("method", "tlem2", "tlem2_a6")


def resolve_ankle_points(choice: str, geometry: str) -> str:
    """``choice``, with ``"auto"`` replaced by the placement of ``geometry``
    (:data:`GEOMETRY_ANKLE_POINTS`; METHOD.md's ``"method"`` for another geometry)."""
    return GEOMETRY_ANKLE_POINTS.get(geometry, "method") if choice == "auto" else choice


#: Patella length, m (METHOD.md §3).
PATELLA_LENGTH_M: float = 0.021

_MM = 1e-3

# Delp et al. (1990) lower-extremity model, as the authors' toolbox places it (m, Delp's
# ground frame at the neutral pose: X anterior, Y superior, Z lateral, right limb):
# knee translation femur → tibia at 0° flexion, tibia → talus origin, the epicondyles in the
# femur frame and the malleoli in the tibia frame.
_DELP_FEMUR_TO_TIBIA_M = np.array([-0.00525, -0.3960, 0.0])
_DELP_TIBIA_TO_TALUS_M = np.array([0.0, -0.426, 0.0])
_DELP_EPICONDYLES_M = (np.array([0.0, -0.404, 0.05]), np.array([0.0, -0.404, -0.05]))  # femur frame
_DELP_MALLEOLI_M = (np.array([-0.005, -0.41, 0.053]), np.array([0.006, -0.3888, -0.038]))  # tibia frame


def _delp_sagittal(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([v[0], v[1], 0.0])


#: Delp 1990: mid-malleoli → talus origin, in the sagittal plane (≈ (−0.5, −26.6, 0) mm).
DELP_MALLEOLI_TO_TALUS_M: NDArray[np.float64] = _delp_sagittal(
    _DELP_TIBIA_TO_TALUS_M - 0.5 * (_DELP_MALLEOLI_M[0] + _DELP_MALLEOLI_M[1])
)
#: Delp 1990: mid-epicondyles → mid-malleoli length in the sagittal plane (≈ 0.3914 m).
DELP_SHANK_LENGTH_M: float = float(
    np.linalg.norm(
        _delp_sagittal(
            _DELP_FEMUR_TO_TIBIA_M
            + 0.5 * (_DELP_MALLEOLI_M[0] + _DELP_MALLEOLI_M[1])
            - 0.5 * (_DELP_EPICONDYLES_M[0] + _DELP_EPICONDYLES_M[1])
        )
    )
)


def ankle_points_offset(choice: str, shank_length_m: float) -> NDArray[np.float64]:
    """Translation of every ankle-mechanism point, shank SCS at the reference pose, m.

    - ``"method"`` (default): none. METHOD.md §3 gives the ankle points "in the foot
      (talus/calcaneus) SCS, origin at the ankle centre" (the mid-malleoli).
    - ``"authors_offset"``: what the authors' public toolbox does. Its ankle joint centre
      is not the mid-malleoli but the talus origin of Delp et al. (1990): the mid-malleoli
      plus the generic offset :data:`DELP_MALLEOLI_TO_TALUS_M` (≈ 26.6 mm distal, in the
      sagittal plane) scaled to the subject. The toolbox scales it with one uniform factor
      fitted on the joint centres (older versions: shank length / Delp's); here the
      factor is the subject's shank length over Delp's (:data:`DELP_SHANK_LENGTH_M`),
      the length the offset lies along. Di Gregorio et al. (2007) give their points from
      the midpoint between the medial and lateral (talocrural) centres of the talus,
      which lies inside the talus below the malleoli, so the shift is also anatomical.

    - ``"tlem_talocrural"``: the mechanism translated so that its sphere centre (the
      universal ankle's centre) is TLEM 2.0's talocrural joint centre registered on the
      subject. It needs the registration, so it is not computed here but by
      :func:`musclecontrib.model.registration.talocrural_offset` (the kinematics stage
      applies it); this function refuses it.

    The same translation applies to the tibial (shank SCS, from ``rD_shank``) and the
    talar (foot SCS at the reference pose, from ``rP_foot``) points, so the sphere stays
    coincident and the ligament lengths are unchanged; the universal ankle's centre moves
    with it.
    """
    if choice == "method":
        return np.zeros(3)
    if choice == "authors_offset":
        if not (np.isfinite(shank_length_m) and shank_length_m > 0.0):
            raise ModelError(f"ankle points: the shank length must be positive, got {shank_length_m!r}")
        return DELP_MALLEOLI_TO_TALUS_M * (float(shank_length_m) / DELP_SHANK_LENGTH_M)
    if choice == "tlem_talocrural":
        raise ModelError(
            "ankle points 'tlem_talocrural' come from the registered TLEM 2.0 tibia: "
            "use musclecontrib.model.registration.talocrural_offset"
        )
    if choice == "auto":
        raise ModelError("ankle points 'auto' depend on the geometry: resolve them with resolve_ankle_points first")
    raise ModelError(f"unknown ankle points {choice!r}; expected one of {', '.join(ANKLE_POINTS)}")


def hinge_axis(nu_rad: float, delta_rad: float) -> NDArray[np.float64]:
    """Unit axis ``(sinν, cosν·sinδ, cosν·cosδ)`` in a segment's SCS (METHOD.md §3)."""
    return np.array([np.sin(nu_rad), np.cos(nu_rad) * np.sin(delta_rad), np.cos(nu_rad) * np.cos(delta_rad)])


def _vec(values_mm: tuple[float, float, float]) -> tuple[float, float, float]:
    x, y, z = values_mm
    return (float(x) * _MM, float(y) * _MM, float(z) * _MM)


@dataclass(frozen=True)
class JointParameters:
    """Joint constants (METHOD.md §3), m and rad, right limb, in the SCS of the named segment.

    ``tibia_*`` points are from ``rP_shank``; ``femur_*`` from ``rD_thigh``;
    ``patella_hinge`` from ``rP_patella``; ``foot_*`` from ``rP_foot`` (ankle centre);
    ``shank_tical`` and ``shank_cafil`` from ``rD_shank``.
    """

    tibia_medial_contact: tuple[float, float, float] = _vec((-5.0, -20.2, -22.3))
    tibia_lateral_contact: tuple[float, float, float] = _vec((5.0, -20.2, 22.3))
    tibia_acl: tuple[float, float, float] = _vec((0.0, -15.2, 0.0))
    tibia_pcl: tuple[float, float, float] = _vec((-30.3, -23.7, -2.4))
    tibia_mcl: tuple[float, float, float] = _vec((1.2, -67.2, -3.6))
    femur_medial_condyle: tuple[float, float, float] = _vec((-5.0, 0.6, -22.3))
    femur_lateral_condyle: tuple[float, float, float] = _vec((5.0, -0.6, 22.3))
    femur_acl: tuple[float, float, float] = _vec((-27.8, 12.7, 5.0))
    femur_pcl: tuple[float, float, float] = _vec((-20.6, -4.3, -15.7))
    femur_mcl: tuple[float, float, float] = _vec((-9.7, 10.2, -42.3))
    femur_hinge: tuple[float, float, float] = _vec((4.77, 10.47, -2.68))
    patella_hinge: tuple[float, float, float] = _vec((-42.48, 6.18, 0.0))
    patella_axis_nu_delta_rad: tuple[float, float] = (0.19, -0.13)
    femur_axis_nu_delta_rad: tuple[float, float] = (0.09, 0.09)
    tibia_tendon: tuple[float, float, float] = _vec((19.26, -49.55, 8.27))
    patellar_tendon_length_m: float = 48.67 * _MM
    foot_sphere_centre: tuple[float, float, float] = (0.001553, 0.000275, 0.009531)
    foot_tical: tuple[float, float, float] = (0.001653, -0.017121, -0.015714)
    shank_tical: tuple[float, float, float] = (-0.000007, 0.016023, -0.026644)
    foot_cafil: tuple[float, float, float] = (-0.022070, -0.016800, 0.025078)
    shank_cafil: tuple[float, float, float] = (0.001954, -0.001809, 0.027941)
    #: Translation added to every ankle point (tibial and talar), shank SCS at the
    #: reference pose, m (:func:`ankle_points_offset`; zero = METHOD.md).
    ankle_points_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: Flexion-dependent tibiofemoral contact points (replace the four fixed ones above in
    #: the contact rows; :mod:`musclecontrib.model.contact_trajectories`), or None.
    tibiofemoral_polynomials: TibiofemoralPolynomials | None = None
    #: Where a source geometry's patellofemoral centre lies in the patella SCS (from
    #: ``rP_patella``, m), when the hinge point was fitted away from it (the ``"tlem2"``
    #: patellofemoral mechanism); the registration anchors the source patella there.
    #: None: at :attr:`patella_hinge` (METHOD.md's mechanism).
    patella_source_centre: tuple[float, float, float] | None = None

    @staticmethod
    def _dist(a: Sequence[float], b: Sequence[float]) -> float:
        return float(np.linalg.norm(np.subtract(a, b)))

    @property
    def medial_radius_m(self) -> float:
        """Medial condyle sphere radius (≈ 20.8 mm): distance at the reference pose."""
        return self._dist(self.femur_medial_condyle, self.tibia_medial_contact)

    @property
    def lateral_radius_m(self) -> float:
        """Lateral condyle sphere radius (≈ 19.6 mm)."""
        return self._dist(self.femur_lateral_condyle, self.tibia_lateral_contact)

    @property
    def acl_length_m(self) -> float:
        """ACL length (≈ 39.70 mm)."""
        return self._dist(self.femur_acl, self.tibia_acl)

    @property
    def pcl_length_m(self) -> float:
        """PCL length (≈ 25.44 mm)."""
        return self._dist(self.femur_pcl, self.tibia_pcl)

    @property
    def mcl_length_m(self) -> float:
        """MCL length (≈ 87.22 mm)."""
        return self._dist(self.femur_mcl, self.tibia_mcl)

    @property
    def shank_sphere_centre(self) -> tuple[float, float, float]:
        """Tibial point of the ankle sphere (shank SCS, from rD_shank) = the sphere centre at
        the reference pose."""
        return self.foot_sphere_centre

    @property
    def tical_length_m(self) -> float:
        """Tibio-calcaneal ligament length (reference pose, ≈ 34.9 mm)."""
        return self._dist(self.foot_tical, self.shank_tical)

    @property
    def cafil_length_m(self) -> float:
        """Calcaneo-fibular ligament length (reference pose, ≈ 28.5 mm)."""
        return self._dist(self.foot_cafil, self.shank_cafil)

    @property
    def patella_axis(self) -> NDArray[np.float64]:
        """Patellar hinge axis (patella SCS, unit)."""
        return hinge_axis(*self.patella_axis_nu_delta_rad)

    @property
    def femur_axis(self) -> NDArray[np.float64]:
        """Femoral hinge axis (thigh SCS, unit)."""
        return hinge_axis(*self.femur_axis_nu_delta_rad)


def universal_ankle_angle_from_q(shank_q: ArrayLike, foot_q: ArrayLike) -> float:
    """Mean angle (rad) between the shank's ``w`` and the foot's ``u`` over frames.

    Parameters
    ----------
    shank_q, foot_q
        ``(n_frames, 12)`` natural coordinates (e.g. marker-built); NaN frames ignored.
    """
    s = np.atleast_2d(np.asarray(shank_q, dtype=float))
    f = np.atleast_2d(np.asarray(foot_q, dtype=float))
    ws, uf = s[:, W], f[:, U]
    cos = np.sum(ws * uf, axis=1) / (np.linalg.norm(ws, axis=1) * np.linalg.norm(uf, axis=1))
    good = np.isfinite(cos)
    if not good.any():
        raise ModelError("universal ankle angle: no frame with finite shank and foot coordinates")
    return float(np.mean(np.arccos(np.clip(cos[good], -1.0, 1.0))))


def _euler_zxy(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles (flexion Z, adduction X, rotation Y) of ``R = Rz·Rx·Ry``, ``(n, 3)`` rad."""
    x = np.arcsin(np.clip(rot[:, 2, 1], -1.0, 1.0))
    z = np.arctan2(-rot[:, 0, 1], rot[:, 1, 1])
    y = np.arctan2(-rot[:, 2, 0], rot[:, 2, 2])
    return np.column_stack([z, x, y])


def _rot_zxy(z: float, x: float, y: float) -> NDArray[np.float64]:
    cz, sz, cx, sx, cy, sy = np.cos(z), np.sin(z), np.cos(x), np.sin(x), np.cos(y), np.sin(y)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rotation: NDArray[np.float64] = rz @ rx @ ry
    return rotation


def joint_alignment_from_q(
    proximal_q: ArrayLike,
    proximal: SegmentGeometry,
    distal_q: ArrayLike,
    distal: SegmentGeometry,
) -> NDArray[np.float64]:
    """Estimate a joint alignment (module docstring) from marker-built segments.

    The relative orientation ``R_proximalᵀ·R_distal`` of each frame is decomposed as
    ``Rz(flexion)·Rx(adduction)·Ry(axial rotation)``; the flexion is dropped and the
    adduction and axial rotation are averaged over the frames. On a static standing trial
    this is the static offset; on a gait cycle, the mean out-of-sagittal offset.

    Parameters
    ----------
    proximal_q, distal_q
        ``(n_frames, 12)`` natural coordinates; NaN frames are ignored.
    proximal, distal
        Their geometries.

    Returns
    -------
    ndarray
        3×3 rotation for ``LowerLimbModel.build(..., alignment={"knee": ...})``.
    """
    qp = np.atleast_2d(np.asarray(proximal_q, dtype=float))
    qd = np.atleast_2d(np.asarray(distal_q, dtype=float))
    good = np.all(np.isfinite(qp), axis=1) & np.all(np.isfinite(qd), axis=1)
    if not good.any():
        raise ModelError("joint alignment: no frame with finite natural coordinates")

    def nearest_rotation(r: NDArray[np.float64]) -> NDArray[np.float64]:
        u_, _, vt = np.linalg.svd(r)
        u_[:, :, 2] *= np.sign(np.linalg.det(u_ @ vt))[:, None]
        nearest: NDArray[np.float64] = u_ @ vt
        return nearest

    rp = nearest_rotation(scs_axes(qp[good], proximal))
    rd = nearest_rotation(scs_axes(qd[good], distal))
    angles = _euler_zxy(np.swapaxes(rp, 1, 2) @ rd)
    return _rot_zxy(0.0, float(np.mean(angles[:, 1])), float(np.mean(angles[:, 2])))
