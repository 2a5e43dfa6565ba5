"""Contributions to the ground reaction and the forces of interest (METHOD.md §7–8)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from musclecontrib.contributions import (
    GRAVITY,
    METRICS,
    MOTION,
    ContributionSettings,
    cancellation_ratios,
    closure_errors,
    compute_contributions,
    contribution_accelerations,
    contribution_operator,
    mean_cycle,
    muscle_contributions,
    pool_contributions,
    support_direction,
    top_contributors,
    weight_matrix,
)
from musclecontrib.dynamics import null_space, split_constraints
from musclecontrib.errors import MuscleContribError
from musclecontrib.pipeline import AnalysisSettings, KinematicsSettings, run_kinematics, run_static_optimisation
from musclecontrib.signals import Cycle
from musclecontrib.synthetic import make_walking_trial

# ------------------------------------------------------------------------ fixtures
#: The N·m metric (the paper as written), for the tests that pin its numbers.
NEWTON_METRE = ContributionSettings(metric="newton_metre")


@pytest.fixture(scope="module")
def gait2_contrib(gait2_dyn):
    return compute_contributions(gait2_dyn)


# ------------------------------------------------------------------------ closure
@pytest.mark.parametrize("fixture", ["gait2_dyn", "schreiber_dyn", "synthetic_dyn"])
def test_closure(fixture: str, request: pytest.FixtureRequest) -> None:
    dyn = request.getfixturevalue(fixture)
    contrib = compute_contributions(dyn)
    n_lines = dyn.lever_arms.shape[2]
    assert contrib.contributor_names[-2:] == (GRAVITY, MOTION)
    assert contrib.wrench.shape == (len(dyn.frames), n_lines + 2, 6)
    assert contrib.forces_n.shape == (len(dyn.frames), n_lines + 2, len(dyn.result.force_names))
    ok = dyn.result.status == "solved"
    assert np.array_equal(contrib.computed, ok)
    errors = closure_errors(contrib, dyn)
    assert errors["frames_computed"] == int(ok.sum()) > 0.9 * len(dyn.frames)
    assert errors["grf_max_abs_error_bw"] < 1e-6
    assert errors["grf_moment_max_abs_error_bw_m"] < 1e-6
    assert errors["lambda1_max_abs_error_bw"] < 1e-6
    # Every contributor satisfies its own reduced equation (step 1 holds exactly).
    assert errors["equation_residual_max_n"] < 1e-6
    # The remainder is reported for the 19 forces and the 6 wrench components.
    assert len(errors["remainder_peak_bw"]) == 25
    assert all(np.isfinite(v) and v >= 0 for v in errors["remainder_peak_bw"].values())
    json.dumps(errors)
    # Without the motion remainder the sums do not close: the check above can fail.
    idx = np.flatnonzero(contrib.computed)
    gap = contrib.total_forces(include_motion=False)[idx] - dyn.result.forces_n[idx]
    assert np.max(np.abs(gap)) / dyn.body_weight_n > 1e-2


def test_swing_has_no_ground_reaction(gait2_dyn, gait2_contrib) -> None:
    swing = ~gait2_dyn.stance
    assert swing.sum() > 30 and (~swing).sum() > 30
    assert np.all(gait2_contrib.wrench[swing] == 0.0)
    assert np.all(gait2_contrib.free_moment_nm[swing] == 0.0)
    # In stance the muscles do load the ground.
    assert np.max(np.abs(gait2_contrib.wrench[~swing, :-2, :3])) > 0.1 * gait2_dyn.body_weight_n


def test_failed_frame_is_nan_and_reported(gait2_dyn) -> None:
    k = 40
    status = gait2_dyn.result.status.copy()
    status[k] = "daqp exit flag -1"
    forces = gait2_dyn.result.forces_n.copy()
    forces[k] = np.nan
    dyn = replace(gait2_dyn, result=replace(gait2_dyn.result, status=status, forces_n=forces))
    contrib = compute_contributions(dyn)
    assert not contrib.computed[k] and contrib.computed.sum() == len(dyn.frames) - 1
    assert np.all(np.isnan(contrib.wrench[k])) and np.all(np.isnan(contrib.forces_n[k]))
    errors = closure_errors(contrib, dyn)
    assert errors["frames_not_computed"] == [int(dyn.frames[k])]
    assert errors["lambda1_max_abs_error_bw"] < 1e-6


# ---------------------------------------------------- equations of motion, linearity
def test_each_contribution_satisfies_the_equations_of_motion(gait2_dyn, gait2_contrib) -> None:
    """Independently of the Z bases used inside: with K2 from the model's Jacobian,
    G·Q̈_c − H·W_c − b_c − K1ᵀλ1_c must be a constraint force K2ᵀμ (our signs)."""
    dyn, contrib = gait2_dyn, gait2_contrib
    kin = dyn.kinematics
    model = kin.subject.model
    op = contribution_operator(dyn)
    frames = [5, 30, 50, 80]  # stance and swing
    q, pelvis = kin.result.q[dyn.frames[frames]], kin.pelvis_q[dyn.frames[frames]]
    k1, k2, _, _ = split_constraints(model, q, pelvis)
    soleus = [j for j, name in enumerate(contrib.contributor_names) if name.startswith("soleus")][0]
    for row, k in enumerate(frames):
        for c, b in ((soleus, dyn.lever_arms[k][:, soleus] * dyn.result.muscle_forces_n[k, soleus]), (-2, dyn.gravity)):
            if not np.any(b):
                # A silent muscle (force exactly at its bound, 0 N) contributes nothing.
                assert not np.any(contrib.forces_n[k, c]) and not np.any(contrib.wrench[k, c]), (k, c)
                continue
            inertia = op.lg[k] @ contrib.inertial_wrench[k, c]
            r = inertia - op.h[k] @ contrib.wrench[k, c] - b - k1[row].T @ contrib.forces_n[k, c]
            mu, *_ = np.linalg.lstsq(k2[row].T, r, rcond=None)
            scale = np.max(np.abs(b))
            assert np.max(np.abs(k2[row].T @ mu - r)) < 1e-8 * scale, (k, c)
            # A sign error in step 2 (λ1 → −λ1) breaks it.
            r_bad = r + 2 * k1[row].T @ contrib.forces_n[k, c]
            mu_bad, *_ = np.linalg.lstsq(k2[row].T, r_bad, rcond=None)
            assert np.max(np.abs(k2[row].T @ mu_bad - r_bad)) > 1e-3 * scale


def test_linearity_on_the_implied_state(gait2_dyn, gait2_contrib) -> None:
    """METHOD.md §7.3: if the measured reaction and accelerations were those the
    operator gives for b = L·f + P, the motion would vanish and muscles + gravity
    would reproduce W and the λ1 that the reduced dynamics give for that state."""
    dyn = gait2_dyn
    kin = dyn.kinematics
    model = kin.subject.model
    op = contribution_operator(dyn)
    b_total = np.einsum("nij,nj->ni", dyn.lever_arms, dyn.result.muscle_forces_n) + dyn.gravity
    w_star, y_star, lam_star, _ = op.apply(b_total)
    # Linearity of the operator against the per-contributor computation.
    no_motion = slice(0, -1)
    assert np.allclose(gait2_contrib.wrench[:, no_motion].sum(axis=1), w_star, atol=1e-9 * np.abs(w_star).max())
    assert np.allclose(gait2_contrib.forces_n[:, no_motion].sum(axis=1), lam_star, atol=1e-9 * np.abs(lam_star).max())

    # The implied state: Q̈* = G⁺·LG·Y*, W* (and R* = H·W*).
    g = dyn.mass_matrix
    qddot_star = np.einsum("ij,njk,nk->ni", np.linalg.pinv(g), op.lg, y_star)
    assert np.allclose(qddot_star @ g.T, np.einsum("njk,nk->nj", op.lg, y_star), atol=1e-9)  # LG·Y ∈ range(G)
    r_star = np.einsum("nij,nj->ni", op.h, w_star)
    # Eq. (4) with Z_K from the model's full Jacobian (not the operator's), on a subset.
    sub = np.arange(0, len(dyn.frames), 8)
    q, pelvis = kin.result.q[dyn.frames[sub]], kin.pelvis_q[dyn.frames[sub]]
    z_k, _ = null_space(model.jacobian(q, pelvis))
    assert z_k.shape[2] == 5
    lhs = np.einsum("nij,ni->nj", z_k, (qddot_star @ g.T - r_star - b_total)[sub])
    assert np.max(np.abs(lhs)) < 1e-8 * np.max(np.abs(np.einsum("nij,ni->nj", z_k, b_total[sub])))
    # λ1 of that state from the static equation Zᵀ(L f + K1ᵀλ1) = Zᵀ(G Q̈* − P − R*), frame by frame.
    lam_indep = np.empty_like(lam_star)
    for k in range(len(dyn.frames)):
        zt = dyn.z[k].T
        rhs = zt @ (g @ qddot_star[k] - dyn.gravity - r_star[k] - dyn.lever_arms[k] @ dyn.result.muscle_forces_n[k])
        lam_indep[k] = np.linalg.lstsq(zt @ dyn.k1[k].T, rhs, rcond=None)[0]
    full_q = kin.qddot.copy()
    full_q[dyn.frames] = qddot_star
    implied = replace(
        dyn,
        kinematics=replace(kin, qddot=full_q),
        wrench=np.where(dyn.stance[:, None], w_star, 0.0),
        ground=r_star,
        result=replace(dyn.result, forces_n=lam_indep),
    )
    contrib = compute_contributions(implied)
    bw = dyn.body_weight_n
    assert np.max(np.abs(contrib.wrench[:, -1])) / bw < 1e-9
    assert np.max(np.abs(contrib.forces_n[:, -1])) / bw < 1e-6
    errors = closure_errors(contrib, implied)
    assert errors["lambda1_max_abs_error_bw"] < 1e-6
    assert np.max(np.abs(contrib.total_forces(include_motion=False) - lam_indep)) / bw < 1e-6


def test_accelerations_add_up(gait2_dyn, gait2_contrib) -> None:
    acc = contribution_accelerations(gait2_contrib, gait2_dyn)
    qddot = gait2_dyn.kinematics.qddot[gait2_dyn.frames]
    assert np.allclose(acc.sum(axis=1), qddot, atol=1e-9 * np.abs(qddot).max())
    op = contribution_operator(gait2_dyn)
    k, c = 70, 10
    assert np.allclose(gait2_dyn.mass_matrix @ acc[k, c], op.lg[k] @ gait2_contrib.inertial_wrench[k, c], atol=1e-9)


# ------------------------------------------------------------------ weights (S)
@pytest.mark.parametrize("metric", ["newton_metre", "subject_length"])
def test_weighted_pseudo_inverse_is_the_least_weighted_norm_solution(gait2_dyn, metric: str) -> None:
    dyn = gait2_dyn
    settings = ContributionSettings(metric=metric)  # type: ignore[arg-type]
    op = contribution_operator(dyn, settings)
    s = weight_matrix(settings, dyn.kinematics.trial.vertical)
    if metric == "subject_length":
        # Every moment over a length: the ground's by the foot's, each segment's by its own.
        segments = dyn.kinematics.subject.model.segments
        lengths = [segments["foot"].length_m] + [segments[n].length_m for n in ("foot", "shank", "patella", "thigh")]
        s = s @ np.diag(np.concatenate([np.r_[1.0, 1.0, 1.0, [1 / ell] * 3] for ell in lengths]))
    k = 30
    assert dyn.stance[k]
    j = int(np.argmax(dyn.result.muscle_forces_n[k]))  # the most loaded line
    b = dyn.lever_arms[k][:, j] * dyn.result.muscle_forces_n[k, j]
    z_k = op.z_k[k]
    a = np.concatenate([-z_k.T @ op.h[k], z_k.T @ op.lg[k]], axis=1)
    c = z_k.T @ b
    s2_inv = np.linalg.inv(s @ s)
    expected = s2_inv @ a.T @ np.linalg.solve(a @ s2_inv @ a.T, c)  # x = S⁻²Aᵀ(AS⁻²Aᵀ)⁻¹c
    w, y, _, _ = op.apply(np.broadcast_to(b, (len(dyn.frames), 48)))
    x = np.concatenate([w[k], y[k]])
    assert np.allclose(x, expected, rtol=1e-8, atol=1e-9 * np.abs(expected).max())
    assert np.allclose(a @ x, c, atol=1e-9 * np.abs(c).max())
    assert np.allclose(op.reaction_metric[k], (s @ s)[:6, :6], rtol=1e-9)
    # Any other solution has a larger ‖S·x‖.
    null = np.linalg.svd(a)[2][5:].T
    rng = np.random.default_rng(1)
    for _ in range(5):
        other = x + null @ rng.standard_normal(null.shape[1]) * np.abs(x).max()
        assert np.allclose(a @ other, c, atol=1e-6 * np.abs(c).max())
        assert np.linalg.norm(s @ other) > np.linalg.norm(s @ x)


def test_reaction_weight_moves_the_load_between_ground_and_limb(gait2_dyn) -> None:
    dyn = gait2_dyn
    stance = np.flatnonzero(dyn.stance)
    base = compute_contributions(dyn)
    tiny = compute_contributions(dyn, ContributionSettings(reaction_weight=1e-4))
    heavy = compute_contributions(dyn, ContributionSettings(reaction_weight=1e3))
    lines = slice(0, -2)

    def norms(c, part):
        values = c.wrench if part == "w" else c.inertial_wrench
        return np.linalg.norm(values[stance][:, lines], axis=2)

    # Tiny reaction weight: the muscles' shares go to the ground (Y → 0 like s_r²).
    assert np.sum(norms(tiny, "y")) < 1e-3 * np.sum(norms(base, "y"))
    assert np.sum(norms(tiny, "y")) < 1e-6 * np.sum(norms(tiny, "w"))
    # Heavy reaction weight: they go to the limb's accelerations instead.
    assert np.sum(norms(heavy, "w")) < 1e-3 * np.sum(norms(base, "w"))
    assert np.sum(norms(heavy, "y")) > 10 * np.sum(norms(base, "y"))
    # Closure holds whatever the weights (the motion absorbs the difference).
    for c in (tiny, heavy):
        assert closure_errors(c, dyn)["lambda1_max_abs_error_bw"] < 1e-6
        assert np.all(c.wrench[~dyn.stance] == 0.0)


@pytest.mark.parametrize("fixture", ["gait2_dyn", "synthetic_dyn"])  # Y up and Z up
def test_free_moment_column_choice(fixture: str, request: pytest.FixtureRequest) -> None:
    dyn = request.getfixturevalue(fixture)
    vertical = np.asarray(dyn.kinematics.trial.vertical, dtype=float)
    s = weight_matrix(ContributionSettings(reaction_columns="all_but_free_moment"), vertical)
    axis = int(np.argmax(np.abs(vertical)))
    assert np.allclose(np.diag(s)[:6], [1e-2] * 3 + [1e-2 if i != axis else 1.0 for i in range(3)])
    assert np.allclose(s, np.diag(np.diag(s)))
    both = compute_contributions(dyn, NEWTON_METRE)
    five = compute_contributions(
        dyn, ContributionSettings(reaction_columns="all_but_free_moment", metric="newton_metre")
    )
    stance = dyn.stance
    lines = slice(0, -2)
    free_all = np.abs(both.free_moment_nm[stance][:, lines]).sum()
    free_five = np.abs(five.free_moment_nm[stance][:, lines]).sum()
    assert free_five < 0.1 * free_all
    assert np.allclose(five.free_moment_nm, five.wrench[:, :, 3:] @ vertical)
    # The horizontal moments are not suppressed.
    horizontal = [i for i in range(3) if i != axis]
    assert np.abs(five.wrench[stance][:, lines][:, :, [3 + i for i in horizontal]]).sum() > free_all
    assert closure_errors(five, dyn)["lambda1_max_abs_error_bw"] < 1e-6


def test_settings_are_checked_and_serialisable() -> None:
    assert json.loads(json.dumps(ContributionSettings().to_dict())) == {
        "reaction_weight": 0.01,
        "reaction_columns": "all",
        "metric": "subject_length",
        "length_factor": 1.0,
        "rank_rtol": 1e-9,
    }
    for bad in (
        {"reaction_weight": 0.0},
        {"reaction_weight": float("nan")},
        {"reaction_columns": "five"},
        {"metric": "metre"},
        {"length_factor": -1.0},
        {"metric": "authors_bstar", "reaction_columns": "all_but_free_moment"},
    ):
        with pytest.raises(MuscleContribError):
            ContributionSettings(**bad)  # type: ignore[arg-type]


# ------------------------------------------------------------------ pooling, report
def test_pooling_into_muscles(gait2_dyn, gait2_contrib) -> None:
    geometry = gait2_dyn.paths.geometry
    muscles = muscle_contributions(gait2_contrib, gait2_dyn)
    assert muscles.contributor_names == (*geometry.muscle_names, GRAVITY, MOTION)
    assert set(muscles.contributor_kinds[:-2]) == {"muscle"}
    assert np.allclose(muscles.total_forces(), gait2_contrib.total_forces())
    assert np.allclose(muscles.total_wrench(), gait2_contrib.total_wrench())
    soleus = muscles.index("soleus")
    lines = [j for j, m in enumerate(geometry.line_muscle_index) if geometry.muscle_names[m] == "soleus"]
    assert len(lines) > 1
    assert np.allclose(muscles.forces_n[:, soleus], gait2_contrib.forces_n[:, lines].sum(axis=1))
    assert np.array_equal(muscles.forces_n[:, -1], gait2_contrib.forces_n[:, -1])
    assert closure_errors(muscles, gait2_dyn)["lambda1_max_abs_error_bw"] < 1e-6
    with pytest.raises(MuscleContribError):
        pool_contributions(gait2_contrib, np.ones((2, 3)), ["a", "b"])
    ds = muscles.to_dataset()
    assert ds["forces"].dims == ("frame", "contributor", "force")
    assert ds["ground_wrench"].attrs["units"].startswith("N")


@pytest.mark.parametrize("fixture", ["gait2_dyn", "schreiber_dyn", "synthetic_dyn"])
def test_soleus_supports_the_body_in_late_stance(fixture: str, request: pytest.FixtureRequest) -> None:
    """A physical sign check: the soleus is the largest muscular contributor to the
    upward ground force, with its peak in the second half of stance."""
    dyn = request.getfixturevalue(fixture)
    muscles = muscle_contributions(compute_contributions(dyn), dyn)
    up = muscles.wrench[:, :, :3] @ muscles.vertical / dyn.body_weight_n
    curves = mean_cycle(up, muscles.frames, dyn.cycles)
    measured = mean_cycle(np.where(dyn.stance, dyn.wrench[:, :3] @ muscles.vertical, 0.0), dyn.frames, dyn.cycles)
    table = top_contributors(
        curves[:, :-2], muscles.contributor_names[:-2], np.max(np.abs(measured)) / dyn.body_weight_n
    )
    assert table["positive"][0]["name"] == "soleus"
    assert 25.0 <= table["positive"][0]["cycle_percent"] <= 60.0


def test_top_contributors_known_table() -> None:
    pct = np.linspace(0.0, 100.0, 101)
    bump = np.exp(-0.5 * ((pct - 50.0) / 10.0) ** 2)
    peaks = {"a": 5.0, "b": 9.0, "c": 1.0, "d": 3.0, "e": 7.0, "f": 2.0, "g": 4.0, "h": 6.0}
    names = list(peaks) + ["neg1", "neg2", "both", "small", "nan", "edge"]
    curves = np.column_stack(
        [p * bump for p in peaks.values()]
        + [-8.0 * bump, -2.0 * bump, 3.0 * bump - 4.0 * np.roll(bump, 30), 0.5 * bump, np.full(101, np.nan), 1.0 * bump]
    )
    curves[10, names.index("a")] = np.nan  # NaN points are ignored
    force_max = 10.0  # threshold 1.0: "c" and "edge" (peak exactly 1.0) do not exceed it
    table = top_contributors(curves, names, force_max)
    assert [e["name"] for e in table["positive"]] == ["b", "e", "h", "a", "g", "d"]
    assert [e["name"] for e in table["negative"]] == ["neg1", "both", "neg2"]
    assert table["positive"][0]["peak"] == pytest.approx(9.0) and table["positive"][0]["cycle_percent"] == 50.0
    assert table["negative"][1]["peak"] == pytest.approx(-4.0 + 3.0 * bump[80], rel=1e-6)
    assert table["negative"][1]["cycle_percent"] == 80.0
    fewer = top_contributors(curves, names, force_max, n_top=2, threshold_fraction=0.5)
    assert [e["name"] for e in fewer["positive"]] == ["b", "e"] and [e["name"] for e in fewer["negative"]] == ["neg1"]
    with pytest.raises(MuscleContribError):
        top_contributors(curves[:, :3], names, force_max)


def test_mean_cycle_of_a_linear_signal() -> None:
    frames = np.arange(100, 161)
    values = np.column_stack([frames * 2.0, -frames * 1.0])
    cycles = [Cycle("right", 100, 130, 118, 0, "file"), Cycle("right", 130, 160, 148, 0, "file")]
    mean = mean_cycle(values, frames, cycles)
    assert mean.shape == (101, 2)
    assert mean[0, 0] == pytest.approx(2.0 * 115) and mean[-1, 0] == pytest.approx(2.0 * 145)
    assert mean[50, 1] == pytest.approx(-130.0)
    with pytest.raises(MuscleContribError):
        mean_cycle(values, frames, [Cycle("right", 90, 130, None, None, "file")])


@pytest.mark.parametrize("metric", METRICS)
def test_reaction_along_the_null_direction_goes_to_the_motion(gait2_dyn, metric: str) -> None:
    """The documented structure of the remainder: in stance one ground wrench direction
    w0 produces no generalised force on the 5 DoF (Z_KᵀH·w0 = 0); every share is
    Q_r-orthogonal to it (S² for the N·m metric), so the measured reaction's component
    along it is the motion's."""
    settings = ContributionSettings(metric=metric)  # type: ignore[arg-type]
    op = contribution_operator(gait2_dyn, settings)
    contrib = compute_contributions(gait2_dyn, settings)
    if metric == "newton_metre":
        s = weight_matrix(settings, gait2_dyn.kinematics.trial.vertical)[:6, :6]
        assert np.allclose(op.reaction_metric, s @ s)
    for k in np.flatnonzero(gait2_dyn.stance)[::10]:
        w0 = np.linalg.svd(op.z_k[k].T @ op.h[k])[2][-1]
        q_w0 = op.reaction_metric[k] @ w0
        shares = contrib.wrench[k, :-1] @ q_w0
        measured = gait2_dyn.wrench[k] @ q_w0
        assert np.max(np.abs(shares)) < 1e-9 * abs(measured)
        assert contrib.wrench[k, -1] @ q_w0 == pytest.approx(measured, rel=1e-9)


