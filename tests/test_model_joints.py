"""Constraint rows of the lower-limb model: exact derivatives, DoF, multiplier conventions."""

from __future__ import annotations

import numpy as np
import pytest
from model_fixtures import HIP_N, SEGMENTS  # noqa: E402
from model_fixtures import MARKERS as _ALL_MARKERS  # noqa: E402

from musclecontrib.errors import ModelError
from musclecontrib.kinematics import project_to_constraints
from musclecontrib.model.joints import (
    FORCES_OF_INTEREST,
    JointParameters,
    LowerLimbModel,
    joint_alignment_from_q,
)
from musclecontrib.model.poses import reference_q
from musclecontrib.model.segments import (
    interpolation_matrix,
    n_from_scs,
    q_from_frame,
    segment_slice,
)

MARKERS = {seg: items for seg, items in _ALL_MARKERS.items() if seg != "pelvis"}


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_model(ankle: str = "parallel", **kwargs) -> LowerLimbModel:
    return LowerLimbModel.build(SEGMENTS, HIP_N, MARKERS, ankle=ankle, **kwargs)


def pelvis_at(origin=(0.1, 0.9, 0.05), rot: np.ndarray | None = None) -> np.ndarray:
    rot = np.eye(3) if rot is None else rot
    return q_from_frame(np.asarray(origin)[None], rot[None], SEGMENTS["pelvis"])


def reference(model: LowerLimbModel, pelvis_q: np.ndarray, rot: np.ndarray | None = None) -> np.ndarray:
    return reference_q(model, model.hip_centre(pelvis_q), np.eye(3) if rot is None else rot)


def flexed(
    model: LowerLimbModel, pelvis_q: np.ndarray, knee_deg: float, ankle_deg: float = 0.0, hip_deg: float = 0.0
) -> np.ndarray:
    """An assembled configuration near the given joint angles (projected onto φ = 0)."""
    thigh_rot = rot_z(np.radians(hip_deg))
    q = reference(model, pelvis_q, thigh_rot)
    shank_rot = thigh_rot @ rot_z(-np.radians(knee_deg))
    foot_rot = shank_rot @ rot_z(np.radians(ankle_deg))
    thigh = q[:, segment_slice("thigh")]
    shank = q_from_frame(thigh[:, 6:9], shank_rot[None], model.segments["shank"])
    foot = q_from_frame(shank[:, 6:9], foot_rot[None], model.segments["foot"])
    q[:, segment_slice("shank")], q[:, segment_slice("foot")] = shank, foot
    from musclecontrib.model.poses import initial_patella_q

    q[:, segment_slice("patella")] = initial_patella_q(model, thigh, shank)
    q, ok = project_to_constraints(model, q, pelvis_q)
    assert ok.all()
    return q


# ------------------------------------------------------------------ structure
def test_row_counts_names_and_dof() -> None:
    model = make_model()
    assert model.n_rows == 43 and model.dof == 5
    assert len(set(model.row_names)) == 43
    assert model.forces_of_interest == FORCES_OF_INTEREST and len(FORCES_OF_INTEREST) == 19
    assert model.select(["knee.acl", "hip.contact.y"]).tolist() == [
        model.row_names.index("knee.acl"),
        model.row_names.index("hip.contact.y"),
    ]
    assert model.constraints.row("thigh.rigid.vv").kind == "bone"
    assert model.constraints.row("ankle.contact.y").frame == "foot"
    with pytest.raises(ModelError, match="knee.xcl"):
        model.select(["knee.xcl"])
    universal = make_model("universal")
    assert universal.n_rows == 42 and universal.dof == 6
    assert "ankle.tical" not in universal.row_names and len(universal.forces_of_interest) == 17


