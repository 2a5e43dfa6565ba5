"""The constraint splits and batched null-space bases (musclecontrib.dynamics_null_space,
METHOD.md §§6–7): bases and ranks of random and constraint matrices, the complete-QR
route against the SVD and its fall-back, K1/K2 and the reduced rank of Zᵀ·K1ᵀ."""

from __future__ import annotations

import numpy as np
import pytest

from musclecontrib import kinematics, pipeline, synthetic
from musclecontrib.dynamics_null_space import _lq_path, matrix_rank, null_space, split_constraints
from musclecontrib.errors import ModelError
from musclecontrib.model.joints import FORCES_OF_INTEREST
from musclecontrib.model.subject import build_subject_model


@pytest.fixture(scope="module")
def assembled():
    """MKO on every 8th frame of one synthetic gait cycle (markers prepared as the pipeline
    does): (model, inertia, q, pelvis_q, frames), as test_dynamics.py's fixture."""
    trial = pipeline.prepare_markers(synthetic.make_walking_trial(cycles=1), pipeline.KinematicsSettings())
    subj, frames = build_subject_model(trial)
    sel = np.arange(0, trial.n_frames, 8)
    seg = frames.segment_q
    q0 = kinematics.initial_q(subj.model, seg["foot"][sel], seg["shank"][sel], seg["thigh"][sel])
    result = kinematics.solve_kinematics(subj.model, frames.markers_m[sel], seg["pelvis"][sel], q0)
    assert result.converged.all()
    return subj.model, subj.inertia, result.q, seg["pelvis"][sel], sel


def test_null_space_random_and_errors():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(7, 5, 3)) @ rng.normal(size=(7, 3, 9))  # rank 3
    z, rank = null_space(a)
    assert z.shape == (7, 9, 6)
    np.testing.assert_array_equal(rank, 3)
    np.testing.assert_allclose(a @ z, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.swapaxes(z, 1, 2) @ z, np.broadcast_to(np.eye(6), (7, 6, 6)), atol=1e-12)
    z1, r1 = null_space(a[0])
    assert z1.shape == (9, 6) and int(r1) == 3
    b = a.copy()
    b[4] = rng.normal(size=(5, 9))  # rank 5 in frame 4
    with pytest.raises(ModelError, match=r"frames \[4\] differ from rank 3"):
        null_space(b)
    zb, rb = null_space(b, dim=4)
    assert zb.shape == (7, 9, 4) and rb[4] == 5
    np.testing.assert_allclose(b @ zb, 0.0, atol=1e-12)
    c = a.copy()
    c[2, 0, 0] = np.nan
    zc, rc = null_space(c)
    assert rc[2] == -1 and np.all(np.isnan(zc[2])) and np.all(np.isfinite(zc[[0, 1, 3]]))
    np.testing.assert_array_equal(matrix_rank(a), 3)
    with pytest.raises(ModelError, match="dim must lie"):
        null_space(a, dim=10)


def test_null_space_qr_route_is_the_svd_basis(assembled):
    """K2 (24×48, full row rank): the complete QR of K2ᵀ gives the SVD's basis, signs included."""
    model, _, q, pelvis_q, _ = assembled
    _, k2, _, _ = split_constraints(model, q, pelvis_q)
    m = k2.shape[1]
    assert _lq_path(m, 48)
    z, rank = null_space(k2)
    vt = np.linalg.svd(k2, full_matrices=True)[2]
    np.testing.assert_allclose(z, np.swapaxes(vt[:, m:], 1, 2), rtol=0.0, atol=1e-13)
    np.testing.assert_array_equal(rank, m)
    k = k2.copy()
    k[1, 0, 0] = np.nan
    zn, rn = null_space(k)
    assert rn[1] == -1 and np.all(np.isnan(zn[1]))
    np.testing.assert_array_equal(zn[[0, 2]], z[[0, 2]])
    np.testing.assert_array_equal(rn[[0, 2]], m)


