"""Static optimisation (musclecontrib.optimisation): the solvers, the hand-over and the
fall-backs, failure reporting, the muscle costs solved; the re-exports of the split modules.
The QPs' assembly and cost terms: test_optimisation_problem.py."""

from __future__ import annotations

import numpy as np
import pytest

from musclecontrib.optimisation import (
    PAPER_FORCE_WEIGHTS,
    OptimisationSettings,
    StaticProblem,
    available_solvers,
    solve_problem,
)


def _problem(n_frames: int = 6, seed: int = 0) -> StaticProblem:
    """Random feasible problems of the paper's structure (16 lines, 3 forces)."""
    rng = np.random.default_rng(seed)
    n_lines, names = 16, ("knee.medial_contact", "patellofemoral.hinge.x", "hip.contact.x")
    a = rng.normal(size=(n_frames, 8, n_lines + 3))
    x_true = np.concatenate(
        [np.abs(rng.normal(size=(n_frames, n_lines))) * 100, rng.normal(size=(n_frames, 3)) * 100], axis=1
    )
    b = np.einsum("fij,fj->fi", a, x_true)
    weights = np.concatenate([np.ones(n_lines), [PAPER_FORCE_WEIGHTS[n] for n in names]])
    lower = np.concatenate([np.zeros(n_lines), [0.0, -np.inf, -np.inf]])
    return StaticProblem(a, b, weights, lower, np.full(lower.shape, np.inf), n_lines, names)


def _kkt_optimal(problem: StaticProblem, x: np.ndarray, frame: int, tol: float = 1e-5) -> bool:
    """First-order optimality of a bound-constrained least-norm QP (checked from scratch)."""
    a, w = problem.a_eq[frame], problem.weights
    at_bound = np.isclose(x, problem.lower, atol=1e-7)
    free = ~at_bound
    # Stationarity on the free variables: W x = Aᵀ y for some y.
    y, *_ = np.linalg.lstsq(a[:, free].T, (w * x)[free], rcond=None)
    stationary = np.allclose(a[:, free].T @ y, (w * x)[free], atol=tol * max(1.0, np.abs(w * x).max()))
    # Bound multipliers must be non-negative: W x − Aᵀ y ≥ 0 where x sits at its lower bound.
    bound_multipliers = (w * x - a.T @ y)[at_bound]
    return bool(stationary and np.all(bound_multipliers >= -tol * max(1.0, np.abs(w * x).max())))


@pytest.mark.parametrize("solver", available_solvers())
def test_every_solver_solves_and_agrees(solver: str) -> None:
    problem = _problem()
    reference = solve_problem(problem, OptimisationSettings(solver="quadprog", fallback_solver=None))
    result = solve_problem(problem, OptimisationSettings(solver=solver, fallback_solver=None))
    assert (result.status == "solved").all(), result.status
    assert result.equality_residual_n.max() < 1e-6
    assert (result.muscle_forces_n >= -1e-9).all()
    assert (result.forces_n[:, 0] >= -1e-9).all()
    for frame in range(problem.n_frames):
        x = np.concatenate([result.muscle_forces_n[frame], result.forces_n[frame]])
        x_ref = np.concatenate([reference.muscle_forces_n[frame], reference.forces_n[frame]])
        cost, cost_ref = (0.5 * np.dot(problem.weights * v, v) for v in (x, x_ref))
        if solver == "slsqp":
            # The general-purpose SQP baseline stops on the objective's change: it is
            # near-optimal, not KKT-exact.
            assert cost <= cost_ref * (1 + 1e-4)
        else:
            assert _kkt_optimal(problem, x, frame)
            np.testing.assert_allclose(x, x_ref, atol=1e-3)


