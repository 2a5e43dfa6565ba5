"""One trial end to end: read → preprocess → model → kinematics → dynamics →
static optimisation → contributions → analysis → report.

The pipeline layer owns the end-to-end analysis (:func:`analyse`); the CLI and the
batch only call it. Each stage is a function of the previous stage's output
(:mod:`musclecontrib.stage_data` holds those outputs); settings are frozen,
JSON-serialisable dataclasses with units in their field names
(:class:`~musclecontrib.settings.AnalysisSettings`), recorded in every result.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np
from numpy.typing import NDArray

from musclecontrib.analysis import kinematics_summary, normalised_angles
from musclecontrib.errors import GapTooLongError, MissingMarkerError, MuscleContribError, NoContactError
from musclecontrib.joint_angles import grood_suntay_translation_m, joint_angles_deg
from musclecontrib.kinematics import derivatives, initial_q, solve_kinematics_with_restarts
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.joints import AnklePoints, resolve_ankle_points
from musclecontrib.model.marker_set import cluster_candidates, complete_trial
from musclecontrib.model.muscles.strength import line_max_isometric_force_n
from musclecontrib.model.registration import talocrural_offset, tlem_patellofemoral
from musclecontrib.model.segments import scs_axes
from musclecontrib.model.subject import (
    MarkerFrames,
    SubjectModel,
    build_subject_model,
    build_subject_model_from_toolbox,
    right_limb,
    with_ankle_offset,
    with_joint_parameters,
)
from musclecontrib.optimisation import OptimisationSettings, StaticProblem, build_problem, solve_problem
from musclecontrib.protocol import (
    Protocol,
    SubjectMeasurements,
    load_protocol,
    other_protocol_hint,
    subject_measurements,
)
from musclecontrib.qp_infeasibility import Infeasibility
from musclecontrib.qp_infeasibility import diagnose as diagnose_infeasibility
from musclecontrib.reconstruction import LandmarkReport
from musclecontrib.settings import AnalysisSettings
from musclecontrib.settings_file import SETTINGS_FILE, write_settings_file
from musclecontrib.signals import (
    Cycle,
    GapReport,
    SpikeReport,
    cycles_from_events,
    fill_gaps,
    filter_plate_wrench,
    gait_cycles,
    lowpass,
    remove_spikes,
    require_plate_cycles,
)
from musclecontrib.stage_data import DynamicsOutput, KinematicsOutput, KinematicsSettings, TrialWindow
from musclecontrib.timing import StageTimer, null_timer
from musclecontrib.trial import Side, Trial

if TYPE_CHECKING:
    from musclecontrib.contributions import Contributions
    from musclecontrib.model.muscles import MusclePaths

__all__ = [
    "AnalysisSettings",
    "DynamicsOutput",
    "KinematicsOutput",
    "KinematicsSettings",
    "ProgressCallback",
    "analyse",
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

#: ``progress(stage, done, total)``: the stage running (``"kinematics"``, ``"static
#: optimisation"``, ``"contributions"`` — these two alternate chunk by chunk on a long
#: trial —, ``"writing results"``, ``"figures"``) and, for the static optimisation and
#: the contributions, the frames done and their total (None otherwise).
ProgressCallback = Callable[[str, "int | None", "int | None"], None]


def prepare_plates(trial: Trial, settings: KinematicsSettings, *, markers_filtered: bool = True) -> Trial:
    """Low-pass filter the trial's force plates as ``settings.grf_filter`` says.

    The ground reaction is filtered as a wrench, each contact on its own
    (:func:`musclecontrib.signals.filter_plate_wrench`), through the low-passes of
    :meth:`KinematicsSettings.grf_cutoffs_hz`: by default (``"consistent"``) those the
    accelerations went through (Bisseling & Hof 2006), or one at ``kinetics_cutoff_hz``
    (``"kinetics"``, METHOD.md §8: 10 Hz), or none. Unloaded frames stay exactly zero.

    Parameters
    ----------
    trial
        The trial (C3D or toolbox format).
    settings
        Kinematics settings (``grf_filter``, the cut-offs).
    markers_filtered
        The pipeline low-passes this trial's markers at ``marker_cutoff_hz`` (C3D
        trials); False for the toolbox format, whose markers are used as stored.
    """
    cutoffs = settings.grf_cutoffs_hz(markers_filtered=markers_filtered)
    if not cutoffs or not trial.plates:
        return trial
    plates = tuple(filter_plate_wrench(plate, trial.point_rate_hz, cutoffs, trial.vertical) for plate in trial.plates)
    return trial.replace(plates=plates)


def prepare_markers(trial: Trial, settings: KinematicsSettings) -> Trial:
    """Remove marker spikes (``settings.despike``), fill gaps (cubic splines) and low-pass
    filter the markers of a C3D trial, and filter its force plates (:func:`prepare_plates`).

    Spikes (:func:`musclecontrib.signals.remove_spikes`) become gaps and are filled with
    the others. Markers missing at the start or end of the trial (or with a spike there)
    stay NaN there (the filter runs on each valid stretch).
    """
    return prepare_markers_with_report(trial, settings)[0]


def prepare_markers_with_report(trial: Trial, settings: KinematicsSettings) -> tuple[Trial, SpikeReport | None]:
    """:func:`prepare_markers`, also returning the spikes removed (None when not searched)."""
    trial, spikes, _ = _prepare_markers(trial, settings, long_gaps="raise")
    return trial, spikes


def _prepare_markers(
    trial: Trial, settings: KinematicsSettings, *, long_gaps: Literal["raise", "keep"]
) -> tuple[Trial, SpikeReport | None, GapReport | None]:
    """:func:`prepare_markers_with_report`, also returning the gaps (``long_gaps="keep"``:
    the long interior ones left NaN)."""
    if not trial.marker_labels:
        return trial, None, None
    trial = prepare_plates(trial, settings)
    markers, spikes = trial.markers_m, None
    if settings.despike:
        markers, spikes = remove_spikes(
            markers,
            trial.marker_labels,
            trial.point_rate_hz,
            threshold_m=settings.spike_threshold_m,
            noise_factor=settings.spike_noise_factor,
            max_spike_s=settings.max_spike_s,
            source=str(trial.source),
        )
    filled, gaps = fill_gaps(
        markers,
        trial.marker_labels,
        max_gap_frames=settings.max_gap_frames,
        source=str(trial.source),
        rate_hz=trial.point_rate_hz,
        long_gaps=long_gaps,
    )
    filtered = lowpass(filled, trial.point_rate_hz, settings.marker_cutoff_hz, axis=0, nan_policy="segments")
    return trial.with_markers(filtered), spikes, gaps


def _cut_at_long_gaps(
    trial: Trial, gaps: GapReport, protocol: Protocol, settings: KinematicsSettings
) -> tuple[Trial, TrialWindow]:
    """The stretch of ``trial`` free of long marker gaps that holds the most complete
    cycles of ``settings.side`` on a plate (the first such stretch on a tie), and its
    :class:`TrialWindow`; a clear error when no stretch holds one."""
    rate = trial.point_rate_hz
    described = tuple(
        f"{g.marker} missing for {g.n_frames} frames ({g.start_frame}–{g.stop_frame - 1}, "
        f"{g.start_frame / rate:.2f}–{(g.stop_frame - 1) / rate:.2f} s)"
        for g in gaps.long_gaps
    )
    best: tuple[int, int, int] | None = None  # (cycles on a plate, start, stop)
    for start, stop in gaps.gap_free_stretches():
        try:
            found = len(
                require_plate_cycles(
                    trial, settings.side, _cycles(trial.cropped(start, stop), protocol, settings, settings.side)
                )
            )
        except (MuscleContribError, ValueError):
            continue
        if best is None or found > best[0]:
            best = (found, start, stop)
    if best is None:
        raise GapTooLongError(
            f"{trial.source}: {'; '.join(described)}: longer than the {settings.max_gap_frames} frames that may "
            f"be filled, and no complete {settings.side} cycle on a plate lies outside them (raise the maximum gap "
            "with --max-gap FRAMES, or fill it in the capture software)"
        )
    _, start, stop = best
    try:
        every = _cycles(trial, protocol, settings, settings.side)
    except MuscleContribError:
        every = []
    left_out = tuple(
        (round(c.start_frame / rate, 3), round(c.end_frame / rate, 3))
        for c in every
        if not (start <= c.start_frame and c.end_frame < stop)
    )
    return trial.cropped(start, stop), TrialWindow(start, stop, described, left_out)


def _protocol(settings: KinematicsSettings) -> Protocol:
    return load_protocol(settings.protocol)


def _foot_labels(trial: Trial, protocol: Protocol) -> dict[str, list[str]]:
    """The protocol's foot markers of each side that the trial has."""
    return {side: protocol.foot_labels(trial, side) for side in ("right", "left")}


