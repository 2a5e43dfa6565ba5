"""The ``batch`` command: many trials on Dask (:func:`musclecontrib.batch.run_batch`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from musclecontrib.cli.common import (
    _check_choice,
    _clean_errors,
    _print_json,
)
from musclecontrib.cli.options import (
    AlignOpt,
    AnkleOpt,
    AnklePointsOpt,
    AnkleWidthOpt,
    BothSidesOpt,
    ConfigOpt,
    ContributionMetricOpt,
    EmgDelayOpt,
    EmgInformedOpt,
    EmgLooOpt,
    EmgMapOpt,
    EmgWeightOpt,
    GeometryOpt,
    GrfFilterOpt,
    HipCentreOpt,
    JsonOpt,
    KneeContactOpt,
    KneeWidthOpt,
    LegLengthOpt,
    MaxGapOpt,
    MuscleCostOpt,
    OutOpt,
    PatellofemoralOpt,
    PresetOpt,
    ProtocolOpt,
    ReactionColumnsOpt,
    ReactionWeightOpt,
    SolverOpt,
    SpecificTensionOpt,
)
from musclecontrib.cli.settings import (
    _analysis_settings,
    _with_base,
)
from musclecontrib.errors import MuscleContribError

SubjectsOpt = typer.Option(
    None,
    "--subjects",
    help="CSV of subjects: file,mass_kg,height_m,sex,static,side "
    "(only file required; empty cells keep the file's values; "
    "static: the trial's static trial, relative to the CSV's folder or absolute; side: right, left or both).",
)
StaticPatternOpt = typer.Option(
    None,
    "--static-pattern",
    help="For trials without a static cell in --subjects: glob of the static trial in the trial's own folder, "
    "e.g. '*_ST.c3d' (quote it); exactly one other file must match, else that trial fails. "
    "Files used as static trials are not analysed as walking trials.",
)
BatchMapOpt = typer.Option(
    None,
    "--marker-map",
    help="CSV or JSON file renaming the marker labels of every trial and of its static trial to the protocol's.",
)


@_clean_errors
def batch(
    ctx: typer.Context,
    pattern: str = typer.Argument(..., help="Glob of trial files, e.g. 'DATA/**/*.c3d' (quote it)."),
    out: Path = OutOpt,
    workers: int = typer.Option(1, "--workers", help="Worker processes of the local Dask cluster."),
    scheduler: Optional[str] = typer.Option(
        None,
        "--scheduler",
        help="Address of a running Dask scheduler (tcp://host:8786) instead of a local cluster; "
        "'synchronous' runs in this process.",
    ),
    force: bool = typer.Option(
        False, "--force", help="Re-analyse trials already done (e.g. after changing static trials or the marker map)."
    ),
    subjects: Optional[Path] = SubjectsOpt,
    static_pattern: Optional[str] = StaticPatternOpt,
    marker_map: Optional[Path] = BatchMapOpt,
    side: str = BothSidesOpt,
    model: str = GeometryOpt,
    ankle: str = AnkleOpt,
    joint_alignment: str = AlignOpt,
    knee_contact_points: Optional[Path] = KneeContactOpt,
    ankle_points: str = AnklePointsOpt,
    patellofemoral: str = PatellofemoralOpt,
    solver: str = SolverOpt,
    reaction_weight: float = ReactionWeightOpt,
    reaction_columns: str = ReactionColumnsOpt,
    contribution_metric: str = ContributionMetricOpt,
    muscle_cost: str = MuscleCostOpt,
    specific_tension: float = SpecificTensionOpt,
    emg_map: Optional[Path] = EmgMapOpt,
    emg_informed: bool = EmgInformedOpt,
    emg_weight: float = EmgWeightOpt,
    emg_delay: float = EmgDelayOpt,
    emg_loo: bool = EmgLooOpt,
    protocol: str = ProtocolOpt,
    json_output: bool = JsonOpt,
    leg_length: Optional[float] = LegLengthOpt,
    knee_width: Optional[float] = KneeWidthOpt,
    ankle_width: Optional[float] = AnkleWidthOpt,
    hip_centre: str = HipCentreOpt,
    max_gap: int = MaxGapOpt,
    grf_filter: str = GrfFilterOpt,
    preset: Optional[str] = PresetOpt,
    config: Optional[Path] = ConfigOpt,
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
        typer.echo(
            f"{len(report.done)} analysed, {len(report.skipped)} already done, {len(report.failed)} failed{statics} "
            f"({report.trials_per_minute:.1f} trials/min); see {out / 'batch.json'} and {out / 'group_summary.json'}"
        )
        for outcome in report.failed:
            typer.echo(f"failed     {outcome.file} ({outcome.side} limb): {outcome.error}")
    if report.failed:
        raise typer.Exit(code=1)
