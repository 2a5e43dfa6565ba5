"""Tests of the landmark roles of a toolbox file's unlabelled markers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from musclecontrib.errors import ModelError
from musclecontrib.io import read_trial
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.registration import register_geometry, subject_targets
from musclecontrib.model.segments import SegmentGeometry, mean_n_from_positions
from musclecontrib.model.subject import build_subject_model_from_toolbox
from musclecontrib.model.toolbox_markers import toolbox_marker_roles


def _grand_challenge(name: str) -> Path:
    from conftest import shared_data_dir

    path = shared_data_dir() / "grand_challenge" / name
    if not path.exists():
        pytest.skip(f"reference data {path} is absent (set MUSCLECONTRIB_SHARED_DATA)")
    return path


def _roles(trial, segment: str) -> tuple[str, ...]:  # type: ignore[no-untyped-def]
    q, group = trial.segment_q[segment], trial.segment_markers_m[segment]
    n = np.stack([mean_n_from_positions(q, group[:, k]) for k in range(group.shape[1])])
    return toolbox_marker_roles(segment, n, SegmentGeometry.from_q(q, name=segment))


def test_gait2_roles_are_the_data_readme_landmarks(moissenet_gait: Path) -> None:
    trial = read_trial(moissenet_gait)
    assert _roles(trial, "foot") == ("calcaneus", "first_metatarsal_head", "fifth_metatarsal_head")
    assert _roles(trial, "shank") == ("fibular_head", "marker2", "lateral_malleolus", "medial_malleolus")
    assert _roles(trial, "thigh") == ("greater_trochanter", "marker2", "lateral_epicondyle", "medial_epicondyle")
    assert _roles(trial, "pelvis") == ("mid_psis", "asis_right", "asis_left")


@pytest.mark.parametrize("name", ["JW_GC1_ngait2.mat", "DM_GC2_dm_ngait4.mat"])
def test_grand_challenge_roles(name: str) -> None:
    """Another order and technical markers: the spines come first, the posterior marker
    last; no trochanter, fibular head or metatarsal-head markers."""
    trial = read_trial(_grand_challenge(name))
    assert _roles(trial, "pelvis") == ("asis_right", "asis_left", "mid_psis")
    assert _roles(trial, "thigh") == ("marker1", "marker2", "marker3", "lateral_epicondyle", "medial_epicondyle")
    assert _roles(trial, "shank") == ("marker1", "marker2", "marker3", "lateral_malleolus", "medial_malleolus")
    assert _roles(trial, "foot") == ("calcaneus", "marker2", "marker3", "marker4")


def test_roles_follow_the_markers_not_their_order(moissenet_gait: Path) -> None:
    trial = read_trial(moissenet_gait)
    for segment in ("foot", "shank", "thigh", "pelvis"):
        group = trial.segment_markers_m[segment]
        order = np.arange(group.shape[1])[::-1]
        shuffled = trial.replace(segment_markers_m={**trial.segment_markers_m, segment: group[:, order]})

        def landmark(roles: tuple[str, ...]) -> list[str]:
            return ["tracking" if r.startswith("marker") else r for r in roles]

        assert landmark(_roles(shuffled, segment)) == [landmark(_roles(trial, segment))[k] for k in order]


def test_bad_input() -> None:
    geometry = SegmentGeometry.orthonormal("thigh", 0.4)
    with pytest.raises(ModelError, match="unknown toolbox segment"):
        toolbox_marker_roles("arm", np.zeros((2, 3)), geometry)
    with pytest.raises(ModelError, match="finite"):
        toolbox_marker_roles("thigh", np.full((2, 3), np.nan), geometry)
    # two markers that are not a pair around rD: tracking markers only
    assert toolbox_marker_roles("thigh", np.array([[0.1, -0.5, 0.05], [0.1, -0.5, -0.05]]), geometry) == (
        "marker1",
        "marker2",
    )


def test_grand_challenge_registration_is_symmetric_and_uses_the_foot_w() -> None:
    """The left hip is the right one mirrored in the pelvis mid-plane, and the foot, which
    has no metatarsal-head markers, is turned by its w (METHOD.md §2)."""
    subject, _ = build_subject_model_from_toolbox(read_trial(_grand_challenge("DM_GC2_dm_ngait4.mat")))
    pelvis = subject_targets(subject)["pelvis"]
    np.testing.assert_allclose(pelvis["hip_left"], pelvis["hip_right"] * [1.0, 1.0, -1.0])
    registration = register_geometry(subject, load_geometry("tlem2"))
    foot = {c.label for c in registration.bones["foot"].correspondences}
    assert "first to fifth metatarsal head ↔ foot w" in foot and "first to fifth metatarsal head" not in foot
    # the pelvis is scaled by the distance between the hip centres, not by a skewed one
    assert 1.0 < registration.bones["pelvis"].scale < 1.35
    assert registration.bones["pelvis"].joint_residual_mm < 1.0


def test_gait2_keeps_its_metatarsal_direction(moissenet_gait: Path) -> None:
    subject, _ = build_subject_model_from_toolbox(read_trial(moissenet_gait))
    foot = {c.label for c in register_geometry(subject, load_geometry("tlem2")).bones["foot"].correspondences}
    assert "first to fifth metatarsal head" in foot and "first to fifth metatarsal head ↔ foot w" not in foot
