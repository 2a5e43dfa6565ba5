"""EMG-informed static optimisation: the measured muscle activity inside the QP
(issue 22; ``docs/emg_informed.md``).

The per-frame QPs of :func:`musclecontrib.optimisation.build_problem` (``min ½XᵀWX``,
``A_t·X_t = b_t``, bounds) are stacked block-diagonally over the trial's frames and
joined by one unknown gain per measured muscle, shared by all frames:

    min  Σ_t ½·X_tᵀ·W·X_t  +  Σ_m Σ_t ½·c_m·(F_m,t − g_m·e_m,t)²
    s.t. A_t·X_t = b_t,  bounds of X_t (f ≥ 0, sign bounds),  g_m ≥ 0,

where ``F_m,t = P_m·f_t`` is the muscle's force (the sum of its lines: a row of the
geometry's pooling matrix, so that a muscle's lines share its envelope), ``e_m,t`` its
normalised, delayed envelope at frame t, ``g_m`` (N) the force that a normalised
envelope of 1 stands for. With ``Fmax_m`` the muscle's maximal isometric force,
``g_m = s_m·Fmax_m``: the tracking term is the issue's ``Σ(F_m,t − s_m·e_m,t·Fmax_m)²``
with ``s_m ≥ 0`` (a free positive gain absorbs ``Fmax_m`` and the normalisation, so
neither changes the solution). ``c_m = emg_weight × w_m`` with ``w_m = 1/Σ_l(1/w_l)``
the weight the static optimisation itself puts on the muscle's force (its lines' cost
½Σ w_l·f_l² at the best split of ``F_m`` over them is ½·w_m·F_m²): the tracking is
weighted relative to the muscle's own cost, whatever the cost and however many lines
draw the muscle (``emg_weight = 1``: tracking and effort weigh alike); the muscles
without EMG keep W alone.

The QP is convex (strictly in X; the gains are fixed by the tracking wherever an
envelope is not zero) and sparse; it is written with the tracking residuals
``r_m,t = P_m·f_t − g_m·e_m,t`` as unknowns, which keeps the Hessian diagonal. It is
solved by PIQP (proximal interior point, sparse LDLᵀ of the full KKT system), the
fastest of the sparse solvers measured (``docs/emg_informed.md``), then, where a
frame's equality residual misses 1e-9 N, polished exactly: the bounds the
interior-point solution holds active are fixed and the equality-constrained KKT system
solved directly; the polished point is kept when it is feasible and its bound
multipliers are non-negative (the exact KKT point), otherwise the interior-point
solution (clipped to its bounds). Every frame's equality
residual is checked against ``equality_tolerance_n`` as for the per-frame solve.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sparse
from numpy.typing import NDArray

from musclecontrib.errors import MuscleContribError
from musclecontrib.optimisation import OptimisationSettings, StaticProblem, StaticResult

__all__ = [
    "EmgTracking",
    "EmgInformedResult",
    "CoupledSolution",
    "usable_tracking",
    "solve_coupled",
    "solve_emg_informed",
]

#: A channel whose envelope's range over the analysed frames is below this fraction of
#: its maximum is flat (no pattern to track) and left out of the tracking.
FLAT_RANGE_FRACTION = 1e-3


@dataclass(frozen=True, eq=False)
class EmgTracking:
    """The measured envelopes that enter the optimisation.

    Attributes
    ----------
    muscles
        Model muscles tracked, ``(n_m,)``.
    channels
        The EMG channel (or channels, ``"a+b"``) of each muscle, as the file labels them.
    envelopes
        ``(n_frames, n_m)`` normalised envelopes at the analysed frames, delayed by the
        electromechanical delay (dimensionless, ≥ 0).
    pooling
        ``(n_m, n_lines)`` rows of the geometry's line → muscle pooling matrix.
    normalisation
        How each muscle's envelope was normalised (``"MVC"`` or ``"trial maximum"``).
    notes
        What was assumed or left out (flat channels, other-limb channels...).
    """

    muscles: tuple[str, ...]
    channels: tuple[str, ...]
    envelopes: NDArray[np.float64]
    pooling: NDArray[np.float64]
    normalisation: tuple[str, ...]
    notes: tuple[str, ...] = ()

    @property
    def n_muscles(self) -> int:
        """Number of tracked muscles."""
        return len(self.muscles)

    def subset(self, keep: NDArray[np.bool_] | list[bool], note: str | None = None) -> EmgTracking:
        """The tracking of the muscles ``keep`` selects."""
        keep = np.asarray(keep, dtype=bool)
        return EmgTracking(
            tuple(m for m, k in zip(self.muscles, keep, strict=True) if k),
            tuple(c for c, k in zip(self.channels, keep, strict=True) if k),
            self.envelopes[:, keep],
            self.pooling[keep],
            tuple(n for n, k in zip(self.normalisation, keep, strict=True) if k),
            self.notes + ((note,) if note else ()),
        )


def usable_tracking(tracking: EmgTracking) -> EmgTracking:
    """``tracking`` without its flat or non-finite channels (each named in a note).

    A channel is flat when its envelope's range over the analysed frames is below
    :data:`FLAT_RANGE_FRACTION` of its maximum (or its maximum is not positive), or
    has a non-finite value: a gain on it would track a constant, or nothing.
    """
    e = tracking.envelopes
    finite = np.all(np.isfinite(e), axis=0)
    top = np.where(finite, np.max(np.where(np.isfinite(e), e, -np.inf), axis=0), np.nan)
    spread = np.where(finite, np.ptp(np.where(np.isfinite(e), e, 0.0), axis=0), 0.0)
    flat = ~finite | ~(top > 0) | (spread <= FLAT_RANGE_FRACTION * np.where(top > 0, top, 1.0))
    if not flat.any():
        return tracking
    names = [f"{c} ({m})" for c, m, f in zip(tracking.channels, tracking.muscles, flat, strict=True) if f]
    return tracking.subset(~flat, f"flat or non-finite EMG channel(s) left out of the tracking: {', '.join(names)}")


@dataclass(frozen=True, eq=False)
class CoupledSolution:
    """One solve of the coupled QP.

    Attributes
    ----------
    x
        ``(n_frames, n_x)`` unknowns of every frame (NaN on frames not solved).
    gains_n
        ``(n_m,)`` the force ``g_m`` a normalised envelope of 1 stands for, N.
    solved
        The solver reached its tolerance.
    status
        The solver's status word (and the polish's outcome).
    iterations
        Interior-point iterations.
    polished
        The exact active-set polish was kept.
    solve_time_s
        Wall time (assembly, solve, polish), s.
    """

    x: NDArray[np.float64]
    gains_n: NDArray[np.float64]
    solved: bool
    status: str
    iterations: int
    polished: bool
    solve_time_s: float


def _frames_to_solve(problem: StaticProblem, tracking: EmgTracking) -> NDArray[np.intp]:
    finite = np.all(np.isfinite(problem.a_eq), axis=(1, 2)) & np.all(np.isfinite(problem.b_eq), axis=1)
    return np.flatnonzero(finite & np.all(np.isfinite(tracking.envelopes), axis=1))


def _assemble(problem: StaticProblem, tracking: EmgTracking, frames: NDArray[np.intp], weight: float) -> dict[str, Any]:
    """The lifted coupled QP: unknowns ``[X_1 … X_T, g, r]`` (frames first)."""
    t_count, n_x, n_m = frames.size, problem.weights.size, tracking.n_muscles
    a = problem.a_eq[frames]
    n_eq = a.shape[1]
    # Dense per-frame blocks → one block-diagonal CSR matrix (no Python loop over frames).
    rows = np.repeat(np.arange(t_count * n_eq), n_x)
    cols = np.broadcast_to(np.arange(t_count)[:, None, None] * n_x + np.arange(n_x), (t_count, n_eq, n_x)).ravel()
    a_blocks = sparse.csr_matrix((a.ravel(), (rows, cols)), shape=(t_count * n_eq, t_count * n_x))
    pool = np.zeros((n_m, n_x))
    pool[:, : problem.n_lines] = tracking.pooling
    p_blocks = sparse.kron(sparse.eye(t_count), sparse.csr_matrix(pool), format="csr")
    e = tracking.envelopes[frames]
    e_rows = sparse.csr_matrix(
        (e.ravel(), (np.arange(t_count * n_m), np.tile(np.arange(n_m), t_count))), shape=(t_count * n_m, n_m)
    )
    # The weight the static optimisation puts on the muscle's force F: its lines' cost
    # ½Σ w_l·f_l² at the best split of F over them is ½·F²/Σ(1/w_l).
    line_weights = problem.weights[: problem.n_lines]
    muscle_weight = np.array([1.0 / np.sum(1.0 / line_weights[row > 0]) for row in tracking.pooling])
    c = weight * muscle_weight
    n = t_count * n_x + n_m + t_count * n_m
    hessian = sparse.diags(
        np.concatenate([np.tile(problem.weights, t_count), np.zeros(n_m), np.tile(c, t_count)])
    ).tocsc()
    a_eq = sparse.vstack(
        [
            sparse.hstack([a_blocks, sparse.csr_matrix((t_count * n_eq, n_m + t_count * n_m))]),
            sparse.hstack([-p_blocks, e_rows, sparse.eye(t_count * n_m)]),
        ],
        format="csc",
    )
    b_eq = np.concatenate([problem.b_eq[frames].ravel(), np.zeros(t_count * n_m)])
    lower = np.concatenate([np.tile(problem.lower, t_count), np.zeros(n_m), np.full(t_count * n_m, -np.inf)])
    upper = np.concatenate([np.tile(problem.upper, t_count), np.full(n_m, np.inf), np.full(t_count * n_m, np.inf)])
    return {"H": hessian, "A": a_eq, "b": b_eq, "lower": lower, "upper": upper, "n": n}


def _polish(qp: dict[str, Any], z: NDArray[np.float64], bound_dual: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The exact KKT point on the active set the interior-point solution holds, or None
    when it is infeasible or a bound multiplier is negative (a wrong active set)."""
    from scipy.sparse.linalg import spsolve

    lower = qp["lower"]
    gap = z - lower
    active = np.isfinite(lower) & (bound_dual > gap)
    free = ~active
    h, a, b = qp["H"], qp["A"], qp["b"]
    z_fixed = np.where(active, lower, 0.0)
    a_free = a[:, free]
    rhs_top = -(h @ z_fixed)[free]
    rhs_bottom = b - a @ z_fixed
    kkt = sparse.bmat([[h[free][:, free], a_free.T], [a_free, None]], format="csc")
    try:
        solution = spsolve(kkt, np.concatenate([rhs_top, rhs_bottom]))
    except (RuntimeError, ValueError):
        return None
    if not np.all(np.isfinite(solution)):
        return None
    out = z_fixed.copy()
    out[free] = solution[: int(free.sum())]
    y = solution[int(free.sum()) :]
    scale = max(1.0, float(np.max(np.abs(out[np.isfinite(out)]))))
    if np.any(out[free] < lower[free] - 1e-9 * scale):
        return None
    multiplier = (h @ out + a.T @ y)[active]
    if multiplier.size and np.min(multiplier) < -1e-7 * max(1.0, float(np.max(np.abs(multiplier)))):
        return None
    polished: NDArray[np.float64] = np.maximum(out, lower)
    return polished


