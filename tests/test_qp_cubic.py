"""The cubic muscle cost's solver (qp_cubic): KKT, optimality against SciPy, errors."""

from __future__ import annotations

import numpy as np
import pytest
from test_optimisation import _cost_problem

from musclecontrib.optimisation import OptimisationSettings, solve_problem
from musclecontrib.qp_cubic import cubic_kkt_residual, solve_cubic


def _objective(problem, x: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    n = problem.n_lines
    return float(np.sum(problem.cubic * x[:n] ** 3) + 0.5 * np.sum(problem.weights[n:] * x[n:] ** 2))


def test_activation3_meets_kkt_and_beats_slsqp() -> None:
    from scipy.optimize import minimize

    problem, _ = _cost_problem("activation3", split=False, n_frames=6, seed=7)
    result = solve_problem(problem, OptimisationSettings(muscle_cost="activation3"))
    assert np.all(result.status == "solved")
    x = np.concatenate([result.muscle_forces_n, result.forces_n], axis=1)
    n = problem.n_lines
    assert np.all(
        cubic_kkt_residual(problem.a_eq, x, problem.weights[n:], problem.cubic, problem.lower, problem.max_force_n)
        <= 1e-6
    )
    assert np.max(result.equality_residual_n) < 1e-8 and np.all(result.muscle_forces_n >= 0)
    bounds = [(0.0, None) if np.isfinite(lo) else (None, None) for lo in problem.lower]
    for k in range(problem.n_frames):
        a, b = problem.a_eq[k], problem.b_eq[k]
        reference = minimize(
            lambda v: _objective(problem, v),
            x[k] * 1.1 + 1.0,
            method="SLSQP",
            bounds=bounds,
            constraints=[{"type": "eq", "fun": lambda v, a=a, b=b: a @ v - b}],  # this frame's a, b
            options={"ftol": 1e-14, "maxiter": 500},
        )
        assert _objective(problem, x[k]) <= _objective(problem, reference.x) * (1 + 1e-7) + 1e-9
    # The quadratic start is not the cubic optimum: the KKT test sees it.
    start = solve_problem(
        problem.__class__(
            problem.a_eq, problem.b_eq, problem.weights, problem.lower, problem.upper, n, problem.force_names
        ),
        OptimisationSettings(),
    )
    x0 = np.concatenate([start.muscle_forces_n, start.forces_n], axis=1)
    assert (
        np.max(
            cubic_kkt_residual(problem.a_eq, x0, problem.weights[n:], problem.cubic, problem.lower, problem.max_force_n)
        )
        > 1e-3
    )


def test_bounds_other_than_zero_are_refused() -> None:
    problem, _ = _cost_problem("activation3", split=False, n_frames=1)
    lower = problem.lower.copy()
    lower[0] = 1.0
    with pytest.raises(ValueError, match="zero lower bound"):
        solve_cubic(
            problem.a_eq,
            problem.b_eq,
            problem.weights[problem.n_lines :],
            problem.cubic,
            problem.max_force_n,
            lower,
            problem.upper,
            np.zeros((1, lower.size)),
            lambda a, b: (None, None, None),
        )  # type: ignore[arg-type,return-value]
