"""Muscle–tendon lengths, lever-arm matrix L(Q), wrapping and moment arms."""

from __future__ import annotations

import io
import json
import time

import numpy as np
import pytest

from musclecontrib import synthetic
from musclecontrib.errors import ModelError
from musclecontrib.io import read_trial
from musclecontrib.joint_angles import joint_angles_deg
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.muscles import (
    MusclePaths,
    constrained_motion,
    joint_angle_jacobian,
    lever_arms,
    model_angles,
    moment_arms,
    muscle_lengths,
    muscle_paths,
    neutral_pose,
    patellar_tendon_moment_arm,
    pose_at_angles,
)
from musclecontrib.model.registration import source_origin_in
from musclecontrib.model.segments import scs_axes, segment_slice
from musclecontrib.model.subject import SubjectModel, build_subject_model, build_subject_model_from_toolbox
from musclecontrib.model.wrapping import wrap_cylinder
from musclecontrib.report import geometry_summary, plot_moment_arms

TLEM = load_geometry("tlem2")
DELP = load_geometry("delp1990")


@pytest.fixture(scope="module")
def subject() -> SubjectModel:
    return build_subject_model(synthetic.make_walking_trial(cycles=1))[0]


@pytest.fixture(scope="module")
def paths(subject: SubjectModel) -> dict[str, MusclePaths]:
    return {
        "tlem2": muscle_paths(subject, TLEM),
        "delp1990": muscle_paths(subject, DELP),
        "delp1990-tibia": muscle_paths(subject, DELP, quadriceps="tibia"),
    }


def gait_angles(phase: np.ndarray) -> dict[str, np.ndarray]:
    """Joint angles (rad) of a gait-like cycle, from the synthetic trial's curves."""
    deg = synthetic.joint_angles_deg(phase)
    return {
        "hip_flexion": np.radians(deg["hip_flexion"]),
        "hip_adduction": np.radians(4.0 * np.sin(2 * np.pi * phase)),
        "hip_internal_rotation": np.radians(5.0 * np.cos(2 * np.pi * phase)),
        "knee_flexion": np.radians(deg["knee_flexion"]),
        "ankle_dorsiflexion": np.radians(deg["ankle_dorsiflexion"]),
    }


@pytest.fixture(scope="module")
def cycle(subject: SubjectModel) -> tuple[np.ndarray, np.ndarray]:
    """101 configurations along a gait cycle, on the constraint manifold."""
    return pose_at_angles(subject.model, gait_angles(np.linspace(0.0, 1.0, 101)))


def project(model, q: np.ndarray, pelvis_q: np.ndarray) -> np.ndarray:
    for _ in range(30):
        phi = model.phi(q, pelvis_q)
        if np.max(np.abs(phi)) < 1e-14:
            break
        q = q - np.linalg.lstsq(model.jacobian(q, pelvis_q), phi, rcond=None)[0]
    return q


# ------------------------------------------------------------------------ structure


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
    acting = {seg for seg in ("foot", "shank", "patella", "thigh")
              if np.any(np.abs(L[:, segment_slice(seg), j]) > 1e-12)}
    assert acting == {"thigh", "shank"}
    # a pelvis-to-femur line acts on the thigh only (the pelvis block is dropped)
    j = p.line_names.index("gluteus_medius_anterior_1" if name == "tlem2" else "glut_med1")
    acting = {seg for seg in ("foot", "shank", "patella", "thigh")
              if np.any(np.abs(L[:, segment_slice(seg), j]) > 1e-12)}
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


