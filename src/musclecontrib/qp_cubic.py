"""The static optimisation with a cubic muscle term (``activation3``), every frame at once.

Each frame k solves the convex problem

    min  J(x) = Σ_l κ_l f_l³ + ½ Σ_j w_j λ_j²   s.t.  A_k·x = b_k,  f ≥ 0,  bounds on λ,

``x = [f; λ]``, κ > 0 (:func:`musclecontrib.optimisation.muscle_cost_terms`). It is not a
QP; it is solved by iteratively reweighted quadratic programs with an exact line search:

1. **Start**: the solution of the QP with the quadratic (``activation2``) weights.
2. **Weighted QP**: with the muscle weights ``v_l = 3κ_l·max(f_l, ε·F_max,l)`` (ε =
   :data:`ACTIVATION_FLOOR`) and the λ weights w, ``x̂ = argmin ½ Σ v_i x_i²`` under the same
   constraints. Its gradient at the current x, ``v·x``, is ∇J(x) (3κf², wλ) wherever the
   activation f/F_max exceeds ε, so ``d = x̂ − x`` is a descent direction of J (x̂ minimises the convex
   model, ∇J(x)ᵀd ≤ model(x̂) − model(x) ≤ 0) and a fixed point x̂ = x satisfies the KKT
   conditions of the cubic problem. As every finite bound is 0, scaling the unknowns by
   √v maps the bounds onto themselves: the weighted QPs are solved with unit weights on
   ``A·diag(v)^-½`` by the caller's QP solver (the batched solver and its fall-backs).
3. **Exact line search** on J along ``x + t·d``, t ∈ [0, 1] (feasible: both ends are):
   J'(t) = α + β·t + γ·t² (f stays ≥ 0, J is convex along the segment), its root.
4. **Convergence, checked on KKT**: the multipliers μ of the equality rows by least
   squares on the free unknowns (activation above ε, λ off its bound), then the stationarity
   residual ``∇J − Aᵀμ`` on the free unknowns and the sign of the bound multipliers on
   the others, relative to max|∇J|. A frame is solved when this is ≤ ``tolerance``
   (:data:`CUBIC_KKT_TOLERANCE`); one that does not reach it in ``max_iterations`` fails
   with its residual in the status. All frames iterate together; a solved frame leaves.

Lines below the activation ε = 1e-4 are taken as at their bound 0 by the KKT test
(their true gradient, 3κf² ≤ 3κε²F_max², is then ≈ 1e-7 of a line at 30 % activation).
The floor keeps the weights of the weighted QPs at least 1.5ε times the ``activation2``
weights (3κ_l·ε·F_max,l = 1.5ε·S²φ_l/F_max,l²): without it a line at f → 0 gets a weight
→ 0 and the weighted QPs become too ill-conditioned to be solved exactly (measured:
the batched solver, DAQP and quadprog all failed or returned wrong active sets on
gait2.mat frames with a floor of 1e-6 of the largest force).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ACTIVATION_FLOOR", "CUBIC_KKT_TOLERANCE", "CubicSolution", "cubic_kkt_residual", "solve_cubic"]

#: Relative KKT residual at which a frame is solved.
CUBIC_KKT_TOLERANCE: float = 1e-6
#: Activation (f / F_max) below which a line is treated as at zero (module docstring).
ACTIVATION_FLOOR: float = 1e-4

WeightedQP = Callable[
    [NDArray[np.float64], NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.str_]]
]


@dataclass(frozen=True, eq=False)
class CubicSolution:
    """Result of :func:`solve_cubic`.

    Attributes
    ----------
    x
        ``(n_frames, n_x)`` solutions, N (the last iterate where a frame failed).
    status
        ``(n_frames,)`` ``"solved"`` or why not.
    iterations
        ``(n_frames,)`` reweighted QPs solved.
    kkt_residual
        ``(n_frames,)`` final relative KKT residual (:func:`cubic_kkt_residual`).
    """

    x: NDArray[np.float64]
    status: NDArray[np.str_]
    iterations: NDArray[np.int_]
    kkt_residual: NDArray[np.float64]


def _split(x: NDArray[np.float64], n_lines: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return x[:, :n_lines], x[:, n_lines:]


def cubic_kkt_residual(
    a: NDArray[np.float64],
    x: NDArray[np.float64],
    joint_weights: NDArray[np.float64],
    cubic: NDArray[np.float64],
    lower: NDArray[np.float64],
    max_force_n: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Relative KKT residual of each frame's cubic problem (module docstring, step 4).

    Parameters
    ----------
    a
        ``(n_frames, n_eq, n_x)`` equality matrices.
    x
        ``(n_frames, n_x)`` primal points (feasible).
    joint_weights
        ``(n_x − n_lines,)`` weights w of the λ unknowns.
    cubic
        ``(n_lines,)`` coefficients κ.
    lower
        ``(n_x,)`` lower bounds (0 or −inf; every upper bound is +inf).
    max_force_n
        ``(n_lines,)`` F_max of each line, N (activation floor).

    Returns
    -------
    ndarray
        ``(n_frames,)`` max over unknowns of the stationarity residual (free unknowns) and
        of the negative part of the bound multipliers (unknowns at their bound), over
        max|∇J|.
    """
    n_lines = cubic.size
    f, lam = _split(x, n_lines)
    gradient = np.concatenate([3.0 * cubic * f * f, joint_weights * lam], axis=1)
    at_muscle = f <= ACTIVATION_FLOOR * max_force_n
    size = np.max(np.abs(x), axis=1, keepdims=True)
    at_force = np.isfinite(lower[n_lines:]) & (lam - lower[n_lines:] <= 1e-12 * size)
    free = ~np.concatenate([at_muscle, at_force], axis=1)
    at_bound = ~free & np.isfinite(lower)
    a_free = a * free[:, None, :]
    mu = (np.linalg.pinv(np.swapaxes(a_free, 1, 2)) @ np.where(free, gradient, 0.0)[..., None])[..., 0]
    r = gradient - (mu[:, None, :] @ a)[:, 0, :]
    violation = np.where(free, np.abs(r), np.where(at_bound, np.maximum(-r, 0.0), 0.0))
    scale = np.max(np.abs(gradient), axis=1)
    scale[scale == 0] = 1.0
    out: NDArray[np.float64] = np.max(violation, axis=1) / scale
    return out


