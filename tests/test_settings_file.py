"""settings.toml: every run's whole settings, read back to the same value; --config
replays a run exactly and command-line options override it (settings_file.py)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import xarray as xr
from click.testing import CliRunner

from musclecontrib.cli import app
from musclecontrib.errors import MuscleContribError
from musclecontrib.settings import AnalysisSettings, preset_settings
from musclecontrib.settings_file import SETTINGS_FILE, read_settings_file, settings_document, write_settings_file
from musclecontrib.stage_data import KinematicsSettings

runner = CliRunner()


@pytest.mark.parametrize(
    "settings",
    [
        AnalysisSettings(),
        preset_settings("moissenet2017", kinematics={"side": "left", "knee_contact_points": None}),
        AnalysisSettings(
            kinematics=KinematicsSettings(leg_length_m=0.9, protocol="plug-in-gait"), emg_mapping="/x/map.json"
        ),
    ],
    ids=["defaults", "preset", "measurements"],
)
def test_the_file_reads_back_to_the_same_settings(tmp_path: Path, settings: AnalysisSettings) -> None:
    path = write_settings_file(settings, tmp_path / SETTINGS_FILE)
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    assert "kinematics.knee_contact_points" in raw["unset"]  # TOML has no null: named instead
    assert AnalysisSettings.from_dict(read_settings_file(path)) == settings
    assert set(settings_document(settings)) >= {"kinematics", "optimisation", "contributions", "geometry", "unset"}


def test_a_hand_written_file_sets_what_it_names(tmp_path: Path) -> None:
    path = tmp_path / "lab.toml"
    path.write_text(
        '[kinematics]\nprotocol = "plug-in-gait"\nmarker_cutoff_hz = 8.0\n\n[optimisation]\nmuscle_cost = "muscle"\n',
        encoding="utf-8",
    )
    given = read_settings_file(path)
    settings = AnalysisSettings.from_dict(given)
    assert (settings.kinematics.protocol, settings.kinematics.marker_cutoff_hz) == ("plug-in-gait", 8.0)
    assert settings.optimisation.muscle_cost == "muscle"
    assert settings.contributions == AnalysisSettings().contributions


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[kinematic]\nside = 'left'\n", "unknown entries kinematic"),
        ("[kinematics]\nsides = 'left'\n", "[kinematics] has no setting sides"),
        ("[kinematics\n", "not valid TOML"),
        ("unset = ['nothing.at_all']\n", "unset names 'nothing.at_all'"),
        ("preset = 'paper2099'\n", "unknown preset"),
    ],
)
def test_a_bad_file_is_one_line_naming_it(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(MuscleContribError, match=r"bad\.toml") as error:
        read_settings_file(path)
    assert words in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(MuscleContribError, match="no such file"):
        read_settings_file(tmp_path / "absent.toml")


def test_a_run_replayed_from_its_settings_file_is_identical(tmp_path: Path, moissenet_gait: Path) -> None:
    """gait2.mat analysed with non-default options; `analyse --config DIR/settings.toml`
    (no other option) writes an identical results.nc; an option given beside --config
    overrides the file."""
    trial = moissenet_gait
    first = runner.invoke(
        app,
        [
            "analyse",
            str(trial),
            "--out",
            str(tmp_path / "a"),
            "--muscle-cost",
            "muscle",
            "--contribution-metric",
            "gauss",
            "--grf-filter",
            "kinetics",
            "--mass",
            "70",
        ],
    )
    assert first.exit_code == 0, first.output
    config = tmp_path / "a" / SETTINGS_FILE
    assert config.is_file()
    again = runner.invoke(
        app, ["analyse", str(trial), "--out", str(tmp_path / "b"), "--config", str(config), "--mass", "70"]
    )
    assert again.exit_code == 0, again.output
    with xr.open_dataset(tmp_path / "a" / "results.nc") as a, xr.open_dataset(tmp_path / "b" / "results.nc") as b:
        xr.testing.assert_identical(a.drop_vars("qp_solve_time"), b.drop_vars("qp_solve_time"))
    assert (tmp_path / "b" / SETTINGS_FILE).read_text() == config.read_text()
    override = runner.invoke(
        app,
        [
            "analyse",
            str(trial),
            "--out",
            str(tmp_path / "c"),
            "--config",
            str(config),
            "--mass",
            "70",
            "--muscle-cost",
            "lines",
        ],
    )
    assert override.exit_code == 0, override.output
    written = AnalysisSettings.from_dict(read_settings_file(tmp_path / "c" / SETTINGS_FILE))
    assert written.optimisation.muscle_cost == "lines" and written.contributions.metric == "gauss"
    assert written.kinematics.grf_filter == "kinetics"