def solve_coupled(
    problem: StaticProblem,
    tracking: EmgTracking,
    weight: float,
    *,
    polish: bool = True,
    tolerance: float = 1e-9,
    polish_above_n: float = 1e-9,
) -> CoupledSolution:
    """Solve the coupled QP of the module docstring once (PIQP, then the exact polish).

    Parameters
    ----------
    problem
        The per-frame QPs (:func:`musclecontrib.optimisation.build_problem`).
    tracking
        The envelopes on the problem's frames (at least one muscle).
    weight
        ``emg_weight`` (≥ 0; 0 gives the per-frame solutions).
    polish
        Polish the interior-point solution exactly when a frame's equality residual
        exceeds ``polish_above_n`` (N; 0 always polishes). Off for the leave-one-out
        solves, whose forces only grade the concordance.
    tolerance
        PIQP's absolute tolerance.
    """
    import piqp

    if tracking.n_muscles == 0:
        raise MuscleContribError("EMG-informed optimisation: no EMG channel to track")
    if not (np.isfinite(weight) and weight >= 0):
        raise MuscleContribError(f"EMG-informed optimisation: the EMG weight must be ≥ 0, got {weight!r}")
    tic = time.perf_counter()
    frames = _frames_to_solve(problem, tracking)
    n_x, n_m = problem.weights.size, tracking.n_muscles
    x = np.full((problem.n_frames, n_x), np.nan)
    if frames.size == 0:
        return CoupledSolution(x, np.full(n_m, np.nan), False, "no frame with finite input", 0, False, 0.0)
    qp = _assemble(problem, tracking, frames, weight)
    solver = piqp.SparseSolver()
    solver.settings.verbose = False
    solver.settings.eps_abs = tolerance
    solver.settings.eps_rel = 0.0
    solver.settings.max_iter = 250
    solver.settings.kkt_solver = piqp.KKTSolver.sparse_ldlt  # measured: 8.7 s against 60–70 s condensed
    finite_upper = np.isfinite(qp["upper"])
    solver.setup(
        P=qp["H"],
        c=np.zeros(qp["n"]),
        A=qp["A"],
        b=qp["b"],
        x_l=qp["lower"],
        x_u=np.where(finite_upper, qp["upper"], np.inf),
    )
    flag = solver.solve()
    solved = flag == piqp.PIQP_SOLVED
    z = np.asarray(solver.result.x, dtype=float)
    status = str(flag).removeprefix("Status.").lower()
    polished = False
    if solved:
        z = np.clip(z, qp["lower"], qp["upper"])
        x_frames = z[: frames.size * n_x].reshape(frames.size, n_x)
        residual = np.max(np.abs(np.einsum("fij,fj->fi", problem.a_eq[frames], x_frames) - problem.b_eq[frames]))
        # The polish (a sparse LU of the whole KKT system, several times the solve) only
        # where the interior-point solution misses the hand-over tolerance of the
        # per-frame solver (1e-9 N); on the Grand Challenge trials PIQP reaches 1e-11 N.
        if polish and residual > polish_above_n:
            exact = _polish(qp, z, np.asarray(solver.result.z_bl, dtype=float))
            if exact is not None:
                z, polished = exact, True
            else:
                status += "; exact polish not kept"
    if solved:
        x[frames] = z[: frames.size * n_x].reshape(frames.size, n_x)
    gains = z[frames.size * n_x : frames.size * n_x + n_m] if solved else np.full(n_m, np.nan)
    return CoupledSolution(
        x,
        np.asarray(gains, dtype=float),
        bool(solved),
        status,
        int(solver.result.info.iter),
        polished,
        time.perf_counter() - tic,
    )