def test_knee_angle_is_the_kinematics_angle(subject: SubjectModel, cycle) -> None:
    q, pelvis_q = cycle
    model = subject.model
    theta, jac = joint_angle_jacobian(model, q, pelvis_q)
    knee = joint_angles_deg(model.scs_axes(q, "thigh"), model.scs_axes(q, "shank"), "knee")[:, 0]
    hip = joint_angles_deg(scs_axes(pelvis_q, model.segments["pelvis"]), model.scs_axes(q, "thigh"), "hip")
    np.testing.assert_allclose(np.degrees(theta[:, 3]), knee, atol=1e-9)
    np.testing.assert_allclose(np.degrees(theta[:, :3]), hip, atol=1e-9)
    np.testing.assert_allclose(np.degrees(theta[:, 3]), np.degrees(gait_angles(np.linspace(0, 1, 101))
                                                                   ["knee_flexion"]), atol=1e-8)
    # analytic gradient (off the manifold too)
    rng = np.random.default_rng(1)
    dq = rng.normal(size=48) * 1e-7
    t_plus, _ = joint_angle_jacobian(model, q[40] + dq, pelvis_q[40])
    t_minus, _ = joint_angle_jacobian(model, q[40] - dq, pelvis_q[40])
    np.testing.assert_allclose((t_plus - t_minus)[0] / 2, jac[40] @ dq, atol=1e-12)


# ------------------------------------------------------------------ virtual work


def _consistency(p: MusclePaths, q: np.ndarray, pelvis_q: np.ndarray, seed: int) -> float:
    """Largest relative error between (L f)·dQ and −f·dℓ along constrained motions."""
    model = p.model
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(len(q)):
        q0 = project(model, q[k].copy(), pelvis_q[k])
        jac = model.jacobian(q0, pelvis_q[k])
        null = np.linalg.svd(jac)[2][jac.shape[0]:].T  # Z, K·Z = 0
        dq = null @ rng.normal(size=null.shape[1])
        dq /= np.linalg.norm(dq)
        force = rng.uniform(0.0, 1000.0, p.n_lines)
        eps = 1e-6
        q_plus = project(model, q0 + eps * dq, pelvis_q[k])
        q_minus = project(model, q0 - eps * dq, pelvis_q[k])
        dl = (p.state(q_plus, pelvis_q[k], lever_arms=False).lengths[0]
              - p.state(q_minus, pelvis_q[k], lever_arms=False).lengths[0])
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
    q, pelvis_q = pose_at_angles(subject.model, {"knee_flexion": knee, "hip_flexion": 0.3,
                                                 "ankle_dorsiflexion": -0.1})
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


# ------------------------------------------------------------------ continuity


def _refinement_ratio(p: MusclePaths, coarse: tuple, fine: tuple) -> np.ndarray:
    """Per line: largest frame-to-frame change of L with twice the sampling over the
    largest change with the coarse one. About 0.5 for a continuous L, about 1 when L
    jumps (a jump does not shrink with the step); NaN for lines that do not move."""
    steps = [np.linalg.norm(np.diff(p.state(*c).L, axis=0), axis=1).max(axis=0) for c in (coarse, fine)]
    moving = steps[0] > 1e-9
    return np.where(moving, steps[1] / np.where(moving, steps[0], 1.0), np.nan)


def test_lever_arms_continuous_through_delp_switching_angles(subject: SubjectModel, paths) -> None:
    model = subject.model
    sweeps = [pose_at_angles(model, {"knee_flexion": np.radians(np.linspace(0.0, 70.0, n)),
                                     "hip_flexion": 0.35}) for n in (141, 281)]  # 0.5° and 0.25°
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


# ---------------------------------------------------------------------- wrapping


