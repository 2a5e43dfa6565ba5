"""The joints' constants and choices (METHOD.md §3): the reference-pose distances, the
ankle-point placements, and the names the joints module re-exports."""

from __future__ import annotations

import numpy as np
import pytest

from musclecontrib.errors import ModelError
from musclecontrib.model import joint_parameters, joints
from musclecontrib.model.joint_parameters import (
    DELP_MALLEOLI_TO_TALUS_M,
    DELP_SHANK_LENGTH_M,
    JointParameters,
    ankle_points_offset,
    resolve_ankle_points,
)


def test_joint_constants_at_the_reference_pose() -> None:
    p = JointParameters()
    assert p.medial_radius_m == pytest.approx(0.0208)
    assert p.lateral_radius_m == pytest.approx(0.0196)
    assert p.acl_length_m == pytest.approx(0.03970, abs=5e-6)
    assert p.pcl_length_m == pytest.approx(0.02544, abs=5e-6)
    assert p.mcl_length_m == pytest.approx(0.08722, abs=5e-6)
    assert np.linalg.norm(p.patella_axis) == pytest.approx(1.0)


def test_authors_offset_is_delps_talus_origin_scaled_to_the_shank() -> None:
    assert np.allclose(ankle_points_offset("method", 0.4), 0.0)
    # Delp 1990: talus origin 26.6 mm below and 0.5 mm behind the mid-malleoli, shank 391.4 mm
    assert DELP_MALLEOLI_TO_TALUS_M * 1e3 == pytest.approx([-0.5, -26.6, 0.0], abs=1e-9)
    assert DELP_SHANK_LENGTH_M == pytest.approx(0.39143, abs=1e-5)
    half = ankle_points_offset("authors_offset", DELP_SHANK_LENGTH_M / 2)
    assert half * 1e3 == pytest.approx([-0.25, -13.3, 0.0], abs=1e-9)
    with pytest.raises(ModelError, match="ankle points"):
        ankle_points_offset("talus", 0.4)
    with pytest.raises(ModelError, match="shank length"):
        ankle_points_offset("authors_offset", float("nan"))


def test_auto_ankle_points_follow_the_geometry() -> None:
    assert resolve_ankle_points("auto", "tlem2") == "tlem_talocrural"
    assert resolve_ankle_points("auto", "delp1990") == "authors_offset"
    assert resolve_ankle_points("auto", "another") == "method"
    assert resolve_ankle_points("authors_offset", "tlem2") == "authors_offset"
    with pytest.raises(ModelError, match="resolve_ankle_points"):
        ankle_points_offset("auto", 0.4)


#: Every name musclecontrib.model.joints had before the constants moved here.
MOVED = (
    "ANKLE_POINTS",
    "DELP_MALLEOLI_TO_TALUS_M",
    "DELP_SHANK_LENGTH_M",
    "GEOMETRY_ANKLE_POINTS",
    "PATELLA_LENGTH_M",
    "PATELLOFEMORAL",
    "AnkleModel",
    "AnklePoints",
    "JointParameters",
    "Patellofemoral",
    "ankle_points_offset",
    "hinge_axis",
    "joint_alignment_from_q",
    "resolve_ankle_points",
    "universal_ankle_angle_from_q",
)


@pytest.mark.parametrize("name", MOVED)
def test_the_joints_module_still_exports_the_parameters(name: str) -> None:
    """``musclecontrib.model.joints`` keeps the names that moved here: the same objects."""
    assert getattr(joints, name) is getattr(joint_parameters, name)
