"""Moment arms of the lines of action about the model's joint angles.

Part of :mod:`musclecontrib.model.muscles`: from the lever-arm matrix of
:mod:`musclecontrib.model.muscles.paths` and the admissible motions of
:func:`musclecontrib.model.angles.constrained_motion`. Inputs are natural coordinates
in the lab frame (m); moment arms are in m, angles in rad.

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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.angles import _as_frames, constrained_motion, joint_angle_jacobian, model_angles
from musclecontrib.model.joints import N_Q, LowerLimbModel
from musclecontrib.model.muscles.paths import MusclePaths, _point_coefficients
from musclecontrib.model.segments import n_from_positions, segment_slice

__all__ = ["MomentArms", "moment_arms", "patellar_tendon_moment_arm"]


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
        # numpy's stubs accept no tuple of indices for ufunc.at (numpy itself does)
        np.add.at(total, (slice(None), slice(None), self.line_muscle_index), self.values)  # type: ignore[arg-type]
        return total / np.maximum(counts, 1)

    def of_muscle(self, muscle: str, angle: str) -> NDArray[np.float64]:
        """``(n_frames,)`` mean moment arm of a muscle's lines about one angle, m."""
        if muscle not in self.muscle_names:
            raise ModelError(f"no muscle {muscle!r}; muscles: {', '.join(self.muscle_names)}")
        return self.per_muscle()[:, self.angle_index(angle), self.muscle_names.index(muscle)]


def moment_arms(
    q: ArrayLike, pelvis_q: ArrayLike, paths: MusclePaths, angles: Sequence[str] | None = None
) -> MomentArms:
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
    return MomentArms(
        values=values,
        angles=names,
        angles_rad=theta,
        line_names=paths.line_names,
        muscle_names=paths.muscle_names,
        line_muscle_index=np.asarray(paths.geometry.line_muscle_index),
        lengths=state.lengths,
    )


def patellar_tendon_moment_arm(model: LowerLimbModel, q: ArrayLike, pelvis_q: ArrayLike) -> NDArray[np.float64]:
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
    r_tib = (
        shank[:, 3:6]
        + n_tib[0] * shank[:, 0:3]
        + n_tib[1] * (shank[:, 3:6] - shank[:, 6:9])
        + n_tib[2] * shank[:, 9:12]
    )
    apex = patella[:, 6:9]
    n_apex = n_from_positions(thigh, apex)  # the apex, as a point of the thigh
    d = r_tib - apex
    e = d / np.linalg.norm(d, axis=1, keepdims=True)
    lever = np.zeros((n, N_Q))
    lever[:, segment_slice("shank")] = -(
        _point_coefficients(np.broadcast_to(n_tib, (n, 3)))[:, :, None] * e[:, None, :]
    ).reshape(n, 12)
    lever[:, segment_slice("thigh")] = (_point_coefficients(n_apex)[:, :, None] * e[:, None, :]).reshape(n, 12)
    motion = constrained_motion(model, q2, p2, model_angles(model))
    knee = model_angles(model).index("knee_flexion")
    arm: NDArray[np.float64] = np.einsum("nq,nq->n", lever, motion[:, :, knee])
    return arm