def _cycles(trial: Trial, protocol: Protocol, settings: KinematicsSettings, side: Side = "right") -> list[Cycle]:
    """Gait cycles of ``side`` of the trial as analysed (the analysed limb is "right"),
    the detected events by the rules of ``settings`` (``plate_strike``, ``marker_strikes``)."""
    return gait_cycles(
        trial,
        side,
        foot_marker_labels=_foot_labels(trial, protocol),
        pelvis_marker_labels=protocol.pelvis_labels(trial),
        plate_strike=settings.plate_strike,
        marker_strikes=settings.marker_strikes,
    )


def _other_limb_hint(kin: KinematicsOutput, protocol: Protocol | None) -> str:
    """``"; the left foot has 1 full cycle on a plate: analyse it with --side left"``, or ""."""
    if protocol is None:
        return ""
    other = "left" if kin.subject.side == "right" else "right"
    try:
        # The analysed trial is mirrored for a left limb: the other limb is its "left".
        cycles = _cycles(kin.trial, protocol, kin.settings, "left")
    except MuscleContribError:
        return ""
    on_plate = sum(1 for c in cycles if c.plate_index is not None)
    if not on_plate:
        return ""
    return f"; the {other} foot has {on_plate} full cycle(s) on a plate: analyse it with --side {other}"


