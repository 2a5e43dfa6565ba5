"""Poses of the lower-limb model built from the model alone (no markers).

- :func:`reference_q`: the reference pose at which the joint constants of METHOD.md §3
  are defined (femur, tibia and foot SCS aligned up to the model's alignment rotations);
  it satisfies every constraint exactly. The muscle geometry is registered at it and
  the kinematics start from it.
- :func:`initial_patella_q`: the patella placed on its hinge so that the patellar tendon
  has its length, for given thigh and shank coordinates (the patella carries no marker).
- :func:`neutral_pose`: the reference pose with the pelvis SCS as the lab frame, solved
  onto the constraints (all joint angles zero with identity alignments); the muscle
  paths are set up at it (:mod:`musclecontrib.model.muscles`).
- :func:`pose_at_angles`: configurations at given joint angles
  (:mod:`musclecontrib.model.angles`), by Newton's method from the neutral pose.

Coordinates are natural coordinates (METHOD.md §2) in the lab frame, m; angles in rad.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.angles import joint_angle_jacobian, model_angles
from musclecontrib.model.joints import LowerLimbModel
from musclecontrib.model.segments import RD, RP, q_from_frame, scs_axes, segment_slice

__all__ = ["initial_patella_q", "neutral_pose", "pose_at_angles", "reference_q"]


def _orthonormalise(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Nearest rotation matrices (polar decomposition), ``(n, 3, 3)``; NaN where the input
    is not finite (a frame whose marker-built segment is missing)."""
    out = np.full(rot.shape, np.nan)
    ok = np.all(np.isfinite(rot), axis=(1, 2))
    if ok.any():
        u, _, vt = np.linalg.svd(rot[ok])
        d = np.sign(np.linalg.det(u @ vt))
        u[:, :, 2] *= d[:, None]
        out[ok] = u @ vt
    return out


