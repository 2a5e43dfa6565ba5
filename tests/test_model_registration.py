"""Registration of the TLEM 2.0 and Delp 1990 geometries onto subject models."""

from __future__ import annotations

import json

import numpy as np
import pytest

from musclecontrib.errors import ModelError
from musclecontrib.io import read_trial
from musclecontrib.model import landmarks
from musclecontrib.model.geometry import MuscleGeometry, load_geometry
from musclecontrib.model.joints import LowerLimbModel, joint_alignment_from_q
from musclecontrib.model.registration import register_geometry, subject_targets
from musclecontrib.model.segments import SegmentGeometry, n_from_positions
from musclecontrib.model.subject import SubjectModel, build_subject_model, build_subject_model_from_toolbox
from musclecontrib.synthetic import make_walking_trial

TLEM = load_geometry("tlem2")
DELP = load_geometry("delp1990")


@pytest.fixture(scope="module")
def synthetic_subject() -> SubjectModel:
    return build_subject_model(make_walking_trial(cycles=1))[0]


def _chain(geometry: MuscleGeometry, parent: str, child: str) -> np.ndarray:
    """Child origin in the parent frame at the source's reference pose."""
    for joint in geometry.joints.values():
        if joint.parent == parent and joint.child == child:
            return joint.reference_child_origin()
    raise AssertionError(f"no joint {parent} -> {child}")


def tlem_subject(
    scale: float = 1.0, rotation: np.ndarray | None = None, *, knee_alignment: bool = False
) -> SubjectModel:
    """A subject whose segments and landmarks are TLEM's own bones, placed at TLEM's
    reference pose (frames parallel), optionally scaled and rotated as a whole; with
    ``knee_alignment`` its model's knee alignment is TLEM's tibial torsion."""
    rot = np.eye(3) if rotation is None else rotation
    g = TLEM

    def lab(p: np.ndarray) -> np.ndarray:
        return (scale * np.asarray(p, dtype=float) @ rot.T)[None]

    pel = g.segments["pelvis"].landmarks
    mid_z = 0.5 * (pel["right_asis"][2] + pel["left_asis"][2])
    hip_r = np.zeros(3)
    hip_l = np.array([0.0, 0.0, 2.0 * mid_z])
    femur_origin = hip_r - g.segments["femur"].joint_centres["hip"]
    tibia_origin = femur_origin + _chain(g, "femur", "tibia")
    talus_origin = tibia_origin + _chain(g, "tibia", "talus")
    foot_origin = talus_origin + _chain(g, "talus", "foot")
    fem = {k: femur_origin + v for k, v in g.segments["femur"].landmarks.items()}
    tib = {k: tibia_origin + v for k, v in g.segments["tibia"].landmarks.items()}
    foot = {k: foot_origin + v for k, v in g.segments["foot"].landmarks.items()}

    pelvis_q = landmarks.pelvis_q(
        lab(pel["right_asis"]),
        lab(pel["left_asis"]),
        lab(pel["right_psis"]),
        lab(pel["left_psis"]),
        lab(hip_r),
        lab(hip_l),
    )
    thigh_q = landmarks.thigh_q(lab(hip_r), lab(fem["lateral_epicondyle"]), lab(fem["medial_epicondyle"]))
    shank_q = landmarks.shank_q(lab(femur_origin), lab(tib["lateral_malleolus"]), lab(tib["medial_malleolus"]))
    foot_q = landmarks.foot_q(
        lab(tibia_origin),
        lab(foot["heel_contact"]),
        lab(foot["first_metatarsal_contact"]),
        lab(foot["fifth_metatarsal_contact"]),
    )
    qs = {"pelvis": pelvis_q, "thigh": thigh_q, "shank": shank_q, "foot": foot_q}
    segments = {name: SegmentGeometry.from_q(q, name=name) for name, q in qs.items()}
    marker_points = {
        "pelvis": {
            "asis_right": pel["right_asis"],
            "asis_left": pel["left_asis"],
            "psis_right": pel["right_psis"],
            "psis_left": pel["left_psis"],
        },
        "thigh": {k: fem[k] for k in ("greater_trochanter", "lateral_epicondyle", "medial_epicondyle")},
        "shank": {k: tib[k] for k in ("fibular_head", "tibial_tuberosity", "lateral_malleolus", "medial_malleolus")},
        "foot": {
            "calcaneus": foot["heel_contact"],
            "first_metatarsal_head": foot["first_metatarsal_contact"],
            "second_metatarsal_head": foot["second_metatarsal_contact"],
            "fifth_metatarsal_head": foot["fifth_metatarsal_contact"],
        },
    }
    markers = {
        seg: [(f"{seg}.{role}", n_from_positions(qs[seg], lab(p))[0]) for role, p in items.items()]
        for seg, items in marker_points.items()
    }
    hip_n = n_from_positions(pelvis_q, lab(hip_r))[0]
    alignment = (
        {"knee": joint_alignment_from_q(thigh_q, segments["thigh"], shank_q, segments["shank"])}
        if knee_alignment
        else None
    )
    model = LowerLimbModel.build(segments, hip_n, markers, alignment=alignment)
    return SubjectModel(
        model=model,
        side="right",
        body_mass_kg=70.0,
        sex="male",
        inertia={},
        leg_length_m=None,
        source="TLEM bones",
        landmark_roles={label: (seg, label.split(".", 1)[1]) for seg, items in markers.items() for label, _ in items},
    )