def test_wrap_cylinder_is_the_shortest_path() -> None:
    """Tangent points on the surface, straight parts tangent to it and continuous with
    the helix (the conditions of a shortest path over a convex surface), the length as
    the sum of the parts, and the gradient of the envelope theorem."""
    rng = np.random.default_rng(0)
    axis = np.array([0.1, 0.2, 1.0])
    axis /= np.linalg.norm(axis)
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    centre, radius = np.array([0.01, -0.02, 0.03]), 0.025

    def radial(x: np.ndarray) -> np.ndarray:
        r = x - centre - ((x - centre) @ axis) * axis
        return r / np.linalg.norm(r)

    for _ in range(10):
        a1, a2 = rng.uniform(-0.4, 0.4, 2) + np.array([0.0, np.pi])
        p = centre + 0.06 * (np.cos(a1) * e1 + np.sin(a1) * e2) + rng.uniform(-0.03, 0.03) * axis
        s = centre + 0.07 * (np.cos(a2) * e1 + np.sin(a2) * e2) + rng.uniform(-0.03, 0.03) * axis
        wrap = wrap_cylinder(p, s, centre, axis, radius)
        assert bool(wrap.wrapped) and wrap.length > np.linalg.norm(s - p)
        for t in (wrap.t1, wrap.t2):
            d = t - centre
            assert np.linalg.norm(d - (d @ axis) * axis) == pytest.approx(radius, abs=1e-12)
        assert abs(wrap.e_in @ radial(wrap.t1)) < 1e-9 and abs(wrap.e_out @ radial(wrap.t2)) < 1e-9
        # helix between the tangent points: unrolled, a straight line
        rise = (wrap.t2 - wrap.t1) @ axis
        helix = np.hypot(radius * wrap.arc_rad, rise)
        assert wrap.length == pytest.approx(np.linalg.norm(wrap.t1 - p) + helix + np.linalg.norm(s - wrap.t2),
                                            abs=1e-12)
        sense = np.sign(np.cross(radial(wrap.t1), radial(wrap.t2)) @ axis)
        for t, e in ((wrap.t1, wrap.e_in), (wrap.t2, wrap.e_out)):
            tangent = radius * wrap.arc_rad * sense * np.cross(axis, radial(t)) + rise * axis
            np.testing.assert_allclose(e, tangent / np.linalg.norm(tangent), atol=1e-9)
        # envelope theorem: dℓ/dP = −e_in, dℓ/dS = e_out
        h = 1e-7
        for k in range(3):
            dp = np.eye(3)[k] * h
            g_p = (wrap_cylinder(p + dp, s, centre, axis, radius).length
                   - wrap_cylinder(p - dp, s, centre, axis, radius).length) / (2 * h)
            g_s = (wrap_cylinder(p, s + dp, centre, axis, radius).length
                   - wrap_cylinder(p, s - dp, centre, axis, radius).length) / (2 * h)
            assert g_p == pytest.approx(-wrap.e_in[k], abs=1e-6)
            assert g_s == pytest.approx(wrap.e_out[k], abs=1e-6)


def test_wrap_cylinder_clear_onset_and_winding() -> None:
    axis, centre, radius = np.array([0.0, 0.0, 1.0]), np.zeros(3), 1.0
    # clear of the cylinder: straight
    wrap = wrap_cylinder([-2.0, 1.5, 0.0], [2.0, 1.5, 0.3], centre, axis, radius)
    assert not wrap.wrapped and wrap.length == pytest.approx(np.linalg.norm([4.0, 0.0, 0.3]))
    # the length and directions are continuous through the onset (tangent line y = 1)
    heights = np.linspace(0.98, 1.02, 401)
    p = np.stack([np.full_like(heights, -2.0), heights, np.zeros_like(heights)], axis=1)
    s = np.stack([np.full_like(heights, 2.0), heights, np.zeros_like(heights)], axis=1)
    wrap = wrap_cylinder(p, s, centre, axis, radius)
    assert wrap.wrapped[0] and not wrap.wrapped[-1]
    assert np.max(np.abs(np.diff(wrap.length))) < 1e-3
    assert np.max(np.linalg.norm(np.diff(wrap.e_in, axis=0), axis=1)) < 1e-2
    # a fixed side keeps winding past half a turn; the shortest side flips
    angles = np.radians(np.linspace(150.0, 210.0, 61))
    s = np.stack([2 * np.cos(angles), 2 * np.sin(angles), np.zeros_like(angles)], axis=1)
    fixed = wrap_cylinder([2.0, 0.0, 0.0], s, centre, axis, radius, side=np.ones_like(angles))
    free = wrap_cylinder([2.0, 0.0, 0.0], s, centre, axis, radius)
    assert np.max(np.abs(np.diff(fixed.length))) < 0.05
    assert np.max(np.abs(np.diff(free.length))) < 0.05  # symmetric: same length both sides...
    assert np.max(np.linalg.norm(np.diff(free.e_in, axis=0), axis=1)) > 0.99  # ...but it jumps sides
    assert np.max(np.linalg.norm(np.diff(fixed.e_in, axis=0), axis=1)) < 0.05