# --------------------------------------------------------------- initial guesses
def _rotation_about(axis: NDArray[np.float64], angle: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rodrigues rotations, ``axis (n, 3)`` unit, ``angle (n,)`` → ``(n, 3, 3)``."""
    k = np.zeros((len(axis), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - np.swapaxes(k, 1, 2)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _align(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The smallest rotation taking unit ``a`` onto unit ``b`` (3×3)."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        return np.eye(3)
    rotation: NDArray[np.float64] = _rotation_about((axis / s)[None], np.array([np.arctan2(s, c)]))[0]
    return rotation


def _patella_roots(
    model: LowerLimbModel, thigh_q: NDArray[np.float64], shank_q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], ...]:
    """Both placements of the patella about the femoral hinge axis that satisfy the
    tendon length; returns (rotations R1, lab axis, hinge point, both angles, side signs)."""
    p = model.parameters
    g_t, g_s, g_p = (model.segments[s] for s in ("thigh", "shank", "patella"))
    r_t = _orthonormalise(scs_axes(thigh_q, g_t))
    r_s = _orthonormalise(scs_axes(shank_q, g_s))
    axis = r_t @ p.femur_axis  # (n, 3)
    hinge = thigh_q[:, RD] + r_t @ np.asarray(p.femur_hinge)
    tendon = shank_q[:, RP] + r_s @ (model.alignment["knee"].T @ np.asarray(p.tibia_tendon))
    r1 = r_t @ _align(p.patella_axis, p.femur_axis)  # patella SCS → lab at angle 0
    c = -np.asarray(p.patella_hinge) - np.array([0.0, g_p.length_m, 0.0])  # rD_pat − hinge, SCS
    e = r1 @ c
    e_par = np.sum(e * axis, axis=1, keepdims=True) * axis
    e_perp = e - e_par
    h = hinge - tendon
    a_cos = 2.0 * np.sum(h * e_perp, axis=1)
    b_sin = 2.0 * np.sum(h * np.cross(axis, e_perp), axis=1)
    const = np.sum((h + e_par) ** 2, axis=1) + np.sum(e_perp**2, axis=1) - p.patellar_tendon_length_m**2
    amp = np.hypot(a_cos, b_sin)
    phase = np.arctan2(b_sin, a_cos)
    spread = np.arccos(np.clip(-const / np.where(amp > 0, amp, 1.0), -1.0, 1.0))
    angles = np.stack([phase + spread, phase - spread], axis=1)  # (n, 2)
    angles = (angles + np.pi) % (2 * np.pi) - np.pi
    sides = np.empty_like(angles)
    for j in range(2):
        rot = _rotation_about(axis, angles[:, j]) @ r1
        rd = hinge + rot @ c
        sides[:, j] = np.sign(np.sum(np.cross(rd - hinge, tendon - hinge) * axis, axis=1))
    return r1, axis, hinge, angles, sides


def initial_patella_q(model: LowerLimbModel, thigh_q: ArrayLike, shank_q: ArrayLike) -> NDArray[np.float64]:
    """Place the patella from the femur and tibia: hinge point and axis coincident, patellar
    tendon at its length.

    The patella turns about the femoral hinge axis; of the two angles that give the
    tendon length, the one on the same side of the hinge–tendon line as at the reference
    pose (femur and tibia SCS aligned; there the smaller rotation) is kept. When the
    tendon length cannot be reached, the closest angle is used (MKO corrects it).

    Parameters
    ----------
    model
        The lower-limb model.
    thigh_q, shank_q
        ``(n_frames, 12)`` natural coordinates (e.g. marker-built).

    Returns
    -------
    ndarray
        ``(n_frames, 12)`` patella natural coordinates (rigid for its geometry).
    """
    thigh = np.atleast_2d(np.asarray(thigh_q, dtype=float))
    shank = np.atleast_2d(np.asarray(shank_q, dtype=float))
    ref = reference_q(model, np.zeros(3), np.eye(3), _with_patella=False)
    _, _, _, ref_angles, ref_sides = _patella_roots(
        model, ref[:, segment_slice("thigh")], ref[:, segment_slice("shank")]
    )
    side = ref_sides[0, int(np.argmin(np.abs(ref_angles[0])))]
    r1, axis, hinge, angles, sides = _patella_roots(model, thigh, shank)
    pick = np.where(sides[:, 0] == side, 0, 1)
    angle = angles[np.arange(len(angles)), pick]
    rot = _rotation_about(axis, angle) @ r1
    rp = hinge - rot @ np.asarray(model.parameters.patella_hinge)
    return q_from_frame(rp, rot, model.segments["patella"])


def reference_q(
    model: LowerLimbModel, hip_centre: ArrayLike, thigh_axes: ArrayLike, *, _with_patella: bool = True
) -> NDArray[np.float64]:
    """The reference pose: femur, tibia and foot SCS aligned (up to the model's
    alignment rotations: ``R_shank = R_thigh·A_knee``, ``R_foot = R_shank·A_ankle``),
    ``rD_thigh = rP_shank``, ``rD_shank = rP_foot``, patella by :func:`initial_patella_q`.

    It satisfies every constraint exactly when ``hip_centre`` is the model's hip centre
    (the joint constants are defined at this pose; the universal ankle needs its angle
    to be π/2).

    Parameters
    ----------
    model
        The lower-limb model.
    hip_centre
        ``(n_frames, 3)`` or ``(3,)`` lab position of ``rP_thigh``, m.
    thigh_axes
        ``(n_frames, 3, 3)`` or ``(3, 3)`` SCS → lab rotation, shared by the three segments.

    Returns
    -------
    ndarray
        ``(n_frames, 48)``.
    """
    hip = np.atleast_2d(np.asarray(hip_centre, dtype=float))
    rot = np.asarray(thigh_axes, dtype=float)
    rot = np.broadcast_to(rot[None] if rot.ndim == 2 else rot, (len(hip), 3, 3))
    rot_shank = rot @ model.alignment["knee"]
    rot_foot = rot_shank @ model.alignment["ankle"]
    thigh = q_from_frame(hip, rot, model.segments["thigh"])
    shank = q_from_frame(thigh[:, RD], rot_shank, model.segments["shank"])
    foot = q_from_frame(shank[:, RD], rot_foot, model.segments["foot"])
    if _with_patella:
        patella = initial_patella_q(model, thigh, shank)
    else:
        # Only the thigh and shank of this pose are used (by initial_patella_q itself):
        # the patella is put at the knee, unassembled.
        patella = q_from_frame(thigh[:, RD], rot, model.segments["patella"])
    return np.concatenate([foot, shank, patella, thigh], axis=1)


# ------------------------------------------------------------------------ solvers


def neutral_pose(
    model: LowerLimbModel, *, tol: float = 1e-12, max_iter: int = 30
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
    values = np.broadcast_arrays(*[np.atleast_1d(np.asarray(angles_rad.get(n, 0.0), dtype=float)) for n in names])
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
            raise ModelError(
                f"pose_at_angles: Newton's method did not converge (residual {np.max(np.abs(residual)):.1e})"
            )
    return q, p
