"""Joint centres and marker-built segment bases."""

from __future__ import annotations

import numpy as np
import pytest

from musclecontrib.errors import ModelError
from musclecontrib.model.landmarks import (
    foot_q,
    hip_joint_centre_harrington,
    pelvis_axes,
    pelvis_q,
    shank_q,
    thigh_q,
)


def _pelvis(n: int = 4):
    """An upright pelvis facing +X, Z up in the lab: PW = 240 mm, PD = 160 mm."""
    rasis = np.tile([0.0, -0.12, 1.0], (n, 1))
    lasis = np.tile([0.0, 0.12, 1.0], (n, 1))
    rpsis = np.tile([-0.16, -0.04, 1.0], (n, 1))
    lpsis = np.tile([-0.16, 0.04, 1.0], (n, 1))
    return rasis, lasis, rpsis, lpsis


def test_pelvis_axes_are_orthonormal_and_isb() -> None:
    origin, x, y, z = pelvis_axes(*_pelvis())
    np.testing.assert_allclose(origin[0], [0.0, 0.0, 1.0])
    # Lab: X forward, Y left, Z up. ISB pelvis: X anterior, Y superior, Z right.
    np.testing.assert_allclose(x[0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(y[0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(z[0], [0, -1, 0], atol=1e-12)


def test_harrington_offsets() -> None:
    hip_r = hip_joint_centre_harrington(*_pelvis(), side="right")
    hip_l = hip_joint_centre_harrington(*_pelvis(), side="left")
    pw, pd = 240.0, 160.0
    expected_r = np.array([(-0.24 * pd - 9.9), -(0.33 * pw + 7.3), 1000.0 + (-0.30 * pw - 10.9)]) / 1000.0
    np.testing.assert_allclose(hip_r[0], expected_r, atol=1e-12)
    np.testing.assert_allclose(hip_l[0, 1], -expected_r[1], atol=1e-12)


def test_implausible_pelvis_width_is_an_error() -> None:
    rasis, lasis, rpsis, lpsis = _pelvis()
    with pytest.raises(ModelError, match="pelvic width"):
        hip_joint_centre_harrington(rasis * 1000.0, lasis * 1000.0, rpsis * 1000.0, lpsis * 1000.0)


def test_segment_bases_follow_the_method() -> None:
    hip = np.array([[0.0, -0.09, 0.9]])
    fle, fme = np.array([[0.0, -0.14, 0.5]]), np.array([[0.0, -0.04, 0.5]])
    q = thigh_q(hip, fle, fme)
    u, rp, rd, w = q[:, :3], q[:, 3:6], q[:, 6:9], q[:, 9:]
    np.testing.assert_allclose(rd, [[0.0, -0.09, 0.5]])
    np.testing.assert_allclose(w, [[0.0, -1.0, 0.0]])  # medial -> lateral is -Y (right leg)
    np.testing.assert_allclose(u, [[1.0, 0.0, 0.0]], atol=1e-12)  # anterior
    assert abs(np.dot(u[0], rp[0] - rd[0])) < 1e-12
    qs = shank_q(rd, np.array([[0.0, -0.13, 0.1]]), np.array([[0.0, -0.05, 0.1]]))
    np.testing.assert_allclose(qs[0, :3], [1.0, 0.0, 0.0], atol=1e-12)
    qf = foot_q(
        qs[:, 6:9], np.array([[-0.05, -0.09, 0.05]]), np.array([[0.15, -0.06, 0.03]]), np.array([[0.13, -0.13, 0.03]])
    )
    np.testing.assert_allclose(np.linalg.norm(qf[0, :3]), 1.0)
    assert qf[0, 0] > 0.9  # u along the sole, anterior
    assert qf[0, 10] < 0  # w from 1st to 5th metatarsal: lateral (-Y here)
    qp = pelvis_q(*_pelvis(1), hip, hip * [1, -1, 1])
    np.testing.assert_allclose(qp[0, 6:9], [0.0, 0.0, 0.9])