@pytest.mark.parametrize("ankle", ["parallel", "universal"])
def test_reference_pose_is_assembled_and_rank_gives_the_dof(ankle: str) -> None:
    model = make_model(ankle)
    pelvis = pelvis_at()
    q = reference(model, pelvis, rot_z(0.3))
    assert np.abs(model.phi(q, pelvis)).max() < 1e-12
    for knee in (0.0, 30.0, 60.0):
        qf = flexed(model, pelvis, knee, ankle_deg=10.0, hip_deg=20.0)
        assert np.abs(model.phi(qf, pelvis)).max() < 1e-12
        assert np.linalg.matrix_rank(model.jacobian(qf, pelvis)[0]) == 48 - model.dof


def test_bad_build_inputs_are_refused() -> None:
    with pytest.raises(ModelError, match="pelvis"):
        LowerLimbModel.build({k: v for k, v in SEGMENTS.items() if k != "pelvis"}, HIP_N, MARKERS)
    with pytest.raises(ModelError, match="duplicate"):
        LowerLimbModel.build(SEGMENTS, HIP_N, {"foot": [("A", (0, 0, 0))], "shank": [("A", (0, 0, 0))]})
    with pytest.raises(ModelError, match="ankle"):
        make_model("hinge")
    with pytest.raises(ModelError, match="rotation"):
        make_model(alignment={"knee": 2 * np.eye(3)})


# --------------------------------------------------------------- derivatives
@pytest.mark.parametrize("ankle", ["parallel", "universal"])
def test_jacobian_hessian_and_jdot_match_finite_differences(ankle: str) -> None:
    model = make_model(
        ankle,
        alignment={
            "knee": rot_z(0.1) @ np.array([[np.cos(0.3), 0, np.sin(0.3)], [0, 1, 0], [-np.sin(0.3), 0, np.cos(0.3)]])
        },
    )
    rng = np.random.default_rng(10)
    q = rng.normal(scale=0.3, size=(2, 48))
    p = rng.normal(scale=0.3, size=(2, 12))
    k = model.jacobian(q, p)
    h = 1e-6
    fd = np.empty_like(k)
    for i in range(48):
        dq = np.zeros(48)
        dq[i] = h
        fd[:, :, i] = (model.phi(q + dq, p) - model.phi(q - dq, p)) / (2 * h)
    assert np.allclose(k, fd, rtol=1e-6, atol=1e-8 * np.abs(k).max())
    # Hessians: H_k = dK_k/dQ
    hess = model.constraints.H
    for i in range(0, 48, 5):
        dq = np.zeros(48)
        dq[i] = h
        fd_k = (model.jacobian(q + dq, p) - model.jacobian(q - dq, p)) / (2 * h)
        assert np.allclose(fd_k, np.broadcast_to(hess[:, :, i], fd_k.shape), atol=1e-7)
    lam = rng.normal(size=(2, model.n_rows))
    assert np.allclose(model.hessian_sum(lam)[1], np.einsum("k,kij->ij", lam[1], hess))
    # K̇·Q̇ with a moving pelvis
    qd, pd = rng.normal(size=(2, 48)), rng.normal(size=(2, 12))
    dk = (model.jacobian(q + h * qd, p + h * pd) - model.jacobian(q - h * qd, p - h * pd)) / (2 * h)
    assert np.allclose(model.jdot_qdot(qd, pd), np.einsum("nki,ni->nk", dk, qd), atol=1e-7)
    dk0 = (model.jacobian(q + h * qd, p) - model.jacobian(q - h * qd, p)) / (2 * h)
    assert np.allclose(model.jdot_qdot(qd), np.einsum("nki,ni->nk", dk0, qd), atol=1e-7)
    # second time derivative of φ along a trajectory: K·Q̈ + K_P·P̈ + żᵀMż
    qdd, pdd = rng.normal(size=(2, 48)), rng.normal(size=(2, 12))

    def phi_t(t: float) -> np.ndarray:
        return model.phi(q + t * qd + 0.5 * t**2 * qdd, p + t * pd + 0.5 * t**2 * pdd)

    h2 = 1e-4
    phi_tt = (phi_t(h2) - 2 * phi_t(0.0) + phi_t(-h2)) / h2**2
    cons = model.constraints
    expected = (
        np.einsum("nki,ni->nk", k, qdd)
        + np.einsum("nki,ni->nk", cons.jacobian_prescribed(q, p), pdd)
        + cons.velocity_product(qd, pd)
    )
    assert np.allclose(phi_tt, expected, atol=1e-5 * np.abs(expected).max())


