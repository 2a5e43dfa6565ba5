"""Many trials at once, on Dask.

:func:`run_batch` analyses each trial in its own Dask task (:func:`analyse_one`, which
reads the file and runs :func:`musclecontrib.pipeline.analyse` in the worker, so that
only file names, settings and a small result dict travel between processes) and
writes:

- ``OUT/<trial>/results.nc``, ``OUT/<trial>/summary.json`` and ``OUT/<trial>/inputs.json``
  (the trial, static trial and marker map used) per successful trial (one folder per
  trial, named from the file stem; colliding stems are prefixed with the parent
  folder's name, then numbered);
- ``OUT/<trial>/error.txt`` per failed trial (and no ``results.nc`` or
  ``summary.json``): the one-line message, and for an unexpected exception its
  traceback;
- ``OUT/batch.json``: every trial's status (``done``, ``skipped`` or ``failed``), output
  folder, static trial (or null), error message and run time; the marker map; the
  files left out because they are another trial's static trial;
- ``OUT/group_summary.json``: across the successful trials (done now or before), the
  mean ± SD of each ``peaks_bw`` value and, for each force, how many trials list each
  muscle among its positive and negative top contributors; and the top contributors
  ranked on the group's mean cycle (``top_contributors_of_group_mean``); where trials
  carry forces measured in vivo, their pooled measured peaks and the estimated −
  measured statistics (:func:`musclecontrib.validation.pool_measured_peaks`);
- ``OUT/group_results.nc``: the mean cycles (contributions, joint and muscle forces)
  pooled over all the cycles of all the successful trials, mean ± SD
  (:func:`musclecontrib.results.group_dataset`), as the paper averages five cycles.

A trial whose folder already has ``summary.json`` is skipped unless ``force`` (so rerun
with ``force`` after changing a trial's static trial or the marker map); a failed trial
does not stop the others. Subject metadata may come from a CSV of subjects (columns
``file,mass_kg,height_m,sex,static,side``; only ``file`` is required; empty cells keep
the file's value) that overrides the C3D's (:mod:`musclecontrib.batch_inputs`). A trial
whose side is ``both`` (its ``side`` cell, or the batch's ``side``) is analysed once per
limb, into ``OUT/<trial>_right`` and ``OUT/<trial>_left``.

Static (calibration) trials, passed to :func:`musclecontrib.pipeline.analyse` exactly
as ``musclecontrib analyse TRIAL --static STATIC`` does:

- the subjects CSV's ``static`` column: the static trial's path, relative to the CSV's
  folder or absolute;
- for trials without one there, ``static_pattern``: a glob (``"*_ST.c3d"``) matched in
  the trial's own folder; exactly one file other than the trial must match, otherwise
  that trial fails with a message naming it and the pattern;
- otherwise none (the model from the walking trial's first frames, as ``analyse``).

A file that is another trial's static trial is not analysed as a walking trial (so a
glob over a whole folder may include the static trials). A ``marker_map`` (CSV or JSON,
as ``analyse --marker-map``) renames the marker labels of every trial and of its static
trial; a map that does not exist is refused before any work, one that cannot be read or
applied fails each trial with its message. A static trial that cannot be read fails its
trial only, with a message naming the static file.
"""

from __future__ import annotations

import json
import math
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from musclecontrib.batch_inputs import (
    SIDE_CHOICES,
    SIDE_COLUMN,
    STATIC_COLUMN,
    SUBJECT_COLUMNS,
    absolute_path,
    check_static_pattern,
    find_static,
    output_names,
    overrides_for,
    read_subjects,
    static_for,
)
from musclecontrib.errors import MuscleContribError
from musclecontrib.io.writers import write_atomic, write_json
from musclecontrib.validation import pool_measured_peaks, summary_stats

#: Files a successful analysis writes in its folder (removed when a trial fails).
RESULT_FILES: tuple[str, ...] = ("results.nc", "summary.json", "inputs.json")
#: The group's pooled mean cycles, in the batch's output folder.
GROUP_RESULTS = "group_results.nc"


