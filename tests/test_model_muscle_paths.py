"""Compiled lines of action: muscle–tendon lengths and the lever-arm matrix L(Q) (virtual
work, continuity through switches and wrapping, Delp's quadriceps routing)."""

from __future__ import annotations

import time

import numpy as np
import pytest

# helpers of the muscle-geometry tests
from muscle_fixtures import DELP, TLEM, gait_angles

from musclecontrib import synthetic
from musclecontrib.errors import ModelError
from musclecontrib.io import read_trial
from musclecontrib.model.muscles import (
    MusclePaths,
    lever_arms,
    muscle_lengths,
    muscle_paths,
    neutral_pose,
    pose_at_angles,
)
from musclecontrib.model.segments import segment_slice
from musclecontrib.model.subject import SubjectModel, build_subject_model

# the shared fixtures (subject, paths, cycle) of the muscle-geometry tests
pytest_plugins = ["muscle_fixtures"]


@pytest.mark.parametrize("name, n_lines, n_muscles", [("tlem2", 166, 38), ("delp1990", 43, 35)])
def test_shapes_and_counts(paths, cycle, name: str, n_lines: int, n_muscles: int) -> None:
    p = paths[name]
    q, pelvis_q = cycle
    L = lever_arms(q[:5], pelvis_q[:5], p)
    lengths = muscle_lengths(q[:5], pelvis_q[:5], p)
    assert L.shape == (5, 48, n_lines) and lengths.shape == (5, n_lines)
    assert len(p.muscle_names) == n_muscles
    assert np.all((lengths > 0.02) & (lengths < 0.8))
    # a line that only crosses the knee acts on the thigh and shank blocks only
    j = p.line_names.index("biceps_femoris_caput_breve_1" if name == "tlem2" else "bifemsh")
    acting = {
        seg for seg in ("foot", "shank", "patella", "thigh") if np.any(np.abs(L[:, segment_slice(seg), j]) > 1e-12)
    }
    assert acting == {"thigh", "shank"}
    # a pelvis-to-femur line acts on the thigh only (the pelvis block is dropped)
    j = p.line_names.index("gluteus_medius_anterior_1" if name == "tlem2" else "glut_med1")
    acting = {
        seg for seg in ("foot", "shank", "patella", "thigh") if np.any(np.abs(L[:, segment_slice(seg), j]) > 1e-12)
    }
    assert acting == {"thigh"}


def test_pair_formula_for_straight_lines(subject: SubjectModel, paths, cycle) -> None:
    """METHOD.md §5 by hand for a two-point line: L = [N_aᵀe on A; −N_bᵀe on B]."""
    p = paths["tlem2"]
    q, pelvis_q = cycle
    line = TLEM.line("soleus_medialis_1")
    j = p.line_names.index(line.name)
    reg = p.registration
    n_a = reg.to_n(line.points[0].segment, line.points[0].xyz)
    n_b = reg.to_n(line.points[1].segment, line.points[1].xyz)

    def pos(seg: str, n: np.ndarray) -> np.ndarray:
        b = q[:, segment_slice(seg)]
        return b[:, 3:6] + n[0] * b[:, 0:3] + n[1] * (b[:, 3:6] - b[:, 6:9]) + n[2] * b[:, 9:12]

    d = pos("foot", n_b) - pos("shank", n_a)
    e = d / np.linalg.norm(d, axis=1, keepdims=True)
    expected = np.zeros((len(q), 48))
    coef = lambda n: np.array([n[0], 1 + n[1], -n[1], n[2]])  # noqa: E731
    expected[:, segment_slice("shank")] = (coef(n_a)[None, :, None] * e[:, None, :]).reshape(-1, 12)
    expected[:, segment_slice("foot")] = -(coef(n_b)[None, :, None] * e[:, None, :]).reshape(-1, 12)
    state = p.state(q, pelvis_q)
    np.testing.assert_allclose(state.L[:, :, j], expected, atol=1e-12)
    np.testing.assert_allclose(state.lengths[:, j], np.linalg.norm(d, axis=1), atol=1e-12)


