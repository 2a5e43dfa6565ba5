"""Why a frame's static optimisation has no solution: a Farkas certificate, in words.

A frame's QP (METHOD.md §6) fails when its equality constraints ``A·X = b`` cannot be
met within the bounds (muscle forces ≥ 0, the sign bounds of the ligaments and contacts).
Farkas' lemma then gives a direction ``y`` in the space of the equations with
``yᵀb > 0`` and ``yᵀA·X ≤ 0`` for every admissible ``X``: the dynamics need a
generalised force along ``y`` that no admissible set of forces produces. Mapped back
through the null-space basis, ``v = Z·y`` is a virtual motion of the four dynamic
segments (``(48,)``, natural-coordinate velocities): the model needs power along it,
and no muscle and no sign-bounded force can give it.

We find ``y`` as the dual of the phase-one linear programme
``min ‖s‖₁ s.t. A·X + s = b``, bounds on X (HiGHS through :func:`scipy.optimize.linprog`);
its optimum is the smallest equality violation the bounds allow (N, generalised). A
frame whose optimum is zero is consistent: its failure was numerical, not physical.

The certificate is then read as the user reads a model: the joint whose relative
rotation dominates ``v`` (foot–shank = ankle, shank–thigh = knee, patella–thigh =
patellofemoral, thigh–pelvis = hip; the pelvis is prescribed, its virtual velocity is
zero), the axis of that rotation in the proximal segment's SCS (ISB: X anterior,
Y proximal, Z lateral for a right limb), and the sign-bounded forces of interest whose
bound the certificate leans on (``Aᵀy < 0``: they would have to change sign).

Runs on the failed frames only (a few, after the batched solve): one LP per frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.model.joints import LowerLimbModel
from musclecontrib.model.segments import DYNAMIC_SEGMENTS, RD, RP, U, W, scs_axes
from musclecontrib.optimisation import StaticProblem

#: The joints as (name, distal segment, proximal segment); the pelvis is prescribed.
JOINTS: tuple[tuple[str, str, str], ...] = (
    ("ankle", "foot", "shank"),
    ("knee", "shank", "thigh"),
    ("patellofemoral", "patella", "thigh"),
    ("hip", "thigh", "pelvis"),
)
_PROXIMAL = {joint: proximal for joint, _, proximal in JOINTS}

#: Relative violation below which a frame's constraints count as consistent.
CONSISTENT_RTOL = 1e-9

#: Fraction of the largest |Aᵀy| from which a force's bound counts as leaned on.
BOUND_RTOL = 1e-6


@dataclass(frozen=True)
class Infeasibility:
    """The diagnosis of one failed frame.

    Attributes
    ----------
    frame
        Index of the frame in the problem (not the trial frame).
    consistent
        True when the constraints have a solution within the bounds (the solvers failed
        numerically); the other fields are then empty.
    violation_n
        Smallest ``‖A·X − b‖₁`` the bounds allow, N (generalised forces).
    joint
        Joint whose relative rotation dominates the certificate's virtual motion.
    axis_proximal
        ``(3,)`` unit axis of that rotation in the proximal segment's SCS (X, Y, Z);
        the model needs a moment driving the distal segment about it.
    blocking_forces
        Sign-bounded forces of interest the certificate leans on (they would have to
        change sign), e.g. ``("ankle.tical", "ankle.cafil")``.
    """

    frame: int
    consistent: bool
    violation_n: float
    joint: str | None = None
    axis_proximal: tuple[float, float, float] | None = None
    blocking_forces: tuple[str, ...] = ()


def _phase_one(problem: StaticProblem, f: int) -> tuple[float, NDArray[np.float64]]:
    """The phase-one LP of frame ``f``: its optimum (N) and the equality duals ``y``."""
    a, b = problem.a_eq[f], problem.b_eq[f]
    m, n = a.shape
    cost = np.concatenate([np.zeros(n), np.ones(2 * m)])
    a_eq = np.hstack([a, np.eye(m), -np.eye(m)])
    bounds = [
        (lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
        for lo, hi in zip(problem.lower, problem.upper, strict=True)
    ] + [(0.0, None)] * (2 * m)
    from scipy.optimize import linprog  # here: scipy.optimize is slow to import, and rarely needed

    res = linprog(cost, A_eq=a_eq, b_eq=b, bounds=bounds, method="highs")
    if res.status != 0 or res.fun is None:  # (HiGHS sets fun whenever status is 0)
        return float("nan"), np.full(m, np.nan)
    return float(res.fun), np.asarray(res.eqlin.marginals, dtype=float)


def _angular_velocity(q: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lab angular velocity of a segment from its natural coordinates ``q`` and their
    velocities ``v`` (both ``(12,)``): the skew part of ``Ḃ·B⁻¹`` with ``B = [u, rP − rD, w]``."""
    basis = np.column_stack([q[U], q[RP] - q[RD], q[W]])
    rate = np.column_stack([v[U], v[RP] - v[RD], v[W]])
    s = rate @ np.linalg.inv(basis)
    s = 0.5 * (s - s.T)
    return np.array([s[2, 1], s[0, 2], s[1, 0]])