@dataclass
class TrialOutcome:
    """What happened to one trial of a batch.

    Attributes
    ----------
    file
        The trial file.
    output
        Its output folder.
    status
        ``"done"`` (analysed now), ``"skipped"`` (already had ``summary.json``) or
        ``"failed"``.
    error
        One-line error message of a failed trial (None otherwise).
    seconds
        Wall time of the analysis in the worker, s (None when skipped, or failed before
        the analysis: no static trial found).
    static
        The static trial used (for a skipped trial: by the run that analysed it, as its
        ``inputs.json`` records), or the one given to a failed trial; None without one.
    side
        The limb analysed (a trial analysed on both sides has one outcome per side).
    qp_failed_frames
        Frames of a done trial whose QP failed (left NaN in its results), None when
        not analysed now.
    qp_failure
        Why they failed, one clause per run of frames with the same cause (the
        ``why`` of ``summary.json`` → ``qp.infeasibility``), None without failures.
    """

    file: Path
    output: Path
    status: str
    error: str | None = None
    seconds: float | None = None
    static: Path | None = None
    side: str = "right"
    qp_failed_frames: int | None = None
    qp_failure: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready outcome."""
        return {
            "file": str(self.file),
            "output": str(self.output),
            "side": self.side,
            "status": self.status,
            "static": None if self.static is None else str(self.static),
            "error": self.error,
            "seconds": None if self.seconds is None else round(self.seconds, 3),
            "qp_failed_frames": self.qp_failed_frames,
            "qp_failure": self.qp_failure,
        }


@dataclass
class BatchReport:
    """The outcome of :func:`run_batch`.

    Attributes
    ----------
    out
        The batch's output folder.
    trials
        One outcome per walking trial (the input files less ``static_trials``), in
        input order.
    elapsed_s
        Wall time of the whole batch (cluster start included), s.
    workers
        Number of Dask workers used.
    group_summary
        The content of ``group_summary.json``.
    marker_map
        The marker map applied to every trial and static trial (None: labels kept).
    static_trials
        Input files not analysed because they are another trial's static trial.
    """

    out: Path
    trials: list[TrialOutcome]
    elapsed_s: float
    workers: int
    group_summary: dict[str, Any] = field(default_factory=dict)
    marker_map: Path | None = None
    static_trials: list[Path] = field(default_factory=list)

    @property
    def done(self) -> list[TrialOutcome]:
        """Trials analysed by this run."""
        return [t for t in self.trials if t.status == "done"]

    @property
    def skipped(self) -> list[TrialOutcome]:
        """Trials skipped because their folder already had ``summary.json``."""
        return [t for t in self.trials if t.status == "skipped"]

    @property
    def failed(self) -> list[TrialOutcome]:
        """Trials whose analysis failed."""
        return [t for t in self.trials if t.status == "failed"]

    @property
    def trials_per_minute(self) -> float:
        """Analysed trials per minute of wall time (0 when none was analysed)."""
        return 60.0 * len(self.done) / self.elapsed_s if self.done and self.elapsed_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The content of ``batch.json``."""
        return {
            "out": str(self.out),
            "workers": self.workers,
            "elapsed_s": round(self.elapsed_s, 3),
            "trials_per_minute": round(self.trials_per_minute, 3),
            "counts": {"done": len(self.done), "skipped": len(self.skipped), "failed": len(self.failed)},
            "marker_map": None if self.marker_map is None else str(self.marker_map),
            "static_trials_not_analysed": [str(p) for p in self.static_trials],
            "trials": [t.to_dict() for t in self.trials],
            "failed": [{"file": str(t.file), "error": t.error} for t in self.failed],
        }


# ------------------------------------------------------------------ settings, inputs
def settings_from_dict(data: dict[str, Any]) -> Any:
    """Rebuild the analysis settings from their ``to_dict()``
    (:meth:`musclecontrib.settings.AnalysisSettings.from_dict`)."""
    from musclecontrib.settings import AnalysisSettings

    return AnalysisSettings.from_dict(data)


def error_message(error: BaseException) -> str:
    """One line: a MuscleContribError's message as it is; other errors with their type."""
    if isinstance(error, MuscleContribError):
        text = str(error)
    else:
        text = f"{type(error).__name__}: {error}"
    return " ".join(text.split())


# ------------------------------------------------------------------------ the task
def _clean_outputs(out_dir: Path) -> None:
    for name in RESULT_FILES:
        (out_dir / name).unlink(missing_ok=True)


