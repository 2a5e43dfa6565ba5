"""Lines of action on the subject: lengths ℓ(Q), lever-arm matrix L(Q), moment arms.

A registered geometry (:mod:`musclecontrib.model.registration`) gives every path point
n-coordinates in a model segment; :class:`MusclePaths` compiles them once, then
evaluates, vectorised over frames, the muscle–tendon lengths and the lever-arm matrix
``L`` of METHOD.md §5 (``G·Q̈ − Kᵀλ = R + P + L·f``).

Lever arms: exact virtual work
------------------------------
``L`` is built with the pair formula of METHOD.md §5: for consecutive points ``a`` (on
segment A) and ``b`` (on B), A ≠ B, ``e = (r_b − r_a)/|r_b − r_a|``, ``N_aᵀe`` is added
to block A and ``−N_bᵀe`` to block B; pelvis blocks are dropped (the pelvis is
prescribed). For fixed points this is ``−∂ℓ/∂Q`` along every motion that keeps the
segments rigid (pairs inside one segment only add rows of the rigid-body Jacobian).
Two kinds of points make the length depend on Q in other ways, and ``L`` carries the
corresponding terms so that ``L_j = −∂ℓ_j/∂Q`` exactly (virtual work: ``(L f)·δQ =
−f δℓ`` for every admissible ``δQ``, which the tests check by finite differences along
constrained motions):

- **tangent points** on a wrapping cylinder (TLEM, :mod:`musclecontrib.model.wrapping`):
  treated as points fixed in the cylinder's segment at each instant. By the envelope
  theorem this is exact (the path is the shortest one). The contributions through the
  tangent points are kept even when the cylinder belongs to an end point's segment,
  and when both end points are on one segment the straight pair is subtracted, so that
  ``L`` is continuous at the onset of wrapping and equals the METHOD.md pair formula
  whenever the segment does not wrap; the difference from dropping same-segment pairs
  lies in the rows of the rigid-body Jacobian (it moves only the rigid-body
  multipliers). Where an end point comes near or inside the cylinder it is lifted
  smoothly onto the surface (``wrap_inside="lift"``; ``"shrink"`` reduces the radius
  instead) and the length's extra dependence on it is added (exact gradient). Each
  wrapped segment keeps the side of its cylinder that it passes at the neutral pose,
  so that a path wound by more than half a turn (TLEM's psoas in hip extension) does
  not flip to the other side;
- **points that move with a joint angle** θ (Delp: moving points, splines of the knee
  angle; and the smooth blending of conditional points below): the pair formula misses
  ``∂ℓ/∂θ · ∂θ/∂Q``; it is added (**deviation from METHOD.md §5**, which gives the pair
  formula only). θ is computed from Q with the sequence of the kinematics
  (:func:`musclecontrib.joint_angles.joint_angles_deg`: Z–X–Y Cardan angles of the
  distal SCS in the proximal one) and differentiated analytically.

Conditional points (Delp) are switched smoothly: a point active for θ in
``[θ_lo, θ_hi]`` gets the weight ``s(θ) = S((θ − θ_lo)/β + ½)·S((θ_hi − θ)/β + ½)`` with
the C¹ smoothstep ``S(x) = 3x² − 2x³`` on [0, 1] and a band ``β`` (default 20°,
``switch_band_deg``); a range limit at the coordinate's own range limit is not a switch.
The length is the multilinear blend of the paths with and without each conditional
point, ``ℓ = Σ_A w_A(θ) ℓ_A``, and ``L = Σ_A w_A L_A − (Σ_A w_A' ℓ_A + Σ_A w_A ∂ℓ_A/∂θ)·∇θ``:
continuous in Q, exactly the source's path outside the bands (METHOD.md §9: no jumps).
Where the source's length jumps at a switch, the blend spreads the jump over the band
and adds about ``Δℓ/β`` to the moment arm inside it: Delp's medial gastrocnemius gains
1.4 mm at 45° of knee flexion (≈ +4 mm of knee moment arm over 35–55° with β = 20°,
+10 mm with 10°); the hamstrings' and gracilis' points lie within 0.1 mm of the
straight path at their switches (no visible effect).

The Delp knee coordinate ``knee_angle_r`` is the rotation of the tibia about the femur's
Z axis, negative in flexion: here ``knee_angle_r = −knee flexion`` (rad), the first
Cardan angle of the shank in the thigh; ``hip_flexion_r = hip flexion``.

Delp has no patella
-------------------
Its quadriceps insert on the tibia through moving points whose tibial coordinates are
splines of the knee angle (they trace where the patella would be). By default
(``quadriceps="patella"``) each quadriceps line is re-routed to insert on the model's
patella at a fixed point: the position of Delp's moving insertion at full extension
(``knee_angle_r = 0``), taken in the registered shank at the model's reference pose
(:func:`neutral_pose`) and expressed in the patella's coordinates there. The
patellar-tendon constraint of the model then carries the force to the tibia, as with
TLEM, whose quadriceps insert on its patella. ``quadriceps="tibia"`` keeps Delp's
original moving insertions (used for comparisons with OpenSim).

Moment arms
-----------
For the user, the moment arm of line *j* about joint angle θ_i is ``r_ji = −∂ℓ_j/∂θ_i =
L_jᵀ·∂Q/∂θ_i``, with ``∂Q/∂θ_i`` the motion of the model that satisfies the constraints
(``K·δQ = 0``) and changes only θ_i among the model's joint angles: with ``Z`` an
orthonormal basis of the null space of ``K`` (QR factorisation of ``Kᵀ``) and
``J_θ = ∂θ/∂Q``, ``∂Q/∂θ = Z (J_θ Z)⁻¹``. The model's angles are hip flexion, adduction and internal
rotation, knee flexion and ankle dorsiflexion (5 DoF; the universal ankle adds ankle
inversion). The knee and the patella follow their mechanisms, so the quadriceps'
knee moment arm comes through the patella and the patellar tendon. Positive moment
arms tend to increase the angle (flexion, adduction, internal rotation, dorsiflexion).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.poses import reference_q
from musclecontrib.model.geometry import CoordinateFunction, LineOfAction, MuscleGeometry, PathPoint
from musclecontrib.model.joints import N_P, N_Q, LowerLimbModel
from musclecontrib.model.registration import GeometryRegistration, register_geometry
from musclecontrib.model.segments import DYNAMIC_SEGMENTS, n_from_positions, q_from_frame, segment_slice
from musclecontrib.model.subject import SubjectModel
from musclecontrib.model.wrapping import InsideTreatment, wrap_cylinder

__all__ = [
    "ANGLE_LABELS",
    "MomentArms",
    "MusclePaths",
    "PathState",
    "constrained_motion",
    "joint_angle_jacobian",
    "lever_arms",
    "model_angles",
    "moment_arms",
    "muscle_lengths",
    "muscle_paths",
    "neutral_pose",
    "patellar_tendon_moment_arm",
    "path_state",
    "pose_at_angles",
]

#: Segments in the order of their index in the compiled paths (the pelvis last).
_SEGMENTS: tuple[str, ...] = (*DYNAMIC_SEGMENTS, "pelvis")
_PELVIS = len(DYNAMIC_SEGMENTS)

#: Joint angles for moment arms: name → (proximal, distal, Cardan index, sign).
_ANGLES: dict[str, tuple[str, str, int, float]] = {
    "hip_flexion": ("pelvis", "thigh", 0, 1.0),
    "hip_adduction": ("pelvis", "thigh", 1, 1.0),
    "hip_internal_rotation": ("pelvis", "thigh", 2, 1.0),
    "knee_flexion": ("thigh", "shank", 0, -1.0),
    "ankle_dorsiflexion": ("shank", "foot", 0, 1.0),
    "ankle_inversion": ("shank", "foot", 1, 1.0),
}

#: Display labels of the moment-arm angles.
ANGLE_LABELS: dict[str, str] = {
    "hip_flexion": "hip flexion",
    "hip_adduction": "hip adduction",
    "hip_internal_rotation": "hip internal rotation",
    "knee_flexion": "knee flexion",
    "ankle_dorsiflexion": "ankle dorsiflexion",
    "ankle_inversion": "ankle inversion",
}

#: Source coordinates that path points may depend on: name → (proximal, distal,
#: Cardan index, sign) of the model angle that gives it (rad).
_SOURCE_COORDINATES: dict[str, tuple[str, str, int, float]] = {
    "knee_angle_r": ("thigh", "shank", 0, 1.0),  # = −knee flexion
    "hip_flexion_r": ("pelvis", "thigh", 0, 1.0),
}

_QUADRICEPS = ("rectus_femoris", "vastus_medialis", "vastus_intermedius", "vastus_lateralis")

#: Segment name given to the re-routed Delp quadriceps insertions (n-coordinates in the
#: model's patella rather than a point in a source bone).
_MODEL_PATELLA = "<model patella>"

QuadricepsRouting = Literal["patella", "tibia"]


# --------------------------------------------------------------------------------------
# Joint angles and their gradients
# --------------------------------------------------------------------------------------


def _blocks(q: NDArray[np.float64], pelvis_q: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(n, 5, 4, 3)``: [u, rP, rD, w] of foot, shank, patella, thigh, pelvis."""
    n = q.shape[0]
    return np.concatenate([q.reshape(n, 4, 4, 3), pelvis_q.reshape(n, 1, 4, 3)], axis=1)


