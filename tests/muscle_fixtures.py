"""The synthetic subject, its compiled muscle paths and a gait cycle of configurations,
shared by the tests of the muscle geometry (paths, moment arms, angles, poses, report).

A test module registers the fixtures with ``pytest_plugins = ["muscle_fixtures"]`` (and
imports the helpers, ``gait_angles``, ``DELP``, ``TLEM``, by name); with module scope
each test module builds them once.

PYTEST_DONT_REWRITE: the module has no assertions, and a test module may import it by
name before another registers it as a plugin (pytest would warn that it cannot rewrite
a module already imported, an error under ``filterwarnings = error``).
"""

from __future__ import annotations

import numpy as np
import pytest

from musclecontrib import synthetic
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.muscles import MusclePaths, muscle_paths, pose_at_angles
from musclecontrib.model.subject import SubjectModel, build_subject_model

TLEM = load_geometry("tlem2")
DELP = load_geometry("delp1990")


@pytest.fixture(scope="module")
def subject() -> SubjectModel:
    return build_subject_model(synthetic.make_walking_trial(cycles=1))[0]


@pytest.fixture(scope="module")
def paths(subject: SubjectModel) -> dict[str, MusclePaths]:
    return {
        "tlem2": muscle_paths(subject, TLEM),
        "delp1990": muscle_paths(subject, DELP),
        "delp1990-tibia": muscle_paths(subject, DELP, quadriceps="tibia"),
    }


def gait_angles(phase: np.ndarray) -> dict[str, np.ndarray]:
    """Joint angles (rad) of a gait-like cycle, from the synthetic trial's curves."""
    deg = synthetic.joint_angles_deg(phase)
    return {
        "hip_flexion": np.radians(deg["hip_flexion"]),
        "hip_adduction": np.radians(4.0 * np.sin(2 * np.pi * phase)),
        "hip_internal_rotation": np.radians(5.0 * np.cos(2 * np.pi * phase)),
        "knee_flexion": np.radians(deg["knee_flexion"]),
        "ankle_dorsiflexion": np.radians(deg["ankle_dorsiflexion"]),
    }


@pytest.fixture(scope="module")
def cycle(subject: SubjectModel) -> tuple[np.ndarray, np.ndarray]:
    """101 configurations along a gait cycle, on the constraint manifold."""
    return pose_at_angles(subject.model, gait_angles(np.linspace(0.0, 1.0, 101)))
