"""The commands that run the pipeline on one trial: ``kinematics``, ``analyse`` and
``demo`` (the analysis itself is :func:`musclecontrib.pipeline.analyse`'s)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import click

from musclecontrib.cli.common import (
    _check_choice,
    _clean_errors,
    _load,
    _opensim_options,
    _print_json,
)
from musclecontrib.cli.options import (
    PATH,
    Command,
    both_sides_option,
    config_option,
    emg_informed_options,
    emg_map_option,
    emg_option,
    grf_filter_option,
    height_option,
    joint_model_options,
    json_option,
    marker_map_option,
    mass_option,
    max_gap_option,
    model_option,
    opensim_trial_options,
    option,
    out_option,
    plug_in_gait_options,
    preset_option,
    protocol_option,
    sex_option,
    side_option,
    static_optimisation_options,
    static_option,
    trial_argument,
)
from musclecontrib.cli.printing import (
    _format_analysis,
    _format_kinematics,
)
from musclecontrib.cli.settings import (
    _analysis_settings,
    _kinematics_settings,
    _over,
    _with_base,
)
from musclecontrib.errors import MuscleContribError


@click.command(cls=Command)
@trial_argument
@static_option
@side_option
@joint_model_options
@json_option
@mass_option
@height_option
@marker_map_option
@protocol_option
@sex_option
@plug_in_gait_options
@max_gap_option
@opensim_trial_options
@grf_filter_option
@config_option
@click.pass_context
@_clean_errors
def kinematics(
    ctx: click.Context,
    trial: Path,
    static: Optional[Path],
    side: str,
    ankle: str,
    joint_alignment: str,
    knee_contact_points: Optional[Path],
    ankle_points: str,
    patellofemoral: str,
    json_output: bool,
    mass: Optional[float],
    height: Optional[float],
    marker_map: Optional[Path],
    protocol: str,
    sex: Optional[str],
    leg_length: Optional[float],
    knee_width: Optional[float],
    ankle_width: Optional[float],
    hip_centre: str,
    max_gap: int,
    grf: Optional[Path],
    external_loads: Optional[Path],
    osim: Optional[Path],
    grf_filter: str,
    config: Optional[Path],
) -> None:
    """Build the subject model and solve the multibody kinematics optimisation."""
    from musclecontrib.pipeline import kinematics_summary, run_kinematics
    from musclecontrib.protocol import load_protocol

    settings = _kinematics_settings(
        side,
        ankle,
        protocol,
        joint_alignment,
        knee_contact_points,
        (leg_length, knee_width, ankle_width),
        hip_centre,
        ankle_points,
        max_gap,
        patellofemoral,
        grf_filter,
    )
    if config is not None:
        from musclecontrib.settings_file import read_settings_file
        from musclecontrib.stage_data import KinematicsSettings

        table = {"kinematics": read_settings_file(config)["kinematics"]}
        settings = KinematicsSettings(**_over(ctx, table, {"kinematics": settings.to_dict()})["kinematics"])
    load_protocol(protocol)
    walk = _load(trial, mass, height, marker_map, sex=sex, opensim=_opensim_options(trial, grf, external_loads, osim))
    static_trial = _load(static, None, None, marker_map) if static is not None else None
    summary = kinematics_summary(run_kinematics(walk, static=static_trial, settings=settings))
    if json_output:
        _print_json(summary)
    else:
        click.echo(_format_kinematics(summary))


def _run_analysis(
    trial: Any,
    static_trial: Any,
    settings: Any,
    out: Path,
    *,
    synthetic: bool = False,
    show_progress: bool = True,
    figures: bool = False,
    timer: Any = None,
) -> dict[str, Any]:
    """:func:`musclecontrib.pipeline.analyse` with a progress bar on the terminal."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from musclecontrib.pipeline import analyse

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        disable=not show_progress,
        transient=True,
    ) as progress:
        task = progress.add_task("kinematics", total=None)

        def on_progress(stage: str, done: int | None, total: int | None) -> None:
            progress.update(task, description=stage, completed=done or 0, total=total)

        return analyse(
            trial, static_trial, settings, out, synthetic=synthetic, figures=figures, progress=on_progress, timer=timer
        )