def _step(
    f: NDArray[np.float64],
    lam: NDArray[np.float64],
    df: NDArray[np.float64],
    dlam: NDArray[np.float64],
    joint_weights: NDArray[np.float64],
    cubic: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Exact minimiser over [0, 1] of J along the direction (J'(t) = α + βt + γt²)."""
    alpha = np.sum(joint_weights * dlam * lam, axis=1) + np.sum(3.0 * cubic * df * f * f, axis=1)
    beta = np.sum(joint_weights * dlam * dlam, axis=1) + np.sum(6.0 * cubic * df * df * f, axis=1)
    gamma = np.sum(3.0 * cubic * df**3, axis=1)
    t = np.ones(f.shape[0])
    descent = alpha < 0
    slope1 = alpha + beta + gamma
    inside = descent & (slope1 > 0)  # J' changes sign in (0, 1): its root
    disc = np.sqrt(np.maximum(beta**2 - 4.0 * alpha * gamma, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.where(beta + disc > 0, -2.0 * alpha / (beta + disc), 1.0)  # the root in (0, 1], stably
    t[inside] = np.clip(root[inside], 0.0, 1.0)
    t[~descent] = 0.0
    return t


def solve_cubic(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    joint_weights: NDArray[np.float64],
    cubic: NDArray[np.float64],
    max_force_n: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    x0: NDArray[np.float64],
    weighted_qp: WeightedQP,
    *,
    tolerance: float = CUBIC_KKT_TOLERANCE,
    max_iterations: int = 200,
) -> CubicSolution:
    """Solve every frame's cubic problem (module docstring).

    Parameters
    ----------
    a, b
        ``(n_frames, n_eq, n_x)``, ``(n_frames, n_eq)`` equality rows.
    joint_weights
        ``(n_x − n_lines,)`` quadratic weights of the λ unknowns.
    cubic
        ``(n_lines,)`` κ > 0 of the muscle term Σ κ f³.
    max_force_n
        ``(n_lines,)`` F_max of each line, N (the activation floor ε·F_max).
    lower, upper
        ``(n_x,)`` bounds: every finite bound must be 0 (lower) and every upper +inf.
    x0
        ``(n_frames, n_x)`` feasible start (the quadratic solution); NaN rows are skipped
        (status ``"no start"``).
    weighted_qp
        ``weighted_qp(a_scaled, b_frames) -> (u, solved, status)``: the QPs ``min ½‖u‖²,
        a_scaled[k]·u = b_frames[k]``, same bounds, for the frames given.
    tolerance, max_iterations
        Relative KKT residual of a solved frame; reweighted QPs at most.

    Raises
    ------
    ValueError
        A finite bound other than a zero lower bound.
    """
    finite_lower = lower[np.isfinite(lower)]
    if np.any(finite_lower != 0.0) or np.any(np.isfinite(upper)):
        raise ValueError("cubic muscle cost: every finite bound must be a zero lower bound")
    n_lines = cubic.size
    x = np.array(x0, dtype=float)
    nf = x.shape[0]
    status = np.full(nf, "no start (the quadratic solution failed)", dtype=object)
    iterations = np.zeros(nf, dtype=int)
    kkt = np.full(nf, np.nan)
    active = np.flatnonzero(np.all(np.isfinite(x), axis=1))
    for it in range(max_iterations + 1):
        if active.size == 0:
            break
        kkt[active] = cubic_kkt_residual(a[active], x[active], joint_weights, cubic, lower, max_force_n)
        done = kkt[active] <= tolerance
        status[active[done]] = "solved"
        active = active[~done]
        if active.size == 0:
            break
        if it == max_iterations:
            for k in active:
                status[k] = f"activation3: KKT residual {kkt[k]:.1e} above {tolerance:.0e} after {max_iterations} QPs"
            break
        f, lam = _split(x[active], n_lines)
        v = np.concatenate(
            [3.0 * cubic * np.maximum(f, ACTIVATION_FLOOR * max_force_n), np.broadcast_to(joint_weights, lam.shape)],
            axis=1,
        )
        root = np.sqrt(v)
        u, ok, why = weighted_qp(a[active] / root[:, None, :], b[active])
        iterations[active] += 1
        for k, reason in zip(active[~ok], why[~ok], strict=True):
            status[k] = f"activation3: weighted QP failed at iteration {it + 1}: {reason}"
        x_hat = u[ok] / root[ok]
        rows = active[ok]
        f, lam = _split(x[rows], n_lines)
        d = x_hat - x[rows]
        df, dlam = _split(d, n_lines)
        t = _step(f, lam, df, dlam, joint_weights, cubic)
        x[rows] = x[rows] + t[:, None] * d
        x[rows, :n_lines] = np.maximum(x[rows, :n_lines], 0.0)  # rounding of f + t·d at 0
        stalled = t == 0.0
        for k in rows[stalled]:
            kkt[k] = cubic_kkt_residual(a[[k]], x[[k]], joint_weights, cubic, lower, max_force_n)[0]
            status[k] = "solved" if kkt[k] <= tolerance else f"activation3: no descent at KKT residual {kkt[k]:.1e}"
        active = rows[~stalled]
    return CubicSolution(x, status.astype(str), iterations, kkt)
