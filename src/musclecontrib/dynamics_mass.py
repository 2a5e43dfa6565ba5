"""The mass matrix ``G`` and the gravity forces ``P`` of the natural-coordinate segments
(METHOD.md §5), and the angular-velocity matrix ``N*`` of one segment.

- :func:`pseudo_inertia`, :func:`com_n`, :func:`segment_mass_matrix` — one segment's
  pseudo-inertia matrix ``J``, the n-coordinates of its centre of mass and its 12×12
  block of ``G``;
- :func:`mass_matrix` — ``G`` (48×48, constant, block-diagonal);
- :func:`gravity_forces` — ``P``;
- :func:`angular_velocity_matrix` — ``N*`` with ``ω = N*·Q̇_i``, which the wrench
  matrices of :mod:`musclecontrib.dynamics_wrenches` use.

Conventions
-----------
- Units, frames and array shapes: :mod:`musclecontrib.dynamics`'s conventions.
- **Patella.** A point mass of 0.0975 kg with no rotational inertia (METHOD.md §3). Its
  location is the one :func:`musclecontrib.model.inertia.segment_inertia` gives (the
  patella's proximal endpoint ``rP``, ``rC = 0``); every function here uses the given
  ``rC``, so another location needs no change here. Consequences: the patella block of
  ``G`` is ``m·N(nC)ᵀN(nC)`` (rank 3), so ``G`` has a 9-dimensional null space; among the
  patella's rigid motions (6 DoF) the null directions are its 3 rotations about the mass
  point.
- **Angular velocity.** For a rigid-consistent ``Q̇_i`` (``u̇ = ω×u``, ``v̇ = ω×v``,
  ``ẇ = ω×w``), ``ω = N*·Q̇_i`` with ``N* = (B*)⁻ᵀ·MNᵀ`` (:func:`angular_velocity_matrix`):
  ``MNᵀ·Q̇_i = (u·ẇ, v·u̇, −w·v̇) = B*ᵀω`` with ``B* = [w×u, u×v, −v×w]`` (columns), which
  is METHOD.md §5's ``N*ᵀ = MN·(B*)⁻¹``. ``N*`` depends on the frame's ``u, v, w``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.dynamics_inputs import _N_Q, SegmentSource, _frames, _geometries, _inertias
from musclecontrib.errors import ModelError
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

__all__ = [
    "angular_velocity_matrix",
    "com_n",
    "gravity_forces",
    "mass_matrix",
    "pseudo_inertia",
    "segment_mass_matrix",
]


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
