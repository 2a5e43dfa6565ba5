"""The metric of the contributions' weighted pseudo-inverse (issue 14, METHOD.md §7)."""

from __future__ import annotations

import numpy as np
import pytest
from unit_scaling import MILLIMETRES_PER_METRE, millimetre_dynamics, reduced_residual

from musclecontrib.contributions import (
    DEFAULT_METRIC,
    METRICS,
    ContributionSettings,
    closure_errors,
    compute_contributions,
    metric_factors,
    metric_lengths,
)
from musclecontrib.contributions.metric import CONSISTENT_METRICS


def _largest_change_bw(dyn, mm, settings: ContributionSettings) -> float:  # type: ignore[no-untyped-def]
    a, b = compute_contributions(dyn, settings), compute_contributions(mm, settings)
    idx = np.flatnonzero(a.computed)
    assert np.array_equal(a.computed, b.computed)
    forces = np.abs(a.forces_n[idx] / a.body_weight_n - b.forces_n[idx] / b.body_weight_n)
    ground = np.abs(a.wrench[idx, :, :3] / a.body_weight_n - b.wrench[idx, :, :3] / b.body_weight_n)
    return float(max(np.max(forces), np.max(ground)))


@pytest.mark.parametrize("fixture", ["synthetic_dyn", "gait2_dyn"])
def test_contributions_do_not_depend_on_the_unit_of_length(fixture: str, request: pytest.FixtureRequest) -> None:
    """Issue 14: the trial in millimetres gives the same contributions in BW (to 1e-9)
    with the default metric; the N·m metric (the paper as written) does not."""
    dyn = request.getfixturevalue(fixture)
    mm = millimetre_dynamics(dyn)
    k = MILLIMETRES_PER_METRE
    # A real change of unit: lengths, CoP and moments are 1000× larger, the mass matrix
    # and gravity were recomputed from the scaled geometry, and the millimetre dynamics
    # still satisfy the equations of motion (in mN·mm, hence the k² scale).
    assert mm.kinematics.subject.model.segments["shank"].length_m == pytest.approx(
        k * dyn.kinematics.subject.model.segments["shank"].length_m
    )
    stance = np.flatnonzero(dyn.stance)
    assert np.allclose(mm.cop_m[stance], k * dyn.cop_m[stance])
    assert not np.allclose(mm.mass_matrix, dyn.mass_matrix)
    scale = k**2 * dyn.body_weight_n
    assert np.nanmax(reduced_residual(mm)) < 1e-6 * scale
    assert DEFAULT_METRIC in CONSISTENT_METRICS
    assert _largest_change_bw(dyn, mm, ContributionSettings()) < 1e-9
    for metric in CONSISTENT_METRICS:
        assert _largest_change_bw(dyn, mm, ContributionSettings(metric=metric)) < 1e-9  # type: ignore[arg-type]
    # N and N·m added as equals: in mm every moment costs 10⁶× more, the shares move.
    assert _largest_change_bw(dyn, mm, ContributionSettings(metric="newton_metre")) > 0.05
    assert _largest_change_bw(dyn, mm, ContributionSettings(metric="authors_bstar")) > 0.05


@pytest.mark.parametrize("metric", METRICS)
@pytest.mark.parametrize("fixture", ["gait2_dyn", "schreiber_dyn"])
def test_closure_with_every_metric(metric: str, fixture: str, request: pytest.FixtureRequest) -> None:
    dyn = request.getfixturevalue(fixture)
    settings = ContributionSettings(metric=metric)  # type: ignore[arg-type]
    contrib = compute_contributions(dyn, settings)
    errors = closure_errors(contrib, dyn)
    assert errors["grf_max_abs_error_bw"] < 1e-6
    assert errors["grf_moment_max_abs_error_bw_m"] < 1e-6
    assert errors["lambda1_max_abs_error_bw"] < 1e-6
    assert errors["equation_residual_max_n"] < 1e-6
    assert contrib.to_dataset().attrs["contribution_metric"] == metric


