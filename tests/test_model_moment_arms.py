"""Moment arms of the lines about the model's joint angles (−∂ℓ/∂θ), against published
ranges and OpenSim."""

from __future__ import annotations

import numpy as np
import pytest

# helpers of the muscle-geometry tests
from muscle_fixtures import DELP, TLEM, gait_angles

from musclecontrib.io import read_trial
from musclecontrib.model.muscles import (
    model_angles,
    moment_arms,
    muscle_lengths,
    muscle_paths,
    neutral_pose,
    patellar_tendon_moment_arm,
    pose_at_angles,
)
from musclecontrib.model.registration import source_origin_in
from musclecontrib.model.subject import SubjectModel, build_subject_model_from_toolbox

# the shared fixtures (subject, paths, cycle) of the muscle-geometry tests
pytest_plugins = ["muscle_fixtures"]


def test_moment_arms_are_minus_dl_dtheta(subject: SubjectModel, paths) -> None:
    model = subject.model
    base = {
        "hip_flexion": 0.3,
        "hip_adduction": 0.05,
        "hip_internal_rotation": 0.1,
        "knee_flexion": 0.5,
        "ankle_dorsiflexion": 0.1,
    }
    q0, p0 = pose_at_angles(model, base)
    for name in ("tlem2", "delp1990"):
        arms = moment_arms(q0, p0, paths[name])
        for k, angle in enumerate(model_angles(model)):
            h = 1e-5
            q_plus, p_plus = pose_at_angles(model, {**base, angle: base[angle] + h})
            q_minus, p_minus = pose_at_angles(model, {**base, angle: base[angle] - h})
            dl = (muscle_lengths(q_plus, p_plus, paths[name]) - muscle_lengths(q_minus, p_minus, paths[name]))[0]
            np.testing.assert_allclose(arms.values[0, k], -dl / (2 * h), atol=1e-8)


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
        foot_scale * _tlem_soleus_about_own_ankle_axis(), abs=0.005
    )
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
        for name, sign, value in zip(names, signs, ours.angles_rad[f], strict=True):
            coords.get(name).setValue(state, sign * value, False)
        model.realizePosition(state)
        for j, line in enumerate(DELP.lines):
            muscle = model.getMuscles().get(line.source_name)
            for k, (name, sign) in enumerate(zip(names, signs, strict=True)):
                theirs[f, k, j] = sign * muscle.computeMomentArm(state, coords.get(name))
    difference = np.abs(ours.values - theirs).mean(axis=0)  # (angles, lines), m
    # same hip centre, same points: the hip moment arms agree (the femur is turned by
    # 0.65° to put Delp's knee centre on the thigh axis)
    assert difference[:3].max() < 0.002
    # the knee and ankle mechanisms differ from Delp's (parallel mechanisms)
    assert difference[3:].mean() < 0.006 and difference[3:].max() < 0.015


@pytest.mark.parametrize(
    "fixture",
    ["synthetic", "moissenet_gait", "grand_challenge/JW_GC1_ngait2.mat", "grand_challenge/DM_GC2_dm_ngait4.mat"],
)
def test_tlem_iliopsoas_is_a_hip_flexor_over_the_gait_range(subject: SubjectModel, fixture: str, request) -> None:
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
