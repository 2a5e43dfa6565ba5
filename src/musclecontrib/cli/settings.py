"""The settings of a command from its options: each option checked, a preset's and a
settings file's values under the options given on the command line."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, cast

import click

from musclecontrib.cli.common import _check_choice
from musclecontrib.constants import DEFAULT_MAX_GAP_FRAMES
from musclecontrib.errors import MuscleContribError

if TYPE_CHECKING:
    from musclecontrib.contributions.metric import Metric, ReactionColumns
    from musclecontrib.model.joints import AnkleModel, AnklePoints, Patellofemoral
    from musclecontrib.model.marker_set import HipCentreRule
    from musclecontrib.model.subject import JointAlignment
    from musclecontrib.optimisation import MuscleCost, SolverName
    from musclecontrib.stage_data import GrfFilter
    from musclecontrib.trial import Side


def _knee_contact(path: Optional[Path]) -> Optional[str]:
    """The checked, absolute path of --knee-contact-points (None without it)."""
    if path is None:
        return None
    from musclecontrib.model.knee_contact import knee_contact_parameters

    knee_contact_parameters(path)  # a bad file fails here, before any trial is read
    return str(Path(path).absolute())


#: The command-line option that sets each setting (``{(stage, field): option}``): given
#: on the command line, it overrides a preset's or a settings file's value.
_SETTING_OPTIONS: dict[tuple[str, str], str] = {
    ("kinematics", "side"): "side",
    ("kinematics", "protocol"): "protocol",
    ("kinematics", "ankle"): "ankle",
    ("kinematics", "ankle_points"): "ankle_points",
    ("kinematics", "patellofemoral"): "patellofemoral",
    ("kinematics", "joint_alignment"): "joint_alignment",
    ("kinematics", "knee_contact_points"): "knee_contact_points",
    ("kinematics", "grf_filter"): "grf_filter",
    ("kinematics", "max_gap_frames"): "max_gap",
    ("kinematics", "hip_centre"): "hip_centre",
    ("kinematics", "leg_length_m"): "leg_length",
    ("kinematics", "knee_width_m"): "knee_width",
    ("kinematics", "ankle_width_m"): "ankle_width",
    ("optimisation", "solver"): "solver",
    ("optimisation", "muscle_cost"): "muscle_cost",
    ("optimisation", "specific_tension_n_per_cm2"): "specific_tension",
    ("optimisation", "emg_informed"): "emg_informed",
    ("optimisation", "emg_weight"): "emg_weight",
    ("optimisation", "emg_delay_s"): "emg_delay",
    ("optimisation", "emg_leave_one_out"): "emg_loo",
    ("contributions", "metric"): "contribution_metric",
    ("contributions", "reaction_weight"): "reaction_weight",
    ("contributions", "reaction_columns"): "reaction_columns",
    ("geometry", "geometry"): "model",
    ("emg_mapping", "emg_mapping"): "emg_map",
    ("preset", "preset"): "preset",
}


def _given(ctx: click.Context, stage: str, name: str) -> bool:
    """Whether the option that sets ``stage.name`` was given (command line or environment)."""
    option = _SETTING_OPTIONS.get((stage, name))
    if option is None or option not in ctx.params:
        return False
    source = ctx.get_parameter_source(option)
    return source is not None and source is not click.core.ParameterSource.DEFAULT


def _over(ctx: click.Context, base: dict[str, Any], data: dict[str, Any]) -> dict[str, Any]:
    """``data`` (a settings dict) with ``base``'s values wherever their option was not given."""
    for stage, values in base.items():
        if stage in ("geometry", "emg_mapping", "preset"):
            value = values[stage] if isinstance(values, dict) else values
            if not _given(ctx, stage, stage):
                data[stage] = value
            continue
        data[stage] = dict(data[stage]) | {k: v for k, v in values.items() if not _given(ctx, stage, k)}
    return data


def _with_base(ctx: click.Context, preset: Optional[str], config: Optional[Path], built: Any) -> Any:
    """The settings of a command: ``built`` (from its options), over which a preset's
    values, then a settings file's, stand wherever the option that sets them was not
    given; ``built`` itself without either."""
    if preset is None and config is None:
        return built
    from musclecontrib.settings import PRESETS, AnalysisSettings

    data = built.to_dict()
    if preset is not None:
        _check_choice(preset, tuple(PRESETS), "--preset")
        data = _over(ctx, PRESETS[preset], data)
        data["preset"] = preset
    if config is not None:
        from musclecontrib.settings_file import read_settings_file

        data = _over(ctx, read_settings_file(config), data)
    return AnalysisSettings.from_dict(data)


def _max_gap(frames: int) -> int:
    if frames < 0:
        raise MuscleContribError(f"--max-gap must be 0 or more frames, got {frames}")
    return int(frames)