@dataclass(frozen=True, eq=False)
class EmgInformedResult:
    """The EMG-informed solution and what it says about the EMG.

    Attributes
    ----------
    result
        The static optimisation result (EMG-informed where ``applied``; otherwise the
        per-frame one).
    applied
        The coupled QP was solved and its solution used.
    tracking
        The envelopes tracked (after the flat channels were left out).
    gains_n
        ``(n_m,)`` force of a normalised envelope of 1, N (``s_m·Fmax_m``).
    weight
        ``emg_weight`` used.
    delay_s
        Electromechanical delay applied to the envelopes, s.
    coupled_time_s, per_frame_time_s
        Wall time of the coupled QP (assembly, solve, polish) and of the per-frame solve
        of the same problem, s.
    polished
        The exact polish was kept.
    leave_one_out_n
        ``{muscle: (n_frames,)}`` the muscle's force, N, when it alone is left out of the
        tracking (empty when not computed).
    notes
        Fallbacks, left-out channels, normalisation.
    """

    result: StaticResult
    applied: bool
    tracking: EmgTracking | None
    gains_n: NDArray[np.float64]
    weight: float
    delay_s: float
    coupled_time_s: float
    per_frame_time_s: float
    polished: bool
    leave_one_out_n: dict[str, NDArray[np.float64]]
    notes: tuple[str, ...]