@pytest.mark.parametrize("inside", ["lift", "shrink"])
def test_wrap_cylinder_near_the_surface_keeps_an_exact_gradient(inside: str) -> None:
    """∂ℓ/∂P = −e_in + grad_p and ∂ℓ/∂S = e_out + grad_s (finite differences), from just
    outside to well inside the surface, on the wrapped and the straight side."""
    axis, centre, radius = np.array([0.1, 0.2, 1.0]), np.array([0.05, -0.02, 0.1]), 1.0
    for s in (np.array([-3.0, 0.4, 0.5]), np.array([0.6, 2.5, 0.5])):  # wraps; clears
        for x in (1.03, 1.0, 0.9, 0.7):
            p = np.array([x, 0.3, 0.0])
            wrap = wrap_cylinder(p, s, centre, axis, radius, inside=inside)
            if s[0] < 0:
                assert wrap.wrapped and wrap.shrunk
            if inside == "shrink":
                assert wrap.radius < np.hypot(x, 0.3)
            else:
                assert wrap.radius == radius
            h = 1e-7
            for k in range(3):
                d = np.eye(3)[k] * h
                fd_p = (wrap_cylinder(p + d, s, centre, axis, radius, inside=inside).length
                        - wrap_cylinder(p - d, s, centre, axis, radius, inside=inside).length) / (2 * h)
                fd_s = (wrap_cylinder(p, s + d, centre, axis, radius, inside=inside).length
                        - wrap_cylinder(p, s - d, centre, axis, radius, inside=inside).length) / (2 * h)
                assert fd_p == pytest.approx(-wrap.e_in[k] + wrap.grad_p[k], abs=1e-6)
                assert fd_s == pytest.approx(wrap.e_out[k] + wrap.grad_s[k], abs=1e-6)
            # a rigid motion of the cylinder (tangent points fixed on it): translation δC, turn δΩ
            rng = np.random.default_rng(7)
            d_c, d_o = rng.normal(size=3), rng.normal(size=3)
            unit = axis / np.linalg.norm(axis)

            def moved(t: float) -> float:
                angle = np.linalg.norm(d_o) * t
                k_ = d_o / np.linalg.norm(d_o)
                turned = (unit * np.cos(angle) + np.cross(k_, unit) * np.sin(angle)
                          + k_ * (k_ @ unit) * (1 - np.cos(angle)))
                return float(wrap_cylinder(p, s, centre + t * d_c, turned, radius, inside=inside).length)

            fd = (moved(1e-6) - moved(-1e-6)) / 2e-6
            analytic = (wrap.e_in @ (d_c + np.cross(d_o, wrap.t1 - centre))
                        - wrap.e_out @ (d_c + np.cross(d_o, wrap.t2 - centre))
                        - (wrap.grad_p + wrap.grad_s) @ d_c + wrap.grad_axis @ np.cross(d_o, unit))
            assert fd == pytest.approx(analytic, abs=1e-6)


def test_wrap_cylinder_lift_is_continuous_and_keeps_the_pulley_radius() -> None:
    """An end point moving into the cylinder: the lifted path's length is C¹ and the
    arm of the length about the axis (−∂ℓ/∂φ turning the cylinder) stays ≈ R, where the
    reduced radius lets it fall with the point's distance."""
    axis, centre, radius = np.array([0.0, 0.0, 1.0]), np.zeros(3), 1.0
    s = np.array([-3.0, 0.4, 0.0])
    xs = np.linspace(1.3, 0.6, 701)
    p = np.stack([xs, np.full_like(xs, 0.3), np.zeros_like(xs)], axis=1)
    lift = wrap_cylinder(p, s, centre, axis, radius, inside="lift")
    dl = np.diff(lift.length)
    assert np.max(np.abs(np.diff(dl))) < 1e-4  # no kink (C¹)
    # turning the cylinder with S fixed on it about its axis by δφ moves S: the length's
    # rate is the pulley arm; compare the two treatments with P deep inside (d = 0.67 R)
    def arm(inside: str) -> float:
        p0 = np.array([0.6, 0.3, 0.0])
        h = 1e-6
        rot = np.array([[np.cos(h), -np.sin(h), 0.0], [np.sin(h), np.cos(h), 0.0], [0.0, 0.0, 1.0]])
        return float((wrap_cylinder(p0, rot @ s, centre, axis, radius, inside=inside).length
                      - wrap_cylinder(p0, rot.T @ s, centre, axis, radius, inside=inside).length) / (2 * h))
    assert abs(arm("lift")) == pytest.approx(radius / 0.99, rel=0.02)
    assert abs(arm("shrink")) < 0.75 * radius
    with pytest.raises(ValueError, match="inside"):
        wrap_cylinder(p[0], s, centre, axis, radius, inside="none")  # type: ignore[arg-type]