def test_quadratic_decomposition_g_and_c() -> None:
    model = make_model()
    rng = np.random.default_rng(11)
    q, p = rng.normal(size=(3, 48)), rng.normal(size=(3, 12))
    cons = model.constraints
    phi = 0.5 * np.einsum("ni,kij,nj->nk", q, cons.H, q) + np.einsum("nki,ni->nk", cons.g(p), q) + cons.c(p)
    assert np.allclose(phi, model.phi(q, p))
    # only the hip rows depend on the pelvis
    moving = np.flatnonzero(np.abs(cons.jacobian_prescribed(q, p)).max(axis=(0, 2)) > 0)
    assert [model.row_names[i] for i in moving] == ["hip.contact.x", "hip.contact.y", "hip.contact.z"]


# --------------------------------------------------------- multiplier conventions
def point_force(model: LowerLimbModel, segment: str, s, origin: str, force) -> np.ndarray:
    """Generalised force (48,) of a lab ``force`` at an SCS point of ``segment``."""
    f = np.zeros(48)
    n = n_from_scs(model.segments[segment], s, origin)
    f[segment_slice(segment)] = interpolation_matrix(n).T @ np.asarray(force, dtype=float)
    return f


def static_multipliers(
    model: LowerLimbModel, q: np.ndarray, pelvis: np.ndarray, external: np.ndarray
) -> dict[str, float]:
    """Solve the static equilibrium ``Kᵀλ + f_ext = 0`` (exactly solvable or the test fails)."""
    k = model.jacobian(q, pelvis)[0]
    lam, *_ = np.linalg.lstsq(k.T, -external, rcond=None)
    assert np.allclose(k.T @ lam, -external, atol=1e-9), "load not statically admissible"
    return dict(zip(model.row_names, lam, strict=True))


def only(lam: dict[str, float], expected: dict[str, float]) -> None:
    for name, value in lam.items():
        assert value == pytest.approx(expected.get(name, 0.0), abs=1e-9), name


@pytest.fixture(scope="module")
def assembled():
    model = make_model()
    pelvis = pelvis_at()
    q = reference(model, pelvis)  # thigh SCS = lab axes; Y up
    return model, pelvis, q


def test_bone_and_hip_multipliers_of_a_vertical_thigh_loaded_at_the_knee(assembled) -> None:
    model, pelvis, q = assembled
    thigh = model.segments["thigh"]
    up = np.array([0.0, 1.0, 0.0])
    # 100 N pushing the knee end towards the hip: femur compressed, pushes the pelvis up
    lam = static_multipliers(model, q, pelvis, point_force(model, "thigh", np.zeros(3), "distal", 100 * up))
    assert np.isclose(np.linalg.norm(q[0, 36 + 3 : 36 + 6] - q[0, 36 + 6 : 36 + 9]), thigh.length_m)
    only(lam, {"thigh.rigid.vv": 100.0, "hip.contact.y": 100.0})
    # 100 N pulling the knee end down (a hanging weight): traction, pelvis pulled down
    lam = static_multipliers(model, q, pelvis, point_force(model, "thigh", np.zeros(3), "distal", -100 * up))
    only(lam, {"thigh.rigid.vv": -100.0, "hip.contact.y": -100.0})


def test_shank_and_patella_bone_rows_are_compression_positive(assembled) -> None:
    model, pelvis, q = assembled
    rot = model.scs_axes(q, "shank")[0]
    y = rot[:, 1]
    f = point_force(model, "shank", np.zeros(3), "proximal", -50 * y) + point_force(
        model, "shank", np.zeros(3), "distal", 50 * y
    )
    only(static_multipliers(model, q, pelvis, f), {"shank.rigid.vv": 50.0})
    yp = model.scs_axes(q, "patella")[0][:, 1]
    f = point_force(model, "patella", np.zeros(3), "proximal", 20 * yp) + point_force(
        model, "patella", np.zeros(3), "distal", -20 * yp
    )
    only(static_multipliers(model, q, pelvis, f), {"patella.rigid.vv": -20.0})