def test_failed_frames_are_reported_and_nan() -> None:
    problem = _problem(4)
    # Frame 1 infeasible: every muscle column positive and a negative right-hand side
    # that the forces of interest cannot reach (their columns are zero there).
    problem.a_eq[1] = np.abs(problem.a_eq[1])
    problem.a_eq[1, :, problem.n_lines :] = 0.0
    problem.b_eq[1] = -1.0
    problem.b_eq[2, 0] = np.nan
    result = solve_problem(problem, OptimisationSettings(solver="daqp"))
    assert list(result.failed_frames) == [1, 2]
    assert np.isnan(result.muscle_forces_n[[1, 2]]).all()
    assert result.status[2] == "non-finite input"
    # Both the solver and its fallback were tried on the infeasible frame.
    assert result.status[1].startswith("daqp: ") and "; quadprog: " in result.status[1]
    assert result.fallback_frames.size == 0
    assert np.isfinite(result.muscle_forces_n[[0, 3]]).all()


def test_batched_hand_over_keeps_a_solution_that_meets_the_failure_criterion() -> None:
    """With "batched", a frame handed over is held to ``handover_tolerance_n``; when no
    solver of the chain reaches it, the smallest-residual solution still stands if it
    meets ``equality_tolerance_n`` (it did not: a quadprog residual of 1.04e-9 N failed a
    frame of the Schreiber reconstruction run against the 1e-9 N hand-over tolerance)."""
    problem = _problem()
    settings = OptimisationSettings(solver="batched", batched_iterations=0, handover_tolerance_n=1e-30)
    result = solve_problem(problem, settings)
    assert result.failed_frames.size == 0, result.status
    assert all(s.startswith("solved by") and "above 1e-30 N" in s for s in result.status), result.status
    assert result.equality_residual_n.max() < settings.equality_tolerance_n
    strict = solve_problem(
        problem,
        OptimisationSettings(
            solver="batched", batched_iterations=0, handover_tolerance_n=1e-30, equality_tolerance_n=1e-30
        ),
    )
    assert strict.failed_frames.size == problem.n_frames


# ------------------------------------------------------------------ muscle cost (issue 19)
def _cost_problem(cost: str, split: bool, n_frames: int = 5, seed: int = 3) -> tuple[StaticProblem, np.ndarray]:
    """Random feasible problems of 6 lines in 3 muscles (lines 0-1, 2-3, 4-5) and 2 forces;
    with ``split``, line 0 is drawn as two identical lines of half its strength."""
    from musclecontrib.optimisation import muscle_cost_terms

    rng = np.random.default_rng(seed)
    names = ("knee.medial_contact", "hip.contact.x")
    lines = rng.normal(size=(n_frames, 6, 6))
    forces = rng.normal(size=(n_frames, 6, 2))
    x_true = np.abs(rng.normal(size=(n_frames, 6))) * 100
    b = np.einsum("fij,fj->fi", lines, x_true) + np.einsum(
        "fij,fj->fi", forces, np.abs(rng.normal(size=(n_frames, 2))) * 50
    )
    fmax = np.array([800.0, 300.0, 500.0, 500.0, 1200.0, 200.0])
    muscle = np.array([0, 0, 1, 1, 2, 2])
    if split:
        lines = np.concatenate([lines[:, :, :1], lines], axis=2)
        fmax = np.concatenate([[400.0, 400.0], fmax[1:]])
        muscle = np.concatenate([[0], muscle])
    n_lines = fmax.size
    w, cubic = muscle_cost_terms(cost, fmax, muscle)
    weights = np.concatenate([w, [PAPER_FORCE_WEIGHTS[n] for n in names]])
    lower = np.concatenate([np.zeros(n_lines), [0.0, -np.inf]])
    problem = StaticProblem(
        np.concatenate([lines, forces], axis=2),
        b,
        weights,
        lower,
        np.full(lower.shape, np.inf),
        n_lines,
        names,
        cubic,
        fmax,
    )
    return problem, muscle


