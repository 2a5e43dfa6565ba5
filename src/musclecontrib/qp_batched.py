"""Batched QP solver: every frame's static-optimisation QP at once (METHOD.md §6).

Each frame k solves ``min ½·xᵀWx  s.t.  A_k·x = b_k,  l ≤ x ≤ u`` with a diagonal,
positive W shared by all frames (≈ 185 unknowns and 24 equality rows with TLEM 2.0).

Algorithm (documented with its measurements in ``docs/qp_solver.md``):

1. **Scaling.** With ``y = W^½·x`` and ``B = A·W^-½``, rows of B (and b) scaled to unit
   norm: the problem becomes ``min ½‖y‖², B·y = b, W^½·l ≤ y ≤ W^½·u`` with the same
   solution.
2. **Semismooth Newton on the dual.** The dual function
   ``g(μ) = bᵀμ − min_y∈box(½‖y‖² − μᵀB·y)`` is concave, piecewise quadratic and C¹,
   with maximiser ``y(μ) = clip(Bᵀμ, bounds)`` and gradient ``b − B·y(μ)``. A Newton
   step solves ``(B·D·Bᵀ + ρI)·d = b − B·y(μ)`` (D: indicator of the variables strictly
   inside their bounds; ρ a tiny regularisation for active sets that leave B·D rank
   deficient). The full step is taken when it passes Armijo's test on g; otherwise an
   exact line search maximises g along d (g is piecewise quadratic along a line: its
   derivative is piecewise linear, with breakpoints where variables meet their bounds).
   All frames iterate together as stacked NumPy arrays; a frame leaves the stack once
   finished. The generalised Hessian is updated by the columns whose state changed.
3. **Exact active-set finish.** Once the active set is stable (unchanged by a full
   Newton step), the equality-constrained QP on that set is solved as the minimum-norm
   solution of ``B_F·y_F = b − B_N·y_N`` by a QR factorisation of ``B_Fᵀ`` (so with
   ``cond(B_F)``, not ``cond(B_F·B_Fᵀ) = cond(B_F)²`` as normal equations would; the
   Grand Challenge frames reach cond(B_F·B_Fᵀ) = 4e14; the free rows packed under a
   block of zeros, its triangle inverted once), refined until the equality
   residual is at rounding level (the corrections accumulate in y: ``Bᵀμ`` recomputed
   would lose the small free values of the 1e-6-weighted forces to cancellation), and
   KKT is verified: the free variables within their bounds and the multipliers of the
   bounded ones of the right sign. Bounds are then exact (free values are clipped by at
   most the verification tolerance). An ill-conditioned active set (reciprocal
   condition of the row-equilibrated ``B_F·B_Fᵀ`` below 1e-15) is not finished: the
   frame iterates on, and keeps that reason if it never finishes.
4. **Warm start along the trial** (:func:`solve_sequence`): every 4th frame cold (from
   the multipliers of the problem without bounds), the others from the active set of a
   solved neighbour.
5. **Failure.** A frame that does not verify within ``max_iterations`` (its reason says
   if its last active set was ill-conditioned), whose dual is unbounded along an ascent
   direction (primal infeasible) or whose finish does not reach rounding level is
   returned unconverged with the reason: the caller hands it to DAQP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Regularisation of the generalised Hessian (its diagonal is ≤ 1 after scaling).
HESSIAN_REGULARISATION = 1e-13
#: Armijo's sufficient-increase constant for the full Newton step.
ARMIJO = 1e-4
#: A full step gaining more than (1 − this)·φ'(0) sees no curvature: searched instead.
LINEAR_GAIN = 1e-3
#: Relative tolerance of the KKT verification (bounds: of max|y|; multiplier signs: of
#: the terms of each Bᵀμ).
KKT_TOLERANCE = 1e-9
#: Relative equality residual (against the size of the terms of A·x and b) accepted.
RESIDUAL_TOLERANCE = 1e-13
#: Reciprocal condition of the row-equilibrated B_F·B_Fᵀ below which the finish is refused.
MIN_RECIPROCAL_CONDITION = 1e-15
#: Reason of a frame whose last active-set finish was ill-conditioned.
ILL_CONDITIONED = "batched: ill-conditioned active set"
#: Refinement steps of the active-set finish.
REFINEMENT_STEPS = 6


@dataclass(frozen=True, eq=False)
class BatchedSolution:
    """Result of :func:`solve_batched`.

    Attributes
    ----------
    x
        ``(n_frames, n_x)`` solutions, in the unknowns' units (N); NaN where not solved.
    solved
        ``(n_frames,)`` True where KKT was verified.
    reason
        ``(n_frames,)`` ``"solved"`` or why the frame was not solved.
    iterations
        ``(n_frames,)`` Newton iterations (finishing attempts included).
    multipliers
        ``(n_frames, n_eq)`` dual multipliers of the scaled equality rows (warm start).
    """

    x: NDArray[np.float64]
    solved: NDArray[np.bool_]
    reason: NDArray[np.str_]
    iterations: NDArray[np.int_]
    multipliers: NDArray[np.float64]


def _matvec(m: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Stacked matrix–vector product ``m[k] @ v[k]``."""
    return (m @ v[..., None])[..., 0]


