"""Tests of the dynamics terms (METHOD.md §§5–7) through musclecontrib.dynamics: G, P,
N*, H/R, LG and the kinetic-energy checks; the re-exports of the split modules. The
null spaces and constraint splits: test_dynamics_null_space.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io
from scipy.spatial.transform import Rotation

from musclecontrib import dynamics as dy
from musclecontrib import (
    dynamics_energy,
    dynamics_inputs,
    dynamics_mass,
    dynamics_null_space,
    dynamics_wrenches,
    kinematics,
    pipeline,
    synthetic,
)
from musclecontrib.errors import ModelError
from musclecontrib.model.inertia import PATELLA_MASS_KG, SegmentInertia, segment_inertia
from musclecontrib.model.segments import (
    DYNAMIC_SEGMENTS,
    SegmentGeometry,
    interpolation_matrix,
    q_from_frame,
    segment_slice,
)
from musclecontrib.model.subject import build_subject_model

N_SEG = len(DYNAMIC_SEGMENTS)

#: The public names of musclecontrib.dynamics before the split, by their new home.
HOMES = {
    dynamics_mass: [
        "angular_velocity_matrix",
        "com_n",
        "gravity_forces",
        "mass_matrix",
        "pseudo_inertia",
        "segment_mass_matrix",
    ],
    dynamics_wrenches: [
        "COM_WRENCH_COLUMNS",
        "COP_WRENCH_COLUMNS",
        "com_wrench_matrix",
        "cop_wrench_matrix",
        "ground_reaction_forces",
    ],
    dynamics_null_space: ["DEFAULT_RANK_RTOL", "matrix_rank", "null_space", "split_constraints"],
    dynamics_energy: ["kinetic_energy", "rigid_body_kinetic_energy", "segment_velocities"],
}


# ------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def walk_trial():
    """One synthetic gait cycle (Z-up lab), markers prepared as the pipeline does."""
    trial = synthetic.make_walking_trial(cycles=1)
    return pipeline.prepare_markers(trial, pipeline.KinematicsSettings())


@pytest.fixture(scope="module")
def subject(walk_trial):
    subject, frames = build_subject_model(walk_trial)
    return subject, frames


@pytest.fixture(scope="module")
def assembled(subject, walk_trial):
    """MKO on every 8th frame of the synthetic cycle: (model, inertia, q, pelvis_q, frames)."""
    subj, frames = subject
    sel = np.arange(0, walk_trial.n_frames, 8)
    seg = frames.segment_q
    q0 = kinematics.initial_q(subj.model, seg["foot"][sel], seg["shank"][sel], seg["thigh"][sel])
    result = kinematics.solve_kinematics(subj.model, frames.markers_m[sel], seg["pelvis"][sel], q0)
    assert result.converged.all()
    return subj.model, subj.inertia, result.q, seg["pelvis"][sel], sel


def _random_rigid_states(geoms, inertia, n, seed):
    """Per segment, n random placements with rigid velocities and accelerations.

    Returns q, qdot, qddot (n, 48) and per segment (n, 4, 3): omega, alpha, v_com, a_com,
    and the rotations (n, 4, 3, 3).
    """
    rng = np.random.default_rng(seed)
    q = np.zeros((n, 48))
    qd = np.zeros((n, 48))
    qdd = np.zeros((n, 48))
    omega = rng.normal(size=(n, N_SEG, 3)) * 3.0
    alpha = rng.normal(size=(n, N_SEG, 3)) * 20.0
    v_p = rng.normal(size=(n, N_SEG, 3))
    a_p = rng.normal(size=(n, N_SEG, 3)) * 5.0
    rots = np.zeros((n, N_SEG, 3, 3))
    v_com = np.zeros((n, N_SEG, 3))
    a_com = np.zeros((n, N_SEG, 3))
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        g = geoms[name]
        rot = Rotation.random(n, random_state=seed + k).as_matrix()
        rots[:, k] = rot
        qi = q_from_frame(rng.normal(size=(n, 3)), rot, g)
        u, v, w = qi[:, 0:3], qi[:, 3:6] - qi[:, 6:9], qi[:, 9:12]
        om, al = omega[:, k], alpha[:, k]

        def vel(x, om=om):  # this segment's ω (bound: the loop rebinds it)
            return np.cross(om, x)

        def acc(x, om=om, al=al):
            return np.cross(al, x) + np.cross(om, np.cross(om, x))

        sl = segment_slice(name)
        q[:, sl] = qi
        qd[:, sl] = np.concatenate([vel(u), v_p[:, k], v_p[:, k] - vel(v), vel(w)], axis=1)
        qdd[:, sl] = np.concatenate([acc(u), a_p[:, k], a_p[:, k] - acc(v), acc(w)], axis=1)
        rho = rot @ np.asarray(inertia[name].com_scs_m)
        v_com[:, k] = v_p[:, k] + vel(rho)
        a_com[:, k] = a_p[:, k] + acc(rho)
    return dict(q=q, qdot=qd, qddot=qdd, omega=omega, alpha=alpha, v_com=v_com, a_com=a_com, rot=rots)


@pytest.fixture(scope="module")
def rigid(subject):
    subj, _ = subject
    return _random_rigid_states(subj.model.segments, subj.inertia, 50, seed=3)


# ------------------------------------------------------------------- G
def test_mass_matrix_symmetric_block_diagonal_psd(subject):
    subj, _ = subject
    g = dy.mass_matrix(subj.model, subj.inertia)
    assert g.shape == (48, 48)
    np.testing.assert_array_equal(g, g.T)
    for a in DYNAMIC_SEGMENTS:
        for b in DYNAMIC_SEGMENTS:
            if a != b:
                assert not np.any(g[segment_slice(a), segment_slice(b)])
    eig = np.linalg.eigvalsh(g)
    assert eig[0] > -1e-12 * eig[-1]
    # Rigid segments: positive definite blocks.
    for name in ("foot", "shank", "thigh"):
        sl = segment_slice(name)
        assert np.linalg.eigvalsh(g[sl, sl])[0] > 1e-6 * eig[-1]
    # Total mass: a common translation t of all points gives ½(Σm)|t|².
    t = np.array([0.3, -1.2, 0.7])
    qdot = np.tile(np.concatenate([np.zeros(3), t, t, np.zeros(3)]), N_SEG)
    total = sum(subj.inertia[s].mass_kg for s in DYNAMIC_SEGMENTS)
    assert dy.kinetic_energy(g, qdot) == pytest.approx(0.5 * total * t @ t, rel=1e-12)


def test_null_space_of_g_is_the_point_mass_patella(subject):
    """With a point-mass patella, G has rank 39: its null space is the 9-dimensional set
    of patella coordinates with N(nC)·Q̇_patella = 0 (the mass point does not move).
    Among the patella's 6 rigid motions, exactly the 3 rotations about the mass point
    are null; its 3 translations carry m|v|²."""
    subj, _ = subject
    g = dy.mass_matrix(subj.model, subj.inertia)
    eig, vec = np.linalg.eigh(g)
    null = vec[:, np.abs(eig) < 1e-10 * eig[-1]]
    assert null.shape[1] == 9
    pat = segment_slice("patella")
    outside = np.ones(48, dtype=bool)
    outside[pat] = False
    np.testing.assert_allclose(null[outside], 0.0, atol=1e-12)
    n_c = dy.com_n(subj.model.segments["patella"], subj.inertia["patella"])
    np.testing.assert_allclose(interpolation_matrix(n_c) @ null[pat], 0.0, atol=1e-12)
    np.testing.assert_allclose(subj.inertia["patella"].com_scs_m, 0.0)  # mass at rP (inertia.py)

    # Patella rigid motions: rotation about the mass point (rP) is null, translation is not.
    patella = subj.model.segments["patella"]
    rot = Rotation.from_rotvec([0.2, -0.4, 0.1]).as_matrix()
    qi = q_from_frame(np.zeros((1, 3)), rot[None], patella)[0]
    u, v, w = qi[0:3], qi[3:6] - qi[6:9], qi[9:12]
    om = np.array([1.0, -2.0, 0.5])
    spin = np.zeros(48)
    spin[pat] = np.concatenate([np.cross(om, u), np.zeros(3), -np.cross(om, v), np.cross(om, w)])
    np.testing.assert_allclose(g @ spin, 0.0, atol=1e-14)
    shift = np.zeros(48)
    vel = np.array([0.1, 0.2, -0.3])
    shift[pat] = np.concatenate([np.zeros(3), vel, vel, np.zeros(3)])
    assert dy.kinetic_energy(g, shift) == pytest.approx(0.5 * PATELLA_MASS_KG * vel @ vel, rel=1e-12)


def _point_cloud(inertia: SegmentInertia):
    """Six point masses with the same mass, CoM and inertia tensor (SCS, from rP)."""
    m = inertia.mass_kg
    i_c = inertia.inertia_com_scs_kgm2
    second = 0.5 * np.trace(i_c) * np.eye(3) - i_c
    lam, e = np.linalg.eigh(second)
    a = np.sqrt(3.0 * lam / m)
    points = [inertia.com_scs_m + sgn * a[k] * e[:, k] for k in range(3) for sgn in (1, -1)]
    return np.array(points), np.full(6, m / 6)


@pytest.mark.parametrize("name", ["foot", "shank", "thigh"])
def test_segment_mass_matrix_equals_sum_over_point_masses(subject, name):
    """G_i = Σ_j m_j N(n_j)ᵀN(n_j) for a point-mass cloud with the same m, rC and I_C:
    an independent check of the block formulas, including the non-orthogonal foot."""
    subj, _ = subject
    geom, inertia = subj.model.segments[name], subj.inertia[name]
    points, masses = _point_cloud(inertia)
    reference = sum(
        mj * interpolation_matrix(geom.B_inv @ p).T @ interpolation_matrix(geom.B_inv @ p)
        for p, mj in zip(points, masses, strict=True)
    )
    got = dy.segment_mass_matrix(geom, inertia)
    np.testing.assert_allclose(got, reference, rtol=1e-10, atol=1e-14)
    # The authors' public code puts I_C where the second moment belongs: that G differs
    # (and the tests above show ours is the kinetic energy).
    b_inv = geom.B_inv
    faulty_j = (
        b_inv
        @ (inertia.inertia_com_scs_kgm2 + inertia.mass_kg * np.outer(inertia.com_scs_m, inertia.com_scs_m))
        @ b_inv.T
    )
    assert not np.allclose(faulty_j, dy.pseudo_inertia(geom, inertia), rtol=1e-3)


def test_pseudo_inertia_rejects_unphysical_tensor():
    geom = SegmentGeometry.orthonormal("thigh", 0.4)
    bad = SegmentInertia(8.0, np.zeros(3), np.diag([0.01, 0.01, 0.05]))  # 0.05 > 0.01 + 0.01
    with pytest.raises(ModelError, match="thigh inertia tensor is not physical"):
        dy.pseudo_inertia(geom, bad)
    with pytest.raises(ModelError, match="mass must be positive"):
        dy.segment_mass_matrix(geom, SegmentInertia(0.0, np.zeros(3), np.eye(3) * 1e-3))


# ---------------------------------------------------------- energies, N*, LG
def test_kinetic_energy_equals_rigid_body_energy(subject, rigid):
    subj, _ = subject
    g = dy.mass_matrix(subj.model, subj.inertia)
    t_g = dy.kinetic_energy(g, rigid["qdot"])
    # Independent: ½m|v_C|² + ½ωᵀ(R I_C Rᵀ)ω with the ω and v_C used to build Q̇.
    expected = np.zeros(len(t_g))
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        m, i_c = subj.inertia[name].mass_kg, subj.inertia[name].inertia_com_scs_kgm2
        i_lab = rigid["rot"][:, k] @ i_c @ np.swapaxes(rigid["rot"][:, k], 1, 2)
        om = rigid["omega"][:, k]
        expected += 0.5 * m * np.sum(rigid["v_com"][:, k] ** 2, axis=1)
        expected += 0.5 * np.einsum("ni,nij,nj->n", om, i_lab, om)
    np.testing.assert_allclose(t_g, expected, rtol=1e-10)
    np.testing.assert_allclose(
        dy.rigid_body_kinetic_energy(rigid["q"], rigid["qdot"], subj.model, subj.inertia), expected, rtol=1e-10
    )
    v_com, omega = dy.segment_velocities(rigid["q"], rigid["qdot"], subj.model, subj.inertia)
    np.testing.assert_allclose(v_com, rigid["v_com"], atol=1e-12)
    np.testing.assert_allclose(omega, rigid["omega"], atol=1e-11)


@pytest.mark.parametrize("name", DYNAMIC_SEGMENTS)
def test_angular_velocity_matrix(subject, rigid, name):
    """METHOD.md §5: N*ᵀ = MN·(B*)⁻¹ gives (N*ᵀM)·Q̇ = M·ω (the foot is non-orthogonal)."""
    k = DYNAMIC_SEGMENTS.index(name)
    sl = segment_slice(name)
    n_star = dy.angular_velocity_matrix(rigid["q"][:, sl])
    assert n_star.shape == (len(rigid["q"]), 3, 12)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", n_star, rigid["qdot"][:, sl]), rigid["omega"][:, k], atol=1e-11)
    assert dy.angular_velocity_matrix(rigid["q"][0, sl]).shape == (3, 12)


def test_dalembert_g_qddot_equals_newton_euler_wrench(subject, rigid):
    """For rigid Q̈ and any rigid virtual velocity δQ̇: δQ̇ᵀ·G·Q̈ = δQ̇ᵀ·LG·Y with
    Y_i = (m a_C, I α + ω × I ω) — G is the mass matrix of the Newton–Euler equations and
    LG maps the CoM wrenches consistently (patella: no moment)."""
    subj, _ = subject
    g = dy.mass_matrix(subj.model, subj.inertia)
    lg = dy.com_wrench_matrix(rigid["q"], subj.model, subj.inertia)
    n = len(rigid["q"])
    y = np.zeros((n, 24))
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        m, i_c = subj.inertia[name].mass_kg, subj.inertia[name].inertia_com_scs_kgm2
        i_lab = rigid["rot"][:, k] @ i_c @ np.swapaxes(rigid["rot"][:, k], 1, 2)
        om, al = rigid["omega"][:, k], rigid["alpha"][:, k]
        y[:, 6 * k : 6 * k + 3] = m * rigid["a_com"][:, k]
        y[:, 6 * k + 3 : 6 * k + 6] = np.einsum("nij,nj->ni", i_lab, al) + np.cross(
            om, np.einsum("nij,nj->ni", i_lab, om)
        )
    rng = np.random.default_rng(11)  # other rigid (virtual) velocities at the same configuration
    dq = _rigid_velocities_at(rigid["q"], rng.normal(size=(n, N_SEG, 3)), rng.normal(size=(n, N_SEG, 3)))
    lhs = np.einsum("ni,ij,nj->n", dq, g, rigid["qddot"])
    rhs = np.einsum("ni,nij,nj->n", dq, lg, y)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-12)


def _rigid_velocities_at(q, omega, v_p):
    """Rigid Q̇ at configuration q (n, 48) for angular velocities and rP velocities (n, 4, 3)."""
    qd = np.zeros_like(q)
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        sl = segment_slice(name)
        qi = q[:, sl]
        u, v, w = qi[:, 0:3], qi[:, 3:6] - qi[:, 6:9], qi[:, 9:12]
        om = omega[:, k]
        qd[:, sl] = np.concatenate([np.cross(om, u), v_p[:, k], v_p[:, k] - np.cross(om, v), np.cross(om, w)], axis=1)
    return qd


def test_com_wrench_matrix_virtual_power(subject, rigid):
    subj, _ = subject
    lg = dy.com_wrench_matrix(rigid["q"], subj.model, subj.inertia)
    assert lg.shape == (len(rigid["q"]), 48, 24)
    assert len(dy.COM_WRENCH_COLUMNS) == 24
    rng = np.random.default_rng(5)
    y = rng.normal(size=(len(rigid["q"]), 24)) * 50
    power = np.einsum("nij,nj,ni->n", lg, y, rigid["qdot"])
    expected = np.zeros(len(power))
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        expected += np.sum(y[:, 6 * k : 6 * k + 3] * rigid["v_com"][:, k], axis=1)
        if name != "patella":
            expected += np.sum(y[:, 6 * k + 3 : 6 * k + 6] * rigid["omega"][:, k], axis=1)
    np.testing.assert_allclose(power, expected, rtol=1e-10, atol=1e-9)
    k_pat = DYNAMIC_SEGMENTS.index("patella")
    assert not np.any(lg[:, :, 6 * k_pat + 3 : 6 * k_pat + 6])  # point mass: no moment columns
    # LG maps into range(G), so Q̈ = G⁺·LG·Y solves G·Q̈ = LG·Y exactly (METHOD.md §7).
    g = dy.mass_matrix(subj.model, subj.inertia)
    np.testing.assert_allclose(g @ np.linalg.pinv(g, rcond=1e-10) @ lg, lg, atol=1e-9)
    # Each segment's columns act on its own block only.
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        other = np.ones(48, dtype=bool)
        other[segment_slice(name)] = False
        assert not np.any(lg[:, other, 6 * k : 6 * k + 6])


# ----------------------------------------------------------------- gravity
def test_gravity_power_and_frames(subject, rigid):
    subj, _ = subject
    gravity = np.array([0.0, 0.0, -9.81])
    p = dy.gravity_forces(subj.model, subj.inertia, gravity)
    assert p.shape == (48,)
    power = rigid["qdot"] @ p
    masses = np.array([subj.inertia[s].mass_kg for s in DYNAMIC_SEGMENTS])
    expected = np.einsum("k,nki,i->n", masses, rigid["v_com"], gravity)
    np.testing.assert_allclose(power, expected, rtol=1e-12, atol=1e-12)
    # Per-frame gravity (e.g. another lab's vertical) gives per-frame P.
    per_frame = dy.gravity_forces(subj.model, subj.inertia, np.stack([gravity, -9.81 * np.array([0, 1.0, 0])]))
    assert per_frame.shape == (2, 48)
    np.testing.assert_allclose(per_frame[0], p)
    assert not np.allclose(per_frame[1], p)
    with pytest.raises(ModelError, match="gravity"):
        dy.gravity_forces(subj.model, subj.inertia, [0.0, -9.81])


# ------------------------------------------------------------- ground reaction
def test_cop_wrench_virtual_power(subject, rigid):
    """R·Q̇ = F·v_CoP + M·ω, v_CoP the velocity of the foot point at the CoP."""
    subj, _ = subject
    rng = np.random.default_rng(8)
    n = len(rigid["q"])
    foot = segment_slice("foot")
    k = DYNAMIC_SEGMENTS.index("foot")
    cop = rigid["q"][:, foot][:, 3:6] + rng.normal(size=(n, 3)) * 0.1
    force = rng.normal(size=(n, 3)) * 300
    moment = rng.normal(size=(n, 3)) * 10
    h = dy.cop_wrench_matrix(rigid["q"], cop)
    assert h.shape == (n, 48, 6)
    other = np.ones(48, dtype=bool)
    other[foot] = False
    assert not np.any(h[:, other])
    np.testing.assert_allclose(h, dy.cop_wrench_matrix(rigid["q"][:, foot], cop))
    r = dy.ground_reaction_forces(rigid["q"], cop, force, moment)
    np.testing.assert_allclose(r, np.einsum("nij,nj->ni", h, np.concatenate([force, moment], axis=1)))
    om = rigid["omega"][:, k]
    v_p = rigid["qdot"][:, foot][:, 3:6]
    v_cop = v_p + np.cross(om, cop - rigid["q"][:, foot][:, 3:6])
    expected = np.sum(force * v_cop, axis=1) + np.sum(moment * om, axis=1)
    np.testing.assert_allclose(np.sum(r * rigid["qdot"], axis=1), expected, rtol=1e-10, atol=1e-9)
    # A pure force through rP gives N_Pᵀ F (rP block only).
    r_p = dy.ground_reaction_forces(rigid["q"][:1], rigid["q"][:1, 3:6], force[:1], np.zeros((1, 3)))
    np.testing.assert_allclose(r_p[0, 3:6], force[0], rtol=1e-12)
    np.testing.assert_allclose(np.delete(r_p[0], [3, 4, 5]), 0.0, atol=1e-10)


def test_ground_reaction_unloaded_frames_and_errors(subject, rigid):
    q = rigid["q"][:3]
    cop = q[:, 3:6].copy()
    cop[1] = np.nan
    force = np.ones((3, 3))
    moment = np.ones((3, 3))
    moment[1] = np.nan
    r = dy.ground_reaction_forces(q, cop, force, moment)
    assert np.all(r[1] == 0.0) and np.all(np.isfinite(r))
    assert np.any(r[0])
    force[2] = np.nan
    with pytest.raises(ModelError, match=r"not finite where the CoP is defined, frames \[2\]"):
        dy.ground_reaction_forces(q, cop, force, moment)
    with pytest.raises(ModelError, match="frame counts differ"):
        dy.ground_reaction_forces(q, cop[:2], force[:2], moment[:2])


def test_ground_reaction_on_synthetic_plate(assembled, walk_trial):
    """Only stance frames get a ground reaction; its rP-block equals the force when the
    wrench is reduced to rP (the u, rD, w blocks carry the moment)."""
    model, inertia, q, pelvis_q, sel = assembled
    plate = walk_trial.plates[0]
    r = dy.ground_reaction_forces(q, plate.cop_m[sel], plate.force_n[sel], plate.free_moment_nm[sel])
    loaded = np.all(np.isfinite(plate.cop_m[sel]), axis=1)
    assert loaded.any() and (~loaded).any()
    assert not np.any(r[~loaded])
    assert np.all(np.abs(r[loaded]).max(axis=1) > 0)
    assert not np.any(r[:, 12:])


def test_kinetic_energy_on_assembled_gait(assembled, walk_trial):
    """½Q̇ᵀGQ̇ = Σ ½m|v_C|² + ½ωᵀI_Cω for the MKO output's velocities projected on K·Q̇ = 0."""
    model, inertia, q, pelvis_q, sel = assembled
    dt = 8.0 / walk_trial.point_rate_hz
    qdot_fd = np.gradient(q, dt, axis=0)
    z, _ = dy.null_space(model.jacobian(q, pelvis_q))
    qdot = np.einsum("nij,nkj,nk->ni", z, z, qdot_fd)
    g = dy.mass_matrix(model, inertia)
    t_g = dy.kinetic_energy(g, qdot)
    t_rb = dy.rigid_body_kinetic_energy(q, qdot, model, inertia)
    np.testing.assert_allclose(t_g, t_rb, rtol=1e-8)
    assert 1.0 < np.max(t_g) < 200.0  # J: a leg in swing at walking speed