def _measurements(
    walk: Trial, static: Trial | None, protocol: Protocol, settings: KinematicsSettings
) -> SubjectMeasurements | None:
    if protocol.kind != "plug-in-gait":
        return None
    return subject_measurements(
        walk,
        static=static,
        leg_length_m=settings.leg_length_m,
        knee_width_m=settings.knee_width_m,
        ankle_width_m=settings.ankle_width_m,
    )


def run_kinematics(
    walk: Trial,
    *,
    static: Trial | None = None,
    settings: KinematicsSettings | None = None,
    timer: StageTimer | None = None,
) -> KinematicsOutput:
    """Preprocess, build the subject model, and solve the kinematics of a walking trial.

    Parameters
    ----------
    walk
        Walking trial (C3D with labelled markers, or the authors' toolbox format).
    static
        Optional static trial (C3D) for the segment parameters and marker coordinates.
    settings
        Stage settings (defaults: the paper's).
    timer
        Optional :class:`~musclecontrib.timing.StageTimer`: records ``preprocess`` and
        ``kinematics``.

    Returns
    -------
    KinematicsOutput
    """
    settings = settings or KinematicsSettings()
    if settings.ankle_points == "auto":  # recorded as the placement built (TLEM 2.0's, without a geometry)
        settings = replace(settings, ankle_points=_ankle_points(settings))
    timer = timer or null_timer()
    with timer.stage("preprocess"):
        trial, subject, frames, cycles, spikes, landmarks, window = _prepare(walk, static, settings)
    with timer.stage("kinematics"):
        return replace(
            _solve(trial, subject, frames, cycles, settings), spikes=spikes, landmarks=landmarks, window=window
        )


