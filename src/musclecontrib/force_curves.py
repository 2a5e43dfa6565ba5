"""Mean-cycle curves of one force and of its contributors (METHOD.md §8), ready to be
ranked, tabulated or drawn.

The readable force names are those of :mod:`musclecontrib.results`: ground-reaction
components by lab axis (``grf_x`` … force, ``grm_x`` … moment about the CoP), the
vertical force ``grf_vertical`` and the free moment ``free_moment`` (about the upward
vertical), the joint forces by :data:`musclecontrib.optimisation.FORCE_LABELS`, and
``tibiofemoral_total`` (medial + lateral). Forces are in BW; ground-reaction moments
in BW·LL (LL = leg length; BW·m when it is unknown). Used by ``summary.json``'s
``top_contributors`` (:func:`musclecontrib.results.contribution_summary`) and by the
figures (:mod:`musclecontrib.report.figures`), so both rank the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.analysis import cycle_mean_sd
from musclecontrib.contributions import (
    MOTION,
    Contributions,
    cycle_curves,
    muscle_contributions,
    ranking_scale,
    top_contributors,
)
from musclecontrib.errors import MuscleContribError
from musclecontrib.optimisation import FORCE_LABELS

if TYPE_CHECKING:
    from musclecontrib.stage_data import DynamicsOutput

__all__ = ["ForceCurves", "all_force_curves", "available_forces", "force_curves", "muscle_level"]

#: Panel titles of the joint forces, by constraint row (frames and signs of
#: :data:`musclecontrib.results.FORCE_DESCRIPTIONS`).
_ROW_TITLES: dict[str, str] = {
    "ankle.contact.x": "Ankle contact, anterior–posterior (foot X)",
    "ankle.contact.y": "Ankle contact, superior–inferior (foot Y; compression > 0)",
    "ankle.contact.z": "Ankle contact, medial–lateral (foot Z)",
    "ankle.tical": "Tibiocalcaneal ligament (tension)",
    "ankle.cafil": "Calcaneofibular ligament (tension)",
    "knee.medial_contact": "Tibiofemoral contact, medial (compression > 0)",
    "knee.lateral_contact": "Tibiofemoral contact, lateral (compression > 0)",
    "knee.acl": "Anterior cruciate ligament (tension)",
    "knee.pcl": "Posterior cruciate ligament (tension)",
    "patellofemoral.hinge.x": "Patellofemoral contact, patella X (compression < 0)",
    "patellofemoral.hinge.y": "Patellofemoral contact, patella Y",
    "patellofemoral.hinge.z": "Patellofemoral contact, patella Z",
    "patellar_tendon": "Patellar tendon (tension)",
    "hip.contact.x": "Hip contact, anterior–posterior (thigh X)",
    "hip.contact.y": "Hip contact, superior–inferior (thigh Y; compression > 0)",
    "hip.contact.z": "Hip contact, medial–lateral (thigh Z)",
    "thigh.rigid.vv": "Femur (compression > 0)",
    "patella.rigid.vv": "Patella (compression > 0)",
    "shank.rigid.vv": "Tibia (compression > 0)",
}
#: Analysed frames per chunk of :func:`all_force_curves`' per-frame series (memory, not results).
CURVE_CHUNK_FRAMES = 4096

_TIBIOFEMORAL_TOTAL = "tibiofemoral_total"
_TIBIOFEMORAL_ROWS = ("knee.medial_contact", "knee.lateral_contact")


@dataclass(frozen=True, eq=False)
class ForceCurves:
    """One force and its contributions over the mean gait cycle.

    Attributes
    ----------
    name
        Readable force name (``grf_vertical``, ``tibiofemoral_medial`` …).
    title
        Panel title (direction, frame and sign convention).
    unit
        ``"BW"``, ``"BW·LL"`` or ``"BW·m"``.
    percent
        ``(n_points,)`` 0–100 % of the gait cycle.
    total
        ``(n_points,)`` the force's mean curve: measured ground reaction (zero in swing)
        or the optimisation's joint force, in ``unit``.
    total_label
        What ``total`` is (``"measured"`` or ``"estimated"``).
    contributor_names
        ``(n_c,)`` muscles, then gravity, then motion.
    curves
        ``(n_points, n_c)`` mean-cycle contribution of every contributor, in ``unit``.
    curves_sd
        ``(n_points, n_c)`` their SD over the cycles (sample SD; zero for one cycle,
        :func:`musclecontrib.analysis.cycle_mean_sd`).
    support
        ``(n_points,)`` the part of the motion that no contributor can take
        (:attr:`~musclecontrib.contributions.Contributions.support_wrench`: the ground
        wrench carried through the joints to the prescribed pelvis), in ``unit``.
    top
        :func:`~musclecontrib.contributions.top_contributors` of the muscles and gravity
        (``{"positive": [...], "negative": [...]}``).
    force_max
        Maximum of |Σ_c contributions| over the mean cycle, the reference of ``top``.
    foot_off_percent
        Mean foot-off over the cycles, % (None when no cycle has one).
    n_cycles
        Number of cycles averaged.
    """

    name: str
    title: str
    unit: str
    percent: NDArray[np.float64]
    total: NDArray[np.float64]
    total_label: str
    contributor_names: tuple[str, ...]
    curves: NDArray[np.float64]
    curves_sd: NDArray[np.float64]
    support: NDArray[np.float64]
    top: dict[str, list[dict[str, Any]]]
    force_max: float
    foot_off_percent: float | None
    n_cycles: int

    @property
    def main(self) -> tuple[str, ...]:
        """Main contributors in legend order: positives (largest first), then the
        negatives not already listed."""
        names = [e["name"] for e in self.top["positive"]]
        names += [e["name"] for e in self.top["negative"] if e["name"] not in names]
        return tuple(names)

    def curve(self, name: str) -> NDArray[np.float64]:
        """``(n_points,)`` mean-cycle contribution of contributor ``name``."""
        try:
            return self.curves[:, self.contributor_names.index(name)]
        except ValueError:
            raise MuscleContribError(f"contributions: no contributor {name!r} for {self.name}") from None

    @property
    def motion(self) -> NDArray[np.float64]:
        """``(n_points,)`` the motion remainder."""
        return self.curve(MOTION)

    @property
    def assigned(self) -> NDArray[np.float64]:
        """``(n_points,)`` sum of the muscles' and gravity's contributions (NaN kept
        where every contributor is NaN)."""
        parts = self.curves[:, [i for i, n in enumerate(self.contributor_names) if n != MOTION]]
        return np.where(np.any(np.isfinite(parts), axis=1), np.nansum(parts, axis=1), np.nan)


def muscle_level(pooled: Contributions, dyn: DynamicsOutput) -> Contributions:
    """The contributions per muscle (pooled here when given per line), checked to come
    from ``dyn``."""
    frames = np.asarray(dyn.frames)
    if pooled.frames.shape != frames.shape or np.any(pooled.frames != frames):
        raise MuscleContribError(
            f"contributions: the contributions cover trial frames {int(pooled.frames[0])}–{int(pooled.frames[-1])} "
            f"({pooled.frames.size}), the dynamics {int(frames[0])}–{int(frames[-1])} ({frames.size}): "
            "they were not computed from this DynamicsOutput"
        )
    if "line" in pooled.contributor_kinds:
        return muscle_contributions(pooled, dyn)
    return pooled


def _scales(dyn: DynamicsOutput) -> tuple[float, float, str]:
    bw = float(dyn.body_weight_n)
    leg = dyn.kinematics.subject.leg_length_m
    return bw, bw * (leg if leg else 1.0), ("BW·LL" if leg else "BW·m")


def _vertical_axis(vertical: NDArray[np.float64]) -> str | None:
    k = int(np.argmax(np.abs(vertical)))
    return "xyz"[k] if abs(float(vertical[k])) > 0.999 else None


def available_forces(pooled: Contributions) -> tuple[str, ...]:
    """Readable names of the forces that can be drawn from these contributions."""
    wrench = ("grf_x", "grf_y", "grf_z", "grm_x", "grm_y", "grm_z", "grf_vertical", "free_moment")
    joint = tuple(FORCE_LABELS.get(row, row) for row in pooled.force_names)
    extra = (_TIBIOFEMORAL_TOTAL,) if all(r in pooled.force_names for r in _TIBIOFEMORAL_ROWS) else ()
    return wrench + joint + extra


def _series(
    pooled: Contributions, dyn: DynamicsOutput, force: str, rows: slice = slice(None)
) -> tuple[NDArray[np.float64], NDArray[np.float64], str, str, str]:
    """Per-frame contributions ``(m, n_c + 1)`` (the contributors, then the motion's
    support part, drawn through the same scaling) and the force ``(m,)``, scaled, on the
    analysed frames ``rows``; unit, total label and title."""
    bw, moment_scale, moment_unit = _scales(dyn)
    stance = np.asarray(dyn.stance, dtype=bool)[rows]
    measured = np.where(stance[:, None], np.asarray(dyn.wrench, dtype=float)[rows], 0.0)
    e = np.asarray(pooled.vertical, dtype=float)
    up = _vertical_axis(e)
    support = pooled.support_wrench[rows]

    def wrench(k: int | slice) -> NDArray[np.float64]:
        return np.concatenate([pooled.wrench[rows, :, k], support[:, None, k]], axis=1)

    def vertical(x: NDArray[np.float64]) -> NDArray[np.float64]:  # x·e over the last axis, per frame
        along: NDArray[np.float64] = np.einsum("...i,i->...", x, e)
        return along

    if force in ("grf_x", "grf_y", "grf_z", "grm_x", "grm_y", "grm_z"):
        axis = force[-1]
        k = "xyz".index(axis) + (3 if force.startswith("grm") else 0)
        scale = moment_scale if k >= 3 else bw
        what = "Ground reaction moment at the CoP" if k >= 3 else "Ground reaction force"
        title = f"{what}, lab {axis.upper()}" + (" (vertical)" if axis == up else "")
        return (wrench(k) / scale, measured[:, k] / scale, moment_unit if k >= 3 else "BW", "measured", title)
    if force == "grf_vertical":
        return (
            vertical(wrench(slice(0, 3))) / bw,
            vertical(measured[:, :3]) / bw,
            "BW",
            "measured",
            "Vertical ground reaction force",
        )
    if force == "free_moment":
        free = np.concatenate([pooled.free_moment_nm[rows], vertical(support[:, 3:])[:, None]], axis=1)
        return (
            free / moment_scale,
            vertical(measured[:, 3:]) / moment_scale,
            moment_unit,
            "measured",
            "Free moment (about the vertical through the CoP)",
        )
    names = list(pooled.force_names)
    lam = np.asarray(dyn.result.forces_n, dtype=float)[rows]

    def shares(ks: list[int]) -> NDArray[np.float64]:
        return np.concatenate(
            [pooled.forces_n[rows][:, :, ks].sum(axis=2), pooled.support_forces_n[rows][:, ks].sum(axis=1)[:, None]],
            axis=1,
        )

    if force == _TIBIOFEMORAL_TOTAL and all(r in names for r in _TIBIOFEMORAL_ROWS):
        ks = [names.index(r) for r in _TIBIOFEMORAL_ROWS]
        return (
            shares(ks) / bw,
            lam[:, ks].sum(axis=1) / bw,
            "BW",
            "estimated",
            "Tibiofemoral contact, total: medial + lateral (compression > 0)",
        )
    for k, row in enumerate(names):
        if FORCE_LABELS.get(row, row) == force or row == force:
            return (shares([k]) / bw, lam[:, k] / bw, "BW", "estimated", _ROW_TITLES.get(row, force.replace("_", " ")))
    raise MuscleContribError(
        f"contributions: unknown force {force!r}; expected one of {', '.join(available_forces(pooled))}"
    )


def _foot_off_percent(dyn: DynamicsOutput) -> float | None:
    values = [
        100.0 * (c.foot_off_frame - c.start_frame) / (c.end_frame - c.start_frame)
        for c in dyn.cycles
        if c.foot_off_frame is not None
    ]
    return float(np.mean(values)) if values else None


def force_curves(pooled: Contributions, dyn: DynamicsOutput, force: str, *, n_top: int = 6) -> ForceCurves:
    """The mean-cycle curves of one force and of its contributors.

    Parameters
    ----------
    pooled
        Per-muscle contributions (:func:`~musclecontrib.contributions.muscle_contributions`;
        per-line ones are pooled here).
    dyn
        The static optimisation output they were computed from.
    force
        Readable force name (:func:`available_forces`).
    n_top
        Main contributors kept on each side (METHOD.md §8: 6).

    Returns
    -------
    ForceCurves
        In BW (forces) or BW·LL (ground-reaction moments; BW·m without a leg length).
    """
    return all_force_curves(pooled, dyn, (force,), n_top=n_top)[force]


def all_force_curves(
    pooled: Contributions, dyn: DynamicsOutput, forces: tuple[str, ...] | None = None, *, n_top: int = 6
) -> dict[str, ForceCurves]:
    """:func:`force_curves` of several forces (default: :func:`available_forces`), with
    one time normalisation per cycle for all of them (the same numbers as one
    :func:`force_curves` call per force).

    Returns
    -------
    dict
        ``{force: ForceCurves}`` in the order of ``forces``.
    """
    if not isinstance(n_top, (int, np.integer)) or n_top < 1:
        raise MuscleContribError(f"contributions: n_top must be a positive integer, got {n_top!r}")
    pooled = muscle_level(pooled, dyn)
    names_f = available_forces(pooled) if forces is None else tuple(forces)
    # (n, forces, contributors + support + measured), time-normalised together; filled
    # frame chunk by frame chunk so that no per-force copy of the trial's arrays is held
    n = int(pooled.frames.size)
    stacked = np.full((n, len(names_f), pooled.n_contributors + 2), np.nan)
    series: list[tuple[str, str, str]] = []
    for begin in range(0, max(n, 1), CURVE_CHUNK_FRAMES):
        rows = slice(begin, begin + CURVE_CHUNK_FRAMES)
        found: list[tuple[str, str, str]] = []
        for j, force in enumerate(names_f):
            values, measured, unit, total_label, title = _series(pooled, dyn, force, rows)
            stacked[rows, j, :-1] = values
            stacked[rows, j, -1] = measured
            found.append((unit, total_label, title))
        series = found
    per_cycle_all = cycle_curves(stacked, pooled.frames, dyn.cycles)  # (n_cycles, n_points, forces, n_c + 2)
    names = tuple(pooled.contributor_names)
    keep = [i for i, kind in enumerate(pooled.contributor_kinds) if kind in ("muscle", "gravity")]
    n_c = len(names)
    out: dict[str, ForceCurves] = {}
    for j, (force, (unit, total_label, title)) in enumerate(zip(names_f, series, strict=True)):
        support = np.mean(per_cycle_all[:, :, j, n_c], axis=0)
        total = np.mean(per_cycle_all[:, :, j, n_c + 1], axis=0)
        curves, curves_sd = cycle_mean_sd(per_cycle_all[:, :, j, :n_c])
        summed = np.nansum(curves, axis=1)
        force_max = ranking_scale(float(np.max(np.abs(summed))) if summed.size else 0.0)
        top = top_contributors(curves[:, keep], [names[i] for i in keep], force_max, n_top=int(n_top))
        out[force] = ForceCurves(
            name=force,
            title=title,
            unit=unit,
            percent=np.linspace(0.0, 100.0, curves.shape[0]),
            total=total,
            total_label=total_label,
            contributor_names=names,
            curves=curves,
            curves_sd=curves_sd,
            support=support,
            top=top,
            force_max=force_max,
            foot_off_percent=_foot_off_percent(dyn),
            n_cycles=len(dyn.cycles),
        )
    return out