def _write_error(out_dir: Path, message: str, details: str | None = None) -> None:
    text = message + "\n" + (f"\n{details}" if details else "")
    write_atomic(out_dir / "error.txt", lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _fail(out_dir: Path, message: str, details: str | None = None) -> None:
    """Remove the folder's results and write its ``error.txt`` (best effort)."""
    try:
        _clean_outputs(out_dir)
        _write_error(out_dir, message, details)
    except OSError:
        pass


def _read(path: Path, options: dict[str, Any], mapping: dict[str, str] | None, *, walking: bool = True) -> Any:
    """Read a trial and rename its markers, as ``musclecontrib analyse`` loads a file. An
    OpenSim walking trial (``.trc``) takes its ground reactions from the files OpenSim's
    naming puts beside it (:func:`musclecontrib.io.trc.opensim_companions`)."""
    from musclecontrib.io import read_trial
    from musclecontrib.protocol import rename_markers

    if walking and path.suffix.lower() == ".trc":
        from musclecontrib.io.trc import opensim_companions

        options = dict(options) | opensim_companions(path)
    trial = read_trial(path, **options)
    return rename_markers(trial, mapping) if mapping is not None else trial


def analyse_one(
    path: str | Path,
    out_dir: str | Path,
    settings_dict: dict[str, Any],
    subject_overrides: dict[str, Any] | None = None,
    *,
    static: str | Path | None = None,
    marker_map: str | Path | None = None,
) -> dict[str, Any]:
    """Analyse one trial into ``out_dir`` (the Dask task of :func:`run_batch`).

    Reads the trial (with ``subject_overrides``: ``mass_kg``, ``height_m``, ``sex``) and
    its ``static`` trial (file values only, as ``analyse --static``), renames both
    trials' markers with ``marker_map`` (CSV or JSON, as ``analyse --marker-map``),
    runs :func:`musclecontrib.pipeline.analyse` and writes ``out_dir/inputs.json``
    (``{"file", "static", "marker_map", "subject_overrides"}``). Never raises for a bad
    trial: the error is returned, written to ``out_dir/error.txt``, and any
    ``results.nc``/``summary.json``/``inputs.json`` of the folder is removed. An
    unreadable static trial's message starts with ``static trial`` and its path.

    Returns
    -------
    dict
        ``{"file", "output", "status": "done"|"failed", "static", "error", "seconds"}``
        (``static`` as a string or None; ``seconds`` the wall time, s); a done trial
        also carries its ``summary`` (summary.json's content) and ``group_means``
        (:func:`musclecontrib.results.group_means` of its results), which the group
        step uses instead of reading the files back.
    """
    start = time.perf_counter()
    path, out_dir = Path(path), Path(out_dir)
    static_path = None if static is None else Path(static)
    result = {"file": str(path), "output": str(out_dir), "static": None if static_path is None else str(static_path)}
    try:
        from musclecontrib.pipeline import analyse_with_dataset
        from musclecontrib.protocol import read_label_mapping
        from musclecontrib.results import group_means

        settings = settings_from_dict(settings_dict)
        mapping = read_label_mapping(marker_map) if marker_map is not None else None
        options = {k: v for k, v in (subject_overrides or {}).items() if k in SUBJECT_COLUMNS and v is not None}
        trial = _read(path, options, mapping)
        static_trial = None
        if static_path is not None:
            try:
                static_trial = _read(static_path, {}, mapping, walking=False)
            except MuscleContribError as error:
                text = str(error)
                if not text.startswith(str(static_path)):
                    text = f"{static_path}: {text}"
                raise MuscleContribError(f"static trial {text}") from None
        data, dataset = analyse_with_dataset(trial, static_trial, settings, out_dir)
        carried = {"summary": data, "group_means": group_means(dataset)}
        write_json(
            out_dir / "inputs.json",
            {
                "file": str(path),
                "static": result["static"],
                "marker_map": None if marker_map is None else str(marker_map),
                "subject_overrides": options,
            },
        )
    except Exception as error:  # noqa: BLE001 - every failure is reported, the batch carries on
        message = error_message(error)
        _fail(out_dir, message, None if isinstance(error, MuscleContribError) else traceback.format_exc())
        return result | {"status": "failed", "error": message, "seconds": time.perf_counter() - start}
    (out_dir / "error.txt").unlink(missing_ok=True)
    return (
        result
        | {"status": "done", "error": None, "seconds": time.perf_counter() - start}
        | carried
        | _qp_failures(data)
    )


def _qp_failures(data: dict[str, Any]) -> dict[str, Any]:
    """``qp_failed_frames`` and ``qp_failure`` of a done trial's outcome, from its summary."""
    qp = data.get("qp") or {}
    failed = list(qp.get("failed") or [])
    why = "; ".join(
        f"frames {run['frames'][0]}–{run['frames'][1]}: {run['why']}"
        for run in qp.get("infeasibility") or []
        if run.get("why")
    )
    return {"qp_failed_frames": len(failed), "qp_failure": (why or f"{len(failed)} frames failed") if failed else None}


def _recorded_static(out_dir: Path) -> Path | None:
    """The static trial a previous run recorded in ``out_dir/inputs.json`` (None if none)."""
    try:
        recorded = json.loads((out_dir / "inputs.json").read_text(encoding="utf-8")).get("static")
    except (OSError, ValueError, AttributeError):
        return None
    return Path(recorded) if isinstance(recorded, str) else None


# ------------------------------------------------------------------- group summary
def group_summary(summaries: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Across trials: mean ± SD of ``peaks_bw`` and counts of top contributors.

    Parameters
    ----------
    summaries
        ``{trial name: summary.json content}`` of the successful trials.

    Returns
    -------
    dict
        ``{"trials": [...], "n_trials", "peaks_bw": {key: {"value": {mean, sd, n},
        "percent": {mean, sd, n}}}, "top_contributors": {force: {"positive": {muscle:
        count}, "negative": {...}}}}``; SD is the sample SD (ddof 1; 0 for one trial);
        counts are sorted from the most frequent; a peak missing from a trial is left
        out of that key's statistics. When the analyses are of both limbs (``side`` of
        their ``subject``), ``by_side`` holds the same statistics per limb
        (``{"right": {...}, "left": {...}}``) beside the pooled ones. When trials carry
        forces measured in vivo (``measured_peaks_bw``), ``measured_trials``,
        ``measured_peaks_bw`` (pooled) and ``measured_vs_estimated`` (measured,
        estimated and estimated − measured, paired per trial) are added
        (:func:`musclecontrib.validation.pool_measured_peaks`).
    """
    out = _group(summaries)
    sides = {str((data.get("subject") or {}).get("side", "right")) for data in summaries.values()}
    if len(sides) > 1:
        out["by_side"] = {
            side: _group(
                {
                    name: data
                    for name, data in summaries.items()
                    if str((data.get("subject") or {}).get("side", "right")) == side
                }
            )
            for side in sorted(sides, key=lambda s: (s != "right", s))
        }
    return out


def _group(summaries: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """:func:`group_summary`'s statistics over ``summaries`` (no split by limb)."""
    peaks: dict[str, dict[str, list[float]]] = {}
    tops: dict[str, dict[str, Counter[str]]] = {}
    for data in summaries.values():
        for key, peak in (data.get("peaks_bw") or {}).items():
            entry = peaks.setdefault(key, {"value": [], "percent": []})
            for part in ("value", "percent"):
                if peak.get(part) is not None and math.isfinite(peak[part]):
                    entry[part].append(float(peak[part]))
        for force, ranked in (data.get("top_contributors") or {}).items():
            counters = tops.setdefault(force, {"positive": Counter(), "negative": Counter()})
            for side in ("positive", "negative"):
                counters[side].update(ranked.get(side, []))
    return {
        "trials": sorted(summaries),
        "n_trials": len(summaries),
        "peaks_bw": {
            key: {part: summary_stats(values) for part, values in entry.items() if values}
            for key, entry in peaks.items()
        },
        "top_contributors": {
            force: {side: dict(sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))) for side, c in counters.items()}
            for force, counters in tops.items()
        },
        **pool_measured_peaks(summaries),
    }