def _frame_residuals(problem: StaticProblem, x: NDArray[np.float64]) -> NDArray[np.float64]:
    ok = np.all(np.isfinite(x), axis=1)
    out = np.full(problem.n_frames, np.nan)
    out[ok] = np.max(np.abs(np.einsum("fij,fj->fi", problem.a_eq[ok], x[ok]) - problem.b_eq[ok]), axis=1)
    return out


def solve_emg_informed(
    problem: StaticProblem,
    tracking: EmgTracking | None,
    per_frame: StaticResult,
    settings: OptimisationSettings,
    *,
    per_frame_time_s: float,
    delay_s: float = 0.0,
    why_none: str | None = None,
) -> EmgInformedResult:
    """The EMG-informed static optimisation of a trial, or the per-frame one with a note.

    Parameters
    ----------
    problem
        The per-frame QPs of the analysed frames.
    tracking
        The envelopes of the measured muscles on those frames, None when the trial has
        none (``why_none`` says why).
    per_frame
        The per-frame solution of ``problem`` (the fallback, and the speed reference).
    settings
        ``emg_weight``, ``emg_leave_one_out`` and ``equality_tolerance_n`` are used.
    per_frame_time_s
        Wall time of ``per_frame``'s solve, s.
    delay_s
        The electromechanical delay already applied to ``tracking`` (recorded).

    Returns
    -------
    EmgInformedResult
        Frames whose equality residual exceeds ``equality_tolerance_n`` are failed (NaN)
        as in the per-frame solve; frames with non-finite input keep the per-frame status.
    """
    notes: list[str] = []

    def fallback(why: str) -> EmgInformedResult:
        notes.append(f"{why}: the frames were solved one by one without EMG")
        return EmgInformedResult(
            per_frame,
            False,
            tracking,
            np.zeros(0),
            settings.emg_weight,
            delay_s,
            0.0,
            per_frame_time_s,
            False,
            {},
            tuple(notes),
        )

    if tracking is None:
        return fallback(why_none or "no EMG to track")
    tracking = usable_tracking(tracking)
    notes.extend(tracking.notes)
    if tracking.n_muscles == 0:
        return fallback("no usable EMG channel")
    if tracking.n_muscles == 1:
        notes.append(f"one EMG channel only ({tracking.channels[0]}): one muscle is tracked")
    solution = solve_coupled(problem, tracking, settings.emg_weight)
    if not solution.solved:
        return fallback(f"the EMG-informed QP was not solved (piqp: {solution.status})")
    residual = _frame_residuals(problem, solution.x)
    status = per_frame.status.astype(object).copy()
    x = solution.x.copy()
    done = np.isfinite(residual)
    status[done] = "solved"
    high = done & (residual > settings.equality_tolerance_n)
    for frame in np.flatnonzero(high):
        status[frame] = (
            f"emg-informed: equality residual {residual[frame]:.2e} N above {settings.equality_tolerance_n:.0e} N"
        )
    x[high] = np.nan
    iterations = np.where(done, solution.iterations, per_frame.iterations)
    times = np.where(done, solution.solve_time_s / max(int(done.sum()), 1), per_frame.solve_time_s)
    result = StaticResult(
        muscle_forces_n=x[:, : problem.n_lines],
        forces_n=x[:, problem.n_lines :],
        force_names=problem.force_names,
        status=status.astype(str),
        iterations=iterations.astype(int),
        equality_residual_n=np.where(done, residual, per_frame.equality_residual_n),
        solve_time_s=times,
        settings=settings,
    )
    if "polish not kept" in solution.status:
        notes.append("the exact polish was not kept: the interior-point solution (clipped to its bounds) stands")
    loo: dict[str, NDArray[np.float64]] = {}
    if settings.emg_leave_one_out and tracking.n_muscles > 1:
        for k, muscle in enumerate(tracking.muscles):
            keep = np.ones(tracking.n_muscles, dtype=bool)
            keep[k] = False
            left = solve_coupled(problem, tracking.subset(keep), settings.emg_weight, polish=False)
            if left.solved:
                loo[muscle] = left.x[:, : problem.n_lines] @ tracking.pooling[k]
            else:
                notes.append(f"leave-one-out without {muscle}: not solved (piqp: {left.status})")
    elif settings.emg_leave_one_out:
        notes.append("leave-one-out: not possible with one tracked muscle")
    return EmgInformedResult(
        result,
        True,
        tracking,
        solution.gains_n,
        settings.emg_weight,
        delay_s,
        solution.solve_time_s,
        per_frame_time_s,
        solution.polished,
        loo,
        tuple(notes),
    )