@pytest.mark.parametrize(
    ("columns", "metric"),
    [
        ("all", "newton_metre"),
        ("all_but_free_moment", "newton_metre"),
        ("all", "subject_length"),
        ("all_but_sixth", "authors_bstar"),
    ],
)
def test_support_part_of_the_motion(gait2_dyn, columns: str, metric: str) -> None:
    """The support wrench is the measured reaction's part along w0 (Z_KᵀH·w0 = 0): it
    produces no generalised force, the rest of the motion is S²-orthogonal to w0, its
    λ1 solves step 2 with b = 0, and it is zero in swing."""
    settings = ContributionSettings(reaction_columns=columns, metric=metric)  # type: ignore[arg-type]
    contrib = compute_contributions(gait2_dyn, settings)
    op = contribution_operator(gait2_dyn, settings)
    w0 = support_direction(op)
    sup = contrib.support_wrench[op.index]
    motion = contrib.wrench[op.index, contrib.index(MOTION)]
    bw = gait2_dyn.body_weight_n
    stance = op.stance
    assert np.all(sup[~stance] == 0.0) and np.all(contrib.support_forces_n[op.index][~stance] == 0.0)
    no_work = np.einsum("mdk,mk->md", np.swapaxes(op.z_k, 1, 2) @ op.h, sup)
    assert np.max(np.abs(no_work)) < 1e-9 * bw
    rest = motion - sup
    assert np.max(np.abs(np.einsum("mk,mkl,ml->m", rest[stance], op.reaction_metric[stance], w0[stance]))) < 1e-9 * bw
    assert (
        np.max(np.abs(np.einsum("mk,mk->m", sup[stance], w0[stance]) ** 2 - np.sum(sup[stance] ** 2, axis=1)))
        < 1e-6 * bw**2
    )  # parallel to w0
    lam = contrib.support_forces_n[op.index]
    residual = np.einsum("mdf,mf->md", op.zt_k1t, lam) + np.einsum("mdk,mk->md", op.zt_h, sup)
    assert np.max(np.abs(residual)) < 1e-8 * bw
    if columns == "all" and metric == "newton_metre":
        # Not trivial: with the paper's weights the support carries most of the vertical
        # motion at its peak (with the free moment weighted 1, S² and so the split differ).
        up = contrib.vertical
        k = int(np.argmax(np.abs(motion @ np.r_[up, 0, 0, 0])))
        assert abs(sup[k, :3] @ up) > 0.5 * abs(motion[k, :3] @ up) > 0.1 * bw


