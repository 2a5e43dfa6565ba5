"""The block factorisation of the constraint Jacobian and the null-space Newton step."""

from __future__ import annotations

import numpy as np
import pytest
from model_fixtures import HIP_N, MARKERS, SEGMENTS

from musclecontrib.kinematic_nullspace import (
    extreme_eigenvalues,
    factor,
    newton_step,
    reduced,
    row_blocks,
    whole_factor,
)
from musclecontrib.kinematics import initial_q, project_to_constraints
from musclecontrib.model.constraints import QuadraticConstraints
from musclecontrib.model.joints import N_Q, LowerLimbModel
from musclecontrib.model.segments import DYNAMIC_SEGMENTS, q_from_frame, segment_slice

COLUMNS = [np.arange(N_Q)[segment_slice(name)] for name in DYNAMIC_SEGMENTS]


@pytest.fixture(scope="module")
def model() -> LowerLimbModel:
    return LowerLimbModel.build(SEGMENTS, HIP_N, MARKERS)


@pytest.fixture(scope="module")
def jacobians(model):
    """Jacobians at assembled poses and at poses 0.01 away from the constraints."""
    rng = np.random.default_rng(4)
    n = 40
    pelvis = np.tile(np.concatenate([[1, 0, 0], [0, 0.9, 0], [0, 0.9, -0.1], [0, 0, 1]]), (n, 1)).astype(float)
    rot = np.eye(3)
    thigh = np.tile(q_from_frame(np.array([0.0, 0.8, 0.08]), rot, model.segments["thigh"]), (n, 1))
    shank = np.tile(q_from_frame(thigh[0, 6:9], rot @ model.alignment["knee"], model.segments["shank"]), (n, 1))
    foot = np.tile(q_from_frame(shank[0, 6:9], rot, model.segments["foot"]), (n, 1))
    q = initial_q(model, foot, shank, thigh) + 0.02 * rng.standard_normal((n, N_Q))
    q, _ = project_to_constraints(model, q, pelvis)
    q[n // 2 :] += 0.01 * rng.standard_normal((n - n // 2, N_Q))
    k = model.constraints.jacobian(q, pelvis)
    sv = np.linalg.svd(k, compute_uv=False)
    usual = sv[:, 0] / sv[:, -1] < 1e4  # a few random poses are near singular: not what MKO meets
    assert usual[: n // 2].sum() >= 10 and usual[n // 2 :].sum() >= 10
    return k[usual]


def test_the_rows_of_one_segment_are_found(model) -> None:
    blocks = row_blocks(model.constraints, COLUMNS)
    assert blocks is not None
    names = model.constraints.row_names
    own = [np.arange(model.constraints.n_rows)[r] for r in blocks.rows]
    assert [[names[k] for k in rows] for rows in own[:3]] == [
        [f"{seg}.rigid.{s}" for s in ("uu", "uv", "uw", "vv", "vw", "ww")] for seg in ("foot", "shank", "patella")
    ]
    assert [names[k] for k in own[3]][6:] == ["hip.contact.x", "hip.contact.y", "hip.contact.z"]
    # rigid-body rows segment by segment, then the hip's: the factorisation's order is the model's
    np.testing.assert_array_equal(blocks.perm, np.arange(model.constraints.n_rows))


def _check_same_factorisation(k: np.ndarray, blocks) -> None:
    fb, fw = factor(k, blocks), whole_factor(k)
    fz = factor(k, blocks, range_space=False)  # the curvature test's: the same Z and |R_ii|
    np.testing.assert_array_equal(fz.z, fb.z)
    np.testing.assert_array_equal(fz.diag, fb.diag)
    kt = np.swapaxes(k, 1, 2)[:, :, fb.perm]
    m = k.shape[1]
    np.testing.assert_allclose(
        np.swapaxes(fb.z, 1, 2) @ fb.z, np.broadcast_to(np.eye(N_Q - m), (len(k), N_Q - m, N_Q - m)), atol=1e-14
    )
    np.testing.assert_allclose(np.swapaxes(fb.y, 1, 2) @ fb.y, np.broadcast_to(np.eye(m), (len(k), m, m)), atol=1e-14)
    assert np.abs(k @ fb.z).max() < 1e-14 * np.abs(k).max()
    # Y·R = K[perm]ᵀ through the two triangular solves
    x = np.random.default_rng(1).standard_normal((len(k), m))
    ktx = (kt @ x[..., None])[..., 0]
    np.testing.assert_allclose(fb.solve_r((np.swapaxes(fb.y, 1, 2) @ ktx[..., None])[..., 0]), x, atol=1e-9)
    if np.array_equal(fb.perm, fw.perm):  # the same QR up to signs: the same |R_ii| (the rank test)
        np.testing.assert_allclose(fb.diag, fw.diag, rtol=1e-10)
    # the reduced Hessian's eigenvalues do not depend on the orthonormal basis (both bases
    # are null(K) to rounding times the condition of K)
    sv = np.linalg.svd(k, compute_uv=False)
    bound = 1e-15 * (sv[:, 0] / sv[:, -1])[:, None]
    rng = np.random.default_rng(2)
    h = rng.standard_normal((len(k), N_Q, N_Q))
    h = h + np.swapaxes(h, 1, 2)
    eig_b, eig_w = np.linalg.eigvalsh(reduced(fb.z, h)), np.linalg.eigvalsh(reduced(fw.z, h))
    assert np.all(np.abs(eig_b - eig_w) <= bound * np.abs(h).max(axis=(1, 2))[:, None])
    # and the Newton step is the full KKT solution, as with the whole QR
    h = h + 50.0 * np.eye(N_Q)
    f = rng.standard_normal((len(k), N_Q + m))
    step_b, ok_b = newton_step(fb, h, reduced(fb.z, h), f)
    step_w, ok_w = newton_step(fw, h, reduced(fw.z, h), f)
    assert ok_b.all() and ok_w.all()
    kkt = np.zeros((len(k), N_Q + m, N_Q + m))
    kkt[:, :N_Q, :N_Q], kkt[:, :N_Q, N_Q:], kkt[:, N_Q:, :N_Q] = h, np.swapaxes(k, 1, 2), k
    full = np.linalg.solve(kkt, -f[..., None])[..., 0]
    scale = np.abs(full).max(axis=1, keepdims=True)
    np.testing.assert_allclose(step_b / scale, full / scale, atol=1e-9)
    np.testing.assert_allclose(step_b / scale, step_w / scale, atol=1e-9)
    low_b, top_b = extreme_eigenvalues(reduced(fb.z, h))
    low_w, top_w = extreme_eigenvalues(reduced(fw.z, h))
    assert np.all(np.abs(low_b - low_w) <= bound[:, 0] * top_w) and np.all(np.abs(top_b - top_w) <= bound[:, 0] * top_w)


def test_the_block_factorisation_is_the_whole_qr(model, jacobians) -> None:
    _check_same_factorisation(jacobians, row_blocks(model.constraints, COLUMNS))


def _permuted(cons: QuadraticConstraints, order: np.ndarray) -> QuadraticConstraints:
    return QuadraticConstraints(tuple(cons.rows[i] for i in order), cons.M[order], cons.n_q, cons.n_p)


def test_rows_in_another_order_and_a_segment_without_own_rows(model, jacobians) -> None:
    cons = model.constraints
    order = np.random.default_rng(3).permutation(cons.n_rows)
    blocks = row_blocks(_permuted(cons, order), COLUMNS)
    assert blocks is not None and not np.array_equal(blocks.perm, np.arange(cons.n_rows))
    _check_same_factorisation(jacobians[:, order], blocks)
    # without the foot's rigid-body rows: the foot's 12 columns all go to the coupled QR
    keep = np.array([i for i, name in enumerate(cons.row_names) if not name.startswith("foot.rigid")])
    blocks = row_blocks(_permuted(cons, keep), COLUMNS)
    assert blocks is not None and blocks.sizes[0] == (0, 12)
    _check_same_factorisation(jacobians[:, keep], blocks)


def test_no_split_falls_back_to_the_whole_qr(model, jacobians) -> None:
    cons = model.constraints
    coupled = np.array([i for i, name in enumerate(cons.row_names) if ".rigid." not in name and "hip." not in name])
    assert row_blocks(_permuted(cons, coupled), COLUMNS) is None
    # more coupled rows than the columns the blocks leave: K is rank deficient by its shape
    assert row_blocks(cons, [np.arange(12)]) is None
    # all rows one block (no coupled rows): the block QR is the whole QR
    blocks = row_blocks(cons, [np.arange(N_Q)])
    assert blocks is not None and blocks.sizes == ((cons.n_rows, N_Q),)
    _check_same_factorisation(jacobians, blocks)
