"""The data each stage of the pipeline hands to the next, and the kinematics settings.

Types only, with no stage logic: they sit below every stage that uses them
(kinematics → dynamics → optimisation → contributions → analysis → report), so that a
later stage can name an earlier stage's output without importing the module that
runs it (:mod:`musclecontrib.pipeline` runs them). Arrays are in SI units; frames are
the rows of the arrays (0-based indices of the trial's frames).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from musclecontrib.constants import DEFAULT_KINETICS_CUTOFF_HZ, DEFAULT_MARKER_CUTOFF_HZ, DEFAULT_MAX_GAP_FRAMES
from musclecontrib.kinematics import KinematicsResult
from musclecontrib.model.joints import AnkleModel, AnklePoints, JointParameters, Patellofemoral
from musclecontrib.model.knee_contact import knee_contact_parameters
from musclecontrib.model.marker_set import HipCentreRule
from musclecontrib.model.subject import JointAlignment, SubjectModel
from musclecontrib.optimisation import StaticResult
from musclecontrib.qp_infeasibility import Infeasibility
from musclecontrib.reconstruction import LandmarkReport
from musclecontrib.signals import (
    DEFAULT_MAX_SPIKE_S,
    DEFAULT_SPIKE_NOISE_FACTOR,
    DEFAULT_SPIKE_THRESHOLD_M,
    Cycle,
    MarkerStrikes,
    PlateStrike,
    SpikeReport,
)
from musclecontrib.trial import Side, Trial

__all__ = ["GRF_FILTERS", "DynamicsOutput", "GrfFilter", "KinematicsOutput", "KinematicsSettings", "TrialWindow"]

#: What a marker gap longer than ``max_gap_frames`` inside the trial does: ``"cut"``
#: analyses the complete cycles outside it, ``"refuse"`` stops with an error.
LongGaps = Literal["cut", "refuse"]


@dataclass(frozen=True)
class TrialWindow:
    """The frames analysed when marker gaps too long to fill cut the walking trial.

    Attributes
    ----------
    start_frame, stop_frame
        Half-open range ``[start_frame, stop_frame)`` of the trial as read (0-based):
        the stretch free of long gaps that holds the most complete cycles on a plate.
        Frame indices of the results count from ``start_frame``; the summaries' times
        are the file's.
    gaps
        Each long gap, one sentence: marker, length and frames.
    cycles_left_out
        The trial's cycles (``(start_s, end_s)``, s) not analysed: cut by a gap or in
        another stretch.
    """

    start_frame: int
    stop_frame: int
    gaps: tuple[str, ...]
    cycles_left_out: tuple[tuple[float, float], ...]

    @property
    def note(self) -> str:
        """One sentence for the summaries and the CLI."""
        left = ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in self.cycles_left_out) or "none"
        return (
            f"marker gaps too long to fill ({'; '.join(self.gaps)}): frames {self.start_frame}–"
            f"{self.stop_frame - 1} analysed; cycles left out: {left}"
        )

    def summary(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "frames": [self.start_frame, self.stop_frame - 1],
            "frame_offset": self.start_frame,
            "gaps": list(self.gaps),
            "cycles_left_out_s": [list(c) for c in self.cycles_left_out],
            "note": self.note,
        }


#: How the force plates' ground reaction is low-passed (:attr:`KinematicsSettings.grf_filter`).
GrfFilter = Literal["kinetics", "consistent", "paper", "none"]
GRF_FILTERS: tuple[str, ...] = ("kinetics", "consistent", "paper", "none")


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
        Low-pass cut-off of the ground reaction under ``grf_filter="kinetics"``
        (zero-lag 4th-order Butterworth), Hz.
    grf_filter
        How the ground reaction of every trial (C3D and toolbox) is low-passed, as a
        wrench (force and moment about a fixed point, then the CoP and free moment of
        the filtered wrench; each contact on its own:
        :func:`musclecontrib.signals.filter_plate_wrench`):

        - ``"consistent"`` (default): through the same low-pass stages as the
          accelerations ``Q̈`` — the marker filter (``marker_cutoff_hz``, C3D trials:
          the toolbox files' markers are not filtered here), then
          ``derivative_cutoff_hz`` twice (on ``Q̇``, then on ``Q̈``) — so that the
          ground reaction and the inertial terms it is balanced against keep the same
          frequency content (Bisseling & Hof 2006, J Biomech 39:2438; Kristianslund et
          al. 2012, J Biomech 45:666). Without it the heel-strike transient of the
          plate, which the 5-6 Hz kinematics cannot follow, is put on the joints:
          docs/impact_artefact.md.
        - ``"kinetics"``: one low-pass at ``kinetics_cutoff_hz`` (METHOD.md §8's 10 Hz).
        - ``"paper"``: METHOD.md §8 as the paper's data were processed: C3D plates one
          low-pass at ``kinetics_cutoff_hz``, the authors' toolbox files (already
          processed by them) as they ship (preset ``moissenet2017``; before this setting
          the toolbox trials were read so).
        - ``"none"``: the plates as read.
    max_gap_frames
        Longest marker gap filled by cubic splines, frames.
    long_gaps
        A longer gap inside the trial, in a marker the protocol uses: ``"cut"`` (default)
        analyses the complete cycles outside it (the stretch free of long gaps with the
        most cycles on a plate; :class:`TrialWindow` names the gap and the cycles left
        out), ``"refuse"`` stops with an error naming the marker and the frames.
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
    knee_contact_points
        JSON file of subject-specific tibiofemoral contact points and condyle centres
        (:mod:`musclecontrib.model.knee_contact`); None: METHOD.md §3's.
    leg_length_m, knee_width_m, ankle_width_m
        Subject measurements of a Plug-in-Gait protocol (both sides), m; None reads them
        from the trial (PROCESSING); :func:`musclecontrib.protocol.subject_measurements`.
    hip_centre
        ``"protocol"`` (the protocol's hip rule: Harrington for IOR, Davis for
        Plug-in-Gait) or ``"harrington"``; :data:`musclecontrib.model.marker_set.HipCentreRule`.
    ankle_points
        ``"auto"`` (default; see below), ``"method"`` (METHOD.md §3's ankle points, from
        the mid-malleoli: preset ``moissenet2017``; a deviation from METHOD.md by
        default, stated in docs/default_choice.md),
        ``"authors_offset"`` (every ankle point shifted to Delp's talus origin, scaled to
        the shank, as the authors' public toolbox places its ankle centre) or
        ``"tlem_talocrural"`` (the mechanism translated so that its sphere centre is TLEM
        2.0's talocrural centre registered on the subject) or ``"auto"`` (the ankle centre
        of the geometry in use: :class:`musclecontrib.settings.AnalysisSettings` turns it
        into ``tlem_talocrural`` for TLEM 2.0 and ``authors_offset`` for Delp 1990; the
        kinematics alone take TLEM 2.0's); see
        :func:`musclecontrib.model.joints.ankle_points_offset`,
        :func:`musclecontrib.model.registration.talocrural_offset` and docs/paper_gaps.md.
    patellofemoral
        ``"method"`` (default: METHOD.md §3's mechanism, Sancisi & Parenti-Castelli 2011),
        ``"tlem2"`` (the mechanism re-derived on TLEM 2.0's patella and patellar ligament
        registered on the subject, its hinge point fitted to keep METHOD.md's patellar
        path) or ``"tlem2_a6"`` (the same with the hinge at TLEM 2.0's own
        patellofemoral centre); :mod:`musclecontrib.model.registration.patellofemoral`,
        docs/patellofemoral_tlem2.md.
    plate_strike
        Which frame of a plate's loading is a detected foot strike, for trials without
        events: ``"last_unloaded"`` (default; BTK's convention, 0-1 frame from the
        files' events on the reference data) or ``"first_loaded"`` (before issue 20.4,
        1-2 frames late); :data:`musclecontrib.signals.PlateStrike`, docs/gait_events.md.
    marker_strikes
        Marker-detected foot strikes (off the plates): ``"plate_offset"`` (default:
        shifted by the trial's own offset between that foot's plate and marker strikes)
        or ``"as_detected"`` (before issue 20.4); :data:`musclecontrib.signals.MarkerStrikes`.
    """

    side: Side = "right"
    ankle: AnkleModel = "parallel"
    marker_cutoff_hz: float = DEFAULT_MARKER_CUTOFF_HZ
    kinetics_cutoff_hz: float = DEFAULT_KINETICS_CUTOFF_HZ
    grf_filter: GrfFilter = "consistent"
    max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES
    long_gaps: LongGaps = "cut"
    despike: bool = True
    spike_threshold_m: float = DEFAULT_SPIKE_THRESHOLD_M
    spike_noise_factor: float = DEFAULT_SPIKE_NOISE_FACTOR
    max_spike_s: float = DEFAULT_MAX_SPIKE_S
    derivative_cutoff_hz: float = 5.0
    project_derivatives: bool = False
    mko_tolerance: float = 1e-10
    protocol: str = "ior"
    joint_alignment: JointAlignment = "none"
    knee_contact_points: str | None = None
    leg_length_m: float | None = None
    knee_width_m: float | None = None
    ankle_width_m: float | None = None
    hip_centre: HipCentreRule = "protocol"
    ankle_points: AnklePoints = "auto"
    patellofemoral: Patellofemoral = "method"
    plate_strike: PlateStrike = "last_unloaded"
    marker_strikes: MarkerStrikes = "plate_offset"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return asdict(self)

    def grf_cutoffs_hz(self, *, markers_filtered: bool) -> tuple[float, ...]:
        """Cut-offs of the low-passes the ground reaction goes through, one after the
        other, Hz (see ``grf_filter``); ``markers_filtered``: the pipeline low-passes the
        trial's markers (C3D trials; not the toolbox ones)."""
        if self.grf_filter == "none":
            return ()
        if self.grf_filter == "kinetics":
            return (float(self.kinetics_cutoff_hz),)
        if self.grf_filter == "paper":
            return (float(self.kinetics_cutoff_hz),) if markers_filtered else ()
        if self.grf_filter == "consistent":
            stages: tuple[float, ...] = (float(self.marker_cutoff_hz),) if markers_filtered else ()
            if self.derivative_cutoff_hz is not None:
                stages += (float(self.derivative_cutoff_hz),) * 2
            return stages
        raise ValueError(f"grf_filter must be one of {', '.join(GRF_FILTERS)}, got {self.grf_filter!r}")

    def joint_parameters(self) -> JointParameters | None:
        """The joint constants these settings ask for (None: METHOD.md §3's)."""
        if self.knee_contact_points is None:
            return None
        return knee_contact_parameters(self.knee_contact_points)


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
    landmarks
        Landmarks reconstructed from the static trial (with the rigid-fit residual per
        segment and frame), optional landmarks absent and their substitutes, the
        subject measurements used; None for the toolbox format.
    window
        The frames analysed when marker gaps too long to fill cut the trial
        (``long_gaps="cut"``), else None (the whole trial).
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
    landmarks: LandmarkReport | None = None
    window: TrialWindow | None = None

    @property
    def frame_offset(self) -> int:
        """Frames of the trial as read before the first analysed one (cut before a
        marker gap too long to fill; 0 for the whole trial)."""
        return self.window.start_frame if self.window is not None else 0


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
        ``(n, 48, n_lines)`` L; None when the analysis ran in chunks
        (:func:`musclecontrib.pipeline.run_static_optimisation_and_contributions`: it
        is kept one chunk at a time, as are ``k1`` and ``z``).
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
        ``(n, n_forces, 48)`` constraint rows of the forces of interest (None: see
        ``lever_arms``).
    z
        ``(n, 48, d)`` orthonormal basis of null(K2) (None: see ``lever_arms``).
    result
        The static optimisation result.
    body_weight_n
        Body weight, N.
    infeasibility
        Why each failed QP frame has no solution
        (:func:`musclecontrib.qp_infeasibility.diagnose`; empty when none failed).
    emg_informed
        With ``OptimisationSettings.emg_informed``: the
        :class:`musclecontrib.optimisation_emg.EmgInformedResult` (its ``result`` is
        ``result``); None otherwise.
    """

    kinematics: KinematicsOutput
    paths: Any
    frames: NDArray[np.intp]
    cycles: list[Cycle]
    lever_arms: NDArray[np.float64] | None
    mass_matrix: NDArray[np.float64]
    gravity: NDArray[np.float64]
    ground: NDArray[np.float64]
    wrench: NDArray[np.float64]
    cop_m: NDArray[np.float64]
    stance: NDArray[np.bool_]
    k1: NDArray[np.float64] | None
    z: NDArray[np.float64] | None
    result: StaticResult
    body_weight_n: float
    infeasibility: tuple[Infeasibility, ...] = ()
    emg_informed: Any = None