def test_support_is_a_force_through_the_hip_centre(gait2_dyn, gait2_contrib) -> None:
    """Physics of w0: a ground wrench that does no work on the spherical hip must be a
    pure force whose line passes through the hip centre (rP of the thigh)."""
    op = contribution_operator(gait2_dyn)
    q = gait2_dyn.kinematics.result.q[gait2_dyn.frames][op.index]
    cop = gait2_dyn.cop_m[op.index]
    w0 = support_direction(op)
    for k in np.flatnonzero(op.stance):
        force, moment = w0[k, :3], w0[k, 3:]
        assert abs(force @ moment) < 1e-9 * (force @ force)  # pitch 0: a pure force
        moment_at_hip = moment + np.cross(cop[k] - q[k, 39:42], force)
        assert np.linalg.norm(moment_at_hip) < 1e-9 * np.linalg.norm(force)


def test_no_support_with_the_universal_ankle() -> None:
    """With the universal ankle the limb has 6 DoF: Z_KᵀH is square and regular, every
    ground wrench direction is assignable, and the support is zero."""
    dyn = run_static_optimisation(
        run_kinematics(make_walking_trial(), settings=KinematicsSettings(ankle="universal")),
        AnalysisSettings(kinematics=KinematicsSettings(ankle="universal")),
    )
    contrib = compute_contributions(dyn)
    assert contrib.computed.any() and dyn.stance.any()
    assert np.all(contrib.support_wrench[contrib.computed] == 0.0)
    assert closure_errors(contrib, dyn)["remainder_support_peak_bw"]["grf.force.z"] == 0.0