def _as_frames(q: ArrayLike, pelvis_q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    q2 = np.atleast_2d(np.asarray(q, dtype=float))
    p2 = np.atleast_2d(np.asarray(pelvis_q, dtype=float))
    if q2.ndim != 2 or q2.shape[1] != N_Q:
        raise ModelError(f"natural coordinates Q must have shape (n_frames, {N_Q}), got {np.shape(q)}")
    if p2.ndim != 2 or p2.shape[1] != N_P:
        raise ModelError(f"pelvis coordinates must have shape (n_frames, {N_P}), got {np.shape(pelvis_q)}")
    if len(p2) == 1 and len(q2) > 1:
        p2 = np.broadcast_to(p2, (len(q2), N_P))
    if len(p2) != len(q2):
        raise ModelError(f"Q has {len(q2)} frames but the pelvis coordinates {len(p2)}")
    if not (np.all(np.isfinite(q2)) and np.all(np.isfinite(p2))):
        bad = np.flatnonzero(~(np.all(np.isfinite(q2), axis=1) & np.all(np.isfinite(p2), axis=1)))
        raise ModelError(f"non-finite natural coordinates at frames {bad[:10].tolist()}")
    return q2, p2


def _axis_coefficients(model: LowerLimbModel, segment: str) -> NDArray[np.float64]:
    """``(3, 4)``: coefficients on [u, rP, rD, w] of the SCS axes X, Y, Z."""
    b_inv = model.segments[segment].B_inv
    return np.stack([[b_inv[0, j], b_inv[1, j], -b_inv[1, j], b_inv[2, j]] for j in range(3)])


def _cardan_with_gradient(
    model: LowerLimbModel, blocks: NDArray[np.float64], proximal: str, distal: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Z–X–Y Cardan angles of the distal SCS in the proximal one and their gradient.

    Returns ``(n, 3)`` angles (rad) and ``(n, 3, 48)`` derivatives with respect to Q
    (pelvis terms dropped).
    """
    n = blocks.shape[0]
    idx = {name: i for i, name in enumerate(_SEGMENTS)}
    cp, cd = _axis_coefficients(model, proximal), _axis_coefficients(model, distal)
    bp, bd = blocks[:, idx[proximal]], blocks[:, idx[distal]]  # (n, 4, 3)
    prox = np.einsum("ak,nkd->nad", cp, bp)  # (n, 3 axes, 3)
    dist = np.einsum("ak,nkd->nad", cd, bd)
    r = np.einsum("nid,njd->nij", prox, dist)  # r_ij = P_i · D_j

    def dr(i: int, j: int) -> NDArray[np.float64]:
        g = np.zeros((n, N_Q))
        if proximal != "pelvis":
            sl = segment_slice(proximal)
            g[:, sl] += (cp[i][None, :, None] * dist[:, j][:, None, :]).reshape(n, 12)
        if distal != "pelvis":
            sl = segment_slice(distal)
            g[:, sl] += (cd[j][None, :, None] * prox[:, i][:, None, :]).reshape(n, 12)
        return g

    a = np.arctan2(-r[:, 0, 1], r[:, 1, 1])
    b = np.arcsin(np.clip(r[:, 2, 1], -1.0, 1.0))
    c = np.arctan2(-r[:, 2, 0], r[:, 2, 2])
    den_a = (r[:, 0, 1] ** 2 + r[:, 1, 1] ** 2)[:, None]
    grad_a = (-r[:, 1, 1, None] * dr(0, 1) + r[:, 0, 1, None] * dr(1, 1)) / den_a
    grad_b = dr(2, 1) / np.sqrt(np.maximum(1.0 - r[:, 2, 1] ** 2, 1e-300))[:, None]
    den_c = (r[:, 2, 0] ** 2 + r[:, 2, 2] ** 2)[:, None]
    grad_c = (-r[:, 2, 2, None] * dr(2, 0) + r[:, 2, 0, None] * dr(2, 2)) / den_c
    return np.stack([a, b, c], axis=1), np.stack([grad_a, grad_b, grad_c], axis=1)


def joint_angle_jacobian(
    model: LowerLimbModel, q: ArrayLike, pelvis_q: ArrayLike, names: Sequence[str] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Joint angles of the model (rad) and their derivatives with respect to Q.

    Same definitions and signs as :func:`musclecontrib.joint_angles.joint_angles_deg`
    (ISB Z–X–Y Cardan angles; knee flexion positive), in radians.

    Parameters
    ----------
    model
        The lower-limb model.
    q
        ``(n_frames, 48)`` natural coordinates.
    pelvis_q
        ``(n_frames, 12)`` pelvis coordinates.
    names
        Angles among ``hip_flexion``, ``hip_adduction``, ``hip_internal_rotation``,
        ``knee_flexion``, ``ankle_dorsiflexion``, ``ankle_inversion`` (default: the
        model's degrees of freedom, see :func:`model_angles`).

    Returns
    -------
    angles : ndarray of shape (n_frames, k)
        Rad.
    jacobian : ndarray of shape (n_frames, k, 48)
        ``∂θ/∂Q`` (rad per unit of Q; the pelvis is prescribed).
    """
    q2, p2 = _as_frames(q, pelvis_q)
    names = list(names) if names is not None else list(model_angles(model))
    unknown = [n for n in names if n not in _ANGLES]
    if unknown:
        raise ModelError(f"unknown joint angles {unknown}; known: {', '.join(_ANGLES)}")
    blocks = _blocks(q2, p2)
    cache: dict[tuple[str, str], tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    angles, grads = [], []
    for name in names:
        prox, dist, k, sign = _ANGLES[name]
        if (prox, dist) not in cache:
            cache[(prox, dist)] = _cardan_with_gradient(model, blocks, prox, dist)
        value, grad = cache[(prox, dist)]
        angles.append(sign * value[:, k])
        grads.append(sign * grad[:, k])
    return np.stack(angles, axis=1), np.stack(grads, axis=1)


def model_angles(model: LowerLimbModel) -> tuple[str, ...]:
    """The joint angles that span the model's degrees of freedom (5, or 6 with the
    universal ankle)."""
    base = ("hip_flexion", "hip_adduction", "hip_internal_rotation", "knee_flexion",
            "ankle_dorsiflexion")
    return base + ("ankle_inversion",) if model.dof == 6 else base


# --------------------------------------------------------------------------------------
# Reference (neutral) pose
# --------------------------------------------------------------------------------------


def neutral_pose(model: LowerLimbModel, *, tol: float = 1e-12, max_iter: int = 30
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The model's reference (neutral standing) pose.

    The pelvis SCS is the lab frame (``rP_pelvis`` at the origin); the thigh SCS is
    parallel to it with ``rP_thigh`` at the hip centre, and the shank and foot follow
    at the reference pose of their joints (:func:`musclecontrib.model.poses.reference_q`:
    SCS aligned up to the model's joint alignments, ``rP_shank = rD_thigh``,
    ``rP_foot = rD_shank``), where the joint constants of METHOD.md §3 are defined; the
    patella is placed on its mechanism (hinge point and axis, patellar tendon). Any
    remaining constraint residual is removed by Newton's method (minimum-norm steps).
    With the default (identity) alignments all the joint angles are zero.

    Parameters
    ----------
    model
        The lower-limb model.
    tol
        Stopping threshold on the constraint residual.
    max_iter
        Newton iterations at most.

    Returns
    -------
    q : ndarray of shape (48,)
    pelvis_q : ndarray of shape (12,)

    Raises
    ------
    ModelError
        If the constraints cannot be satisfied.
    """
    eye = np.eye(3)[None]
    pelvis_q = q_from_frame(np.zeros((1, 3)), eye, model.segments["pelvis"])[0]
    q = reference_q(model, model.hip_centre(pelvis_q), np.eye(3))[0]
    for _ in range(max_iter):
        phi = model.phi(q, pelvis_q)
        if np.max(np.abs(phi)) < tol:
            break
        q = q - np.linalg.lstsq(model.jacobian(q, pelvis_q), phi, rcond=None)[0]
    residual = float(np.max(np.abs(model.phi(q, pelvis_q))))
    if residual > 1e-9:
        raise ModelError(f"neutral pose: the constraints cannot be satisfied (residual {residual:.2e})")
    return q, pelvis_q


# --------------------------------------------------------------------------------------
# Compiled paths
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _MovingPoint:
    index: int
    coordinate: int
    functions: tuple[CoordinateFunction, CoordinateFunction, CoordinateFunction]
    A: NDArray[np.float64]  # n = A p(θ) + b
    b: NDArray[np.float64]


@dataclass(frozen=True)
class PathState:
    """Lengths and lever arms of all lines at a set of frames.

    Attributes
    ----------
    lengths
        ``(n_frames, n_lines)`` muscle–tendon lengths (path lengths), m.
    L
        ``(n_frames, 48, n_lines)`` lever-arm matrix (``L_j = −∂ℓ_j/∂Q``); the
        generalised force of tensions ``f`` (N) is ``L @ f``.
    wrapped
        ``(n_frames, n_lines)`` number of wrapped spans of each line (over all its
        compiled paths).
    reduced_radius
        ``(n_frames, n_lines)`` number of spans whose cylinder radius was reduced
        because an end point is near or inside the surface (see
        :mod:`musclecontrib.model.wrapping`).
    """

    lengths: NDArray[np.float64]
    L: NDArray[np.float64] | None
    wrapped: NDArray[np.int_]
    reduced_radius: NDArray[np.int_]


@dataclass(frozen=True, eq=False)
class MusclePaths:
    """The lines of action of a source geometry, registered on a subject and compiled.

    Build with :func:`muscle_paths`. Evaluate with :meth:`state` (or the module
    functions :func:`lever_arms`, :func:`muscle_lengths`, :func:`moment_arms`).

    Attributes
    ----------
    geometry
        The source geometry.
    registration
        Its registration on the subject.
    model
        The subject's lower-limb model.
    line_names, muscle_names
        Names of the lines (columns of ``L``) and of the muscles.
    switch_band_deg
        Width of the band over which conditional points fade in and out, degrees.
    quadriceps
        ``'patella'`` (Delp quadriceps re-routed to the patella) or ``'tibia'``.
    wrapping
        Whether the wrapping cylinders are used.
    wrap_inside
        ``'lift'`` or ``'shrink'``: end points near or inside a cylinder
        (:mod:`musclecontrib.model.wrapping`).
    notes
        What was done to the source paths.
    """

    geometry: MuscleGeometry
    registration: GeometryRegistration
    model: LowerLimbModel
    line_names: tuple[str, ...]
    muscle_names: tuple[str, ...]
    switch_band_deg: float
    quadriceps: QuadricepsRouting
    wrapping: bool
    wrap_inside: InsideTreatment
    notes: tuple[str, ...]
    _pt_seg: NDArray[np.intp] = field(repr=False)
    _pt_coef: NDArray[np.float64] = field(repr=False)
    _moving: tuple[_MovingPoint, ...] = field(repr=False)
    _coordinates: tuple[str, ...] = field(repr=False)
    _sp_a: NDArray[np.intp] = field(repr=False)
    _sp_b: NDArray[np.intp] = field(repr=False)
    _sp_var: NDArray[np.intp] = field(repr=False)
    _sp_cyl: NDArray[np.intp] = field(repr=False)
    _sp_side: NDArray[np.float64] = field(repr=False)
    _var_line: NDArray[np.intp] = field(repr=False)
    _var_conds: tuple[tuple[tuple[int, bool], ...], ...] = field(repr=False)
    _cond_coord: NDArray[np.intp] = field(repr=False)
    _cond_lo: NDArray[np.float64] = field(repr=False)
    _cond_hi: NDArray[np.float64] = field(repr=False)
    _cyl_seg: NDArray[np.intp] = field(repr=False)
    _cyl_centre: NDArray[np.float64] = field(repr=False)
    _cyl_axis: NDArray[np.float64] = field(repr=False)
    _cyl_radius: NDArray[np.float64] = field(repr=False)
    _ends: dict[str, Any] = field(repr=False)

    # ------------------------------------------------------------------ metadata
    @property
    def n_lines(self) -> int:
        """Number of lines of action."""
        return len(self.line_names)

    @property
    def n_variants(self) -> int:
        """Number of compiled paths (a line with c conditional points has 2**c)."""
        return int(self._var_line.size)

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Source coordinates the paths depend on (e.g. ``knee_angle_r``)."""
        return self._coordinates

    def counts(self) -> dict[str, int]:
        """Numbers of lines, units, muscles, source points by kind, moving points still
        evaluated (0 when Delp's quadriceps are re-routed), wrapped lines, compiled paths."""
        lines = self.geometry.lines
        kinds = [p.kind for line in lines for p in line.points]
        return {
            "lines": self.n_lines,
            "units": len(self.geometry.unit_names),
            "muscles": len(self.muscle_names),
            "fixed_points": kinds.count("fixed"),
            "conditional_points": kinds.count("conditional"),
            "moving_points": kinds.count("moving"),
            "moving_points_evaluated": int(len(self._moving)),
            "wrapped_lines": int(sum(1 for line in lines if line.wrapping)) if self.wrapping else 0,
            "compiled_paths": self.n_variants,
        }

    # ---------------------------------------------------------------- evaluation
    def state(self, q: ArrayLike, pelvis_q: ArrayLike, *, lever_arms: bool = True) -> PathState:
        """Lengths (and lever arms) at every frame.

        Parameters
        ----------
        q
            ``(n_frames, 48)`` natural coordinates (lab frame, m).
        pelvis_q
            ``(n_frames, 12)`` pelvis coordinates (or one row for all frames).
        lever_arms
            Also compute ``L`` (else ``PathState.L`` is None).

        Returns
        -------
        PathState
        """
        q2, p2 = _as_frames(q, pelvis_q)
        return self._evaluate(q2, p2, lever_arms)

    def _coordinate_values(self, q: NDArray[np.float64], blocks: NDArray[np.float64]
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        n = q.shape[0]
        values = np.zeros((n, len(self._coordinates)))
        grads = np.zeros((n, len(self._coordinates), N_Q))
        for c, name in enumerate(self._coordinates):
            prox, dist, k, sign = _SOURCE_COORDINATES[name]
            angles, grad = _cardan_with_gradient(self.model, blocks, prox, dist)
            values[:, c] = sign * angles[:, k]
            grads[:, c] = sign * grad[:, k]
        return values, grads

    def _points(self, q: NDArray[np.float64], pelvis_q: NDArray[np.float64]) -> dict[str, Any]:
        """Segment blocks, coordinates, point coefficients and positions at each frame."""
        n = q.shape[0]
        blocks = _blocks(q, pelvis_q)  # (n, 5, 4, 3)
        theta, grad_theta = self._coordinate_values(q, blocks)
        n_pts = self._pt_seg.size
        coef = np.broadcast_to(self._pt_coef, (n, n_pts, 4)).copy()
        moving_rate: dict[int, NDArray[np.float64]] = {}
        for mp in self._moving:
            th = theta[:, mp.coordinate]
            p = np.stack([f(th) for f in mp.functions], axis=1)
            dp = np.stack([f.derivative(th) for f in mp.functions], axis=1)
            nn = p @ mp.A.T + mp.b
            dn = dp @ mp.A.T
            coef[:, mp.index] = np.stack([nn[:, 0], 1.0 + nn[:, 1], -nn[:, 1], nn[:, 2]], axis=1)
            moving_rate[mp.index] = np.stack([dn[:, 0], dn[:, 1], -dn[:, 1], dn[:, 2]], axis=1)
        seg_blocks = blocks[:, self._pt_seg]  # (n, P, 4, 3)
        r = np.einsum("npk,npkd->npd", coef, seg_blocks)
        return {"blocks": blocks, "theta": theta, "grad_theta": grad_theta, "coef": coef,
                "moving_rate": moving_rate, "seg_blocks": seg_blocks, "r": r}

    def _cylinder_frames(self, blocks: NDArray[np.float64], spans: NDArray[np.intp]
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Axis points and (unnormalised) axis directions of the spans' cylinders."""
        cyl = self._sp_cyl[spans]
        cb = blocks[:, self._cyl_seg[cyl]]  # (n, W, 4, 3)
        return (np.einsum("wk,nwkd->nwd", self._cyl_centre[cyl], cb),
                np.einsum("wk,nwkd->nwd", self._cyl_axis[cyl], cb))

    def _sides(self, q: NDArray[np.float64], pelvis_q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Side (±1) of each wrapped span's cylinder that its straight segment passes on
        at one configuration (``(1, 48)``, ``(1, 12)``); 0 for other spans."""
        pts = self._points(q, pelvis_q)
        sides = np.zeros(self._sp_a.size)
        spans = np.flatnonzero(self._sp_cyl >= 0)
        if spans.size:
            centre, axis = self._cylinder_frames(pts["blocks"], spans)
            a = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
            rp = pts["r"][:, self._sp_a[spans]] - centre
            rs = pts["r"][:, self._sp_b[spans]] - centre
            # sense of rotation about the axis from P to S
            turn = np.einsum("nwd,nwd->nw", np.cross(rp, rs), a)[0]
            sides[spans] = np.where(turn >= 0.0, 1.0, -1.0)
        return sides

    def _evaluate(self, q: NDArray[np.float64], pelvis_q: NDArray[np.float64],
                  want_l: bool) -> PathState:
        n = q.shape[0]
        pts = self._points(q, pelvis_q)
        blocks, theta, grad_theta = pts["blocks"], pts["theta"], pts["grad_theta"]
        coef, moving_rate, seg_blocks, r = pts["coef"], pts["moving_rate"], pts["seg_blocks"], pts["r"]

        ra, rb = r[:, self._sp_a], r[:, self._sp_b]
        d = rb - ra
        span_len = np.linalg.norm(d, axis=-1)
        if np.any(span_len <= 1e-9):
            frame, span = np.argwhere(span_len <= 1e-9)[0]
            line = self.line_names[self._var_line[self._sp_var[span]]]
            raise ModelError(f"line {line}: two consecutive path points coincide at frame {frame}")
        e = d / span_len[..., None]
        e_in, e_out = e, e
        n_spans = self._sp_a.size
        wrapped = np.zeros((n, n_spans), dtype=bool)
        reduced = np.zeros((n, n_spans), dtype=bool)
        cyl_spans = np.flatnonzero(self._sp_cyl >= 0)
        wrap = None
        axis = None
        if cyl_spans.size:
            cyl = self._sp_cyl[cyl_spans]
            centre, axis = self._cylinder_frames(blocks, cyl_spans)
            wrap = wrap_cylinder(ra[:, cyl_spans], rb[:, cyl_spans], centre, axis,
                                 self._cyl_radius[cyl][None, :], self._sp_side[cyl_spans][None, :],
                                 inside=self.wrap_inside)
            span_len = span_len.copy()
            span_len[:, cyl_spans] = wrap.length
            e_in, e_out = e.copy(), e.copy()
            e_in[:, cyl_spans] = wrap.e_in
            e_out[:, cyl_spans] = wrap.e_out
            wrapped[:, cyl_spans] = wrap.wrapped
            reduced[:, cyl_spans] = wrap.shrunk | wrap.inside

        n_var = self.n_variants
        var_len = _segment_sum(span_len, self._sp_var, n_var)
        weights, dweights = self._variant_weights(theta)
        lengths = _line_sum(var_len * weights, self._var_line, self.n_lines)
        wrapped_count = _line_sum(_segment_sum(wrapped.astype(float), self._sp_var, n_var),
                                  self._var_line, self.n_lines).round().astype(int)
        reduced_count = _line_sum(_segment_sum(reduced.astype(float), self._sp_var, n_var),
                                  self._var_line, self.n_lines).round().astype(int)
        if not want_l:
            return PathState(lengths, None, wrapped_count, reduced_count)

        # ---- pair contributions -> L of each compiled path
        ends = self._ends
        dirs = [e_in[:, ends["a_span"]] * ends["a_sign"][None, :, None],
                e_out[:, ends["b_span"]] * ends["b_sign"][None, :, None],
                e[:, ends["s_span"]] * ends["s_sign"][None, :, None]]
        coefs = [coef[:, ends["a_point"]], coef[:, ends["b_point"]], coef[:, ends["s_point"]]]
        if cyl_spans.size:
            assert wrap is not None
            # tangent points, as points fixed in the cylinder's segment
            tw = ends["t_wpos"]
            tb = blocks[:, ends["t_seg"]]  # (n, T, 4, 3)
            basis = np.stack([tb[:, :, 0], tb[:, :, 1] - tb[:, :, 2], tb[:, :, 3]], axis=-1)
            n1 = np.linalg.solve(basis, (wrap.t1[:, tw] - tb[:, :, 1])[..., None])[..., 0]
            n2 = np.linalg.solve(basis, (wrap.t2[:, tw] - tb[:, :, 1])[..., None])[..., 0]
            span_t = cyl_spans[tw]
            dirs += [-e_in[:, span_t], e_out[:, span_t]]
            coefs += [_point_coefficients(n1), _point_coefficients(n2)]
            # end points near the surface: reduced radius −(∂ℓ/∂dP)∇dP − (∂ℓ/∂dS)∇dS
            # (or lifted end points): the length's dependence on w = (P − C) ⊥ axis
            gp, gs = wrap.grad_p, wrap.grad_s  # (n, W, 3)
            axis_norm = np.linalg.norm(axis, axis=-1)[..., None]
            ga = -wrap.grad_axis / axis_norm
            pw, sw, cw = ends["rp_wpos"], ends["rs_wpos"], ends["rc_wpos"]
            dirs += [-gp[:, pw], -gs[:, sw], (gp + gs)[:, cw], ga[:, cw]]
            coefs += [coef[:, self._sp_a[cyl_spans[pw]]], coef[:, self._sp_b[cyl_spans[sw]]],
                      np.broadcast_to(self._cyl_centre[self._sp_cyl[cyl_spans[cw]]], (n, cw.size, 4)),
                      np.broadcast_to(self._cyl_axis[self._sp_cyl[cyl_spans[cw]]], (n, cw.size, 4))]
        contributions = np.concatenate(
            [(c[..., :, None] * dvec[..., None, :]).reshape(n, -1) for c, dvec in zip(coefs, dirs)],
            axis=1,
        )
        lv = np.asarray(ends["scatter"] @ contributions.T).T.reshape(n, N_Q, n_var)

        # ---- coordinate terms: moving points and conditional blending
        coord_terms = np.zeros((n, len(self._coordinates), n_var))
        for mp in self._moving:
            rate = np.einsum("nk,nkd->nd", moving_rate[mp.index], seg_blocks[:, mp.index])
            for span in np.flatnonzero(self._sp_a == mp.index):
                coord_terms[:, mp.coordinate, self._sp_var[span]] -= np.sum(e_in[:, span] * rate, axis=1)
            for span in np.flatnonzero(self._sp_b == mp.index):
                coord_terms[:, mp.coordinate, self._sp_var[span]] += np.sum(e_out[:, span] * rate, axis=1)
        dl_dtheta = (_line_sum(coord_terms * weights[:, None, :], self._var_line, self.n_lines)
                     + _line_sum(dweights * var_len[:, None, :], self._var_line, self.n_lines))
        L = _line_sum(lv * weights[:, None, :], self._var_line, self.n_lines)
        if self._coordinates:
            L -= np.einsum("ncq,ncl->nql", grad_theta, dl_dtheta)
        return PathState(lengths, L, wrapped_count, reduced_count)

    def _variant_weights(self, theta: NDArray[np.float64]
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(n, V)`` weights of the compiled paths and ``(n, n_coords, V)`` derivatives."""
        n = theta.shape[0]
        n_var = self.n_variants
        weights = np.ones((n, n_var))
        dweights = np.zeros((n, len(self._coordinates), n_var))
        if self._cond_lo.size == 0:
            return weights, dweights
        band = np.radians(self.switch_band_deg)
        th = theta[:, self._cond_coord]  # (n, C)
        s_lo, ds_lo = _smoothstep((th - self._cond_lo) / band + 0.5)
        s_hi, ds_hi = _smoothstep((self._cond_hi - th) / band + 0.5)
        s = s_lo * s_hi
        ds = (ds_lo * s_hi - s_lo * ds_hi) / band
        for v, conds in enumerate(self._var_conds):
            if not conds:
                continue
            factors = [(s[:, k] if active else 1.0 - s[:, k]) for k, active in conds]
            derivs = [(ds[:, k] if active else -ds[:, k]) for k, active in conds]
            weights[:, v] = np.prod(factors, axis=0)
            for j, (k, _) in enumerate(conds):
                others = np.prod([f for i, f in enumerate(factors) if i != j], axis=0) if len(conds) > 1 else 1.0
                dweights[:, self._cond_coord[k], v] += derivs[j] * others
        return weights, dweights


def _smoothstep(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """C¹ smoothstep 3x² − 2x³ clipped to [0, 1], and its derivative."""
    xc = np.clip(x, 0.0, 1.0)
    inside = (x > 0.0) & (x < 1.0)
    return xc * xc * (3.0 - 2.0 * xc), np.where(inside, 6.0 * xc * (1.0 - xc), 0.0)


def _point_coefficients(n: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., 4)`` coefficients [n1, 1 + n2, −n2, n3] of a point's N(n)."""
    return np.stack([n[..., 0], 1.0 + n[..., 1], -n[..., 1], n[..., 2]], axis=-1)


def _segment_sum(x: NDArray[np.float64], group: NDArray[np.intp], n_groups: int) -> NDArray[np.float64]:
    """Sum the last axis of ``x`` by ``group``: ``(..., n_groups)``."""
    matrix = sp.csr_matrix((np.ones(group.size), (group, np.arange(group.size))),
                           shape=(n_groups, group.size))
    flat = x.reshape(-1, group.size)
    return np.asarray(matrix @ flat.T).T.reshape(x.shape[:-1] + (n_groups,))


def _line_sum(x: NDArray[np.float64], var_line: NDArray[np.intp], n_lines: int) -> NDArray[np.float64]:
    """Sum compiled paths (contiguous per line) into lines along the last axis."""
    if var_line.size == n_lines:
        return x
    starts = np.flatnonzero(np.r_[True, np.diff(var_line) != 0])
    return np.add.reduceat(x, starts, axis=-1)




# --------------------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------------------


def _open_limit(geometry: MuscleGeometry, point: PathPoint) -> tuple[float, float]:
    """The conditional range with limits at (or beyond) the coordinate range made open."""
    assert point.active_range is not None and point.coordinate is not None
    lo, hi = point.active_range
    coord = geometry.coordinates.get(point.coordinate)
    if coord is not None:
        c_lo, c_hi = coord.range
        if lo <= c_lo + 1e-9:
            lo = -np.inf
        if hi >= c_hi - 1e-9:
            hi = np.inf
    return lo, hi


def _untwisted_over_range(point: PathPoint, bone: Any, geometry: MuscleGeometry) -> bool:
    """True when a moving point stays, over its coordinate's range, where the bone's twist
    is zero (Delp's quadriceps insertions lie above the knee end of the twisted tibia)."""
    (name,) = {f.coordinate for f in point.functions or () if f.coordinate is not None}
    coord = geometry.coordinates.get(name)
    if coord is None:
        return False
    values = np.linspace(coord.range[0], coord.range[1], 101)
    locations = point.location({name: values}) + bone.hosted[point.segment]
    return bool(np.array_equal(bone.untwisted(locations), locations))


def _delp_patella_insertion(
    point: PathPoint, registration: GeometryRegistration, model: LowerLimbModel,
    reference: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> NDArray[np.float64]:
    """n-coordinates in the patella of Delp's moving quadriceps insertion at full
    extension, placed at the model's reference pose."""
    q_ref, _ = reference
    location = point.location({name: np.array(0.0) for name in point.coordinates})
    n_shank = registration.to_n(point.segment, location)
    shank = q_ref[segment_slice("shank")]
    u, rp, rd, w = shank[0:3], shank[3:6], shank[6:9], shank[9:12]
    r = rp + n_shank[0] * u + n_shank[1] * (rp - rd) + n_shank[2] * w
    patella = q_ref[segment_slice("patella")]
    return n_from_positions(patella[None], r[None])[0]


def muscle_paths(
    subject: SubjectModel,
    geometry: MuscleGeometry,
    registration: GeometryRegistration | None = None,
    *,
    switch_band_deg: float = 20.0,
    quadriceps: QuadricepsRouting = "patella",
    wrapping: bool = True,
    wrap_inside: InsideTreatment = "lift",
) -> MusclePaths:
    """Register (if needed) and compile the lines of action of ``geometry`` on a subject.

    Parameters
    ----------
    subject
        The subject model.
    geometry
        ``load_geometry("tlem2")`` or ``load_geometry("delp1990")``.
    registration
        A registration of ``geometry`` on ``subject`` (default: :func:`register_geometry`).
    switch_band_deg
        Width of the band over which a conditional point fades in or out, degrees
        (> 0).
    quadriceps
        ``"patella"``: Delp's quadriceps insert on the model's patella (module
        docstring); ``"tibia"``: Delp's original moving insertions on the tibia.
        Ignored for geometries with a patella.
    wrapping
        Use the source's wrapping cylinders (TLEM); False leaves every segment straight.
    wrap_inside
        ``"lift"`` (default): an end point near or inside a cylinder is lifted onto its
        surface; ``"shrink"``: the cylinder's radius is reduced instead (before 2026-12;
        it cancels most of TLEM's psoas moment arm in hip extension, see
        :mod:`musclecontrib.model.wrapping`).

    Returns
    -------
    MusclePaths

    Raises
    ------
    ModelError
        For a path point on an unregistered segment, a point depending on a coordinate
        the model cannot provide, or a line wrapping over more than one cylinder.
    """
    if not switch_band_deg > 0:
        raise ModelError(f"switch_band_deg must be > 0, got {switch_band_deg!r}")
    if quadriceps not in ("patella", "tibia"):
        raise ModelError(f"quadriceps routing must be 'patella' or 'tibia', got {quadriceps!r}")
    if wrap_inside not in ("lift", "shrink"):
        raise ModelError(f"wrap_inside must be 'lift' or 'shrink', got {wrap_inside!r}")
    model = subject.model
    reg = registration or register_geometry(subject, geometry)
    if reg.geometry_name != geometry.name:
        raise ModelError(f"registration is for {reg.geometry_name!r}, not {geometry.name!r}")
    seg_index = {name: i for i, name in enumerate(_SEGMENTS)}
    has_patella = any(s.model_segment == "patella" for s in geometry.segments.values())
    reroute = quadriceps == "patella" and not has_patella
    reference = neutral_pose(model) if reroute else None
    notes: list[str] = []

    coordinates: list[str] = []

    def coordinate_index(name: str, line: LineOfAction) -> int:
        if name not in _SOURCE_COORDINATES:
            raise ModelError(f"line {line.name}: depends on coordinate {name!r}, which the model "
                             f"does not provide (supported: {', '.join(_SOURCE_COORDINATES)})")
        if name not in coordinates:
            coordinates.append(name)
        return coordinates.index(name)

    pt_seg: list[int] = []
    pt_coef: list[NDArray[np.float64]] = []
    moving: list[_MovingPoint] = []
    cond_coord: list[int] = []
    cond_lo: list[float] = []
    cond_hi: list[float] = []
    sp_a: list[int] = []
    sp_b: list[int] = []
    sp_var: list[int] = []
    sp_cyl: list[int] = []
    var_line: list[int] = []
    var_conds: list[tuple[tuple[int, bool], ...]] = []
    cylinders: dict[str, int] = {}
    cyl_seg: list[int] = []
    cyl_centre: list[NDArray[np.float64]] = []
    cyl_axis: list[NDArray[np.float64]] = []
    cyl_radius: list[float] = []
    rerouted: list[str] = []

    def cylinder_index(name: str) -> int:
        if name not in cylinders:
            surface = geometry.wrapping_surfaces[name]
            if surface.shape != "cylinder":
                raise ModelError(f"wrapping surface {name!r}: shape {surface.shape!r} is not supported")
            bone = reg.bone(surface.segment)
            if bone.twist_rad != 0.0:
                raise ModelError(f"wrapping surface {name!r} is on a twisted bone ({bone.host})")
            n_c = reg.to_n(surface.segment, surface.centre)
            n_a = reg.direction_to_n(surface.segment, surface.axis)
            cylinders[name] = len(cyl_seg)
            cyl_seg.append(seg_index[bone.model_segment])
            cyl_centre.append(_point_coefficients(n_c))
            cyl_axis.append(np.array([n_a[0], n_a[1], -n_a[1], n_a[2]]))
            cyl_radius.append(bone.scale * surface.radius_m)
        return cylinders[name]

    for j, line in enumerate(geometry.lines):
        cyl = -1
        if wrapping and line.wrapping:
            if len(line.wrapping) > 1:
                raise ModelError(f"line {line.name}: wrapping over {len(line.wrapping)} surfaces "
                                 "is not supported (one cylinder per line)")
            cyl = cylinder_index(line.wrapping[0])
        points = list(line.points)
        if reroute and line.muscle in _QUADRICEPS and points[-1].kind == "moving":
            assert reference is not None
            n_pat = _delp_patella_insertion(points[-1], reg, model, reference)
            points[-1] = PathPoint(segment=_MODEL_PATELLA, role="insertion", kind="fixed",
                                   xyz=n_pat, note="re-routed to the model's patella")
            rerouted.append(line.name)
        # compile the points of this line
        local: list[int] = []
        conds: list[int] = []
        for point in points:
            idx = len(pt_seg)
            if point.segment == _MODEL_PATELLA:
                assert point.xyz is not None
                pt_seg.append(seg_index["patella"])
                pt_coef.append(_point_coefficients(np.asarray(point.xyz)))
            else:
                bone = reg.bone(point.segment)
                pt_seg.append(seg_index[bone.model_segment])
                if point.kind == "moving":
                    assert point.functions is not None
                    names = {f.coordinate for f in point.functions if f.coordinate is not None}
                    if len(names) != 1:
                        raise ModelError(f"line {line.name}: a moving point must depend on one "
                                         f"coordinate, got {sorted(names)}")
                    if bone.twist_rad != 0.0 and not _untwisted_over_range(point, bone, geometry):
                        raise ModelError(f"line {line.name}: moving point on a twisted part of a bone")
                    b_inv = reg.segment_geometry_B_inv[bone.model_segment]
                    a_mat = b_inv @ (bone.scale * bone.rotation)
                    b_vec = b_inv @ (bone.scale * bone.rotation @ bone.hosted[point.segment]
                                     + bone.translation)
                    moving.append(_MovingPoint(idx, coordinate_index(names.pop(), line),
                                               point.functions, a_mat, b_vec))
                    pt_coef.append(np.zeros(4))
                else:
                    assert point.xyz is not None
                    pt_coef.append(_point_coefficients(reg.to_n(point.segment, point.xyz)))
                if point.kind == "conditional":
                    assert point.coordinate is not None
                    lo, hi = _open_limit(geometry, point)
                    cond_coord.append(coordinate_index(point.coordinate, line))
                    cond_lo.append(lo)
                    cond_hi.append(hi)
                    conds.append(len(cond_lo) - 1)
            local.append(idx)
        # variants: all subsets of the conditional points
        cond_positions = [k for k, p in enumerate(points) if p.kind == "conditional"]
        for mask in range(2 ** len(cond_positions)):
            active = {cond_positions[i] for i in range(len(cond_positions)) if mask >> i & 1}
            path = [local[k] for k, p in enumerate(points) if p.kind != "conditional" or k in active]
            v = len(var_line)
            var_line.append(j)
            var_conds.append(tuple((conds[i], bool(mask >> i & 1)) for i in range(len(cond_positions))))
            for a, b in zip(path[:-1], path[1:]):
                sp_a.append(a)
                sp_b.append(b)
                sp_var.append(v)
                sp_cyl.append(cyl)
    if rerouted:
        notes.append(f"Quadriceps lines re-routed to insert on the model's patella: {', '.join(rerouted)} "
                     "(Delp's moving tibial insertion at full extension, at the model's reference pose).")
    if cond_lo:
        notes.append(f"{len(cond_lo)} conditional points fade in/out over a {switch_band_deg:g}° band "
                     "around their switching angles.")
    if moving:
        notes.append(f"{len(moving)} moving points follow their splines of the knee angle; L includes "
                     "their ∂ℓ/∂θ·∂θ/∂Q term.")
    if cylinders:
        notes.append(f"Wrapping over {len(cylinders)} cylinders ({', '.join(cylinders)}), "
                     "shortest path (tangent points, helical arc).")
    elif geometry.wrapping_surfaces and not wrapping:
        notes.append("Wrapping surfaces ignored (wrapping=False): straight segments.")

    arrays = dict(
        _pt_seg=np.asarray(pt_seg, dtype=np.intp),
        _pt_coef=np.asarray(pt_coef, dtype=float).reshape(-1, 4),
        _sp_a=np.asarray(sp_a, dtype=np.intp),
        _sp_b=np.asarray(sp_b, dtype=np.intp),
        _sp_var=np.asarray(sp_var, dtype=np.intp),
        _sp_cyl=np.asarray(sp_cyl, dtype=np.intp),
        _var_line=np.asarray(var_line, dtype=np.intp),
        _cond_coord=np.asarray(cond_coord, dtype=np.intp),
        _cond_lo=np.asarray(cond_lo, dtype=float),
        _cond_hi=np.asarray(cond_hi, dtype=float),
        _cyl_seg=np.asarray(cyl_seg, dtype=np.intp),
        _cyl_centre=np.asarray(cyl_centre, dtype=float).reshape(-1, 4),
        _cyl_axis=np.asarray(cyl_axis, dtype=float).reshape(-1, 4),
        _cyl_radius=np.asarray(cyl_radius, dtype=float),
    )
    ends = _compile_ends(arrays["_pt_seg"], arrays["_sp_a"], arrays["_sp_b"], arrays["_sp_var"],
                         arrays["_sp_cyl"], arrays["_cyl_seg"], len(var_line))
    paths = MusclePaths(
        geometry=geometry, registration=reg, model=model,
        line_names=geometry.line_names, muscle_names=geometry.muscle_names,
        switch_band_deg=float(switch_band_deg), quadriceps=quadriceps, wrapping=bool(wrapping),
        wrap_inside=wrap_inside,
        notes=tuple(notes), _moving=tuple(moving), _coordinates=tuple(coordinates),
        _var_conds=tuple(var_conds), _ends=ends, _sp_side=np.zeros(len(sp_a)), **arrays,
    )
    if cylinders:
        # each wrapped span keeps the side its straight segment passes on at the neutral pose
        q_ref, p_ref = reference if reference is not None else neutral_pose(model)
        paths = replace(paths, _sp_side=paths._sides(q_ref[None], p_ref[None]))
    return paths


def _compile_ends(pt_seg: NDArray[np.intp], sp_a: NDArray[np.intp], sp_b: NDArray[np.intp],
                  sp_var: NDArray[np.intp], sp_cyl: NDArray[np.intp], cyl_seg: NDArray[np.intp],
                  n_var: int) -> dict[str, Any]:
    """Which span ends contribute to which block of ``L``, and the scatter matrix.

    End groups, in the order the contributions are stacked: ``a`` (start point, along
    ``e_in``), ``b`` (end point, along ``−e_out``), ``s`` (same-segment correction of a
    wrapped span: ``−N_aᵀe + N_bᵀe``), then for the wrapped spans the tangent points
    ``T1`` (``−e_in``) and ``T2`` (``+e_out``) and the reduced-radius terms at the end
    points, the cylinder centre and its axis. Pelvis ends are dropped.
    """
    seg_a, seg_b = pt_seg[sp_a], pt_seg[sp_b]
    wrapped = sp_cyl >= 0
    keep_straight = seg_a != seg_b
    a_mask = (keep_straight | wrapped) & (seg_a != _PELVIS)
    b_mask = (keep_straight | wrapped) & (seg_b != _PELVIS)
    same = wrapped & ~keep_straight & (seg_a != _PELVIS)
    a_span = np.flatnonzero(a_mask)
    b_span = np.flatnonzero(b_mask)
    s_idx = np.flatnonzero(same)
    # same-segment correction: −N_a e + N_b e, two ends per span
    s_span = np.concatenate([s_idx, s_idx])
    s_point = np.concatenate([sp_a[s_idx], sp_b[s_idx]])
    s_sign = np.concatenate([-np.ones(s_idx.size), np.ones(s_idx.size)])
    w_spans = np.flatnonzero(wrapped)
    c_seg = cyl_seg[sp_cyl[w_spans]] if w_spans.size else np.zeros(0, dtype=np.intp)
    w_var = sp_var[w_spans]
    # positions among the wrapped spans (the order of wrap_cylinder's outputs)
    t_wpos = np.flatnonzero(c_seg != _PELVIS)
    rp_wpos = np.flatnonzero(seg_a[w_spans] != _PELVIS)
    rs_wpos = np.flatnonzero(seg_b[w_spans] != _PELVIS)
    groups = [
        (pt_seg[sp_a[a_span]], sp_var[a_span]),
        (pt_seg[sp_b[b_span]], sp_var[b_span]),
        (pt_seg[s_point], sp_var[s_span]),
        (c_seg[t_wpos], w_var[t_wpos]),  # T1
        (c_seg[t_wpos], w_var[t_wpos]),  # T2
        (seg_a[w_spans][rp_wpos], w_var[rp_wpos]),  # reduced radius: P
        (seg_b[w_spans][rs_wpos], w_var[rs_wpos]),  # S
        (c_seg[t_wpos], w_var[t_wpos]),  # cylinder centre
        (c_seg[t_wpos], w_var[t_wpos]),  # cylinder axis
    ]
    segs = np.concatenate([g[0] for g in groups]).astype(np.intp)
    vars_ = np.concatenate([g[1] for g in groups]).astype(np.intp)
    n_ends = segs.size
    rows = (np.arange(n_ends)[:, None] * 12 + np.arange(12)[None, :]).ravel()
    cols = ((12 * segs[:, None] + np.arange(12)[None, :]) * n_var + vars_[:, None]).ravel()
    scatter = sp.csr_matrix((np.ones(rows.size), (cols, rows)), shape=(N_Q * n_var, 12 * n_ends))
    return {
        "a_span": a_span, "a_point": sp_a[a_span], "a_sign": np.ones(a_span.size),
        "b_span": b_span, "b_point": sp_b[b_span], "b_sign": -np.ones(b_span.size),
        "s_span": s_span, "s_point": s_point, "s_sign": s_sign,
        "t_wpos": t_wpos, "t_seg": c_seg[t_wpos],
        "rp_wpos": rp_wpos, "rs_wpos": rs_wpos, "rc_wpos": t_wpos,
        "scatter": scatter,
    }


# --------------------------------------------------------------------------------------
# Module-level API
# --------------------------------------------------------------------------------------


def path_state(q: ArrayLike, pelvis_q: ArrayLike, paths: MusclePaths) -> PathState:
    """Lengths and lever arms in one pass (see :meth:`MusclePaths.state`)."""
    return paths.state(q, pelvis_q)


def lever_arms(q: ArrayLike, pelvis_q: ArrayLike, paths: MusclePaths) -> NDArray[np.float64]:
    """Lever-arm matrix ``L(Q)``, ``(n_frames, 48, n_lines)``.

    Parameters
    ----------
    q
        ``(n_frames, 48)`` natural coordinates, m.
    pelvis_q
        ``(n_frames, 12)`` pelvis coordinates, m.
    paths
        Compiled lines of action (:func:`muscle_paths`).

    Returns
    -------
    ndarray
        Column *j* is ``−∂ℓ_j/∂Q`` (dimensionless for the point blocks, m for the
        direction blocks u and w); the generalised muscle force is ``L @ f``.
    """
    state = paths.state(q, pelvis_q)
    assert state.L is not None
    return state.L


def muscle_lengths(q: ArrayLike, pelvis_q: ArrayLike, paths: MusclePaths) -> NDArray[np.float64]:
    """Muscle–tendon (path) lengths, ``(n_frames, n_lines)``, m."""
    return paths.state(q, pelvis_q, lever_arms=False).lengths


@dataclass(frozen=True)
class MomentArms:
    """Moment arms of the lines about the model's joint angles.

    Attributes
    ----------
    values
        ``(n_frames, n_angles, n_lines)`` moment arms ``−∂ℓ/∂θ``, m (positive: the line
        tends to increase the angle).
    angles
        Names of the angles (``hip_flexion`` …), in the order of axis 1.
    angles_rad
        ``(n_frames, n_angles)`` the joint angles, rad.
    line_names, muscle_names
        Names of the lines and muscles.
    line_muscle_index
        ``(n_lines,)`` muscle of each line.
    lengths
        ``(n_frames, n_lines)`` path lengths, m.
    """

    values: NDArray[np.float64]
    angles: tuple[str, ...]
    angles_rad: NDArray[np.float64]
    line_names: tuple[str, ...]
    muscle_names: tuple[str, ...]
    line_muscle_index: NDArray[np.intp]
    lengths: NDArray[np.float64]

    def angle_index(self, name: str) -> int:
        """Position of angle ``name`` on axis 1 of :attr:`values`."""
        if name not in self.angles:
            raise ModelError(f"no moment arm about {name!r}; angles: {', '.join(self.angles)}")
        return self.angles.index(name)

    def of_line(self, line: str, angle: str) -> NDArray[np.float64]:
        """``(n_frames,)`` moment arm of one line about one angle, m."""
        if line not in self.line_names:
            raise ModelError(f"no line {line!r}")
        return self.values[:, self.angle_index(angle), self.line_names.index(line)]

    def per_muscle(self) -> NDArray[np.float64]:
        """``(n_frames, n_angles, n_muscles)``: mean moment arm of each muscle's lines, m."""
        counts = np.bincount(self.line_muscle_index, minlength=len(self.muscle_names))
        total = np.zeros(self.values.shape[:2] + (len(self.muscle_names),))
        np.add.at(total, (slice(None), slice(None), self.line_muscle_index), self.values)
        return total / np.maximum(counts, 1)

    def of_muscle(self, muscle: str, angle: str) -> NDArray[np.float64]:
        """``(n_frames,)`` mean moment arm of a muscle's lines about one angle, m."""
        if muscle not in self.muscle_names:
            raise ModelError(f"no muscle {muscle!r}; muscles: {', '.join(self.muscle_names)}")
        return self.per_muscle()[:, self.angle_index(angle), self.muscle_names.index(muscle)]


def constrained_motion(model: LowerLimbModel, q: ArrayLike, pelvis_q: ArrayLike,
                       angles: Sequence[str] | None = None) -> NDArray[np.float64]:
    """``∂Q/∂θ``: admissible motions that change one joint angle each, the others fixed.

    Parameters
    ----------
    model
        The lower-limb model.
    q, pelvis_q
        ``(n_frames, 48)``, ``(n_frames, 12)`` a configuration on the constraint manifold.
    angles
        The angles (default :func:`model_angles`); as many as the model's DoF.

    Returns
    -------
    ndarray of shape (n_frames, 48, n_angles)
        Column *i*: ``δQ`` per rad of angle *i* (``K·δQ = 0``).
    """
    q2, p2 = _as_frames(q, pelvis_q)
    names = list(angles) if angles is not None else list(model_angles(model))
    k = model.jacobian(q2, p2)  # (n, m, 48)
    m = k.shape[1]
    # Kᵀ = Q R: the last 48 − m columns of Q are an orthonormal basis of the null space
    basis, r = np.linalg.qr(np.swapaxes(k, 1, 2), mode="complete")
    diag = np.abs(np.diagonal(r[:, :m, :m], axis1=1, axis2=2))
    deficient = diag.min(axis=1) <= 1e-10 * diag.max(axis=1)
    if np.any(deficient):
        bad = np.flatnonzero(deficient)
        raise ModelError(f"constraint Jacobian is rank deficient at frames {bad[:10].tolist()}")
    z = basis[:, :, m:]  # (n, 48, dof)
    if z.shape[2] != len(names):
        raise ModelError(f"the model has {z.shape[2]} DoF but {len(names)} angles were given")
    _, jac = joint_angle_jacobian(model, q2, p2, names)
    a = jac @ z  # (n, k, dof)
    return z @ np.linalg.inv(a)


def moment_arms(q: ArrayLike, pelvis_q: ArrayLike, paths: MusclePaths,
                angles: Sequence[str] | None = None) -> MomentArms:
    """Moment arms ``r = −∂ℓ/∂θ = Lᵀ·∂Q/∂θ`` of every line (module docstring).

    Parameters
    ----------
    q
        ``(n_frames, 48)`` natural coordinates on the constraint manifold, m.
    pelvis_q
        ``(n_frames, 12)`` pelvis coordinates, m.
    paths
        Compiled lines of action.
    angles
        Joint angles (default: the model's 5 or 6 DoF angles).

    Returns
    -------
    MomentArms
    """
    q2, p2 = _as_frames(q, pelvis_q)
    names = tuple(angles) if angles is not None else model_angles(paths.model)
    state = paths.state(q2, p2)
    assert state.L is not None
    motion = constrained_motion(paths.model, q2, p2, names)
    values = np.einsum("nql,nqk->nkl", state.L, motion)
    theta, _ = joint_angle_jacobian(paths.model, q2, p2, names)
    return MomentArms(values=values, angles=names, angles_rad=theta, line_names=paths.line_names,
                      muscle_names=paths.muscle_names,
                      line_muscle_index=np.asarray(paths.geometry.line_muscle_index),
                      lengths=state.lengths)


def pose_at_angles(
    model: LowerLimbModel,
    angles_rad: Mapping[str, ArrayLike],
    *,
    tol: float = 1e-12,
    max_iter: int = 30,
    max_step_deg: float = 10.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Configurations of the model at given joint angles (pelvis at the lab origin).

    Solves ``φ(Q) = 0`` and ``θ(Q) = θ*`` for the model's angles (48 equations) by
    Newton's method, vectorised over poses, continuing from :func:`neutral_pose` in steps
    of at most ``max_step_deg``.

    Parameters
    ----------
    model
        The lower-limb model.
    angles_rad
        ``{angle name: (n,) or scalar}`` target angles, rad (names of
        :func:`model_angles`; missing angles are 0).
    tol
        Stopping threshold on the residual.
    max_iter
        Newton iterations per continuation step at most.
    max_step_deg
        Largest change of any angle per continuation step, degrees.

    Returns
    -------
    q : ndarray of shape (n, 48)
    pelvis_q : ndarray of shape (n, 12)

    Raises
    ------
    ModelError
        For unknown angle names or when Newton's method does not converge.
    """
    names = model_angles(model)
    unknown = sorted(set(angles_rad) - set(names))
    if unknown:
        raise ModelError(f"pose_at_angles: unknown angles {unknown}; the model's angles: {', '.join(names)}")
    values = np.broadcast_arrays(*[np.atleast_1d(np.asarray(angles_rad.get(n, 0.0), dtype=float))
                                   for n in names])
    target = np.stack(values, axis=1)  # (n, k)
    n = target.shape[0]
    q0, p0 = neutral_pose(model)
    q = np.repeat(q0[None], n, axis=0)
    p = np.repeat(p0[None], n, axis=0)
    steps = max(1, int(np.ceil(np.degrees(np.max(np.abs(target), initial=0.0)) / max_step_deg)))
    for step in range(1, steps + 1):
        goal = target * step / steps
        for _ in range(max_iter):
            theta, jac = joint_angle_jacobian(model, q, p, names)
            phi, k = model.constraints.phi_and_jacobian(q, p)
            residual = np.concatenate([phi, theta - goal], axis=1)
            if np.max(np.abs(residual)) < tol:
                break
            q = q - np.linalg.solve(np.concatenate([k, jac], axis=1), residual[..., None])[..., 0]
        else:
            raise ModelError(f"pose_at_angles: Newton's method did not converge (residual "
                             f"{np.max(np.abs(residual)):.1e})")
    return q, p


def patellar_tendon_moment_arm(model: LowerLimbModel, q: ArrayLike, pelvis_q: ArrayLike
                               ) -> NDArray[np.float64]:
    """Knee-flexion moment arm of the patellar tendon, m (negative: extensor).

    The tendon line runs from the patella's ``rD`` to its tibial point; its moment arm
    is ``−∂ℓ/∂θ_knee`` along the model's knee motion with the patella held fixed to the
    femur (the distance of the tendon line from the tibiofemoral instantaneous axis, as
    the patellar-tendon moment arm is usually measured).

    Parameters
    ----------
    model
        The lower-limb model.
    q, pelvis_q
        ``(n_frames, 48)`` and ``(n_frames, 12)`` configurations on the constraint manifold.

    Returns
    -------
    ndarray of shape (n_frames,)
    """
    q2, p2 = _as_frames(q, pelvis_q)
    n = q2.shape[0]
    shank = q2[:, segment_slice("shank")]
    thigh = q2[:, segment_slice("thigh")]
    patella = q2[:, segment_slice("patella")]
    s_tib = model.alignment["knee"].T @ np.asarray(model.parameters.tibia_tendon, dtype=float)
    n_tib = model.segments["shank"].B_inv @ s_tib
    r_tib = (shank[:, 3:6] + n_tib[0] * shank[:, 0:3] + n_tib[1] * (shank[:, 3:6] - shank[:, 6:9])
             + n_tib[2] * shank[:, 9:12])
    apex = patella[:, 6:9]
    n_apex = n_from_positions(thigh, apex)  # the apex, as a point of the thigh
    d = r_tib - apex
    e = d / np.linalg.norm(d, axis=1, keepdims=True)
    lever = np.zeros((n, N_Q))
    lever[:, segment_slice("shank")] = -(_point_coefficients(np.broadcast_to(n_tib, (n, 3)))[:, :, None]
                                         * e[:, None, :]).reshape(n, 12)
    lever[:, segment_slice("thigh")] = (_point_coefficients(n_apex)[:, :, None] * e[:, None, :]).reshape(n, 12)
    motion = constrained_motion(model, q2, p2, model_angles(model))
    knee = model_angles(model).index("knee_flexion")
    return np.einsum("nq,nq->n", lever, motion[:, :, knee])
