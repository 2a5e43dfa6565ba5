"""Muscle geometry report: registration, lines of action, moment arms.

:func:`geometry_summary` gives the JSON-ready report of the ``musclecontrib geometry``
command: counts of lines, units and muscles, the registration residuals per bone, how
the source paths were treated, the moment arms at the model's neutral pose (all joint
angles zero, :func:`musclecontrib.model.muscles.neutral_pose`) compared with published
ranges, and, when a trial's kinematics are given, the range of each muscle's moment
arms and length over a cycle. :func:`plot_moment_arms` draws the moment arms along a
cycle (a :class:`matplotlib.figure.Figure` with an Agg canvas; pyplot is not used).

Units in the report: millimetres for lengths and moment arms (keys end in ``_mm``).
Moment arms are ``−∂ℓ/∂θ``: positive when the muscle tends to increase the angle (hip
flexion, adduction, internal rotation; knee flexion; ankle dorsiflexion).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry import MuscleGeometry
from musclecontrib.model.muscles import (
    ANGLE_LABELS,
    MomentArms,
    MusclePaths,
    moment_arms,
    muscle_paths,
    neutral_pose,
    patellar_tendon_moment_arm,
)
from musclecontrib.model.subject import SubjectModel
from musclecontrib.signals import Cycle

__all__ = ["PUBLISHED_RANGES_MM", "geometry_summary", "plot_moment_arms"]

#: Published ranges of moment arms at a neutral (standing) posture, mm, magnitude of
#: the moment arm in the direction named: (low, high, muscles or structure, angle,
#: sign of the moment arm in our convention, source).
PUBLISHED_RANGES_MM: dict[str, dict[str, Any]] = {
    "quadriceps_knee_extension": {
        "range_mm": (30.0, 60.0),
        "angle": "knee_flexion",
        "sign": -1.0,
        "muscles": ("rectus_femoris", "vastus_medialis", "vastus_intermedius", "vastus_lateralis"),
        "source": "patellar tendon / quadriceps moment arm near extension (e.g. Herzog & Read "
        "1993, J Anat 182:213; Krevolin et al. 2004, J Biomech 37:785)",
    },
    "patellar_tendon_knee_extension": {
        "range_mm": (30.0, 60.0),
        "angle": "knee_flexion",
        "sign": -1.0,
        "muscles": (),
        "source": "Herzog & Read 1993; Krevolin et al. 2004",
    },
    "gluteus_medius_abduction": {
        "range_mm": (40.0, 80.0),
        "angle": "hip_adduction",
        "sign": -1.0,
        "muscles": ("gluteus_medius",),
        "source": "hip abductor moment arms (e.g. Dostal & Andrews 1981, J Biomech 14:803)",
    },
    "soleus_plantarflexion": {
        "range_mm": (40.0, 60.0),
        "angle": "ankle_dorsiflexion",
        "sign": -1.0,
        "muscles": ("soleus",),
        "source": "Achilles tendon moment arm at rest (e.g. Rugg et al. 1990, J Biomech 23:495; "
        "Maganaris et al. 1998, J Physiol 510:977)",
    },
}


def _mm(x: float) -> float:
    return round(float(1e3 * x), 1)


def _frames(cycle: Cycle | slice | None, n_frames: int) -> slice:
    if cycle is None:
        return slice(0, n_frames)
    frames = cycle.frames if isinstance(cycle, Cycle) else cycle
    start, stop, _ = frames.indices(n_frames)
    if stop - start < 2:
        raise ModelError(f"cycle frames {start}..{stop - 1} are outside the {n_frames} frames given")
    return slice(start, stop)


def _group_mean(values: NDArray[np.float64], index: NDArray[np.intp], n_groups: int) -> NDArray[np.float64]:
    """Mean over the last axis by group: ``(..., n_groups)``."""
    total = np.zeros(values.shape[:-1] + (n_groups,))
    # numpy's stubs type ufunc.at's indices without tuples; a (..., index) tuple is valid at run time
    np.add.at(total, (..., index), values)  # type: ignore[arg-type]
    return total / np.maximum(np.bincount(index, minlength=n_groups), 1)


def _checks(neutral: MomentArms, tendon_m: float) -> list[dict[str, Any]]:
    per_muscle = neutral.per_muscle()[0]
    out = []
    for name, spec in PUBLISHED_RANGES_MM.items():
        k = neutral.angle_index(spec["angle"])
        if spec["muscles"]:
            present = [m for m in spec["muscles"] if m in neutral.muscle_names]
            if not present:
                continue
            lines = [j for j, m in enumerate(neutral.line_muscle_index) if neutral.muscle_names[m] in present]
            value = float(np.mean(neutral.values[0, k, lines]))
            by_muscle = {m: _mm(spec["sign"] * per_muscle[k, neutral.muscle_names.index(m)]) for m in present}
        else:
            value, by_muscle = tendon_m, {}
        measured = spec["sign"] * value
        low, high = spec["range_mm"]
        entry: dict[str, Any] = {
            "check": name,
            "measured_mm": _mm(measured),
            "range_mm": [low, high],
            "within": bool(low <= 1e3 * measured <= high),
            "source": spec["source"],
        }
        if by_muscle:
            entry["per_muscle_mm"] = by_muscle
        out.append(entry)
    return out


def geometry_summary(
    subject: SubjectModel,
    geometry: MuscleGeometry,
    q: ArrayLike | None = None,
    pelvis_q: ArrayLike | None = None,
    cycle: Cycle | slice | None = None,
    *,
    paths: MusclePaths | None = None,
    per_line: bool = False,
) -> dict[str, Any]:
    """JSON-ready report of a muscle geometry registered on a subject.

    Parameters
    ----------
    subject
        The subject model.
    geometry
        ``load_geometry("tlem2")`` or ``load_geometry("delp1990")``.
    q, pelvis_q
        Optional ``(n_frames, 48)`` and ``(n_frames, 12)`` kinematics of a trial (m): adds
        the ranges of the moment arms and lengths over ``cycle`` (frames with non-finite
        coordinates, e.g. not solved by the kinematics, are skipped and listed).
    cycle
        Frames to summarise (a :class:`~musclecontrib.signals.Cycle` or a slice);
        default all frames.
    paths
        Compiled paths (default :func:`~musclecontrib.model.muscles.muscle_paths` with
        its defaults).
    per_line
        Also list the neutral-pose moment arms of every line.

    Returns
    -------
    dict
        ``geometry``, ``subject``, ``counts``, ``registration``, ``paths``,
        ``conventions``, ``neutral_pose`` (moment arms per muscle, mm), ``checks``
        (published ranges), optionally ``cycle`` and ``lines``.
    """
    paths = paths or muscle_paths(subject, geometry)
    model = subject.model
    q0, p0 = neutral_pose(model)
    neutral = moment_arms(q0[None], p0[None], paths)
    tendon = float(patellar_tendon_moment_arm(model, q0[None], p0[None])[0])
    per_muscle = neutral.per_muscle()[0]
    report: dict[str, Any] = {
        "geometry": {
            "name": geometry.name,
            "title": geometry.title,
            "citation": geometry.citation,
            "licence": geometry.licence,
        },
        "subject": subject.source,
        "counts": paths.counts(),
        "registration": paths.registration.summary(),
        "paths": {
            "switch_band_deg": paths.switch_band_deg,
            "quadriceps": (
                "patella (source)"
                if any(seg.model_segment == "patella" for seg in geometry.segments.values())
                else paths.quadriceps
            ),
            "wrapping": paths.wrapping,
            "coordinates": list(paths.coordinates),
            "notes": list(paths.notes),
        },
        "conventions": {
            "units": "mm",
            "moment_arm": "−dℓ/dθ along the model's constrained motion that changes only θ "
            "(positive: tends to increase θ: hip flexion, adduction, internal "
            "rotation, knee flexion, ankle dorsiflexion)",
            "muscle_value": "mean over the muscle's lines of action",
            "neutral_pose": "all joint angles zero, patella on its mechanism",
        },
        "neutral_pose": {
            "patellar_tendon_knee_flexion_mm": _mm(tendon),
            "moment_arms_mm": {
                muscle: {angle: _mm(per_muscle[k, m]) for k, angle in enumerate(neutral.angles)}
                for m, muscle in enumerate(neutral.muscle_names)
            },
            "lengths_mm": {
                muscle: _mm(v)
                for muscle, v in zip(
                    neutral.muscle_names,
                    _group_mean(neutral.lengths[0], neutral.line_muscle_index, len(neutral.muscle_names)),
                    strict=True,
                )
            },
        },
        "checks": _checks(neutral, tendon),
    }
    if per_line:
        report["lines"] = {
            line: {angle: _mm(neutral.values[0, k, j]) for k, angle in enumerate(neutral.angles)}
            for j, line in enumerate(neutral.line_names)
        }
    if q is not None:
        if pelvis_q is None:
            raise ModelError("geometry_summary: pelvis_q is needed with q")
        q_all = np.atleast_2d(np.asarray(q, dtype=float))
        frames = _frames(cycle, q_all.shape[0])
        p_all = np.atleast_2d(np.asarray(pelvis_q, dtype=float))
        q_c = q_all[frames]
        p_c = p_all[frames] if p_all.shape[0] > 1 else np.repeat(p_all, len(q_c), axis=0)
        finite = np.all(np.isfinite(q_c), axis=1) & np.all(np.isfinite(p_c), axis=1)
        if finite.sum() < 2:
            raise ModelError(
                f"geometry_summary: fewer than 2 frames with finite coordinates in "
                f"frames {frames.start}..{frames.stop - 1}"
            )
        skipped = np.flatnonzero(~finite) + frames.start
        q_c, p_c = q_c[finite], p_c[finite]
        arms = moment_arms(q_c, p_c, paths)
        state = paths.state(q_c, p_c, lever_arms=False)
        pm = arms.per_muscle()
        lengths = _group_mean(arms.lengths, arms.line_muscle_index, len(arms.muscle_names))
        tendon_c = patellar_tendon_moment_arm(model, q_c, p_c)
        report["cycle"] = {
            "frames": [frames.start, frames.stop - 1],
            "frames_skipped_non_finite": [int(f) for f in skipped],
            "moment_arm_ranges_mm": {
                muscle: {angle: [_mm(pm[:, k, m].min()), _mm(pm[:, k, m].max())] for k, angle in enumerate(arms.angles)}
                for m, muscle in enumerate(arms.muscle_names)
            },
            "length_ranges_mm": {
                muscle: [_mm(lengths[:, m].min()), _mm(lengths[:, m].max())]
                for m, muscle in enumerate(arms.muscle_names)
            },
            "patellar_tendon_knee_flexion_mm": [_mm(tendon_c.min()), _mm(tendon_c.max())],
            "wrapped_line_frames": int(np.count_nonzero(state.wrapped)),
            "reduced_radius_line_frames": int(np.count_nonzero(state.reduced_radius)),
        }
    return report


def plot_moment_arms(
    arms: MomentArms,
    *,
    muscles: Sequence[str] | None = None,
    angles: Sequence[str] | None = None,
    cycle: Cycle | slice | None = None,
    min_mm: float = 2.0,
    title: str | None = None,
) -> Figure:
    """Moment arms of muscles along frames (or a gait cycle), one panel per joint angle.

    Parameters
    ----------
    arms
        :func:`~musclecontrib.model.muscles.moment_arms` over a trial.
    muscles
        Muscles to draw (default: in each panel, the muscles whose mean moment arm
        reaches ``min_mm`` about that angle).
    angles
        Angles (panels) to draw (default all of ``arms.angles``).
    cycle
        Frames to draw; a :class:`~musclecontrib.signals.Cycle` puts the x axis in % of
        the cycle.
    min_mm
        Threshold of the default muscle selection, mm.
    title
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        With an Agg canvas attached (``fig.savefig`` works without pyplot).
    """
    angles = list(angles) if angles is not None else list(arms.angles)
    for angle in angles:
        arms.angle_index(angle)
    if muscles is not None:
        unknown = [m for m in muscles if m not in arms.muscle_names]
        if unknown:
            raise ModelError(f"plot_moment_arms: unknown muscles {unknown}")
    frames = _frames(cycle, arms.values.shape[0])
    per_muscle = 1e3 * arms.per_muscle()[frames]  # (n, k, muscles), mm
    n = per_muscle.shape[0]
    if isinstance(cycle, Cycle):
        x = np.linspace(0.0, 100.0, n)
        xlabel = "gait cycle (%)"
    else:
        x = np.arange(frames.start, frames.start + n)
        xlabel = "frame"
    fig = Figure(figsize=(4.2 * len(angles), 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(angles), squeeze=False)[0]
    palette = matplotlib.colormaps["tab20"]
    colours = [palette(i % 20) for i in range(20)]
    for ax, angle in zip(axes, angles, strict=True):
        k = arms.angle_index(angle)
        chosen = (
            list(muscles)
            if muscles is not None
            else [m for j, m in enumerate(arms.muscle_names) if np.max(np.abs(per_muscle[:, k, j])) >= min_mm]
        )
        for i, muscle in enumerate(chosen):
            j = arms.muscle_names.index(muscle)
            ax.plot(
                x,
                per_muscle[:, k, j],
                color=colours[i % len(colours)],
                linestyle=("-", "--")[(i // 20) % 2],
                linewidth=1.2,
                label=muscle.replace("_", " "),
            )
        ax.axhline(0.0, color="0.5", linewidth=0.6)
        ax.set_title(ANGLE_LABELS.get(angle, angle))
        ax.set_xlabel(xlabel)
        ax.set_ylabel("moment arm (mm)")
        if chosen:
            ax.legend(fontsize=6, ncol=2, loc="best", frameon=False)
    if title:
        fig.suptitle(title)
    return fig
