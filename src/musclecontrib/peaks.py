"""The peaks of ``summary.json``: stance peaks of every force with the shares of its
contributors at them, stance, swing and whole-cycle extremes (METHOD.md §8).

Everything is read from the mean cycle (time-normalised to 0–100 %, 101 points, the
mean over the analysed cycles) of the results dataset (:mod:`musclecontrib.results`):

- **Stance** is from 0 % to the mean foot-off of the cycles (their foot-off events;
  60 % when no cycle has one, said so in ``peak_method``), **swing** the rest.
- A **peak** is a hump of the force's magnitude ``|F|`` within stance
  (:func:`musclecontrib.analysis.curve_peaks`): a compression read as negative
  (patellofemoral X, compression < 0), a bone in traction, a braking ground reaction
  are peaks like a positive compression, each reported with its signed value. A hump
  counts when its prominence is at least
  :data:`~musclecontrib.analysis.PEAK_PROMINENCE_FRACTION` of the largest ``|F|`` in
  stance; the **first and second peaks** are the two highest humps in time order; a
  curve with one hump has no second peak (``second_peak`` null, ``note`` says so).
  For a ground-reaction component that changes sign in stance (the anterior–posterior
  force: braking, then propulsion) the two peaks can have opposite signs.
- A peak at the cycle's first or last point (0 %, 100 %: heel strike), or at the
  last point of stance / first of swing, carries ``at_edge`` (else null): the curve
  still rises there, and its true peak lies outside the window.
- The **shares at a peak** are the mean-cycle contributions at the same point
  (``results.nc`` → ``contribution_mean_bw`` / ``contribution_moment_mean``): every
  muscle's (``shares``, largest magnitude first), ``gravity``, the ``motion`` remainder
  and its ``motion_support`` part (``support_mean_bw``), so that
  ``Σ shares + gravity + motion = value`` (closure, to round-off); the
  ``cancellation_ratio`` there is ``Σ_c |C_c| / |Σ_c C_c|`` over all contributors
  (1: no cancellation; null below 1e-6).

Non-finite numbers are null (JSON has no NaN).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from musclecontrib.analysis import PEAK_FLOOR, PEAK_PROMINENCE_FRACTION, CurvePeaks, Peak, curve_peaks
from musclecontrib.signals import Cycle

__all__ = [
    "ASSUMED_STANCE_END_PERCENT",
    "PEAK_KEYS",
    "force_peaks",
    "peak_method",
    "peak_tables",
    "stance_end_percent",
]

#: Stance end assumed when no cycle has a foot-off event, % of the cycle.
ASSUMED_STANCE_END_PERCENT: float = 60.0

#: The keys of ``summary.json``'s ``peaks_bw`` (and ``swing_peaks_bw``,
#: ``cycle_extremes_bw``): readable name → the constraint rows summed.
PEAK_KEYS: dict[str, tuple[str, ...]] = {
    "hip_contact_superior_inferior": ("hip.contact.y",),
    "tibiofemoral_total": ("knee.medial_contact", "knee.lateral_contact"),
    "tibiofemoral_medial": ("knee.medial_contact",),
    "tibiofemoral_lateral": ("knee.lateral_contact",),
    "patellofemoral_anterior_posterior": ("patellofemoral.hinge.x",),
    "patellar_tendon": ("patellar_tendon",),
    "acl": ("knee.acl",),
    "pcl": ("knee.pcl",),
    "ankle_contact_anterior_posterior": ("ankle.contact.x",),
    "ankle_contact_medial_lateral": ("ankle.contact.z",),
    "tical": ("ankle.tical",),
    "cafil": ("ankle.cafil",),
    "femur_bone": ("thigh.rigid.vv",),
    "patella_bone": ("patella.rigid.vv",),
    "tibia_bone": ("shank.rigid.vv",),
}

_DIGITS = 4


def _round(value: float, digits: int = _DIGITS) -> float | None:
    """``value`` rounded, None (JSON null) where it is not finite."""
    number = float(value)
    return round(number, digits) if math.isfinite(number) else None


def stance_end_percent(cycles: Sequence[Cycle]) -> tuple[float, str]:
    """The mean foot-off of ``cycles``, % of the cycle, and where it comes from.

    Returns
    -------
    percent, source
        ``source`` says how many cycles' foot-off events were averaged, or that
        :data:`ASSUMED_STANCE_END_PERCENT` is assumed (no cycle has a foot-off).
    """
    values = [
        100.0 * (c.foot_off_frame - c.start_frame) / (c.end_frame - c.start_frame)
        for c in cycles
        if c.foot_off_frame is not None
    ]
    if not values:
        return ASSUMED_STANCE_END_PERCENT, f"assumed {ASSUMED_STANCE_END_PERCENT:g} % (no cycle has a foot-off event)"
    return float(np.mean(values)), f"mean foot-off event of {len(values)} of {len(cycles)} cycle(s)"


def peak_method(stance_percent: float, source: str) -> dict[str, Any]:
    """``summary.json`` → ``peak_method``: how the peaks were found."""
    return {
        "curve": "mean cycle over the analysed cycles, 0–100 % in 101 points",
        "stance_end_percent": _round(stance_percent, 2),
        "stance_end_from": source,
        "peak": "hump of |F| (scipy.signal.find_peaks, the window read as 0 outside) within stance",
        "prominence_fraction": PEAK_PROMINENCE_FRACTION,
        "first_and_second": "the two highest humps in time order; one hump: no second peak",
        "shares": "mean-cycle contributions at the peak's point (results.nc contribution_mean_bw)",
    }


def _plain(peak: Peak | None) -> dict[str, Any] | None:
    """A peak without shares: value, % of the cycle and edge flag."""
    if peak is None:
        return None
    return {"value": _round(peak.value, 3), "percent": float(peak.percent), "at_edge": peak.edge}


def _no_peak(window: NDArray[np.float64]) -> dict[str, Any]:
    """The entry of a force without a peak in a window: value 0 (no percent) when it is
    zero there (a slack ligament), null when no point of it was computed."""
    computed = bool(np.isfinite(window).any())
    return {"value": 0.0 if computed else None, "percent": None, "at_edge": None}


def peak_tables(ds: xr.Dataset, stance_percent: float) -> dict[str, dict[str, Any]]:
    """``peaks_bw`` (the stance extreme), ``swing_peaks_bw`` and ``cycle_extremes_bw``
    (over the whole cycle, the former ``peaks_bw``) of the mean-cycle joint forces
    (``joint_force_mean_bw``), per key of :data:`PEAK_KEYS`: ``{value (BW, signed),
    percent, at_edge}``; a force that is zero in the window (at most 1e-6 BW) has value
    0 and percent null, one not computed there (every frame failed) value null."""
    rows = [str(r) for r in ds["force_row"].values]
    mean = ds["joint_force_mean_bw"].values
    out: dict[str, dict[str, Any]] = {"peaks_bw": {}, "swing_peaks_bw": {}, "cycle_extremes_bw": {}}
    for key, names in PEAK_KEYS.items():
        if not all(n in rows for n in names):
            continue
        series = np.asarray(sum(mean[:, rows.index(n)] for n in names))
        found = curve_peaks(series, stance_percent)
        end = found.stance_end_index
        for table, peak, window in (
            ("peaks_bw", found.stance_extreme, series[: end + 1]),
            ("swing_peaks_bw", found.swing_extreme, series[end + 1 :]),
            ("cycle_extremes_bw", found.cycle_extreme, series),
        ):
            out[table][key] = _plain(peak) or _no_peak(window)
    return out


class _Curves:
    """One force's mean-cycle curve and, when the dataset has them, its contributions."""

    def __init__(
        self,
        total: NDArray[np.float64],
        unit: str,
        contributions: NDArray[np.float64] | None = None,
        support: NDArray[np.float64] | None = None,
        names: Sequence[str] = (),
        kinds: Sequence[str] = (),
    ):
        self.total, self.unit = total, unit
        self.contributions, self.support = contributions, support
        self.names, self.kinds = list(names), list(kinds)


