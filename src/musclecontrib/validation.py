"""Estimated against measured joint forces: the metrics of the in-vivo benchmark.

For a trial whose file carries forces measured in vivo (an instrumented knee
prosthesis, :attr:`musclecontrib.trial.Trial.measured_forces_n`), ``analyse`` writes
them beside the estimates in ``results.nc`` (``measured_force``, frame × measured, N;
``measured_force_mean_bw`` over the normalised cycle). :func:`compare_dataset` computes,
for the medial, lateral and total tibiofemoral contact:

- **RMSE** over the cycle (every analysed frame of the cycles) and over stance (frames
  where the foot loads the plate), in N and in BW;
- the **first and second stance peaks** of the measured and estimated mean cycles
  (:func:`musclecontrib.analysis.stance_peaks`: the largest value before 30 % of the
  cycle and between 30 % and foot off) and their errors, estimated − measured, in BW
  and in % of the cycle;
- **Pearson r** and the coefficient of determination **R² = 1 − SS_res/SS_tot** of the
  estimate against the measured curve over the cycle's frames (R² can be negative: an
  estimate worse than the measured mean; r² is the squared correlation, reported as r).

Across trials (a batch), :func:`pool_measured_peaks` pools the measured peaks that each
``summary.json`` carries (``measured_peaks_bw``) and pairs them, trial by trial, with
the estimated peaks of the same name (``peaks_bw``, ``stance_peaks``): mean ± SD of
the measured, of the estimated and of estimated − measured.

Frames whose QP failed (NaN estimate) are left out of every metric and counted in
``failed_frames``. Nothing here is used by the model: the measured forces only judge it.

The paper's statements (:func:`paper_statements`): Moissenet et al. (2017) name, for
each force and part of the cycle, the muscle groups that contribute most. A table of
them (``paper_contributors.json``: groups → muscle-name prefixes, statements → force,
sign, window and groups) is checked against ``summary.json``'s ``top_contributors``:
one statement per (force, window, group), met when one muscle of the group is among
the force's listed largest contributors of that sign (METHOD.md §8: six per sign, above
10 % of the force's maximum; ``"any"``: positive or negative) with its peak inside the
window (% of the cycle, ends included).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from musclecontrib.analysis import stance_peaks

__all__ = ["CONTACTS", "compare_dataset", "curve_metrics", "paper_statements", "pool_measured_peaks", "summary_stats"]

#: The compared contacts: name → the model's constraint rows summed.
CONTACTS: dict[str, tuple[str, ...]] = {
    "medial": ("knee.medial_contact",),
    "lateral": ("knee.lateral_contact",),
    "total": ("knee.medial_contact", "knee.lateral_contact"),
}


def curve_metrics(estimated: NDArray[np.float64], measured: NDArray[np.float64]) -> dict[str, float]:
    """RMSE, Pearson r and R² of one estimated curve against the measured one.

    Parameters
    ----------
    estimated, measured
        ``(n,)`` in the same unit; pairs where either is NaN are left out.

    Returns
    -------
    dict
        ``rmse`` (unit of the inputs), ``r``, ``r2`` (1 − SS_res/SS_tot) and ``n``
        (pairs used); NaN metrics when fewer than 3 pairs are finite.
    """
    e = np.asarray(estimated, dtype=float).reshape(-1)
    m = np.asarray(measured, dtype=float).reshape(-1)
    if e.shape != m.shape:
        raise ValueError(f"curve_metrics: estimated {e.shape} and measured {m.shape} differ")
    ok = np.isfinite(e) & np.isfinite(m)
    e, m = e[ok], m[ok]
    if e.size < 3:
        return {"rmse": float("nan"), "r": float("nan"), "r2": float("nan"), "n": int(e.size)}
    residual = e - m
    ss_tot = float(np.sum((m - m.mean()) ** 2))
    r = float(np.corrcoef(e, m)[0, 1]) if np.std(e) > 0 and np.std(m) > 0 else float("nan")
    return {
        "rmse": float(np.sqrt(np.mean(residual**2))),
        "r": r,
        "r2": 1.0 - float(np.sum(residual**2)) / ss_tot if ss_tot > 0 else float("nan"),
        "n": int(e.size),
    }


def _rows(ds: xr.Dataset, var: str, row_var: str, names: tuple[str, ...]) -> NDArray[np.float64] | None:
    rows = [str(v) for v in ds[row_var].values]
    if not all(n in rows for n in names):
        return None
    values = ds[var].values
    return np.asarray(sum(values[..., rows.index(n)] for n in names))  # names is never empty here


def compare_dataset(ds: xr.Dataset, *, stance_end_percent: float | None = None) -> dict[str, Any]:
    """The in-vivo metrics of one ``results.nc`` (see the module docstring).

    Parameters
    ----------
    ds
        The dataset of ``analyse`` (:func:`musclecontrib.results.static_dataset`) with
        its ``measured_force`` variables.
    stance_end_percent
        Foot off, % of the cycle, for the second stance peak; by default the end of the
        ``stance`` frames of the first cycle.

    Returns
    -------
    dict
        ``{"body_weight_n", "failed_frames", "contacts": {medial|lateral|total:
        {"cycle": {rmse_n, rmse_bw, r, r2}, "stance": {...}, "first_peak": {measured_bw,
        estimated_bw, error_bw, measured_percent, estimated_percent, error_percent},
        "second_peak": {...}}}}``.

    Raises
    ------
    ValueError
        The dataset has no measured forces.
    """
    if "measured_force" not in ds:
        raise ValueError(f"{ds.attrs.get('source', 'dataset')}: no measured forces in the results")
    bw = float(ds.attrs["body_weight_n"])
    stance = ds["stance"].values.astype(bool)
    pct = ds["cycle_percent"].values
    if stance_end_percent is None:
        start, end = float(ds["cycle_start_s"].values[0]), float(ds["cycle_end_s"].values[0])
        t = ds["time_s"].values
        inside = (t >= start) & (t <= end)
        loaded_t = t[inside & stance]
        stance_end_percent = 100.0 * (loaded_t.max() - start) / (end - start) if loaded_t.size else 60.0
    status = ds["qp_status"].values.astype(str)
    estimate_frames = ds["joint_force"].values
    failed = int(np.sum(~np.all(np.isfinite(estimate_frames), axis=1)))
    out: dict[str, Any] = {
        "body_weight_n": bw,
        "failed_frames": failed,
        "stance_end_percent": float(stance_end_percent),
        "qp_statuses": sorted(set(status.tolist())),
        "contacts": {},
    }
    for name, rows in CONTACTS.items():
        est = _rows(ds, "joint_force", "force_row", rows)
        meas = _rows(ds, "measured_force", "measured_row", rows)
        est_mean = _rows(ds, "joint_force_mean_bw", "force_row", rows)
        meas_mean = _rows(ds, "measured_force_mean_bw", "measured_row", rows)
        if est is None or meas is None or est_mean is None or meas_mean is None:
            continue
        cycle = curve_metrics(est, meas)
        on = curve_metrics(est[stance], meas[stance])
        entry: dict[str, Any] = {
            "cycle": {"rmse_n": cycle["rmse"], "rmse_bw": cycle["rmse"] / bw, "r": cycle["r"], "r2": cycle["r2"]},
            "stance": {"rmse_n": on["rmse"], "rmse_bw": on["rmse"] / bw, "r": on["r"], "r2": on["r2"]},
            "measured_mean_bw": meas_mean.tolist(),
            "estimated_mean_bw": est_mean.tolist(),
        }
        measured_peaks = stance_peaks(meas_mean, stance_end_percent)
        estimated_peaks = stance_peaks(est_mean, stance_end_percent)
        for key, (mp, mv), (ep, ev) in zip(("first_peak", "second_peak"), measured_peaks, estimated_peaks, strict=True):
            entry[key] = {
                "measured_bw": mv,
                "estimated_bw": ev,
                "error_bw": ev - mv,
                "measured_percent": mp,
                "estimated_percent": ep,
                "error_percent": ep - mp,
            }
        out["contacts"][name] = entry
    out["cycle_percent"] = pct.tolist()
    return out


def _in_group(muscle: str, prefixes: list[str]) -> bool:
    """A muscle belongs to a group when its name starts with one of the group's prefixes."""
    return any(muscle.startswith(prefix) for prefix in prefixes)