def _rmatvec(m: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Stacked ``m[k]ᵀ @ v[k]``."""
    return (v[:, None, :] @ m)[:, 0, :]


def exact_line_search(
    c: NDArray[np.float64],
    g: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    slope0: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Maximiser ``t > 0`` of the dual along a direction, per frame.

    Along ``μ + t·d`` the dual's derivative is ``φ'(t) = dᵀb − Σᵢ gᵢ·clip(cᵢ + t·gᵢ)``
    with ``c = Bᵀμ`` and ``g = Bᵀd``: piecewise linear and non-increasing.

    Parameters
    ----------
    c, g
        ``(n_frames, n)``.
    lower, upper
        ``(n,)`` bounds of y.
    slope0
        ``(n_frames,)`` ``φ'(0) > 0``.

    Returns
    -------
    ndarray
        ``(n_frames,)`` step; ``inf`` where φ' stays positive (the dual is unbounded:
        the primal is infeasible).
    """
    nf = c.shape[0]
    q = g * g
    # Variables free just after t = 0 (inside, or on a bound and moving inwards).
    free0 = ((c > lower) | ((c == lower) & (g > 0))) & ((c < upper) | ((c == upper) & (g < 0)))
    s0 = -np.einsum("fi,fi->f", free0, q)
    # One event per finite bound: where the variable meets it at t > 0, entering the
    # free range (slope of φ' decreases by gᵢ²) or leaving it (increases by gᵢ²).
    parts, changes = [], []
    for bound, inward in ((lower, g > 0), (upper, g < 0)):
        columns = np.flatnonzero(np.isfinite(bound))
        if columns.size == 0:
            continue
        gc = g[:, columns]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (bound[columns] - c[:, columns]) / gc
        parts.append(np.where((t > 0) & (gc != 0), t, np.inf))
        changes.append(np.where(inward[:, columns], -q[:, columns], q[:, columns]))
    if not parts:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(s0 < 0, slope0 / -s0, np.inf)
    events = np.concatenate(parts, axis=1) if len(parts) > 1 else parts[0]
    change = np.concatenate(changes, axis=1) if len(changes) > 1 else changes[0]
    order = np.argsort(events, axis=1)
    events = np.take_along_axis(events, order, 1)
    finite = np.isfinite(events)
    change = np.where(finite, np.take_along_axis(change, order, 1), 0.0)
    events = np.where(finite, events, 0.0)
    zero = np.zeros((nf, 1))
    slopes = s0[:, None] + np.concatenate([zero, np.cumsum(change, axis=1)], axis=1)  # on segment k
    starts = np.concatenate([zero, events], axis=1)
    lengths = np.where(finite, np.diff(starts, axis=1), 0.0)
    derivative = slope0[:, None] + np.concatenate([zero, np.cumsum(slopes[:, :-1] * lengths, axis=1)], axis=1)
    # The segment where φ' reaches zero: the first one at whose end φ' ≤ 0, or the
    # last (unbounded) one after the last finite event.
    last = np.sum(finite, axis=1)
    k = np.minimum(
        np.argmax(np.concatenate([finite & (derivative[:, 1:] <= 0), ~zero.astype(bool)], axis=1), axis=1), last
    )
    rows = np.arange(nf)
    slope = slopes[rows, k]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(slope < 0, starts[rows, k] + derivative[rows, k] / -slope, np.inf)


def solve_batched(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    weights: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    *,
    max_iterations: int = 50,
    multipliers: NDArray[np.float64] | None = None,
    free_start: NDArray[np.bool_] | None = None,
) -> BatchedSolution:
    """Solve ``min ½xᵀWx, a[k]·x = b[k], lower ≤ x ≤ upper`` for every frame k at once.

    Parameters
    ----------
    a
        ``(n_frames, n_eq, n_x)`` equality matrices (finite).
    b
        ``(n_frames, n_eq)`` right-hand sides (finite), N.
    weights
        ``(n_x,)`` diagonal of W (> 0).
    lower, upper
        ``(n_x,)`` bounds (``±inf`` where free), N.
    max_iterations
        Newton iterations before a frame is given up.
    multipliers
        Optional ``(n_frames, n_eq)`` warm start (``BatchedSolution.multipliers``).
    free_start
        Optional ``(n_frames, n_x)`` warm start by an active set (True: strictly inside
        its bounds), e.g. a neighbouring frame's solution: the first iterate solves the
        equality-constrained problem on that set. Unlike the multipliers of the reduced
        rows, an active set carries over between frames whose null-space bases differ.

    Returns
    -------
    BatchedSolution
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    nf, m, n = a.shape
    root = np.sqrt(weights)
    # Bᵀ (n_x × n_eq per frame) is the one copy kept: its rows are gathered for the
    # Hessian updates, and B·v is computed as vᵀ·Bᵀ. C-contiguous (a transposed view
    # divided by the weights would keep a's layout, and every gather of its rows would
    # copy the whole stack).
    bta = np.divide(np.swapaxes(a, 1, 2), root[:, None], out=np.empty((nf, n, m)))
    norm = np.sqrt(np.einsum("fij,fij->fj", bta, bta))
    norm[norm == 0] = 1.0
    bta /= norm[:, None, :]
    bs = b / norm
    ly, uy = lower * root, upper * root
    eye = np.eye(m)

    x = np.full((nf, n), np.nan)
    solved = np.zeros(nf, dtype=bool)
    reason = np.full(nf, f"batched: not converged in {max_iterations} iterations", dtype=object)
    iterations = np.zeros(nf, dtype=int)
    mu_out = np.full((nf, m), np.nan)
    if multipliers is not None:
        mu = np.array(multipliers, dtype=float)
        start = None
    else:
        # Start: the multipliers of the problem on the given active set (bounded
        # variables at their finite bound), or without bounds.
        start = np.ones((nf, n), dtype=bool) if free_start is None else np.asarray(free_start, dtype=bool)
        at = np.where(np.isfinite(ly), ly, np.where(np.isfinite(uy), uy, 0.0))
        rhs = bs - _rmatvec(bta, np.where(start, 0.0, at))
        hessian = _update_hessian(np.zeros((nf, m, m)), bta, start, start)
        mu = np.linalg.solve(hessian + HESSIAN_REGULARISATION * eye, rhs[..., None])[..., 0]

    # Working set: the frames still iterating, compacted whenever some leave.
    active = np.arange(nf)
    bsa = bs
    c = _matvec(bta, mu)
    free = (c > ly) & (c < uy)
    if start is None:
        hessian = _update_hessian(np.zeros((nf, m, m)), bta, free, free)
    else:
        hessian = _update_hessian(hessian, bta, free != start, free)
    stable = np.zeros(nf, dtype=bool)  # the last step was a full step that kept the active set
    for it in range(max_iterations + 1):
        leave = np.zeros(active.size, dtype=bool)
        # --- exact finish where the active set is stable
        if stable.any():
            rows = np.flatnonzero(stable)
            if rows.size == active.size:  # every frame: no copy of the stacks
                done, xs, why, mu_f = _finish(bta, bsa, free, c, ly, uy)
            else:
                done, xs, why, mu_f = _finish(bta[rows], bsa[rows], free[rows], c[rows], ly, uy)
            frames = active[rows]
            x[frames[done]] = xs[done] / root
            mu_out[frames] = mu_f
            solved[frames[done]] = True
            reason[frames[done]] = "solved"
            # An ill-conditioned active set may be a passing one (warm starts cross
            # such sets on the Grand Challenge frames): the frame iterates on, and the
            # reason stays if it does not finish.
            ill = why == ILL_CONDITIONED
            reason[frames[ill]] = f"{ILL_CONDITIONED} (not converged in {max_iterations} iterations)"
            hard = (why != "") & ~ill
            reason[frames[hard]] = why[hard]
            leave[rows[done | hard]] = True
        if leave.any():
            keep = ~leave
            active, bta, bsa, c = active[keep], bta[keep], bsa[keep], c[keep]
            free, hessian, mu = free[keep], hessian[keep], mu[keep]
        if active.size == 0 or it == max_iterations:
            break
        iterations[active] += 1
        y = np.clip(c, ly, uy)
        r = bsa - _rmatvec(bta, y)
        d = np.linalg.solve(hessian + HESSIAN_REGULARISATION * eye, r[..., None])[..., 0]
        g = _matvec(bta, d)
        slope0 = np.einsum("fi,fi->f", d, r)
        # Armijo's test of the full step on the dual g(μ) = bᵀμ + Σ h(cᵢ), h(c) = ½y² − c·y:
        # its gain g(μ + d) − g(μ) = φ'(0) + Σ [h(cᵢ + gᵢ) − h(cᵢ) + gᵢ·yᵢ], summed per
        # variable without the cancellation of two dual values of order 1e6 (−½gᵢ² for a
        # variable free before and after, 0 for one held at the same bound).
        c1 = c + g
        y1 = np.clip(c1, ly, uy)
        free1 = (c1 > ly) & (c1 < uy)
        same = (free & free1) | ((c <= ly) & (c1 <= ly)) | ((c >= uy) & (c1 >= uy))
        crossing = np.where(same, 0.0, (0.5 * y1 - c1) * y1 - (0.5 * y - c) * y + g * y)
        gain = slope0 + np.sum(np.where(free & free1, -0.5 * g * g, crossing), axis=1)
        # The full step is taken where it passes Armijo's test and the dual is seen to
        # curve along d (gain < slope0; a Newton step on the right active set gains
        # slope0 / 2). Where the dual is linear along d (a rank-deficient active set),
        # the exact search goes to the next breakpoint or finds the dual unbounded.
        # (slope0 ≤ 0: r at rounding level, nothing left to search for.)
        full = ((gain >= ARMIJO * slope0) & (gain <= (1.0 - LINEAR_GAIN) * slope0)) | (slope0 <= 0)
        step = np.ones(active.size)
        if not full.all():
            search = ~full
            step[search] = exact_line_search(c[search], g[search], ly, uy, slope0[search])
        unbounded = ~np.isfinite(step)
        step[unbounded] = 0.0
        mu = mu + step[:, None] * d
        c = np.where(full[:, None], c1, c + step[:, None] * g)
        new_free = (c > ly) & (c < uy)
        changed = new_free != free
        stable = full & ~changed.any(axis=1)
        hessian = _update_hessian(hessian, bta, changed, new_free)
        free = new_free
        if unbounded.any():
            reason[active[unbounded]] = "batched: dual unbounded (infeasible)"
            keep = ~unbounded
            active, bta, bsa, c = active[keep], bta[keep], bsa[keep], c[keep]
            free, hessian, mu, stable = free[keep], hessian[keep], mu[keep], stable[keep]
    mu_out[active] = mu
    return BatchedSolution(x, solved, reason.astype(str), iterations, mu_out)


def _gather_rows(
    rows: NDArray[np.float64], mask: NDArray[np.bool_], lead: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """Rows of ``rows`` (``(n_frames, n_x, n_eq)``, C-contiguous) where ``mask``, packed
    per frame in their order after ``lead`` rows of zeros and zero-padded:
    ``(n_frames, lead + max count, n_eq)``, with the frame, the row index in ``rows`` and
    the position after the lead of each picked row."""
    nf, n, m = rows.shape
    frame, column = np.nonzero(mask)
    counts = np.bincount(frame, minlength=nf)
    position = np.arange(frame.size) - (np.cumsum(counts) - counts)[frame]
    packed = np.zeros((nf, lead + int(counts.max(initial=0)), m))
    packed[frame, lead + position] = np.take(rows.reshape(nf * n, m), frame * n + column, axis=0)
    return packed, frame, column, position


def solve_sequence(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    weights: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    *,
    levels: int = 2,
    max_iterations: int = 50,
) -> BatchedSolution:
    """:func:`solve_batched` on a sequence of frames, warm-started from neighbours.

    Successive frames of a trial have nearly the same active set. Every
    ``2**levels``-th frame is solved cold; then, level by level, the frames halfway
    between already solved ones are solved at once, each started from the active set of
    its solved neighbour ``2**j`` frames earlier (a neighbour that was not solved gives
    no warm start). With ``levels=0`` every frame starts cold.

    Parameters and result as :func:`solve_batched` (``iterations`` counts each frame's
    own iterations).
    """
    nf, m = a.shape[:2]
    n = weights.size
    x = np.full((nf, n), np.nan)
    solved = np.zeros(nf, dtype=bool)
    reason = np.empty(nf, dtype=object)
    iterations = np.zeros(nf, dtype=int)
    mu = np.full((nf, m), np.nan)
    stride = 2 ** max(int(levels), 0)
    frames = np.arange(0, nf, stride)
    level = slice(0, nf, stride)  # the frames as a slice: a view of the stack, not a copy
    start: NDArray[np.bool_] | None = None
    while True:
        if frames.size:
            out = solve_batched(
                a[level], b[level], weights, lower, upper, max_iterations=max_iterations, free_start=start
            )
            x[frames], solved[frames], reason[frames] = out.x, out.solved, out.reason
            iterations[frames], mu[frames] = out.iterations, out.multipliers
        if stride == 1:
            break
        stride //= 2
        frames = np.arange(stride, nf, 2 * stride)
        level = slice(stride, nf, 2 * stride)
        neighbour = frames - stride
        start = np.where(solved[neighbour][:, None], (x[neighbour] > lower) & (x[neighbour] < upper), True)
    return BatchedSolution(x, solved, reason.astype(str), iterations, mu)


def _update_hessian(
    hessian: NDArray[np.float64], rows: NDArray[np.float64], changed: NDArray[np.bool_], free: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """``B·D·Bᵀ`` updated by the columns of B whose free state changed (``rows`` is
    ``Bᵀ``, ``(n_frames, n_x, n_eq)``): recomputed from the free columns when as many
    changed as are free."""
    width = int(changed.sum(axis=1).max())
    if width == 0:
        return hessian
    if width >= int(free.sum(axis=1).max()):
        # (All rows free: the gather would copy them as they are.)
        picked = rows if free.all() else _gather_rows(rows, free)[0]
        return np.swapaxes(picked, 1, 2) @ picked
    picked, frame, _, position = _gather_rows(rows, changed)
    sign = np.zeros(picked.shape[:2])
    sign[frame, position] = np.where(free[changed], 1.0, -1.0)
    return hessian + np.swapaxes(picked * sign[..., None], 1, 2) @ picked


def _finish(
    bt: NDArray[np.float64],
    bs: NDArray[np.float64],
    free: NDArray[np.bool_],
    c: NDArray[np.float64],
    ly: NDArray[np.float64],
    uy: NDArray[np.float64],
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.str_], NDArray[np.float64]]:
    """Exact solution on the active set (QR of ``B_Fᵀ``), KKT verified.

    On the active set the problem is the minimum-norm solution of ``B_F·y_F = b − B_N·y_N``
    (bounded variables at their bound): with ``B_Fᵀ = Q·R``, ``y_F = Q·R⁻ᵀ·(b − B_N·y_N)``
    and ``μ = R⁻¹·R⁻ᵀ·(b − B_N·y_N)``. The Householder QR is that of ``[0; B_Fᵀ]``, the
    free rows packed under an m × m block of zeros (Q's rows of that block are dropped):
    numerically the modified Gram–Schmidt QR of ``B_Fᵀ`` (Björck & Paige 1992, SIAM J.
    Matrix Anal. Appl. 13:176–190), every reflector's pivot an exact zero. Packed without
    the block, the solutions were 2.8e-9 N (median) from the exact ones on the Schreiber
    frames with TLEM 2.0; with it 2.1e-11 N, as accurate as the QR of the whole
    ``n_x × m`` matrix with zero rows for the bounded variables (which it replaces: its
    first m rows, the pivots, were zero rows of held muscles or free ones; 1.7e-11 N),
    and more so with Delp 1990 (3.4e-11 against 8.8e-9 N), at about half the rows
    (``docs/qp_solver.md``). The
    QR works with ``cond(B_F)``, not with ``cond(B_F·B_Fᵀ) = cond(B_F)²`` as the normal
    equations do: on the Grand Challenge frames cond(B_F·B_Fᵀ) reaches 3e14 and the
    normal equations (regularised by 1e-15) stalled at residuals of 1e-7 N.

    Returns ``(verified, y, hard_failure, μ)``: ``hard_failure`` is a reason where the
    frame must go to the fallback (ill-conditioned active set, or a finish that does not
    reach rounding level), ``""`` where it may iterate on.

    The triangle is inverted once (:func:`_conditioned_inverse`, which also decides the
    conditioning): the refinement's solves with ``Rᵀ`` and the multipliers' solve with
    ``R`` are products with that inverse, not a new LU factorisation of the triangle
    per solve; the refinement corrects what the inverse's rounding leaves.
    """
    m = bt.shape[2]
    # Bounded variables at the bound that holds them (c = Bᵀμ of the iterate beyond it).
    y = np.where(free, 0.0, np.where(c >= uy, uy, ly))
    absb = np.abs(bt)
    if y.any():
        rhs = bs - _rmatvec(bt, y)  # b − B_N·y_N
        scale = np.abs(bs) + _rmatvec(absb, np.abs(y))  # the bounded terms of the residual's scale
    else:  # every bounded variable at a zero bound (the static optimisation's): the same values
        rhs, scale = bs.copy(), np.abs(bs)
    # The free rows of Bᵀ packed per frame (in their order) below m rows of zeros (see
    # above); the refinement works on them alone, Q's rows of them giving y_F.
    picked, frame, column, position = _gather_rows(bt, free, lead=m)
    q, r_factor = np.linalg.qr(picked)
    conditioned, inv_r = _conditioned_inverse(r_factor)
    bf, qf = picked[:, m:], q[:, m:]  # zero rows past each frame's free count
    absbf = np.abs(bf)
    yf = np.zeros(bf.shape[:2])
    z = np.zeros_like(bs)
    for step in range(REFINEMENT_STEPS + 1):
        r = rhs - _rmatvec(bf, yf)
        accurate = np.all(np.abs(r) <= RESIDUAL_TOLERANCE * (scale + _rmatvec(absbf, np.abs(yf))), axis=1)
        # One refinement step beyond the first accurate one (the residual's rounding
        # level is reached in 1–3 steps; the QR's first solve is not refined yet).
        if accurate.all() and step >= 2:
            break
        dz = _rmatvec(inv_r, r)  # R⁻ᵀ·r
        z += dz
        yf += _matvec(qf, dz)
    y[frame, column] = yf[frame, position]
    total = _matvec(inv_r, z)  # μ = R⁻¹·z
    size = np.max(np.abs(y), axis=1, keepdims=True)
    feasible = np.all(~free | ((y >= ly - KKT_TOLERANCE * size) & (y <= uy + KKT_TOLERANCE * size)), axis=1)
    # Multipliers of the bounded variables: c = Bᵀμ beyond the bound that holds them.
    # Tolerance of each sign: relative to the size of the terms that make up its cᵢ
    # (Σ_r |B_ri|·|μ_r|, the scale of cᵢ's rounding), not to max|c|: held muscles reach
    # c ≈ 6.5e6 while a multiplier of the wrong sign may be 3.5e-3 (Schreiber/TLEM 2.0
    # frame 212, confirmed wrong by the exact KKT check, docs/qp_solver.md).
    c = _matvec(bt, total)
    csize = _matvec(absb, np.abs(total))
    bounded = ~free
    signs = np.all(~(bounded & (y <= ly)) | (c <= ly + KKT_TOLERANCE * csize), axis=1) & np.all(
        ~(bounded & (y >= uy)) | (c >= uy - KKT_TOLERANCE * csize), axis=1
    )
    verified = feasible & signs & accurate & conditioned
    why = np.where(conditioned, "", ILL_CONDITIONED).astype(object)
    why[conditioned & feasible & signs & ~accurate] = "batched: active-set finish not accurate"
    return verified, np.clip(y, ly, uy), why.astype(str), total


def _conditioned_inverse(r_factor: NDArray[np.float64]) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Whether each active set is well enough conditioned to be finished, and ``R⁻¹``.

    ``r_factor`` is the ``(n_frames, m, m)`` triangle of the QR of ``B_Fᵀ``. The test
    (as before this function) is the reciprocal condition ``(σ_min/σ_max)²`` of ``S``,
    R with its columns scaled to unit norm (B_F·B_Fᵀ with the rows of B_F equilibrated
    on the free variables: the QR's accuracy does not depend on that scaling; the rows'
    norm over all variables, 1, would count a row with few free variables as
    ill-conditioned), against :data:`MIN_RECIPROCAL_CONDITION`. It is decided without an
    SVD where a bound settles it: ``σ_max ≤ ‖S‖_F = √m`` (unit columns) and
    ``1/σ_min ≤ ‖S⁻¹‖_F`` with ``S⁻¹ = D·R⁻¹`` (D the columns' norms), so ``(σ_min/σ_max)² ≥ 1/(‖S‖_F²·‖S⁻¹‖_F²)``;
    where that bound is at least twice the threshold (a margin far above the rounding of
    the computed inverse, ≤ cond·ε ≈ 1e-8 there) the frame is conditioned, as the SVD
    would find. The bound is at most ``m²`` times too small, so the SVD is computed only
    on frames with ``(σ_min/σ_max)² < 2e-15·m²`` (≈ 1.2e-12 with 24 rows), a few
    ill-conditioned ones. A triangle with a diagonal entry below ``√(1e-15)`` of its
    column's norm is not inverted (``(σ_min/σ_max)² ≤ min|S_kk|²`` is then below the
    conditioned range, ``σ_max ≥ 1``; and the inverse's growth, at most
    ``(1 + 1/min|S_kk|)^m``, keeps every inverted one finite).

    Returns ``(conditioned, inverse)``: the inverse is the identity on the frames that
    are not conditioned (they are failed by the caller; the identity only lets the
    stacked products run).
    """
    nf, m = r_factor.shape[:2]
    norm = np.linalg.norm(r_factor, axis=1)  # of R's columns = of B_F's rows on the free variables
    diagonal = np.abs(np.diagonal(r_factor, axis1=1, axis2=2))
    margin = 2.0 * MIN_RECIPROCAL_CONDITION
    regular = np.all((norm > 0) & (diagonal >= np.sqrt(MIN_RECIPROCAL_CONDITION) * norm), axis=1)
    eye = np.eye(m)
    inverse = np.linalg.inv(np.where(regular[:, None, None], r_factor, eye))
    scaled_inverse = norm[:, :, None] * inverse  # S⁻¹ = D·R⁻¹
    with np.errstate(divide="ignore"):
        bound = 1.0 / (m * np.einsum("fij,fij->f", scaled_inverse, scaled_inverse))
    conditioned = regular & (bound >= margin)
    unsure = np.flatnonzero(~conditioned)
    if unsure.size:
        sub = r_factor[unsure]
        sub_norm = norm[unsure]
        scaled = sub / np.where(sub_norm > 0, sub_norm, 1.0)[:, None, :]
        singular = np.linalg.svd(scaled, compute_uv=False)
        rcond = (singular[:, -1] / np.maximum(singular[:, 0], np.finfo(float).tiny)) ** 2
        conditioned[unsure] = rcond >= MIN_RECIPROCAL_CONDITION
        # (Regular, as σ_min ≤ min|S_kk|; inverted here should rounding say otherwise.)
        late = conditioned & ~regular
        if late.any():
            inverse[late] = np.linalg.inv(r_factor[late])
    inverse = np.where(conditioned[:, None, None], inverse, eye)
    return conditioned, inverse