# --------------------------------------------------------- authors' inertia
def _file_inertia(path: Path):
    data = scipy.io.loadmat(path, squeeze_me=False, struct_as_record=False)
    seg = data["Segment"][0]
    out = {}
    for k, name in ((1, "foot"), (2, "shank"), (3, "thigh")):
        s = seg[k]
        out[name] = SegmentInertia(
            float(np.asarray(s.m).squeeze()),
            np.asarray(s.rCs, dtype=float).reshape(3),
            np.asarray(s.Is, dtype=float).reshape(3, 3),
        )
    return out


def test_authors_inertial_data_against_ours(moissenet_gait):
    """gait2.mat's Segment(k).m/rCs/Is against Dumas (2007) with our segment lengths.

    Findings (reported): masses agree; the thigh agrees exactly; the shank differs only
    in the Y–Z product of inertia (the file uses r_yz = 5 % of L, METHOD.md's table 4 %);
    the foot values are Dumas-like for a foot length of ≈ 0.093 m, not the 0.122 m of
    |rP − rD| (ankle centre to the metatarsal heads' mid-point) that our model uses.
    """
    from musclecontrib import io
    from musclecontrib.model.subject import build_subject_model_from_toolbox

    trial = io.read_trial(moissenet_gait)
    subj, _ = build_subject_model_from_toolbox(trial)
    theirs = _file_inertia(moissenet_gait)
    ours = subj.inertia
    for name in ("foot", "shank", "thigh"):
        assert theirs[name].mass_kg == pytest.approx(ours[name].mass_kg, rel=1e-9)
        geom = subj.model.segments[name]
        g_theirs = dy.segment_mass_matrix(geom, theirs[name])  # physical tensors: no error
        assert np.linalg.eigvalsh(g_theirs)[0] > 0

    geom = subj.model.segments["thigh"]
    np.testing.assert_allclose(
        dy.segment_mass_matrix(geom, theirs["thigh"]), dy.segment_mass_matrix(geom, ours["thigh"]), rtol=1e-6, atol=1e-9
    )

    shank_l = subj.model.segments["shank"].length_m
    np.testing.assert_allclose(theirs["shank"].com_scs_m, ours["shank"].com_scs_m, rtol=1e-6)
    diff = theirs["shank"].inertia_com_scs_kgm2 - ours["shank"].inertia_com_scs_kgm2
    diff[1, 2] = diff[2, 1] = 0.0
    np.testing.assert_allclose(diff, 0.0, atol=1e-8)
    m = ours["shank"].mass_kg
    assert theirs["shank"].inertia_com_scs_kgm2[1, 2] == pytest.approx(m * (0.05 * shank_l) ** 2, rel=1e-3)
    assert ours["shank"].inertia_com_scs_kgm2[1, 2] == pytest.approx(m * (0.04 * shank_l) ** 2, rel=1e-9)

    ratio = np.linalg.norm(theirs["foot"].com_scs_m) / np.linalg.norm(ours["foot"].com_scs_m)
    foot_l = subj.model.segments["foot"].length_m
    assert foot_l == pytest.approx(0.122, abs=1e-3)
    assert ratio * foot_l == pytest.approx(0.093, abs=0.001)
    implied = segment_inertia("foot", "male", subj.body_mass_kg, ratio * foot_l)
    np.testing.assert_allclose(theirs["foot"].com_scs_m, implied.com_scs_m, rtol=0.01, atol=2e-5)
    np.testing.assert_allclose(theirs["foot"].inertia_com_scs_kgm2, implied.inertia_com_scs_kgm2, rtol=0.1, atol=1e-5)


# ------------------------------------------------------------ the split modules
@pytest.mark.parametrize("home, name", [(home, name) for home, names in HOMES.items() for name in names])
def test_every_public_name_is_reexported_from_its_home(home, name):
    """dynamics.py was split by topic; what users import from it stays there, the very
    objects of the modules that define them."""
    assert getattr(dy, name) is getattr(home, name)


def test_all_lists_exactly_the_public_names():
    assert sorted(dy.__all__) == sorted(name for names in HOMES.values() for name in names)
    for home, names in HOMES.items():
        assert sorted(home.__all__) == sorted(names), home.__name__
    assert dy.SegmentSource is dynamics_inputs.SegmentSource  # the type of the segments arguments