def test_cancellation_ratios(gait2_dyn, gait2_contrib) -> None:
    muscles = muscle_contributions(gait2_contrib, gait2_dyn)
    ratios = cancellation_ratios(muscles, gait2_dyn)
    finite = {k: v for k, v in ratios.items() if np.isfinite(v)}
    assert len(finite) >= 20 and min(finite.values()) >= 1.0 - 1e-12  # triangle inequality
    # Only the quadriceps pull on the patellar tendon, all in tension: no cancellation.
    assert ratios["patellar_tendon"] == pytest.approx(1.0, abs=0.01)  # measured 1.0012 (motion, gravity)
    # The horizontal moments about the CoP are zero by definition: no ratio.
    assert np.isnan(ratios["grf.moment.x"]) and np.isnan(ratios["grf.moment.z"])
    # Lines cancel at least as much as the muscles they are pooled into.
    lines = cancellation_ratios(gait2_contrib, gait2_dyn)
    assert all(lines[k] >= v - 1e-9 for k, v in finite.items())


def test_rank_deficient_frame_is_named(gait2_dyn) -> None:
    k1 = gait2_dyn.k1.copy()
    k1[7, 3] = k1[7, 4]  # two identical constraint rows: λ1 not determined at frame 7
    with pytest.raises(MuscleContribError, match=rf"rank-deficient at trial frames {gait2_dyn.frames[7]}\b"):
        compute_contributions(replace(gait2_dyn, k1=k1))


