"""Forces measured in vivo against the estimates, in the HTML reports.

A trial whose file carries forces measured by an instrumented knee prosthesis (the
Grand Challenge trials) has them in ``results.nc`` (``measured_force``,
``measured_force_mean_bw``) and their peaks in ``summary.json``
(``measured_peaks_bw``). This module draws them beside the estimated tibiofemoral
contact forces and tabulates the comparison:

- one trial (:func:`section_measured`): the measured and estimated mean cycles of the
  medial, lateral and total contact, the curve metrics of
  :func:`musclecontrib.validation.compare_dataset` (RMSE over the cycle and over stance,
  Pearson r, R², the two stance peaks and their errors) and the peaks of
  ``summary.json`` paired by name (:func:`musclecontrib.validation.estimated_peak_values`);
- a batch (:func:`section_group_measured`): across the trials that carry measured
  forces, the mean ± SD of their measured and estimated mean cycles, the pooled peaks
  of ``group_summary.json`` (``measured_vs_estimated``) and the mean ± SD of the curve
  metrics.

Nothing here feeds the model: the measured forces only judge it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.report.html_parts import (
    ReportError,
    _e,
    _finite,
    _fit,
    _img,
    _label,
    _new_figure,
    _num,
    _png,
    _td,
)
from musclecontrib.validation import CONTACTS, compare_dataset, estimated_peak_values, summary_stats

__all__ = ["section_group_measured", "section_measured", "trial_comparison"]

#: Colours of the two curves (measured: black, as a reference; estimated: blue).
_MEASURED_COLOUR = "black"
_ESTIMATED_COLOUR = "#1f5fbf"

#: Curve metrics tabulated: (part of compare_dataset's entry, key, column title, format).
_METRICS: tuple[tuple[str, str, str, str], ...] = (
    ("cycle", "rmse_bw", "RMSE cycle (BW)", ".3f"),
    ("stance", "rmse_bw", "RMSE stance (BW)", ".3f"),
    ("cycle", "r", "r cycle", ".2f"),
    ("cycle", "r2", "R² cycle", ".2f"),
)


def trial_comparison(nc_path: Path) -> dict[str, Any] | None:
    """:func:`musclecontrib.validation.compare_dataset` of one ``results.nc``, or None
    when the file has no measured forces.

    Raises
    ------
    ReportError
        The file cannot be read.
    """
    import xarray as xr

    try:
        opened = xr.open_dataset(nc_path, engine="h5netcdf")
    except (OSError, ValueError) as exc:
        raise ReportError(f"{nc_path}: cannot read the results ({exc})") from exc
    with opened as ds:
        if "measured_force" not in ds:
            return None
        try:
            return compare_dataset(ds.load())
        except KeyError as exc:
            raise ReportError(f"{nc_path}: missing variable {exc} (not a musclecontrib results file)") from exc


def _path_label(path: Sequence[str]) -> str:
    return " → ".join(_label(p) for p in path)


def _paths(tree: Mapping[str, Any], prefix: tuple[str, ...], is_leaf: Any) -> list[tuple[tuple[str, ...], Any]]:
    out: list[tuple[tuple[str, ...], Any]] = []
    for key, value in tree.items():
        if is_leaf(value):
            out.append(((*prefix, str(key)), value))
        elif isinstance(value, Mapping):
            out += _paths(value, (*prefix, str(key)), is_leaf)
    return out


def _mean_sd(stats: Mapping[str, Any] | None, fmt: str) -> str:
    if not stats or not _finite(stats.get("mean")):
        return "–"
    return f"{_num(stats['mean'], fmt)} ± {_num(stats.get('sd'), fmt.lstrip('+'))}"


def _by_peak(tree: Mapping[str, Any], is_leaf: Any) -> list[tuple[tuple[str, ...], str, Any, Any]]:
    """The leaves of one force's peaks, one row per peak: ``(peak path, value key,
    value, timing)``: a peak is a dict of leaves; its ``percent`` leaf is the timing
    (% of the cycle) of each of its other leaves (the values)."""
    parents: dict[tuple[str, ...], dict[str, Any]] = {}
    for path, leaf in _paths(tree, (), is_leaf):
        parents.setdefault(path[:-1], {})[path[-1]] = leaf
    rows = []
    for parent, leaves in parents.items():
        timing = leaves.get("percent")
        values = [(k, v) for k, v in leaves.items() if k != "percent"] or [("percent", None)]
        rows += [(parent, key, value, timing) for key, value in values]
    return rows


def _peak_name(parent: Sequence[str], key: str) -> str:
    name = _path_label(parent) if parent else "over the cycle"
    return name if key in ("value", "value_bw", "percent") else f"{name} ({_label(key)})"


def peaks_table(summary: Mapping[str, Any]) -> str:
    """One trial's measured peaks (``measured_peaks_bw``) against the estimated ones
    of the same name and key path (:func:`estimated_peak_values`): measured, estimated,
    estimated − measured, each value (BW) with its timing (% of the cycle). Read
    generically: any peak layout of ``summary.json`` (a peak is a dict of numbers whose
    ``percent`` is the timing)."""
    rows = []
    for force, entry in (summary.get("measured_peaks_bw") or {}).items():
        estimated = estimated_peak_values(summary, force)
        for parent, key, value, timing in _by_peak(entry, _finite):
            e_value = estimated.get((*parent, key)) if value is not None else None
            e_timing = estimated.get((*parent, "percent"))
            rows.append(
                f"<tr><td>{_e(_label(force))}</td><td>{_e(_peak_name(parent, key))}</td>"
                f"{_td(value, '.3f')}{_td(timing, '.0f')}{_td(e_value, '.3f')}{_td(e_timing, '.0f')}"
                f"{_td(None if e_value is None or value is None else e_value - value, '+.3f')}"
                f"{_td(None if e_timing is None or timing is None else e_timing - timing, '+.0f')}</tr>"
            )
    if not rows:
        return ""
    return (
        '<table class="measured-peaks"><tr><th>force</th><th>peak</th><th>measured (BW)</th><th>at (%)</th>'
        "<th>estimated (BW)</th><th>at (%)</th><th>error (BW)</th><th>error (% cycle)</th></tr>"
        f'{"".join(rows)}</table><p class="sub">A dash: summary.json has no estimated peak of that name.</p>'
    )


def _curves_figure(
    percent: np.ndarray,
    curves: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    foot_off: float | None,
    title: str,
) -> bytes:
    """One panel per contact: measured and estimated curves (mean, and ± SD band where
    the SD is not zero), BW against % of the cycle."""
    fig = _new_figure(9.0, 3.0)
    axes = fig.subplots(1, len(curves), squeeze=False).ravel()
    for ax, (name, (m_mean, m_sd, e_mean, e_sd)) in zip(axes, curves.items(), strict=True):
        for mean, sd, colour, label in (
            (m_mean, m_sd, _MEASURED_COLOUR, "measured"),
            (e_mean, e_sd, _ESTIMATED_COLOUR, "estimated"),
        ):
            ax.plot(percent, mean, color=colour, lw=1.5, label=label)
            if np.any(np.nan_to_num(sd) > 0):
                ax.fill_between(percent, mean - sd, mean + sd, color=colour, alpha=0.15, lw=0)
        if foot_off is not None:
            ax.axvline(foot_off, color="0.5", lw=0.8, ls=":")
        ax.set_xlim(0.0, 100.0)
        ax.set_title(f"{name} tibiofemoral contact", fontsize=8)
        ax.set_xlabel("% of cycle", fontsize=7)
        ax.set_ylabel("BW", fontsize=7)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, frameon=False)
    _fit(fig, top_in=0.55)
    fig.suptitle(title, fontsize=9)
    return _png(fig)


def _metrics_rows(per_contact: Mapping[str, Mapping[str, Any]]) -> str:
    rows = []
    for name, entry in per_contact.items():
        cells = "".join(_td((entry.get(part) or {}).get(key), fmt) for part, key, _, fmt in _METRICS)
        for peak in ("first_peak", "second_peak"):
            p = entry.get(peak) or {}
            cells += (
                _td(p.get("measured_bw"), ".3f") + _td(p.get("estimated_bw"), ".3f") + _td(p.get("error_bw"), "+.3f")
            )
        rows.append(f"<tr><td>{_e(name)}</td>{cells}</tr>")
    return "".join(rows)


_METRICS_HEAD = (
    "<tr><th>contact</th>"
    + "".join(f"<th>{_e(title)}</th>" for _, _, title, _ in _METRICS)
    + "<th>1st peak measured (BW)</th><th>estimated</th><th>error</th>"
    + "<th>2nd peak measured (BW)</th><th>estimated</th><th>error</th></tr>"
)


def section_measured(out_dir: Path, summary: Mapping[str, Any], foot_off: float | None = None) -> str:
    """The report section on the forces measured in vivo of one analysis ("" when the
    trial has none): figure and curve metrics from ``results.nc`` (when present), the
    peaks of ``summary.json``."""
    nc = Path(out_dir) / "results.nc"
    comparison = trial_comparison(nc) if nc.is_file() else None
    peaks = peaks_table(summary)
    if comparison is None and not peaks:
        return ""
    parts = [
        '<h2 id="measured">Measured in vivo against estimated</h2>',
        '<p class="sub">Tibiofemoral contact forces measured by the instrumented prosthesis (never used by the '
        "model) beside the estimates; error = estimated − measured. Stance peaks: the largest value before 30 % "
        "of the cycle and between 30 % and foot off.</p>",
    ]
    if comparison is not None and comparison["contacts"]:
        percent = np.asarray(comparison["cycle_percent"], dtype=float)
        zero = np.zeros_like(percent)
        curves = {
            name: (
                np.asarray(c["measured_mean_bw"], dtype=float),
                zero,
                np.asarray(c["estimated_mean_bw"], dtype=float),
                zero,
            )
            for name, c in comparison["contacts"].items()
        }
        png = _curves_figure(
            percent, curves, foot_off, "Tibiofemoral contact: measured in vivo and estimated (mean cycle)"
        )
        parts.append(
            _img(
                png,
                "measured against estimated",
                "Mean cycle of the measured (black) and estimated (blue) contact forces, BW; dotted line: foot off.",
            )
        )
        failed = comparison.get("failed_frames") or 0
        parts.append(
            f'<table id="measured-metrics">{_METRICS_HEAD}{_metrics_rows(comparison["contacts"])}</table>'
            + (
                f'<p class="sub">{_e(failed)} frame(s) whose optimisation failed are left out of the metrics.</p>'
                if failed
                else ""
            )
        )
    if peaks:
        parts.append("<h3>Peaks of the mean cycle (summary.json)</h3>" + peaks)
    return "".join(parts)


# ------------------------------------------------------------------------ batches
def _sign_format(part: str) -> str:
    """The format flag that shows the sign of a difference (estimated minus measured)."""
    return "+" if part == "estimated_minus_measured" else ""


def group_peaks_table(comparison: Mapping[str, Any]) -> str:
    """``group_summary.json``'s ``measured_vs_estimated`` as a table: per force and
    peak (any key path; a peak's ``percent`` is its timing), measured, estimated and
    estimated − measured, mean ± SD, with the number of trials paired. Read
    generically, whatever peaks ``summary.json`` carries (kept apart so that it can
    follow a new peak layout)."""
    rows = []
    for force, tree in comparison.items():
        for parent, key, stats, timing in _by_peak(
            tree, lambda v: isinstance(v, Mapping) and "estimated_minus_measured" in v
        ):
            stats, timing = stats or {}, timing or {}
            cells = "".join(
                f'<td class="num">{_mean_sd(source.get(part), _sign_format(part) + fmt)}</td>'
                for part in ("measured", "estimated", "estimated_minus_measured")
                for source, fmt in ((stats, ".3f"), (timing, ".0f"))
            )
            n = (stats.get("measured") or timing.get("measured") or {}).get("n")
            rows.append(
                f"<tr><td>{_e(_label(force))}</td><td>{_e(_peak_name(parent, key))}</td>{cells}{_td(n, 'd')}</tr>"
            )
    if not rows:
        return ""
    return (
        '<table id="group-measured-peaks"><tr><th>force</th><th>peak</th><th>measured (BW)</th><th>at (%)</th>'
        "<th>estimated (BW)</th><th>at (%)</th><th>error (BW)</th><th>error (% cycle)</th><th>trials</th></tr>"
        f"{''.join(rows)}</table>"
    )


def _sample_sd(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sample SD (ddof 1) over the trials (axis 0), ignoring NaN; zeros for a single trial."""
    return np.nanstd(a, axis=0, ddof=1) if a.shape[0] > 1 else np.zeros(a.shape[1])


def section_group_measured(folders: Mapping[str, Path], group: Mapping[str, Any], foot_off: float | None = None) -> str:
    """The group report's section on the forces measured in vivo ("" when no trial of
    the batch carries them).

    Parameters
    ----------
    folders
        ``{trial name: trial folder}`` of the batch's analysed trials.
    group
        ``group_summary.json``'s content (``measured_vs_estimated``).
    foot_off
        Mean foot off, % of the cycle (a dotted line), or None.
    """
    compared: dict[str, dict[str, Any]] = {}
    for name, folder in folders.items():
        nc = Path(folder) / "results.nc"
        result = trial_comparison(nc) if nc.is_file() else None
        if result is not None and result["contacts"]:
            compared[name] = result
    peaks = group_peaks_table(group.get("measured_vs_estimated") or {})
    if not compared and not peaks:
        return ""
    parts = [
        '<h2 id="measured">Measured in vivo against estimated</h2>',
        f'<p class="sub">{len(compared) or len(group.get("measured_trials") or [])} trial(s) carry tibiofemoral '
        "contact forces measured by the instrumented prosthesis (never used by the model). Mean ± SD across the "
        "trials of each trial's mean cycle and peaks; error = estimated − measured, paired trial by trial.</p>",
    ]
    if compared:
        first = next(iter(compared.values()))
        percent = np.asarray(first["cycle_percent"], dtype=float)
        curves = {}
        for contact in CONTACTS:
            rows = [
                c["contacts"][contact]
                for c in compared.values()
                if contact in c["contacts"] and len(c["contacts"][contact]["measured_mean_bw"]) == percent.size
            ]
            if not rows:
                continue
            m = np.array([r["measured_mean_bw"] for r in rows], dtype=float)
            e = np.array([r["estimated_mean_bw"] for r in rows], dtype=float)
            curves[contact] = (np.nanmean(m, axis=0), _sample_sd(m), np.nanmean(e, axis=0), _sample_sd(e))
        png = _curves_figure(
            percent,
            curves,
            foot_off,
            f"Tibiofemoral contact: measured in vivo and estimated, mean ± SD over {len(compared)} trial(s)",
        )
        parts.append(
            _img(
                png,
                "group measured against estimated",
                "Mean ± SD across trials of each trial's mean cycle: measured (black) and estimated (blue), "
                "BW; dotted line: mean foot off.",
            )
        )
    if peaks:
        parts.append("<h3>Peaks (group_summary.json → measured_vs_estimated)</h3>" + peaks)
    if compared:
        parts.append("<h3>Curve metrics across trials (mean ± SD)</h3>" + _group_metrics_table(compared))
    return "".join(parts)


def _group_metrics_table(compared: Mapping[str, Mapping[str, Any]]) -> str:
    rows = []
    for contact in CONTACTS:
        entries = [c["contacts"][contact] for c in compared.values() if contact in c["contacts"]]
        if not entries:
            continue
        cells = []
        for part, key, _, fmt in _METRICS:
            values = [float(e[part][key]) for e in entries if _finite((e.get(part) or {}).get(key))]
            cells.append(f'<td class="num">{_mean_sd(summary_stats(values) if values else None, fmt)}</td>')
        rows.append(f"<tr><td>{_e(contact)}</td>{''.join(cells)}{_td(len(entries), 'd')}</tr>")
    head = "".join(f"<th>{_e(title)}</th>" for _, _, title, _ in _METRICS)
    return f'<table id="group-measured-metrics"><tr><th>contact</th>{head}<th>trials</th></tr>{"".join(rows)}</table>'