def _prepare(
    walk: Trial, static: Trial | None, settings: KinematicsSettings
) -> tuple[
    Trial, SubjectModel, MarkerFrames, list[Cycle], SpikeReport | None, LandmarkReport | None, TrialWindow | None
]:
    """Preprocessing, subject model and gait cycles of :func:`run_kinematics`."""
    spikes = None
    landmarks = None
    window = None
    if walk.segment_q:
        if settings.side != "right":
            raise NoContactError(f"{walk.source}: the toolbox format holds a right limb only")
        subject, frames = build_subject_model_from_toolbox(
            walk,
            ankle=settings.ankle,
            joint_alignment=settings.joint_alignment,
            joint_parameters=settings.joint_parameters(),
            ankle_points=_built_ankle_points(settings),
        )
        trial = prepare_plates(walk, settings, markers_filtered=False)
        cycles = cycles_from_events(walk, "right")
    else:
        protocol = _protocol(settings)
        walk = protocol.match_case(walk)
        static = protocol.match_case(static) if static is not None else None
        measurements = _measurements(walk, static, protocol, settings)
        extra = cluster_candidates(walk, static, protocol, settings.max_gap_frames) if static is not None else []
        long_gaps: Literal["raise", "keep"] = "keep" if settings.long_gaps == "cut" else "raise"
        prepared, spikes, gaps = _prepare_markers(protocol.select(walk, extra), settings, long_gaps=long_gaps)
        if gaps is not None and gaps.long_gaps:
            prepared, window = _cut_at_long_gaps(prepared, gaps, protocol, settings)
        prepared_static = prepare_static(protocol.select(static, extra), settings) if static is not None else None
        try:
            prepared, landmarks = complete_trial(
                prepared, prepared_static, protocol, settings.side, measurements, settings.hip_centre
            )
        except MissingMarkerError as error:
            hint = other_protocol_hint(walk, protocol, settings.side)
            if not hint:
                raise
            raise MissingMarkerError(f"{error}{hint}") from None
        subject, frames = build_subject_model(
            prepared,
            side=settings.side,
            static=prepared_static,
            protocol=protocol,
            ankle=settings.ankle,
            joint_alignment=settings.joint_alignment,
            joint_parameters=settings.joint_parameters(),
            measurements=measurements,
            hip_rule=settings.hip_centre,
            ankle_points=_built_ankle_points(settings),
        )
        trial = right_limb(prepared, settings.side, protocol)
        cycles = _cycles(trial, protocol, settings)
    if _ankle_points(settings) == "tlem_talocrural":
        subject = with_ankle_offset(subject, talocrural_offset(subject, load_geometry("tlem2")))
    if settings.patellofemoral != "method":
        # METHOD.md's mechanism re-derived on TLEM 2.0's patella and tendon (its target
        # path is the subject's METHOD.md mechanism, so this comes after the other joints)
        fit = tlem_patellofemoral(subject, load_geometry("tlem2"), settings.patellofemoral)
        subject = with_joint_parameters(subject, fit.parameters)
    return trial, subject, frames, cycles, spikes, landmarks, window


def _ankle_points(settings: KinematicsSettings) -> AnklePoints:
    """The placement of the kinematics' ankle points (``"auto"`` alone, without a geometry
    to follow: TLEM 2.0's, the default geometry)."""
    # resolve_ankle_points is typed ``str -> str``; it returns the choice or a geometry's placement.
    return cast(AnklePoints, resolve_ankle_points(settings.ankle_points, "tlem2"))


def _built_ankle_points(settings: KinematicsSettings) -> AnklePoints:
    """What the subject builders place (the registered placement is applied afterwards)."""
    points = _ankle_points(settings)
    return "method" if points == "tlem_talocrural" else points


def prepare_static(static: Trial, settings: KinematicsSettings) -> Trial:
    """A static trial is used as its mean; only gaps are filled (no filtering)."""
    if static.n_frames < 2 * settings.max_gap_frames:
        return static
    filled, _ = fill_gaps(
        static.markers_m,
        static.marker_labels,
        max_gap_frames=settings.max_gap_frames,
        source=str(static.source),
        rate_hz=static.point_rate_hz,
    )
    return static.with_markers(filled)


def _solve(
    trial: Trial, subject: SubjectModel, frames: MarkerFrames, cycles: list[Cycle], settings: KinematicsSettings
) -> KinematicsOutput:
    model = subject.model
    pelvis_q = frames.segment_q["pelvis"]
    q0 = initial_q(model, frames.segment_q["foot"], frames.segment_q["shank"], frames.segment_q["thigh"])
    result = solve_kinematics_with_restarts(
        model, frames.markers_m, pelvis_q, q0, tol=settings.mko_tolerance, continuation=True
    )
    qdot, qddot = derivatives(
        result.q,
        trial.point_rate_hz,
        cutoff_hz=settings.derivative_cutoff_hz,
        project=settings.project_derivatives,
        model=model,
        pelvis_q=pelvis_q,
    )
    axes = {name: model.scs_axes(result.q, name) for name in ("foot", "shank", "thigh")}
    axes["pelvis"] = scs_axes(pelvis_q, model.segments["pelvis"])
    angles = {
        "hip": joint_angles_deg(axes["pelvis"], axes["thigh"], "hip"),
        "knee": joint_angles_deg(axes["thigh"], axes["shank"], "knee"),
        "ankle": joint_angles_deg(axes["shank"], axes["foot"], "ankle"),
    }
    thigh = model.segment_q(result.q, "thigh")
    shank = model.segment_q(result.q, "shank")
    translation = grood_suntay_translation_m(axes["thigh"], axes["shank"], thigh[:, 6:9], shank[:, 3:6])
    return KinematicsOutput(
        trial=trial,
        subject=subject,
        pelvis_q=pelvis_q,
        result=result,
        qdot=qdot,
        qddot=qddot,
        cycles=cycles,
        angles_deg=angles,
        knee_translation_m=translation,
        settings=settings,
    )


