"""Settings of a whole analysis: resolution of the geometry-dependent choices, round trip."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from musclecontrib.settings import AnalysisSettings, preset_settings
from musclecontrib.stage_data import KinematicsSettings


@pytest.mark.parametrize(("geometry", "expected"), [("tlem2", "tlem_talocrural"), ("delp1990", "authors_offset")])
def test_auto_ankle_points_follow_the_geometry(geometry: str, expected: str) -> None:
    settings = AnalysisSettings(kinematics=KinematicsSettings(ankle_points="auto"), geometry=geometry)
    assert settings.kinematics.ankle_points == expected
    # Recorded resolved, so that a result says where the mechanism was.
    assert AnalysisSettings.from_dict(json.loads(json.dumps(settings.to_dict()))).to_dict() == settings.to_dict()
    # The default is 'auto' (docs/default_choice.md; before the defaults changed: METHOD.md's
    # "method"), which stays the moissenet2017 preset's.
    assert KinematicsSettings().ankle_points == "auto"
    assert AnalysisSettings(geometry=geometry).kinematics.ankle_points == expected
    assert preset_settings("moissenet2017").kinematics.ankle_points == "method"


def test_auto_ankle_points_analyse_as_the_placement_they_name(moissenet_gait: Path, tmp_path: Path) -> None:
    from click.testing import CliRunner

    from musclecontrib.cli import app

    def run(*options: str) -> dict:
        result = CliRunner().invoke(
            app, ["analyse", str(moissenet_gait), "--out", str(tmp_path / "_".join(options)), "--json", *options]
        )
        assert result.exit_code == 0, result.output
        return json.loads(result.output)

    auto, named = run("--ankle-points", "auto"), run("--ankle-points", "tlem_talocrural")
    assert auto["model"]["ankle_points"] == "tlem_talocrural"
    assert auto["peaks_bw"] == named["peaks_bw"]


def test_patellofemoral_setting_round_trips() -> None:
    assert AnalysisSettings().kinematics.patellofemoral == "method"  # METHOD.md's mechanism by default
    settings = AnalysisSettings(kinematics=KinematicsSettings(patellofemoral="tlem2"))
    data = json.loads(json.dumps(settings.to_dict()))
    assert data["kinematics"]["patellofemoral"] == "tlem2"
    assert AnalysisSettings.from_dict(data) == settings


def test_gait_event_rules_round_trip_and_default_to_the_measured_ones() -> None:
    defaults = KinematicsSettings()
    assert (defaults.plate_strike, defaults.marker_strikes) == ("last_unloaded", "plate_offset")
    settings = AnalysisSettings(
        kinematics=KinematicsSettings(plate_strike="first_loaded", marker_strikes="as_detected")
    )
    data = json.loads(json.dumps(settings.to_dict()))
    assert (data["kinematics"]["plate_strike"], data["kinematics"]["marker_strikes"]) == ("first_loaded", "as_detected")
    assert AnalysisSettings.from_dict(data) == settings
    # Results written before the settings existed read back with the defaults.
    del data["kinematics"]["plate_strike"], data["kinematics"]["marker_strikes"]
    assert AnalysisSettings.from_dict(data).kinematics.plate_strike == "last_unloaded"


@pytest.mark.parametrize("grf_filter", ["consistent", "kinetics", "none"])
def test_grf_filter_round_trips_and_defaults_to_consistent(grf_filter: str) -> None:
    settings = AnalysisSettings(kinematics=KinematicsSettings(grf_filter=grf_filter))  # type: ignore[arg-type]
    data = json.loads(json.dumps(settings.to_dict()))
    assert data["kinematics"]["grf_filter"] == grf_filter
    assert AnalysisSettings.from_dict(data) == settings
    assert AnalysisSettings().kinematics.grf_filter == "consistent"
    # Results written before the setting existed read back with the default.
    del data["kinematics"]["grf_filter"]
    assert AnalysisSettings.from_dict(data).kinematics.grf_filter == "consistent"


def test_grf_cut_offs_are_those_of_the_accelerations_or_the_kinetics() -> None:
    consistent = KinematicsSettings(marker_cutoff_hz=6.0, derivative_cutoff_hz=5.0, kinetics_cutoff_hz=10.0)
    assert consistent.grf_cutoffs_hz(markers_filtered=True) == (6.0, 5.0, 5.0)  # markers, then Q̇, then Q̈
    assert consistent.grf_cutoffs_hz(markers_filtered=False) == (5.0, 5.0)  # toolbox: markers used as stored
    kinetics = KinematicsSettings(grf_filter="kinetics", kinetics_cutoff_hz=12.0)
    assert kinetics.grf_cutoffs_hz(markers_filtered=True) == kinetics.grf_cutoffs_hz(markers_filtered=False) == (12.0,)
    assert KinematicsSettings(grf_filter="none").grf_cutoffs_hz(markers_filtered=True) == ()
    with pytest.raises(ValueError, match="grf_filter"):
        KinematicsSettings(grf_filter="raw").grf_cutoffs_hz(markers_filtered=True)  # type: ignore[arg-type]


# ------------------------------------------------------------ the paper's preset
def test_the_moissenet2017_preset_is_the_paper_as_method_md_specifies_it() -> None:
    from musclecontrib.optimisation import PAPER_FORCE_WEIGHTS
    from musclecontrib.settings import PRESETS, preset_settings

    s = preset_settings("moissenet2017")
    assert s.preset == "moissenet2017" and "moissenet2017" in PRESETS
    assert (s.kinematics.ankle_points, s.kinematics.patellofemoral, s.kinematics.grf_filter) == (
        "method",
        "method",
        "paper",
    )
    assert (s.kinematics.marker_cutoff_hz, s.kinematics.kinetics_cutoff_hz, s.kinematics.derivative_cutoff_hz) == (
        6.0,
        10.0,
        5.0,
    )
    assert s.optimisation.muscle_cost == "lines" and s.optimisation.force_weights == PAPER_FORCE_WEIGHTS
    assert (s.contributions.metric, s.contributions.reaction_weight, s.contributions.reaction_columns) == (
        "newton_metre",
        1e-2,
        "all",
    )
    assert s.geometry == "tlem2"
    data = json.loads(json.dumps(s.to_dict()))
    assert data["preset"] == "moissenet2017" and AnalysisSettings.from_dict(data) == s
    assert preset_settings("moissenet2017", kinematics={"side": "left"}).kinematics.side == "left"
    with pytest.raises(ValueError, match="unknown preset"):
        preset_settings("nope")
    with pytest.raises(ValueError, match="unknown preset"):
        AnalysisSettings(preset="nope")


def test_the_preset_keeps_the_results_it_had_before_the_defaults_changed(
    tmp_path: Path, moissenet_gait: Path, moissenet_emg: Path
) -> None:
    """``--preset moissenet2017`` on gait2.mat gives, to 1e-6 BW, the mean-cycle joint and
    muscle forces and the contributions that ``--contribution-metric newton_metre`` gave
    before the defaults changed (tests/reference/gait2_moissenet2017.json)."""
    import xarray as xr
    from click.testing import CliRunner

    from musclecontrib.cli import app

    result = CliRunner().invoke(
        app,
        [
            "analyse",
            str(moissenet_gait),
            "--emg",
            str(moissenet_emg),
            "--out",
            str(tmp_path),
            "--preset",
            "moissenet2017",
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    reference = json.loads((Path(__file__).parent / "reference" / "gait2_moissenet2017.json").read_text())
    with xr.open_dataset(tmp_path / "results.nc") as ds:
        for force, values in reference["joint_force_mean_bw"].items():
            np.testing.assert_allclose(
                ds["joint_force_mean_bw"].sel(force=force).values, values, atol=1e-6, err_msg=force
            )
        for muscle, values in reference["muscle_force_mean_bw"].items():
            np.testing.assert_allclose(
                ds["muscle_force_mean_bw"].sel(muscle=muscle).values, values, atol=1e-6, err_msg=muscle
            )
        for target, by in reference["contribution_mean_bw"].items():
            for contributor, values in by.items():
                np.testing.assert_allclose(
                    ds["contribution_mean_bw"].sel(target=target, contributor=contributor).values,
                    values,
                    atol=1e-6,
                    err_msg=f"{target} {contributor}",
                )
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["settings"]["preset"] == "moissenet2017"


def test_options_given_on_the_command_line_override_the_preset() -> None:
    from musclecontrib.cli.settings import _SETTING_OPTIONS, _analysis_settings, _with_base

    class Given:  # a click context whose given options are ``names``
        def __init__(self, *names: str) -> None:
            self.names = names
            self.params = {option: None for option in _SETTING_OPTIONS.values()}

        def get_parameter_source(self, name: str):
            from click.core import ParameterSource

            return ParameterSource.COMMANDLINE if name in self.names else ParameterSource.DEFAULT

    built = _analysis_settings(
        "right",
        "parallel",
        "ior",
        "none",
        "batched",
        "tlem2",
        1e-2,
        "all",
        contribution_metric="subject_length",
        muscle_cost="muscle",
    )
    plain = _with_base(Given(), "moissenet2017", None, built)
    assert plain.contributions.metric == "newton_metre" and plain.optimisation.muscle_cost == "lines"
    given = _with_base(Given("muscle_cost"), "moissenet2017", None, built)
    assert given.optimisation.muscle_cost == "muscle" and given.contributions.metric == "newton_metre"
    assert given.preset == "moissenet2017"
    assert _with_base(Given(), None, None, built) is built
    with pytest.raises(Exception, match="--preset"):
        _with_base(Given(), "nope", None, built)
