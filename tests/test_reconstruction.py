"""Landmarks reconstructed from the static trial (rigid fit) and optional landmarks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from musclecontrib.errors import MissingMarkerError
from musclecontrib.io import read_trial
from musclecontrib.pipeline import (
    AnalysisSettings,
    run_kinematics,
    run_static_optimisation,
)
from musclecontrib.reconstruction import reconstruct_segment, rigid_fit
from musclecontrib.results import peaks_bw, static_dataset
from musclecontrib.trial import Trial


def _drop(trial: Trial, labels: tuple[str, ...]) -> Trial:
    keep = [k for k, label in enumerate(trial.marker_labels) if label not in labels]
    return trial.replace(marker_labels=tuple(trial.marker_labels[k] for k in keep), markers_m=trial.markers_m[:, keep])


def test_rigid_fit_recovers_a_known_motion_with_gaps() -> None:
    rng = np.random.default_rng(3)
    reference = rng.normal(scale=0.1, size=(4, 3))
    rotation = Rotation.random(40, random_state=4).as_matrix()
    translation = rng.normal(size=(40, 3))
    moving = np.einsum("nij,kj->nki", rotation, reference) + translation[:, None]
    moving[7, 2] = np.nan  # three points left: still a fit
    moving[9, :2] = np.nan  # two points: no fit
    r, t, rms = rigid_fit(reference, moving)
    good = np.arange(40) != 9
    assert np.allclose(r[good], rotation[good], atol=1e-10)
    assert np.allclose(t[good], translation[good], atol=1e-10)
    assert np.nanmax(rms) < 1e-10
    assert np.isnan(rms[9]) and np.isnan(r[9]).all()
    assert np.allclose(np.linalg.det(r[good]), 1.0)


def test_rigid_fit_residual_is_the_rms_of_the_misfit() -> None:
    reference = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]])
    moving = reference[None].copy()
    moving[0, 0, 2] += 0.004  # one point 4 mm off: the best fit spreads it
    _, _, rms = rigid_fit(reference, moving)
    assert 0.0 < rms[0] < 0.004


def test_collinear_points_give_no_fit() -> None:
    reference = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    _, _, rms = rigid_fit(reference, reference[None])
    assert np.isnan(rms[0])


def test_too_few_points_is_a_clear_error(schreiber_walk: Path, schreiber_static: Path) -> None:
    walk = _drop(read_trial(schreiber_walk), ("R_IAS", "L_IAS"))
    with pytest.raises(MissingMarkerError, match=r"R_IAS, L_IAS.*at least 3 other points.*it has 2"):
        reconstruct_segment(walk, read_trial(schreiber_static), "pelvis", ["R_IAS", "L_IAS"], ["R_IPS", "L_IPS"])


@pytest.fixture(scope="module")
def schreiber_full(schreiber_walk: Path, schreiber_static: Path):
    kin = run_kinematics(read_trial(schreiber_walk), static=read_trial(schreiber_static))
    return kin, run_static_optimisation(kin)


def _peaks(dyn) -> dict[str, float]:
    settings = AnalysisSettings(kinematics=dyn.kinematics.settings)
    return {k: v["value"] for k, v in peaks_bw(static_dataset(dyn, settings)).items()}


def test_iliac_spine_and_trochanter_from_the_static_trial(
    schreiber_walk: Path, schreiber_static: Path, schreiber_full
) -> None:
    """Issue 12: the right ASIS and both trochanters removed from the walking trial and
    reconstructed from the static trial (the pelvis from the other three spines, the
    thigh from the epicondyles and the hip centre). Both ASIS cannot go at once: the
    Schreiber pelvis has only four markers.

    Measured (docs/protocols.md): R_IAS 9.5 mm from the real marker (mean over frames,
    max 23.6), R_FTC 20.1 mm (max 39.1): the skin markers move against each other more
    than the 5 mm the issue hoped for, the trochanter most (fit residuals 1.5 and 3.3 mm
    mean). Peaks: tibiofemoral total +1.3 %, hip contact +1.0 %; 20 QP frames of late
    swing fail at the ankle ligaments' sign bounds (tests/test_qp_infeasibility.py). The
    bounds below are those measurements with a margin, not the issue's targets."""
    removed = ("R_IAS", "R_FTC", "L_FTC")
    kin_full, dyn_full = schreiber_full
    kin = run_kinematics(_drop(read_trial(schreiber_walk), removed), static=read_trial(schreiber_static))
    report = kin.landmarks.summary()["reconstructed_from_static"]
    assert {tuple(r["reconstructed"]) for r in report} == {("R_IAS",), ("R_FTC",)}
    thigh = next(r for r in report if r["segment"] == "thigh")
    assert "hip centre" in thigh["from"] and thigh["frames_without_fit"] == 0
    for fit in kin.landmarks.reconstructed:
        assert fit.residual_m.shape == (kin.trial.n_frames,)
        assert np.nanmean(fit.residual_m) < 0.005
    bounds = {"R_IAS": 0.015, "R_FTC": 0.03}
    for label, bound in bounds.items():
        error = np.linalg.norm(kin.trial.marker(label) - kin_full.trial.marker(label), axis=1)
        assert np.nanmean(error) < bound, (label, np.nanmean(error))
    assert kin.result.converged.all()
    dyn = run_static_optimisation(kin)
    full, rebuilt = _peaks(dyn_full), _peaks(dyn)
    key = "tibiofemoral_total"
    assert abs(rebuilt[key] - full[key]) <= 0.05 * abs(full[key]), (key, full[key], rebuilt[key])


