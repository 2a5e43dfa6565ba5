"""Tests of the subject-specific tibiofemoral contact points option."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from musclecontrib.cli import app
from musclecontrib.errors import ModelError
from musclecontrib.io import read_trial
from musclecontrib.model.joints import JointParameters
from musclecontrib.model.knee_contact import knee_contact_parameters
from musclecontrib.pipeline import KinematicsSettings, run_kinematics

METHOD_POINTS = {
    "tibia_medial_contact_mm": [-5.0, -20.2, -22.3],
    "tibia_lateral_contact_mm": [5.0, -20.2, 22.3],
    "femur_medial_condyle_mm": [-5.0, 0.6, -22.3],
    "femur_lateral_condyle_mm": [5.0, -0.6, 22.3],
}


def _write(tmp_path: Path, points: dict, name: str = "knee.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps({"description": "test", "source": "METHOD.md §3", **points}))
    return path


def test_method_points_give_the_default_parameters(tmp_path: Path) -> None:
    params = knee_contact_parameters(_write(tmp_path, METHOD_POINTS))
    default = JointParameters()
    for field in ("tibia_medial_contact", "tibia_lateral_contact", "femur_medial_condyle", "femur_lateral_condyle"):
        np.testing.assert_allclose(getattr(params, field), getattr(default, field), atol=1e-12)
    assert params.medial_radius_m == pytest.approx(0.0208, abs=2e-4)


def test_other_points_move_the_contacts_and_radii(tmp_path: Path) -> None:
    points = dict(METHOD_POINTS, tibia_medial_contact_mm=[-2.0, -25.2, -25.0], femur_medial_condyle_mm=[-2.0, 0.0, -25.0])
    params = knee_contact_parameters(_write(tmp_path, points))
    assert params.tibia_medial_contact == pytest.approx((-0.002, -0.0252, -0.025))
    assert params.medial_radius_m == pytest.approx(0.0252)
    assert params.lateral_radius_m == pytest.approx(JointParameters().lateral_radius_m)
    assert params.tibia_acl == JointParameters().tibia_acl  # the ligaments keep METHOD.md's


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"tibia_medial_contact_mm": None}, "'tibia_medial_contact_mm' is missing"),
        ({"tibia_medial_contact_mm": [1.0, 2.0]}, "three finite numbers"),
        ({"femur_lateral_condyle_mm": [5.0, "x", 22.3]}, "three finite numbers"),
        ({"tibia_lateral_contact_mm": [5.0, -20.2, -22.3]}, "lateral Z > 0"),
        ({"femur_medial_condyle_mm": [-5.0, 200.0, -22.3]}, "expected 1-100 mm"),
    ],
)
def test_bad_files_are_named(tmp_path: Path, change: dict, message: str) -> None:
    points = {k: v for k, v in {**METHOD_POINTS, **change}.items() if v is not None}
    with pytest.raises(ModelError, match=rf"bad\.json: .*{message}"):
        knee_contact_parameters(_write(tmp_path, points, "bad.json"))
    with pytest.raises(ModelError, match="not found"):
        knee_contact_parameters(tmp_path / "absent.json")


def test_the_model_uses_the_points(tmp_path: Path, moissenet_gait: Path) -> None:
    points = dict(METHOD_POINTS, tibia_lateral_contact_mm=[5.0, -20.2, 26.0], femur_lateral_condyle_mm=[5.0, -0.6, 26.0])
    settings = KinematicsSettings(knee_contact_points=str(_write(tmp_path, points)))
    kin = run_kinematics(read_trial(moissenet_gait), settings=settings)
    params = kin.subject.model.parameters
    assert params.tibia_lateral_contact == pytest.approx((0.005, -0.0202, 0.026))
    assert kin.result.converged.all()
    assert settings.to_dict()["knee_contact_points"] == settings.knee_contact_points


def test_cli_refuses_a_bad_file_in_one_line(tmp_path: Path, moissenet_gait: Path) -> None:
    bad = _write(tmp_path, {k: v for k, v in METHOD_POINTS.items() if k != "femur_medial_condyle_mm"}, "bad.json")
    result = CliRunner().invoke(app, ["kinematics", str(moissenet_gait), "--knee-contact-points", str(bad)])
    assert result.exit_code == 2
    assert "bad.json" in result.output and "femur_medial_condyle_mm" in result.output and "Traceback" not in result.output