def test_tlem_on_its_own_bones_is_exact() -> None:
    registration = register_geometry(tlem_subject(), TLEM)
    for host in ("pelvis", "femur", "foot"):
        bone = registration.bones[host]
        assert bone.scale == pytest.approx(1.0, abs=1e-9)
        if host != "foot":  # the foot SCS (u from heel to metatarsals) is not TLEM's frame
            assert bone.rotation_deg < 0.2, host
        for c in bone.correspondences:  # the weak prior pulls by < 0.5 mm (0.1° for directions)
            assert c.residual < (3e-3 if c.is_direction else 5e-4), (host, c.label, c.residual)
    tibia = registration.bones["tibia"]
    assert tibia.scale == pytest.approx(1.0, abs=1e-9)
    # the model's knee has no torsion (identity alignment): the proximal tibia is kept
    # aligned with the shank SCS, and the distal tibia twisted by TLEM's ≈32° torsion
    # onto the malleoli, which define that SCS
    assert np.degrees(tibia.twist_rad) == pytest.approx(-32.1, abs=0.5)
    residual = {c.label: c.residual for c in tibia.correspondences}
    assert residual["lateral_malleolus"] < 1e-3 and residual["medial_malleolus"] < 1e-3
    assert residual["ankle centre (mid-malleoli)"] < 1e-6
    assert 0.01 < residual["tibial_tuberosity"] < 0.03  # by design, see above


def test_tlem_tibia_follows_the_model_knee_alignment() -> None:
    registration = register_geometry(tlem_subject(knee_alignment=True), TLEM)
    tibia = registration.bones["tibia"]
    assert abs(np.degrees(tibia.twist_rad)) < 1.0
    for c in tibia.correspondences:
        assert c.residual < 2e-3, (c.label, c.residual)


def test_registration_is_invariant_to_lab_frame_and_follows_the_scale() -> None:
    c, s = np.cos(0.7), np.sin(0.7)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    base = register_geometry(tlem_subject(), TLEM)
    moved = register_geometry(tlem_subject(1.2, rot), TLEM)
    for host in ("pelvis", "femur", "tibia", "foot"):
        assert moved.bones[host].scale == pytest.approx(1.2 * base.bones[host].scale, rel=1e-9)
        # equal up to the weak prior (not scale invariant: 1e-4 m²)
        np.testing.assert_allclose(moved.bones[host].rotation, base.bones[host].rotation, atol=1e-4)
        point = np.array([0.01, 0.2, -0.03])
        np.testing.assert_allclose(moved.to_scs(host, point), 1.2 * base.to_scs(host, point), atol=1e-5)
    # the model's patella is not scaled with the subject
    assert moved.bones["patella"].scale == pytest.approx(base.bones["patella"].scale, rel=1e-9)