def _group_results(out: Path, results: list[Path], carried: dict[Path, Any] | None = None) -> dict[str, Any]:
    """Write ``OUT/group_results.nc`` (the mean cycles pooled over all the trials'
    cycles, :func:`musclecontrib.results.group_dataset`) and return what
    ``group_summary.json`` says of it: the file, the cycles pooled, the trials left out,
    and METHOD.md §8's ranking on the group mean (``top_contributors_of_group_mean``)."""
    from musclecontrib.results import (
        group_dataset,
        group_top_contributors,
        write_dataset,
    )

    target = out / GROUP_RESULTS
    dataset, skipped = group_dataset(results, carried)
    if dataset is None:
        target.unlink(missing_ok=True)  # a stale file would describe other trials
        return {"group_results": None, "group_results_skipped": skipped}
    write_dataset(dataset, target)
    return {
        "group_results": {
            "file": GROUP_RESULTS,
            "n_trials": int(dataset.attrs["n_trials"]),
            "n_cycles": int(dataset.attrs["n_cycles"]),
        },
        "group_results_skipped": skipped,
        "top_contributors_of_group_mean": group_top_contributors(dataset),
    }


# ---------------------------------------------------------------------- the batch
def _progress(enabled: bool) -> Any:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        disable=not enabled,
        transient=False,
    )


