"""The model's joint angles as differentiable functions of the natural coordinates.

θ(Q) are the hip, knee and ankle angles of the lower-limb model with the definitions
and signs of :func:`musclecontrib.joint_angles.joint_angles_deg` (ISB Z–X–Y Cardan
angles of the distal SCS in the proximal one; knee flexion positive), in rad;
:func:`joint_angle_jacobian` gives them with their analytic gradient ``∂θ/∂Q``, and
:func:`constrained_motion` the admissible motions ``∂Q/∂θ`` that change one angle each.
The model's angles (:func:`model_angles`) are hip flexion, adduction and internal
rotation, knee flexion and ankle dorsiflexion (5 DoF; the universal ankle adds ankle
inversion).

``∂Q/∂θ``: with ``Z`` an orthonormal basis of the null space of the constraint Jacobian
``K`` (QR factorisation of ``Kᵀ``) and ``J_θ = ∂θ/∂Q``, ``∂Q/∂θ = Z (J_θ Z)⁻¹``: the
motion that satisfies the constraints (``K·δQ = 0``) and changes only θ_i among the
model's joint angles.

Frames and units: ``q`` are the 48 natural coordinates of foot, shank, patella and thigh
(METHOD.md §2) and ``pelvis_q`` the 12 of the pelvis, in the lab frame (m for the points,
unit vectors dimensionless); the pelvis is prescribed, so its terms are dropped from the
gradients. The helpers ``_as_frames`` (shape and finiteness checks) and ``_blocks`` (the
segments' [u, rP, rD, w] in the order :data:`_SEGMENTS`) are shared with
:mod:`musclecontrib.model.muscles`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.joints import N_P, N_Q, LowerLimbModel
from musclecontrib.model.segments import DYNAMIC_SEGMENTS, segment_slice

__all__ = ["ANGLE_LABELS", "constrained_motion", "joint_angle_jacobian", "model_angles"]

#: Segments in the order of the blocks of ``_blocks`` and of their index in the compiled
#: muscle paths (the pelvis last).
_SEGMENTS: tuple[str, ...] = (*DYNAMIC_SEGMENTS, "pelvis")
_PELVIS = len(DYNAMIC_SEGMENTS)

#: The model's joint angles: name → (proximal, distal, Cardan index, sign).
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
    base = ("hip_flexion", "hip_adduction", "hip_internal_rotation", "knee_flexion", "ankle_dorsiflexion")
    return base + ("ankle_inversion",) if model.dof == 6 else base


def constrained_motion(
    model: LowerLimbModel, q: ArrayLike, pelvis_q: ArrayLike, angles: Sequence[str] | None = None
) -> NDArray[np.float64]:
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
