"""The EMG-informed static optimisation (musclecontrib.optimisation_emg, issue 22)."""

from __future__ import annotations

import numpy as np
import pytest

from musclecontrib.optimisation import OptimisationSettings, StaticProblem, solve_problem
from musclecontrib.optimisation_emg import EmgTracking, solve_coupled, solve_emg_informed, usable_tracking
from musclecontrib.settings import AnalysisSettings
from tests.conftest import shared_data_dir

N_LINES = 5  # muscle 0: lines 0, 1; muscle 1: lines 2, 3; muscle 2: line 4


def small_problem(n_frames: int = 8, seed: int = 3) -> StaticProblem:
    """A QP family like the model's: 5 lines ≥ 0 and one free force, 2 equalities per
    frame, feasible by construction (b = A·x0 with x0 ≥ 0)."""
    rng = np.random.default_rng(seed)
    n_x = N_LINES + 1
    a = rng.normal(size=(n_frames, 2, n_x))
    x0 = np.abs(rng.normal(size=(n_frames, n_x))) * 100.0
    b = np.einsum("fij,fj->fi", a, x0)
    weights = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 2.0])
    lower = np.array([0.0] * N_LINES + [-np.inf])
    return StaticProblem(a, b, weights, lower, np.full(n_x, np.inf), N_LINES, ("contact",))


def tracking(envelopes: np.ndarray, muscles: tuple[int, ...] = (0, 1)) -> EmgTracking:
    pooling = np.zeros((3, N_LINES))
    pooling[0, :2] = pooling[1, 2:4] = pooling[2, 4] = 1.0
    return EmgTracking(
        tuple(f"m{k}" for k in muscles),
        tuple(f"ch{k}" for k in muscles),
        envelopes,
        pooling[list(muscles)],
        ("trial maximum",) * len(muscles),
    )


def dense_reference(problem: StaticProblem, track: EmgTracking, weight: float) -> tuple[np.ndarray, np.ndarray]:
    """The same QP, un-lifted (gains eliminated nowhere), solved densely by quadprog."""
    import quadprog

    t, _, n_x = problem.a_eq.shape
    m = track.n_muscles
    n = t * n_x + m
    h = np.zeros((n, n))
    h[: t * n_x, : t * n_x] = np.diag(np.tile(problem.weights, t))
    # the muscle's own weight in the static optimisation: 1/Σ(1/w_l) over its lines
    c = weight * np.array([1.0 / np.sum(1.0 / problem.weights[:N_LINES][row > 0]) for row in track.pooling])
    for k in range(t):
        for j in range(m):
            row = np.zeros(n)
            row[k * n_x : k * n_x + N_LINES] = track.pooling[j]
            row[t * n_x + j] = -track.envelopes[k, j]
            h += c[j] * np.outer(row, row)
    a_eq = np.zeros((t * 2, n))
    for k in range(t):
        a_eq[2 * k : 2 * k + 2, k * n_x : (k + 1) * n_x] = problem.a_eq[k]
    lower = np.concatenate([np.tile(problem.lower, t), np.zeros(m)])
    bounded = np.flatnonzero(np.isfinite(lower))
    constraints = np.vstack([a_eq, np.eye(n)[bounded]]).T
    rhs = np.concatenate([problem.b_eq.ravel(), lower[bounded]])
    z = quadprog.solve_qp(h, np.zeros(n), constraints, rhs, a_eq.shape[0])[0]
    return z[: t * n_x].reshape(t, n_x), z[t * n_x :]


@pytest.fixture(scope="module")
def problem() -> StaticProblem:
    return small_problem()


def envelopes(n_frames: int, phase: float = 0.0) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n_frames)
    return np.column_stack([1.2 + np.sin(t + phase), 1.0 + 0.8 * np.cos(t)])


@pytest.mark.parametrize("weight", [0.3, 5.0])
def test_coupled_qp_meets_the_dense_kkt_solution(problem: StaticProblem, weight: float) -> None:
    track = tracking(envelopes(problem.n_frames))
    x_ref, g_ref = dense_reference(problem, track, weight)
    solution = solve_coupled(problem, track, weight)
    assert solution.solved
    np.testing.assert_allclose(solution.x, x_ref, atol=1e-5 * np.abs(x_ref).max())
    np.testing.assert_allclose(solution.gains_n, g_ref, atol=1e-5 * max(1.0, np.abs(g_ref).max()))
    residual = np.abs(np.einsum("fij,fj->fi", problem.a_eq, solution.x) - problem.b_eq)
    assert residual.max() <= 1e-6
    assert np.all(solution.x[:, :N_LINES] >= 0.0)