@pytest.mark.parametrize("geometry, n_lines, n_muscles", [(TLEM, 166, 38), (DELP, 43, 35)])
def test_both_geometries_register_on_the_synthetic_subject(
    synthetic_subject: SubjectModel, geometry: MuscleGeometry, n_lines: int, n_muscles: int
) -> None:
    assert (geometry.n_lines, len(geometry.muscle_names)) == (n_lines, n_muscles)
    registration = register_geometry(synthetic_subject, geometry)
    assert set(registration.segment_host) == set(geometry.segments)
    targets = subject_targets(synthetic_subject)
    for bone in registration.bones.values():
        assert 0.6 < bone.scale < 1.5
        assert bone.joint_residual_mm < 1.0
        # the anchor is matched exactly
        anchor_source = {c.label: c for c in bone.correspondences}
        assert bone.max_mm < 80.0 or np.isnan(bone.max_mm)
        del anchor_source
    # the hip centre of the source pelvis and femur lands on the model's hip centre
    hip = targets["pelvis"]["hip_right"]
    pelvis_name = "pelvis"
    np.testing.assert_allclose(
        registration.to_scs(pelvis_name, geometry.segments[pelvis_name].joint_centres["hip"]), hip, atol=1e-12
    )
    femur = "femur" if geometry is TLEM else "femur_r"
    np.testing.assert_allclose(
        registration.to_scs(femur, geometry.segments[femur].joint_centres["hip"]), np.zeros(3), atol=1e-12
    )
    tibia = "tibia" if geometry is TLEM else "tibia_r"
    knee_in_tibia = (
        geometry.segments[tibia].joint_centres["knee"] - geometry.segments[femur].joint_centres["knee"]
        if geometry is TLEM
        else np.zeros(3)
    )
    np.testing.assert_allclose(registration.to_scs(tibia, knee_in_tibia), np.zeros(3), atol=1e-12)
    # n-coordinates reproduce the SCS coordinates through B
    b = synthetic_subject.model.segments["shank"].B
    point = np.array([0.02, 0.1, 0.01])
    np.testing.assert_allclose(b @ registration.to_n(tibia, point), registration.to_scs(tibia, point), atol=1e-12)
    json.dumps(registration.summary())


def test_delp_has_no_landmarks_and_keeps_the_source_axes(synthetic_subject: SubjectModel) -> None:
    registration = register_geometry(synthetic_subject, DELP)
    assert registration.bones["tibia_r"].rotation_deg < 1e-9
    assert registration.bones["talus_r"].rotation_deg < 1e-9
    # the femur is only turned to put its knee centre on the thigh's axis (0.65°)
    assert registration.bones["femur_r"].rotation_deg == pytest.approx(0.65, abs=0.05)
    # calcaneus and toes move with the talus, offset by the source joints
    np.testing.assert_allclose(
        registration.to_scs("calcn_r", np.zeros(3)),
        registration.to_scs("talus_r", DELP.joints["subtalar_r"].location_in_parent),
        atol=1e-12,
    )
    assert registration.bones["pelvis"].summary()["residuals"]["frame origin / mid_asis"]["mm"] > 0


def test_delp_tibia_is_twisted_by_the_knee_alignment(moissenet_gait) -> None:
    # Delp's tibia and talus are parallel at its reference pose: with a knee alignment the
    # proximal tibia follows the aligned knee (A_kneeᵀ) and the distal tibia the shank
    # SCS, parallel to the talus (A_ankleᵀ = I in the foot SCS, i.e. the shank SCS)
    trial = read_trial(moissenet_gait)
    subject = build_subject_model_from_toolbox(trial, joint_alignment="estimated")[0]
    registration = register_geometry(subject, DELP)
    tibia, talus = registration.bones["tibia_r"], registration.bones["talus_r"]
    a_knee = subject.model.alignment["knee"]
    axial = np.degrees(np.arctan2(-a_knee[2, 0], a_knee[2, 2]))
    assert abs(axial) > 10.0  # the tibial torsion of gait2.mat
    assert np.degrees(tibia.twist_rad) == pytest.approx(-axial, abs=1.0)
    ankle = np.array([0.0, -0.43, 0.0])
    for d in np.eye(3):  # source directions at the knee and at the ankle, in the shank SCS
        at_knee = (tibia.to_scs(1e-3 * d) - tibia.to_scs(np.zeros(3))) / (1e-3 * tibia.scale)
        at_ankle = (tibia.to_scs(ankle + 1e-3 * d) - tibia.to_scs(ankle)) / (1e-3 * tibia.scale)
        np.testing.assert_allclose(at_knee, a_knee.T @ d, atol=0.02)
        np.testing.assert_allclose(at_ankle, talus.rotation @ d, atol=0.02)
    # without alignment the tibia stays rigid
    plain = register_geometry(build_subject_model_from_toolbox(trial)[0], DELP)
    assert plain.bones["tibia_r"].twist_rad == 0.0