@click.command(cls=Command)
@trial_argument
@out_option
@static_option
@both_sides_option
@model_option
@joint_model_options
@static_optimisation_options
@mass_option
@height_option
@marker_map_option
@protocol_option
@emg_option
@emg_map_option
@emg_informed_options
@option("--figures", is_flag=True, help="Also write the paper-style figures to DIR/figures/*.png.")
@option("--report", is_flag=True, help="Also write the self-contained HTML report DIR/report.html (implies --figures).")
@option("--timings", is_flag=True, help="Print the time of each stage (also stored in summary.json → timings).")
@json_option
@sex_option
@plug_in_gait_options
@max_gap_option
@opensim_trial_options
@grf_filter_option
@preset_option
@config_option
@click.pass_context
@_clean_errors
def analyse(
    ctx: click.Context,
    trial: Path,
    out: Path,
    static: Optional[Path],
    side: str,
    model: str,
    ankle: str,
    joint_alignment: str,
    knee_contact_points: Optional[Path],
    ankle_points: str,
    patellofemoral: str,
    solver: str,
    reaction_weight: float,
    reaction_columns: str,
    contribution_metric: str,
    muscle_cost: str,
    specific_tension: float,
    mass: Optional[float],
    height: Optional[float],
    marker_map: Optional[Path],
    protocol: str,
    emg: Optional[Path],
    emg_map: Optional[Path],
    emg_informed: bool,
    emg_weight: float,
    emg_delay: float,
    emg_loo: bool,
    figures: bool,
    report: bool,
    timings: bool,
    json_output: bool,
    sex: Optional[str],
    leg_length: Optional[float],
    knee_width: Optional[float],
    ankle_width: Optional[float],
    hip_centre: str,
    max_gap: int,
    grf: Optional[Path],
    external_loads: Optional[Path],
    osim: Optional[Path],
    grf_filter: str,
    preset: Optional[str],
    config: Optional[Path],
) -> None:
    """Estimate musculo-tendon, joint contact, ligament and bone forces and each muscle's contributions;
    write DIR/results.nc and DIR/summary.json.

    With --side both, each limb is analysed into DIR/right and DIR/left; a limb that
    cannot be analysed (e.g. no full cycle on a plate) is reported and does not stop the
    other (exit status 1; 2 when neither limb can be analysed).
    """
    from musclecontrib.protocol import load_protocol
    from musclecontrib.timing import StageTimer, format_timings

    _check_choice(side, ("right", "left", "both"), "--side")
    load_protocol(protocol)
    limbs = ("right", "left") if side == "both" else (side,)
    settings = {
        limb: _analysis_settings(
            limb,
            ankle,
            protocol,
            joint_alignment,
            solver,
            model,
            reaction_weight,
            reaction_columns,
            emg_map,
            contribution_metric,
            knee_contact_points,
            measurements=(leg_length, knee_width, ankle_width),
            hip_centre=hip_centre,
            ankle_points=ankle_points,
            max_gap_frames=max_gap,
            patellofemoral=patellofemoral,
            muscle_cost=muscle_cost,
            specific_tension=specific_tension,
            grf_filter=grf_filter,
            emg_options=(emg_informed, emg_weight, emg_delay, emg_loo),
        )
        for limb in limbs
    }
    settings = {limb: _with_base(ctx, preset, config, built) for limb, built in settings.items()}
    timer = StageTimer() if timings else None
    clock = timer or StageTimer()
    with clock.stage("read"):
        walk = _load(
            trial, mass, height, marker_map, emg, sex=sex, opensim=_opensim_options(trial, grf, external_loads, osim)
        )
        static_trial = _load(static, None, None, marker_map) if static is not None else None
    if side != "both":
        data = _run_analysis(
            walk,
            static_trial,
            settings[side],
            out,
            show_progress=not json_output,
            figures=figures or report,
            timer=timer,
        )
        written = _written(out, report)
        if json_output:
            _print_json(data)
        else:
            click.echo(_format_analysis(data))
            if timer is not None:
                click.echo(format_timings(data["timings"]))
            click.echo("wrote " + ", ".join(str(p) for p in written))
        return
    results: dict[str, Any] = {}
    for limb in limbs:
        try:
            results[limb] = _run_analysis(
                walk,
                static_trial,
                settings[limb],
                out / limb,
                show_progress=not json_output,
                figures=figures or report,
                timer=StageTimer() if timings else None,
            )
            written = _written(out / limb, report)
            if not json_output:
                click.echo(f"== {limb} limb → {out / limb}")
                click.echo(_format_analysis(results[limb]))
                if timings:
                    click.echo(format_timings(results[limb]["timings"]))
                click.echo("wrote " + ", ".join(str(p) for p in written))
        except MuscleContribError as error:
            message = " ".join(str(error).split())
            results[limb] = {"error": message}
            if not json_output:
                click.echo(f"== {limb} limb: not analysed: {message}")
    failed = [limb for limb in limbs if "error" in results[limb]]
    if json_output:
        _print_json(results)
    if len(failed) == len(limbs):
        raise MuscleContribError("; ".join(f"{limb} limb: {results[limb]['error']}" for limb in limbs))
    if failed:
        raise click.exceptions.Exit(1)


def _written(out: Path, report: bool) -> list[Path]:
    """The files ``analyse`` wrote in ``out`` (and the HTML report, written here)."""
    written = [out / "results.nc", out / "summary.json"]
    if report:
        from musclecontrib.report.html import write_report

        written.append(write_report(out))
    return written


@click.command(cls=Command)
@option(
    "--out",
    type=PATH,
    default=Path("musclecontrib-demo"),
    help="Folder for the demo's outputs.",
)
@_clean_errors
def demo(out: Path) -> None:
    """Run the pipeline on the embedded synthetic walking trial (no file, no network)."""
    from musclecontrib.inspection import format_inspection, inspect_trial
    from musclecontrib.io.writers import write_json
    from musclecontrib.pipeline import AnalysisSettings, kinematics_summary, run_kinematics
    from musclecontrib.protocol import load_protocol
    from musclecontrib.synthetic import make_walking_trial

    trial = make_walking_trial()
    click.echo("SYNTHETIC DATA: the embedded demo trial is generated by musclecontrib itself.")
    overview = inspect_trial(trial, load_protocol())
    click.echo(format_inspection(overview))
    summary = kinematics_summary(run_kinematics(trial))
    click.echo(_format_kinematics(summary))
    note = {"synthetic": True, "note": "generated by musclecontrib.synthetic; not a validation data set"}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "inspect.json", note | overview)
    write_json(out / "kinematics.json", note | summary)
    data = _run_analysis(trial, None, AnalysisSettings(), out, synthetic=True, figures=True)
    from musclecontrib.report.html import write_report

    report = write_report(out)
    click.echo(_format_analysis(data))
    click.echo(
        f"wrote {out / 'inspect.json'}, {out / 'kinematics.json'}, {out / 'results.nc'}, {out / 'summary.json'}, "
        f"{out / 'figures'} and {report}"
    )