def test_left_iliac_spine_from_the_static_trial(schreiber_walk: Path, schreiber_static: Path, schreiber_full) -> None:
    kin_full, _ = schreiber_full
    kin = run_kinematics(_drop(read_trial(schreiber_walk), ("L_IAS",)), static=read_trial(schreiber_static))
    error = np.linalg.norm(kin.trial.marker("L_IAS") - kin_full.trial.marker("L_IAS"), axis=1)
    assert np.nanmean(error) < 0.015  # measured 9.6 mm


def test_missing_second_metatarsal_runs_and_states_the_substitute(
    schreiber_walk: Path, schreiber_static: Path, schreiber_full
) -> None:
    """Issue 12 acceptance: without FM2 in either trial, the forefoot comes from FM1/FM5."""
    removed = ("R_FM2", "L_FM2")
    kin = run_kinematics(
        _drop(read_trial(schreiber_walk), removed), static=_drop(read_trial(schreiber_static), removed)
    )
    absent = kin.landmarks.summary()["optional_absent"]
    assert [a["label"] for a in absent] == ["R_FM2"]
    assert "first and fifth metatarsal heads" in absent[0]["substitute"]
    assert "R_FM2" not in kin.result.marker_labels
    dyn = run_static_optimisation(kin)
    assert dyn.result.failed_frames.size == 0
    # FM2 is only a tracking marker: the segments are built the same way.
    kin_full, _ = schreiber_full
    assert abs(kin.subject.segment_lengths_m["foot"] - kin_full.subject.segment_lengths_m["foot"]) < 1e-9


def test_a_required_landmark_missing_everywhere_is_named(schreiber_walk: Path, schreiber_static: Path) -> None:
    removed = ("R_FM1",)
    with pytest.raises(MissingMarkerError, match="R_FM1"):
        run_kinematics(_drop(read_trial(schreiber_walk), removed), static=_drop(read_trial(schreiber_static), removed))


def test_cli_states_the_substitute(schreiber_walk: Path, schreiber_static: Path, tmp_path: Path) -> None:
    from click.testing import CliRunner

    from musclecontrib.cli import app

    mapping = tmp_path / "map.csv"
    mapping.write_text("R_FM2,R_FM2_unused\nL_FM2,L_FM2_unused\n", encoding="utf-8")
    result = CliRunner().invoke(
        app, ["kinematics", str(schreiber_walk), "--static", str(schreiber_static), "--marker-map", str(mapping)]
    )
    assert result.exit_code == 0, result.output
    assert "landmarks  R_FM2 absent: the forefoot from the first and fifth metatarsal heads" in result.output


