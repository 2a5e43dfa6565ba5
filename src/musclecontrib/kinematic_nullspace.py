"""The null-space Newton step of the kinematics optimisation (METHOD.md §4), and the
orthogonal factorisation of the constraint Jacobian it rests on.

:func:`factor` computes ``Kᵀ = [Y Z]·[R; 0]`` (``Y`` spans range(Kᵀ), ``Z`` is an
orthonormal basis of null(K), ``R`` upper triangular) for every frame. Where the
constraint rows split into rows that involve one segment only (:func:`row_blocks`: the
rigid-body rows of each segment, and the hip rows, which involve the thigh and the
prescribed pelvis) and coupled rows (the other joints), the factorisation is computed by
blocks, which is the same QR factorisation in exact arithmetic:

1. per segment ``s``, the complete QR ``K_s,sᵀ = [S_s T_s]·[R_s; 0]`` of its own rows
   restricted to its 12 columns (``T_s``: an orthonormal basis of the motions of the
   segment that keep its rows, 12 − r_s columns);
2. with ``S = blockdiag(S_s)``, ``T = blockdiag(T_s)`` (``[S T]`` orthogonal), the
   complete QR ``(K_C·T)ᵀ = [Y' Z']·[R'; 0]`` of the coupled rows ``K_C`` on ``T``;
3. ``Kᵀ = [S, T·Y']·[[blockdiag(R_s), (K_C·S)ᵀ], [0, R']]``, ``Z = T·Z'``.

The rows are taken in the order ``perm`` (block rows segment by segment, then the
coupled rows; the identity for :class:`~musclecontrib.model.joints.LowerLimbModel`,
whose rigid-body rows come first, segment by segment, followed by the hip's), so
``R`` is the triangular factor of the Householder QR of ``Kᵀ`` up to the signs of its
rows (so the rank test on ``|R_ii|`` is unchanged). The blocks are small (12 × 6 and
12 × 9, then 21 × 16 instead of 48 × 43): 1.2–1.4× less CPU than ``numpy.linalg.qr`` of
the whole ``Kᵀ`` from 33 frames on (LAPACK's cost per small matrix bounds the gain; below
8 frames the whole QR is cheaper), and the Newton step, whose solves with ``R`` go by
back substitution over the blocks, 1.9–2.6× less (docs/performance.md). ``Z`` is orthonormal, as the curvature
test (:func:`extreme_eigenvalues` of ``ZᵀHZ``) requires; it differs from the whole QR's
by an orthogonal ``(48 − m)²`` transform, which leaves the eigenvalues of ``ZᵀHZ`` and
the Newton step unchanged (to rounding). Where the rows do not split (or a block would
be rank deficient by its shape), :func:`factor` is the whole QR.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from musclecontrib.model.constraints import QuadraticConstraints

#: Smallest ``|R_ii| / max |R_jj|`` of the QR of Kᵀ for which the null-space step is
#: taken; below it (K nearly rank deficient) the full KKT system is solved instead.
RANK_RTOL: float = 1e-12


Index = slice | NDArray[np.intp]


def _index(values: Sequence[int]) -> Index:
    """``values`` as a slice where they are consecutive (a view, not a copy, of an array)."""
    arr = np.asarray(values, dtype=np.intp)
    if arr.size and np.all(np.diff(arr) == 1):
        return slice(int(arr[0]), int(arr[-1]) + 1)
    return arr


@dataclass(frozen=True)
class RowBlocks:
    """The split of the constraint rows used by :func:`factor` (see the module docstring).

    Attributes
    ----------
    rows
        Per segment, its own rows (possibly none).
    columns
        Per segment, its coordinate columns in Q.
    sizes
        Per segment, its numbers of own rows and of columns.
    coupled
        The other rows.
    perm
        ``(m,)`` the rows in the factorisation's order: every segment's own rows, then
        the coupled rows.
    n_q
        Number of coordinates.
    """

    rows: tuple[Index, ...]
    columns: tuple[Index, ...]
    sizes: tuple[tuple[int, int], ...]
    coupled: Index
    perm: NDArray[np.intp]
    n_q: int


#: row_blocks' answers per constraint set (the kinematics asks once per block of frames)
_BLOCKS: weakref.WeakKeyDictionary[QuadraticConstraints, dict[tuple[tuple[int, ...], ...], RowBlocks | None]] = (
    weakref.WeakKeyDictionary()
)


def row_blocks(constraints: QuadraticConstraints, segment_columns: Sequence[NDArray[np.intp]]) -> RowBlocks | None:
    """The rows of ``constraints`` whose Jacobian involves one segment's columns only
    (computed once per constraint set and segment columns).

    Parameters
    ----------
    constraints
        The constraint rows (their forms' sparsity gives each row's columns; rows
        polynomial in the knee angle count as coupled).
    segment_columns
        The coordinate columns of each segment (disjoint).

    Returns
    -------
    RowBlocks or None
        None where no row is a segment's own, or where a segment has as many own rows
        as coordinates, or the coupled rows outnumber the coordinates left (the Jacobian
        would be rank deficient by its shape): :func:`factor` then takes the whole QR.
    """
    key = tuple(tuple(int(j) for j in sc) for sc in segment_columns)
    known = _BLOCKS.setdefault(constraints, {})
    if key not in known:
        known[key] = _row_blocks(constraints, segment_columns)
    return known[key]


def _row_blocks(constraints: QuadraticConstraints, segment_columns: Sequence[NDArray[np.intp]]) -> RowBlocks | None:
    n_q = constraints.n_q
    support = np.any(constraints.M[:, :n_q, :] != 0, axis=2)  # (m, n_q): the rows' Jacobian columns
    member = np.zeros((n_q, len(segment_columns)), dtype=int)
    for s, sc in enumerate(segment_columns):
        member[sc, s] = 1
    width = support.sum(axis=1)
    inside = (support.astype(int) @ member) == width[:, None]  # (m, n_segments): the row's columns are the segment's
    home = np.where((width > 0) & (inside.sum(axis=1) == 1), np.argmax(inside, axis=1), -1)
    if constraints.flexion is not None:
        home[constraints.flexion.rows] = -1
    own = [np.flatnonzero(home == s).tolist() for s in range(len(segment_columns))]
    coupled = np.flatnonzero(home < 0).tolist()
    left = sum(len(sc) - len(rows) for sc, rows in zip(segment_columns, own, strict=True))
    if not any(own) or any(len(rows) >= len(sc) for sc, rows in zip(segment_columns, own, strict=True)):
        return None
    if len(coupled) > left:
        return None
    perm = np.array([k for rows in own for k in rows] + coupled, dtype=np.intp)
    return RowBlocks(
        tuple(_index(rows) for rows in own),
        tuple(_index(sc.tolist()) for sc in segment_columns),
        tuple((len(rows), len(sc)) for rows, sc in zip(own, segment_columns, strict=True)),
        _index(coupled),
        perm,
        n_q,
    )


@dataclass(frozen=True)
class Factor:
    """``K[perm]ᵀ = Y·R``, ``Z`` orthonormal basis of null(K), per frame (:func:`factor`).

    Attributes
    ----------
    y
        ``(n, n_q, m)``.
    z
        ``(n, n_q, n_q − m)``.
    diag
        ``(n, m)`` ``|R_ii|``.
    perm
        ``(m,)`` the order of the rows of ``R`` (and of ``Y``'s columns).
    r
        ``(n, m, m)`` ``R`` (whole QR), or None (blocks).
    blocks
        ``R_s`` ``(n, r_s, r_s)`` of every segment with own rows (blocks), else empty.
    coupling
        ``(K_C·S)ᵀ`` ``(n, Σ r_s, c)`` (blocks), or None.
    r_coupled
        ``R'`` ``(n, c, c)`` (blocks), or None.
    """

    y: NDArray[np.float64]
    z: NDArray[np.float64]
    diag: NDArray[np.float64]
    perm: NDArray[np.intp]
    r: NDArray[np.float64] | None = None
    blocks: tuple[NDArray[np.float64], ...] = ()
    coupling: NDArray[np.float64] | None = None
    r_coupled: NDArray[np.float64] | None = None

    def take(self, rows: NDArray[np.bool_]) -> Factor:
        """The factor of the frames ``rows``."""
        return Factor(
            self.y[rows],
            self.z[rows],
            self.diag[rows],
            self.perm,
            None if self.r is None else self.r[rows],
            tuple(b[rows] for b in self.blocks),
            None if self.coupling is None else self.coupling[rows],
            None if self.r_coupled is None else self.r_coupled[rows],
        )

    def solve_rt(self, b: NDArray[np.float64]) -> NDArray[np.float64]:
        """``x`` with ``Rᵀx = b``, ``b`` ``(n, m)`` in the order ``perm``."""
        if self.r is not None:
            return _solve(np.swapaxes(self.r, 1, 2), b)
        assert self.coupling is not None and self.r_coupled is not None
        n, nb = len(b), self.coupling.shape[1]
        parts, at = [], 0
        for rs in self.blocks:
            parts.append(_solve(np.swapaxes(rs, 1, 2), b[:, at : at + rs.shape[1]]))
            at += rs.shape[1]
        xb = np.concatenate(parts, axis=1) if parts else np.zeros((n, 0))
        rhs = b[:, nb:] - (np.swapaxes(self.coupling, 1, 2) @ xb[..., None])[..., 0]
        return np.concatenate([xb, _solve(np.swapaxes(self.r_coupled, 1, 2), rhs)], axis=1)

    def solve_r(self, b: NDArray[np.float64]) -> NDArray[np.float64]:
        """``x`` with ``R·x = b``, ``b`` ``(n, m)``; ``x`` in the order ``perm``."""
        if self.r is not None:
            return _solve(self.r, b)
        assert self.coupling is not None and self.r_coupled is not None
        nb = self.coupling.shape[1]
        xc = _solve(self.r_coupled, b[:, nb:])
        rhs = b[:, :nb] - (self.coupling @ xc[..., None])[..., 0]
        parts, at = [], 0
        for rs in self.blocks:
            parts.append(_solve(rs, rhs[:, at : at + rs.shape[1]]))
            at += rs.shape[1]
        return np.concatenate([*parts, xc], axis=1)


def _solve(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Batched ``a·x = b`` for vectors ``b`` (``np.linalg.solve``; raises when singular)."""
    if a.shape[-1] == 0:
        return np.zeros(b.shape)
    # float64 already: asarray only restores the dtype the stubs widen to floating[Any]
    return np.asarray(np.linalg.solve(a, b[..., None])[..., 0], dtype=float)


def whole_factor(k: NDArray[np.float64]) -> Factor:
    """Complete Householder QR of ``Kᵀ`` (``numpy.linalg.qr``), ``k`` ``(n, m, n_q)``."""
    m = k.shape[1]
    basis, r = np.linalg.qr(np.swapaxes(k, 1, 2), mode="complete")
    r = r[:, :m, :]
    diag = np.abs(np.diagonal(r, axis1=1, axis2=2))
    return Factor(basis[:, :, :m], basis[:, :, m:], diag, np.arange(m, dtype=np.intp), r)


def factor(k: NDArray[np.float64], blocks: RowBlocks | None, *, range_space: bool = True) -> Factor:
    """``Kᵀ`` factored as in the module docstring, ``k`` ``(n, m, n_q)``; by blocks when
    ``blocks`` is given (:func:`row_blocks` of the rows of ``k``), else the whole QR.
    ``range_space=False``: ``Z`` and ``|R_ii|`` only (by blocks, ``Y`` has no columns
    and the solves with ``R`` are not available), for the curvature test."""
    if blocks is None:
        return whole_factor(k)
    n, n_q, m = len(k), blocks.n_q, k.shape[1]
    kc = k[:, blocks.coupled]  # (n, c, n_q)
    c = kc.shape[1]
    n_s = m - c
    # per segment: its own rows' QR, [S_s T_s]; and the coupled rows on T_s
    bases, r_blocks, diags, kct_parts = [], [], [], []
    coupling = np.empty((n, n_s, c))
    at = 0
    for rows, cols, (r, w) in zip(blocks.rows, blocks.columns, blocks.sizes, strict=True):
        kc_seg = kc[:, :, cols]  # (n, c, w)
        if r:
            basis, rr = np.linalg.qr(np.swapaxes(k[:, rows][:, :, cols], 1, 2), mode="complete")
            rr = rr[:, :r, :]
            r_blocks.append(rr)
            diags.append(np.abs(np.diagonal(rr, axis1=1, axis2=2)))
            if range_space:
                coupling[:, at : at + r] = np.swapaxes(kc_seg @ basis[:, :, :r], 1, 2)
            at += r
            kct_parts.append(kc_seg @ basis[:, :, r:])
        else:
            basis = np.broadcast_to(np.eye(w), (n, w, w))
            kct_parts.append(kc_seg)
        bases.append(basis)
    y = np.zeros((n, n_q, m if range_space else 0))
    z = np.zeros((n, n_q, n_q - m))
    if c:
        basis_c, rc = np.linalg.qr(np.swapaxes(np.concatenate(kct_parts, axis=2), 1, 2), mode="complete")
        rc = rc[:, :c, :]
        diags.append(np.abs(np.diagonal(rc, axis1=1, axis2=2)))
    else:
        basis_c, rc = np.broadcast_to(np.eye(n_q - m), (n, n_q - m, n_q - m)), np.zeros((n, 0, 0))
    at_s = at_t = 0
    for basis, cols, (r, w) in zip(bases, blocks.columns, blocks.sizes, strict=True):
        part = basis_c[:, at_t : at_t + w - r]  # the rows of T_s's columns
        if range_space:
            y[:, cols, at_s : at_s + r] = basis[:, :, :r]
            y[:, cols, n_s:] = basis[:, :, r:] @ part[:, :, :c]
        z[:, cols] = basis[:, :, r:] @ part[:, :, c:]
        at_s += r
        at_t += w - r
    return Factor(y, z, np.concatenate(diags, axis=1), blocks.perm, None, tuple(r_blocks), coupling, rc)


def reduced(z: NDArray[np.float64], hess: NDArray[np.float64]) -> NDArray[np.float64]:
    """Symmetrised reduced Hessian ``Zᵀ·hess·Z``."""
    out = np.swapaxes(z, 1, 2) @ hess @ z
    sym: NDArray[np.float64] = 0.5 * (out + np.swapaxes(out, 1, 2))
    return sym


def extreme_eigenvalues(matrix: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Smallest eigenvalue and largest |eigenvalue| of symmetric ``matrix``."""
    eig = np.asarray(np.linalg.eigvalsh(matrix), dtype=float)  # float64 already (the stubs say floating[Any])
    lowest: NDArray[np.float64] = eig[:, 0]
    return lowest, np.maximum(np.abs(eig).max(axis=1), np.finfo(float).tiny)


def newton_step(
    fac: Factor,
    hess: NDArray[np.float64],
    red: NDArray[np.float64],
    f: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The Newton step ``[ΔQ; Δλ]`` of the KKT system ``[[H, Kᵀ], [K, 0]]·x = −F`` by the
    null-space method, with ``K[perm]ᵀ = Y·R`` and ``Z`` from :func:`factor`:
    ``ΔQ = −Y·R⁻ᵀφ + Z·p``, ``(ZᵀHZ)·p = −Zᵀ(F_Q + H·ΔQ_y)``, ``R·Δλ = −Yᵀ(F_Q + H·ΔQ)``
    (``φ`` and ``Δλ`` in the order ``perm``).

    The same step as the full ``(n_q + m)²`` LU solve in exact arithmetic, at the cost of
    the solves with ``R`` and one ``(n_q − m)²`` solve (the factor is needed anyway for
    the curvature test). ``ok`` is False where ``R`` or ``ZᵀHZ`` is (nearly) singular:
    those frames need the full system.
    """
    n_q = hess.shape[1]
    perm = fac.perm
    f_q, phi = f[:, :n_q], f[:, n_q:][:, perm]
    diag = fac.diag
    ok = diag.min(axis=1) > RANK_RTOL * np.maximum(diag.max(axis=1), np.finfo(float).tiny)
    step = np.full(f.shape, np.nan)
    if not ok.any():
        return step, ok
    if not ok.all():
        fac = fac.take(ok)
        hess, red, f_q, phi = (a[ok] for a in (hess, red, f_q, phi))
    y, z = fac.y, fac.z
    with np.errstate(all="ignore"):
        try:
            dq = -(y @ fac.solve_rt(phi)[..., None])[..., 0]
            rhs = -(np.swapaxes(z, 1, 2) @ (f_q + (hess @ dq[..., None])[..., 0])[..., None])
            dq = dq + (z @ np.linalg.solve(red, rhs))[..., 0]
            rest = -(f_q + (hess @ dq[..., None])[..., 0])
            dlam = fac.solve_r((np.swapaxes(y, 1, 2) @ rest[..., None])[..., 0])
        except np.linalg.LinAlgError:  # an exactly singular reduced Hessian: full system
            ok[:] = False
            return step, ok
    good = np.all(np.isfinite(dq), axis=1) & np.all(np.isfinite(dlam), axis=1)
    rows = np.flatnonzero(ok)
    step[rows, :n_q] = dq
    step[rows[:, None], n_q + perm[None, :]] = dlam
    ok[rows[~good]] = False
    return step, ok


__all__ = [
    "RANK_RTOL",
    "Factor",
    "RowBlocks",
    "extreme_eigenvalues",
    "factor",
    "newton_step",
    "reduced",
    "row_blocks",
    "whole_factor",
]
