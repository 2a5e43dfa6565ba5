"""Batched QP solver (musclecontrib.qp_batched): same solutions as DAQP, failures handed over."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data_dir

from musclecontrib.errors import MuscleContribError
from musclecontrib.optimisation import (
    OptimisationSettings,
    StaticProblem,
    StaticResult,
    solve_problem,
)
from musclecontrib.qp_batched import MIN_RECIPROCAL_CONDITION, _conditioned_inverse, exact_line_search, solve_batched

#: Acceptance of issue #15: agreement with DAQP, equality residual, N.
AGREEMENT_N = 1e-6
RESIDUAL_N = 1e-9


def _x(result: StaticResult) -> np.ndarray:
    return np.concatenate([result.muscle_forces_n, result.forces_n], axis=1)


def _residual(problem: StaticProblem, x: np.ndarray) -> np.ndarray:
    return np.max(np.abs(np.einsum("fij,fj->fi", problem.a_eq, x) - problem.b_eq), axis=1)


def _quadprog(problem: StaticProblem, frame: int) -> np.ndarray:
    import quadprog

    n = problem.weights.size
    bounded = np.flatnonzero(np.isfinite(problem.lower))
    c = np.vstack([problem.a_eq[frame], np.eye(n)[bounded]]).T
    rhs = np.concatenate([problem.b_eq[frame], problem.lower[bounded]])
    return quadprog.solve_qp(np.diag(problem.weights), np.zeros(n), c, rhs, problem.a_eq.shape[1])[0]


def _exact_kkt(problem: StaticProblem, frame: int, x: np.ndarray) -> tuple[np.ndarray, bool, float]:
    """The QP on ``x``'s active set (values above ``lower + 1e-9 N`` free, the others at
    their bound) solved in 60-digit arithmetic: ``x_F = W_F⁻¹·A_Fᵀ·μ``,
    ``(A_F·W_F⁻¹·A_Fᵀ)·μ = b − A_N·l_N``. Returns the exact solution (rounded), whether
    KKT holds exactly (every free value ≥ its bound, every bound multiplier
    ``ν = W·x − Aᵀ·μ`` ≥ 0), and the condition number of ``A_F·W_F⁻¹·A_Fᵀ`` with its
    diagonal scaled to 1 (``cond(B_F)²``)."""
    import mpmath

    mpmath.mp.dps = 60
    a, b, w, lower = problem.a_eq[frame], problem.b_eq[frame], problem.weights, problem.lower
    free = ~(x <= lower + RESIDUAL_N)
    m = mpmath.matrix(a.tolist())
    rhs = mpmath.matrix(b.tolist())
    for i in np.flatnonzero(~free):
        for r in range(a.shape[0]):
            rhs[r] -= m[r, int(i)] * mpmath.mpf(lower[i])
    columns = [int(i) for i in np.flatnonzero(free)]
    inv_w = {i: 1 / mpmath.mpf(w[i]) for i in columns}
    h = mpmath.matrix(a.shape[0], a.shape[0])
    for r in range(a.shape[0]):
        for s in range(r, a.shape[0]):
            h[r, s] = h[s, r] = mpmath.fsum(m[r, i] * m[s, i] * inv_w[i] for i in columns)
    mu = mpmath.lu_solve(h, rhs)
    at_mu = [mpmath.fsum(m[r, i] * mu[r] for r in range(a.shape[0])) for i in range(a.shape[1])]
    exact = [at_mu[i] / mpmath.mpf(w[i]) if free[i] else mpmath.mpf(lower[i]) for i in range(a.shape[1])]
    holds = all(exact[i] >= lower[i] for i in columns) and all(
        mpmath.mpf(w[i]) * exact[i] - at_mu[i] >= 0 for i in np.flatnonzero(~free)
    )
    hf = np.array(h.tolist(), dtype=float)
    scale = 1.0 / np.sqrt(np.diag(hf))
    return np.array([float(v) for v in exact]), holds, float(np.linalg.cond(hf * scale[:, None] * scale))


def assert_same_as_daqp(problem: StaticProblem, *, require_no_fallback: bool = True) -> StaticResult:
    """The batched solution equals DAQP's on every frame (issue #15's acceptance).

    DAQP is not an exact reference. Where the two differ by more than 1e-6 N, the frame
    is checked against quadprog (an independent solver) and, where that differs too,
    against the exact solution on the batched solution's active set (:func:`_exact_kkt`,
    60 digits): that active set must satisfy KKT exactly, and the batched solution must be
    within 1e-6 N of the exact one or, on frames too ill-conditioned for that in float64,
    within the forward-error bound ``cond(B_F)·ε·max|x|``. On the Schreiber trial with
    TLEM 2.0 (frame 201) DAQP's residual is 2.8e-11 N but its active set holds a force at
    its bound whose exact multiplier is −7.5e-4 (the wrong sign); on the Grand Challenge
    GC1 trials with TLEM 2.0 (cond(B_F·B_Fᵀ) up to 4e14) quadprog is up to 1.6e-5 N from
    the exact solution, DAQP up to 1.6e-3 N (``docs/qp_solver.md``). Where fallbacks are
    allowed, frames go to DAQP then quadprog as in the analysis, and every accepted
    solution must meet the 1e-9 N residual.
    """
    daqp = solve_problem(problem, OptimisationSettings(solver="daqp", fallback_solver=None))
    fallback = None if require_no_fallback else "quadprog"
    batched = solve_problem(problem, OptimisationSettings(solver="batched", fallback_solver=fallback))
    assert daqp.failed_frames.size == 0, daqp.status[daqp.failed_frames]
    assert batched.failed_frames.size == 0, batched.status[batched.failed_frames]
    if require_no_fallback:
        assert batched.fallback_frames.size == 0, batched.status[batched.fallback_frames]
    x, x_ref = _x(batched), _x(daqp)
    assert _residual(problem, x).max() <= RESIDUAL_N
    assert np.nanmax(batched.equality_residual_n) <= RESIDUAL_N
    assert np.all(x >= problem.lower) and np.all(x <= problem.upper)  # exact, no tolerance
    diff = np.max(np.abs(x - x_ref), axis=1)
    for frame in np.flatnonzero(diff > AGREEMENT_N):
        if np.max(np.abs(x[frame] - _quadprog(problem, frame))) <= AGREEMENT_N:
            continue
        exact, kkt_holds, cond = _exact_kkt(problem, frame, x[frame])
        assert kkt_holds, frame
        bound = max(AGREEMENT_N, np.sqrt(cond) * np.finfo(float).eps * np.max(np.abs(x[frame])))
        assert np.max(np.abs(x[frame] - exact)) <= bound, (frame, np.max(np.abs(x[frame] - exact)), bound)
    return batched


# --------------------------------------------------------------- real trials
def _real_problem(trial: Path, static: Path | None, geometry: str) -> StaticProblem:
    from musclecontrib.io import read_trial

    """The QPs the pipeline solves on ``trial`` with the default settings (its muscle cost
    included, which needs the lines' strengths and muscles: :func:`static_problem`)."""
    from musclecontrib.pipeline import run_kinematics, run_static_optimisation, static_problem
    from musclecontrib.settings import AnalysisSettings

    kin = run_kinematics(read_trial(trial), static=read_trial(static) if static else None)
    settings = AnalysisSettings(kinematics=kin.settings, geometry=geometry)
    dyn = run_static_optimisation(kin, replace(settings, optimisation=OptimisationSettings(solver="daqp")))
    return static_problem(dyn)


@pytest.mark.parametrize("geometry", ["tlem2", "delp1990"])
def test_gait2_every_frame_as_daqp(moissenet_gait: Path, geometry: str) -> None:
    assert_same_as_daqp(_real_problem(moissenet_gait, None, geometry))


@pytest.mark.parametrize("geometry", ["tlem2", "delp1990"])
def test_schreiber_every_frame_as_daqp(schreiber_walk: Path, schreiber_static: Path, geometry: str) -> None:
    assert_same_as_daqp(_real_problem(schreiber_walk, schreiber_static, geometry))


def _grand_challenge_trials() -> list[Path]:
    folder = shared_data_dir() / "grand_challenge"
    return sorted(folder.glob("*.mat")) if folder.exists() else []


@pytest.mark.parametrize("geometry", ["tlem2", "delp1990"])
@pytest.mark.parametrize("trial", _grand_challenge_trials() or [None], ids=lambda p: p.name if p else "absent")
def test_grand_challenge_every_frame_as_daqp(trial: Path | None, geometry: str) -> None:
    if trial is None:
        pytest.skip(f"Grand Challenge trials absent under {shared_data_dir() / 'grand_challenge'}")
    from musclecontrib.io import read_trial

    try:
        read_trial(trial)
    except MuscleContribError as error:
        pytest.skip(f"the trial reader cannot read the Grand Challenge files yet (branch toolbox-gc): {error}")
    # Other labs' trials: frames may go to the fallback, but the result must still agree.
    assert_same_as_daqp(_real_problem(trial, None, geometry), require_no_fallback=False)


# --------------------------------------------------------------- synthetic problems
def _random_problem(rng: np.random.Generator, n_frames: int, n_lines: int, n_forces: int, n_eq: int) -> StaticProblem:
    """Random feasible QPs of the static optimisation's structure: muscle columns with
    lever-arm-like entries, forces of interest with the paper's weight spread (1e-6 to
    4), sign-bounded or free, rows of very different norms."""
    weights = np.concatenate([np.ones(n_lines), rng.choice([1e-6, 1.0, 2.0, 4.0], n_forces)])
    lower = np.concatenate([np.zeros(n_lines), np.where(rng.random(n_forces) < 0.5, 0.0, -np.inf)])
    a = np.concatenate(
        [rng.normal(scale=0.05, size=(n_frames, n_eq, n_lines)), rng.normal(size=(n_frames, n_eq, n_forces))], axis=2
    )
    a *= rng.uniform(0.1, 10.0, size=(n_frames, n_eq, 1))
    x_true = np.where(
        np.isfinite(lower),
        np.abs(rng.normal(scale=300, size=(n_frames, lower.size))),
        rng.normal(scale=300, size=(n_frames, lower.size)),
    )
    x_true[:, :n_lines] *= rng.random((n_frames, n_lines)) < 0.6  # some muscles silent
    b = np.einsum("fij,fj->fi", a, x_true)
    names = tuple(f"force{k}" for k in range(n_forces))
    return StaticProblem(a, b, weights, lower, np.full(lower.shape, np.inf), n_lines, names)


@pytest.mark.parametrize("seed", range(6))
def test_random_problems_as_daqp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape = [(40, 120, 19, 24), (30, 43, 19, 24), (25, 60, 6, 12)][seed % 3]
    problem = _random_problem(rng, *shape)
    assert_same_as_daqp(problem)


def test_infeasible_frame_is_handed_to_the_fallback() -> None:
    problem = _random_problem(np.random.default_rng(7), 5, 30, 4, 8)
    # Frame 2 infeasible: the forces of interest cannot act on the equations and every
    # muscle (≥ 0) pushes the first row's left-hand side up, its right-hand side < 0.
    problem.a_eq[2, :, problem.n_lines :] = 0.0
    problem.a_eq[2, 0, : problem.n_lines] = np.abs(problem.a_eq[2, 0, : problem.n_lines]) + 0.01
    problem.b_eq[2, 0] = -100.0
    raw = solve_batched(problem.a_eq, problem.b_eq, problem.weights, problem.lower, problem.upper)
    assert not raw.solved[2] and "infeasible" in raw.reason[2]
    assert raw.solved[[0, 1, 3, 4]].all()
    result = solve_problem(problem, OptimisationSettings(solver="batched"))
    assert list(result.failed_frames) == [2]
    # Handed to DAQP, then quadprog: each failure reported in the frame's status.
    assert result.status[2].startswith("batched: dual unbounded (infeasible); daqp: ")
    assert "; quadprog: " in result.status[2]
    assert np.isnan(result.muscle_forces_n[2]).all()
    assert (result.status[[0, 1, 3, 4]] == "solved").all()


def test_unconverged_frames_are_solved_by_daqp() -> None:
    problem = _random_problem(np.random.default_rng(3), 6, 60, 8, 16)
    problem.b_eq[4, 0] = np.nan
    # No Newton iteration allowed: no frame can finish, every finite one goes to DAQP.
    result = solve_problem(problem, OptimisationSettings(solver="batched", batched_iterations=0))
    assert result.status[4] == "non-finite input"
    finite = [0, 1, 2, 3, 5]
    assert all(s == "solved by daqp (batched: not converged in 0 iterations)" for s in result.status[finite])
    reference = solve_problem(problem, OptimisationSettings(solver="daqp"))
    np.testing.assert_allclose(_x(result)[finite], _x(reference)[finite], atol=1e-9)


def test_exact_line_search_finds_the_root_of_the_derivative() -> None:
    rng = np.random.default_rng(0)
    c, g = rng.normal(size=(50, 30)), rng.normal(size=(50, 30))
    g[:, :3] = 0.0
    lower = np.where(rng.random(30) < 0.7, 0.0, -np.inf)
    upper = np.where(rng.random(30) < 0.2, 1.0, np.inf)
    db = rng.uniform(1, 10, 50)

    slope0 = db - np.sum(g * np.clip(c, lower, upper), axis=1)
    ok = slope0 > 0
    t = exact_line_search(c[ok], g[ok], lower, upper, slope0[ok])
    finite = np.isfinite(t)
    assert finite.any()
    cf, gf = c[ok][finite], g[ok][finite]
    at_t = db[ok][finite] - np.sum(gf * np.clip(cf + t[finite, None] * gf, lower, upper), axis=1)
    np.testing.assert_allclose(at_t, 0.0, atol=1e-9)
    assert (t[finite] > 0).all()


def test_warm_start_from_the_solution_finishes_at_once() -> None:
    problem = _random_problem(np.random.default_rng(11), 8, 50, 8, 16)
    args = (problem.a_eq, problem.b_eq, problem.weights, problem.lower, problem.upper)
    cold = solve_batched(*args)
    assert cold.solved.all() and cold.iterations.min() >= 1
    by_multipliers = solve_batched(*args, multipliers=cold.multipliers)
    by_active_set = solve_batched(*args, free_start=(cold.x > problem.lower) & (cold.x < problem.upper))
    for warm in (by_multipliers, by_active_set):
        assert warm.solved.all()
        assert warm.iterations.max() <= 1
        np.testing.assert_allclose(warm.x, cold.x, atol=1e-9)


# --------------------------------------------------------------- the finish's linear algebra
def test_conditioning_is_decided_as_by_the_svd() -> None:
    """``_conditioned_inverse`` decides, from a bound on ``‖S⁻¹‖_F`` where it settles it
    and the SVD where not, what the SVD of the column-scaled triangle alone decided (the
    previous formula), and its inverse of each conditioned triangle is LAPACK's."""
    rng = np.random.default_rng(2)
    n_frames, m = 300, 12
    # Triangles of QRs of matrices with singular values from 1 down to 1e-e, e in [0, 10]
    # (reciprocal conditions 1 … 1e-20, across the 1e-15 threshold and the bound's reach),
    # columns of norms 1e-3 … 1e3, and singular ones (a zero column; a repeated column).
    u = np.linalg.qr(rng.normal(size=(n_frames, 40, m)))[0]
    v = np.linalg.qr(rng.normal(size=(n_frames, m, m)))[0]
    spread = rng.uniform(0, 10, n_frames)
    sigma = 10.0 ** (-spread[:, None] * np.linspace(0, 1, m))
    a = (u * sigma[:, None, :]) @ v * 10.0 ** rng.uniform(-3, 3, (n_frames, 1, m))
    a[0, :, 3] = 0.0
    a[1, :, 5] = a[1, :, 2]
    r = np.linalg.qr(a)[1]
    norm = np.linalg.norm(r, axis=1)
    singular = np.linalg.svd(r / np.where(norm > 0, norm, 1.0)[:, None, :], compute_uv=False)
    rcond = (singular[:, -1] / np.maximum(singular[:, 0], np.finfo(float).tiny)) ** 2
    expected = rcond >= MIN_RECIPROCAL_CONDITION
    # Both sides of the threshold, and frames only the SVD settles (the bound is at most m²
    # too small), on each side.
    near = rcond < 2 * MIN_RECIPROCAL_CONDITION * m**2
    assert (expected & ~near).any() and (expected & near).any() and (~expected).sum() > 2
    conditioned, inverse = _conditioned_inverse(r)
    np.testing.assert_array_equal(conditioned, expected)
    np.testing.assert_array_equal(inverse[expected], np.linalg.inv(r[expected]))
    np.testing.assert_array_equal(inverse[~expected], np.broadcast_to(np.eye(m), inverse[~expected].shape))


def _previous_finish(problem: StaticProblem, frame: int, free: np.ndarray) -> np.ndarray:
    """The finish before the packed QR (the previous formula): the minimum-norm solution on
    the active set by the QR of the whole scaled ``Bᵀ`` with zero rows for the bounded
    variables, its triangle solved by LU, refined in y."""
    root = np.sqrt(problem.weights)
    bt = problem.a_eq[frame].T / root[:, None]
    norm = np.linalg.norm(bt, axis=0)
    bt, bs = bt / norm, problem.b_eq[frame] / norm
    y = np.where(free, 0.0, problem.lower * root)  # the bounded variables at their (finite) bound
    q, r = np.linalg.qr(np.where(free[:, None], bt, 0.0))
    for _ in range(4):
        y = y + np.where(free, q @ np.linalg.solve(r.T, bs - bt.T @ y), 0.0)
    return y / root


def test_finish_agrees_with_the_previous_formula() -> None:
    """The batched solutions (finished by the packed QR under a block of zeros, its
    triangle inverted once) agree with the zero-padded QR's on the same active sets, to
    rounding (relative 1e-10 of the largest force; the previous formula's own error on the
    real trials was up to 4e-8 N, docs/qp_solver.md)."""
    for seed, shape in ((0, (20, 120, 19, 24)), (1, (20, 43, 19, 24)), (2, (20, 60, 6, 12))):
        problem = _random_problem(np.random.default_rng(seed), *shape)
        out = solve_batched(problem.a_eq, problem.b_eq, problem.weights, problem.lower, problem.upper)
        assert out.solved.all()
        free = (out.x > problem.lower) & (out.x < problem.upper)
        for frame in range(problem.n_frames):
            previous = _previous_finish(problem, frame, free[frame])
            scale = np.max(np.abs(previous))
            np.testing.assert_allclose(out.x[frame], previous, rtol=0, atol=1e-10 * scale)


def test_nonzero_and_upper_bounds_as_daqp() -> None:
    """Bounds other than the static optimisation's zeros (the finish's general branch:
    bounded variables at a nonzero lower or a finite upper bound): the same solutions as
    DAQP's."""
    problem = _random_problem(np.random.default_rng(21), 12, 60, 8, 16)
    lower = problem.lower.copy()
    lower[: problem.n_lines : 3] = 20.0  # some muscles at least 20 N
    upper = np.where(np.arange(lower.size) % 4 == 1, 250.0, np.inf)  # some at most 250 N
    upper[problem.n_lines :] = np.inf
    problem = replace(problem, lower=lower, upper=upper)
    out = solve_batched(problem.a_eq, problem.b_eq, problem.weights, problem.lower, problem.upper)
    assert out.solved.all()
    assert np.any(out.x == 20.0) and np.any(out.x == 250.0)  # both kinds of bound hold somewhere
    daqp = solve_problem(problem, OptimisationSettings(solver="daqp", fallback_solver=None))
    assert daqp.failed_frames.size == 0
    np.testing.assert_allclose(out.x, _x(daqp), rtol=0, atol=AGREEMENT_N)
    assert _residual(problem, out.x).max() <= RESIDUAL_N
