"""Static optimisation of musculo-tendon, joint contact, ligament and bone forces
(METHOD.md §6, eqs. (2)–(3) of Moissenet et al. 2017): the solvers' dispatch and the
results.

Per frame, with ``Z`` an orthonormal basis of null(K2) and the unknowns
``X = [f; λ1]`` (musculo-tendon forces, then the forces of interest):

    Zᵀ(L·f + K1ᵀ·λ1) = Zᵀ(G·Q̈ − P − R),   min ½·XᵀWX,   f ≥ 0, sign bounds on λ1.

The static optimisation lives, by topic, in:

- :mod:`musclecontrib.optimisation_settings`: the settings and the paper's weights,
  bounds and force names (:class:`OptimisationSettings`, ``PAPER_FORCE_WEIGHTS``,
  ``FORCE_LABELS``, ...);
- :mod:`musclecontrib.optimisation_problem`: the per-frame QPs and their cost, with the
  sign convention (:func:`build_problem`, :func:`muscle_cost_terms`,
  :class:`StaticProblem`);
- :mod:`musclecontrib.qp_solvers`: the frame-by-frame solvers behind one interface
  (:func:`available_solvers`);
- this module: :func:`solve_problem` and :func:`solve_qp` (the batched solver, the
  hand-over and the fall-backs, the cubic cost) and their :class:`StaticResult`.

Every public name of those modules is importable from ``musclecontrib.optimisation``.

The QP is strictly convex and small (≈ 185 unknowns and 24 equalities for TLEM 2.0).
By default all frames are solved at once by a semismooth Newton method on the dual
(:mod:`musclecontrib.qp_batched`, ``docs/qp_solver.md``); a frame it does not verify is
handed to DAQP (a dense dual active-set solver, frame by frame, warm-started from the
previous frame), then to quadprog. The other solvers can be chosen by name; the
benchmark is ``benchmarks/bench_static_optimisation.py``. A frame whose solve fails is
reported with its status and left NaN, never replaced.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import MuscleContribError
from musclecontrib.optimisation_problem import StaticProblem, build_problem, muscle_cost_terms
from musclecontrib.optimisation_settings import (
    FORCE_LABELS,
    MUSCLE_COSTS,
    PAPER_FORCE_WEIGHTS,
    PAPER_NONNEGATIVE_FORCES,
    MuscleCost,
    OptimisationSettings,
    SolverName,
)
from musclecontrib.qp_batched import solve_sequence
from musclecontrib.qp_cubic import solve_cubic
from musclecontrib.qp_solvers import _SOLVERS, _Solver, available_solvers

__all__ = [
    "BATCHED_FALLBACK",
    "FORCE_LABELS",
    "MUSCLE_COSTS",
    "PAPER_FORCE_WEIGHTS",
    "PAPER_NONNEGATIVE_FORCES",
    "MuscleCost",
    "OptimisationSettings",
    "SolverName",
    "StaticProblem",
    "StaticResult",
    "available_solvers",
    "build_problem",
    "muscle_cost_terms",
    "solve_problem",
    "solve_qp",
]

#: Solver of the frames that the batched solver hands over (then ``fallback_solver``).
BATCHED_FALLBACK: SolverName = "daqp"


@dataclass(frozen=True, eq=False)
class StaticResult:
    """Solution of the static optimisation.

    Attributes
    ----------
    muscle_forces_n
        ``(n_frames, n_lines)`` musculo-tendon forces, N (NaN on failed frames).
    forces_n
        ``(n_frames, n_forces)`` forces of interest λ1, N (NaN on failed frames).
    force_names
        Row names of ``forces_n``'s columns.
    status
        ``(n_frames,)`` solver status per frame: ``"solved"``, ``"solved by <fallback>
        (<why the first solver failed>)"``, or the reason of the failure.
    iterations
        ``(n_frames,)`` solver iterations.
    equality_residual_n
        ``(n_frames,)`` ``max|A·X − b|``, N.
    solve_time_s
        ``(n_frames,)`` wall time of each solve, s.
    settings
        The settings used.
    """

    muscle_forces_n: NDArray[np.float64]
    forces_n: NDArray[np.float64]
    force_names: tuple[str, ...]
    status: NDArray[np.str_]
    iterations: NDArray[np.int_]
    equality_residual_n: NDArray[np.float64]
    solve_time_s: NDArray[np.float64]
    settings: OptimisationSettings

    @property
    def failed_frames(self) -> NDArray[np.intp]:
        """Indices of the frames whose solve failed."""
        return np.flatnonzero(~np.char.startswith(self.status.astype(str), "solved"))

    @property
    def fallback_frames(self) -> NDArray[np.intp]:
        """Indices of the frames solved by the fallback solver."""
        return np.flatnonzero(np.char.startswith(self.status.astype(str), "solved by"))


def solve_problem(
    problem: StaticProblem, settings: OptimisationSettings | None = None, *, progress: Any = None
) -> StaticResult:
    """Solve every frame's problem: the QP (:func:`solve_qp`), or with a cubic muscle
    term (``activation3``) the convex problem by :func:`musclecontrib.qp_cubic.solve_cubic`,
    started from the QP's solution with the quadratic weights and solving each of its
    weighted QPs with :func:`solve_qp` (same solvers and fall-backs)."""
    settings = settings or OptimisationSettings()
    if problem.cubic is None:
        return solve_qp(problem, settings, progress=progress)
    start = solve_qp(problem, settings)
    x0 = np.concatenate([start.muscle_forces_n, start.forces_n], axis=1)

    def weighted_qp(
        a_scaled: NDArray[np.float64], b_frames: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.str_]]:
        sub = StaticProblem(
            a_scaled,
            b_frames,
            np.ones_like(problem.weights),
            problem.lower,
            problem.upper,
            problem.n_lines,
            problem.force_names,
        )
        out = solve_qp(sub, settings)
        ok = np.char.startswith(out.status.astype(str), "solved")
        return np.concatenate([out.muscle_forces_n, out.forces_n], axis=1), ok, out.status

    tic = time.perf_counter()
    if problem.max_force_n is None:
        raise MuscleContribError("static optimisation: the cubic muscle cost needs each line's maximal force")
    cubic = solve_cubic(
        problem.a_eq,
        problem.b_eq,
        problem.weights[problem.n_lines :],
        problem.cubic,
        problem.max_force_n,
        problem.lower,
        problem.upper,
        x0,
        weighted_qp,
        tolerance=settings.cubic_tolerance,
        max_iterations=settings.cubic_iterations,
    )
    elapsed = time.perf_counter() - tic
    status = np.where(np.char.startswith(start.status.astype(str), "solved"), cubic.status, start.status)
    x = np.where(np.char.startswith(status.astype(str), "solved")[:, None], cubic.x, np.nan)
    finite = np.all(np.isfinite(x), axis=1)
    residual = np.full(problem.n_frames, np.nan)
    residual[finite] = np.max(
        np.abs(np.einsum("fij,fj->fi", problem.a_eq[finite], x[finite]) - problem.b_eq[finite]), axis=1
    )
    if progress is not None:
        progress(problem.n_frames, problem.n_frames)
    return StaticResult(
        muscle_forces_n=x[:, : problem.n_lines],
        forces_n=x[:, problem.n_lines :],
        force_names=problem.force_names,
        status=status.astype(str),
        iterations=start.iterations + cubic.iterations,
        equality_residual_n=residual,
        solve_time_s=start.solve_time_s + elapsed / max(problem.n_frames, 1),
        settings=settings,
    )


def solve_qp(
    problem: StaticProblem, settings: OptimisationSettings | None = None, *, progress: Any = None
) -> StaticResult:
    """Solve every frame's QP (the quadratic weights; ``problem.cubic`` is not used).

    ``"batched"`` solves all finite frames at once (:func:`musclecontrib.qp_batched.solve_sequence`,
    each frame's ``solve_time_s`` is an equal share of the call) and hands the frames it
    does not verify to DAQP, then ``fallback_solver``; the other solvers go frame by
    frame, warm-started from the previous solution, then ``fallback_solver``.

    Parameters
    ----------
    problem
        From :func:`build_problem`.
    settings
        Solver choice and tolerances.
    progress
        Optional callable ``progress(frames_done, frames_total)`` called after each frame
        solved one by one (with ``"batched"``: after the batch, and after each frame
        handed over).

    Returns
    -------
    StaticResult
        Failed frames (solver failure, non-finite data, or an equality residual above
        the tolerance) are NaN and reported in ``status``.
    """
    settings = settings or OptimisationSettings()
    for name in (settings.solver, settings.fallback_solver):
        if name is not None and name not in available_solvers():
            raise MuscleContribError(f"unknown QP solver {name!r}; available: {', '.join(available_solvers())}")
    n, n_x = problem.n_frames, problem.weights.size
    x = np.full((n, n_x), np.nan)
    status = np.full(n, "non-finite input", dtype=object)
    iterations = np.zeros(n, dtype=int)
    residual = np.full(n, np.nan)
    times = np.zeros(n)
    tolerance = settings.handover_tolerance_n if settings.solver == "batched" else settings.equality_tolerance_n
    finite = np.all(np.isfinite(problem.a_eq), axis=(1, 2)) & np.all(np.isfinite(problem.b_eq), axis=1)
    first: SolverName = settings.solver
    chain: list[SolverName | None] = [settings.fallback_solver]
    if settings.solver == "batched":
        # Every finite frame at once; its time is shared equally among them.
        tic = time.perf_counter()
        frames = np.flatnonzero(finite)
        every = frames.size == n  # no copy of the stack then
        batch = solve_sequence(
            problem.a_eq if every else problem.a_eq[frames],
            problem.b_eq if every else problem.b_eq[frames],
            problem.weights,
            problem.lower,
            problem.upper,
            levels=settings.batched_levels if settings.warm_start else 0,
            max_iterations=settings.batched_iterations,
        )
        times[frames] = (time.perf_counter() - tic) / max(frames.size, 1)
        ok = frames[batch.solved]
        x[ok] = batch.x[batch.solved]
        iterations[frames] = batch.iterations
        a_ok = problem.a_eq if ok.size == n else problem.a_eq[ok]
        residual[ok] = np.max(np.abs(np.einsum("fij,fj->fi", a_ok, x[ok]) - problem.b_eq[ok]), axis=1)
        status[ok] = "solved"
        high = ok[residual[ok] > tolerance]
        for k in high:
            status[k] = f"equality residual {residual[k]:.2e} N above {tolerance:.0e} N"
        x[high] = np.nan
        status[frames[~batch.solved]] = batch.reason[~batch.solved]
        first, chain = BATCHED_FALLBACK, [settings.fallback_solver]
        todo = np.zeros(n, dtype=bool)
        todo[frames] = True
        todo[ok] = False
        todo[high] = True
    else:
        todo = finite.copy()
    order = [name for name in dict.fromkeys([first, *chain]) if name is not None]
    solvers = {name: _SOLVERS[name](problem) for name in order} if todo.any() else {}

    def attempt(
        chosen: _Solver, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int, float]:
        xk, word, its = chosen.solve(a, b, start)
        if settings.solver == "batched":
            # Hand-over: bounds made exact as in the batched solutions (DAQP and quadprog
            # leave violations of 1e-13 to 1e-10 N); the residual is checked after.
            xk = np.clip(xk, problem.lower, problem.upper)
        res = float(np.max(np.abs(a @ xk - b))) if np.all(np.isfinite(xk)) else np.inf
        if word == "solved" and res > tolerance:
            word = f"equality residual {res:.2e} N above {tolerance:.0e} N"
        return xk, word, its, res

    # Warm start: the previous frame's solution, where it was solved. The batched solver
    # leaves only the frames it handed over to this loop.
    batched = settings.solver == "batched"
    for k in np.flatnonzero(todo) if batched else range(n):
        if todo[k]:
            a, b = problem.a_eq[k], problem.b_eq[k]
            solved_before = k > 0 and str(status[k - 1]).startswith("solved")
            start = x[k - 1] if settings.warm_start and solved_before else None
            tic = time.perf_counter()
            # Each solver of the chain in turn until one solves the frame; the
            # reasons of the earlier ones are kept in the status.
            failures = [] if first == settings.solver else [f"{settings.solver}: {status[k].removeprefix('batched: ')}"]
            best: tuple[float, SolverName, NDArray[np.float64]] | None = None
            for index, name in enumerate(order):
                xk, word, its, res = attempt(solvers[name], a, b, start if index == 0 else None)
                iterations[k] += its
                if word == "solved":
                    break
                failures.append(f"{name}: {word}")
                if word.startswith("equality residual") and (best is None or res < best[0]):
                    best = (res, name, xk)
            if word != "solved" and best is not None and best[0] <= settings.equality_tolerance_n:
                # No solver reached the hand-over tolerance, but one meets the failure
                # criterion of the settings (equality_tolerance_n): its solution stands.
                res, name, xk = best
                word = "solved"
            times[k] += time.perf_counter() - tic
            residual[k] = res
            if word == "solved":
                status[k] = f"solved by {name} ({'; '.join(failures)})" if failures else "solved"
                x[k] = xk
            else:
                status[k] = "; ".join(failures)
        if progress is not None:
            progress(k + 1, n)
    if progress is not None and batched and n and not todo[n - 1]:
        progress(n, n)
    return StaticResult(
        muscle_forces_n=x[:, : problem.n_lines],
        forces_n=x[:, problem.n_lines :],
        force_names=problem.force_names,
        status=status.astype(str),
        iterations=iterations,
        equality_residual_n=residual,
        solve_time_s=times,
        settings=settings,
    )