def test_ligament_and_tendon_multipliers_are_tensions(assembled) -> None:
    model, pelvis, q = assembled
    p = JointParameters()
    r_f = interpolation_matrix(n_from_scs(model.segments["thigh"], p.femur_acl, "distal")) @ q[0, 36:48]
    r_t = interpolation_matrix(n_from_scs(model.segments["shank"], p.tibia_acl)) @ q[0, 12:24]
    e = (r_t - r_f) / np.linalg.norm(r_t - r_f)  # femur → tibia
    # pull the two insertions apart with 30 N (a weight hanging on the ligament)
    f = point_force(model, "thigh", p.femur_acl, "distal", -30 * e) + point_force(
        model, "shank", p.tibia_acl, "proximal", 30 * e
    )
    only(static_multipliers(model, q, pelvis, f), {"knee.acl": 30.0})
    # the patellar tendon
    r_p = q[0, 24 + 6 : 24 + 9]
    r_tt = interpolation_matrix(n_from_scs(model.segments["shank"], p.tibia_tendon)) @ q[0, 12:24]
    e = (r_tt - r_p) / np.linalg.norm(r_tt - r_p)
    f = point_force(model, "patella", np.zeros(3), "distal", -40 * e) + point_force(
        model, "shank", p.tibia_tendon, "proximal", 40 * e
    )
    only(static_multipliers(model, q, pelvis, f), {"patellar_tendon": 40.0})


def test_tibiofemoral_contact_multiplier_is_compression(assembled) -> None:
    model, pelvis, q = assembled
    p = JointParameters()
    y = model.scs_axes(q, "shank")[0][:, 1]
    # press the medial condyle onto the plateau with 200 N
    f = point_force(model, "thigh", p.femur_medial_condyle, "distal", -200 * y) + point_force(
        model, "shank", p.tibia_medial_contact, "proximal", 200 * y
    )
    only(static_multipliers(model, q, pelvis, f), {"knee.medial_contact": 200.0})


def test_ankle_and_patellofemoral_3d_forces_act_on_the_proximal_segment(assembled) -> None:
    model, pelvis, q = assembled
    p = JointParameters()
    rot_f = model.scs_axes(q, "foot")[0]
    load = np.array([10.0, 300.0, -20.0])  # foot SCS: mostly along Y (compression)
    force_on_foot = rot_f @ load  # the ground pushes the foot up, the tibia pushes it down
    f = point_force(model, "foot", p.foot_sphere_centre, "proximal", force_on_foot) + point_force(
        model, "shank", p.foot_sphere_centre, "distal", -force_on_foot
    )
    lam = static_multipliers(model, q, pelvis, f)
    # the foot pushes the tibia with +force_on_foot: components in the foot SCS
    only(lam, {"ankle.contact.x": 10.0, "ankle.contact.y": 300.0, "ankle.contact.z": -20.0})
    # patellofemoral: the patella is pressed back onto the femur (compression: X < 0)
    rot_p = model.scs_axes(q, "patella")[0]
    press = rot_p @ np.array([-150.0, 0.0, 0.0])
    f = point_force(model, "patella", p.patella_hinge, "proximal", press) + point_force(
        model, "thigh", p.femur_hinge, "distal", -press
    )
    lam = static_multipliers(model, q, pelvis, f)
    only(lam, {"patellofemoral.hinge.x": -150.0})


