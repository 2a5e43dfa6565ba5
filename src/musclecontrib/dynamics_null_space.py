"""The constraint splits and batched null-space bases of METHOD.md §§6–7.

- :func:`split_constraints` — the constraint Jacobian's rows of the forces of interest
  (``K1``) and the rest (``K2``);
- :func:`null_space` — orthonormal bases of ``null(K)`` per frame (e.g. ``Z`` of
  ``null(K2)`` in the static optimisation), by SVD, or by one complete QR of ``Kᵀ`` when
  every frame is certifiably of full row rank;
- :func:`matrix_rank` — the per-frame numerical rank, with the same rank decision
  (:data:`DEFAULT_RANK_RTOL`).

Arrays are vectorised over frames: ``(n_frames, rows, cols)``, or ``(rows, cols)`` for a
result without the frame axis. The rank decision counts the singular values
``σ > rtol·σ_max``; a frame with non-finite entries gets rank −1 (and NaN bases).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.dynamics_inputs import _N_Q, _frames
from musclecontrib.errors import ModelError

if TYPE_CHECKING:
    from musclecontrib.model.joints import LowerLimbModel

__all__ = ["DEFAULT_RANK_RTOL", "matrix_rank", "null_space", "split_constraints"]

#: Default relative tolerance on singular values (``σ > rtol·σ_max`` counts) in
#: :func:`null_space` and :func:`matrix_rank`. On assembled configurations of the
#: 5-DoF model (synthetic walking trial) all 43 singular values of ``K`` exceed
#: 5e-4·σ_max and those of ``Zᵀ·K1ᵀ`` 3e-3·σ_max, so the choice is not critical; a
#: configuration where a rank drops below the tolerance is reported, not hidden.
DEFAULT_RANK_RTOL: float = 1e-9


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