def test_rigid_markers_are_rebuilt_within_the_issue_bounds() -> None:
    """Issue 12's acceptance where skin motion does not forbid it: on the synthetic trial,
    whose markers are rigid on their segments, R_IAS, R_FTC and L_FTC removed from the
    walking trial and rebuilt from a static trial (one of its frames) are within 5 mm of
    the real ones (measured: 0.001 and 0.024 mm mean, 0.234 mm max), and the peaks
    within 5 % (measured: equal to the rounding of summary.json)."""
    from musclecontrib.synthetic import make_walking_trial

    walk = make_walking_trial()
    static = walk.replace(markers_m=walk.markers_m[:1].copy(), plates=(), events=(), emg_v=None, emg_labels=())
    full = run_kinematics(walk, static=static)
    kin = run_kinematics(_drop(walk, ("R_IAS", "R_FTC", "L_FTC")), static=static)
    for label in ("R_IAS", "R_FTC"):
        error = np.linalg.norm(kin.trial.marker(label) - full.trial.marker(label), axis=1)
        assert np.nanmax(error) < 0.005, (label, np.nanmax(error))
    before, after = _peaks(run_static_optimisation(full)), _peaks(run_static_optimisation(kin))
    for key, value in before.items():
        assert abs(after[key] - value) <= 0.05 * abs(value) + 1e-3, (key, value, after[key])


# ---------------------------------------------- markers the protocol does not name (issue 20.2)
_SPINES = ("R_IAS", "L_IAS", "R_IPS", "L_IPS")
_CLUSTER = {
    "PC1": (-0.03, 0.04, 0.04),
    "PC2": (-0.03, 0.04, -0.04),
    "PC3": (-0.05, -0.02, 0.03),
    "PC4": (-0.04, -0.03, -0.035),
}