def _force_curves(ds: xr.Dataset) -> dict[str, _Curves]:
    """Every force of ``ds`` with its contributions: the targets and moment targets of
    the contribution analysis, or (a dataset without contributions) the joint forces
    and the tibiofemoral total."""
    out: dict[str, _Curves] = {}
    if "contribution_mean_bw" in ds:
        names = [str(n) for n in ds["contributor"].values]
        kinds = (
            [str(k) for k in ds["contributor_kind"].values]
            if "contributor_kind" in ds.coords
            else ["gravity" if n == "gravity" else "motion" if n == "motion" else "muscle" for n in names]
        )
        for variable, dim, support, target in (
            ("contribution_mean_bw", "target", "support_mean_bw", "target_mean_bw"),
            ("contribution_moment_mean", "moment_target", "support_moment_mean", "target_moment_mean"),
        ):
            if variable not in ds:
                continue
            values = ds[variable].transpose("cycle_percent", "contributor", dim).values
            totals = ds[target].transpose("cycle_percent", dim).values
            supports = ds[support].transpose("cycle_percent", dim).values
            unit = str(ds[variable].attrs.get("units", "BW"))
            for k, name in enumerate(ds[dim].values):
                out[str(name)] = _Curves(totals[:, k], unit, values[:, :, k], supports[:, k], names, kinds)
        return out
    mean = ds["joint_force_mean_bw"].values
    forces = [str(f) for f in ds["force"].values]
    for k, name in enumerate(forces):
        out[name] = _Curves(mean[:, k], "BW")
    rows = [str(r) for r in ds["force_row"].values]
    if "knee.medial_contact" in rows and "knee.lateral_contact" in rows:
        out["tibiofemoral_total"] = _Curves(
            mean[:, rows.index("knee.medial_contact")] + mean[:, rows.index("knee.lateral_contact")], "BW"
        )
    return out


