"""The group report of a batch folder (``musclecontrib batch --out DIR``).

:func:`render_group_report` reads ``DIR/group_summary.json`` (required),
``DIR/group_results.nc`` (the mean cycles pooled over all the cycles of all the trials,
:func:`musclecontrib.results.group_dataset`), ``DIR/batch.json`` (failed trials) and
each trial folder's ``summary.json`` and ``results.nc``, and writes one self-contained
HTML page (figures embedded as PNG data URIs; links to the trials' own reports):

- the trials: source, limb, mass, cycles, whether it carries forces measured in vivo,
  a link to its ``report.html``; the failed trials with their error;
- measured in vivo against estimated, where trials carry measured forces
  (:func:`musclecontrib.report.measured.section_group_measured`): mean ± SD curves, the
  pooled peaks and estimated − measured of ``group_summary.json``, curve metrics;
- the peaks, mean ± SD across trials (:func:`section_group_peaks`, which reads
  whatever peak dictionary ``group_summary.json`` carries);
- per figure group of the paper, the mean ± SD curves of each joint force over the
  pooled cycles, and each force's top contributors ranked on the group mean
  (``top_contributors_of_group_mean``: each contributor's peak and its timing; in how
  many trials' own top lists it is) with the largest shares at the peak of the group
  mean force (from ``group_results.nc``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.io.writers import write_atomic
from musclecontrib.report.html_parts import ReportError, _e, _finite, _img, _label, _num, _page, _td

__all__ = ["render_group_report", "section_group_peaks", "write_group_report"]

#: Shares listed at the peak of each group-mean force.
_SHARES_AT_PEAK = 4


def _read_json(path: Path, what: str) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ReportError(f"{path}: not a readable {what} ({exc})") from exc


def _mean_sd(stats: Any, fmt: str) -> str:
    if not isinstance(stats, Mapping) or not _finite(stats.get("mean")):
        return "–"
    return f"{_num(stats['mean'], fmt)} ± {_num(stats.get('sd'), fmt.lstrip('+'))}"


def _is_stats(value: Any) -> bool:
    return isinstance(value, Mapping) and "mean" in value and "n" in value


def _stat_leaves(
    tree: Mapping[str, Any], prefix: tuple[str, ...] = ()
) -> list[tuple[tuple[str, ...], Mapping[str, Any]]]:
    out: list[tuple[tuple[str, ...], Mapping[str, Any]]] = []
    for key, value in tree.items():
        if _is_stats(value):
            out.append(((*prefix, str(key)), value))
        elif isinstance(value, Mapping):
            out += _stat_leaves(value, (*prefix, str(key)))
    return out


def _peaks_table(peaks: Mapping[str, Any], table_id: str) -> str:
    """One row per peak key; one column per statistic path found under the keys
    (``value``, ``percent``, ``first_peak → value_bw`` …), mean ± SD (n)."""
    leaves = {key: dict(_stat_leaves(entry)) for key, entry in peaks.items() if isinstance(entry, Mapping)}
    columns: list[tuple[str, ...]] = []
    for entry in leaves.values():
        columns += [path for path in entry if path not in columns]
    if not columns:
        return ""
    head = "".join(
        f"<th>{_e(' → '.join(_label(p) for p in path))}{' (%)' if path[-1] == 'percent' else ''}</th>"
        for path in columns
    )
    rows = []
    for key, entry in leaves.items():
        cells = "".join(
            f'<td class="num">{_mean_sd(entry.get(path), ".0f" if path[-1] == "percent" else "+.3f")}</td>'
            for path in columns
        )
        n = max((int(s.get("n", 0)) for s in entry.values()), default=0)
        rows.append(f"<tr><td>{_e(_label(key))}</td>{cells}{_td(n, 'd')}</tr>")
    return f'<table id="{_e(table_id)}"><tr><th>peak</th>{head}<th>trials</th></tr>{"".join(rows)}</table>'


def section_group_peaks(group: Mapping[str, Any]) -> str:
    """The peaks of ``group_summary.json`` (``peaks_bw``, and per limb under
    ``by_side``), mean ± SD across trials. Read generically: any peak key, any nesting
    of ``{mean, sd, n}`` statistics under it (BW for values, % of the cycle for
    ``percent``), so that a new peak layout of ``summary.json`` shows as it is."""
    out = [
        '<h2 id="peaks">Peaks across trials (mean ± SD)</h2>',
        '<p class="sub">Each trial\'s peaks of its mean cycle (summary.json → peaks_bw), pooled: mean ± SD '
        "across trials (sample SD), BW and % of the cycle.</p>",
    ]
    table = _peaks_table(group.get("peaks_bw") or {}, "group-peaks")
    out.append(table or "<p>No peaks in group_summary.json.</p>")
    for side, entry in (group.get("by_side") or {}).items():
        side_table = _peaks_table((entry or {}).get("peaks_bw") or {}, f"group-peaks-{side}")
        if side_table:
            out.append(f"<h3>{_e(side)} limb ({_e(len(entry.get('trials') or []))} analyses)</h3>{side_table}")
    return "".join(out)


def _section_trials(
    out_dir: Path,
    members: Mapping[str, Path],
    summaries: Mapping[str, Mapping[str, Any]],
    failed: Mapping[str, str],
    reports: Mapping[str, str],
) -> str:
    rows = []
    for name in members:
        data = summaries.get(name) or {}
        subject = data.get("subject") or {}
        link = f'<a href="{_e(reports[name])}">report</a>' if name in reports else "–"
        rows.append(
            f"<tr><td>{_e(name)}</td><td>{_e(data.get('source', '–'))}</td><td>{_e(subject.get('side', '–'))}</td>"
            f"{_td(subject.get('mass_kg'), '.1f')}{_td(len(data.get('cycles') or []), 'd')}"
            f"<td>{'yes' if data.get('measured_peaks_bw') else 'no'}</td><td>{link}</td></tr>"
        )
    out = (
        f'<h2 id="trials">Trials</h2><p class="sub">{len(members)} analysed, {len(failed)} failed.</p>'
        '<table id="group-trials"><tr><th>folder</th><th>source</th><th>limb</th><th>mass (kg)</th><th>cycles</th>'
        f"<th>measured forces</th><th>own report</th></tr>{''.join(rows)}</table>"
    )
    if failed:
        out += (
            '<h3>Failed trials</h3><table id="group-failed"><tr><th>folder</th><th>error</th></tr>'
            + "".join(f"<tr><td>{_e(n)}</td><td>{_e(err)}</td></tr>" for n, err in failed.items())
            + "</table>"
        )
    return out


def _shares_at_peak(ds: Any, force: str) -> str:
    """The largest contributions to the group mean of ``force`` at its peak."""
    if ds is None or "target_mean_bw" not in ds or force not in [str(t) for t in ds["target"].values]:
        return "–"
    total = np.asarray(ds["target_mean_bw"].sel(target=force).values, dtype=float)
    if not np.isfinite(total).any():
        return "–"
    k = int(np.nanargmax(np.abs(total)))
    shares = ds["contribution_mean_bw"].sel(target=force).isel(cycle_percent=k)
    names = [str(n) for n in shares["contributor"].values]
    kinds = (
        [str(v) for v in ds["contributor_kind"].values] if "contributor_kind" in ds.coords else ["muscle"] * len(names)
    )
    values = np.asarray(shares.values, dtype=float)
    order = [i for i in np.argsort(-np.abs(np.nan_to_num(values))) if kinds[i] in ("muscle", "gravity")][
        :_SHARES_AT_PEAK
    ]
    pct = float(ds["cycle_percent"].values[k])
    items = "".join(
        f'<li class="{"pos" if values[i] >= 0 else "neg"}">{_e(_label(names[i]))} {_num(float(values[i]), "+.2f")}</li>'
        for i in order
    )
    return f'{_num(float(total[k]), "+.2f")} BW at {_num(pct, ".0f")} %:<ol class="contrib">{items}</ol>'


def _ranked_list(entry: Mapping[str, Any], side: str, counts: Mapping[str, int], n_trials: int) -> str:
    peaks = {str(p.get("name")): p for p in (entry.get("peaks") or {}).get(side) or [] if isinstance(p, Mapping)}
    items = []
    for name in entry.get(side) or []:
        p = peaks.get(str(name)) or {}
        count = counts.get(str(name), 0)
        items.append(
            f'<li class="{"pos" if side == "positive" else "neg"}">{_e(_label(name))} '
            f"({_num(p.get('peak'), '+.2f')} at {_num(p.get('cycle_percent'), '.0f')} %; "
            f"in {_e(count)}/{_e(n_trials)} trials)</li>"
        )
    return f'<ol class="contrib">{"".join(items)}</ol>' if items else "<em>none</em>"


def _contributors_table(forces: list[str], group: Mapping[str, Any], ds: Any) -> str:
    ranked = group.get("top_contributors_of_group_mean") or {}
    counts = group.get("top_contributors") or {}
    n = int(group.get("n_trials") or 0)
    rows = []
    for force in forces:
        entry = ranked.get(force) or {}
        c = counts.get(force) or {}
        rows.append(
            f'<tr id="group-contrib-{_e(force)}"><td>{_e(_label(force))}</td>'
            f"<td>{_ranked_list(entry, 'positive', c.get('positive') or {}, n)}</td>"
            f"<td>{_ranked_list(entry, 'negative', c.get('negative') or {}, n)}</td>"
            f"<td>{_shares_at_peak(ds, force)}</td></tr>"
        )
    return (
        '<table class="contributors"><tr><th>force</th><th>positive contributors (peak BW, % cycle; trials listing it)'
        "</th><th>negative contributors</th><th>largest shares at the group mean's peak (BW)</th></tr>"
        f"{''.join(rows)}</table>"
    )


def _section_forces(out_dir: Path, group: Mapping[str, Any], foot_off: float | None) -> str:
    import xarray as xr

    from musclecontrib.report.figures import FIGURE_GROUPS
    from musclecontrib.report.html import _dataset_figures

    nc = out_dir / "group_results.nc"
    info = group.get("group_results") or {}
    parts = ['<h2 id="forces">Forces and their contributors (group mean)</h2>']
    pngs: dict[str, bytes] = {}
    captions: dict[str, str] = {}
    ds = None
    if nc.is_file():
        cycles = f"mean ± SD over {info.get('n_cycles', '?')} cycles of {info.get('n_trials', '?')} trials"
        joint_groups = {k: v for k, v in FIGURE_GROUPS.items() if k != "ground_reaction"}
        pngs, captions = _dataset_figures(nc, joint_groups, False, foot_off, cycles)
        try:
            ds = xr.open_dataset(nc, engine="h5netcdf").load()
        except (OSError, ValueError) as exc:
            raise ReportError(f"{nc}: cannot read the group results ({exc})") from exc
        parts.append(
            f'<p class="sub">Curves: {_e(cycles)} (group_results.nc, every cycle of every trial pooled). '
            "Contributors ranked on the group mean cycle (METHOD.md §8).</p>"
        )
    else:
        skipped = group.get("group_results_skipped") or {}
        parts.append(
            "<p>No group_results.nc (no trial's results could be pooled"
            + (f": {_e('; '.join(f'{k}: {v}' for k, v in skipped.items()))}" if skipped else "")
            + ").</p>"
        )
    ranked = group.get("top_contributors_of_group_mean") or {}
    shown: set[str] = set()
    for key, (heading, names) in FIGURE_GROUPS.items():
        listed = [n for n in names if n in ranked]
        if not listed and key not in pngs:
            continue
        parts.append(f'<h3 id="group-{_e(key)}">{_e(heading)}</h3>')
        if key in pngs:
            parts.append(_img(pngs[key], key, captions.get(key, heading)))
        if listed:
            parts.append(_contributors_table(listed, group, ds))
        shown.update(listed)
    others = [n for n in ranked if n not in shown]
    if others:
        parts.append('<h3 id="group-other">Other forces</h3>' + _contributors_table(others, group, ds))
    if "muscles" in pngs:
        parts.append("<h3>Muscle forces</h3>" + _img(pngs["muscles"], "muscles", captions.get("muscles", "")))
    if ds is not None:
        ds.close()
    return "".join(parts)


def render_group_report(
    out_dir: Path,
    members: Mapping[str, Path],
    failed: Mapping[str, str] | None = None,
    reports: Mapping[str, str] | None = None,
) -> str:
    """The HTML text of the group report of a batch folder.

    Parameters
    ----------
    out_dir
        The batch's output folder (``group_summary.json``, ``group_results.nc``).
    members
        ``{name: trial folder}`` of its analysed trials
        (:func:`musclecontrib.folders.describe_folder`).
    failed
        ``{name: error}`` of its failed trials.
    reports
        ``{name: link}`` of the trials' own reports (URLs relative to the report),
        linked from the trial table.

    Raises
    ------
    ReportError
        ``group_summary.json`` is missing or unreadable, or a ``results.nc`` is.
    """
    from musclecontrib.report.measured import section_group_measured

    out_dir = Path(out_dir)
    path = out_dir / "group_summary.json"
    if not path.is_file():
        raise ReportError(f"{path}: no group_summary.json (run musclecontrib batch PATTERN --out {out_dir} first)")
    group = _read_json(path, "group_summary.json")
    summaries = {
        name: _read_json(folder / "summary.json", "summary.json")
        for name, folder in members.items()
        if (folder / "summary.json").is_file()
    }
    offs = [
        c.get("foot_off_percent")
        for data in summaries.values()
        for c in data.get("cycles") or []
        if _finite(c.get("foot_off_percent"))
    ]
    foot_off = float(np.mean(offs)) if offs else None
    body = "".join(
        [
            _section_trials(out_dir, members, summaries, failed or {}, reports or {}),
            section_group_measured(members, group, foot_off),
            section_group_peaks(group),
            _section_forces(out_dir, group, foot_off),
        ]
    )
    synthetic = any(bool(d.get("synthetic")) for d in summaries.values())
    banner = ""
    if synthetic:
        from musclecontrib.report.html import SYNTHETIC_BANNER

        banner = SYNTHETIC_BANNER
    return _page(
        f"musclecontrib group report — {out_dir.name} ({len(members)} analyses)",
        body,
        banner=banner,
        footer=f"Generated by musclecontrib from {_e(out_dir)}.",
    )


def write_group_report(
    out_dir: Path,
    members: Mapping[str, Path],
    failed: Mapping[str, str] | None = None,
    reports: Mapping[str, str] | None = None,
    *,
    path: Path | None = None,
) -> Path:
    """Write :func:`render_group_report` to ``path`` (default ``out_dir/report.html``),
    atomically; returns the path."""
    from musclecontrib.report.html import REPORT_NAME

    out_dir = Path(out_dir)
    target = Path(path) if path is not None else out_dir / REPORT_NAME
    text = render_group_report(out_dir, members, failed, reports)
    return write_atomic(target, lambda tmp: tmp.write_text(text, encoding="utf-8"))
