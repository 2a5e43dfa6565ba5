"""The commands that look at a trial or at the model without analysing: ``inspect``
(what a trial holds) and ``geometry`` (the muscle geometry on a subject)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Optional, cast

import click

from musclecontrib.cli.common import _check_choice, _clean_errors, _load, _opensim_options, _print_json
from musclecontrib.cli.options import (
    PATH,
    Command,
    ankle_points_option,
    emg_option,
    height_option,
    inspect_protocol_option,
    json_option,
    marker_map_option,
    mass_option,
    model_option,
    opensim_trial_options,
    option,
    patellofemoral_option,
    side_option,
    static_option,
    trial_argument,
)

if TYPE_CHECKING:
    from musclecontrib.model.joints import AnklePoints, Patellofemoral
    from musclecontrib.trial import Side


@click.command(cls=Command)
@trial_argument
@json_option
@mass_option
@height_option
@marker_map_option
@inspect_protocol_option
@emg_option
@opensim_trial_options
@_clean_errors
def inspect(
    trial: Path,
    json_output: bool,
    mass: Optional[float],
    height: Optional[float],
    marker_map: Optional[Path],
    protocol: Optional[str],
    emg: Optional[Path],
    grf: Optional[Path],
    external_loads: Optional[Path],
    osim: Optional[Path],
) -> None:
    """Show what any readable trial holds: subject, markers and gaps, plates and stances,
    analog/EMG channels, events, cycles, and how well each packaged protocol fits."""
    from musclecontrib.inspection import format_inspection, inspect_trial, read_for_inspection
    from musclecontrib.protocol import load_protocol

    loaded = read_for_inspection(
        trial,
        mass_kg=mass,
        height_m=height,
        marker_map=marker_map,
        emg_path=emg,
        **_opensim_options(trial, grf, external_loads, osim),
    )
    report = inspect_trial(loaded, load_protocol(protocol) if protocol else None)
    if json_output:
        _print_json(report)
    else:
        click.echo(format_inspection(report))


@click.command(cls=Command)
@model_option
@option(
    "--trial",
    type=PATH,
    help="Walking trial: moment arms along its first cycle (default: the synthetic subject at a neutral pose).",
)
@static_option
@side_option
@option(
    "--figure",
    type=PATH,
    help="Write the moment-arm figure (PNG, SVG or PDF) here.",
)
@ankle_points_option
@patellofemoral_option
@json_option
@mass_option
@marker_map_option
@_clean_errors
def geometry(
    model: str,
    trial: Optional[Path],
    static: Optional[Path],
    side: str,
    figure: Optional[Path],
    ankle_points: str,
    patellofemoral: str,
    json_output: bool,
    mass: Optional[float],
    marker_map: Optional[Path],
) -> None:
    """Muscle geometry on a subject: registration, lines, moment arms about hip, knee and ankle."""
    from musclecontrib.model.geometry import available_geometries, load_geometry
    from musclecontrib.model.joints import ANKLE_POINTS, PATELLOFEMORAL, resolve_ankle_points
    from musclecontrib.model.muscles import moment_arms, muscle_paths
    from musclecontrib.pipeline import KinematicsSettings, run_kinematics
    from musclecontrib.report.moment_arms import geometry_summary, plot_moment_arms

    _check_choice(ankle_points, ANKLE_POINTS, "--ankle-points")
    _check_choice(patellofemoral, PATELLOFEMORAL, "--patellofemoral")
    _check_choice(model, available_geometries(), "--model")
    _check_choice(side, ("right", "left"), "--side")
    ankle_points = resolve_ankle_points(ankle_points, model)
    source = load_geometry(model)
    if trial is None:
        from musclecontrib.synthetic import make_walking_trial

        walk, still = make_walking_trial(), None
    else:
        walk = _load(trial, mass, None, marker_map)
        still = _load(static, None, None, marker_map) if static is not None else None
    kin = run_kinematics(
        walk,
        static=still,
        # side, ankle points and patellofemoral are among their choices (checked above)
        settings=KinematicsSettings(
            side=cast("Side", side),
            ankle_points=cast("AnklePoints", ankle_points),
            patellofemoral=cast("Patellofemoral", patellofemoral),
        ),
    )
    paths = muscle_paths(kin.subject, source)
    cycle = kin.cycles[0] if kin.cycles else None
    if trial is None:
        data = geometry_summary(kin.subject, source, paths=paths)
        data["synthetic_subject"] = True
    else:
        data = geometry_summary(kin.subject, source, kin.result.q, kin.pelvis_q, cycle, paths=paths)
    if figure is not None:
        from musclecontrib.io.writers import write_atomic

        arms = moment_arms(kin.result.q, kin.pelvis_q, paths)
        fig = plot_moment_arms(arms, cycle=cycle, title=f"{source.name} on {walk.source.name}")
        write_atomic(figure, lambda tmp: fig.savefig(tmp, format=figure.suffix.lstrip(".") or "png", dpi=120))
    if json_output:
        _print_json(data)
    else:
        counts = data["counts"]
        click.echo(
            f"geometry   {source.name}: {counts['lines']} lines, {counts['units']} units, "
            f"{counts['muscles']} muscles, {counts['wrapped_lines']} wrapped"
        )
        for bone, reg in data["registration"]["bones"].items():
            click.echo(f"  {bone:<10} scale {reg['scale']:.3f}, landmark RMS {reg['rms_mm']} mm")
        click.echo("moment arms at the neutral pose (mm; + increases the angle):")
        for muscle, arms_mm in data["neutral_pose"]["moment_arms_mm"].items():
            click.echo(f"  {muscle:<34} " + ", ".join(f"{k} {v:+6.1f}" for k, v in arms_mm.items()))
        for check in data["checks"]:
            verdict = "within" if check["within"] else "OUTSIDE"
            click.echo(
                f"check      {check['check']}: {check['measured_mm']} mm, published {check['range_mm']} mm: {verdict}"
            )
        if figure is not None:
            click.echo(f"wrote {figure}")