@pytest.mark.parametrize("cost", ["muscle", "activation2", "activation3"])
def test_line_count_neutral_costs_are_invariant_to_splitting_a_line(cost: str) -> None:
    settings = OptimisationSettings(muscle_cost=cost)  # type: ignore[arg-type]
    whole, _ = _cost_problem(cost, split=False)
    halves, muscle = _cost_problem(cost, split=True)
    a, b = solve_problem(whole, settings), solve_problem(halves, settings)
    assert np.all(np.char.startswith(a.status, "solved")) and np.all(np.char.startswith(b.status, "solved"))
    np.testing.assert_allclose(b.forces_n, a.forces_n, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(
        b.muscle_forces_n[:, 0] + b.muscle_forces_n[:, 1], a.muscle_forces_n[:, 0], rtol=1e-6, atol=1e-6
    )
    np.testing.assert_allclose(b.muscle_forces_n[:, 2:], a.muscle_forces_n[:, 1:], rtol=1e-6, atol=1e-6)


def test_the_papers_line_cost_changes_when_a_line_is_split() -> None:
    # The test above would fail for 'lines': two halves cost half of the whole line.
    whole, _ = _cost_problem("lines", split=False)
    halves, _ = _cost_problem("lines", split=True)
    a, b = solve_problem(whole), solve_problem(halves)
    assert np.max(np.abs(b.forces_n - a.forces_n)) > 1e-3


def test_muscle_cost_round_trips_through_the_analysis_settings() -> None:
    from musclecontrib.settings import AnalysisSettings

    settings = AnalysisSettings(
        optimisation=OptimisationSettings(muscle_cost="activation3", specific_tension_n_per_cm2=45.0)
    )
    back = AnalysisSettings.from_dict(settings.to_dict())
    assert back.optimisation.muscle_cost == "activation3" and back.optimisation.specific_tension_n_per_cm2 == 45.0
    assert back == settings


def test_batched_hand_over_reports_progress_and_warm_starts_from_the_previous_frame() -> None:
    """The loop after the batched solver visits only the frames handed over: progress is
    reported after each of them and once at the end, as when it visited every frame
    (then: after a handed-over frame, and after the last one)."""
    problem = _problem(n_frames=7, seed=4)
    problem.b_eq[3, 0] = np.nan  # non-finite: reported, never solved
    problem.b_eq[6, 0] = np.nan  # the last frame too: progress still ends at (7, 7)
    seen: list[tuple[int, int]] = []
    # No Newton iteration: every finite frame is handed to DAQP, warm-started from the
    # previous frame where that one was solved (not after frame 3).
    settings = OptimisationSettings(solver="batched", batched_iterations=0)
    result = solve_problem(problem, settings, progress=lambda done, total: seen.append((done, total)))
    assert seen == [(1, 7), (2, 7), (3, 7), (5, 7), (6, 7), (7, 7)]
    assert list(result.status[[3, 6]]) == ["non-finite input"] * 2
    handed = [0, 1, 2, 4, 5]
    assert all(s == "solved by daqp (batched: not converged in 0 iterations)" for s in result.status[handed])
    reference = solve_problem(problem, OptimisationSettings(solver="daqp"))
    x = np.concatenate([result.muscle_forces_n, result.forces_n], axis=1)
    x_ref = np.concatenate([reference.muscle_forces_n, reference.forces_n], axis=1)
    np.testing.assert_allclose(x[handed], x_ref[handed], atol=1e-9)


def test_every_public_name_of_the_split_modules_is_importable_from_optimisation() -> None:
    """optimisation.py was split by topic; what users import from it stays there, the
    very objects of the modules that define them."""
    import musclecontrib.optimisation as optimisation
    from musclecontrib import optimisation_problem, optimisation_settings, qp_solvers

    for module in (optimisation_settings, optimisation_problem, qp_solvers):
        for name in module.__all__:
            assert name in optimisation.__all__, (module.__name__, name)
            assert getattr(optimisation, name) is getattr(module, name), (module.__name__, name)
    for name in optimisation.__all__:
        assert hasattr(optimisation, name), name