# ------------------------------------------------------------------ moment arms


def test_moment_arms_are_minus_dl_dtheta(subject: SubjectModel, paths) -> None:
    model = subject.model
    base = {"hip_flexion": 0.3, "hip_adduction": 0.05, "hip_internal_rotation": 0.1,
            "knee_flexion": 0.5, "ankle_dorsiflexion": 0.1}
    q0, p0 = pose_at_angles(model, base)
    for name in ("tlem2", "delp1990"):
        arms = moment_arms(q0, p0, paths[name])
        for k, angle in enumerate(model_angles(model)):
            h = 1e-5
            q_plus, p_plus = pose_at_angles(model, {**base, angle: base[angle] + h})
            q_minus, p_minus = pose_at_angles(model, {**base, angle: base[angle] - h})
            dl = (muscle_lengths(q_plus, p_plus, paths[name]) - muscle_lengths(q_minus, p_minus, paths[name]))[0]
            np.testing.assert_allclose(arms.values[0, k], -dl / (2 * h), atol=1e-8)


def test_constrained_motion_changes_one_angle(subject: SubjectModel, cycle) -> None:
    q, pelvis_q = cycle
    motion = constrained_motion(subject.model, q[::20], pelvis_q[::20])
    jac = subject.model.jacobian(q[::20], pelvis_q[::20])
    assert np.max(np.abs(jac @ motion)) < 1e-10
    _, dtheta = joint_angle_jacobian(subject.model, q[::20], pelvis_q[::20])
    np.testing.assert_allclose(dtheta @ motion, np.broadcast_to(np.eye(5), (len(motion), 5, 5)), atol=1e-9)


def test_neutral_pose(subject: SubjectModel) -> None:
    q, pelvis_q = neutral_pose(subject.model)
    assert np.max(np.abs(subject.model.phi(q, pelvis_q))) < 1e-11
    theta, _ = joint_angle_jacobian(subject.model, q[None], pelvis_q[None])
    np.testing.assert_allclose(theta, 0.0, atol=1e-9)


def _tlem_soleus_about_own_ankle_axis() -> float:
    """Soleus moment arm about TLEM's own talocrural axis at its reference pose, m."""
    tibia = TLEM.segments["tibia"]
    axis = np.asarray(tibia.joint_axes["talocrural"])
    centre = np.asarray(tibia.joint_centres["talocrural"])
    foot = source_origin_in(TLEM, "foot", "tibia")
    arms = []
    for line in TLEM.lines_of_muscle("soleus"):
        origin, insertion = line.points[0].xyz, line.points[-1].xyz + foot
        e = (insertion - origin) / np.linalg.norm(insertion - origin)
        arms.append(abs(np.cross(insertion - centre, e) @ axis))
    return float(np.mean(arms))