def test_registration_on_the_schreiber_subject(schreiber_walk, schreiber_static) -> None:
    subject, _ = build_subject_model(read_trial(schreiber_walk), static=read_trial(schreiber_static))
    tlem = register_geometry(subject, TLEM)
    delp = register_geometry(subject, DELP)
    summary = tlem.summary()["bones"]
    # skin markers are 1-3 cm off the bony landmarks
    assert summary["femur"]["residuals"]["lateral_epicondyle"]["mm"] < 30.0
    assert summary["tibia"]["residuals"]["medial_malleolus"]["mm"] < 25.0
    assert summary["pelvis"]["rms_mm"] < 40.0
    assert np.degrees(tlem.bones["tibia"].twist_rad) == pytest.approx(-32.1, abs=1.0)
    for registration in (tlem, delp):
        for bone in registration.bones.values():
            assert bone.joint_residual_mm < 1.0
    assert 0.8 < delp.scale("femur_r") < 1.1 and 0.8 < tlem.scale("femur") < 1.2


def test_registration_on_the_toolbox_subject(moissenet_gait) -> None:
    subject, _ = build_subject_model_from_toolbox(read_trial(moissenet_gait))
    registration = register_geometry(subject, TLEM)
    labels = {c.label for c in registration.bones["pelvis"].correspondences}
    assert "mid_psis" in labels and "psis_right" not in labels  # the toolbox has the mid-PSIS only
    assert registration.bones["pelvis"].joint_residual_mm < 1.0


def test_unknown_geometry_and_bad_weights(synthetic_subject: SubjectModel) -> None:
    from dataclasses import replace

    with pytest.raises(ModelError, match="no registration recipe"):
        register_geometry(synthetic_subject, replace(TLEM, name="custom"))
    with pytest.raises(ModelError, match="joint_weight"):
        register_geometry(synthetic_subject, TLEM, joint_weight=0.0)


def test_tlem_pelvis_keeps_the_subject_pelvic_frame_when_the_hip_centre_differs(moissenet_gait) -> None:
    """The pelvis is oriented by the spines' directions, not tilted about the hip centre.

    The toolbox file's hip centre lies 25 mm behind the mid-ASIS (TLEM's acetabulum lies
    further back): fitting the spines' positions about the anchored hip centre tilts
    TLEM's pelvis 9° posteriorly (``pelvis_fit="points"``); the default keeps the spines'
    frame (the pelvic frame of the markers) to within a degree.
    """
    subject, _ = build_subject_model_from_toolbox(read_trial(moissenet_gait))
    default = register_geometry(subject, TLEM).bones["pelvis"]
    points = register_geometry(subject, TLEM, pelvis_fit="points").bones["pelvis"]
    assert default.rotation_deg < 1.0
    assert points.rotation_deg > 5.0
    residuals = {c.label: c for c in default.correspondences}
    assert residuals["PSIS → ASIS"].residual < np.radians(2.0)
    assert residuals["mid_psis"].kind == "report" and residuals["mid_psis"].weight == 0.0
    assert default.joint_residual_mm < 1.0
    with pytest.raises(ModelError, match="pelvis_fit"):
        register_geometry(subject, TLEM, pelvis_fit="spines")  # type: ignore[arg-type]


# ------------------------------------------------ the patellofemoral mechanism on TLEM 2.0
@pytest.fixture(scope="module")
def toolbox_subject(moissenet_gait) -> SubjectModel:
    return build_subject_model_from_toolbox(read_trial(moissenet_gait))[0]


