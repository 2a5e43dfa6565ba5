"""Joint models and the lower-limb model in natural coordinates (METHOD.md §§2–3).

The model has four dynamic segments, ``Q = [Q_foot; Q_shank; Q_patella; Q_thigh]``
(48 coordinates, :data:`~musclecontrib.model.segments.DYNAMIC_SEGMENTS`), and a
prescribed pelvis (12 coordinates per frame) that carries the hip centre. Right limb
(a left limb is mirrored by the caller first). Constraints (all quadratic in ``Q``, see
:mod:`musclecontrib.model.constraints`):

- 6 rigid-body rows per dynamic segment (24);
- hip, spherical: 3 rows;
- tibiofemoral parallel mechanism: 2 sphere-on-plane contacts + ACL, PCL, MCL (5 rows);
- patellofemoral: hinge point (3) + hinge axis (2) + patellar tendon (1) (6 rows);
- ankle: ``"parallel"`` — sphere centre (3) + TiCaL + CaFiL (5 rows), or ``"universal"``
  — ankle centres coincident (3) + a constant angle between the shank's ``w`` and the
  foot's ``u`` (1 row).

48 − 24 − 19 = 5 degrees of freedom (6 with the universal ankle).

Multiplier conventions
----------------------
The dynamics are written ``G·Q̈ = R + P + L·f + Kᵀλ``: ``Kᵀλ`` is the generalised
constraint force **acting on the four dynamic segments**. Each physical row is scaled and
signed so that its multiplier is the named force in N with a physical sign:

- ``knee.acl``, ``knee.pcl``, ``knee.mcl``, ``ankle.tical``, ``ankle.cafil``,
  ``patellar_tendon`` (``φ = −(|r_a − r_b|² − d²)/(2d)``): λ = tension, ≥ 0 when the
  ligament pulls its two insertions together;
- ``knee.medial_contact``, ``knee.lateral_contact``
  (``φ = (r_condyle − r_plateau)·Y_tibia − radius``, written as
  ``d·Y − (R/2)(Y·Y + 1)`` so that off the rigid manifold the normal's length does not
  enter the gradient): λ = compressive contact force, ≥ 0 when the tibia pushes the femur
  proximally along the plateau normal; it acts along the normal through the condyle
  centre;
- ``hip.contact.{x,y,z}`` (thigh SCS), ``ankle.contact.{x,y,z}`` (foot SCS),
  ``patellofemoral.hinge.{x,y,z}`` (patella SCS)
  (``φ_k = X_k·(r_proximal − r_distal)`` with ``X_k`` the SCS axis of the named segment):
  λ = the components of the force exerted **by the distal segment on the proximal one**
  (femur on pelvis, foot/talus on tibia, patella on femur) in the named SCS. Under
  compression the Y component of the hip and ankle forces is positive. For the
  patellofemoral joint the compressive direction is posterior: the patella pushes the
  femur backwards, so a compressive patellofemoral force has a **negative X** component;
- ``<segment>.rigid.vv`` (``φ = (v·v − L²)/(2L)``): λ = the bone force along
  ``rP − rD``, positive = compression, negative = traction;
- other rows (``rigid.uu`` …, ``patellofemoral.axis.{1,2}``, ``ankle.universal``) have
  multipliers without a force scale (the axis and angle rows give moments in N·m).

The exact relation (the force component equals λ) holds on the constraint manifold
(``φ = 0``, SCS axes orthonormal).

Reference pose and joint alignment
----------------------------------
The constants of METHOD.md §3 are given at a reference pose where the SCS of the
femur, tibia and foot are aligned; an optional *alignment* rotates the distal constants
of the knee and ankle (:mod:`musclecontrib.model.joint_parameters`, where the constants,
the choices of mechanism and the alignment's estimation live; the rows themselves are
:mod:`musclecontrib.model.joint_rows`'s). Their names are importable from here too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.constraints import ConstraintBuilder, ConstraintRow, QuadraticConstraints
from musclecontrib.model.joint_parameters import ANKLE_POINTS as ANKLE_POINTS
from musclecontrib.model.joint_parameters import DELP_MALLEOLI_TO_TALUS_M as DELP_MALLEOLI_TO_TALUS_M
from musclecontrib.model.joint_parameters import DELP_SHANK_LENGTH_M as DELP_SHANK_LENGTH_M
from musclecontrib.model.joint_parameters import GEOMETRY_ANKLE_POINTS as GEOMETRY_ANKLE_POINTS
from musclecontrib.model.joint_parameters import PATELLA_LENGTH_M as PATELLA_LENGTH_M
from musclecontrib.model.joint_parameters import PATELLOFEMORAL as PATELLOFEMORAL
from musclecontrib.model.joint_parameters import AnkleModel as AnkleModel
from musclecontrib.model.joint_parameters import AnklePoints as AnklePoints
from musclecontrib.model.joint_parameters import JointParameters as JointParameters
from musclecontrib.model.joint_parameters import Patellofemoral as Patellofemoral
from musclecontrib.model.joint_parameters import ankle_points_offset as ankle_points_offset
from musclecontrib.model.joint_parameters import hinge_axis as hinge_axis
from musclecontrib.model.joint_parameters import joint_alignment_from_q as joint_alignment_from_q
from musclecontrib.model.joint_parameters import resolve_ankle_points as resolve_ankle_points
from musclecontrib.model.joint_parameters import universal_ankle_angle_from_q as universal_ankle_angle_from_q
from musclecontrib.model.joint_rows import LimbExpressions, add_limb_rows
from musclecontrib.model.segments import (
    ALL_SEGMENTS,
    DYNAMIC_SEGMENTS,
    RD,
    SegmentGeometry,
    U,
    W,
    scs_axes,
    segment_slice,
)

#: Number of natural coordinates of the dynamic segments.
N_Q: int = 12 * len(DYNAMIC_SEGMENTS)
#: Number of prescribed (pelvis) natural coordinates.
N_P: int = 12

#: The 19 forces of interest λ1 (METHOD.md §6), in the paper's order, as row names.
FORCES_OF_INTEREST: tuple[str, ...] = (
    "ankle.contact.x",
    "ankle.contact.y",
    "ankle.contact.z",
    "ankle.tical",
    "ankle.cafil",
    "knee.medial_contact",
    "knee.lateral_contact",
    "knee.acl",
    "knee.pcl",
    "patellofemoral.hinge.x",
    "patellofemoral.hinge.y",
    "patellofemoral.hinge.z",
    "patellar_tendon",
    "hip.contact.x",
    "hip.contact.y",
    "hip.contact.z",
    "thigh.rigid.vv",
    "patella.rigid.vv",
    "shank.rigid.vv",
)


@dataclass(frozen=True)
class MarkerSpec:
    """A marker fixed in a segment.

    Attributes
    ----------
    label
        Marker label.
    segment
        Segment name (a dynamic segment or ``"pelvis"``).
    n
        ``(3,)`` n-coordinates in the segment's ``(u, v, w)`` basis from ``rP``.
    """

    label: str
    segment: str
    n: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class LowerLimbModel:
    """The right lower limb: 4 dynamic segments, prescribed pelvis, joints and markers.

    Build it with :meth:`build`. ``Q`` arrays are ``(n_frames, 48)`` ordered
    ``[foot, shank, patella, thigh]``; ``pelvis_q`` arrays are ``(n_frames, 12)``.

    Attributes
    ----------
    segments
        Geometry of ``foot``, ``shank``, ``patella``, ``thigh`` and ``pelvis``.
    hip_centre_n
        ``(3,)`` hip centre in the pelvis n-coordinates (from ``rP_pelvis``).
    ankle
        ``"parallel"`` (the paper) or ``"universal"`` (the authors' toolbox).
    universal_ankle_angle_rad
        Constant ∠(w_shank, u_foot) of the universal ankle (unused for the parallel one).
    parameters
        Joint constants (in the joint reference frames of METHOD.md §3).
    alignment
        ``{"knee": A_knee, "ankle": A_ankle}`` 3×3 rotations (see
        :mod:`musclecontrib.model.joint_parameters`).
    markers
        Marker specifications, in the order of :attr:`marker_labels`.
    constraints
        All constraint rows (rigid-body then hip, knee, patellofemoral, ankle).
    """

    segments: Mapping[str, SegmentGeometry]
    hip_centre_n: NDArray[np.float64]
    ankle: AnkleModel
    universal_ankle_angle_rad: float
    parameters: JointParameters
    alignment: Mapping[str, NDArray[np.float64]]
    markers: tuple[MarkerSpec, ...]
    constraints: QuadraticConstraints
    _marker_A: NDArray[np.float64] = field(repr=False)

    @classmethod
    def build(
        cls,
        segments: Mapping[str, SegmentGeometry],
        hip_centre_n: ArrayLike,
        markers: Mapping[str, Sequence[tuple[str, ArrayLike]]],
        ankle: AnkleModel = "parallel",
        *,
        parameters: JointParameters | None = None,
        universal_ankle_angle_rad: float = float(np.pi / 2),
        alignment: Mapping[str, ArrayLike] | None = None,
    ) -> LowerLimbModel:
        """Build the model.

        Parameters
        ----------
        segments
            ``{"foot", "shank", "thigh", "pelvis"}`` → :class:`SegmentGeometry`; a
            ``"patella"`` entry is optional (default: orthonormal, L = 0.021 m).
        hip_centre_n
            ``(3,)`` hip centre in the pelvis ``(u, v, w)`` basis from ``rP_pelvis``.
        markers
            Segment name → list of ``(label, n)`` with ``n`` the ``(3,)`` n-coordinates.
            Pelvis markers may be given: they are predicted from the prescribed pelvis
            (and reported), but cannot move it.
        ankle
            ``"parallel"`` or ``"universal"``.
        parameters
            Joint constants (default: METHOD.md §3).
        universal_ankle_angle_rad
            Constant angle between ``w_shank`` and ``u_foot`` for the universal ankle:
            π/2 at the reference pose (SCS aligned); see
            :func:`universal_ankle_angle_from_q` to take the trial mean instead.
        alignment
            Optional ``{"knee": A, "ankle": A}`` rotations of the distal SCS relative to
            the proximal one at the joint's reference pose
            (:mod:`musclecontrib.model.joint_parameters`; :func:`joint_alignment_from_q`).
            Missing keys: identity.

        Returns
        -------
        LowerLimbModel
        """
        segs = dict(segments)
        missing = [s for s in ("foot", "shank", "thigh", "pelvis") if s not in segs]
        if missing:
            raise ModelError(f"model: missing segment geometry for {', '.join(missing)}")
        unknown = [s for s in segs if s not in ALL_SEGMENTS]
        if unknown:
            raise ModelError(f"model: unknown segments {', '.join(unknown)}")
        segs.setdefault("patella", SegmentGeometry.orthonormal("patella", PATELLA_LENGTH_M))
        for name, geom in segs.items():
            if not isinstance(geom, SegmentGeometry):
                raise ModelError(f"model: segment {name} geometry is not a SegmentGeometry")
        hip = np.asarray(hip_centre_n, dtype=float).reshape(-1)
        if hip.shape != (3,) or not np.all(np.isfinite(hip)):
            raise ModelError(f"model: hip centre n-coordinates must be 3 finite values, got {hip_centre_n!r}")
        if ankle not in ("parallel", "universal"):
            raise ModelError(f"unknown ankle model {ankle!r}; expected 'parallel' or 'universal'")
        if not 0.0 < universal_ankle_angle_rad < np.pi:
            raise ModelError(f"universal ankle angle must lie in (0, pi) rad, got {universal_ankle_angle_rad!r}")
        params = parameters or JointParameters()
        align = {"knee": np.eye(3), "ankle": np.eye(3)}
        for key, rot in (alignment or {}).items():
            if key not in align:
                raise ModelError(f"model: alignment key {key!r} unknown; expected 'knee' or 'ankle'")
            r = np.asarray(rot, dtype=float)
            if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-8) or np.linalg.det(r) < 0:
                raise ModelError(f"model: {key} alignment must be a 3x3 rotation matrix")
            align[key] = r

        specs: list[MarkerSpec] = []
        for seg, items in markers.items():
            if seg not in ALL_SEGMENTS:
                raise ModelError(f"model: markers given for unknown segment {seg!r}")
            for label, n in items:
                n_arr = np.asarray(n, dtype=float).reshape(-1)
                if n_arr.shape != (3,) or not np.all(np.isfinite(n_arr)):
                    raise ModelError(f"model: marker {label} ({seg}) needs 3 finite n-coordinates, got {n!r}")
                n_tuple = (float(n_arr[0]), float(n_arr[1]), float(n_arr[2]))
                specs.append(MarkerSpec(str(label), seg, n_tuple))
        labels = [m.label for m in specs]
        dup = sorted({x for x in labels if labels.count(x) > 1})
        if dup:
            raise ModelError(f"model: duplicate marker labels {', '.join(dup)}")

        builder = ConstraintBuilder(N_Q, N_P)
        ex = LimbExpressions(builder, segs)
        add_limb_rows(ex, hip, params, ankle, universal_ankle_angle_rad, align)
        constraints = builder.build()

        marker_a = np.stack([ex.point_n(m.segment, m.n).A for m in specs]) if specs else np.zeros((0, 3, builder.n_z))
        return cls(
            segs, hip, ankle, float(universal_ankle_angle_rad), params, align, tuple(specs), constraints, marker_a
        )

    # --------------------------------------------------------------- metadata
    @property
    def rows(self) -> tuple[ConstraintRow, ...]:
        """Constraint row metadata."""
        return self.constraints.rows

    @property
    def row_names(self) -> tuple[str, ...]:
        """Constraint row names, in row order."""
        return self.constraints.row_names

    @property
    def n_rows(self) -> int:
        """Number of constraint rows (43 parallel ankle, 42 universal)."""
        return self.constraints.n_rows

    @property
    def dof(self) -> int:
        """Degrees of freedom ``48 − rows`` (5 parallel ankle, 6 universal)."""
        return N_Q - self.n_rows

    @property
    def forces_of_interest(self) -> tuple[str, ...]:
        """The λ1 rows of :data:`FORCES_OF_INTEREST` that this model has (19; 17 with the
        universal ankle, which has no TiCaL/CaFiL)."""
        names = set(self.row_names)
        return tuple(n for n in FORCES_OF_INTEREST if n in names)

    def select(self, names: str | Sequence[str]) -> NDArray[np.intp]:
        """Row indices of ``names`` (see :meth:`QuadraticConstraints.select`)."""
        return self.constraints.select(names)

    @property
    def marker_labels(self) -> tuple[str, ...]:
        """Marker labels, in model order."""
        return tuple(m.label for m in self.markers)

    @property
    def marker_matrices(self) -> NDArray[np.float64]:
        """``(n_markers, 3, 61)`` affine maps ``r_M = A_M·[Q; P; 1]``."""
        return self._marker_A

    # ------------------------------------------------------------- evaluation
    def phi(self, q: ArrayLike, pelvis_q: ArrayLike) -> NDArray[np.float64]:
        """Constraint values, ``(n_frames, m)`` (m or rad-free units per row)."""
        return self.constraints.phi(q, pelvis_q)

    def jacobian(self, q: ArrayLike, pelvis_q: ArrayLike) -> NDArray[np.float64]:
        """``K = ∂φ/∂Q``, ``(n_frames, m, 48)``."""
        return self.constraints.jacobian(q, pelvis_q)

    def hessian_sum(
        self, lam: ArrayLike, q: ArrayLike | None = None, pelvis_q: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """``Σ_k λ_k ∇²φ_k``, ``(n_frames, 48, 48)`` (``q``, ``pelvis_q``: needed with
        flexion-dependent knee contacts)."""
        return self.constraints.hessian_sum(lam, q, pelvis_q)

    def jdot_qdot(
        self,
        qdot: ArrayLike,
        pelvis_qdot: ArrayLike | None = None,
        q: ArrayLike | None = None,
        pelvis_q: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """``K̇·Q̇``, ``(n_frames, m)`` (pelvis at rest when ``pelvis_qdot`` is None; ``q``,
        ``pelvis_q``: needed with flexion-dependent knee contacts)."""
        return self.constraints.jdot_qdot(qdot, pelvis_qdot, q, pelvis_q)

    def marker_positions(self, q: ArrayLike, pelvis_q: ArrayLike) -> NDArray[np.float64]:
        """Model marker positions, ``(n_frames, n_markers, 3)``, m."""
        z = self.constraints.augmented(q, pelvis_q)
        positions: NDArray[np.float64] = np.einsum("kij,nj->nki", self._marker_A, z)
        return positions

    def segment_q(self, q: ArrayLike, name: str) -> NDArray[np.float64]:
        """The ``(n_frames, 12)`` block of segment ``name`` in ``q`` (``(n_frames, 48)``)."""
        return np.atleast_2d(np.asarray(q, dtype=float))[:, segment_slice(name)]

    def scs_axes(self, q: ArrayLike, name: str) -> NDArray[np.float64]:
        """``(n_frames, 3, 3)`` SCS axes (columns X, Y, Z) of segment ``name`` in the lab."""
        return scs_axes(self.segment_q(q, name), self.segments[name])

    def hip_centre(self, pelvis_q: ArrayLike) -> NDArray[np.float64]:
        """Lab hip centre, ``(n_frames, 3)``, m."""
        p = np.atleast_2d(np.asarray(pelvis_q, dtype=float))
        centre: NDArray[np.float64] = p[:, 3:6] + (
            self.hip_centre_n[0] * p[:, U]
            + self.hip_centre_n[1] * (p[:, 3:6] - p[:, RD])
            + self.hip_centre_n[2] * p[:, W]
        )
        return centre