def test_qr_factors_agree_with_the_svd_formulas(gait2_dyn) -> None:
    """(ZᵀK1ᵀ)⁺ and null(K1·Z) by QR against the SVD's (the formulas before the QR), on gait2."""
    from musclecontrib.contributions.pseudo_inverse import _batched_pinv, _reduced_factors

    z, k1 = gait2_dyn.z, gait2_dyn.k1
    c = np.swapaxes(z, 1, 2) @ np.swapaxes(k1, 1, 2)  # (n, 24, 19)
    n_forces = c.shape[2]
    frames = np.asarray(gait2_dyn.frames, dtype=np.intp)
    basis, pinv = _reduced_factors(c, 1e-9, frames, "gait2")
    u, sv, vt = np.linalg.svd(c, full_matrices=True)
    svd_pinv = np.swapaxes(vt, 1, 2) @ (np.swapaxes(u[:, :, :n_forces], 1, 2) / sv[:, :, None])
    np.testing.assert_allclose(pinv, svd_pinv, rtol=0.0, atol=1e-12 * np.abs(svd_pinv).max())
    # another orthonormal basis of the same space: equal projectors
    eye = np.broadcast_to(np.eye(basis.shape[2]), (len(c), basis.shape[2], basis.shape[2]))
    np.testing.assert_allclose(np.swapaxes(basis, 1, 2) @ basis, eye, atol=1e-13)
    svd_basis = u[:, :, n_forces:]
    np.testing.assert_allclose(
        basis @ np.swapaxes(basis, 1, 2), svd_basis @ np.swapaxes(svd_basis, 1, 2), rtol=0.0, atol=1e-13
    )
    # a wide full-row-rank matrix: A⁺ by QR is numpy's pinv
    rng = np.random.default_rng(5)
    a = rng.normal(size=(4, 5, 30))
    np.testing.assert_allclose(_batched_pinv(a, 1e-9, "A", np.arange(4), "t"), np.linalg.pinv(a), atol=1e-13)


