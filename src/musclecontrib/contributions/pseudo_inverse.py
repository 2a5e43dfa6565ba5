"""Rank-certified pseudo-inverses of stacks of matrices, one per frame (the linear
algebra of the contributions' solution operator, METHOD.md §7).

Each frame's matrix is factored by one QR, its pseudo-inverse is a triangular solve, and
its full rank is certified from the factors (:func:`_condition_bound`); only the frames
the bound does not certify get their singular values computed, so the rank test is the
SVD's (``σ_min ≤ rtol·σ_max``) at a fraction of its cost. A rank-deficient frame is a
:class:`~musclecontrib.errors.ModelError` naming the trial frames. No model, no units:
the callers (:mod:`musclecontrib.contributions.solution_operator`) give the matrices.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError


def _frames_text(frames: NDArray[np.intp]) -> str:
    shown = ", ".join(str(int(f)) for f in frames[:12])
    return shown + (" ..." if frames.size > 12 else "")


def _condition_bound(tri: NDArray[np.float64], tri_inv_q: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(m,)`` ``‖R‖_F·‖R⁻¹Qᵀ‖_F ≥ σ_max/σ_min`` of the matrices ``Q·R`` (``Q`` orthonormal
    columns): their singular values are ``R``'s, ``σ_max ≤ ‖R‖_F``, ``σ_min ≥ 1/‖R⁻¹‖_F``
    and ``‖R⁻¹Qᵀ‖_F = ‖R⁻¹‖_F``. ``rtol·bound < ½`` certifies ``σ_min > rtol·σ_max``
    (the SVD's rank test) with a margin for rounding; NaN or inf never does."""
    bound: NDArray[np.float64] = np.linalg.norm(tri, axis=(1, 2)) * np.linalg.norm(tri_inv_q, axis=(1, 2))
    return bound


def _certified_inverse_times(
    tri: NDArray[np.float64],
    qt: NDArray[np.float64],
    matrices: NDArray[np.float64],
    rtol: float,
    frames: NDArray[np.intp],
    deficient: Callable[[str], str],
) -> NDArray[np.float64]:
    """``R⁻¹·Qᵀ`` per frame, ``tri`` ``(m, r, r)`` and ``qt`` ``(m, r, ·)`` the factors of
    the QR of ``matrices``, whose full rank :func:`_condition_bound` certifies; frames it
    does not certify get their singular values computed (the SVD's test,
    ``σ_min ≤ rtol·σ_max``), and a ModelError, ``deficient(trial frames)``, names those
    that are rank-deficient."""
    try:
        out: NDArray[np.float64] = np.asarray(np.linalg.solve(tri, qt), dtype=np.float64)  # ‖R⁻¹Qᵀ‖_F = ‖R⁻¹‖_F
    except np.linalg.LinAlgError:  # some R exactly singular: NaN, so that the SVD decides below
        out = np.full(qt.shape, np.nan)
    unsure = ~(_condition_bound(tri, out) * rtol < 0.5)
    if unsure.any():
        s = np.linalg.svd(matrices[unsure], compute_uv=False)
        rank_deficient = np.zeros(len(matrices), dtype=bool)
        rank_deficient[unsure] = s[:, -1] <= rtol * s[:, 0]
        if rank_deficient.any():
            raise ModelError(deficient(_frames_text(frames[rank_deficient])))
        out[unsure] = np.linalg.solve(tri[unsure], qt[unsure])
    return out


def _batched_pinv(
    a: NDArray[np.float64], rtol: float, what: str, frames: NDArray[np.intp], source: str
) -> NDArray[np.float64]:
    """Pseudo-inverses of full-row-rank ``(m, r, c)`` matrices (``r ≤ c``); error naming
    rank-deficient frames (``σ_min ≤ rtol·σ_max``).

    By the reduced QR ``Aᵀ = Q·R``: ``A⁺ = Q·R⁻ᵀ`` (a triangular solve), exact for full row
    rank, which :func:`_condition_bound` certifies; frames it does not certify get their
    singular values computed (the SVD's test)."""
    q, r = np.linalg.qr(np.swapaxes(a, 1, 2))  # (m, c, r), (m, r, r)
    rinv_qt = _certified_inverse_times(  # R⁻¹·Qᵀ = (A⁺)ᵀ
        r,
        np.swapaxes(q, 1, 2),
        a,
        rtol,
        frames,
        lambda at: (
            f"{source}: {what} is rank-deficient at trial frames {at} "
            "(singular configuration); contributions are undefined there"
        ),
    )
    pinv: NDArray[np.float64] = np.swapaxes(rinv_qt, 1, 2)
    return pinv


def _reduced_factors(
    c: NDArray[np.float64], rtol: float, frames: NDArray[np.intp], source: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``null(Cᵀ)`` ``(m, d, d − r)`` and ``C⁺`` ``(m, r, d)`` of ``C = ZᵀK1ᵀ`` ``(m, d, r)``;
    ModelError naming the frames where ``C`` is rank-deficient (``σ_min ≤ rtol·σ_max``).

    By one complete QR ``C = [Q1 Q2]·[R; 0]``: ``C⁺ = R⁻¹·Q1ᵀ`` (a triangular solve) and
    ``null(Cᵀ) = range(Q2)`` (orthonormal). The rank test is the SVD's, certified by
    :func:`_condition_bound`; frames it does not certify get their singular values
    computed, as before. The basis of ``null(Cᵀ)`` is another than the SVD's left
    singular vectors (a rotation of them); nothing computed from it depends on the
    choice (``x_c = N·(A·N)⁺·Z_Kᵀb_c`` is invariant, ``w0`` up to its arbitrary sign).
    """
    n_forces = c.shape[2]
    q, r = np.linalg.qr(c, mode="complete")  # (m, d, d), (m, d, n_forces)
    pinv = _certified_inverse_times(  # R⁻¹·Q1ᵀ
        r[:, :n_forces],
        np.swapaxes(q[:, :, :n_forces], 1, 2),
        c,
        rtol,
        frames,
        lambda at: (
            f"{source}: Zᵀ·K1ᵀ is rank-deficient at trial frames {at} "
            "(the forces of interest are not determined by the muscle forces there)"
        ),
    )
    return q[:, :, n_forces:], pinv
