"""The kinematics stage: a walking trial prepared (:mod:`musclecontrib.pipeline_preparation`),
then solved by multibody kinematics optimisation, with its derivatives and joint angles.

:func:`run_kinematics` gives the :class:`~musclecontrib.stage_data.KinematicsOutput` that
the static optimisation (:mod:`musclecontrib.pipeline_optimisation`) starts from:
generalised coordinates ``Q`` (m, dimensionless direction cosines), their first and
second time derivatives (per s, per s²), the hip, knee and ankle angles (degrees) and
the knee's translation (m), every frame of the trial, laboratory frame.
"""

from __future__ import annotations

from dataclasses import replace

from musclecontrib.joint_angles import grood_suntay_translation_m, joint_angles_deg
from musclecontrib.kinematics import derivatives, initial_q, solve_kinematics_with_restarts
from musclecontrib.model.segments import scs_axes
from musclecontrib.model.subject import MarkerFrames, SubjectModel
from musclecontrib.pipeline_preparation import _ankle_points, _prepare
from musclecontrib.signals import Cycle
from musclecontrib.stage_data import KinematicsOutput, KinematicsSettings
from musclecontrib.timing import StageTimer, null_timer
from musclecontrib.trial import Trial

__all__ = ["run_kinematics"]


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