def test_moment_arms_at_the_neutral_pose(subject: SubjectModel, paths) -> None:
    """Published ranges where the geometry reproduces them; the others are reported.

    Measured (synthetic subject, mm): gluteus medius abduction TLEM 60, Delp 46;
    soleus plantarflexion Delp 42 (TLEM 34, its source value); quadriceps knee extension
    with Delp's own moving insertions 48-57; through the model's patella 22-34 (TLEM
    and Delp), with a patellar-tendon moment arm of 29 mm at full extension and
    35-37 mm at 10-60° (METHOD.md §3 patellar mechanism).
    """
    q, pelvis_q = neutral_pose(subject.model)
    q, pelvis_q = q[None], pelvis_q[None]
    arms = {name: moment_arms(q, pelvis_q, p) for name, p in paths.items()}

    def muscle(name: str, m: str, angle: str) -> float:
        return float(arms[name].of_muscle(m, angle)[0])

    for name in ("tlem2", "delp1990"):
        assert 0.040 <= -muscle(name, "gluteus_medius", "hip_adduction") <= 0.080
        assert muscle(name, "iliacus", "hip_flexion") > 0.02
        assert muscle(name, "gluteus_maximus", "hip_flexion") < -0.04
        assert muscle(name, "tibialis_anterior", "ankle_dorsiflexion") > 0.025
        for quad in ("rectus_femoris", "vastus_medialis", "vastus_intermedius", "vastus_lateralis"):
            assert 0.015 <= -muscle(name, quad, "knee_flexion") <= 0.060
        assert muscle(name, "biceps_femoris_caput_longum", "knee_flexion") > 0.01
    assert 0.040 <= -muscle("delp1990", "soleus", "ankle_dorsiflexion") <= 0.060
    foot_scale = paths["tlem2"].registration.scale("foot")
    assert -muscle("tlem2", "soleus", "ankle_dorsiflexion") == pytest.approx(
        foot_scale * _tlem_soleus_about_own_ankle_axis(), abs=0.005)
    for quad in ("rectus_femoris", "vastus_medialis", "vastus_intermedius", "vastus_lateralis"):
        assert 0.030 <= -muscle("delp1990-tibia", quad, "knee_flexion") <= 0.060
    knee = np.radians(np.arange(10.0, 61.0, 10.0))
    qk, pk = pose_at_angles(subject.model, {"knee_flexion": knee})
    tendon = patellar_tendon_moment_arm(subject.model, qk, pk)
    assert np.all((-tendon >= 0.030) & (-tendon <= 0.060))


def test_delp_moment_arms_match_opensim(subject: SubjectModel, paths, delp_osim) -> None:
    """Against OpenSim's gait2392 scaled like our registration, at the same angles.

    Mean absolute differences measured over a gait cycle (synthetic subject): hip
    0.0-1.5 mm (all muscles), knee 2-8 mm (our knee is the parallel mechanism, Delp's
    a planar joint with spline translations), ankle 1-6 mm (different ankle axes).
    """
    osim = pytest.importorskip("opensim")
    path = delp_osim
    osim.Logger.setLevelString("off")
    p = paths["delp1990-tibia"]
    q, pelvis_q = pose_at_angles(subject.model, gait_angles(np.linspace(0.0, 1.0, 11)))
    ours = moment_arms(q, pelvis_q, p)
    model = osim.Model(str(path))
    state = model.initSystem()
    scales = osim.ScaleSet()
    for body in ("pelvis", "femur_r", "tibia_r", "talus_r", "calcn_r", "toes_r"):
        k = p.registration.scale(body)
        scale = osim.Scale()
        scale.setSegmentName(body)
        scale.setScaleFactors(osim.Vec3(k, k, k))
        scale.setApply(True)
        scales.cloneAndAppend(scale)
    model.scale(state, scales, False)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    names = ("hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r")
    signs = (1.0, 1.0, 1.0, -1.0, 1.0)  # knee_angle_r is negative in flexion
    theirs = np.zeros_like(ours.values)
    for f in range(len(q)):
        for name, sign, value in zip(names, signs, ours.angles_rad[f]):
            coords.get(name).setValue(state, sign * value, False)
        model.realizePosition(state)
        for j, line in enumerate(DELP.lines):
            muscle = model.getMuscles().get(line.source_name)
            for k, (name, sign) in enumerate(zip(names, signs)):
                theirs[f, k, j] = sign * muscle.computeMomentArm(state, coords.get(name))
    difference = np.abs(ours.values - theirs).mean(axis=0)  # (angles, lines), m
    # same hip centre, same points: the hip moment arms agree (the femur is turned by
    # 0.65° to put Delp's knee centre on the thigh axis)
    assert difference[:3].max() < 0.002
    # the knee and ankle mechanisms differ from Delp's (parallel mechanisms)
    assert difference[3:].mean() < 0.006 and difference[3:].max() < 0.015


# --------------------------------------------------------------------- routing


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


# ---------------------------------------------------------------------- report