def test_point_positions_bit_for_bit_the_dense_product(paths, cycle) -> None:
    """The per-segment products of ``_points`` (in column chunks, a one-point segment
    padded) give, bit for bit, the rows of the dense (points × 5·4) @ (5·4 × 3)
    product per frame that they replace."""
    from dataclasses import replace

    from musclecontrib.model.angles import _blocks

    q, pelvis_q = cycle
    q_long, pelvis_long = np.tile(q, (7, 1)), np.tile(pelvis_q, (7, 1))  # 707 frames: several chunks
    for name, p in paths.items():
        fixed = np.setdiff1d(np.arange(p._pt_seg.size), [mp.index for mp in p._moving])
        full = np.zeros((p._pt_seg.size, 5, 4))
        full[np.arange(p._pt_seg.size), p._pt_seg] = p._pt_coef
        # the same points with the first segment's first point in a group of its own
        seg, index, coefficients = p._ends["seg_points"][0]
        split = (seg, index[:1], coefficients[:1]), (seg, index[1:], coefficients[1:])
        one_point = replace(p, _ends=p._ends | {"seg_points": split + p._ends["seg_points"][1:]})
        for qq, pp in ((q[:1], pelvis_q[:1]), (q[:2], pelvis_q[:2]), (q_long, pelvis_long)):
            blocks = _blocks(qq, pp)
            expected = np.matmul(full.reshape(full.shape[0], -1), blocks.reshape(len(qq), -1, 3)).transpose(1, 0, 2)
            for compiled in (p, one_point):
                r = compiled._points(qq, pp)["r"]
                assert r.shape == (p._pt_seg.size, len(qq), 3)
                assert np.array_equal(r[fixed], expected[fixed]), name


@pytest.mark.parametrize("name", ["tlem2", "delp1990"])
def test_lever_arms_do_not_depend_on_the_frames_evaluated_together(paths, cycle, name: str) -> None:
    """L and the lengths of a frame are bit for bit the same whether it is evaluated
    alone or with others (the analysis goes chunk by chunk). Not so, by 1e-16, with
    Delp's moving points (``quadriceps="tibia"``): their splines' (n, 3) @ (3, 3)
    product is summed differently for one frame."""
    p = paths[name]
    q, pelvis_q = cycle
    together = p.state(q, pelvis_q)
    for k in (0, 37, 100):
        alone = p.state(q[k : k + 1], pelvis_q[k : k + 1])
        assert alone.L is not None and together.L is not None
        assert np.array_equal(alone.L[0], together.L[k])
        assert np.array_equal(alone.lengths[0], together.lengths[k])
        assert np.array_equal(alone.wrapped[0], together.wrapped[k])


def test_tangent_point_coordinates_from_the_inverse_basis_equal_the_solves(paths, cycle) -> None:
    """The segment basis' inverse (adjugate over determinant) gives the tangent points'
    n-coordinates of the per-point LU solves it replaced, to rounding."""
    from musclecontrib.model.angles import _blocks
    from musclecontrib.model.muscles.paths import _inverse_basis

    q, pelvis_q = cycle
    block = _blocks(q, pelvis_q)[:, 3]  # thigh, (n, 4, 3)
    basis = np.stack([block[:, 0], block[:, 1] - block[:, 2], block[:, 3]], axis=-1)
    x = np.random.default_rng(2).normal(scale=0.1, size=(len(q), 3))
    solved = np.linalg.solve(basis, x[..., None])[..., 0]
    inverse = _inverse_basis(block)  # (3, 3, n)
    from_inverse = np.einsum("ijn,nj->ni", inverse, x)
    np.testing.assert_allclose(from_inverse, solved, rtol=1e-12, atol=1e-14)
    state = paths["tlem2"].state(q[:3], pelvis_q[:3])
    assert state.L is not None and np.all(np.isfinite(state.L))


def project(model, q: np.ndarray, pelvis_q: np.ndarray) -> np.ndarray:
    for _ in range(30):
        phi = model.phi(q, pelvis_q)
        if np.max(np.abs(phi)) < 1e-14:
            break
        q = q - np.linalg.lstsq(model.jacobian(q, pelvis_q), phi, rcond=None)[0]
    return q


def _consistency(p: MusclePaths, q: np.ndarray, pelvis_q: np.ndarray, seed: int) -> float:
    """Largest relative error between (L f)·dQ and −f·dℓ along constrained motions."""
    model = p.model
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(len(q)):
        q0 = project(model, q[k].copy(), pelvis_q[k])
        jac = model.jacobian(q0, pelvis_q[k])
        null = np.linalg.svd(jac)[2][jac.shape[0] :].T  # Z, K·Z = 0
        dq = null @ rng.normal(size=null.shape[1])
        dq /= np.linalg.norm(dq)
        force = rng.uniform(0.0, 1000.0, p.n_lines)
        eps = 1e-6
        q_plus = project(model, q0 + eps * dq, pelvis_q[k])
        q_minus = project(model, q0 - eps * dq, pelvis_q[k])
        dl = (
            p.state(q_plus, pelvis_q[k], lever_arms=False).lengths[0]
            - p.state(q_minus, pelvis_q[k], lever_arms=False).lengths[0]
        )
        work_length = -force @ dl
        L = p.state(q0, pelvis_q[k]).L[0]
        work_lever = (L @ force) @ (q_plus - q_minus)
        worst = max(worst, abs(work_lever - work_length) / (np.abs(force) @ np.abs(dl) + 1e-12))
        per_line = np.abs(-(L.T @ (q_plus - q_minus)) - dl) / (2 * eps)
        assert per_line.max() < 1e-7
    return worst