def _client(workers: int, scheduler: str | None) -> tuple[Any, Any]:
    import logging

    from distributed import Client, LocalCluster

    # distributed does not annotate Client's and LocalCluster's constructors (no-untyped-call)
    if scheduler is not None:
        return Client(scheduler), None  # type: ignore[no-untyped-call]
    # The scheduler's HTTP server (dashboard, /metrics) takes any free port: with the
    # default (8787, also used when the dashboard is off) a second batch on the same
    # machine fails to start while another holds the port.
    cluster = LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)  # type: ignore[no-untyped-call]
    # The local workers are this batch's own processes, each analysing trial after trial:
    # freed memory is kept for the next trial's arrays, as the command line keeps it
    # (musclecontrib.process; dask's nanny starts them with MALLOC_TRIM_THRESHOLD_=65536,
    # which hands every freed block back to the kernel to be faulted in again). A plugin,
    # so that a worker the nanny restarts gets it too. Not done on a scheduler given by
    # address: its workers are someone else's processes.
    client.register_plugin(_keep_freed_memory_plugin())
    return client, cluster


def _keep_freed_memory_plugin() -> Any:
    """A worker plugin that calls :func:`musclecontrib.process.keep_freed_memory` in each
    worker it is set up in (made here: distributed is imported only for a cluster)."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class KeepFreedMemory(WorkerPlugin):
        name = "musclecontrib-keep-freed-memory"

        def setup(self, worker: Any) -> None:
            from musclecontrib.process import keep_freed_memory

            keep_freed_memory()

    return KeepFreedMemory()


def with_side(settings_dict: dict[str, Any], side: str) -> dict[str, Any]:
    """The settings (``AnalysisSettings.to_dict()``) with the kinematics' side set."""
    return settings_dict | {"kinematics": settings_dict["kinematics"] | {"side": side}}


def analysis_jobs(names: list[str], sides: list[str]) -> list[tuple[int, str, str]]:
    """``(trial index, limb, folder name)`` of each analysis: one per trial, two for a
    trial on ``"both"`` sides (``<name>_right``, ``<name>_left``); a folder name already
    taken is numbered (``-2``), so that every job has its own folder."""
    jobs = []
    taken: set[str] = set()
    for i, (name, side) in enumerate(zip(names, sides, strict=True)):
        for limb, folder in (
            [("right", f"{name}_right"), ("left", f"{name}_left")] if side == "both" else [(side, name)]
        ):
            candidate, k = folder, 2
            while candidate in taken:
                candidate, k = f"{folder}-{k}", k + 1
            taken.add(candidate)
            jobs.append((i, limb, candidate))
    return jobs