def paper_statements(top_contributors: dict[str, Any], table: dict[str, Any]) -> list[dict[str, Any]]:
    """Which of the paper's statements on the main contributors a result meets.

    Parameters
    ----------
    top_contributors
        ``summary.json``'s ``top_contributors``: ``{force: {"peaks": {"positive" |
        "negative": [{"name", "peak", "cycle_percent"}, ...]}}}`` (the ranked lists of
        :func:`musclecontrib.contributions.top_contributors`).
    table
        The statements (``paper_contributors.json``): ``{"groups": {group: [muscle-name
        prefix, ...]}, "statements": [{"force", "sign": "positive" | "negative" | "any",
        "window_percent": [lo, hi], "groups": [group, ...]}, ...]}``.

    Returns
    -------
    list of dict
        One entry per (statement, group), in the table's order: ``force``, ``sign``,
        ``window_percent``, ``group``, ``met`` (bool) and ``by`` (the listed muscles of
        the group whose peak lies in the window: ``[{"name", "side", "peak",
        "cycle_percent"}]``). A force absent from the result meets none of its
        statements (``by`` empty, ``missing`` True).

    Raises
    ------
    ValueError
        A statement names an unknown group or sign.
    """
    groups: dict[str, list[str]] = table["groups"]
    out: list[dict[str, Any]] = []
    for statement in table["statements"]:
        force, sign = str(statement["force"]), str(statement["sign"])
        if sign not in ("positive", "negative", "any"):
            raise ValueError(f"paper statements: {force}: sign {sign!r} is not positive, negative or any")
        sides = ("positive", "negative") if sign == "any" else (sign,)
        lo, hi = (float(v) for v in statement["window_percent"])
        ranked = top_contributors.get(force)
        for group in statement["groups"]:
            if group not in groups:
                raise ValueError(f"paper statements: {force}: unknown group {group!r}; known: {', '.join(groups)}")
            by = (
                []
                if ranked is None
                else [
                    {
                        "name": entry["name"],
                        "side": side,
                        "peak": float(entry["peak"]),
                        "cycle_percent": float(entry["cycle_percent"]),
                    }
                    for side in sides
                    for entry in ranked["peaks"][side]
                    if _in_group(str(entry["name"]), groups[group]) and lo <= float(entry["cycle_percent"]) <= hi
                ]
            )
            out.append(
                {
                    "force": force,
                    "sign": sign,
                    "window_percent": [lo, hi],
                    "group": group,
                    "met": bool(by),
                    "by": by,
                    "missing": ranked is None,
                }
            )
    return out


