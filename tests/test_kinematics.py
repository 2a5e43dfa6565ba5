"""Multibody kinematics optimisation and generalised velocities."""

from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.io
from model_fixtures import HIP_N, MARKERS, SEGMENTS, D  # noqa: E402

from musclecontrib.errors import ConvergenceError, MissingMarkerError, MuscleContribError
from musclecontrib.kinematics import (
    derivatives,
    initial_patella_q,
    initial_q,
    project_to_constraints,
    reference_q,
    solve_kinematics,
)
from musclecontrib.model.joints import (
    LowerLimbModel,
    joint_alignment_from_q,
    universal_ankle_angle_from_q,
)
from musclecontrib.model.segments import (
    SegmentGeometry,
    mean_n_from_positions,
    q_from_frame,
    segment_slice,
)


def rot_z(angle: np.ndarray) -> np.ndarray:
    angle = np.atleast_1d(angle)
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((len(angle), 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def synthetic_motion(model: LowerLimbModel, n: int = 60, rate_hz: float = 100.0):
    """An assembled trajectory: moving pelvis, hip 0→30°, knee 0→60° flexion, ankle ±10°."""
    t = np.arange(n) / rate_hz
    phase = 2 * np.pi * t / (n / rate_hz)
    pelvis_origin = np.column_stack([0.8 * t, 0.9 + 0.01 * np.sin(phase), 0.05 + 0.0 * t])
    pelvis_rot = rot_z(0.1 * np.sin(phase)) @ rot_y(0.05)
    pelvis = q_from_frame(pelvis_origin, pelvis_rot, model.segments["pelvis"])
    hip = D(15) * (1 - np.cos(phase))
    knee = D(30) * (1 - np.cos(phase))
    ankle = D(10) * np.sin(phase)
    thigh_rot = pelvis_rot @ rot_z(hip)
    q = reference_q(model, model.hip_centre(pelvis), thigh_rot)
    thigh = q[:, segment_slice("thigh")]
    shank_rot = thigh_rot @ rot_z(-knee) @ model.alignment["knee"]
    shank = q_from_frame(thigh[:, 6:9], shank_rot, model.segments["shank"])
    foot = q_from_frame(shank[:, 6:9], shank_rot @ rot_z(ankle), model.segments["foot"])
    q = initial_q(model, foot, shank, thigh)
    q, ok = project_to_constraints(model, q, pelvis)
    assert ok.all()
    return q, pelvis


@pytest.fixture(scope="module")
def model() -> LowerLimbModel:
    return LowerLimbModel.build(SEGMENTS, HIP_N, MARKERS)


@pytest.fixture(scope="module")
def motion(model):
    return synthetic_motion(model)


def test_synthetic_truth_is_recovered_exactly_without_noise(model, motion) -> None:
    q_true, pelvis = motion
    markers = model.marker_positions(q_true, pelvis)
    rng = np.random.default_rng(0)
    q0 = q_true + rng.normal(scale=0.005, size=q_true.shape)  # 5 mm / 0.005 noisy start
    res = solve_kinematics(model, markers, pelvis, q0)
    assert res.converged.all()
    assert res.constraint_residual.max() < 1e-8
    assert np.abs(res.q - q_true).max() < 1e-7
    assert res.marker_residual_m.max() < 1e-7
    assert res.kkt_norm.max() < 1e-10
    res.require_converged("synthetic")  # no error


def test_frame_blocks_and_a_far_origin_do_not_change_the_solution(model, motion, monkeypatch) -> None:
    """solve_kinematics in blocks of frames gives the one-block result (each frame's
    Newton iterations are its own; BLAS rounds the stacked constraint products by block,
    so to rounding), and a trial far from the lab's origin (a long treadmill-like walk)
    converges to the same solution shifted: each frame is solved about its pelvis origin."""
    import musclecontrib.kinematics as kinematics

    q_true, pelvis = motion
    markers = model.marker_positions(q_true, pelvis)
    rng = np.random.default_rng(3)
    noisy = markers + rng.normal(scale=0.002, size=markers.shape)
    q0 = q_true + rng.normal(scale=0.005, size=q_true.shape)
    whole = solve_kinematics(model, noisy, pelvis, q0)
    monkeypatch.setattr(kinematics, "KINEMATICS_BLOCK_FRAMES", 7)
    blocks = solve_kinematics(model, noisy, pelvis, q0)
    assert np.array_equal(whole.converged, blocks.converged)
    assert np.abs(whole.q - blocks.q).max() < 1e-9
    assert np.abs(whole.marker_residual_m - blocks.marker_residual_m).max() < 1e-9
    # 400 m along the walkway: every point moves, unit vectors do not
    shift = np.array([400.0, 0.0, 0.0])
    points = np.concatenate([np.arange(k + 3, k + 9) for k in range(0, q_true.shape[1], 12)])
    moved_q0, moved_pelvis = q0.copy(), pelvis.copy()
    moved_q0[:, points] += np.tile(shift, points.size // 3)
    moved_pelvis[:, 3:9] += np.tile(shift, 2)
    far = solve_kinematics(model, noisy + shift, moved_pelvis, moved_q0)
    assert far.converged.all() and whole.converged.all()
    back = far.q.copy()
    back[:, points] -= np.tile(shift, points.size // 3)
    assert np.abs(back - whole.q).max() < 1e-9
    assert np.allclose(far.marker_residual_m, whole.marker_residual_m, atol=1e-9)


def chain_start(model: LowerLimbModel, q_true: np.ndarray, degrees: float, rng) -> np.ndarray:
    """A marker-built-like start: each segment turned by ``degrees`` about a random axis
    through its proximal joint centre, joint centres shared (spherical-joint chain)."""
    n = len(q_true)
    origin = q_true[:, 36 + 3 : 36 + 6]
    built = {}
    for seg in ("thigh", "shank", "foot"):
        axis = rng.normal(size=(n, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        k = np.zeros((n, 3, 3))
        k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
        k -= np.swapaxes(k, 1, 2)
        a = np.radians(degrees)
        rot = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
        built[seg] = q_from_frame(origin, rot @ model.scs_axes(q_true, seg), model.segments[seg])
        origin = built[seg][:, 6:9]
    return initial_q(model, built["foot"], built["shank"], built["thigh"])


@pytest.mark.parametrize("degrees", [5.0, 15.0])
def test_noisy_markers_converge_close_to_the_truth(model, motion, degrees: float) -> None:
    q_true, pelvis = motion
    rng = np.random.default_rng(1)
    markers = model.marker_positions(q_true, pelvis) + rng.normal(scale=0.002, size=(len(q_true), 13, 3))
    labels = model.marker_labels
    as_dict = {lab: markers[:, j] for j, lab in enumerate(labels)}
    as_dict["TT"][5] = np.nan  # a missing sample only drops from its frame
    res = solve_kinematics(model, as_dict, pelvis, chain_start(model, q_true, degrees, rng))
    assert res.converged.all()
    assert res.constraint_residual.max() < 1e-8
    # the same minimum as from the truth, and close to the truth
    from_truth = solve_kinematics(model, as_dict, pelvis, q_true)
    assert np.abs(res.q - from_truth.q).max() < 1e-8
    err = np.abs(res.q - q_true)
    assert err.max() < 0.05
    assert np.sqrt(np.mean(err**2)) < 0.005
    assert np.isnan(res.marker_residual_m[5, labels.index("TT")])
    rms = res.marker_rms_m
    assert np.all(rms < 0.005) and np.all(rms > 0.001)  # 2 mm per axis: ≈ 3 mm in 3D


def test_gross_marker_errors_show_as_large_residuals(model, motion) -> None:
    q_true, pelvis = motion
    markers = model.marker_positions(q_true, pelvis)
    labels = model.marker_labels
    swapped = markers.copy()
    i, j = labels.index("LE"), labels.index("LM")  # knee and ankle markers swapped
    swapped[20:30, [i, j]] = swapped[20:30, [j, i]]
    res = solve_kinematics(model, swapped, pelvis, q_true)
    assert res.constraint_residual[res.converged].max() < 1e-8
    bad = res.marker_residual_m[20:30].max(axis=1)
    good = res.marker_residual_m[np.r_[0:20, 30:60]].max(axis=1)
    assert np.all(bad > 0.05)  # several cm: visible, never silent
    assert good.max() < 1e-7


def test_frames_that_cannot_be_solved_are_reported(model, motion) -> None:
    q_true, pelvis = motion
    markers = model.marker_positions(q_true, pelvis)
    labels = model.marker_labels
    markers[7, [labels.index(x) for x in ("CAL", "MH1", "MH5")]] = np.nan  # foot undetermined
    q0 = q_true.copy()
    q0[9] = np.nan  # no start
    res = solve_kinematics(model, markers, pelvis, q0, max_iter=20)
    assert not res.converged[9] and np.all(np.isnan(res.q[9]))
    assert not res.converged[7]
    assert res.converged[np.r_[0:7, 8, 10:60]].all()
    assert set(res.failed_frames.tolist()) == {7, 9}
    with pytest.raises(ConvergenceError, match="7, 9"):
        res.require_converged("trial.c3d")


def test_frames_not_iterated_report_their_start_residual(model, motion) -> None:
    """A warm start without finite multipliers is not iterated; its KKT residual is
    that of its start with λ = 0 (computed once, after the iterations)."""
    q_true, pelvis = motion
    markers = model.marker_positions(q_true, pelvis)
    rng = np.random.default_rng(5)
    q0 = q_true[:6] + 1e-3 * rng.standard_normal((6, q_true.shape[1]))
    lam0 = np.zeros((6, model.constraints.n_rows))
    lam0[2] = np.nan
    res = solve_kinematics(model, markers[:6], pelvis[:6], q0, lam0=lam0)
    assert not res.converged[2] and res.iterations[2] == 0
    assert res.converged[[0, 1, 3, 4, 5]].all()
    np.testing.assert_allclose(res.q[2], q0[2], rtol=0, atol=1e-15)  # (the origin shift and back)
    phi = model.constraints.phi(q0[2], pelvis[2])
    a_q = model.marker_matrices[:, :, : q_true.shape[1]]
    grad = np.einsum("kdi,kd->i", a_q, model.marker_positions(q0[2:3], pelvis[2:3])[0] - markers[2])
    np.testing.assert_allclose(res.constraint_residual[2], np.abs(phi).max(), rtol=1e-9)
    np.testing.assert_allclose(res.kkt_norm[2], np.linalg.norm(np.concatenate([grad, phi])), rtol=1e-9)


def test_missing_marker_label_is_an_error(model, motion) -> None:
    q_true, pelvis = motion
    markers = {lab: np.zeros((len(q_true), 3)) for lab in model.marker_labels if lab != "GT"}
    with pytest.raises(MissingMarkerError, match="GT"):
        solve_kinematics(model, markers, pelvis, q_true)


def test_initial_patella_satisfies_the_patellofemoral_rows(model, motion) -> None:
    q_true, pelvis = motion
    patella = initial_patella_q(model, q_true[:, segment_slice("thigh")], q_true[:, segment_slice("shank")])
    assert np.allclose(patella, q_true[:, segment_slice("patella")], atol=1e-9)
    # the patella sits in front of the femur
    x_thigh = model.scs_axes(q_true, "thigh")[:, :, 0]
    ahead = np.sum((patella[:, 3:6] - q_true[:, 36 + 6 : 36 + 9]) * x_thigh, axis=1)
    assert np.all(ahead > 0.02)


def test_derivatives_and_projection(model, motion) -> None:
    q_true, pelvis = motion
    rate = 100.0
    qd_raw, qdd_raw = derivatives(q_true, rate, cutoff_hz=None)
    assert np.allclose(qd_raw, np.gradient(q_true, 0.01, axis=0))
    qd, qdd = derivatives(q_true, rate, project=True, model=model, pelvis_q=pelvis, cutoff_hz=20.0)
    cons = model.constraints
    pd, pdd = derivatives(pelvis, rate, cutoff_hz=20.0)
    vel = np.einsum("nki,ni->nk", cons.jacobian(q_true, pelvis), qd) + np.einsum(
        "nki,ni->nk", cons.jacobian_prescribed(q_true, pelvis), pd
    )
    acc = (
        np.einsum("nki,ni->nk", cons.jacobian(q_true, pelvis), qdd)
        + np.einsum("nki,ni->nk", cons.jacobian_prescribed(q_true, pelvis), pdd)
        + cons.velocity_product(qd, pd)
    )
    assert np.abs(vel).max() < 1e-10 and np.abs(acc).max() < 1e-8
    # unprojected filtered velocities violate the constraints more than projected ones
    qd_f, _ = derivatives(q_true, rate, cutoff_hz=20.0)
    vel_f = np.einsum("nki,ni->nk", cons.jacobian(q_true, pelvis), qd_f) + np.einsum(
        "nki,ni->nk", cons.jacobian_prescribed(q_true, pelvis), pd
    )
    assert np.abs(vel_f).max() > 1e3 * np.abs(vel).max()
    # the projection is a small correction in the interior
    assert np.abs(qd - qd_f)[5:-5].max() < 0.05 * np.abs(qd_f).max()


# ---------------------------------------------------------------- gait2.mat
def _gait2(path):
    mat = scipy.io.loadmat(path, struct_as_record=False)
    seg = mat["Segment"][0]
    names = {1: "foot", 2: "shank", 3: "thigh", 4: "pelvis"}
    q = {names[k]: seg[k].Q[:, 0, :].T for k in names}
    rm = {names[k]: np.transpose(seg[k].rM, (2, 1, 0)) for k in names}
    return q, rm


@pytest.mark.parametrize("ankle", ["parallel", "universal"])
def test_mko_on_the_authors_gait_cycle(moissenet_gait, ankle: str) -> None:
    q, rm = _gait2(moissenet_gait)
    geometry = {s: SegmentGeometry.from_q(q[s], name=s) for s in q}
    hip_n = mean_n_from_positions(q["pelvis"], q["thigh"][:, 3:6], label="hip centre")
    markers, measured = {}, {}
    for s in ("foot", "shank", "thigh", "pelvis"):
        markers[s] = []
        for j in range(rm[s].shape[1]):
            label = f"{s}{j + 1}"
            markers[s].append((label, mean_n_from_positions(q[s], rm[s][:, j], label=label)))
            measured[label] = rm[s][:, j]
    rms = {}
    for aligned in (False, True):
        alignment = (
            {"knee": joint_alignment_from_q(q["thigh"], geometry["thigh"], q["shank"], geometry["shank"])}
            if aligned
            else None
        )
        model = LowerLimbModel.build(
            geometry,
            hip_n,
            markers,
            ankle=ankle,
            alignment=alignment,
            universal_ankle_angle_rad=universal_ankle_angle_from_q(q["shank"], q["foot"]),
        )
        q0 = initial_q(model, q["foot"], q["shank"], q["thigh"])
        start = time.perf_counter()
        res = solve_kinematics(model, measured, q["pelvis"], q0)
        elapsed = time.perf_counter() - start
        assert res.converged.all() and len(res.q) == 103
        assert res.constraint_residual.max() < 1e-8
        dynamic = [i for i, lab in enumerate(model.marker_labels) if not lab.startswith("pelvis")]
        rms[aligned] = float(np.sqrt(np.mean(res.marker_residual_m[:, dynamic] ** 2)))
        assert elapsed < 10.0
        k = model.jacobian(res.q, q["pelvis"])
        assert set(np.linalg.matrix_rank(k).tolist()) == {48 - model.dof}
    # measured (this machine): ≈ 18.5 mm (parallel) / 21.6 mm (universal) without alignment,
    # ≈ 11 mm with the knee alignment (tibial torsion of the marker-based shank SCS)
    assert rms[True] < 0.015 and rms[False] < 0.025
    assert rms[True] < rms[False]


def test_restarts_recover_a_frame_started_badly() -> None:
    """A frame whose start is far off is solved again from its converged neighbour."""
    from musclecontrib.kinematics import initial_q, solve_kinematics, solve_kinematics_with_restarts
    from musclecontrib.model.subject import build_subject_model
    from musclecontrib.synthetic import make_walking_trial

    subject, frames = build_subject_model(make_walking_trial())
    model = subject.model
    sl = slice(100, 130)
    q0 = initial_q(model, frames.segment_q["foot"][sl], frames.segment_q["shank"][sl], frames.segment_q["thigh"][sl])
    q0[7] = q0[7][::-1]  # a nonsensical start in one frame
    plain = solve_kinematics(model, frames.markers_m[sl], frames.segment_q["pelvis"][sl], q0, max_iter=15)
    restarted = solve_kinematics_with_restarts(
        model, frames.markers_m[sl], frames.segment_q["pelvis"][sl], q0, max_iter=15
    )
    assert not plain.converged[7]
    assert restarted.converged.all()
    np.testing.assert_array_equal(restarted.q[plain.converged], plain.q[plain.converged])


def test_derivatives_skip_frames_without_coordinates() -> None:
    """Frames whose Q is missing (markers absent at the trial's start or end) stay NaN;
    each finite run is differentiated on its own, exactly as if cut out."""
    t = np.arange(200) / 100.0
    q = np.column_stack([np.sin(2 * np.pi * 0.9 * t + k) for k in range(48)])
    q[:3] = np.nan
    q[-2:] = np.nan
    qd, qdd = derivatives(q, 100.0)
    alone_d, alone_dd = derivatives(q[3:-2], 100.0)
    assert np.all(np.isnan(qd[:3])) and np.all(np.isnan(qdd[-2:]))
    np.testing.assert_array_equal(qd[3:-2], alone_d)
    np.testing.assert_array_equal(qdd[3:-2], alone_dd)
    with pytest.raises(MuscleContribError):
        derivatives(np.full((10, 48), np.nan), 100.0)


def test_continuation_finds_the_same_solution_in_fewer_iterations() -> None:
    """Warm starts from solved neighbours (coarse to fine) give the same KKT point as
    the marker-built start on every frame, with fewer Newton iterations; a frame whose
    marker-built start is not finite stays failed exactly as in the plain solve."""
    from musclecontrib.kinematics import initial_q, solve_kinematics, solve_kinematics_continuation
    from musclecontrib.model.subject import build_subject_model
    from musclecontrib.synthetic import make_walking_trial

    subject, frames = build_subject_model(make_walking_trial())
    model = subject.model
    sl = slice(40, 140)
    q0 = initial_q(model, frames.segment_q["foot"][sl], frames.segment_q["shank"][sl], frames.segment_q["thigh"][sl])
    q0[33] = np.nan  # no marker-built start in one frame
    markers, pelvis = frames.markers_m[sl], frames.segment_q["pelvis"][sl]
    plain = solve_kinematics(model, markers, pelvis, q0)
    warm = solve_kinematics_continuation(model, markers, pelvis, q0, stride=8)
    np.testing.assert_array_equal(warm.converged, plain.converged)
    assert not warm.converged[33] and warm.converged.sum() == 99
    ok = plain.converged
    np.testing.assert_allclose(warm.q[ok], plain.q[ok], atol=1e-8)
    np.testing.assert_allclose(warm.multipliers[ok], plain.multipliers[ok], atol=1e-6 * np.abs(plain.multipliers).max())
    assert (warm.kkt_norm[ok] < 1e-10).all()
    assert warm.iterations.sum() < 0.6 * plain.iterations.sum()
    with pytest.raises(MuscleContribError):
        solve_kinematics_continuation(model, markers, pelvis, q0, stride=3)


@pytest.mark.parametrize("trial", ["gait2", "schreiber"])
def test_pipeline_kinematics_equal_the_plain_solve_on_real_trials(trial, request) -> None:
    """On the reference trials the pipeline's MKO (continuation) gives the plain
    solve's Q on every frame to the solver tolerance, and the same converged frames."""
    from musclecontrib.io import read_trial
    from musclecontrib.kinematics import initial_q, solve_kinematics_with_restarts
    from musclecontrib.pipeline import KinematicsSettings, run_kinematics
    from musclecontrib.pipeline_preparation import _prepare

    if trial == "gait2":
        walk, static = read_trial(request.getfixturevalue("moissenet_gait")), None
    else:
        walk = read_trial(request.getfixturevalue("schreiber_walk"))
        static = read_trial(request.getfixturevalue("schreiber_static"))
    kin = run_kinematics(walk, static=static)
    _trial, subject, frames, _cycles, _spikes, _landmarks, _window = _prepare(walk, static, KinematicsSettings())
    seg = frames.segment_q
    q0 = initial_q(subject.model, seg["foot"], seg["shank"], seg["thigh"])
    plain = solve_kinematics_with_restarts(subject.model, frames.markers_m, seg["pelvis"], q0, continuation=False)
    np.testing.assert_array_equal(kin.result.converged, plain.converged)
    assert kin.result.converged.all()
    np.testing.assert_allclose(kin.result.q, plain.q, atol=1e-8)
    assert kin.result.iterations.sum() < 0.6 * plain.iterations.sum()