def run_batch(
    paths: list[Path],
    out: Path,
    *,
    settings: Any = None,
    workers: int = 1,
    scheduler: str | None = None,
    force: bool = False,
    subjects_csv: Path | None = None,
    static_pattern: str | None = None,
    marker_map: Path | None = None,
    progress: bool = True,
    side: str | None = None,
) -> BatchReport:
    """Analyse many trials, one Dask task each; resumable, failures recorded.

    Parameters
    ----------
    paths
        Trial files (.c3d or toolbox .mat).
    out
        Output folder: one sub-folder per trial, ``batch.json``, ``group_summary.json``.
    settings
        :class:`~musclecontrib.settings.AnalysisSettings` (default: the paper's).
    workers
        Worker processes of the local cluster (one thread each).
    scheduler
        Address of a running Dask scheduler (``"tcp://host:8786"``; its workers must
        have musclecontrib installed and see the same file system) instead of a local
        cluster; ``"synchronous"`` runs the tasks one after the other in this process
        (no cluster; for debugging).
    force
        Re-analyse trials whose folder already has ``summary.json``.
    subjects_csv
        CSV of subjects (``file,mass_kg,height_m,sex,static,side``) overriding the
        trials' data; ``static`` names the trial's static trial (relative to the CSV's
        folder, or absolute); ``side`` the limb(s) to analyse (right, left, both).
    static_pattern
        For trials without a ``static`` cell: a glob matched in the trial's folder
        (``"*_ST.c3d"``) that must match exactly one other file, the static trial
        (:func:`find_static`); None: no static trial for them.
    marker_map
        CSV or JSON file renaming the marker labels of every trial and static trial
        (as ``musclecontrib analyse --marker-map``).
    progress
        Show a progress bar.
    side
        The limb(s) of every trial without a ``side`` cell in the subjects CSV:
        ``"right"``, ``"left"`` or ``"both"`` (None: the settings' side). A trial
        analysed on both sides gets two folders, ``<trial>_right`` and ``<trial>_left``,
        and one outcome each.

    Returns
    -------
    BatchReport

    Raises
    ------
    MuscleContribError
        No trial, a trial file listed twice, ``workers < 1``, a bad subjects CSV, an
        empty or absolute ``static_pattern``, a ``marker_map`` that does not exist, or
        an unknown ``side``.
        (A trial that cannot be analysed, for instance because its static trial is
        missing or several files match the pattern, or the marker map cannot be read,
        is not an error of the batch: it is reported.)
    """
    from musclecontrib.settings import AnalysisSettings

    start = time.perf_counter()
    paths = [Path(p) for p in paths]
    out = Path(out)
    if not paths:
        raise MuscleContribError("batch: no trial file given")
    if workers < 1:
        raise MuscleContribError(f"batch: workers must be at least 1, got {workers}")
    resolved = [p.absolute() for p in paths]
    duplicates = sorted({str(p) for p in resolved if resolved.count(p) > 1})
    if duplicates:
        raise MuscleContribError(f"batch: trial file(s) listed twice: {', '.join(duplicates)}")
    check_static_pattern(static_pattern)
    if marker_map is not None:
        marker_map = absolute_path(Path(marker_map))
        if not marker_map.exists():
            raise MuscleContribError(f"batch: marker map {marker_map}: no such file")
    settings = settings if settings is not None else AnalysisSettings()
    default_side = side if side is not None else settings.kinematics.side
    if default_side not in SIDE_CHOICES:
        raise MuscleContribError(f"batch: side must be one of {', '.join(SIDE_CHOICES)}, got {default_side!r}")
    settings_dict = settings.to_dict()
    subjects = read_subjects(subjects_csv) if subjects_csv is not None else {}

    # Static trials: found here (cheap), read in the worker. A failure to find one
    # fails its trial only; a file that is another trial's static is not a trial.
    overrides = [overrides_for(p, subjects) for p in paths]
    statics: list[Path | None] = []
    static_errors: list[str | None] = []
    for path, values in zip(paths, overrides, strict=True):
        try:
            statics.append(static_for(path, values, static_pattern))
            static_errors.append(None)
        except MuscleContribError as error:
            statics.append(None)
            static_errors.append(error_message(error))
    users: dict[Path, set[int]] = {}
    for j, static in enumerate(statics):
        if static is not None:
            users.setdefault(static, set()).add(j)
    is_static = [bool(users.get(absolute_path(path), set()) - {i}) for i, path in enumerate(paths)]
    keep = [i for i in range(len(paths)) if not is_static[i]]
    static_only = [paths[i] for i in range(len(paths)) if is_static[i]]
    if not keep:
        raise MuscleContribError("batch: every file given is another one's static trial; no walking trial left")
    paths, overrides = [paths[i] for i in keep], [overrides[i] for i in keep]
    statics, static_errors = [statics[i] for i in keep], [static_errors[i] for i in keep]
    # One job per trial and limb: a trial on both sides gets <name>_right and <name>_left.
    jobs = analysis_jobs(output_names(paths), [o.get(SIDE_COLUMN, default_side) for o in overrides])
    paths, overrides = [paths[i] for i, _, _ in jobs], [overrides[i] for i, _, _ in jobs]
    statics, static_errors = [statics[i] for i, _, _ in jobs], [static_errors[i] for i, _, _ in jobs]
    sides = [limb for _, limb, _ in jobs]
    folders = [out / name for _, _, name in jobs]
    out.mkdir(parents=True, exist_ok=True)

    outcomes: list[TrialOutcome | None] = [None] * len(paths)
    todo = []
    for i, (path, folder) in enumerate(zip(paths, folders, strict=True)):
        if not force and (folder / "summary.json").is_file():
            outcomes[i] = TrialOutcome(path, folder, "skipped", static=_recorded_static(folder), side=sides[i])
        elif (static_error := static_errors[i]) is not None:
            _fail(folder, static_error)
            outcomes[i] = TrialOutcome(path, folder, "failed", static_error, side=sides[i])
        else:
            todo.append(i)

    carried: dict[int, dict[str, Any]] = {}  # the summaries and mean cycles the workers sent back

    def record(i: int, result: dict[str, Any]) -> None:
        if result["status"] == "done" and "summary" in result:
            carried[i] = {"summary": result["summary"], "group_means": result["group_means"]}
        outcomes[i] = TrialOutcome(
            paths[i],
            folders[i],
            result["status"],
            result["error"],
            result["seconds"],
            static=statics[i],
            side=sides[i],
            qp_failed_frames=result.get("qp_failed_frames"),
            qp_failure=result.get("qp_failure"),
        )

    def task_options(i: int) -> dict[str, Any]:
        return {
            "static": None if statics[i] is None else str(statics[i]),
            "marker_map": None if marker_map is None else str(marker_map),
        }

    n_workers = workers
    with _progress(progress) as bar:
        task = bar.add_task(f"batch ({len(todo)} to analyse, {len(paths) - len(todo)} done before)", total=len(todo))
        if todo and scheduler == "synchronous":
            for i in todo:
                record(
                    i,
                    analyse_one(
                        paths[i], folders[i], with_side(settings_dict, sides[i]), overrides[i], **task_options(i)
                    ),
                )
                bar.advance(task)
        elif todo:
            from distributed import as_completed

            client, cluster = _client(workers, scheduler)
            try:
                n_workers = len(client.scheduler_info().get("workers", {})) or workers
                futures = {
                    client.submit(
                        analyse_one,
                        str(paths[i].absolute()),
                        str(folders[i].absolute()),
                        with_side(settings_dict, sides[i]),
                        overrides[i],
                        key=f"analyse-{folders[i].name}-{time.time_ns()}",
                        pure=False,
                        **task_options(i),
                    ): i
                    for i in todo
                }
                for future in as_completed(futures):  # type: ignore[no-untyped-call]  # distributed: unannotated
                    i = futures[future]
                    try:
                        record(i, future.result())
                    except Exception as error:  # noqa: BLE001 - a lost worker fails its trial only
                        message = error_message(error)
                        _fail(folders[i], message)
                        outcomes[i] = TrialOutcome(
                            paths[i], folders[i], "failed", message, static=statics[i], side=sides[i]
                        )
                    bar.advance(task)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()

    trials = [o for o in outcomes if o is not None]
    summaries = {}
    for i, outcome in enumerate(outcomes):
        if outcome is None or outcome.status not in ("done", "skipped"):
            continue
        if i in carried:  # analysed now: the worker sent its summary back
            summaries[outcome.output.name] = carried[i]["summary"]
            continue
        try:  # done by an earlier run (resumed): read its files
            summaries[outcome.output.name] = json.loads((outcome.output / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            outcome.status, outcome.error = "failed", f"{outcome.output / 'summary.json'}: unreadable ({error})"
    group = group_summary(summaries)
    in_memory = {
        o.output / "results.nc": carried[i]["group_means"]
        for i, o in enumerate(outcomes)
        if i in carried and o is not None
    }
    group.update(
        _group_results(
            out,
            [o.output / "results.nc" for o in trials if o.status in ("done", "skipped") and o.output.name in summaries],
            in_memory,
        )
    )
    report = BatchReport(
        out=out,
        trials=trials,
        elapsed_s=time.perf_counter() - start,
        workers=n_workers,
        group_summary=group,
        marker_map=marker_map,
        static_trials=static_only,
    )
    write_json(out / "group_summary.json", group)
    write_json(out / "batch.json", report.to_dict())
    return report


__all__ = [
    "SIDE_CHOICES",
    "SIDE_COLUMN",
    "STATIC_COLUMN",
    "SUBJECT_COLUMNS",
    "BatchReport",
    "TrialOutcome",
    "analyse_one",
    "analysis_jobs",
    "error_message",
    "find_static",
    "group_summary",
    "output_names",
    "read_subjects",
    "run_batch",
    "settings_from_dict",
    "static_for",
    "with_side",
]
