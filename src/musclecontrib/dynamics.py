"""Terms of the equations of motion in natural coordinates (METHOD.md §§5–7).

The dynamics of the four dynamic segments (``Q = [Q_foot; Q_shank; Q_patella; Q_thigh]``,
48 values, :data:`~musclecontrib.model.segments.DYNAMIC_SEGMENTS`) read

    G·Q̈ = R + P + L·f + Kᵀλ

(:mod:`musclecontrib.model.joints` gives the sign convention of ``Kᵀλ``). This module
builds every term except ``L`` (lines of action) and the optimisation:

- :func:`mass_matrix` — ``G`` (48×48, constant, block-diagonal) from each segment's
  pseudo-inertia matrix;
- :func:`gravity_forces` — ``P``;
- :func:`cop_wrench_matrix` / :func:`ground_reaction_forces` — ``H`` and ``R = H·[F; M]``
  for the ground-on-foot wrench at the centre of pressure;
- :func:`com_wrench_matrix` — ``LG``: a wrench at each segment's centre of mass to
  generalised forces (METHOD.md §7);
- :func:`null_space`, :func:`split_constraints`, :func:`matrix_rank` — the constraint
  splits and null-space bases of METHOD.md §§6–7;
- :func:`kinetic_energy`, :func:`segment_velocities`, :func:`rigid_body_kinetic_energy`
  — checks of ``G`` against the rigid-body formulas.

Conventions
-----------
- Lab frame, SI units: positions m, velocities m/s, forces N, moments N·m, masses kg,
  inertia kg·m². Gravity is an explicit lab vector (``Trial.gravity_m_s2``), never an
  assumed axis.
- Arrays are vectorised over frames: ``q`` is ``(n_frames, 48)``; a 1-D input gives a
  result without the frame axis where stated.
- Inertial parameters are :class:`~musclecontrib.model.inertia.SegmentInertia` in each
  segment's SCS: CoM ``rC`` from ``rP``, inertia ``I_C`` at the CoM.
- **Patella.** A point mass of 0.0975 kg with no rotational inertia (METHOD.md §3). Its
  location is the one :func:`musclecontrib.model.inertia.segment_inertia` gives (the
  patella's proximal endpoint ``rP``, ``rC = 0``); every function here uses the given
  ``rC``, so another location needs no change here. Consequences: the patella block of
  ``G`` is ``m·N(nC)ᵀN(nC)`` (rank 3), so ``G`` has a 9-dimensional null space; among the
  patella's rigid motions (6 DoF) the null directions are its 3 rotations about the mass
  point. In :func:`com_wrench_matrix` a segment with a zero inertia tensor (a point mass)
  has **zero moment columns**: it cannot carry an inertial moment, and a minimum-norm
  solve (METHOD.md §7) then leaves those unknowns at zero.
- **Angular velocity.** For a rigid-consistent ``Q̇_i`` (``u̇ = ω×u``, ``v̇ = ω×v``,
  ``ẇ = ω×w``), ``ω = N*·Q̇_i`` with ``N* = (B*)⁻ᵀ·MNᵀ`` (:func:`angular_velocity_matrix`):
  ``MNᵀ·Q̇_i = (u·ẇ, v·u̇, −w·v̇) = B*ᵀω`` with ``B* = [w×u, u×v, −v×w]`` (columns), which
  is METHOD.md §5's ``N*ᵀ = MN·(B*)⁻¹``. ``N*`` depends on the frame's ``u, v, w``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.constraints import as_frames
from musclecontrib.model.inertia import SegmentInertia
from musclecontrib.model.segments import (
    DYNAMIC_SEGMENTS,
    RD,
    RP,
    SegmentGeometry,
    U,
    W,
    interpolation_matrices,
    segment_slice,
)

if TYPE_CHECKING:
    from musclecontrib.model.joints import LowerLimbModel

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

#: Number of natural coordinates of the dynamic segments.
_N_Q = 12 * len(DYNAMIC_SEGMENTS)

#: Columns of :func:`cop_wrench_matrix`: force then moment at the CoP, lab frame.
COP_WRENCH_COLUMNS: tuple[str, ...] = (
    "force.x",
    "force.y",
    "force.z",
    "moment.x",
    "moment.y",
    "moment.z",
)

#: Columns of :func:`com_wrench_matrix`: per dynamic segment, force at its CoM then
#: moment, lab frame (24 columns).
COM_WRENCH_COLUMNS: tuple[str, ...] = tuple(
    f"{segment}.{column}" for segment in DYNAMIC_SEGMENTS for column in COP_WRENCH_COLUMNS
)

#: Default relative tolerance on singular values (``σ > rtol·σ_max`` counts) in
#: :func:`null_space` and :func:`matrix_rank`. On assembled configurations of the
#: 5-DoF model (synthetic walking trial) all 43 singular values of ``K`` exceed
#: 5e-4·σ_max and those of ``Zᵀ·K1ᵀ`` 3e-3·σ_max, so the choice is not critical; a
#: configuration where a rank drops below the tolerance is reported, not hidden.
DEFAULT_RANK_RTOL: float = 1e-9

SegmentSource = Union["LowerLimbModel", Mapping[str, SegmentGeometry]]


# --------------------------------------------------------------------- helpers
def _geometries(segments: SegmentSource) -> Mapping[str, SegmentGeometry]:
    """The segment geometries of a model or of a mapping, checked for the dynamic segments."""
    geoms = getattr(segments, "segments", segments)
    if not isinstance(geoms, Mapping):
        raise ModelError("dynamics: segments must be a LowerLimbModel or a mapping of SegmentGeometry")
    missing = [name for name in DYNAMIC_SEGMENTS if name not in geoms]
    if missing:
        raise ModelError(f"dynamics: missing segment geometry for {', '.join(missing)}")
    return geoms


def _inertias(inertia: Mapping[str, SegmentInertia]) -> Mapping[str, SegmentInertia]:
    missing = [name for name in DYNAMIC_SEGMENTS if name not in inertia]
    if missing:
        raise ModelError(f"dynamics: missing inertial parameters for {', '.join(missing)}")
    return inertia


def _frames(x: ArrayLike, width: int, what: str) -> tuple[NDArray[np.float64], bool]:
    """``(n_frames, width)`` view of ``x`` and whether the input was 1-D."""
    return as_frames(x, width, f"dynamics: {what}")


def _skew(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(n, 3)`` → ``(n, 3, 3)`` cross-product matrices ``[a]×`` (``[a]×b = a × b``)."""
    out = np.zeros(a.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -a[..., 2], a[..., 1]
    out[..., 1, 0], out[..., 1, 2] = a[..., 2], -a[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -a[..., 1], a[..., 0]
    return out


def _is_point_mass(inertia: SegmentInertia) -> bool:
    """A segment without rotational inertia (all of ``I_C`` zero)."""
    return not np.any(np.asarray(inertia.inertia_com_scs_kgm2, dtype=float))


# --------------------------------------------------------------- mass matrix
def _checked_inertia(name: str, inertia: SegmentInertia) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    m = float(inertia.mass_kg)
    rc = np.asarray(inertia.com_scs_m, dtype=float).reshape(-1)
    ic = np.asarray(inertia.inertia_com_scs_kgm2, dtype=float)
    if not np.isfinite(m) or m <= 0:
        raise ModelError(f"dynamics: {name} mass must be positive, got {inertia.mass_kg!r} kg")
    if rc.shape != (3,) or not np.all(np.isfinite(rc)):
        raise ModelError(f"dynamics: {name} centre of mass must be 3 finite values, got {inertia.com_scs_m!r}")
    if ic.shape != (3, 3) or not np.all(np.isfinite(ic)):
        raise ModelError(f"dynamics: {name} inertia tensor must be a finite 3x3 matrix")
    scale = max(float(np.max(np.abs(ic))), 1e-300)
    if not np.allclose(ic, ic.T, rtol=0.0, atol=1e-12 * scale):
        raise ModelError(f"dynamics: {name} inertia tensor is not symmetric")
    return m, rc, 0.5 * (ic + ic.T)


def pseudo_inertia(geometry: SegmentGeometry, inertia: SegmentInertia) -> NDArray[np.float64]:
    """Pseudo-inertia matrix ``J`` of a segment in its ``(u, v, w)`` basis (METHOD.md §5).

    ``J = B⁻¹ (½ tr(I_C)·E − I_C + m·rC·rCᵀ) B⁻ᵀ = ∫ n nᵀ dm``: the second moment of mass
    about ``rP`` in n-coordinates. ``½ tr(I_C)·E − I_C = ∫ ρρᵀ dm`` is the second moment
    about the CoM (*not* the inertia tensor, which the authors' public code uses).

    Parameters
    ----------
    geometry
        The segment's constant parameters (``B``).
    inertia
        Mass (kg), CoM from ``rP`` in the SCS (m), inertia at the CoM in the SCS (kg·m²).

    Returns
    -------
    ndarray
        ``(3, 3)`` symmetric, kg (n-coordinates are dimensionless along ``u`` and ``w``
        and per unit ``L`` along ``v``).

    Raises
    ------
    ModelError
        For a non-positive mass, a non-symmetric tensor, or an inertia tensor that is not
        physical (its second moment ``½ tr(I_C)·E − I_C`` is not positive semi-definite,
        i.e. the principal moments break the triangle inequality).
    """
    m, rc, ic = _checked_inertia(geometry.name, inertia)
    second = 0.5 * np.trace(ic) * np.eye(3) - ic
    lowest = float(np.linalg.eigvalsh(second)[0])
    if lowest < -1e-9 * max(float(np.trace(ic)), 1e-300):
        raise ModelError(
            f"dynamics: {geometry.name} inertia tensor is not physical (second moment of mass "
            f"has eigenvalue {lowest:.3g} kg·m² < 0)"
        )
    b_inv = geometry.B_inv
    inertia_n: NDArray[np.float64] = b_inv @ (second + m * np.outer(rc, rc)) @ b_inv.T
    return inertia_n


def com_n(geometry: SegmentGeometry, inertia: SegmentInertia) -> NDArray[np.float64]:
    """n-coordinates ``nC = B⁻¹·rC`` of a segment's centre of mass, ``(3,)``."""
    return np.asarray(inertia.com_scs_m, dtype=float) @ geometry.B_inv.T


def segment_mass_matrix(geometry: SegmentGeometry, inertia: SegmentInertia) -> NDArray[np.float64]:
    """The 12×12 block ``G_i`` of one segment, columns ``[u, rP, rD, w]``.

    With ``r = N(n)·Q_i`` and ``N(n) = [n1·E3, (1+n2)·E3, −n2·E3, n3·E3]``,
    ``G_i = ∫ N(n)ᵀN(n) dm``; scalar × E3 blocks (METHOD.md §5): uu ``J11``;
    u,rP ``m·nC1 + J12``; u,rD ``−J12``; u,w ``J13``; rP,rP ``m + 2m·nC2 + J22``;
    rP,rD ``−(m·nC2 + J22)``; rP,w ``m·nC3 + J23``; rD,rD ``J22``; rD,w ``−J23``;
    w,w ``J33``.

    Parameters
    ----------
    geometry
        The segment's constant parameters.
    inertia
        Its inertial parameters (SCS).

    Returns
    -------
    ndarray
        ``(12, 12)`` symmetric positive semi-definite, kg (positive definite for a body
        with a non-degenerate mass distribution; rank 3 for a point mass).
    """
    m = float(inertia.mass_kg)
    j = pseudo_inertia(geometry, inertia)
    nc = com_n(geometry, inertia)
    c = np.array(
        [
            [j[0, 0], m * nc[0] + j[0, 1], -j[0, 1], j[0, 2]],
            [0.0, m + 2 * m * nc[1] + j[1, 1], -(m * nc[1] + j[1, 1]), m * nc[2] + j[1, 2]],
            [0.0, 0.0, j[1, 1], -j[1, 2]],
            [0.0, 0.0, 0.0, j[2, 2]],
        ]
    )
    c = np.triu(c) + np.triu(c, 1).T
    return np.kron(c, np.eye(3))


def mass_matrix(segments: SegmentSource, inertia: Mapping[str, SegmentInertia]) -> NDArray[np.float64]:
    """The generalised mass matrix ``G`` of the four dynamic segments (constant).

    Parameters
    ----------
    segments
        A :class:`~musclecontrib.model.joints.LowerLimbModel` or a mapping
        ``{segment: SegmentGeometry}`` with foot, shank, patella and thigh.
    inertia
        ``{segment: SegmentInertia}`` of the same segments (e.g.
        ``SubjectModel.inertia``).

    Returns
    -------
    ndarray
        ``(48, 48)`` block-diagonal (blocks in :data:`DYNAMIC_SEGMENTS` order), kg.
        ``½ Q̇ᵀ G Q̇`` is the kinetic energy (J) for rigid-consistent ``Q̇``. Positive
        semi-definite; with a point-mass patella its null space is 9-dimensional: the
        patella coordinates with ``N(nC_patella)·Q̇_patella = 0``.
    """
    geoms = _geometries(segments)
    inert = _inertias(inertia)
    g = np.zeros((_N_Q, _N_Q))
    for name in DYNAMIC_SEGMENTS:
        sl = segment_slice(name)
        g[sl, sl] = segment_mass_matrix(geoms[name], inert[name])
    return g


# -------------------------------------------------------------------- gravity
def gravity_forces(
    segments: SegmentSource, inertia: Mapping[str, SegmentInertia], gravity_m_s2: ArrayLike
) -> NDArray[np.float64]:
    """Generalised gravity forces ``P``: ``P_i = N(nC_i)ᵀ·m_i·g`` (METHOD.md §5).

    Parameters
    ----------
    segments
        Model or ``{segment: SegmentGeometry}``.
    inertia
        ``{segment: SegmentInertia}``.
    gravity_m_s2
        Gravity acceleration in the lab frame, ``(3,)`` or ``(n_frames, 3)``, m/s² (e.g.
        ``Trial.gravity_m_s2``; ``(0, 0, −9.81)`` for a Z-up lab).

    Returns
    -------
    ndarray
        ``(48,)`` for a single vector, else ``(n_frames, 48)``, N (per unit of the
        generalised coordinate: N for points, N·m for the unit vectors' blocks).
    """
    geoms = _geometries(segments)
    inert = _inertias(inertia)
    g, single = _frames(gravity_m_s2, 3, "gravity")
    out = np.zeros((len(g), _N_Q))
    for name in DYNAMIC_SEGMENTS:
        n = interpolation_matrices(com_n(geoms[name], inert[name]))[0]  # (3, 12)
        out[:, segment_slice(name)] = float(inert[name].mass_kg) * g @ n
    return out[0] if single else out


# ----------------------------------------------------------- angular velocity
def angular_velocity_matrix(q_segment: ArrayLike) -> NDArray[np.float64]:
    """``N*`` with ``ω = N*·Q̇_i`` for rigid-consistent velocities of one segment.

    ``N* = (B*)⁻ᵀ·MNᵀ``, ``MNᵀ·Q̇_i = (u·ẇ, v·u̇, −w·v̇)``, ``B* = [w×u, u×v, −v×w]``
    (columns); its transpose ``N*ᵀ = MN·(B*)⁻¹`` maps a moment ``M`` to generalised
    forces with ``(N*ᵀM)·Q̇_i = M·ω`` (METHOD.md §5, checked there and in the tests).

    Parameters
    ----------
    q_segment
        ``(n_frames, 12)`` or ``(12,)`` natural coordinates ``[u; rP; rD; w]`` of one
        segment, m.

    Returns
    -------
    ndarray
        ``(n_frames, 3, 12)`` (``(3, 12)`` for 1-D input), s⁻¹ per unit of ``Q̇``.

    Raises
    ------
    ModelError
        When ``u``, ``v``, ``w`` are coplanar in some frame (``B*`` singular).
    """
    q, single = _frames(q_segment, 12, "segment natural coordinates")
    u, v, w = q[:, U], q[:, RP] - q[:, RD], q[:, W]
    b_star = np.stack([np.cross(w, u), np.cross(u, v), -np.cross(v, w)], axis=-1)  # (n, 3, 3)
    mn_t = np.zeros((len(q), 3, 12))
    mn_t[:, 0, W] = u
    mn_t[:, 1, U] = v
    mn_t[:, 2, RP] = -w
    mn_t[:, 2, RD] = w
    det = np.linalg.det(b_star)
    finite = np.isfinite(det)
    scale = (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1) * np.linalg.norm(w, axis=1)) ** 2
    bad = finite & (np.abs(det) <= 1e-12 * np.where(finite, scale, 1.0))
    if bad.any():
        raise ModelError(
            f"dynamics: u, v, w are coplanar at frames {np.flatnonzero(bad)[:10].tolist()}: "
            "the angular velocity is undefined"
        )
    out = np.full((len(q), 3, 12), np.nan)
    if finite.any():
        out[finite] = np.linalg.solve(np.swapaxes(b_star[finite], 1, 2), mn_t[finite])
    return out[0] if single else out


# ------------------------------------------------------------ ground reaction
def _foot_q(q: ArrayLike) -> tuple[NDArray[np.float64], bool]:
    arr = np.asarray(q, dtype=float)
    single = arr.ndim == 1
    arr2 = np.atleast_2d(arr)
    if arr2.ndim != 2 or arr2.shape[1] not in (12, _N_Q):
        raise ModelError(
            f"dynamics: q must be the foot's (n_frames, 12) or the full (n_frames, {_N_Q}) "
            f"natural coordinates, got {arr.shape}"
        )
    if arr2.shape[1] == _N_Q:
        arr2 = arr2[:, segment_slice("foot")]
    return arr2, single


def cop_wrench_matrix(q: ArrayLike, cop_m: ArrayLike) -> NDArray[np.float64]:
    """``H``: the ground-on-foot wrench at the CoP to generalised forces (METHOD.md §5, R).

    With ``d = r_CoP − rP_foot`` and ``M_P = M + d × F``,
    ``R_foot = N_PᵀF + N*ᵀM_P = [N_Pᵀ + N*ᵀ[d]×, N*ᵀ]·[F; M]`` with ``N_P = [0, E3, 0, 0]``
    and ``N*`` of :func:`angular_velocity_matrix`. Only the foot block is non-zero. For
    any rigid-consistent ``Q̇``, ``(H·[F; M])·Q̇ = F·v_CoP + M·ω`` with ``v_CoP`` the
    velocity of the foot point at the CoP.

    Parameters
    ----------
    q
        ``(n_frames, 48)`` natural coordinates (or the foot's ``(n_frames, 12)``), m.
    cop_m
        ``(n_frames, 3)`` (or ``(3,)``, broadcast) centre of pressure, lab frame, m.
        A NaN CoP gives NaN in that frame's force columns.

    Returns
    -------
    ndarray
        ``(n_frames, 48, 6)``, columns :data:`COP_WRENCH_COLUMNS` (force, N; moment, N·m)
        (``(48, 6)`` when both inputs are 1-D).
    """
    foot, single_q = _foot_q(q)
    cop, single_c = _frames(cop_m, 3, "centre of pressure")
    if len(cop) == 1 and len(foot) > 1:
        cop = np.broadcast_to(cop, (len(foot), 3))
    if len(cop) != len(foot):
        raise ModelError(f"dynamics: q has {len(foot)} frames but the CoP {len(cop)}")
    n_star_t = np.swapaxes(angular_velocity_matrix(foot), 1, 2)  # (n, 12, 3)
    d = cop - foot[:, RP]
    h = np.zeros((len(foot), _N_Q, 6))
    sl = segment_slice("foot")
    force = n_star_t @ _skew(d)
    force[:, RP] += np.eye(3)
    h[:, sl, :3] = force
    h[:, sl, 3:] = n_star_t
    return h[0] if (single_q and single_c) else h


def ground_reaction_forces(
    q: ArrayLike, cop_m: ArrayLike, force_n: ArrayLike, moment_nm: ArrayLike
) -> NDArray[np.float64]:
    """Generalised ground-reaction forces ``R = H·[F; M]`` (foot block only).

    Parameters
    ----------
    q
        ``(n_frames, 48)`` natural coordinates (or the foot's ``(n_frames, 12)``), m.
    cop_m
        ``(n_frames, 3)`` centre of pressure, lab frame, m. NaN marks an unloaded frame
        (as in :class:`~musclecontrib.trial.ForcePlate`): ``R = 0`` there.
    force_n
        ``(n_frames, 3)`` force of the ground on the foot, lab frame, N.
    moment_nm
        ``(n_frames, 3)`` moment of the ground on the foot about the CoP (the free
        moment), lab frame, N·m.

    Returns
    -------
    ndarray
        ``(n_frames, 48)`` (``(48,)`` for 1-D inputs).

    Raises
    ------
    ModelError
        When the force or moment is not finite in a frame whose CoP is defined, or the
        frame counts differ.
    """
    foot, single = _foot_q(q)
    n = len(foot)
    cop, _ = _frames(cop_m, 3, "centre of pressure")
    force, _ = _frames(force_n, 3, "ground reaction force")
    moment, _ = _frames(moment_nm, 3, "ground reaction moment")
    if not (len(cop) == len(force) == len(moment) == n):
        raise ModelError(
            f"dynamics: frame counts differ: q {n}, CoP {len(cop)}, force {len(force)}, moment {len(moment)}"
        )
    loaded = np.all(np.isfinite(cop), axis=1)
    bad = loaded & ~(np.all(np.isfinite(force), axis=1) & np.all(np.isfinite(moment), axis=1))
    if bad.any():
        raise ModelError(
            "dynamics: ground reaction force or moment is not finite where the CoP is defined, "
            f"frames {np.flatnonzero(bad)[:10].tolist()}"
        )
    out = np.zeros((n, _N_Q))
    if loaded.any():
        h = cop_wrench_matrix(foot[loaded], cop[loaded])
        wrench = np.concatenate([force[loaded], moment[loaded]], axis=1)
        out[loaded] = np.einsum("nij,nj->ni", h, wrench)
    return out[0] if single else out


# ------------------------------------------------------------- CoM wrenches
def com_wrench_matrix(
    q: ArrayLike, segments: SegmentSource, inertia: Mapping[str, SegmentInertia]
) -> NDArray[np.float64]:
    """``LG``: a wrench on each dynamic segment (force at its CoM, moment) to generalised
    forces (METHOD.md §7, ``G·Q̈_c = LG·Y_c``).

    Segment *i*'s columns ``6i … 6i+5`` (:data:`COM_WRENCH_COLUMNS`) are
    ``[N(nC_i)ᵀ, N*_iᵀ]`` in its block, so that for rigid-consistent ``Q̇``,
    ``(LG·Y)·Q̇ = Σ_i (F_i·v_C,i + M_i·ω_i)``. A point-mass segment (zero inertia tensor:
    the patella) has zero moment columns (module docstring).

    Parameters
    ----------
    q
        ``(n_frames, 48)`` natural coordinates, m.
    segments
        Model or ``{segment: SegmentGeometry}``.
    inertia
        ``{segment: SegmentInertia}`` (CoM locations; point masses detected).

    Returns
    -------
    ndarray
        ``(n_frames, 48, 24)`` (``(48, 24)`` for 1-D ``q``); force columns
        dimensionless per N, moment columns per N·m.
    """
    geoms = _geometries(segments)
    inert = _inertias(inertia)
    qq, single = _frames(q, _N_Q, "natural coordinates Q")
    out = np.zeros((len(qq), _N_Q, 6 * len(DYNAMIC_SEGMENTS)))
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        sl = segment_slice(name)
        n = interpolation_matrices(com_n(geoms[name], inert[name]))[0]
        out[:, sl, 6 * k : 6 * k + 3] = n.T
        if not _is_point_mass(inert[name]):
            out[:, sl, 6 * k + 3 : 6 * k + 6] = np.swapaxes(angular_velocity_matrix(qq[:, sl]), 1, 2)
    return out[0] if single else out


# ---------------------------------------------------------- constraint bases
def _svd(k: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Batched full SVD of finite frames: ``(s, vt, finite)``; NaN for the others."""
    n, m, c = k.shape
    finite = np.all(np.isfinite(k.reshape(n, -1)), axis=1)
    s = np.full((n, min(m, c)), np.nan)
    vt = np.full((n, c, c), np.nan)
    if finite.any():
        _, s_f, vt_f = np.linalg.svd(k[finite], full_matrices=True)
        s[finite], vt[finite] = s_f, vt_f
    return s, vt, finite


def _lq_path(m: int, c: int) -> bool:
    """LAPACK's ``dgesdd`` (:func:`numpy.linalg.svd`) factors an ``m × c`` matrix with
    ``c ≥ 11m/6`` as ``L·Q`` (``dgelqf``) first, and its right singular vectors beyond the
    ``m``-th are the trailing rows of that ``Q`` (``dorglq``): the Householder reflections
    that ``dgeqrf`` computes for the transpose."""
    return 0 < m < c and c >= int(m * 11.0 / 6.0)


def _full_row_rank_null_space(k: NDArray[np.float64], rtol: float) -> NDArray[np.float64] | None:
    """``(n, c, c − m)`` the SVD's null-space basis of full-row-rank finite ``(n, m, c)``
    frames, by one complete QR of ``Kᵀ`` instead of a full SVD; None when the full row
    rank of some frame is not certified, or the shape is not :func:`_lq_path`'s.

    ``Kᵀ = Q·R``: ``K``'s singular values are ``R``'s (``m × m``), so
    ``σ_max ≤ ‖R‖_F`` and ``σ_min ≥ 1/‖R⁻¹‖_F``; ``rtol·‖R‖_F·‖R⁻¹‖_F < ½`` certifies
    ``σ_min > rtol·σ_max`` (rank ``m``, :func:`null_space`'s decision) with a margin for
    the rounding of either computation. ``null(K)`` is then spanned by ``Q``'s last
    ``c − m`` columns, the same vectors (to rounding, signs included) as the SVD's last
    right singular vectors (:func:`_lq_path`)."""
    n, m, c = k.shape
    if not _lq_path(m, c) or n == 0:
        return None
    q, r = np.linalg.qr(np.swapaxes(k, 1, 2), mode="complete")  # (n, c, c), (n, c, m)
    tri = r[:, :m]
    try:
        tri_inv = np.linalg.inv(tri)
    except np.linalg.LinAlgError:  # an exactly singular frame: the SVD decides
        return None
    bound = rtol * np.linalg.norm(tri, axis=(1, 2)) * np.linalg.norm(tri_inv, axis=(1, 2))
    if not np.all(bound < 0.5):  # NaN (overflow) fails too
        return None
    z: NDArray[np.float64] = q[:, :, m:]
    return z


def _check_rtol(rtol: float) -> None:
    if not 0.0 < rtol < 1.0:
        raise ModelError(f"dynamics: rank tolerance must lie in (0, 1), got {rtol!r}")


def _ranks(s: NDArray[np.float64], finite: NDArray[np.bool_], rtol: float) -> NDArray[np.intp]:
    _check_rtol(rtol)
    rank = np.full(len(s), -1, dtype=np.intp)
    if finite.any() and s.shape[1]:
        sf = s[finite]
        rank[finite] = np.sum(sf > rtol * sf[:, :1], axis=1)
    elif finite.any():
        rank[finite] = 0
    return rank


def _batched(a: ArrayLike, what: str) -> tuple[NDArray[np.float64], bool]:
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 2:
        return arr[None], True
    if arr.ndim != 3:
        raise ModelError(f"dynamics: {what} must be (rows, cols) or (n_frames, rows, cols), got {arr.shape}")
    return arr, False


def matrix_rank(a: ArrayLike, *, rtol: float = DEFAULT_RANK_RTOL) -> NDArray[np.intp]:
    """Per-frame numerical rank: singular values ``σ > rtol·σ_max``.

    Parameters
    ----------
    a
        ``(n_frames, r, c)`` or ``(r, c)``.
    rtol
        Relative tolerance.

    Returns
    -------
    ndarray
        ``(n_frames,)`` int (a 0-d array for 2-D input); −1 for frames with non-finite
        entries.
    """
    arr, single = _batched(a, "matrix")
    n, r, c = arr.shape
    finite = np.all(np.isfinite(arr.reshape(n, -1)), axis=1)
    s = np.full((n, min(r, c)), np.nan)
    if finite.any():
        s[finite] = np.linalg.svd(arr[finite], compute_uv=False)
    rank = _ranks(s, finite, rtol)
    return rank[0] if single else rank


def null_space(
    k: ArrayLike, *, rtol: float = DEFAULT_RANK_RTOL, dim: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Orthonormal bases of ``null(K)`` per frame, by SVD.

    ``K = U·S·Vᵀ``; the basis is the right singular vectors whose singular value is not
    above ``rtol·σ_max`` (and those beyond the number of rows). When every finite frame
    is certifiably of full row rank and ``K`` is wide enough (``c ≥ 11m/6``, e.g.
    ``K2``, 24×48) and ``dim`` is None or ``c − m``, the same basis (to rounding) comes
    from one complete QR of ``Kᵀ``, about twice as fast
    (:func:`_full_row_rank_null_space`); otherwise the SVD.

    Parameters
    ----------
    k
        ``(n_frames, m, c)`` or ``(m, c)`` matrices (e.g. the constraint Jacobian,
        ``c = 48``).
    rtol
        Relative tolerance of the rank decision.
    dim
        Number of basis vectors to return. None: ``c − rank``, which must then be the
        same in every finite frame. Given: the ``dim`` right singular vectors of the
        smallest singular values, whatever the rank (check the returned rank).

    Returns
    -------
    Z, rank
        ``Z`` ``(n_frames, c, d)`` (``(c, d)`` for 2-D input) with ``K·Z ≈ 0`` and
        ``ZᵀZ = I``; frames with non-finite ``K`` get NaN. ``rank`` ``(n_frames,)``
        (−1 for non-finite frames).

    Raises
    ------
    ModelError
        With ``dim=None``, when the rank differs between frames (naming them), or when
        ``dim`` is out of range.
    """
    arr, single = _batched(k, "K")
    n, m, c = arr.shape
    _check_rtol(rtol)
    finite = np.all(np.isfinite(arr.reshape(n, -1)), axis=1)
    fast = _full_row_rank_null_space(arr[finite], rtol) if dim is None or dim == c - m else None
    if fast is not None:
        z = np.full((n, c, c - m), np.nan)
        z[finite] = fast
        rank = np.where(finite, m, -1).astype(np.intp)
        return (z[0], rank[0]) if single else (z, rank)
    s, vt, finite = _svd(arr)
    rank = _ranks(s, finite, rtol)
    if dim is None:
        ranks = np.unique(rank[finite])
        if ranks.size > 1:
            counts = {int(r): int(np.sum(rank == r)) for r in ranks}
            common = max(counts, key=lambda r: counts[r])
            odd = np.flatnonzero(finite & (rank != common))
            raise ModelError(
                f"null space: the rank of K differs between frames ({counts} frames per rank); "
                f"frames {odd[:10].tolist()} differ from rank {common} (check the configuration "
                "there, or pass dim)"
            )
        d = c - int(ranks[0]) if ranks.size else 0
    else:
        d = int(dim)
        if not 0 <= d <= c:
            raise ModelError(f"null space: dim must lie in [0, {c}], got {dim!r}")
    z = np.swapaxes(vt[:, c - d :, :], 1, 2)
    return (z[0], rank[0]) if single else (z, rank)


def split_constraints(
    model: LowerLimbModel,
    q: ArrayLike,
    pelvis_q: ArrayLike,
    names: Sequence[str] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp], NDArray[np.intp]]:
    """Split the constraint Jacobian into the rows of the forces of interest and the rest.

    Parameters
    ----------
    model
        The lower-limb model.
    q
        ``(n_frames, 48)`` natural coordinates, m.
    pelvis_q
        ``(n_frames, 12)`` (or ``(12,)``) prescribed pelvis, m.
    names
        Row names of ``K1`` in the order wanted; default the model's
        :attr:`~musclecontrib.model.joints.LowerLimbModel.forces_of_interest` (the 19
        λ1 of METHOD.md §6; 17 with the universal ankle).

    Returns
    -------
    K1, K2, idx1, idx2
        ``K1`` ``(n_frames, len(names), 48)``, ``K2`` ``(n_frames, m − len(names), 48)``
        and their row indices in ``model.row_names`` (``idx2`` in model order).

    Raises
    ------
    ModelError
        For unknown or repeated row names.
    """
    chosen = list(model.forces_of_interest if names is None else names)
    if len(set(chosen)) != len(chosen):
        dup = sorted({x for x in chosen if chosen.count(x) > 1})
        raise ModelError(f"split_constraints: repeated row names {', '.join(dup)}")
    idx1 = model.select(chosen)
    idx2 = np.setdiff1d(np.arange(model.n_rows), idx1).astype(np.intp)
    qq, _ = _frames(q, _N_Q, "natural coordinates Q")
    pp = np.atleast_2d(np.asarray(pelvis_q, dtype=float))
    kk = model.jacobian(qq, pp)
    return kk[:, idx1], kk[:, idx2], idx1, idx2


# ------------------------------------------------------------ kinetic energy
def kinetic_energy(g: ArrayLike, qdot: ArrayLike) -> NDArray[np.float64]:
    """``T = ½ Q̇ᵀ G Q̇`` per frame.

    Parameters
    ----------
    g
        ``(48, 48)`` mass matrix, kg.
    qdot
        ``(n_frames, 48)`` or ``(48,)`` generalised velocities, m/s.

    Returns
    -------
    ndarray
        ``(n_frames,)`` (0-d for 1-D input), J.
    """
    gm = np.asarray(g, dtype=float)
    qd, single = _frames(qdot, gm.shape[0] if gm.ndim == 2 else _N_Q, "generalised velocities")
    if gm.shape != (qd.shape[1], qd.shape[1]):
        raise ModelError(f"dynamics: mass matrix must be ({qd.shape[1]}, {qd.shape[1]}), got {gm.shape}")
    t: NDArray[np.float64] = 0.5 * np.einsum("ni,ij,nj->n", qd, gm, qd)
    energy: NDArray[np.float64] = t[0] if single else t
    return energy


def segment_velocities(
    q: ArrayLike, qdot: ArrayLike, segments: SegmentSource, inertia: Mapping[str, SegmentInertia]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """CoM velocities and angular velocities of the dynamic segments, from ``Q`` and ``Q̇``.

    ``v_C = N(nC)·Q̇_i``; ``ω`` from the SCS axes ``R = [u v w]·B⁻¹`` and their derivative
    ``Ṙ = [u̇ v̇ ẇ]·B⁻¹``: ``[ω]× = skew part of Ṙ·Rᵀ`` (independent of ``N*``). Meaningful
    for configurations on the rigid-body manifold and rigid-consistent ``Q̇``.

    Parameters
    ----------
    q, qdot
        ``(n_frames, 48)`` natural coordinates (m) and their derivatives (m/s).
    segments
        Model or ``{segment: SegmentGeometry}``.
    inertia
        ``{segment: SegmentInertia}`` (CoM locations).

    Returns
    -------
    v_com, omega
        ``(n_frames, 4, 3)`` each, lab frame, m/s and rad/s, segments in
        :data:`DYNAMIC_SEGMENTS` order.
    """
    geoms = _geometries(segments)
    inert = _inertias(inertia)
    qq, _ = _frames(q, _N_Q, "natural coordinates Q")
    qd, _ = _frames(qdot, _N_Q, "generalised velocities")
    if len(qq) != len(qd):
        raise ModelError(f"dynamics: q has {len(qq)} frames, qdot {len(qd)}")
    n = len(qq)
    v_com = np.zeros((n, len(DYNAMIC_SEGMENTS), 3))
    omega = np.zeros((n, len(DYNAMIC_SEGMENTS), 3))
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        sl = segment_slice(name)
        qi, qdi = qq[:, sl], qd[:, sl]
        nmat = interpolation_matrices(com_n(geoms[name], inert[name]))[0]
        v_com[:, k] = qdi @ nmat.T
        b_inv = geoms[name].B_inv
        rot = np.stack([qi[:, U], qi[:, RP] - qi[:, RD], qi[:, W]], axis=-1) @ b_inv
        rot_dot = np.stack([qdi[:, U], qdi[:, RP] - qdi[:, RD], qdi[:, W]], axis=-1) @ b_inv
        big = rot_dot @ np.swapaxes(rot, 1, 2)
        skew = 0.5 * (big - np.swapaxes(big, 1, 2))
        omega[:, k] = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
    return v_com, omega


def rigid_body_kinetic_energy(
    q: ArrayLike, qdot: ArrayLike, segments: SegmentSource, inertia: Mapping[str, SegmentInertia]
) -> NDArray[np.float64]:
    """Kinetic energy from the rigid-body formula ``Σ_i ½ m_i|v_C,i|² + ½ ω_iᵀ I_C,i ω_i``.

    A reference for :func:`mass_matrix`: ``I_C`` is rotated to the lab with the SCS axes,
    velocities come from :func:`segment_velocities`.

    Parameters
    ----------
    q, qdot
        ``(n_frames, 48)``, m and m/s (rigid-consistent).
    segments
        Model or ``{segment: SegmentGeometry}``.
    inertia
        ``{segment: SegmentInertia}``.

    Returns
    -------
    ndarray
        ``(n_frames,)``, J.
    """
    geoms = _geometries(segments)
    inert = _inertias(inertia)
    qq, _ = _frames(q, _N_Q, "natural coordinates Q")
    v_com, omega = segment_velocities(q, qdot, geoms, inert)
    total = np.zeros(len(qq))
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        sl = segment_slice(name)
        qi = qq[:, sl]
        rot = np.stack([qi[:, U], qi[:, RP] - qi[:, RD], qi[:, W]], axis=-1) @ geoms[name].B_inv
        ic = np.asarray(inert[name].inertia_com_scs_kgm2, dtype=float)
        omega_scs = np.einsum("nji,nj->ni", rot, omega[:, k])  # Rᵀω
        total += 0.5 * float(inert[name].mass_kg) * np.sum(v_com[:, k] ** 2, axis=1)
        total += 0.5 * np.einsum("ni,ij,nj->n", omega_scs, ic, omega_scs)
    return total
