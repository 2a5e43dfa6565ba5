"""The ``batch`` command: many trials on Dask (:func:`musclecontrib.batch.run_batch`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import click

from musclecontrib.cli.common import (
    _check_choice,
    _clean_errors,
    _print_json,
)
from musclecontrib.cli.options import (
    PATH,
    Command,
    HelpArgument,
    both_sides_option,
    config_option,
    emg_informed_options,
    emg_map_option,
    grf_filter_option,
    joint_model_options,
    json_option,
    max_gap_option,
    model_option,
    option,
    out_option,
    plug_in_gait_options,
    preset_option,
    protocol_option,
    static_optimisation_options,
)
from musclecontrib.cli.settings import (
    _analysis_settings,
    _with_base,
)
from musclecontrib.errors import MuscleContribError

subjects_option = option(
    "--subjects",
    type=PATH,
    help="CSV of subjects: file,mass_kg,height_m,sex,static,side "
    "(only file required; empty cells keep the file's values; "
    "static: the trial's static trial, relative to the CSV's folder or absolute; side: right, left or both).",
)
static_pattern_option = option(
    "--static-pattern",
    type=click.STRING,
    help="For trials without a static cell in --subjects: glob of the static trial in the trial's own folder, "
    "e.g. '*_ST.c3d' (quote it); exactly one other file must match, else that trial fails. "
    "Files used as static trials are not analysed as walking trials.",
)
batch_marker_map_option = option(
    "--marker-map",
    type=PATH,
    help="CSV or JSON file renaming the marker labels of every trial and of its static trial to the protocol's.",
)


@click.command(cls=Command)
@click.argument(
    "pattern", cls=HelpArgument, type=click.STRING, help="Glob of trial files, e.g. 'DATA/**/*.c3d' (quote it)."
)
@out_option
@option(
    "--workers",
    type=click.INT,
    default=1,
    help="Worker processes of the local Dask cluster.",
)
@option(
    "--scheduler",
    type=click.STRING,
    help="Address of a running Dask scheduler (tcp://host:8786) instead of a local cluster; "
    "'synchronous' runs in this process.",
)
@option(
    "--force",
    is_flag=True,
    help="Re-analyse trials already done (e.g. after changing static trials or the marker map).",
)
@subjects_option
@static_pattern_option
@batch_marker_map_option
@both_sides_option
@model_option
@joint_model_options
@static_optimisation_options
@emg_map_option
@emg_informed_options
@protocol_option
@json_option
@plug_in_gait_options
@max_gap_option
@grf_filter_option
@preset_option
@config_option
@click.pass_context
@_clean_errors
def batch(
    ctx: click.Context,
    pattern: str,
    out: Path,
    workers: int,
    scheduler: Optional[str],
    force: bool,
    subjects: Optional[Path],
    static_pattern: Optional[str],
    marker_map: Optional[Path],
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
    emg_map: Optional[Path],
    emg_informed: bool,
    emg_weight: float,
    emg_delay: float,
    emg_loo: bool,
    protocol: str,
    json_output: bool,
    leg_length: Optional[float],
    knee_width: Optional[float],
    ankle_width: Optional[float],
    hip_centre: str,
    max_gap: int,
    grf_filter: str,
    preset: Optional[str],
    config: Optional[Path],
) -> None:
    """Analyse many trials on Dask, each as analyse would (with its static trial and the marker map):
    one folder per trial, resumable, failures recorded; a group summary.

    Static trials come from the --subjects CSV's static column, else from --static-pattern; a trial
    whose static trial is missing (or matched more than once) fails alone, as does every trial when
    the marker map cannot be read; a marker map that does not exist is refused before any work.
    OUT/batch.json records each trial's status, static trial (or null) and error; OUT/<trial>/error.txt
    the error of a failed trial. Exit status 1 when a trial failed.
    """
    import glob

    from musclecontrib.batch import run_batch
    from musclecontrib.protocol import load_protocol

    _check_choice(side, ("right", "left", "both"), "--side")
    load_protocol(protocol)  # a bad protocol fails here, not in every trial
    if Path(protocol).suffix == ".json" and Path(protocol).exists():
        protocol = str(Path(protocol).absolute())  # the workers may run elsewhere
    settings = _analysis_settings(
        "right" if side == "both" else side,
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
    settings = _with_base(ctx, preset, config, settings)
    if marker_map is not None and not marker_map.exists():
        raise MuscleContribError(f"--marker-map {marker_map}: no such file")
    paths = sorted(
        Path(p) for p in glob.glob(pattern, recursive=True) if Path(p).suffix.lower() in (".c3d", ".mat", ".trc")
    )
    if not paths:
        raise MuscleContribError(f"no .c3d, .mat or .trc file matches {pattern!r}")
    report = run_batch(
        paths,
        out,
        settings=settings,
        workers=workers,
        scheduler=scheduler,
        force=force,
        subjects_csv=subjects,
        static_pattern=static_pattern,
        marker_map=marker_map,
        progress=not json_output,
        side=side,
    )
    data = report.to_dict()
    if json_output:
        _print_json(data)
    else:
        statics = (
            f", {len(report.static_trials)} static trial file(s) not analysed as walks" if report.static_trials else ""
        )
        click.echo(
            f"{len(report.done)} analysed, {len(report.skipped)} already done, {len(report.failed)} failed{statics} "
            f"({report.trials_per_minute:.1f} trials/min); see {out / 'batch.json'} and {out / 'group_summary.json'}"
        )
        for outcome in report.failed:
            click.echo(f"failed     {outcome.file} ({outcome.side} limb): {outcome.error}")
    if report.failed:
        raise click.exceptions.Exit(1)
