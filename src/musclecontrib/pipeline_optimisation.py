"""The static optimisation and the contributions of a trial's analysed frames, chunk by
chunk (METHOD.md §§5–8).

The analysed frames are the full gait cycles whose stance loads a force plate; the
foot's ground wrench (:func:`foot_wrench`: N, N·m, laboratory frame) is taken from the
plate contacts. For each chunk of frames (:data:`ANALYSIS_CHUNK_FRAMES`): the muscles'
lever arms, the dynamics (``G``, ``P``, ``R``, ``K1``, ``Z``), the per-frame QPs
(:func:`static_problem`) and their solution, then the contributions, pooled into
muscles. The trial's per-frame results are filled chunk by chunk, so that memory does
not grow with the trial.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import MuscleContribError, NoContactError
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.muscles.strength import line_max_isometric_force_n
from musclecontrib.optimisation import OptimisationSettings, StaticProblem, build_problem, solve_problem
from musclecontrib.pipeline_preparation import _cycles, _foot_labels
from musclecontrib.protocol import Protocol, load_protocol
from musclecontrib.qp_infeasibility import Infeasibility
from musclecontrib.qp_infeasibility import diagnose as diagnose_infeasibility
from musclecontrib.settings import AnalysisSettings
from musclecontrib.signals import Cycle
from musclecontrib.stage_data import DynamicsOutput, KinematicsOutput
from musclecontrib.timing import StageTimer, null_timer
from musclecontrib.trial import Trial

if TYPE_CHECKING:
    from musclecontrib.contributions import Contributions
    from musclecontrib.model.muscles import MusclePaths

__all__ = [
    "ANALYSIS_CHUNK_FRAMES",
    "ProgressCallback",
    "foot_wrench",
    "run_static_optimisation",
    "run_static_optimisation_and_contributions",
    "static_problem",
]

#: ``progress(stage, done, total)``: the stage running (``"kinematics"``, ``"static
#: optimisation"``, ``"contributions"`` — these two alternate chunk by chunk on a long
#: trial —, ``"writing results"``, ``"figures"``) and, for the static optimisation and
#: the contributions, the frames done and their total (None otherwise).
ProgressCallback = Callable[[str, "int | None", "int | None"], None]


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


#: Analysed frames per chunk in :func:`~musclecontrib.pipeline.analyse` (lever arms,
#: dynamics, static optimisation and contributions; issue 21: memory that does not grow
#: with the trial).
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
        Output of :func:`~musclecontrib.pipeline_kinematics.run_kinematics`.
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
