"""The commands that run the pipeline on one trial: ``kinematics``, ``analyse`` and
``demo`` (the analysis itself is :func:`musclecontrib.pipeline.analyse`'s)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from musclecontrib.cli.common import (
    _check_choice,
    _clean_errors,
    _load,
    _opensim_options,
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
    EmgOpt,
    EmgWeightOpt,
    GeometryOpt,
    GrfFilterOpt,
    GrfOpt,
    HeightOpt,
    HipCentreOpt,
    JsonOpt,
    KneeContactOpt,
    KneeWidthOpt,
    LegLengthOpt,
    LoadsOpt,
    MapOpt,
    MassOpt,
    MaxGapOpt,
    MuscleCostOpt,
    OsimOpt,
    OutOpt,
    PatellofemoralOpt,
    PresetOpt,
    ProtocolOpt,
    ReactionColumnsOpt,
    ReactionWeightOpt,
    SexOpt,
    SideOpt,
    SolverOpt,
    SpecificTensionOpt,
    StaticOpt,
    TrialArg,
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


@_clean_errors
def kinematics(
    ctx: typer.Context,
    trial: Path = TrialArg,
    static: Optional[Path] = StaticOpt,
    side: str = SideOpt,
    ankle: str = AnkleOpt,
    joint_alignment: str = AlignOpt,
    knee_contact_points: Optional[Path] = KneeContactOpt,
    ankle_points: str = AnklePointsOpt,
    patellofemoral: str = PatellofemoralOpt,
    json_output: bool = JsonOpt,
    mass: Optional[float] = MassOpt,
    height: Optional[float] = HeightOpt,
    marker_map: Optional[Path] = MapOpt,
    protocol: str = ProtocolOpt,
    sex: Optional[str] = SexOpt,
    leg_length: Optional[float] = LegLengthOpt,
    knee_width: Optional[float] = KneeWidthOpt,
    ankle_width: Optional[float] = AnkleWidthOpt,
    hip_centre: str = HipCentreOpt,
    max_gap: int = MaxGapOpt,
    grf: Optional[Path] = GrfOpt,
    external_loads: Optional[Path] = LoadsOpt,
    osim: Optional[Path] = OsimOpt,
    grf_filter: str = GrfFilterOpt,
    config: Optional[Path] = ConfigOpt,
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
        typer.echo(_format_kinematics(summary))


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


@_clean_errors
def analyse(
    ctx: typer.Context,
    trial: Path = TrialArg,
    out: Path = OutOpt,
    static: Optional[Path] = StaticOpt,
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
    mass: Optional[float] = MassOpt,
    height: Optional[float] = HeightOpt,
    marker_map: Optional[Path] = MapOpt,
    protocol: str = ProtocolOpt,
    emg: Optional[Path] = EmgOpt,
    emg_map: Optional[Path] = EmgMapOpt,
    emg_informed: bool = EmgInformedOpt,
    emg_weight: float = EmgWeightOpt,
    emg_delay: float = EmgDelayOpt,
    emg_loo: bool = EmgLooOpt,
    figures: bool = typer.Option(False, "--figures", help="Also write the paper-style figures to DIR/figures/*.png."),
    report: bool = typer.Option(
        False, "--report", help="Also write the self-contained HTML report DIR/report.html (implies --figures)."
    ),
    timings: bool = typer.Option(
        False, "--timings", help="Print the time of each stage (also stored in summary.json → timings)."
    ),
    json_output: bool = JsonOpt,
    sex: Optional[str] = SexOpt,
    leg_length: Optional[float] = LegLengthOpt,
    knee_width: Optional[float] = KneeWidthOpt,
    ankle_width: Optional[float] = AnkleWidthOpt,
    hip_centre: str = HipCentreOpt,
    max_gap: int = MaxGapOpt,
    grf: Optional[Path] = GrfOpt,
    external_loads: Optional[Path] = LoadsOpt,
    osim: Optional[Path] = OsimOpt,
    grf_filter: str = GrfFilterOpt,
    preset: Optional[str] = PresetOpt,
    config: Optional[Path] = ConfigOpt,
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
            typer.echo(_format_analysis(data))
            if timer is not None:
                typer.echo(format_timings(data["timings"]))
            typer.echo("wrote " + ", ".join(str(p) for p in written))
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
                typer.echo(f"== {limb} limb → {out / limb}")
                typer.echo(_format_analysis(results[limb]))
                if timings:
                    typer.echo(format_timings(results[limb]["timings"]))
                typer.echo("wrote " + ", ".join(str(p) for p in written))
        except MuscleContribError as error:
            message = " ".join(str(error).split())
            results[limb] = {"error": message}
            if not json_output:
                typer.echo(f"== {limb} limb: not analysed: {message}")
    failed = [limb for limb in limbs if "error" in results[limb]]
    if json_output:
        _print_json(results)
    if len(failed) == len(limbs):
        raise MuscleContribError("; ".join(f"{limb} limb: {results[limb]['error']}" for limb in limbs))
    if failed:
        raise typer.Exit(code=1)


def _written(out: Path, report: bool) -> list[Path]:
    """The files ``analyse`` wrote in ``out`` (and the HTML report, written here)."""
    written = [out / "results.nc", out / "summary.json"]
    if report:
        from musclecontrib.report.html import write_report

        written.append(write_report(out))
    return written


@_clean_errors
def demo(
    out: Path = typer.Option(Path("musclecontrib-demo"), "--out", help="Folder for the demo's outputs."),
) -> None:
    """Run the pipeline on the embedded synthetic walking trial (no file, no network)."""
    from musclecontrib.inspection import format_inspection, inspect_trial
    from musclecontrib.io.writers import write_json
    from musclecontrib.pipeline import AnalysisSettings, kinematics_summary, run_kinematics
    from musclecontrib.protocol import load_protocol
    from musclecontrib.synthetic import make_walking_trial

    trial = make_walking_trial()
    typer.echo("SYNTHETIC DATA: the embedded demo trial is generated by musclecontrib itself.")
    overview = inspect_trial(trial, load_protocol())
    typer.echo(format_inspection(overview))
    summary = kinematics_summary(run_kinematics(trial))
    typer.echo(_format_kinematics(summary))
    note = {"synthetic": True, "note": "generated by musclecontrib.synthetic; not a validation data set"}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "inspect.json", note | overview)
    write_json(out / "kinematics.json", note | summary)
    data = _run_analysis(trial, None, AnalysisSettings(), out, synthetic=True, figures=True)
    from musclecontrib.report.html import write_report

    report = write_report(out)
    typer.echo(_format_analysis(data))
    typer.echo(
        f"wrote {out / 'inspect.json'}, {out / 'kinematics.json'}, {out / 'results.nc'}, {out / 'summary.json'}, "
        f"{out / 'figures'} and {report}"
    )