def _with_pelvis_cluster(trial: Trial, drop_spines: bool, extra: dict[str, np.ndarray] | None = None) -> Trial:
    """PC1..PC4 moving with the pelvis frame of the four spines (as benchmarks/pelvis_cluster.py)."""
    ar, al, pr, pl = (trial.marker(label) for label in _SPINES)
    z = (ar - al) / np.linalg.norm(ar - al, axis=1, keepdims=True)
    x = 0.5 * (ar + al) - 0.5 * (pr + pl)
    x -= np.sum(x * z, axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    rotation = np.stack([x, np.cross(z, x), z], axis=2)
    origin = 0.5 * (pr + pl)
    added = {k: origin + np.einsum("nij,j->ni", rotation, np.asarray(v)) for k, v in _CLUSTER.items()}
    added |= extra or {}
    keep = [k for k, label in enumerate(trial.marker_labels) if not (drop_spines and label in _SPINES)]
    return trial.replace(
        marker_labels=tuple(trial.marker_labels[k] for k in keep) + tuple(added),
        markers_m=np.concatenate([trial.markers_m[:, keep], np.stack(list(added.values()), axis=1)], axis=1),
    )


def test_unnamed_pelvis_cluster_rebuilds_the_spines(schreiber_walk: Path, schreiber_static: Path) -> None:
    """The issue's case: a pelvis cluster whose labels no protocol knows, in both trials,
    and no spine in the walking trial. The cluster is assigned to the pelvis in the
    static trial, found rigid in the walking trial, and rebuilds the four spines; a
    marker that follows the thigh (a copy of the right trochanter, near the pelvis in
    the static trial) is rejected as not rigid with the pelvis and given to the thigh."""
    from musclecontrib.model.marker_set import complete_trial
    from musclecontrib.protocol import load_protocol

    protocol = load_protocol("ior")
    walk, static = read_trial(schreiber_walk), read_trial(schreiber_static)
    # "THX": at the right trochanter, near both the pelvis and the thigh in the static
    # trial, moving with the thigh.
    thx = {"THX": walk.marker("R_FTC").copy()}
    thx_static = {"THX": static.marker("R_FTC").copy()}
    derived = _with_pelvis_cluster(walk, True, thx)
    derived_static = _with_pelvis_cluster(static, False, thx_static)
    from musclecontrib.pipeline import KinematicsSettings, prepare_markers, prepare_static

    settings = KinematicsSettings()
    keep = ("PC1", "PC2", "PC3", "PC4", "THX")
    prepared = prepare_markers(protocol.select(derived, keep), settings)
    prepared_static = prepare_static(protocol.select(derived_static, keep), settings)
    with pytest.raises(MissingMarkerError, match=r"R_IAS, L_IAS, R_IPS, L_IPS"):
        complete_trial(
            prepare_markers(protocol.select(derived), settings),
            prepare_static(protocol.select(derived_static), settings),
            protocol,
            "right",
        )
    completed, report = complete_trial(prepared, prepared_static, protocol, "right")
    by_marker = {c.label: c for c in report.clusters}
    for label in _CLUSTER:
        assert by_marker[label].segment == "pelvis" and by_marker[label].status == "tracks"
        assert by_marker[label].deviation_m < 1e-3  # rigid with the pelvis by construction
    assert by_marker["THX"].segment == "thigh"  # not rigid with the pelvis: moved on
    pelvis = next(r for r in report.reconstructed if r.segment == "pelvis")
    assert set(pelvis.labels) == set(_SPINES) and set(_CLUSTER) <= set(pelvis.points)
    assert np.nanmean(pelvis.residual_m) < 1e-3
    reference = prepare_markers(protocol.select(walk), settings)
    for label in _SPINES:
        error = np.linalg.norm(completed.marker(label) - reference.marker(label), axis=1)
        # the spines' own skin motion relative to their mean pelvis frame, nothing more
        assert np.nanmean(error) < 0.015, (label, np.nanmean(error))
    summary = report.summary()["unnamed_markers"]
    assert {e["marker"]: e["segment"] for e in summary if e["status"] == "tracks"}["PC1"] == "pelvis"


def test_assign_markers_rejects_a_non_rigid_marker() -> None:
    """Unit case: three points of a segment rotating, a fourth marker that slides 5 cm."""
    from musclecontrib.reconstruction import assign_markers

    n = 50
    angle = np.linspace(0, 1.0, n)
    rot = Rotation.from_rotvec(np.column_stack([0 * angle, 0 * angle, angle])).as_matrix()
    local = {"A": [0.1, 0, 0], "B": [0, 0.1, 0], "C": [0, 0, 0.1], "R": [0.05, 0.05, 0.0], "S": [0.0, 0.05, 0.05]}
    walk_m = {k: np.einsum("nij,j->ni", rot, v) for k, v in local.items()}
    walk_m["S"] = walk_m["S"] + np.linspace(0, 0.05, n)[:, None] * [1, 0, 0]
    labels = tuple(local)

    def trial(points: dict[str, np.ndarray], frames: int) -> Trial:
        return Trial(
            source=Path("t"),
            point_rate_hz=100.0,
            marker_labels=labels,
            markers_m=np.stack([np.broadcast_to(points[k], (frames, 3)) for k in labels], axis=1),
            vertical=np.array([0.0, 0.0, 1.0]),
        )

    walk = trial(walk_m, n)
    static = trial({k: np.asarray(v, float) for k, v in local.items()}, 5)
    skeleton = {"shank": [np.asarray(local[k], float) for k in "ABC"], "left shank": [np.array([1.0, 1.0, 1.0])]}
    result = assign_markers(walk, static, ["R", "S"], skeleton, {"shank": ["A", "B", "C"]}, used_segments=("shank",))
    assert (result[0].segment, result[0].status) == ("shank", "tracks") and result[0].deviation_m < 1e-9
    assert (result[1].segment, result[1].status) == (None, "not rigid") and result[1].deviation_m > 0.01