#: Each analysed cycle's (start, end), s from the trial's first frame.
_CycleBounds = list[tuple[float, float]]


def _cycle_bounds(ds: xr.Dataset) -> _CycleBounds:
    """Each analysed cycle's start and end, s (none when the dataset does not have them)."""
    if "cycle_start_s" not in ds.coords or "cycle_end_s" not in ds.coords:
        return []
    start, end = ds["cycle_start_s"].values, ds["cycle_end_s"].values
    return [(float(a), float(b)) for a, b in zip(start, end, strict=True)]


def _cycle_times(bounds: _CycleBounds, percent: float) -> list[float | None]:
    """The instant of ``percent`` in each analysed cycle, s from the trial's first frame."""
    return [_round(a + percent / 100.0 * (b - a), 4) for a, b in bounds]


def _with_shares(peak: Peak | None, curves: _Curves, bounds: _CycleBounds) -> dict[str, Any] | None:
    """A peak for ``stance_peaks``: value, %, prominence, edge, each cycle's instant and,
    when the dataset has contributions, the shares at that point."""
    if peak is None:
        return None
    entry: dict[str, Any] = {
        "value": _round(peak.value),
        "percent": float(peak.percent),
        "prominence": _round(peak.prominence),
        "at_edge": peak.edge,
        "time_s": _cycle_times(bounds, peak.percent),
    }
    if curves.contributions is None:
        return entry
    at = curves.contributions[peak.index]
    shares = at.tolist()  # Python floats: the same numbers, element access without NumPy's per-item cost
    muscles = [i for i, kind in enumerate(curves.kinds) if kind not in ("gravity", "motion")]
    order = sorted(muscles, key=lambda i: -abs(shares[i]) if math.isfinite(shares[i]) else 0.0)
    gravity = [i for i, kind in enumerate(curves.kinds) if kind == "gravity"]
    motion = [i for i, kind in enumerate(curves.kinds) if kind == "motion"]
    net = float(np.sum(at)) if np.all(np.isfinite(at)) else float("nan")
    gross = float(np.sum(np.abs(at)))
    entry.update(
        shares={curves.names[i]: _round(shares[i]) for i in order},
        gravity=_round(shares[gravity[0]]) if gravity else None,
        motion=_round(shares[motion[0]]) if motion else None,
        motion_support=_round(curves.support[peak.index]) if curves.support is not None else None,
        cancellation_ratio=_round(gross / abs(net), 3) if np.isfinite(net) and abs(net) > PEAK_FLOOR else None,
    )
    return entry


def _force_entry(found: CurvePeaks, curves: _Curves, bounds: _CycleBounds) -> dict[str, Any]:
    chosen = {p.index for p in (found.first, found.second) if p is not None}
    n = len(found.humps)
    note = (
        "zero or not computed in stance"
        if n == 0
        else f"one hump in stance (no second hump of prominence ≥ {PEAK_PROMINENCE_FRACTION:g} × the stance maximum)"
        if n == 1
        else None
    )
    return {
        "unit": curves.unit,
        "humps": n,
        "note": note,
        "first_peak": _with_shares(found.first, curves, bounds),
        "second_peak": _with_shares(found.second, curves, bounds),
        "other_humps": [
            {
                "value": _round(p.value),
                "percent": float(p.percent),
                "prominence": _round(p.prominence),
                "at_edge": p.edge,
            }
            for p in found.humps
            if p.index not in chosen
        ],
        "swing_peak": _with_shares(found.swing_extreme, curves, bounds),
    }


def force_peaks(ds: xr.Dataset, stance_percent: float) -> dict[str, dict[str, Any]]:
    """``summary.json`` → ``stance_peaks``: for every force of the results dataset (the
    19 joint forces, the tibiofemoral total, the ground-reaction components and
    moments), its stance humps, first and second peak and swing peak (the largest
    magnitude in swing; null when the force is zero there, as the ground reaction), each
    with the contributors' shares at it (module docstring). A dataset without
    contributions (:func:`musclecontrib.results.static_dataset` alone) gives the joint
    forces' peaks without shares."""
    bounds = _cycle_bounds(ds)
    return {
        name: _force_entry(curve_peaks(c.total, stance_percent), c, bounds) for name, c in _force_curves(ds).items()
    }