def test_hip_force_components_are_in_the_thigh_scs() -> None:
    model = make_model()
    pelvis = pelvis_at(rot=rot_z(0.4))
    q = reference(model, pelvis, rot_z(0.7))  # thigh flexed: its SCS is not the lab's
    rot_t = model.scs_axes(q, "thigh")[0]
    load = np.array([-30.0, 500.0, 40.0])  # femur-on-pelvis force, thigh SCS
    # a force on the thigh at the hip centre pushing it into the pelvis, balanced by the
    # pelvis only: the femur transmits it to the pelvis
    f = point_force(model, "thigh", np.zeros(3), "proximal", rot_t @ load)
    only(
        static_multipliers(model, q, pelvis, f), {"hip.contact.x": -30.0, "hip.contact.y": 500.0, "hip.contact.z": 40.0}
    )


def test_joint_alignment_recovers_a_known_offset() -> None:
    model = make_model()
    rng = np.random.default_rng(12)
    torsion = np.array([[np.cos(0.35), 0, np.sin(0.35)], [0, 1, 0], [-np.sin(0.35), 0, np.cos(0.35)]])
    thigh_rot = np.stack([rot_z(a) for a in rng.uniform(-0.5, 0.5, 5)])
    shank_rot = thigh_rot @ np.stack([rot_z(-a) for a in rng.uniform(0, 1, 5)]) @ torsion
    thigh = q_from_frame(rng.normal(size=(5, 3)), thigh_rot, model.segments["thigh"])
    shank = q_from_frame(rng.normal(size=(5, 3)), shank_rot, model.segments["shank"])
    a = joint_alignment_from_q(thigh, model.segments["thigh"], shank, model.segments["shank"])
    assert np.allclose(a, torsion, atol=1e-12)
    aligned = make_model(alignment={"knee": a})
    pelvis = pelvis_at()
    q = reference(aligned, pelvis)
    assert np.abs(aligned.phi(q, pelvis)).max() < 1e-12


# ------------------------------------------------------------------ ankle points
@pytest.mark.parametrize("ankle", ["parallel", "universal"])
def test_shifted_ankle_points_move_the_foot_rotation_centre_not_the_dof(ankle: str) -> None:
    from dataclasses import replace

    shift = (-0.0005, -0.025, 0.001)
    shifted = make_model(ankle, parameters=replace(JointParameters(), ankle_points_offset_m=shift))
    base = make_model(ankle)
    pelvis = pelvis_at()
    # the reference pose is still assembled (tibial and talar points move together)
    q = reference(shifted, pelvis, rot_z(0.3))
    assert np.abs(shifted.phi(q, pelvis)).max() < 1e-12
    qf = flexed(shifted, pelvis, 30.0, ankle_deg=15.0)
    assert np.linalg.matrix_rank(shifted.jacobian(qf, pelvis)[0]) == 48 - shifted.dof == 48 - base.dof
    # the shifted sphere centre (shank side) coincides with the foot side at any pose ...
    p = shifted.parameters
    centre = np.asarray(p.shank_sphere_centre if ankle == "parallel" else (0.0, 0.0, 0.0)) + shift
    shank_pt = n_from_scs(shifted.segments["shank"], centre, "distal")
    foot_pt = n_from_scs(shifted.segments["foot"], centre, "proximal")
    r_shank = interpolation_matrix(shank_pt) @ qf[0, segment_slice("shank")]
    r_foot = interpolation_matrix(foot_pt) @ qf[0, segment_slice("foot")]
    assert np.linalg.norm(r_shank - r_foot) < 1e-9
    # ... and the unshifted one does not: the foot now rotates about a point 25 mm lower
    base_pt = np.asarray(p.shank_sphere_centre if ankle == "parallel" else (0.0, 0.0, 0.0))
    r0s = interpolation_matrix(n_from_scs(shifted.segments["shank"], base_pt, "distal")) @ qf[0, segment_slice("shank")]
    r0f = interpolation_matrix(n_from_scs(shifted.segments["foot"], base_pt, "proximal")) @ qf[0, segment_slice("foot")]
    assert np.linalg.norm(r0s - r0f) > 1e-3
    if ankle == "parallel":  # ligament lengths do not change
        assert p.tical_length_m == pytest.approx(JointParameters().tical_length_m)
        assert p.cafil_length_m == pytest.approx(JointParameters().cafil_length_m)