def test_uncertified_but_full_rank_frames_are_decided_by_the_svd() -> None:
    """A frame too ill-conditioned for the Frobenius certificate but above the rank
    tolerance is solved (its SVD decides); below the tolerance it is named."""
    from musclecontrib.contributions.pseudo_inverse import _batched_pinv, _condition_bound, _reduced_factors

    rng = np.random.default_rng(6)
    frames = np.array([10, 11, 12])

    def with_singular_values(rows: int, cols: int, sv: np.ndarray) -> np.ndarray:
        left, _ = np.linalg.qr(rng.normal(size=(3, rows, sv.size)))
        right, _ = np.linalg.qr(rng.normal(size=(3, cols, sv.size)))
        return (left * sv) @ np.swapaxes(right, 1, 2)

    c = with_singular_values(24, 19, np.geomspace(1.0, 1e-7, 19))  # σ_min/σ_max = 1e-7
    q, r = np.linalg.qr(c)
    assert np.all(5e-8 * _condition_bound(r, np.linalg.inv(r) @ np.swapaxes(q, 1, 2)) > 0.5)  # not certified
    _, pinv = _reduced_factors(c, 5e-8, frames, "t")
    np.testing.assert_allclose(pinv, np.linalg.pinv(c), rtol=0.0, atol=1e-6 * np.abs(pinv).max())
    with pytest.raises(MuscleContribError, match=r"rank-deficient at trial frames 10, 11, 12"):
        _reduced_factors(c, 2e-7, frames, "t")
    wide = with_singular_values(5, 30, np.geomspace(1.0, 1e-7, 5))
    qw, rw = np.linalg.qr(np.swapaxes(wide, 1, 2))
    assert np.all(5e-8 * _condition_bound(rw, np.linalg.inv(rw) @ np.swapaxes(qw, 1, 2)) > 0.5)
    pw = _batched_pinv(wide, 5e-8, "A", frames, "t")
    np.testing.assert_allclose(pw, np.linalg.pinv(wide), rtol=0.0, atol=1e-6 * np.abs(pw).max())
    with pytest.raises(MuscleContribError, match=r"A is rank-deficient at trial frames 10, 11, 12"):
        _batched_pinv(wide, 2e-7, "A", frames, "t")