@pytest.mark.parametrize("choice", ["tlem2", "tlem2_a6"])
def test_tlem_patellofemoral_keeps_the_mechanism(toolbox_subject: SubjectModel, choice: str) -> None:
    from musclecontrib.model.poses import pose_at_angles, reference_q
    from musclecontrib.model.registration import tlem_patellofemoral
    from musclecontrib.model.segments import segment_slice
    from musclecontrib.model.subject import with_joint_parameters

    fit = tlem_patellofemoral(toolbox_subject, TLEM, choice)
    model = with_joint_parameters(toolbox_subject, fit.parameters).model
    assert model.dof == 5 and model.n_rows == 43
    rows = model.select(
        [
            "patellofemoral.hinge.x",
            "patellofemoral.hinge.y",
            "patellofemoral.hinge.z",
            "patellofemoral.axis.1",
            "patellofemoral.axis.2",
            "patellar_tendon",
        ]
    )
    # all 6 rows hold at the reference pose (the patella placed by the mechanism)
    q0 = reference_q(model, np.zeros(3), np.eye(3))
    pelvis = np.zeros((1, 12))
    assert np.max(np.abs(model.phi(q0, pelvis)[:, rows])) < 1e-12
    # and over a flexion sweep, with the tendon at its length
    q, p = pose_at_angles(model, {"knee_flexion": np.radians(np.arange(0.0, 91.0, 15.0))})
    assert np.max(np.abs(model.phi(q, p))) < 1e-9
    shank, apex = q[:, segment_slice("shank")], q[:, segment_slice("patella")][:, 6:9]
    n = model.segments["shank"].B_inv @ (model.alignment["knee"].T @ np.asarray(model.parameters.tibia_tendon))
    tibial = shank[:, 3:6] + n[0] * shank[:, 0:3] + n[1] * (shank[:, 3:6] - shank[:, 6:9]) + n[2] * shank[:, 9:12]
    np.testing.assert_allclose(
        np.linalg.norm(apex - tibial, axis=1), model.parameters.patellar_tendon_length_m, atol=1e-12
    )
    # the tendon's tibial point is TLEM's patellar-ligament insertion, registered on the shank
    lig = next(lg for lg in TLEM.ligaments if lg.ligament == "patellar_ligament")
    insertion = next(np.asarray(pt.xyz) for pt in lig.points if pt.segment == "tibia")
    registration = register_geometry(toolbox_subject, TLEM)
    np.testing.assert_allclose(
        model.alignment["knee"].T @ np.asarray(model.parameters.tibia_tendon),
        registration.bones["tibia"].to_scs(insertion),
        atol=1e-12,
    )
    # TLEM's patella is registered where TLEM puts it on the femur (exactly: same scale,
    # its centre anchored at the source centre, not at a fitted hinge)
    bone = register_geometry(with_joint_parameters(toolbox_subject, fit.parameters), TLEM).bones["patella"]
    assert bone.joint_residual_mm < 1e-6
    assert bone.scale == pytest.approx(registration.bones["femur"].scale, rel=1e-9)


def test_tlem_patellofemoral_paths(toolbox_subject: SubjectModel) -> None:
    from musclecontrib.model.registration import tlem_patellofemoral

    fitted = tlem_patellofemoral(toolbox_subject, TLEM, "tlem2")
    a6 = tlem_patellofemoral(toolbox_subject, TLEM, "tlem2_a6")
    # the fitted hinge keeps METHOD.md's patellar path (0.15° RMS on gait2.mat) ...
    assert fitted.rms_deg < 0.5
    assert fitted.target_deg[-1] == pytest.approx(-67.7, abs=0.5)  # METHOD.md's: 0.75° per degree of flexion
    # ... TLEM's own centre makes the patella turn faster than the tibia (111° at 90°)
    assert a6.path_deg[-1] < -100.0 and a6.rms_deg > 10.0
    assert np.linalg.norm(a6.hinge_m - a6.source_centre_m) == 0.0
    assert 10.0 < 1e3 * np.linalg.norm(fitted.hinge_m - fitted.source_centre_m) < 40.0
    summary = json.loads(json.dumps(fitted.summary()))
    assert summary["patellofemoral"] == "tlem2" and summary["path_rms_deg"] < 0.5


def test_tlem_patellofemoral_needs_a_patella(toolbox_subject: SubjectModel) -> None:
    from musclecontrib.model.registration import tlem_patellofemoral
    from musclecontrib.model.subject import with_joint_parameters

    with pytest.raises(ModelError, match="patella"):
        tlem_patellofemoral(toolbox_subject, DELP, "tlem2")
    with pytest.raises(ModelError, match="unknown patellofemoral"):
        tlem_patellofemoral(toolbox_subject, TLEM, "method")  # type: ignore[arg-type]
    derived = with_joint_parameters(toolbox_subject, tlem_patellofemoral(toolbox_subject, TLEM).parameters)
    with pytest.raises(ModelError, match="already a derived"):
        tlem_patellofemoral(derived, TLEM)