@pytest.mark.parametrize("name", ["tlem2", "delp1990", "delp1990-tibia"])
def test_virtual_work_of_lever_arms_along_constrained_motions(paths, cycle, name: str) -> None:
    q, pelvis_q = cycle
    frames = np.arange(0, 101, 12)
    assert _consistency(paths[name], q[frames], pelvis_q[frames], seed=3) < 1e-7


def test_virtual_work_inside_the_switching_bands(subject: SubjectModel, paths) -> None:
    """Knee angles where Delp's conditional points fade in or out (19°, 25°, 32°, 45°),
    where the blending and the moving points add ∂ℓ/∂θ·∂θ/∂Q to the pair formula."""
    knee = np.radians([17.5, 19.0, 20.0, 25.0, 31.0, 32.0, 45.0, 47.0])
    q, pelvis_q = pose_at_angles(subject.model, {"knee_flexion": knee, "hip_flexion": 0.3, "ankle_dorsiflexion": -0.1})
    for name in ("delp1990", "delp1990-tibia"):
        assert _consistency(paths[name], q, pelvis_q, seed=5) < 1e-7


def test_schreiber_kinematics_frames(schreiber_walk, schreiber_static) -> None:
    """Real configurations (a few frames solved by the kinematics)."""
    from musclecontrib.kinematics import initial_q, solve_kinematics

    subject, frames = build_subject_model(read_trial(schreiber_walk), static=read_trial(schreiber_static))
    model = subject.model
    pick = np.arange(150, 380, 40)
    seg = {k: v[pick] for k, v in frames.segment_q.items()}
    ok = np.all(np.isfinite(np.concatenate(list(seg.values()), axis=1)), axis=1)
    pick, seg = pick[ok], {k: v[ok] for k, v in seg.items()}
    q0 = initial_q(model, seg["foot"], seg["shank"], seg["thigh"])
    result = solve_kinematics(model, frames.markers_m[pick], seg["pelvis"], q0)
    for geometry in (TLEM, DELP):
        p = muscle_paths(subject, geometry)
        assert _consistency(p, result.q, seg["pelvis"], seed=7) < 1e-7


def _refinement_ratio(p: MusclePaths, coarse: tuple, fine: tuple) -> np.ndarray:
    """Per line: largest frame-to-frame change of L with twice the sampling over the
    largest change with the coarse one. About 0.5 for a continuous L, about 1 when L
    jumps (a jump does not shrink with the step); NaN for lines that do not move."""
    steps = [np.linalg.norm(np.diff(p.state(*c).L, axis=0), axis=1).max(axis=0) for c in (coarse, fine)]
    moving = steps[0] > 1e-9
    return np.where(moving, steps[1] / np.where(moving, steps[0], 1.0), np.nan)


def test_lever_arms_continuous_through_delp_switching_angles(subject: SubjectModel, paths) -> None:
    model = subject.model
    sweeps = [
        pose_at_angles(model, {"knee_flexion": np.radians(np.linspace(0.0, 70.0, n)), "hip_flexion": 0.35})
        for n in (141, 281)
    ]  # 0.5° and 0.25°
    for name in ("delp1990", "delp1990-tibia"):
        ratio = _refinement_ratio(paths[name], *sweeps)
        assert np.nanmax(ratio) < 0.7, (name, paths[name].line_names[int(np.nanargmax(ratio))])
        # and the change per 0.25° stays a small part of the range of L
        L = paths[name].state(*sweeps[1]).L
        step = np.linalg.norm(np.diff(L, axis=0), axis=1).max(axis=0)
        spread = np.linalg.norm(L - L.mean(axis=0), axis=1).max(axis=0)
        assert np.all(step <= 0.05 * spread + 1e-9), name
    # the same sweeps with (almost) unsmoothed switches show the jumps the test detects
    sharp = muscle_paths(subject, DELP, switch_band_deg=0.01)
    ratio = _refinement_ratio(sharp, *sweeps)
    jumped = {sharp.line_names[j] for j in np.flatnonzero(ratio > 0.9)}
    assert {"semimem", "semiten", "grac", "med_gas", "lat_gas", "vas_med", "vas_lat"} <= jumped


