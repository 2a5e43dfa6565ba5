"""One trial end to end: read → preprocess → model → kinematics → dynamics →
static optimisation (→ contributions, analysis, report).

Each stage is a function of the previous stage's output; settings are frozen,
JSON-serialisable dataclasses with units in their field names, recorded in every
result.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.contributions import ContributionSettings
from musclecontrib.constants import DEFAULT_KINETICS_CUTOFF_HZ, DEFAULT_MARKER_CUTOFF_HZ, DEFAULT_MAX_GAP_FRAMES
from musclecontrib.errors import NoContactError
from musclecontrib.joint_angles import ANGLE_NAMES, grood_suntay_translation_m, joint_angles_deg
from musclecontrib.kinematics import KinematicsResult, derivatives, initial_q, solve_kinematics_with_restarts
from musclecontrib.model.joints import AnkleModel, AnklePoints
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.registration import talocrural_offset
from musclecontrib.model.segments import scs_axes
from musclecontrib.optimisation import OptimisationSettings, StaticResult, build_problem, solve_problem
from musclecontrib.model.subject import (
    JointAlignment,
    MarkerFrames,
    SubjectModel,
    build_subject_model,
    build_subject_model_from_toolbox,
    with_ankle_offset,
)
from musclecontrib.preprocess import as_right_limb
from musclecontrib.protocol import Protocol, load_protocol
from musclecontrib.signals import (
    DEFAULT_MAX_SPIKE_S,
    DEFAULT_SPIKE_NOISE_FACTOR,
    DEFAULT_SPIKE_THRESHOLD_M,
    Cycle,
    SpikeReport,
    cycles_from_events,
    fill_gaps,
    gait_cycles,
    lowpass,
    remove_spikes,
    time_normalise,
)
from musclecontrib.trial import Side, Trial


@dataclass(frozen=True)
class KinematicsSettings:
    """Settings of the preprocessing and kinematics stages.

    Attributes
    ----------
    side
        Limb analysed.
    ankle
        Ankle model: ``"parallel"`` (the paper) or ``"universal"``.
    marker_cutoff_hz
        Low-pass cut-off of the markers (zero-lag 4th-order Butterworth), Hz.
    kinetics_cutoff_hz
        Low-pass cut-off of the force-plate force, CoP and free moment of C3D trials
        (zero-lag 4th-order Butterworth, each contact filtered on its own), Hz.
    max_gap_frames
        Longest marker gap filled by cubic splines, frames.
    despike
        Remove marker spikes (tracking glitches: a marker off its own smooth trajectory
        for at most ``max_spike_s``) before the gaps are filled, so that the cubic
        splines repair them (:func:`musclecontrib.signals.detect_spikes`); on by default:
        on the real trials of the reference data it flags nothing.
    spike_threshold_m
        Smallest deviation from the marker's trajectory that counts as a spike, m.
    spike_noise_factor
        Factor on each marker's robust noise SD (MAD) that a spike must also exceed.
    max_spike_s
        Longest spike, s (3 frames at 100 Hz); longer deviations are movement.
    derivative_cutoff_hz
        Low-pass cut-off of Q̇ and Q̈ (the authors use 5 Hz), Hz.
    project_derivatives
        Project Q̇ and Q̈ on the constraint manifold (METHOD.md §4, stricter option).
    mko_tolerance
        Newton stopping threshold on the KKT residual norm.
    protocol
        Marker protocol name or file.
    joint_alignment
        ``"none"`` (default: METHOD.md §3's tibial constants in the marker-built shank
        frame, as the method states them) or ``"estimated"`` (in a shank frame aligned
        with the thigh's at the reference pose, which removes the tibial torsion of the
        marker-built frame: on gait2.mat marker RMS 15.7 → 9.7 mm; but with the Delp
        geometry the static optimisation then finds no feasible solution on 80 of its
        103 frames, not yet understood); see
        :data:`musclecontrib.model.subject.JointAlignment`.
    ankle_points
        ``"method"`` (default: METHOD.md §3's ankle points, from the mid-malleoli),
        ``"authors_offset"`` (every ankle point shifted to Delp's talus origin, scaled to
        the shank, as the authors' public toolbox places its ankle centre) or
        ``"tlem_talocrural"`` (the mechanism translated so that its sphere centre is TLEM
        2.0's talocrural centre registered on the subject); see
        :func:`musclecontrib.model.joints.ankle_points_offset` and
        :func:`musclecontrib.model.registration.talocrural_offset`.
    """

    side: Side = "right"
    ankle: AnkleModel = "parallel"
    marker_cutoff_hz: float = DEFAULT_MARKER_CUTOFF_HZ
    kinetics_cutoff_hz: float = DEFAULT_KINETICS_CUTOFF_HZ
    max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES
    despike: bool = True
    spike_threshold_m: float = DEFAULT_SPIKE_THRESHOLD_M
    spike_noise_factor: float = DEFAULT_SPIKE_NOISE_FACTOR
    max_spike_s: float = DEFAULT_MAX_SPIKE_S
    derivative_cutoff_hz: float = 5.0
    project_derivatives: bool = False
    mko_tolerance: float = 1e-10
    protocol: str = "ior"
    joint_alignment: JointAlignment = "none"
    ankle_points: AnklePoints = "method"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return asdict(self)


@dataclass(frozen=True, eq=False)
class KinematicsOutput:
    """What the kinematics stage gives the later ones.

    Attributes
    ----------
    trial
        The trial as analysed (right limb: mirrored for a left side; markers filled and
        filtered).
    subject
        The subject model.
    pelvis_q
        ``(n_frames, 12)`` prescribed pelvis, m.
    result
        The kinematics optimisation (Q per frame and its convergence report).
    qdot, qddot
        ``(n_frames, 48)`` generalised velocities (m/s) and accelerations (m/s²).
    cycles
        Full gait cycles of the side.
    angles_deg
        ``{"hip"|"knee"|"ankle": (n_frames, 3)}`` joint angles (see
        :data:`musclecontrib.joint_angles.ANGLE_NAMES`), degrees.
    knee_translation_m
        ``(n_frames, 3)`` Grood & Suntay knee translations, m.
    settings
        The settings used.
    spikes
        The marker spikes removed before gap filling (frames of the trial as read),
        or None when not searched (``despike=False``, or the toolbox format).
    """

    trial: Trial
    subject: SubjectModel
    pelvis_q: NDArray[np.float64]
    result: KinematicsResult
    qdot: NDArray[np.float64]
    qddot: NDArray[np.float64]
    cycles: list[Cycle]
    angles_deg: dict[str, NDArray[np.float64]]
    knee_translation_m: NDArray[np.float64]
    settings: KinematicsSettings = field(default_factory=KinematicsSettings)
    spikes: SpikeReport | None = None


def prepare_plates(trial: Trial, settings: KinematicsSettings) -> Trial:
    """Low-pass filter the force plates of a C3D trial at ``kinetics_cutoff_hz``
    (METHOD.md §8: 10 Hz).

    The force is filtered over each contact (a run of loaded frames) on its own, so that
    the unloaded frames stay exactly zero and a contact's edges do not leak into its
    neighbours; the CoP and the free moment, NaN outside contacts, likewise.
    """
    from dataclasses import replace

    from musclecontrib.signals import contact_intervals

    plates = []
    for plate in trial.plates:
        loaded = plate.loaded(trial.vertical)
        force = np.zeros_like(plate.force_n)
        cop = np.full_like(plate.cop_m, np.nan)
        moment = np.full_like(plate.free_moment_nm, np.nan)
        for start, stop in contact_intervals(loaded):
            window = slice(start, stop)
            if stop - start < 4:
                force[window], cop[window], moment[window] = plate.force_n[window], plate.cop_m[window], plate.free_moment_nm[window]
                continue
            force[window] = lowpass(plate.force_n[window], trial.point_rate_hz, settings.kinetics_cutoff_hz, nan_policy="segments")
            cop[window] = lowpass(plate.cop_m[window], trial.point_rate_hz, settings.kinetics_cutoff_hz, nan_policy="segments")
            moment[window] = lowpass(plate.free_moment_nm[window], trial.point_rate_hz, settings.kinetics_cutoff_hz, nan_policy="segments")
        plates.append(replace(plate, force_n=force, cop_m=cop, free_moment_nm=moment))
    return trial.replace(plates=tuple(plates))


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
    if not trial.marker_labels:
        return trial, None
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
    filled, _ = fill_gaps(
        markers,
        trial.marker_labels,
        max_gap_frames=settings.max_gap_frames,
        source=str(trial.source),
        rate_hz=trial.point_rate_hz,
    )
    filtered = lowpass(
        filled, trial.point_rate_hz, settings.marker_cutoff_hz, axis=0, nan_policy="segments"
    )
    return trial.with_markers(filtered), spikes


def _protocol(settings: KinematicsSettings) -> Protocol:
    return load_protocol(settings.protocol)


def _cycles(trial: Trial, protocol: Protocol) -> list[Cycle]:
    foot = {
        side: [protocol.label("foot", role, side) for role in protocol.landmarks["foot"]]  # type: ignore[arg-type]
        for side in ("right", "left")
    }
    pelvis = list(protocol.segment_labels("pelvis", "right").values())
    return gait_cycles(trial, "right", foot_marker_labels=foot, pelvis_marker_labels=pelvis)


def run_kinematics(
    walk: Trial, *, static: Trial | None = None, settings: KinematicsSettings | None = None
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

    Returns
    -------
    KinematicsOutput
    """
    settings = settings or KinematicsSettings()
    spikes = None
    if walk.segment_q:
        if settings.side != "right":
            raise NoContactError(f"{walk.source}: the toolbox format holds a right limb only")
        subject, frames = build_subject_model_from_toolbox(
            walk, ankle=settings.ankle, joint_alignment=settings.joint_alignment,
            ankle_points=_built_ankle_points(settings),
        )
        trial = walk
        cycles = cycles_from_events(walk, "right")
    else:
        protocol = _protocol(settings)
        prepared, spikes = prepare_markers_with_report(walk, settings)
        prepared_static = prepare_static(static, settings) if static is not None else None
        subject, frames = build_subject_model(
            prepared,
            side=settings.side,
            static=prepared_static,
            protocol=protocol,
            ankle=settings.ankle,
            joint_alignment=settings.joint_alignment,
            ankle_points=_built_ankle_points(settings),
        )
        trial = as_right_limb(prepared, settings.side)
        cycles = _cycles(trial, protocol)
    if settings.ankle_points == "tlem_talocrural":
        subject = with_ankle_offset(subject, talocrural_offset(subject, load_geometry("tlem2")))
    return replace(_solve(trial, subject, frames, cycles, settings), spikes=spikes)


def _built_ankle_points(settings: KinematicsSettings) -> str:
    """What the subject builders place (the registered placement is applied afterwards)."""
    return "method" if settings.ankle_points == "tlem_talocrural" else settings.ankle_points


def prepare_static(static: Trial, settings: KinematicsSettings) -> Trial:
    """A static trial is used as its mean; only gaps are filled (no filtering)."""
    if static.n_frames < 2 * settings.max_gap_frames:
        return static
    filled, _ = fill_gaps(
        static.markers_m, static.marker_labels, max_gap_frames=settings.max_gap_frames,
        source=str(static.source), rate_hz=static.point_rate_hz,
    )
    return static.with_markers(filled)


def _solve(
    trial: Trial, subject: SubjectModel, frames: MarkerFrames, cycles: list[Cycle], settings: KinematicsSettings
) -> KinematicsOutput:
    model = subject.model
    pelvis_q = frames.segment_q["pelvis"]
    q0 = initial_q(model, frames.segment_q["foot"], frames.segment_q["shank"], frames.segment_q["thigh"])
    result = solve_kinematics_with_restarts(model, frames.markers_m, pelvis_q, q0, tol=settings.mko_tolerance)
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


def _nan_range(values: NDArray[np.float64]) -> float:
    """max − min over the finite values (NaN when none)."""
    finite = values[np.isfinite(values)]
    return float(np.ptp(finite)) if finite.size else float("nan")


def _nan_max(values: NDArray[np.float64]) -> float | None:
    """Largest finite value; None (JSON null) when there is none."""
    finite = values[np.isfinite(values)]
    return float(np.max(finite)) if finite.size else None


def _finite_round(value: float, digits: int) -> float | None:
    return round(value, digits) if np.isfinite(value) else None


def kinematics_summary(output: KinematicsOutput) -> dict[str, Any]:
    """JSON-ready report of the kinematics stage (``musclecontrib kinematics``).

    Per cycle: the range (max − min) of each joint angle and of the knee's
    anterior–posterior translation, the largest constraint residual, and the marker
    RMS residual (mean over frames and the worst marker's mean), with the segment
    lengths and the frames that did not converge. ``marker_spikes`` lists the spikes
    removed before gap filling (marker, first and last frame of the trial as read,
    largest deviation in mm; frames of the arrays, 0-based); None when not searched.
    """
    result = output.result
    labels = result.marker_labels
    per_marker_mm = 1000.0 * np.nanmean(result.marker_residual_m, axis=0)
    cycles = []
    for cycle in output.cycles:
        sl = cycle.frames
        ranges = {
            f"{joint}_{name}": _finite_round(_nan_range(output.angles_deg[joint][sl, k]), 2)
            for joint in ("hip", "knee", "ankle")
            for k, name in enumerate(ANGLE_NAMES[joint])
        }
        residual = result.marker_residual_m[sl]
        worst = int(np.nanargmax(np.nanmean(residual, axis=0)))
        cycles.append(
            {
                "start_s": round(cycle.start_frame / output.trial.point_rate_hz, 4),
                "end_s": round(cycle.end_frame / output.trial.point_rate_hz, 4),
                "foot_off_s": None if cycle.foot_off_frame is None else round(cycle.foot_off_frame / output.trial.point_rate_hz, 4),
                "plate": cycle.plate_index,
                "events_from": cycle.events_from,
                "angle_ranges_deg": ranges,
                "knee_anterior_translation_range_mm": _finite_round(1000.0 * _nan_range(output.knee_translation_m[sl, 1]), 2),
                "max_constraint_residual": _nan_max(result.constraint_residual[sl]),
                "marker_rms_mm": {
                    "mean": round(float(1000.0 * np.nanmean(result.marker_rms_m[sl])), 3),
                    "worst_marker": labels[worst],
                    "worst_marker_mean": round(float(1000.0 * np.nanmean(residual[:, worst])), 3),
                },
                "converged_frames": int(np.sum(result.converged[sl])),
                "frames": int(sl.stop - sl.start),
            }
        )
    return {
        "source": str(output.trial.source),
        "side": output.subject.side,
        "model": {
            "ankle": output.settings.ankle,
            "ankle_points": output.settings.ankle_points,
            "dof": int(output.subject.model.dof),
            "built_from": output.subject.source,
        },
        "frames": int(result.q.shape[0]),
        "failed_frames": [int(i) for i in result.failed_frames],
        "max_constraint_residual": _nan_max(result.constraint_residual),
        "marker_rms_mm": {
            "mean": round(float(1000.0 * np.nanmean(result.marker_rms_m)), 3),
            "per_marker": {label: round(float(v), 3) for label, v in zip(labels, per_marker_mm)},
        },
        "segment_lengths_m": {k: round(v, 5) for k, v in output.subject.segment_lengths_m.items()},
        "marker_spikes": None if output.spikes is None else [s.to_dict() for s in output.spikes.spikes],
        "cycles": cycles,
        "settings": output.settings.to_dict(),
    }


def normalised_angles(output: KinematicsOutput, cycle: Cycle, n_points: int = 101) -> dict[str, NDArray[np.float64]]:
    """Joint angles of one cycle on 0–100 % (``n_points``), degrees."""
    return {
        joint: time_normalise(values, cycle.start_frame, cycle.end_frame, n_points=n_points)
        for joint, values in output.angles_deg.items()
    }



# --------------------------------------------------------------- static optimisation
@dataclass(frozen=True)
class AnalysisSettings:
    """Settings of a whole analysis (recorded in every result).

    Attributes
    ----------
    kinematics
        Preprocessing and kinematics settings.
    optimisation
        Static optimisation settings (the paper's weights and bounds by default).
    geometry
        Muscle geometry: ``"tlem2"`` (default; the paper's muscle structure) or
        ``"delp1990"``.
    contributions
        Weights of the contributions' pseudo-inverse (METHOD.md §7; the paper's by
        default).
    emg_mapping
        JSON file mapping EMG channel labels to model muscles for the EMG concordance
        (:func:`musclecontrib.analysis.load_emg_mapping`); None: the packaged table.
    """

    kinematics: KinematicsSettings = field(default_factory=KinematicsSettings)
    optimisation: OptimisationSettings = field(default_factory=OptimisationSettings)
    geometry: str = "tlem2"
    contributions: ContributionSettings = field(default_factory=ContributionSettings)
    emg_mapping: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return {
            "kinematics": self.kinematics.to_dict(),
            "optimisation": self.optimisation.to_dict(),
            "geometry": self.geometry,
            "contributions": self.contributions.to_dict(),
            "emg_mapping": self.emg_mapping,
        }


@dataclass(frozen=True, eq=False)
class DynamicsOutput:
    """Everything the static optimisation used and found, on the analysed frames.

    The analysed frames are those of the full cycles of the side whose stance lands on
    a force plate. Arrays are over those frames (axis 0), in the order of ``frames``.

    Attributes
    ----------
    kinematics
        The kinematics stage's output (all frames of the trial).
    paths
        The registered lines of action.
    frames
        ``(n,)`` trial frame indices analysed.
    cycles
        The cycles analysed (trial frames).
    lever_arms
        ``(n, 48, n_lines)`` L.
    mass_matrix
        ``(48, 48)`` G.
    gravity
        ``(48,)`` P, N.
    ground
        ``(n, 48)`` R, N.
    wrench
        ``(n, 6)`` ground-on-foot force (N) and moment at the CoP (N·m), lab frame,
        zero in swing.
    cop_m
        ``(n, 3)`` CoP, m (NaN in swing).
    stance
        ``(n,)`` the foot is loaded on a plate.
    k1
        ``(n, n_forces, 48)`` constraint rows of the forces of interest.
    z
        ``(n, 48, d)`` orthonormal basis of null(K2).
    result
        The static optimisation result.
    body_weight_n
        Body weight, N.
    """

    kinematics: KinematicsOutput
    paths: Any
    frames: NDArray[np.intp]
    cycles: list[Cycle]
    lever_arms: NDArray[np.float64]
    mass_matrix: NDArray[np.float64]
    gravity: NDArray[np.float64]
    ground: NDArray[np.float64]
    wrench: NDArray[np.float64]
    cop_m: NDArray[np.float64]
    stance: NDArray[np.bool_]
    k1: NDArray[np.float64]
    z: NDArray[np.float64]
    result: StaticResult
    body_weight_n: float


def _frames_text(frames: NDArray[np.intp]) -> str:
    shown = ", ".join(str(int(f)) for f in frames[:12])
    return shown + (" ..." if frames.size > 12 else "")


def foot_wrench(trial: Trial, protocol: Protocol | None) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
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
        foot = {
            side: [protocol.label("foot", role, side) for role in protocol.landmarks["foot"]]  # type: ignore[arg-type]
            for side in ("right", "left")
        }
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


def run_static_optimisation(
    kin: KinematicsOutput, settings: AnalysisSettings | None = None, *, progress: Any = None
) -> DynamicsOutput:
    """Static optimisation on the full cycles whose stance lands on a plate (METHOD.md §§5–6).

    Parameters
    ----------
    kin
        Output of :func:`run_kinematics`.
    settings
        Analysis settings (geometry, weights, solver).
    progress
        Optional callable ``progress(frames_done, frames_total)``.

    Raises
    ------
    NoContactError
        No full cycle of the side has its stance on a force plate.
    """
    from musclecontrib import dynamics
    from musclecontrib.model.geometry import load_geometry
    from musclecontrib.model.muscles import lever_arms, muscle_paths

    settings = settings or AnalysisSettings(kinematics=kin.settings)
    trial, subject, model = kin.trial, kin.subject, kin.subject.model
    cycles = [c for c in kin.cycles if c.plate_index is not None]
    if not cycles:
        raise NoContactError(
            f"{trial.source}: no full {subject.side} cycle has its stance on a force plate "
            f"({len(kin.cycles)} cycle(s) found, none on a plate)"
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
    bad = frames[~kin.result.converged[frames]]
    q, pelvis_q, qddot = kin.result.q[frames], kin.pelvis_q[frames], kin.qddot[frames]
    wrench, cop, stance = wrench_all[frames], cop_all[frames], loaded_all[frames]

    paths = muscle_paths(subject, load_geometry(settings.geometry))
    lever = lever_arms(q, pelvis_q, paths)
    g = dynamics.mass_matrix(model, subject.inertia)
    p = dynamics.gravity_forces(model, subject.inertia, trial.gravity_m_s2)
    corrupt = stance & ~np.all(np.isfinite(wrench), axis=1)
    r = dynamics.ground_reaction_forces(
        q, np.where(corrupt[:, None], np.nan, cop), np.nan_to_num(wrench[:, :3]), np.nan_to_num(wrench[:, 3:])
    )
    r[corrupt] = np.nan  # reported per frame as non-finite input
    k1, k2, _, _ = dynamics.split_constraints(model, q, pelvis_q)
    z, _ = dynamics.null_space(k2)
    problem = build_problem(lever, k1, z, g, qddot, p, r, model.forces_of_interest, settings.optimisation)
    if bad.size:
        problem.a_eq[np.isin(frames, bad)] = np.nan  # kinematics failed: report, never solve
    result = solve_problem(problem, settings.optimisation, progress=progress)
    return DynamicsOutput(
        kinematics=kin,
        paths=paths,
        frames=frames,
        cycles=cycles,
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
    )