# ----------------------------------------------------------------- across trials
def summary_stats(values: list[float]) -> dict[str, Any]:
    """``{"mean", "sd", "n"}`` of ``values`` (sample SD, ddof 1; 0 for one value),
    rounded to 4 decimals, as ``group_summary.json`` reports statistics."""
    n = len(values)
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return {"mean": round(mean, 4), "sd": round(sd, 4), "n": n}


def _leaves(value: Any, prefix: tuple[str, ...] = ()) -> dict[tuple[str, ...], float]:
    """The finite numbers of a nested dict, by key path (booleans and None left out)."""
    if isinstance(value, Mapping):
        out: dict[tuple[str, ...], float] = {}
        for key, item in value.items():
            out.update(_leaves(item, (*prefix, str(key))))
        return out
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return {prefix: float(value)}
    return {}


def _nest(flat: Mapping[tuple[str, ...], Any]) -> dict[str, Any]:
    """``{("a", "b"): x}`` → ``{"a": {"b": x}}`` (paths in the order given)."""
    out: dict[str, Any] = {}
    for path, value in flat.items():
        node = out
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = value
    return out


def estimated_peak_values(summary: Mapping[str, Any], name: str) -> dict[tuple[str, ...], float]:
    """The estimated peaks of force ``name`` in one ``summary.json``: the numbers of
    ``peaks_bw[name]``, then those of ``stance_peaks[name]`` not already there, by key
    path (e.g. ``("value",)``, ``("first_peak", "value_bw")``). Read generically, so
    that any peak layout pairs with ``measured_peaks_bw``'s where the paths agree."""
    values = _leaves((summary.get("peaks_bw") or {}).get(name) or {})
    for path, value in _leaves((summary.get("stance_peaks") or {}).get(name) or {}).items():
        values.setdefault(path, value)
    return values


def pool_measured_peaks(summaries: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The measured in-vivo peaks of several trials, pooled, and against the estimates.

    Parameters
    ----------
    summaries
        ``{trial name: summary.json content}``; the trials whose summary carries
        ``measured_peaks_bw`` (:func:`musclecontrib.results.measured_peaks_bw`) count.

    Returns
    -------
    dict
        ``{}`` when no trial carries measured forces; else ``{"measured_trials": [names],
        "measured_peaks_bw": {force: {path…: {mean, sd, n}}}, "measured_vs_estimated":
        {force: {path…: {"measured": {mean, sd, n}, "estimated": {...},
        "estimated_minus_measured": {...}}}}}``. ``measured_peaks_bw`` has the nesting of
        each trial's (``value`` BW, ``percent`` % of the cycle, ``first_peak`` →
        ``value_bw``, ``percent`` …); ``measured_vs_estimated`` pairs, trial by trial,
        each measured number with the estimated one at the same key path
        (:func:`estimated_peak_values`), over the trials that have both, so that its
        three statistics describe the same trials (BW for values, % of the cycle for
        timings; SD is the sample SD, 0 for one trial).
    """
    measured: dict[str, dict[tuple[str, ...], list[float]]] = {}
    paired: dict[str, dict[tuple[str, ...], tuple[list[float], list[float]]]] = {}
    names = []
    for trial, data in summaries.items():
        peaks = data.get("measured_peaks_bw") or {}
        if not peaks:
            continue
        names.append(trial)
        for force, entry in peaks.items():
            estimated = estimated_peak_values(data, force)
            for path, value in _leaves(entry).items():
                measured.setdefault(force, {}).setdefault(path, []).append(value)
                if path in estimated:
                    m, e = paired.setdefault(force, {}).setdefault(path, ([], []))
                    m.append(value)
                    e.append(estimated[path])
    if not names:
        return {}
    return {
        "measured_trials": sorted(names),
        "measured_peaks_bw": {
            force: _nest({path: summary_stats(values) for path, values in entry.items()})
            for force, entry in measured.items()
        },
        "measured_vs_estimated": {
            force: _nest(
                {
                    path: {
                        "measured": summary_stats(m),
                        "estimated": summary_stats(e),
                        "estimated_minus_measured": summary_stats([b - a for a, b in zip(m, e, strict=True)]),
                    }
                    for path, (m, e) in entry.items()
                }
            )
            for force, entry in paired.items()
        },
    }
