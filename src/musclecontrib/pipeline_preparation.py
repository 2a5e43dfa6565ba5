"""Preparing a trial for the kinematics: markers, force plates, static trial, gait cycles
and the subject model (the ``preprocess`` stage of :func:`musclecontrib.pipeline.run_kinematics`).

The markers of a C3D trial are despiked, gap-filled (cubic splines) and low-passed; the
force plates are filtered as wrenches; a static trial is gap-filled and used as its mean;
a trial with marker gaps too long to fill may be cut to its best gap-free stretch; the
gait cycles are detected by the settings' rules; and the subject model is built from
the markers (or read from the authors' toolbox format), in the laboratory frame, SI
units (m, s, N). The analysed limb is made a right limb here (mirroring, METHOD.md §1).
"""

from __future__ import annotations

from typing import Literal, cast

from musclecontrib.errors import GapTooLongError, MissingMarkerError, MuscleContribError, NoContactError
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.joints import AnklePoints, resolve_ankle_points
from musclecontrib.model.marker_set import cluster_candidates, complete_trial
from musclecontrib.model.registration import talocrural_offset, tlem_patellofemoral
from musclecontrib.model.subject import (
    MarkerFrames,
    SubjectModel,
    build_subject_model,
    build_subject_model_from_toolbox,
    right_limb,
    with_ankle_offset,
    with_joint_parameters,
)
from musclecontrib.protocol import (
    Protocol,
    SubjectMeasurements,
    load_protocol,
    other_protocol_hint,
    subject_measurements,
)
from musclecontrib.reconstruction import LandmarkReport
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
from musclecontrib.stage_data import KinematicsSettings, TrialWindow
from musclecontrib.trial import Side, Trial

__all__ = [
    "prepare_markers",
    "prepare_markers_with_report",
    "prepare_plates",
    "prepare_static",
]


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


def _prepare(
    walk: Trial, static: Trial | None, settings: KinematicsSettings
) -> tuple[
    Trial, SubjectModel, MarkerFrames, list[Cycle], SpikeReport | None, LandmarkReport | None, TrialWindow | None
]:
    """Preprocessing, subject model and gait cycles of :func:`~musclecontrib.pipeline_kinematics.run_kinematics`."""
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
