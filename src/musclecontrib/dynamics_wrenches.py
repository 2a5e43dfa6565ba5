"""Wrenches to generalised forces (METHOD.md §§5, 7): the ground reaction at the
centre of pressure and a wrench at each segment's centre of mass.

- :func:`cop_wrench_matrix` / :func:`ground_reaction_forces` — ``H`` and ``R = H·[F; M]``
  for the ground-on-foot wrench at the centre of pressure (METHOD.md §5);
- :func:`com_wrench_matrix` — ``LG``: a wrench at each segment's centre of mass to
  generalised forces (METHOD.md §7).

Both are built from :func:`~musclecontrib.dynamics_mass.angular_velocity_matrix`
(``N*``), so that for rigid-consistent ``Q̇`` a wrench's generalised force times ``Q̇``
is its power (``F·v + M·ω``).

Conventions
-----------
- Units, frames and array shapes: :mod:`musclecontrib.dynamics`'s conventions.
- **Point masses.** In :func:`com_wrench_matrix` a segment with a zero inertia tensor
  (a point mass: the patella, METHOD.md §3) has **zero moment columns**: it cannot carry
  an inertial moment, and a minimum-norm solve (METHOD.md §7) then leaves those unknowns
  at zero.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.dynamics_inputs import _N_Q, SegmentSource, _frames, _geometries, _inertias
from musclecontrib.dynamics_mass import angular_velocity_matrix, com_n
from musclecontrib.errors import ModelError
from musclecontrib.model.inertia import SegmentInertia
from musclecontrib.model.segments import DYNAMIC_SEGMENTS, RP, interpolation_matrices, segment_slice

__all__ = [
    "COM_WRENCH_COLUMNS",
    "COP_WRENCH_COLUMNS",
    "com_wrench_matrix",
    "cop_wrench_matrix",
    "ground_reaction_forces",
]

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
