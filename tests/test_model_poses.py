"""Poses of the model built from the model alone: the neutral pose."""

from __future__ import annotations

import numpy as np

from musclecontrib.model.muscles import joint_angle_jacobian, neutral_pose
from musclecontrib.model.subject import SubjectModel

# the shared fixtures (subject, paths, cycle) of the muscle-geometry tests
pytest_plugins = ["muscle_fixtures"]


def test_neutral_pose(subject: SubjectModel) -> None:
    q, pelvis_q = neutral_pose(subject.model)
    assert np.max(np.abs(subject.model.phi(q, pelvis_q))) < 1e-11
    theta, _ = joint_angle_jacobian(subject.model, q[None], pelvis_q[None])
    np.testing.assert_allclose(theta, 0.0, atol=1e-9)
