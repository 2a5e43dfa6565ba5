"""Terms of the equations of motion in natural coordinates (METHOD.md §§5–7).

The dynamics of the four dynamic segments (``Q = [Q_foot; Q_shank; Q_patella; Q_thigh]``,
48 values, :data:`~musclecontrib.model.segments.DYNAMIC_SEGMENTS`) read

    G·Q̈ = R + P + L·f + Kᵀλ

(:mod:`musclecontrib.model.joints` gives the sign convention of ``Kᵀλ``). Every term
except ``L`` (lines of action) and the optimisation is built, by topic, in:

- :mod:`musclecontrib.dynamics_mass`: :func:`mass_matrix` — ``G`` (48×48, constant,
  block-diagonal) from each segment's pseudo-inertia matrix (:func:`pseudo_inertia`,
  :func:`com_n`, :func:`segment_mass_matrix`); :func:`gravity_forces` — ``P``;
  :func:`angular_velocity_matrix` — ``N*``;
- :mod:`musclecontrib.dynamics_wrenches`: :func:`cop_wrench_matrix` /
  :func:`ground_reaction_forces` — ``H`` and ``R = H·[F; M]`` for the ground-on-foot
  wrench at the centre of pressure; :func:`com_wrench_matrix` — ``LG``: a wrench at each
  segment's centre of mass to generalised forces (METHOD.md §7);
- :mod:`musclecontrib.dynamics_null_space`: :func:`null_space`,
  :func:`split_constraints`, :func:`matrix_rank` — the constraint splits and null-space
  bases of METHOD.md §§6–7;
- :mod:`musclecontrib.dynamics_energy`: :func:`kinetic_energy`,
  :func:`segment_velocities`, :func:`rigid_body_kinetic_energy` — checks of ``G``
  against the rigid-body formulas;
- :mod:`musclecontrib.dynamics_inputs`: the input checks they share.

Every public name of those modules is importable from ``musclecontrib.dynamics``.

Conventions
-----------
- Lab frame, SI units: positions m, velocities m/s, forces N, moments N·m, masses kg,
  inertia kg·m². Gravity is an explicit lab vector (``Trial.gravity_m_s2``), never an
  assumed axis.
- Arrays are vectorised over frames: ``q`` is ``(n_frames, 48)``; a 1-D input gives a
  result without the frame axis where stated.
- Inertial parameters are :class:`~musclecontrib.model.inertia.SegmentInertia` in each
  segment's SCS: CoM ``rC`` from ``rP``, inertia ``I_C`` at the CoM.
- **The patella** is a point mass (METHOD.md §3): what that does to ``G`` and to ``N*``,
  :mod:`musclecontrib.dynamics_mass`; its zero moment columns in the centre-of-mass
  wrenches, :mod:`musclecontrib.dynamics_wrenches`.
"""

from __future__ import annotations

from musclecontrib.dynamics_energy import kinetic_energy, rigid_body_kinetic_energy, segment_velocities
from musclecontrib.dynamics_inputs import SegmentSource as SegmentSource
from musclecontrib.dynamics_mass import (
    angular_velocity_matrix,
    com_n,
    gravity_forces,
    mass_matrix,
    pseudo_inertia,
    segment_mass_matrix,
)
from musclecontrib.dynamics_null_space import DEFAULT_RANK_RTOL, matrix_rank, null_space, split_constraints
from musclecontrib.dynamics_wrenches import (
    COM_WRENCH_COLUMNS,
    COP_WRENCH_COLUMNS,
    com_wrench_matrix,
    cop_wrench_matrix,
    ground_reaction_forces,
)

__all__ = [
    "COM_WRENCH_COLUMNS",
    "COP_WRENCH_COLUMNS",
    "DEFAULT_RANK_RTOL",
    "angular_velocity_matrix",
    "com_n",
    "com_wrench_matrix",
    "cop_wrench_matrix",
    "gravity_forces",
    "ground_reaction_forces",
    "kinetic_energy",
    "mass_matrix",
    "matrix_rank",
    "null_space",
    "pseudo_inertia",
    "rigid_body_kinetic_energy",
    "segment_mass_matrix",
    "segment_velocities",
    "split_constraints",
]
