"""One trial end to end: read → preprocess → model → kinematics → dynamics →
static optimisation → contributions → analysis → report.

The pipeline layer owns the end-to-end analysis (:func:`analyse`); the CLI and the
batch only call it. Each stage is a function of the previous stage's output
(:mod:`musclecontrib.stage_data` holds those outputs); settings are frozen,
JSON-serialisable dataclasses with units in their field names
(:class:`~musclecontrib.settings.AnalysisSettings`), recorded in every result.

The stages it runs live, by topic, in:

- :mod:`musclecontrib.pipeline_preparation`: markers, force plates, static trial, gait
  cycles and the subject model (``prepare_markers``, ``prepare_plates``, ``prepare_static``);
- :mod:`musclecontrib.pipeline_kinematics`: the kinematics stage (``run_kinematics``);
- :mod:`musclecontrib.pipeline_optimisation`: the foot's ground wrench, the static
  optimisation and the contributions, chunk by chunk (``run_static_optimisation``,
  ``run_static_optimisation_and_contributions``, ``static_problem``, ``foot_wrench``).

Every public name of those modules is importable from ``musclecontrib.pipeline``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from musclecontrib.analysis import kinematics_summary, normalised_angles
from musclecontrib.pipeline_kinematics import run_kinematics
from musclecontrib.pipeline_optimisation import (
    ANALYSIS_CHUNK_FRAMES,
    ProgressCallback,
    foot_wrench,
    run_static_optimisation,
    run_static_optimisation_and_contributions,
    static_problem,
)
from musclecontrib.pipeline_preparation import (
    prepare_markers,
    prepare_markers_with_report,
    prepare_plates,
    prepare_static,
)
from musclecontrib.settings import AnalysisSettings
from musclecontrib.settings_file import SETTINGS_FILE, write_settings_file
from musclecontrib.stage_data import DynamicsOutput, KinematicsOutput, KinematicsSettings
from musclecontrib.timing import StageTimer
from musclecontrib.trial import Trial

__all__ = [
    "ANALYSIS_CHUNK_FRAMES",
    "AnalysisSettings",
    "DynamicsOutput",
    "KinematicsOutput",
    "KinematicsSettings",
    "ProgressCallback",
    "analyse",
    "analyse_with_dataset",
    "foot_wrench",
    "kinematics_summary",
    "normalised_angles",
    "prepare_markers",
    "prepare_markers_with_report",
    "prepare_plates",
    "prepare_static",
    "run_kinematics",
    "run_static_optimisation",
    "run_static_optimisation_and_contributions",
    "static_problem",
]


def analyse(
    trial: Trial,
    static_trial: Trial | None,
    settings: AnalysisSettings,
    out: Path,
    *,
    synthetic: bool = False,
    figures: bool = False,
    progress: ProgressCallback | None = None,
    timer: StageTimer | None = None,
    chunk_frames: int = ANALYSIS_CHUNK_FRAMES,
) -> dict[str, Any]:
    """The whole analysis of one trial, written to ``out``; returns its summary.

    Kinematics, static optimisation, contributions, then ``out/results.nc`` and
    ``out/summary.json`` (written atomically) and, with ``figures``, the paper-style
    figures in ``out/figures/``. This is what ``musclecontrib analyse``, ``demo`` and
    every trial of ``batch`` run.

    Parameters
    ----------
    trial
        The walking trial, as read (:func:`musclecontrib.io.read_trial`).
    static_trial
        Its static (calibration) trial, or None.
    settings
        Every stage's settings.
    out
        Output folder (created).
    synthetic
        The trial is the package's synthetic one: every output says so.
    figures
        Also draw the paper's Figs. 1–7.
    progress
        Optional :data:`ProgressCallback`.
    timer
        Optional :class:`~musclecontrib.timing.StageTimer`: when given, every stage's
        wall time is recorded in it (:data:`musclecontrib.timing.STAGES`; ``read`` if
        the caller timed the reading there) and the split is stored in
        ``summary.json`` → ``timings`` (``summary.json``'s own writing excluded).
    chunk_frames
        Analysed frames per chunk of the static optimisation and contributions
        (:data:`ANALYSIS_CHUNK_FRAMES`): peak memory is bounded by the chunk, not by the
        trial; results do not depend on it.
    """
    return analyse_with_dataset(
        trial,
        static_trial,
        settings,
        out,
        synthetic=synthetic,
        figures=figures,
        progress=progress,
        timer=timer,
        chunk_frames=chunk_frames,
    )[0]


def analyse_with_dataset(
    trial: Trial,
    static_trial: Trial | None,
    settings: AnalysisSettings,
    out: Path,
    *,
    synthetic: bool = False,
    figures: bool = False,
    progress: ProgressCallback | None = None,
    timer: StageTimer | None = None,
    chunk_frames: int = ANALYSIS_CHUNK_FRAMES,
) -> tuple[dict[str, Any], Any]:
    """:func:`analyse`, also returning the :class:`xarray.Dataset` written to
    ``results.nc`` (a batch worker sends its mean cycles back from it)."""
    from musclecontrib.results import (
        contribution_curves,
        contribution_summary,
        fallback_summary,
        static_dataset,
        summary,
        with_contributions,
        write_dataset,
        write_summary,
    )

    def report(stage: str, done: int | None = None, total: int | None = None) -> None:
        if progress is not None:
            progress(stage, done, total)

    clock = timer if timer is not None else StageTimer()
    report("kinematics")
    kin = run_kinematics(trial, static=static_trial, settings=settings.kinematics, timer=clock)
    report("static optimisation")
    # chunk by chunk; muscles pooled once: the summary, results.nc and the figures use them
    dyn, pooled = run_static_optimisation_and_contributions(
        kin, settings, progress=report, timer=clock, chunk_frames=chunk_frames
    )
    report("writing results")
    with clock.stage("results"):
        curves = contribution_curves(dyn, pooled)  # ranked in the summary, stored in results.nc
        ds = with_contributions(static_dataset(dyn, settings, synthetic=synthetic), dyn, pooled, curves)
    out.mkdir(parents=True, exist_ok=True)
    with clock.stage("write"):
        write_dataset(ds, out / "results.nc")
    try:
        with clock.stage("results"):
            data = summary(dyn, ds, settings, synthetic=synthetic) | contribution_summary(dyn, pooled, curves)
    except Exception as error:
        # results.nc is written: its summary must be too, saying what failed.
        write_summary(fallback_summary(dyn, settings, error, synthetic=synthetic), out / "summary.json")
        raise
    if figures:
        from musclecontrib.report.figures import write_paper_figures

        report("figures")
        with clock.stage("figures"):
            write_paper_figures(pooled, dyn, out / "figures", dpi=120)
    if timer is not None:
        data["timings"] = clock.to_dict(frames=int(dyn.frames.size))
    write_settings_file(settings, out / SETTINGS_FILE)  # `analyse --config` replays the run
    write_summary(data, out / "summary.json")
    return data, ds