def test_geometry_summary_and_figure(subject: SubjectModel, paths, cycle) -> None:
    from matplotlib._pylab_helpers import Gcf
    from matplotlib.figure import Figure

    q, pelvis_q = cycle[0][::4], cycle[1][::4]
    for name, geometry in (("tlem2", TLEM), ("delp1990", DELP)):
        report = geometry_summary(subject, geometry, q, pelvis_q, slice(0, len(q)), paths=paths[name])
        text = json.dumps(report)
        assert report["counts"]["lines"] == geometry.n_lines
        assert report["counts"]["muscles"] == len(geometry.muscle_names)
        assert {c["check"] for c in report["checks"]} >= {"gluteus_medius_abduction", "soleus_plantarflexion"}
        assert set(report["cycle"]["moment_arm_ranges_mm"]) == set(geometry.muscle_names)
        low, high = report["cycle"]["moment_arm_ranges_mm"]["gluteus_medius"]["hip_adduction"]
        assert low <= report["neutral_pose"]["moment_arms_mm"]["gluteus_medius"]["hip_adduction"] + 20 and low < high
        assert "NaN" not in text
    before = len(Gcf.get_all_fig_managers())
    arms = moment_arms(q, pelvis_q, paths["tlem2"])
    fig = plot_moment_arms(arms, angles=["hip_flexion", "knee_flexion"], title="TLEM 2.0")
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    assert len(fig.axes[1].lines) >= 5
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    assert buffer.getvalue()[:4] == b"\x89PNG"
    assert len(Gcf.get_all_fig_managers()) == before  # no pyplot figure was created
    with pytest.raises(ModelError, match="unknown muscles"):
        plot_moment_arms(arms, muscles=["nope"])


@pytest.mark.parametrize("fixture", ["synthetic", "moissenet_gait", "grand_challenge/JW_GC1_ngait2.mat",
                                     "grand_challenge/DM_GC2_dm_ngait4.mat"])
def test_tlem_iliopsoas_is_a_hip_flexor_over_the_gait_range(subject: SubjectModel, fixture: str,
                                                            request) -> None:
    """Psoas and iliacus stay flexors from 20° of hip extension to 40° of flexion.

    Published (Arnold et al. 2000, Delp et al. 1990, Dostal et al. 1986): the iliopsoas
    flexes the hip over the gait range. With the pelvis tilted about the hip centre by
    a position fit of the spines (``pelvis_fit="points"``), TLEM's psoas went round the
    other side of its cylinder on the Grand Challenge subjects (−17 to −42 mm)."""
    if fixture == "synthetic":
        subj = subject
    elif fixture == "moissenet_gait":
        subj = build_subject_model_from_toolbox(read_trial(request.getfixturevalue(fixture)))[0]
    else:
        from conftest import shared_data_dir

        path = shared_data_dir() / fixture
        if not path.exists():
            pytest.skip(f"reference data {path} is absent")
        subj = build_subject_model_from_toolbox(read_trial(path))[0]
    p = muscle_paths(subj, TLEM)
    hip = np.radians(np.linspace(-20.0, 40.0, 13))
    q, pelvis_q = pose_at_angles(subj.model, {"hip_flexion": hip})
    arms = moment_arms(q, pelvis_q, p)
    for m in ("psoas_major", "iliacus"):
        assert np.all(arms.of_muscle(m, "hip_flexion") > 0.005), m
    for m in ("rectus_femoris", "tensor_fasciae_latae"):  # flexors from about 15° of extension
        r = arms.of_muscle(m, "hip_flexion")
        assert np.all(r[hip >= np.radians(-10.0)] > 0.0), m
        assert np.all(np.diff(r) > 0.0), m  # TLEM's straight lines: the arm grows with flexion
    # the length is continuous (C¹) along the sweep, across the wrap onset and the reduced radius
    fine = np.radians(np.linspace(-20.0, 40.0, 241))
    qf, pf = pose_at_angles(subj.model, {"hip_flexion": fine})
    af = moment_arms(qf, pf, p)
    lengths = af.lengths
    for line in ("psoas_major_1", "iliacus_mid_1"):
        i = p.line_names.index(line)
        dl = np.diff(lengths[:, i]) / np.diff(fine)
        mid = 0.5 * (af.of_line(line, "hip_flexion")[1:] + af.of_line(line, "hip_flexion")[:-1])
        assert np.max(np.abs(-dl - mid)) < 1e-3, line  # r = −dℓ/dθ by finite differences