def _kinematics_settings(
    side: str,
    ankle: str,
    protocol: str,
    joint_alignment: str,
    knee_contact_points: Optional[Path],
    measurements: tuple[Optional[float], Optional[float], Optional[float]],
    hip_centre: str,
    ankle_points: str,
    max_gap_frames: int,
    patellofemoral: str = "method",
    grf_filter: str = "consistent",
) -> Any:
    """The KinematicsSettings of ``kinematics``, ``analyse`` and ``batch`` from their options (checked)."""
    from musclecontrib.model.joints import ANKLE_POINTS, PATELLOFEMORAL
    from musclecontrib.pipeline import KinematicsSettings
    from musclecontrib.stage_data import GRF_FILTERS

    _check_choice(side, ("right", "left"), "--side")
    _check_choice(ankle, ("parallel", "universal"), "--ankle")
    _check_choice(joint_alignment, ("none", "estimated"), "--joint-alignment")
    _check_choice(ankle_points, ANKLE_POINTS, "--ankle-points")
    _check_choice(patellofemoral, PATELLOFEMORAL, "--patellofemoral")
    _check_choice(hip_centre, ("protocol", "harrington"), "--hip-centre")
    _check_choice(grf_filter, GRF_FILTERS, "--grf-filter")
    # Each option is one of its choices (checked above): cast to the setting's literal type.
    return KinematicsSettings(
        side=cast("Side", side),
        ankle=cast("AnkleModel", ankle),
        protocol=protocol,
        joint_alignment=cast("JointAlignment", joint_alignment),
        knee_contact_points=_knee_contact(knee_contact_points),
        leg_length_m=measurements[0],
        knee_width_m=measurements[1],
        ankle_width_m=measurements[2],
        hip_centre=cast("HipCentreRule", hip_centre),
        ankle_points=cast("AnklePoints", ankle_points),
        max_gap_frames=_max_gap(max_gap_frames),
        patellofemoral=cast("Patellofemoral", patellofemoral),
        grf_filter=cast("GrfFilter", grf_filter),
    )


def _analysis_settings(
    side: str,
    ankle: str,
    protocol: str,
    joint_alignment: str,
    solver: str,
    model: str,
    reaction_weight: float,
    reaction_columns: str,
    emg_map: Optional[Path] = None,
    contribution_metric: str = "subject_length",
    knee_contact_points: Optional[Path] = None,
    measurements: tuple[Optional[float], Optional[float], Optional[float]] = (None, None, None),
    hip_centre: str = "protocol",
    ankle_points: str = "auto",
    max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES,
    patellofemoral: str = "method",
    muscle_cost: str = "muscle",
    specific_tension: float = 60.0,
    grf_filter: str = "consistent",
    emg_options: tuple[bool, float, float, bool] = (False, 1.0, 0.05, True),
) -> Any:
    """The AnalysisSettings of ``analyse`` and ``batch`` from their options (checked);
    ``emg_options``: ``--emg-informed``, ``--emg-weight``, ``--emg-delay``, ``--emg-loo``."""
    from musclecontrib.analysis import load_emg_mapping
    from musclecontrib.contributions import METRICS, ContributionSettings
    from musclecontrib.contributions.metric import REACTION_COLUMNS
    from musclecontrib.model.geometry import available_geometries
    from musclecontrib.optimisation import MUSCLE_COSTS, OptimisationSettings, available_solvers
    from musclecontrib.pipeline import AnalysisSettings

    kinematics = _kinematics_settings(
        side,
        ankle,
        protocol,
        joint_alignment,
        knee_contact_points,
        measurements,
        hip_centre,
        ankle_points,
        max_gap_frames,
        patellofemoral,
        grf_filter,
    )
    _check_choice(model, available_geometries(), "--model")
    _check_choice(solver, available_solvers(), "--solver")
    _check_choice(reaction_columns, REACTION_COLUMNS, "--reaction-columns")
    _check_choice(contribution_metric, METRICS, "--contribution-metric")
    _check_choice(muscle_cost, MUSCLE_COSTS, "--muscle-cost")
    if not specific_tension > 0:
        raise MuscleContribError(f"--specific-tension must be a positive number of N/cm², got {specific_tension}")
    if emg_map is not None:
        load_emg_mapping(str(emg_map))  # an unreadable table fails here, before any trial is read
    informed, emg_weight, emg_delay, emg_loo = emg_options
    if not (emg_weight >= 0 and emg_weight < float("inf")):
        raise MuscleContribError(f"--emg-weight must be a non-negative number, got {emg_weight}")
    if not (0 <= emg_delay < 1.0):
        raise MuscleContribError(f"--emg-delay must be between 0 and 1 s, got {emg_delay}")
    # Each option is one of its choices (checked above): cast to the setting's literal type.
    return AnalysisSettings(
        kinematics=kinematics,
        optimisation=OptimisationSettings(
            solver=cast("SolverName", solver),
            muscle_cost=cast("MuscleCost", muscle_cost),
            specific_tension_n_per_cm2=specific_tension,
            emg_informed=informed,
            emg_weight=emg_weight,
            emg_delay_s=emg_delay,
            emg_leave_one_out=emg_loo,
        ),
        geometry=model,
        contributions=ContributionSettings(
            reaction_weight=reaction_weight,
            reaction_columns=cast("ReactionColumns", reaction_columns),
            metric=cast("Metric", contribution_metric),
        ),
        emg_mapping=None if emg_map is None else str(Path(emg_map).absolute()),
    )