def test_pooling_lines_not_first(gait2_dyn, gait2_contrib) -> None:
    """Pooling finds the lines wherever they are (the mask), as when they come first (a slice)."""
    order = np.r_[len(gait2_contrib.contributor_names) - 2, np.arange(len(gait2_contrib.contributor_names) - 2), -1]
    shuffled = replace(
        gait2_contrib,
        contributor_names=tuple(gait2_contrib.contributor_names[i] for i in order),
        contributor_kinds=tuple(gait2_contrib.contributor_kinds[i] for i in order),
        wrench=gait2_contrib.wrench[:, order],
        free_moment_nm=gait2_contrib.free_moment_nm[:, order],
        inertial_wrench=gait2_contrib.inertial_wrench[:, order],
        forces_n=gait2_contrib.forces_n[:, order],
        equation_residual_n=gait2_contrib.equation_residual_n[:, order],
    )
    geometry = gait2_dyn.paths.geometry
    direct = pool_contributions(gait2_contrib, geometry.pooling_matrix("muscle"), geometry.muscle_names)
    moved = pool_contributions(shuffled, geometry.pooling_matrix("muscle"), geometry.muscle_names)
    n_m = len(geometry.muscle_names)
    assert moved.contributor_names[:n_m] == direct.contributor_names[:n_m]
    assert moved.contributor_names[n_m:] == (GRAVITY, MOTION)
    for name in ("wrench", "forces_n", "inertial_wrench", "free_moment_nm", "equation_residual_n"):
        np.testing.assert_array_equal(getattr(moved, name)[:, :n_m], getattr(direct, name)[:, :n_m])
        np.testing.assert_array_equal(getattr(moved, name)[:, n_m:], getattr(direct, name)[:, n_m:])