def test_metric_factors_are_consistent(gait2_dyn) -> None:
    dyn = gait2_dyn
    subject = dyn.kinematics.subject
    q = dyn.kinematics.result.q[dyn.frames][:20]
    lengths = metric_lengths(subject.model, subject.inertia)
    assert lengths["length"]["foot"] == pytest.approx(subject.model.segments["foot"].length_m)
    assert lengths["gyration_radius"]["patella"] == 0.0 and 0.03 < lengths["gyration_radius"]["thigh"] < 0.3
    for metric in METRICS:
        f = metric_factors(
            ContributionSettings(metric=metric),
            q,
            subject.model,
            subject.inertia,  # type: ignore[arg-type]
            dyn.kinematics.trial.vertical,
        )
        n_r = f.n[:, :6, :6]
        assert np.allclose(f.reaction_metric, np.linalg.inv(n_r @ np.swapaxes(n_r, 1, 2)))
        assert np.allclose(f.n[:, :6, 6:], 0.0) and np.allclose(f.n[:, 6:, :6], 0.0)  # block-diagonal
    # The authors' coordinates: each moment is B*·t, B* = [w×u, u×v, −v×w] of its segment.
    f = metric_factors(
        ContributionSettings(metric="authors_bstar", reaction_weight=1.0),
        q,
        subject.model,
        subject.inertia,
        dyn.kinematics.trial.vertical,
    )
    shank = q[:, 12:24]
    u, v, w = shank[:, 0:3], shank[:, 3:6] - shank[:, 6:9], shank[:, 9:12]
    b_star = np.stack([np.cross(w, u), np.cross(u, v), -np.cross(v, w)], axis=-1)
    assert np.allclose(f.n[:, 15:18, 15:18], b_star)
    # Gauss: the inertial block is diag(I/m, I_C⁻¹) (the acceleration energy).
    f = metric_factors(
        ContributionSettings(metric="gauss"), q[:1], subject.model, subject.inertia, dyn.kinematics.trial.vertical
    )
    thigh = f.n[0, 24:30, 24:30]
    metric = np.linalg.inv(thigh @ thigh.T)
    inertia = subject.inertia["thigh"]
    assert np.allclose(metric[:3, :3], np.eye(3) / inertia.mass_kg)
    assert np.allclose(
        np.linalg.eigvalsh(np.linalg.inv(metric[3:, 3:])), np.linalg.eigvalsh(inertia.inertia_com_scs_kgm2), rtol=1e-6
    )


def test_default_metric_remainder_on_the_paper_participant(gait2_dyn) -> None:
    """What the default metric changes (docs/contribution_metric.md): the tibiofemoral
    remainders fall from 2.5–2.8 BW (N·m metric) to under 0.5 BW, the ankle's normal one
    from 14.5 BW to about 1 BW (a fourteenth).

    Measured with the default settings (ankle points ``auto``): TF 0.38 / 0.45 BW, ankle
    1.01 BW. Before the defaults changed (METHOD.md's ankle points): TF 0.37 / 0.38 BW,
    ankle 0.73 BW, and the ankle's bound was 1.0 BW; it is 1.1 BW now because the
    mechanism on TLEM 2.0's talocrural centre moves the ankle's remainder, not the
    metric (the muscle cost does not change any remainder: same values with 'lines')."""
    old = closure_errors(compute_contributions(gait2_dyn, ContributionSettings(metric="newton_metre")), gait2_dyn)
    new = closure_errors(compute_contributions(gait2_dyn), gait2_dyn)
    for name in ("tibiofemoral_medial", "tibiofemoral_lateral"):
        assert new["remainder_peak_bw"][name] < 0.5 < old["remainder_peak_bw"][name]
    ankle = "ankle_contact_superior_inferior"
    assert new["remainder_peak_bw"][ankle] < 1.1 < old["remainder_peak_bw"][ankle]
    assert new["remainder_peak_bw"][ankle] < old["remainder_peak_bw"][ankle] / 10  # 1.01 against 14.5 BW


def test_cli_default_is_the_package_default() -> None:
    from musclecontrib.cli import analyse, batch
    from musclecontrib.cli.settings import _analysis_settings

    for command in (analyse, batch):
        option = next(p for p in command.params if p.name == "contribution_metric")
        assert option.default == DEFAULT_METRIC, command.name
    settings = _analysis_settings("right", "parallel", "ior", "none", "daqp", "tlem2", 1e-2, "all")
    assert settings.contributions.metric == DEFAULT_METRIC
