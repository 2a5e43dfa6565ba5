"""Kinetic-energy checks of the mass matrix (METHOD.md §5): ``T = ½ Q̇ᵀ G Q̇`` against
the rigid-body formula ``Σ_i ½ m_i|v_C,i|² + ½ ω_iᵀ I_C,i ω_i``.

- :func:`kinetic_energy` — ``½ Q̇ᵀ G Q̇`` per frame;
- :func:`segment_velocities` — the dynamic segments' CoM velocities and angular
  velocities from ``Q`` and ``Q̇`` (independent of ``N*``);
- :func:`rigid_body_kinetic_energy` — the rigid-body formula, a reference for
  :func:`~musclecontrib.dynamics_mass.mass_matrix`.

Conventions
-----------
- Units, frames and array shapes: :mod:`musclecontrib.dynamics`'s conventions.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.dynamics_inputs import _N_Q, SegmentSource, _frames, _geometries, _inertias
from musclecontrib.dynamics_mass import com_n
from musclecontrib.errors import ModelError
from musclecontrib.model.inertia import SegmentInertia
from musclecontrib.model.segments import DYNAMIC_SEGMENTS, RD, RP, U, W, interpolation_matrices, segment_slice

__all__ = ["kinetic_energy", "rigid_body_kinetic_energy", "segment_velocities"]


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

    A reference for :func:`~musclecontrib.dynamics_mass.mass_matrix`: ``I_C`` is rotated to
    the lab with the SCS axes, velocities come from :func:`segment_velocities`.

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