def diagnose(
    problem: StaticProblem,
    frames: NDArray[np.intp],
    model: LowerLimbModel,
    q: NDArray[np.float64],
    pelvis_q: NDArray[np.float64],
    z: NDArray[np.float64],
) -> tuple[Infeasibility, ...]:
    """Diagnose the QP frames ``frames`` (indices into ``problem``).

    Parameters
    ----------
    problem
        The static problem (:func:`~musclecontrib.optimisation.build_problem`).
    frames
        Indices of the frames to diagnose (the failed ones).
    model
        The subject's model (segment coordinate systems).
    q
        ``(n_frames, 48)`` natural coordinates of the problem's frames, m.
    pelvis_q
        ``(n_frames, 12)`` the prescribed pelvis's natural coordinates, m.
    z
        ``(n_frames, 48, n_eq)`` the null-space bases the problem was built with.

    Returns
    -------
    tuple of Infeasibility
        One per frame, in the order given; frames with non-finite input are skipped.
    """
    n_lines = problem.n_lines
    names = problem.force_names
    bounded = np.isfinite(problem.lower[n_lines:]) | np.isfinite(problem.upper[n_lines:])
    out = []
    for f in np.asarray(frames, dtype=int):
        if not (np.all(np.isfinite(problem.a_eq[f])) and np.all(np.isfinite(problem.b_eq[f]))):
            continue
        violation, y = _phase_one(problem, f)
        if not np.isfinite(violation):
            continue
        scale = max(float(np.abs(problem.b_eq[f]).sum()), 1.0)
        if violation <= CONSISTENT_RTOL * scale:
            out.append(Infeasibility(frame=int(f), consistent=True, violation_n=violation))
            continue
        aty = problem.a_eq[f].T @ y
        lean = aty[n_lines:]
        tol = BOUND_RTOL * max(float(np.abs(aty).max()), 1e-300)
        blocking = tuple(name for name, value, b in zip(names, lean, bounded, strict=True) if b and abs(value) > tol)
        v = z[f] @ y
        omega = {
            seg: _angular_velocity(q[f, 12 * i : 12 * i + 12], v[12 * i : 12 * i + 12])
            for i, seg in enumerate(DYNAMIC_SEGMENTS)
        }
        omega["pelvis"] = np.zeros(3)
        relative = {joint: omega[distal] - omega[proximal] for joint, distal, proximal in JOINTS}
        joint = max(relative, key=lambda j: float(np.linalg.norm(relative[j])))
        proximal = _PROXIMAL[joint]
        w = relative[joint]
        norm = float(np.linalg.norm(w))
        axis = None
        if norm > 0.0:
            if proximal == "pelvis":
                rotation = scs_axes(pelvis_q[f], model.segments["pelvis"])[0]
            else:
                rotation = model.scs_axes(q[f], proximal)[0]
            local = rotation.T @ (w / norm)
            axis = (float(local[0]), float(local[1]), float(local[2]))
        out.append(
            Infeasibility(
                frame=int(f),
                consistent=False,
                violation_n=violation,
                joint=joint,
                axis_proximal=axis,
                blocking_forces=blocking,
            )
        )
    return tuple(out)


_AXIS_NAMES = ("X (anterior)", "Y (proximal)", "Z (lateral)")


def describe(item: Infeasibility, violation: str | None = None) -> str:
    """One line for a user: what the frame's dynamics need that the model cannot give.

    ``violation`` replaces the frame's own violation in the text (e.g. a run's range).
    """
    if item.consistent:
        return "the constraints are consistent: the solvers failed numerically"
    amount = violation if violation is not None else f"{item.violation_n:.3g}"
    text = f"infeasible by {amount} N: no admissible force drives the {item.joint}"
    if item.axis_proximal is not None:
        k = int(np.argmax(np.abs(item.axis_proximal)))
        sign = "+" if item.axis_proximal[k] > 0 else "−"
        text += (
            f" about {sign}{_AXIS_NAMES[k]} of the {_PROXIMAL[str(item.joint)]} SCS "
            f"(axis {', '.join(f'{c:+.2f}' for c in item.axis_proximal)})"
        )
    if item.blocking_forces:
        text += f"; {', '.join(item.blocking_forces)} would have to change sign"
    return text


def summary(items: tuple[Infeasibility, ...], trial_frames: NDArray[np.intp]) -> list[dict[str, Any]]:
    """JSON-ready runs of consecutive diagnosed frames with the same cause.

    ``trial_frames`` maps the problem's frame indices to the trial's frames.
    """
    runs: list[dict[str, Any]] = []
    for item in items:
        frame = int(trial_frames[item.frame])
        key = (item.consistent, item.joint, item.blocking_forces)
        last = runs[-1] if runs else None
        if last is not None and last["_key"] == key and frame == last["frames"][1] + 1:
            last["frames"][1] = frame
            last["count"] += 1
            last["violation_n"][0] = min(last["violation_n"][0], item.violation_n)
            last["violation_n"][1] = max(last["violation_n"][1], item.violation_n)
            continue
        runs.append(
            {
                "_key": key,
                "frames": [frame, frame],
                "count": 1,
                "consistent": item.consistent,
                "joint": item.joint,
                "axis_proximal_scs": None if item.axis_proximal is None else [round(c, 3) for c in item.axis_proximal],
                "blocking_forces": list(item.blocking_forces),
                "violation_n": [item.violation_n, item.violation_n],
                "_item": item,
            }
        )
    for run in runs:
        del run["_key"]
        low, high = run["violation_n"]
        amount = f"{low:.3g}" if f"{low:.3g}" == f"{high:.3g}" else f"{low:.3g}–{high:.3g}"
        run["why"] = describe(run.pop("_item"), amount)
        run["violation_n"] = [float(f"{x:.4g}") for x in run["violation_n"]]
    return runs