def _frames_text(frames: NDArray[np.intp]) -> str:
    shown = ", ".join(str(int(f)) for f in frames[:12])
    return shown + (" ..." if frames.size > 12 else "")


def foot_wrench(
    trial: Trial, protocol: Protocol | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Ground-on-foot wrench of the (right-limb) trial's foot, all frames.

    The plate contacts made by the right foot (:func:`musclecontrib.signals.plate_contacts`;
    every loaded frame of plate 0 for the toolbox format) give the force, the CoP and
    the free moment. Returns ``wrench (n, 6)`` (zero where unloaded; NaN where the
    plate's signal is corrupt, e.g. a dropout, so that those frames are reported by the
    optimisation rather than silently analysed), ``cop (n, 3)`` (NaN where unloaded) and
    ``loaded (n,)``.

    Raises
    ------
    NoContactError
        The foot is on two plates at once (not supported), naming the frames.
    """
    n = trial.n_frames
    wrench = np.zeros((n, 6))
    cop = np.full((n, 3), np.nan)
    count = np.zeros(n, dtype=int)
    if trial.marker_labels:
        from musclecontrib.signals import plate_contacts

        assert protocol is not None
        foot = _foot_labels(trial, protocol)
        spans = [
            (c.plate_index, c.start_frame, c.end_frame)
            for c in plate_contacts(trial, foot_marker_labels=foot)
            if c.side == "right"
        ]
    else:
        spans = [(0, 0, n)] if trial.plates else []
    for index, start, end in spans:
        plate = trial.plates[index]
        on = np.zeros(n, dtype=bool)
        on[start:end] = True
        if not trial.marker_labels:
            on &= np.all(np.isfinite(plate.cop_m), axis=1)
        wrench[on, :3] = plate.force_n[on]
        wrench[on, 3:] = plate.free_moment_nm[on]
        cop[on] = plate.cop_m[on]
        # Inside a contact, a sample without a CoP is a corrupt signal (dropout): NaN.
        wrench[on & ~np.all(np.isfinite(plate.cop_m), axis=1)] = np.nan
        count += on
    if np.any(count > 1):
        raise NoContactError(
            f"{trial.source}: the foot loads two plates at once at frames {_frames_text(np.flatnonzero(count > 1))}; "
            "not supported"
        )
    return wrench, cop, count > 0


#: Analysed frames per chunk in :func:`analyse` (lever arms, dynamics, static
#: optimisation and contributions; issue 21: memory that does not grow with the trial).
#: Every frame's problem and contributions depend on that frame alone (METHOD.md §§5–7),
#: so the chunked results equal the one-piece run's to rounding (the batched QP's padded
#: products depend on the frames solved together: ≤ 1e-12 of each array's maximum,
#: tested); what a chunk needs and the trial does not keep — lever arms (≈ 64 kB a
#: frame), ``K1`` and ``Z`` (≈ 15 kB), the per-line contributions (≈ 70 kB) — lives one
#: chunk at a time.
#: The EMG-informed optimisation couples all frames through its gains and runs in one
#: piece.
ANALYSIS_CHUNK_FRAMES = 1024


def run_static_optimisation(
    kin: KinematicsOutput,
    settings: AnalysisSettings | None = None,
    *,
    progress: Any = None,
    timer: StageTimer | None = None,
) -> DynamicsOutput:
    """Static optimisation on the full cycles whose stance lands on a plate (METHOD.md §§5–6).

    All analysed frames in one piece (:func:`run_static_optimisation_and_contributions`
    does it chunk by chunk).

    Parameters
    ----------
    kin
        Output of :func:`run_kinematics`.
    settings
        Analysis settings (geometry, weights, solver).
    progress
        Optional callable ``progress(frames_done, frames_total)``.
    timer
        Optional :class:`~musclecontrib.timing.StageTimer`: records ``lever_arms``,
        ``dynamics`` and ``qp``.

    Raises
    ------
    NoContactError
        No full cycle of the side has its stance on a force plate.
    """
    from musclecontrib.model.muscles import muscle_paths

    settings = settings or AnalysisSettings(kinematics=kin.settings)
    analysed = _analysed_frames(kin)
    timer = timer or null_timer()
    with timer.stage("lever_arms"):
        paths = muscle_paths(kin.subject, load_geometry(settings.geometry))
    return _solve_frames(kin, settings, paths, analysed, slice(None), progress=progress, timer=timer)


def run_static_optimisation_and_contributions(
    kin: KinematicsOutput,
    settings: AnalysisSettings | None = None,
    *,
    progress: ProgressCallback | None = None,
    timer: StageTimer | None = None,
    chunk_frames: int = ANALYSIS_CHUNK_FRAMES,
) -> tuple[DynamicsOutput, Contributions]:
    """:func:`run_static_optimisation` and the per-muscle contributions (METHOD.md §§5–8),
    ``chunk_frames`` analysed frames at a time, so that memory does not grow with the
    trial beyond its per-frame results.

    Returns
    -------
    DynamicsOutput
        As :func:`run_static_optimisation`'s, except that with more than one chunk its
        per-chunk intermediates ``lever_arms``, ``k1`` and ``z`` are None.
    Contributions
        The muscles' contributions
        (:func:`musclecontrib.contributions.muscle_contributions`), all analysed frames;
        with more than one chunk, without ``inertial_wrench`` (None).

    ``progress(stage, frames_done, frames_total)`` (:data:`ProgressCallback`) reports
    ``"static optimisation"`` while a chunk's QPs are solved and ``"contributions"``
    once its contributions are computed, the frames counted over the chunks;
    ``timer`` records ``lever_arms``, ``dynamics``, ``qp``, ``contributions`` and
    ``results`` (the pooling into muscles) summed over the chunks. The EMG-informed
    optimisation (``settings.optimisation.emg_informed``) runs in one piece.
    """
    from musclecontrib.contributions import compute_contributions, muscle_contributions
    from musclecontrib.model.muscles import muscle_paths

    if chunk_frames < 1:
        raise MuscleContribError(f"analysis: chunk_frames must be at least 1, got {chunk_frames}")
    settings = settings or AnalysisSettings(kinematics=kin.settings)
    analysed = _analysed_frames(kin)
    timer = timer or null_timer()
    with timer.stage("lever_arms"):
        paths = muscle_paths(kin.subject, load_geometry(settings.geometry))
    n = analysed.frames.size
    # chunks start on the batched QP's cold frames (every 2**levels-th: qp_batched.solve_sequence),
    # so that every frame has the warm start it has in one piece
    align = 2 ** max(int(settings.optimisation.batched_levels), 0)
    size = n if settings.optimisation.emg_informed else max(align, chunk_frames // align * align)

    def report(stage: str, done: int, total: int) -> None:
        if progress is not None:
            progress(stage, done, total)

    # The trial's per-frame results are allocated once and filled chunk by chunk.
    ground = _FrameFill(n)
    result = _FrameFill(n)
    pooled_fill = _FrameFill(n)
    infeasibility: list[Infeasibility] = []
    template: tuple[DynamicsOutput, Contributions] | None = None
    for begin in range(0, n, size):
        rows = slice(begin, min(begin + size, n))

        def chunk_progress(done: int, total: int, begin: int = begin) -> None:
            report("static optimisation", begin + done, n)

        dyn = _solve_frames(kin, settings, paths, analysed, rows, progress=chunk_progress, timer=timer)
        report("contributions", begin, n)
        with timer.stage("contributions"):
            contrib = compute_contributions(dyn, settings.contributions)
        with timer.stage("results"):
            part = muscle_contributions(contrib, dyn)
        del contrib
        report("contributions", rows.stop, n)
        if n <= size:  # one chunk: everything kept, as run_static_optimisation gives it
            return dyn, part
        part = replace(part, inertial_wrench=None)
        ground.add(rows, ground=dyn.ground)
        result.add(rows, **{name: getattr(dyn.result, name) for name in _RESULT_ARRAYS})
        pooled_fill.add(rows, **{name: getattr(part, name) for name in _CONTRIBUTION_ARRAYS})
        infeasibility += [replace(found, frame=found.frame + begin) for found in dyn.infeasibility]
        if template is None:
            template = (replace(dyn, lever_arms=None, k1=None, z=None), part)
        del dyn, part
    assert template is not None
    first, part = template
    dyn = replace(
        first,
        frames=analysed.frames,
        ground=ground.arrays["ground"],
        wrench=analysed.wrench,
        cop_m=analysed.cop_m,
        stance=analysed.stance,
        infeasibility=tuple(infeasibility),
        # mypy checks a ** dict against every field; its keys are the array fields only
        # (_RESULT_ARRAYS, _CONTRIBUTION_ARRAYS).
        result=replace(first.result, **result.arrays),  # type: ignore[arg-type]
    )
    return dyn, replace(part, **pooled_fill.arrays)  # type: ignore[arg-type]


#: The per-frame arrays of a StaticResult and of a Contributions, filled chunk by chunk.
_RESULT_ARRAYS = ("muscle_forces_n", "forces_n", "status", "iterations", "equality_residual_n", "solve_time_s")
_CONTRIBUTION_ARRAYS = (
    "frames",
    "stance",
    "computed",
    "wrench",
    "free_moment_nm",
    "motion_inertial_forces_n",
    "forces_n",
    "equation_residual_n",
    "support_wrench",
    "support_forces_n",
)


class _FrameFill:
    """Arrays over ``n`` frames, allocated at the first chunk and filled chunk by chunk
    (text arrays, whose width varies, are joined at the end)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._arrays: dict[str, NDArray[Any]] = {}
        self._text: dict[str, list[NDArray[Any]]] = {}

    def add(self, rows: slice, **values: NDArray[Any]) -> None:
        for name, value in values.items():
            value = np.asarray(value)
            if value.dtype.kind in "UO":
                self._text.setdefault(name, []).append(value)
                continue
            if name not in self._arrays:
                self._arrays[name] = np.empty((self.n, *value.shape[1:]), dtype=value.dtype)
            self._arrays[name][rows] = value

    @property
    def arrays(self) -> dict[str, NDArray[Any]]:
        return self._arrays | {name: np.concatenate(parts) for name, parts in self._text.items()}


@dataclass(frozen=True, eq=False)
class _AnalysedFrames:
    """The frames :func:`run_static_optimisation` analyses, with the foot's wrench on them."""

    cycles: list[Cycle]
    frames: NDArray[np.intp]
    wrench: NDArray[np.float64]
    cop_m: NDArray[np.float64]
    stance: NDArray[np.bool_]


def _analysed_frames(kin: KinematicsOutput) -> _AnalysedFrames:
    """The full cycles whose stance loads a plate, their frames and the foot's wrench."""
    trial, subject = kin.trial, kin.subject
    cycles = [c for c in kin.cycles if c.plate_index is not None]
    if not cycles:
        protocol = None if trial.segment_q else load_protocol(kin.settings.protocol)
        raise NoContactError(
            f"{trial.source}: no full {subject.side} cycle has its stance on a force plate "
            f"({len(kin.cycles)} cycle(s) found, none on a plate){_other_limb_hint(kin, protocol)}"
        )
    protocol = None if trial.segment_q else load_protocol(kin.settings.protocol)
    wrench_all, cop_all, loaded_all = foot_wrench(trial, protocol)
    cycles = [c for c in cycles if loaded_all[c.start_frame : c.end_frame + 1].any()]
    if not cycles:
        raise NoContactError(
            f"{trial.source}: the {subject.side} foot never loads a force plate during its full cycles "
            "(plates unloaded, or the stance on no plate)"
        )
    frames = np.unique(np.concatenate([np.arange(c.start_frame, c.end_frame + 1) for c in cycles]))
    return _AnalysedFrames(cycles, frames, wrench_all[frames], cop_all[frames], loaded_all[frames])


def _solve_frames(
    kin: KinematicsOutput,
    settings: AnalysisSettings,
    paths: MusclePaths,
    analysed: _AnalysedFrames,
    rows: slice,
    *,
    progress: Any,
    timer: StageTimer,
) -> DynamicsOutput:
    """Lever arms, dynamics and static optimisation of ``analysed``'s frames ``rows``."""
    from musclecontrib import dynamics
    from musclecontrib.model.muscles import lever_arms

    trial, subject, model = kin.trial, kin.subject, kin.subject.model
    frames = analysed.frames[rows]
    q, pelvis_q = kin.result.q[frames], kin.pelvis_q[frames]
    wrench, cop, stance = analysed.wrench[rows], analysed.cop_m[rows], analysed.stance[rows]
    with timer.stage("lever_arms"):
        lever = lever_arms(q, pelvis_q, paths)
    with timer.stage("dynamics"):
        g = dynamics.mass_matrix(model, subject.inertia)
        p = dynamics.gravity_forces(model, subject.inertia, trial.gravity_m_s2)
        corrupt = stance & ~np.all(np.isfinite(wrench), axis=1)
        r = dynamics.ground_reaction_forces(
            q, np.where(corrupt[:, None], np.nan, cop), np.nan_to_num(wrench[:, :3]), np.nan_to_num(wrench[:, 3:])
        )
        r[corrupt] = np.nan  # reported per frame as non-finite input
        k1, k2, _, _ = dynamics.split_constraints(model, q, pelvis_q)
        z, _ = dynamics.null_space(k2)
        problem = _static_problem(kin, paths, frames, lever, k1, z, g, p, r, settings.optimisation)
    with timer.stage("qp"):
        tic = time.perf_counter()
        result = solve_problem(problem, settings.optimisation, progress=progress)
        emg_informed = None
        if settings.optimisation.emg_informed:
            emg_informed = _emg_informed(kin, frames, paths, problem, result, settings, time.perf_counter() - tic)
            result = emg_informed.result
    failed = result.failed_frames
    infeasibility = diagnose_infeasibility(problem, failed, model, q, pelvis_q, z) if failed.size else ()
    return DynamicsOutput(
        kinematics=kin,
        paths=paths,
        frames=frames,
        cycles=analysed.cycles,
        lever_arms=lever,
        mass_matrix=g,
        gravity=p,
        ground=r,
        wrench=wrench,
        cop_m=cop,
        stance=stance,
        k1=k1,
        z=z,
        result=result,
        body_weight_n=subject.body_mass_kg * 9.80665,
        infeasibility=infeasibility,
        emg_informed=emg_informed,
    )


def _emg_informed(
    kin: KinematicsOutput,
    frames: NDArray[np.intp],
    paths: Any,
    problem: Any,
    per_frame: Any,
    settings: AnalysisSettings,
    per_frame_time_s: float,
) -> Any:
    """The EMG-informed solution (:func:`musclecontrib.optimisation_emg.solve_emg_informed`)
    of the analysed frames, from the analysed limb's mapped EMG channels."""
    from musclecontrib.analysis import emg_tracking
    from musclecontrib.optimisation_emg import solve_emg_informed

    geometry = paths.geometry
    options = settings.optimisation
    tracking, why = emg_tracking(
        kin.trial,
        frames,
        geometry.muscle_names,
        geometry.pooling_matrix("muscle"),
        mapping_path=settings.emg_mapping,
        delay_s=options.emg_delay_s,
        limb=kin.subject.side,
    )
    return solve_emg_informed(
        problem,
        tracking,
        per_frame,
        options,
        per_frame_time_s=per_frame_time_s,
        delay_s=options.emg_delay_s,
        why_none=why,
    )


def static_problem(dyn: DynamicsOutput, settings: OptimisationSettings | None = None) -> StaticProblem:
    """The per-frame QPs :func:`run_static_optimisation` solved for ``dyn`` (METHOD.md §6).

    ``settings`` defaults to those ``dyn`` was solved with (``dyn.result.settings``);
    frames whose kinematics failed have NaN equations, as in the pipeline.
    """
    if dyn.lever_arms is None or dyn.k1 is None or dyn.z is None:
        raise MuscleContribError(
            "static optimisation: this result ran in chunks and kept no lever arms, K1 or Z to rebuild its "
            "problems from; run run_static_optimisation for them"
        )
    kin = dyn.kinematics
    return _static_problem(
        kin,
        dyn.paths,
        dyn.frames,
        dyn.lever_arms,
        dyn.k1,
        dyn.z,
        dyn.mass_matrix,
        dyn.gravity,
        dyn.ground,
        settings or dyn.result.settings,
    )


def _static_problem(
    kin: KinematicsOutput,
    paths: MusclePaths,
    frames: NDArray[np.intp],
    lever: NDArray[np.float64],
    k1: NDArray[np.float64],
    z: NDArray[np.float64],
    g: NDArray[np.float64],
    p: NDArray[np.float64],
    r: NDArray[np.float64],
    settings: OptimisationSettings,
) -> StaticProblem:
    strength = (
        None
        if settings.muscle_cost == "lines"
        else line_max_isometric_force_n(paths, settings.specific_tension_n_per_cm2)
    )
    problem = build_problem(
        lever,
        k1,
        z,
        g,
        kin.qddot[frames],
        p,
        r,
        kin.subject.model.forces_of_interest,
        settings,
        max_force_n=strength,
        line_muscle_index=paths.geometry.line_muscle_index,
    )
    failed = ~kin.result.converged[frames]
    problem.a_eq[failed] = np.nan  # kinematics failed: report, never solve
    return problem


# ------------------------------------------------------------------------ end to end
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