def test_exact_polish_gives_the_same_kkt_point(problem: StaticProblem) -> None:
    track = tracking(envelopes(problem.n_frames))
    rough = solve_coupled(problem, track, 2.0)
    polished = solve_coupled(problem, track, 2.0, polish_above_n=0.0)
    assert polished.polished
    np.testing.assert_allclose(polished.x, rough.x, atol=1e-5 * np.abs(rough.x).max())
    residual = np.abs(np.einsum("fij,fj->fi", problem.a_eq, polished.x) - problem.b_eq)
    assert residual.max() <= 1e-9


def test_gains_are_non_negative_even_against_the_pattern(problem: StaticProblem) -> None:
    # An envelope that is large exactly where the unconstrained fit would want the
    # muscle's force small: the best gain would be negative, the bound holds it at 0.
    per_frame = solve_problem(problem, OptimisationSettings(solver="daqp"))
    force = per_frame.muscle_forces_n[:, :2].sum(axis=1)
    anti = (force.max() - force)[:, None] + 1e-3
    track = tracking(anti, muscles=(0,))
    solution = solve_coupled(problem, track, 50.0)
    x_ref, g_ref = dense_reference(problem, track, 50.0)
    assert np.all(solution.gains_n >= 0.0)
    np.testing.assert_allclose(solution.gains_n, g_ref, atol=1e-4 * max(1.0, abs(g_ref).max()))


def test_zero_weight_gives_the_per_frame_solution(problem: StaticProblem) -> None:
    per_frame = solve_problem(problem, OptimisationSettings(solver="daqp"))
    solution = solve_coupled(problem, tracking(envelopes(problem.n_frames)), 0.0)
    x = np.hstack([per_frame.muscle_forces_n, per_frame.forces_n])
    np.testing.assert_allclose(solution.x, x, atol=1e-6 * np.abs(x).max())


def test_tracking_pulls_the_muscle_force_towards_its_envelope(problem: StaticProblem) -> None:
    e = envelopes(problem.n_frames)
    per_frame = solve_problem(problem, OptimisationSettings(solver="daqp"))
    solution = solve_coupled(problem, tracking(e), 100.0)
    pooled = solution.x[:, :2].sum(axis=1)
    before = per_frame.muscle_forces_n[:, :2].sum(axis=1)
    misfit_after = np.linalg.norm(pooled - solution.gains_n[0] * e[:, 0])
    gain_before = before @ e[:, 0] / (e[:, 0] @ e[:, 0])
    assert misfit_after < np.linalg.norm(before - gain_before * e[:, 0])


def test_no_emg_and_flat_channels_fall_back_with_a_note(problem: StaticProblem) -> None:
    settings = OptimisationSettings(emg_informed=True)
    per_frame = solve_problem(problem, settings)
    none = solve_emg_informed(problem, None, per_frame, settings, per_frame_time_s=0.1, why_none="the trial has no EMG")
    assert not none.applied and none.result is per_frame
    assert "the trial has no EMG" in none.notes[0] and "without EMG" in none.notes[0]
    flat = np.column_stack([np.full(problem.n_frames, 0.4), np.zeros(problem.n_frames)])
    out = solve_emg_informed(problem, tracking(flat), per_frame, settings, per_frame_time_s=0.1)
    assert not out.applied
    assert any("flat" in note and "ch0 (m0)" in note and "ch1 (m1)" in note for note in out.notes)
    assert any("no usable EMG channel" in note for note in out.notes)


def test_one_flat_channel_is_left_out_and_one_channel_is_noted(problem: StaticProblem) -> None:
    e = envelopes(problem.n_frames)
    e[:, 1] = 0.7
    kept = usable_tracking(tracking(e))
    assert kept.muscles == ("m0",) and "ch1 (m1)" in kept.notes[-1]
    settings = OptimisationSettings(emg_informed=True)
    per_frame = solve_problem(problem, settings)
    out = solve_emg_informed(problem, tracking(e), per_frame, settings, per_frame_time_s=0.1)
    assert out.applied
    assert any("one EMG channel only" in note for note in out.notes)
    assert any("leave-one-out: not possible" in note for note in out.notes)
    assert out.result.failed_frames.size == 0


