"""Lines of action on the subject: lengths ℓ(Q), lever-arm matrix L(Q), moment arms.

A registered geometry (:mod:`musclecontrib.model.registration`) gives every path point
n-coordinates in a model segment; :class:`MusclePaths` compiles them once, then
evaluates, vectorised over frames, the muscle–tendon lengths and the lever-arm matrix
``L`` of METHOD.md §5 (``G·Q̈ − Kᵀλ = R + P + L·f``).

The package, one module a job:

- :mod:`~musclecontrib.model.muscles.paths`: the compiled paths and their evaluation
  (lengths, lever arms, wrapping, smooth switching of conditional points);
- :mod:`~musclecontrib.model.muscles.build`: :func:`muscle_paths`, from a registered
  geometry to compiled paths (Delp's quadriceps re-routed to the patella);
- :mod:`~musclecontrib.model.muscles.moment_arms`: moment arms about the joint angles.

The joint angles and their gradients are :mod:`musclecontrib.model.angles`, the
model's poses (:func:`neutral_pose`, :func:`pose_at_angles`)
:mod:`musclecontrib.model.poses`; both are re-exported here, where the muscle
geometry's users have always found them. Lengths are in m, lever arms dimensionless
(point blocks) or m (direction blocks), moment arms in m, angles in rad; natural
coordinates are in the lab frame (METHOD.md §2).
"""

from __future__ import annotations

from musclecontrib.model.angles import ANGLE_LABELS, constrained_motion, joint_angle_jacobian, model_angles
from musclecontrib.model.muscles.build import muscle_paths
from musclecontrib.model.muscles.moment_arms import MomentArms, moment_arms, patellar_tendon_moment_arm
from musclecontrib.model.muscles.paths import MusclePaths, PathState, lever_arms, muscle_lengths, path_state
from musclecontrib.model.poses import neutral_pose, pose_at_angles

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