def test_null_space_qr_route_and_its_fallback_on_random_matrices():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 4, 12))
    z, rank = null_space(a)
    vt = np.linalg.svd(a, full_matrices=True)[2]
    np.testing.assert_allclose(z, np.swapaxes(vt[:, 4:], 1, 2), rtol=0.0, atol=1e-13)
    np.testing.assert_array_equal(rank, 4)
    zd, _ = null_space(a, dim=8)  # the same basis when dim is the full-row-rank one
    np.testing.assert_array_equal(zd, z)
    z1, r1 = null_space(a[0])
    np.testing.assert_array_equal(z1, z[0])
    assert int(r1) == 4
    # a frame below the rank tolerance is not certified: the SVD decides, as before
    b = a.copy()
    b[2, 1] = b[2, 0] + 1e-12 * rng.normal(size=12)
    with pytest.raises(ModelError, match=r"frames \[2\] differ from rank 4"):
        null_space(b)
    zb, rb = null_space(b, dim=8)
    assert rb[2] == 3 and np.all(rb[[0, 1, 3, 4, 5]] == 4)
    np.testing.assert_allclose(zb[[0, 1, 3]], z[[0, 1, 3]], rtol=0.0, atol=1e-13)
    # not wide enough for gesdd's LQ route (c < 11m/6): the SVD
    c = rng.normal(size=(3, 6, 9))
    assert not _lq_path(6, 9)
    zc, rc = null_space(c)
    np.testing.assert_array_equal(zc, np.swapaxes(np.linalg.svd(c, full_matrices=True)[2][:, 6:], 1, 2))
    np.testing.assert_array_equal(rc, 6)
    with pytest.raises(ModelError, match="rank tolerance"):
        null_space(a, rtol=0.0)


def test_full_constraint_null_space_is_five_dof(assembled):
    model, _, q, pelvis_q, _ = assembled
    k = model.jacobian(q, pelvis_q)
    z, rank = null_space(k)
    assert z.shape == (len(q), 48, 5) and model.dof == 5
    np.testing.assert_array_equal(rank, 43)
    np.testing.assert_allclose(k @ z, 0.0, atol=1e-10)
    s = np.linalg.svd(k, compute_uv=False)
    assert np.min(s[:, -1] / s[:, 0]) > 1e-4  # far from the rank tolerance


def test_split_constraints_and_reduced_rank(assembled):
    """METHOD.md §6 check: Zᵀ K1ᵀ (Z = null(K2)) has full column rank 19."""
    model, _, q, pelvis_q, _ = assembled
    k1, k2, idx1, idx2 = split_constraints(model, q, pelvis_q)
    assert k1.shape == (len(q), 19, 48) and k2.shape == (len(q), model.n_rows - 19, 48)
    assert tuple(model.row_names[i] for i in idx1) == FORCES_OF_INTEREST
    assert sorted(np.concatenate([idx1, idx2]).tolist()) == list(range(model.n_rows))
    k = model.jacobian(q, pelvis_q)
    np.testing.assert_array_equal(k1, k[:, idx1])
    np.testing.assert_array_equal(k2, k[:, idx2])
    z, rank = null_space(k2)
    assert z.shape == (len(q), 48, 24)
    reduced = np.swapaxes(z, 1, 2) @ np.swapaxes(k1, 1, 2)  # (n, 24, 19)
    np.testing.assert_array_equal(matrix_rank(reduced), 19)
    s = np.linalg.svd(reduced, compute_uv=False)
    assert np.min(s[:, -1] / s[:, 0]) > 1e-4
    k1b, _, _, _ = split_constraints(model, q, pelvis_q, names=["hip.contact.y", "knee.acl"])
    np.testing.assert_array_equal(k1b, k[:, model.select(["hip.contact.y", "knee.acl"])])
    with pytest.raises(ModelError, match="unknown constraint rows: nope"):
        split_constraints(model, q, pelvis_q, names=["nope"])
