"""The model's joint angles θ(Q), their gradient ∂θ/∂Q and the motions ∂Q/∂θ."""

from __future__ import annotations

import numpy as np

# helpers of the muscle-geometry tests
from muscle_fixtures import gait_angles

from musclecontrib.joint_angles import joint_angles_deg
from musclecontrib.model.muscles import constrained_motion, joint_angle_jacobian
from musclecontrib.model.segments import scs_axes
from musclecontrib.model.subject import SubjectModel

# the shared fixtures (subject, paths, cycle) of the muscle-geometry tests
pytest_plugins = ["muscle_fixtures"]


def test_knee_angle_is_the_kinematics_angle(subject: SubjectModel, cycle) -> None:
    q, pelvis_q = cycle
    model = subject.model
    theta, jac = joint_angle_jacobian(model, q, pelvis_q)
    knee = joint_angles_deg(model.scs_axes(q, "thigh"), model.scs_axes(q, "shank"), "knee")[:, 0]
    hip = joint_angles_deg(scs_axes(pelvis_q, model.segments["pelvis"]), model.scs_axes(q, "thigh"), "hip")
    np.testing.assert_allclose(np.degrees(theta[:, 3]), knee, atol=1e-9)
    np.testing.assert_allclose(np.degrees(theta[:, :3]), hip, atol=1e-9)
    np.testing.assert_allclose(
        np.degrees(theta[:, 3]), np.degrees(gait_angles(np.linspace(0, 1, 101))["knee_flexion"]), atol=1e-8
    )
    # analytic gradient (off the manifold too)
    rng = np.random.default_rng(1)
    dq = rng.normal(size=48) * 1e-7
    t_plus, _ = joint_angle_jacobian(model, q[40] + dq, pelvis_q[40])
    t_minus, _ = joint_angle_jacobian(model, q[40] - dq, pelvis_q[40])
    np.testing.assert_allclose((t_plus - t_minus)[0] / 2, jac[40] @ dq, atol=1e-12)


def test_constrained_motion_changes_one_angle(subject: SubjectModel, cycle) -> None:
    q, pelvis_q = cycle
    motion = constrained_motion(subject.model, q[::20], pelvis_q[::20])
    jac = subject.model.jacobian(q[::20], pelvis_q[::20])
    assert np.max(np.abs(jac @ motion)) < 1e-10
    _, dtheta = joint_angle_jacobian(subject.model, q[::20], pelvis_q[::20])
    np.testing.assert_allclose(dtheta @ motion, np.broadcast_to(np.eye(5), (len(motion), 5, 5)), atol=1e-9)