def test_leave_one_out_solves_without_the_muscle(problem: StaticProblem) -> None:
    e = envelopes(problem.n_frames)
    settings = OptimisationSettings(emg_informed=True, emg_weight=3.0)
    per_frame = solve_problem(problem, settings)
    out = solve_emg_informed(problem, tracking(e), per_frame, settings, per_frame_time_s=0.1)
    assert set(out.leave_one_out_n) == {"m0", "m1"}
    alone = solve_coupled(problem, tracking(e[:, 1:], muscles=(1,)), 3.0)
    np.testing.assert_allclose(out.leave_one_out_n["m0"], alone.x[:, :2].sum(axis=1), atol=1e-4 * alone.x.max())


def test_negative_weight_is_refused(problem: StaticProblem) -> None:
    from musclecontrib.errors import MuscleContribError

    with pytest.raises(MuscleContribError, match="weight"):
        solve_coupled(problem, tracking(envelopes(problem.n_frames)), -1.0)


def test_emg_settings_round_trip() -> None:
    settings = AnalysisSettings(
        optimisation=OptimisationSettings(emg_informed=True, emg_weight=3.5, emg_delay_s=0.02, emg_leave_one_out=False)
    )
    again = AnalysisSettings.from_dict(settings.to_dict())
    assert again.optimisation == settings.optimisation
    assert again.to_dict()["optimisation"]["emg_informed"] is True


# ---------------------------------------------------------------- on real data
def _grand_challenge() -> str:
    path = shared_data_dir() / "grand_challenge" / "JW_GC1_ngait2.mat"
    if not path.exists():
        pytest.skip(f"reference data {path} is absent")
    return str(path)


def test_grand_challenge_emg_read_mapped_and_normalised_by_mvc() -> None:
    from musclecontrib.analysis import emg_frame_envelopes, emg_tracking
    from musclecontrib.io import read_trial
    from musclecontrib.model.geometry import load_geometry

    trial = read_trial(_grand_challenge())
    assert len(trial.emg_envelopes) == 14 and set(trial.emg_mvc) == set(trial.emg_envelopes)
    geometry = load_geometry("tlem2")
    frames = np.arange(trial.n_frames)
    track, why = emg_tracking(trial, frames, geometry.muscle_names, geometry.pooling_matrix("muscle"), delay_s=0.0)
    assert why is None and track.n_muscles == 14
    assert set(track.normalisation) == {"MVC"}
    k = track.muscles.index("soleus")
    np.testing.assert_allclose(
        track.envelopes[:, k], np.maximum(trial.emg_envelopes["soleus"] / trial.emg_mvc["soleus"], 0)
    )
    # The delay reads the envelope 10 frames (0.05 s at 200 Hz) earlier, wrapping the cycle.
    delayed = emg_frame_envelopes(trial, frames[10:20], ["soleus"], delay_s=10 / trial.point_rate_hz)[:, 0]
    np.testing.assert_allclose(delayed, trial.emg_envelopes["soleus"][:10], rtol=1e-9, atol=1e-12)


def test_grand_challenge_emg_informed_end_to_end() -> None:
    """The pipeline hook: EMG-informed forces, no failed frame, contributions closed."""
    from dataclasses import replace

    from musclecontrib.contributions import closure_errors, compute_contributions
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import run_kinematics, run_static_optimisation

    trial = read_trial(_grand_challenge())
    base = AnalysisSettings()
    kin = run_kinematics(trial, settings=base.kinematics)
    plain = run_static_optimisation(kin, base)
    settings = replace(base, optimisation=replace(base.optimisation, emg_informed=True, emg_leave_one_out=False))
    dyn = run_static_optimisation(kin, settings)
    info = dyn.emg_informed
    assert info.applied and info.tracking.n_muscles == 14
    assert dyn.result.failed_frames.size == 0
    assert np.nanmax(dyn.result.equality_residual_n) <= 1e-6
    assert np.all(info.gains_n >= 0)
    assert not np.allclose(dyn.result.muscle_forces_n, plain.result.muscle_forces_n, atol=1.0)
    closure = closure_errors(compute_contributions(dyn, settings.contributions), dyn)
    bw = dyn.body_weight_n
    assert closure["lambda1_max_abs_error_bw"] < 1e-6 and closure["grf_max_abs_error_bw"] < 1e-6
    assert bw > 0