def test_lever_arms_continuous_along_the_gait_cycle(subject: SubjectModel, paths, cycle) -> None:
    fine = pose_at_angles(subject.model, gait_angles(np.linspace(0.0, 1.0, 201)))
    for name, p in paths.items():
        ratio = _refinement_ratio(p, cycle, fine)
        assert np.nanmax(ratio) < 0.7, (name, p.line_names[int(np.nanargmax(ratio))])


def test_tlem_wrapping_is_used_and_continuous_over_hip_and_knee_sweeps(subject: SubjectModel, paths) -> None:
    p = paths["tlem2"]
    hip = np.radians(np.arange(-25.0, 50.01, 0.5))
    q, pelvis_q = pose_at_angles(subject.model, {"hip_flexion": hip, "knee_flexion": 0.3})
    state = p.state(q, pelvis_q)
    for muscle in ("psoas_major", "iliacus", "gluteus_maximus"):
        lines = [j for j, line in enumerate(TLEM.lines) if line.muscle == muscle]
        assert np.any(state.wrapped[:, lines] > 0), muscle
    assert np.any(state.reduced_radius > 0)  # the psoas via point nears its cylinder in extension
    coarse = pose_at_angles(subject.model, {"hip_flexion": hip[::2], "knee_flexion": 0.3})
    assert np.nanmax(_refinement_ratio(p, coarse, (q, pelvis_q))) < 0.7
    knee = np.radians(np.arange(0.0, 90.01, 0.5))
    q, pelvis_q = pose_at_angles(subject.model, {"knee_flexion": knee})
    state = p.state(q, pelvis_q)
    lines = [j for j, line in enumerate(TLEM.lines) if line.muscle.startswith("vastus")]
    assert np.any(state.wrapped[:, lines] > 0) and np.any(state.wrapped[:, lines] == 0)
    coarse = pose_at_angles(subject.model, {"knee_flexion": knee[::2]})
    assert np.nanmax(_refinement_ratio(p, coarse, (q, pelvis_q))) < 0.7


def test_delp_quadriceps_rerouted_to_the_patella(subject: SubjectModel, paths, cycle) -> None:
    q, pelvis_q = cycle
    # below the vasti's switching bands (69° ± 10°), where the blended conditional
    # points act through the knee angle on the thigh and shank
    below = np.radians(synthetic.joint_angles_deg(np.linspace(0.0, 1.0, 101))["knee_flexion"]) < np.radians(55)
    q, pelvis_q = q[below], pelvis_q[below]
    for name, on, off in (("delp1990", "patella", "shank"), ("delp1990-tibia", "shank", "patella")):
        L = paths[name].state(q, pelvis_q).L
        for quad in ("rect_fem", "vas_med", "vas_int", "vas_lat"):
            j = DELP.line_names.index(quad)
            assert np.abs(L[:, segment_slice(on), j]).max() > 0.1
            assert np.abs(L[:, segment_slice(off), j]).max() == 0.0
    # at the reference pose the patellar insertion is Delp's insertion at full extension
    q0, p0 = neutral_pose(subject.model)
    tibia = muscle_lengths(q0[None], p0[None], paths["delp1990-tibia"])
    patella = muscle_lengths(q0[None], p0[None], paths["delp1990"])
    for quad in ("rect_fem", "vas_med", "vas_int", "vas_lat"):
        j = DELP.line_names.index(quad)
        assert patella[0, j] == pytest.approx(tibia[0, j], abs=1e-9)


def test_timing_and_errors(subject: SubjectModel, paths, cycle) -> None:
    q, pelvis_q = cycle
    q100 = np.concatenate([q, q[:1]])[:100]
    p100 = np.concatenate([pelvis_q, pelvis_q[:1]])[:100]
    paths["tlem2"].state(q100, p100)
    start = time.perf_counter()
    paths["tlem2"].state(q100, p100)
    assert time.perf_counter() - start < 1.0  # ~0.03 s measured
    with pytest.raises(ModelError, match="shape"):
        lever_arms(q[:, :40], pelvis_q, paths["tlem2"])
    bad = q[:3].copy()
    bad[1, 5] = np.nan
    with pytest.raises(ModelError, match="frames \\[1\\]"):
        lever_arms(bad, pelvis_q[:3], paths["tlem2"])
    with pytest.raises(ModelError, match="switch_band_deg"):
        muscle_paths(subject, DELP, switch_band_deg=0.0)
