"""One self-contained HTML report of an ``analyse`` output directory.

:func:`write_report` reads ``DIR/summary.json`` (required), ``DIR/figures/*.png`` (the
paper-style figures of ``analyse --figures``, when present) and ``DIR/results.nc``
(only when there are no figures: the mean-cycle joint forces and muscle forces are then
drawn from it with matplotlib's Agg canvas, without pyplot). It writes one HTML file
with inline CSS and every figure embedded as a base64 PNG data URI: no external
resource, no JavaScript; it opens offline and can be mailed as one file.

Sections: trial and subject, a "SYNTHETIC DATA" banner when the summary says so,
kinematics quality, solver health, peaks (BW, % of the cycle: stance, swing and
whole-cycle), the forces measured in vivo against the estimates when the trial carries
them (:mod:`musclecontrib.report.measured`), each force with its top positive and
negative contributors (``top_contributors``: each contributor's own extreme over the
cycle) beside the figure of its group, every force's stance and swing peaks with the
shares of its contributors at each (``stance_peaks``), EMG concordance, closure errors
and the settings (pretty JSON).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.io.writers import write_atomic
from musclecontrib.report.html_parts import (
    PNG_SIGNATURE,
    ReportError,
    _e,
    _finite,
    _fit,
    _frames_text,
    _img,
    _label,
    _mark,
    _new_figure,
    _num,
    _page,
    _png,
    _rows,
    _shade,
    _status,
    _td,
)

__all__ = ["ReportError", "REPORT_NAME", "SYNTHETIC_BANNER", "render_report", "report_sections", "write_report"]

#: Default file name of the report inside the output directory.
REPORT_NAME = "report.html"


#: At most this many muscles (largest peaks) in the muscle-force figure drawn from results.nc.
_MAX_MUSCLE_PANELS = 20

#: Forces of ``top_contributors`` shown outside the paper's figure groups.
_OTHER_GROUP = "other"


def _read_summary(out_dir: Path) -> dict[str, Any]:
    path = out_dir / "summary.json"
    if not path.is_file():
        raise ReportError(f"{path}: no summary.json (run `musclecontrib analyse --out {out_dir}` first)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReportError(f"{path}: not a readable summary.json ({exc})") from exc
    if not isinstance(data, dict):
        raise ReportError(f"{path}: not a summary (top level is {type(data).__name__}, expected an object)")
    return data


def _read_figures(out_dir: Path) -> dict[str, bytes]:
    """``DIR/figures/*.png`` by stem, each checked to be a PNG."""
    folder = out_dir / "figures"
    figures: dict[str, bytes] = {}
    if not folder.is_dir():
        return figures
    for path in sorted(folder.glob("*.png")):
        png = path.read_bytes()
        if not png.startswith(PNG_SIGNATURE):
            raise ReportError(f"{path}: not a PNG file (bad signature)")
        figures[path.stem] = png
    return figures


def _dataset_figures(
    nc_path: Path,
    groups: Mapping[str, tuple[str, tuple[str, ...]]],
    synthetic: bool,
    foot_off: float | None,
    cycles: str | None = None,
) -> tuple[dict[str, bytes], dict[str, str]]:
    """Mean-cycle (± SD) joint forces per figure group and muscle forces, from
    ``results.nc`` (BW against % of the cycle): PNG bytes and captions by group key.
    ``cycles`` says what the mean and SD are over (default: the file's cycles); the
    group report passes the pooled cycles of ``group_results.nc``."""
    import xarray as xr

    try:
        ds = xr.open_dataset(nc_path, engine="h5netcdf")
    except (OSError, ValueError) as exc:
        raise ReportError(f"{nc_path}: cannot read the results ({exc})") from exc
    with ds:
        try:
            x = np.asarray(ds["cycle_percent"].values, dtype=float)
            forces = [str(f) for f in ds["force"].values]
            f_mean = np.asarray(ds["joint_force_mean_bw"].transpose("cycle_percent", "force").values, dtype=float)
            f_sd = np.asarray(ds["joint_force_sd_bw"].transpose("cycle_percent", "force").values, dtype=float)
            muscles = [str(m) for m in ds["muscle"].values]
            m_mean = np.asarray(ds["muscle_force_mean_bw"].transpose("cycle_percent", "muscle").values, dtype=float)
            m_sd = np.asarray(ds["muscle_force_sd_bw"].transpose("cycle_percent", "muscle").values, dtype=float)
            n_cycles = int(ds.sizes.get("cycle", 1))
        except KeyError as exc:
            raise ReportError(f"{nc_path}: missing variable {exc} (not a musclecontrib results file)") from exc
    f_sd = np.nan_to_num(f_sd)
    m_sd = np.nan_to_num(m_sd)
    pngs: dict[str, bytes] = {}
    captions: dict[str, str] = {}
    if cycles is None:
        cycles = f"mean ± SD over {n_cycles} cycle(s)" if n_cycles > 1 else "one cycle"
    for key, (heading, names) in groups.items():
        present = [n for n in names if n in forces]
        if not present:
            continue
        fig = _new_figure(7.5, 2.3 * math.ceil(len(present) / 2) + 0.6)
        axes = fig.subplots(math.ceil(len(present) / 2), 2, squeeze=False).ravel()
        # Two columns: an odd count leaves one axis spare (hidden below).
        for ax, name in zip(axes, present, strict=False):
            k = forces.index(name)
            _shade(ax, x, f_mean[:, k], f_sd[:, k], _label(name), foot_off)
            ax.set_title(_label(name), fontsize=8)
            ax.set_ylabel("BW", fontsize=7)
            ax.set_xlabel("% of cycle", fontsize=7)
        for ax in axes[len(present) :]:
            ax.set_visible(False)
        _fit(fig)
        fig.suptitle(f"{heading}: joint forces from {nc_path.name} ({cycles})", fontsize=9)
        _mark(fig, synthetic, foot_off)
        pngs[key] = _png(fig)
        captions[key] = f"{heading} — mean-cycle forces (BW) drawn from {nc_path.name}; dotted line: foot off."
    # Muscle forces: every muscle that carries load, largest first, as small multiples.
    peak = np.nanmax(np.abs(np.nan_to_num(m_mean)), axis=0) if m_mean.size else np.zeros(0)
    largest = max(float(peak.max(initial=0.0)), 1e-12)
    order = [int(i) for i in np.argsort(-peak) if peak[i] > 0.01 * largest][:_MAX_MUSCLE_PANELS]
    if order:
        ncols = 4
        nrows = math.ceil(len(order) / ncols)
        fig = _new_figure(9.0, 1.6 * nrows + 0.8)
        axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True).ravel()
        # The grid's last row may have spare axes (hidden below).
        for ax, i in zip(axes, order, strict=False):
            _shade(ax, x, m_mean[:, i], m_sd[:, i], _label(muscles[i]), foot_off)
            ax.set_title(_label(muscles[i]), fontsize=7)
        for ax in axes[len(order) :]:
            ax.set_visible(False)
        _fit(fig, bottom_in=0.35)
        fig.suptitle(f"Musculo-tendon forces (BW) against % of cycle, from {nc_path.name} ({cycles})", fontsize=9)
        _mark(fig, synthetic, foot_off)
        pngs["muscles"] = _png(fig)
        captions["muscles"] = (
            "Muscle forces (sum of each muscle's lines, BW), largest peak first; "
            f"at most {_MAX_MUSCLE_PANELS}, muscles under 1 % of the largest peak omitted."
        )
    return pngs, captions


# --------------------------------------------------------------------------- sections


def _section_trial(data: Mapping[str, Any]) -> str:
    subject = data.get("subject") or {}
    model = data.get("model") or {}
    cycles = data.get("cycles") or []
    info = _rows(
        [
            ("source", _e(data.get("source", "–"))),
            ("limb", _e(subject.get("side", "–"))),
            ("mass", f"{_num(subject.get('mass_kg'), '.1f')} kg"),
            ("height", f"{_num(subject.get('height_m'), '.3f')} m"),
            ("sex", _e(subject.get("sex") or "–")),
            ("leg length", f"{_num(subject.get('leg_length_m'), '.4f')} m"),
            ("geometry", _e(model.get("geometry", "–"))),
            ("lines / muscles", f"{_num(model.get('lines'), 'd')} / {_num(model.get('muscles'), 'd')}"),
            ("ankle model / dof", f"{_e(model.get('ankle', '–'))} / {_num(model.get('dof'), 'd')}"),
            ("joint alignment", _e(model.get("joint_alignment", "–"))),
        ]
    )
    cyc = "".join(
        f"<tr>{_td(i, 'd')}{_td(c.get('start_s'), '.3f')}{_td(c.get('end_s'), '.3f')}"
        f"{_td(c.get('foot_off_percent'), '.1f')}{_td(c.get('plate'), 'd')}</tr>"
        for i, c in enumerate(cycles)
    )
    cycle_table = (
        "<table><tr><th>cycle</th><th>start (s)</th><th>end (s)</th><th>foot off (% cycle)</th><th>plate</th></tr>"
        f"{cyc}</table>"
        if cycles
        else "<p>No cycles recorded.</p>"
    )
    return (
        '<h2 id="trial">Trial and subject</h2><div class="grid">'
        f"<div><table>{info}</table></div><div><h3>Analysed cycles</h3>{cycle_table}</div></div>"
    )


def _section_quality(data: Mapping[str, Any]) -> str:
    kin = data.get("kinematics") or {}
    qp = data.get("qp") or {}
    failed_kin = list(kin.get("failed_frames") or [])
    failed_qp = list(qp.get("failed") or [])
    fallback = list(qp.get("fallback") or [])
    residual = kin.get("max_constraint_residual")
    kin_rows = _rows(
        [
            ("failed frames", f"{_status(not failed_kin)} {_frames_text(failed_kin)}"),
            ("max constraint residual", _num(residual, ".2e")),
            ("marker RMS (mean)", f"{_num(kin.get('marker_rms_mm'), '.2f')} mm"),
        ]
    )
    qp_rows = [
        ("solver", _e(qp.get("solver", "–"))),
        ("QP frames", _num(qp.get("frames"), "d")),
        ("failed frames", f"{_status(not failed_qp)} {_frames_text(failed_qp)}"),
        ("fallback frames", f"{_status(not fallback, 'ok', 'fallback used')} {_frames_text(fallback)}"),
        ("max equality residual", f"{_num(qp.get('max_equality_residual'), '.2e')} N"),
        ("median solve time", f"{_num(qp.get('median_solve_ms'), '.3f')} ms/frame"),
    ]
    for run in qp.get("infeasibility") or []:
        first, last = run["frames"]
        qp_rows.append((f"why frames {first}–{last} failed", _e(run["why"])))
    status = qp.get("failed_status") or {}
    if status:
        qp_rows.append(("failed status", _e(", ".join(f"{k}: {v}" for k, v in status.items()))))
    return (
        '<h2 id="quality">Kinematics quality and solver health</h2><div class="grid">'
        f"<div><h3>Kinematics (multibody optimisation)</h3><table>{kin_rows}</table></div>"
        f"<div><h3>Static optimisation (QP)</h3><table>{_rows(qp_rows)}</table></div></div>"
    )


def _edge_text(peak: Mapping[str, Any] | None) -> str:
    """The edge flag of a peak, readable ("" inside its window)."""
    edge = (peak or {}).get("at_edge")
    return f'<span class="warn">at the {_e(_label(edge))}</span>' if edge else ""


def _section_peaks(data: Mapping[str, Any]) -> str:
    peaks = data.get("peaks_bw") or {}
    swing = data.get("swing_peaks_bw") or {}
    cycle = data.get("cycle_extremes_bw") or {}
    body = "".join(
        f"<tr><td>{_e(_label(k))}</td>{_td(p.get('value'), '+.3f')}{_td(p.get('percent'), '.0f')}"
        f"<td>{_edge_text(p)}</td>"
        f"{_td((swing.get(k) or {}).get('value'), '+.3f')}{_td((swing.get(k) or {}).get('percent'), '.0f')}"
        f"{_td((cycle.get(k) or {}).get('value'), '+.3f')}{_td((cycle.get(k) or {}).get('percent'), '.0f')}</tr>"
        for k, p in peaks.items()
    )
    method = data.get("peak_method") or {}
    stance = method.get("stance_end_percent")
    out = '<h2 id="peaks">Peaks of the mean cycle</h2>'
    if peaks:
        out += (
            f'<p class="sub">Stance peak: the value of largest magnitude from 0 % to foot-off '
            f"({_num(stance, '.1f')} %, {_e(method.get('stance_end_from', 'foot-off'))}); swing peak: from foot-off "
            "to 100 %; cycle extreme: over the whole cycle. "
            "A peak on the first or last point of its window is flagged: the curve still rises there.</p>"
            '<table id="peaks-table"><tr><th>force</th><th>stance peak (BW)</th><th>at (% of cycle)</th><th>edge</th>'
            "<th>swing peak (BW)</th><th>at (%)</th><th>cycle extreme (BW)</th><th>at (%)</th></tr>"
            f"{body}</table>"
        )
    else:
        out += "<p>No peaks in the summary.</p>"
    return out


#: Muscles shown inline per peak in the shares table (all of them in a fold).
_SHARES_SHOWN = 6


def _shares_cell(peak: Mapping[str, Any]) -> str:
    shares = peak.get("shares")
    if not isinstance(shares, Mapping):
        return "<td>–</td>"

    def item(name: Any, value: Any) -> str:
        css = "pos" if _finite(value) and value >= 0 else "neg"
        return f'<li class="{css}">{_e(_label(name))} {_num(value, "+.3f")}</li>'

    ranked = list(shares.items())
    head = "".join(item(n, v) for n, v in ranked[:_SHARES_SHOWN])
    rest = "".join(item(n, v) for n, v in ranked[_SHARES_SHOWN:])
    fold = (
        f'<details class="shares"><summary>all {len(ranked)} muscles</summary>'
        f'<ol class="contrib">{head}{rest}</ol></details>'
        if rest
        else ""
    )
    return f'<td><ol class="contrib">{head}</ol>{fold}</td>'


def _section_peak_shares(data: Mapping[str, Any]) -> str:
    """Every force's first, second and swing peak with the shares at each
    (``summary.json`` → ``stance_peaks``)."""
    forces = data.get("stance_peaks") or {}
    if not forces or not all(isinstance(v, Mapping) and "first_peak" in v for v in forces.values()):
        return ""  # none, or the former two-force layout of an older summary
    rows = []
    for force, entry in forces.items():
        unit = _e(entry.get("unit", "BW"))
        for key, title in (("first_peak", "first"), ("second_peak", "second"), ("swing_peak", "swing")):
            peak = entry.get(key)
            if not isinstance(peak, Mapping):
                if key == "second_peak" and entry.get("note"):
                    rows.append(
                        f'<tr id="shares-{_e(force)}-{key}"><td>{_e(_label(force))}</td><td>{title}</td>'
                        f'<td colspan="8">{_e(entry["note"])}</td></tr>'
                    )
                continue
            rows.append(
                f'<tr id="shares-{_e(force)}-{key}"><td>{_e(_label(force))}</td><td>{title}</td>'
                f"{_td(peak.get('value'), '+.3f')}<td>{unit}</td>{_td(peak.get('percent'), '.0f')}"
                f"<td>{_edge_text(peak)}</td>{_shares_cell(peak)}"
                f"{_td(peak.get('gravity'), '+.3f')}"
                f'<td class="num">{_num(peak.get("motion"), "+.3f")} ({_num(peak.get("motion_support"), "+.3f")})</td>'
                f"{_td(peak.get('cancellation_ratio'), '.3g')}</tr>"
            )
    return (
        '<h2 id="peak-shares">Shares at the peaks</h2><p class="sub">Each force\'s stance humps of |F| on the mean '
        "cycle (the two highest, in time order; a curve of one hump has no second peak) and its swing peak, with "
        "every contributor's share at that point of the mean cycle: the muscles (largest magnitude first), gravity, "
        "the motion remainder (in brackets its support part) and the cancellation ratio Σ|shares| / |force| there. "
        "Muscles + gravity + motion = the force. summary.json → stance_peaks holds every number.</p>"
        '<table id="peak-shares-table"><tr><th>force</th><th>peak</th><th>value</th><th>unit</th><th>at (%)</th>'
        "<th>edge</th><th>muscles' shares</th><th>gravity</th><th>motion (support)</th><th>cancellation</th></tr>"
        f"{''.join(rows)}</table>"
    )


def _contributor_list(names: Sequence[Any], peaks: Sequence[Mapping[str, Any]], css: str) -> str:
    if not names:
        return "<em>none</em>"
    by_name = {str(p.get("name")): p for p in peaks if isinstance(p, Mapping)}
    items = []
    for name in names:
        p = by_name.get(str(name))
        detail = f" ({_num(p.get('peak'), '+.3f')} at {_num(p.get('cycle_percent'), '.0f')} %)" if p else ""
        items.append(f'<li class="{css}">{_e(_label(name))}{detail}</li>')
    return f'<ol class="contrib">{"".join(items)}</ol>'


def _contributors_table(forces: Sequence[str], top: Mapping[str, Any]) -> str:
    rows = []
    for force in forces:
        entry = top.get(force) or {}
        peaks = entry.get("peaks") or {}
        rows.append(
            f'<tr id="contrib-{_e(force)}"><td>{_e(_label(force))}</td>'
            f"<td>{_contributor_list(entry.get('positive') or [], peaks.get('positive') or [], 'pos')}</td>"
            f"<td>{_contributor_list(entry.get('negative') or [], peaks.get('negative') or [], 'neg')}</td></tr>"
        )
    return (
        '<table class="contributors"><tr><th>force</th><th>positive contributors (own peak over the cycle, %)</th>'
        f"<th>negative contributors (own peak over the cycle, %)</th></tr>{''.join(rows)}</table>"
    )


def _section_forces(
    data: Mapping[str, Any],
    groups: Mapping[str, tuple[str, tuple[str, ...]]],
    pngs: Mapping[str, bytes],
    captions: Mapping[str, str],
    note: str,
) -> str:
    top = data.get("top_contributors") or {}
    grouped = {name for _, names in groups.values() for name in names}
    parts = ['<h2 id="forces">Forces and their contributors</h2>', f'<p class="sub">{_e(note)}</p>']
    for key in ("comparison",):
        if key in pngs:
            parts.append(_img(pngs[key], key, captions.get(key, key)))
    for key, (heading, names) in groups.items():
        listed = [n for n in names if n in top]
        if not listed and key not in pngs:
            continue
        parts.append(f'<h3 id="group-{_e(key)}">{_e(heading)}</h3>')
        if key in pngs:
            parts.append(_img(pngs[key], key, captions.get(key, heading)))
        if listed:
            parts.append(_contributors_table(listed, top))
    others = [n for n in top if n not in grouped]
    if others:
        parts.append(f'<h3 id="group-{_OTHER_GROUP}">Other forces</h3>')
        parts.append(_contributors_table(others, top))
    shown = {"comparison", *groups}
    for key in sorted(set(pngs) - shown):
        parts.append(f"<h3>{_e(_label(key))}</h3>")
        parts.append(_img(pngs[key], key, captions.get(key, key)))
    if not top:
        parts.append("<p>No contributors in the summary (it predates the contribution analysis).</p>")
    return "".join(parts)


def _section_emg(data: Mapping[str, Any]) -> str:
    emg = data.get("emg_concordance_percent")
    if not emg:
        return '<h2 id="emg">EMG concordance</h2><p>No EMG that maps to model muscles in this trial.</p>'
    channels = {str(m): str(label) for label, m in (emg.get("channels") or {}).items()}
    per = emg.get("per_muscle") or {}
    rows = "".join(
        f"<tr><td>{_e(_label(m))}</td><td>{_e(channels.get(m, '–'))}</td>{_td(v, '.1f')}</tr>" for m, v in per.items()
    )
    head = _rows(
        [
            ("concordance", f"{_num(emg.get('mean'), '.1f')} ± {_num(emg.get('sd'), '.1f')} %"),
            ("cycles", _num(emg.get("cycles"), "d")),
            ("paper", _e(emg.get("paper", "–"))),
        ]
    )
    return (
        f'<h2 id="emg">EMG concordance</h2><table>{head}</table>'
        '<table id="emg-table"><tr><th>muscle</th><th>EMG channel</th><th>concordance (%)</th></tr>'
        f"{rows}</table>"
    )


#: Per-force tables of ``summary.json`` → ``closure``, as columns of one table.
_REMAINDER_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("remainder_peak_bw", "motion", ".3g"),
    ("remainder_support_peak_bw", "of which support", ".3g"),
    ("remainder_inertial_peak_bw", "rest (inertial)", ".3g"),
    ("cancellation_ratio", "cancellation ratio", ".3g"),
)


def _section_closure(data: Mapping[str, Any]) -> str:
    closure = data.get("closure")
    if not closure:
        return '<h2 id="closure">Closure errors</h2><p>No closure errors in the summary.</p>'
    scalars = [(k, v) for k, v in closure.items() if not isinstance(v, Mapping)]
    out = (
        '<h2 id="closure">Closure errors</h2>'
        '<p class="sub">Sum of all contributions minus the force itself (should be at round-off).</p>'
    )
    out += "<table>" + _rows((_label(k), _num(v, ".2e")) for k, v in scalars) + "</table>"
    columns = [(key, title, fmt) for key, title, fmt in _REMAINDER_COLUMNS if isinstance(closure.get(key), Mapping)]
    if columns:
        forces = list(closure[columns[0][0]])
        head = "".join(f"<th>{_e(title)}</th>" for _, title, _ in columns)
        rows = "".join(
            f"<tr><td>{_e(_label(force))}</td>"
            + "".join(_td(closure[key].get(force), fmt) for key, _, fmt in columns)
            + "</tr>"
            for force in forces
        )
        metric = data.get("contribution_metric")
        metric_text = (
            (
                f" Shares computed with the metric <code>{_e(metric)}</code> (the norm of the weighted "
                "pseudo-inverse, METHOD.md §7)."
            )
            if metric
            else ""
        )
        out += (
            '<h3>What the method cannot assign</h3><p class="sub">Per force, over the analysed frames: the peak of '
            "the motion remainder (BW; moments BW·m), of its support part (the ground wrench that produces no "
            "generalised force on the limb and is carried to the pelvis) and of the rest, and the cancellation "
            f"ratio (peak of the sum of |shares| over the peak of the force).{metric_text}</p>"
            f'<table id="remainder-table"><tr><th>force</th>{head}</tr>{rows}</table>'
        )
    known = {key for key, _, _ in _REMAINDER_COLUMNS}
    for key, value in closure.items():
        if isinstance(value, Mapping) and key not in known:
            rows = "".join(f"<tr><td>{_e(_label(k))}</td>{_td(v, '.3g')}</tr>" for k, v in value.items())
            out += f"<h3>{_e(_label(key))}</h3><table><tr><th>force</th><th>value</th></tr>{rows}</table>"
    return out


def _section_settings(data: Mapping[str, Any]) -> str:
    parts = ['<h2 id="settings">Settings</h2>']
    for key, title in (("settings", "Analysis settings"), ("contribution_settings", "Contribution settings")):
        if key in data:
            text = json.dumps(data[key], indent=2, sort_keys=True, ensure_ascii=False, default=str)
            parts.append(f"<details><summary>{_e(title)}</summary><pre>{_e(text)}</pre></details>")
    if len(parts) == 1:
        parts.append("<p>No settings recorded.</p>")
    return "".join(parts)


# --------------------------------------------------------------------------- public API


def report_sections(out_dir: Path) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    """The summary and the HTML sections of the report of one analysis, in order:
    ``[(key, html), …]`` with keys ``trial``, ``quality``, ``peaks``, ``measured``
    (forces measured in vivo against the estimates, only when the trial carries them:
    :func:`musclecontrib.report.measured.section_measured`), ``forces``, ``peak_shares``
    (every force's stance peaks with the shares at each), ``emg``,
    ``closure``, ``settings``. :func:`render_report` puts them on one page; the report of
    both limbs (:mod:`musclecontrib.report.folders`) puts each limb's side by side.

    Raises
    ------
    ReportError
        As :func:`render_report`.
    """
    from musclecontrib.report.figures import FIGURE_GROUPS
    from musclecontrib.report.measured import section_measured

    out_dir = Path(out_dir)
    data = _read_summary(out_dir)
    synthetic = bool(data.get("synthetic"))
    foot_offs = [c.get("foot_off_percent") for c in data.get("cycles") or [] if _finite(c.get("foot_off_percent"))]
    foot_off = float(np.mean(foot_offs)) if foot_offs else None
    pngs = _read_figures(out_dir)
    captions = {
        key: f"{heading} — each force's total (grey) and its largest individual contributions."
        for key, (heading, _) in FIGURE_GROUPS.items()
    }
    captions["comparison"] = "Comparison panels (cf. Fig. 1): vertical ground reaction, tibiofemoral and hip contact."
    if pngs:
        note = (
            f"Paper-style figures from {out_dir / 'figures'}; contributor lists from summary.json (top_contributors)."
        )
    elif (out_dir / "results.nc").is_file():
        joint_groups = {k: v for k, v in FIGURE_GROUPS.items() if k != "ground_reaction"}
        pngs, drawn = _dataset_figures(out_dir / "results.nc", joint_groups, synthetic, foot_off)
        captions.update(drawn)
        note = (
            "No figures/ folder (run `analyse --figures` for the paper-style contribution figures): "
            "the mean-cycle joint and muscle forces below are drawn from results.nc."
        )
    else:
        note = "No figures/ folder and no results.nc: no figures to show."
    sections = [
        ("trial", _section_trial(data)),
        ("quality", _section_quality(data)),
        ("peaks", _section_peaks(data)),
        ("measured", section_measured(out_dir, data, foot_off)),
        ("forces", _section_forces(data, FIGURE_GROUPS, pngs, captions, note)),
        ("peak_shares", _section_peak_shares(data)),
        ("emg", _section_emg(data)),
        ("closure", _section_closure(data)),
        ("settings", _section_settings(data)),
    ]
    return data, [(key, text) for key, text in sections if text]


#: The red banner of a report made from the synthetic trial.
SYNTHETIC_BANNER = (
    '<div class="banner" id="synthetic-banner">SYNTHETIC DATA'
    "<small>These results come from the built-in synthetic walking trial, not from a measurement.</small></div>"
)


def render_report(out_dir: Path) -> str:
    """The HTML text of the report of an ``analyse`` output directory.

    Parameters
    ----------
    out_dir
        Directory written by ``musclecontrib analyse`` (``summary.json``, and
        ``figures/*.png`` or ``results.nc``).

    Returns
    -------
    str
        A complete HTML5 document (UTF-8), self-contained.

    Raises
    ------
    ReportError
        ``summary.json`` is missing or unreadable, a figure is not a PNG, or
        ``results.nc`` (needed when there are no figures, or to compare forces
        measured in vivo) is unreadable.
    """
    out_dir = Path(out_dir)
    data, sections = report_sections(out_dir)
    source = str(data.get("source", "unknown trial"))
    return _page(
        f"musclecontrib report — {source}",
        "".join(text for _, text in sections),
        banner=SYNTHETIC_BANNER if data.get("synthetic") else "",
        footer=f"Generated by musclecontrib from {_e(out_dir)}.",
    )


def write_report(out_dir: Path, *, path: Path | None = None) -> Path:
    """Write the self-contained HTML report of an ``analyse`` output directory.

    Parameters
    ----------
    out_dir
        Directory written by ``musclecontrib analyse`` (``summary.json`` required;
        ``figures/*.png`` embedded when present, else the mean-cycle joint and muscle
        forces are drawn from ``results.nc``).
    path
        Where to write (default ``out_dir / "report.html"``). Written atomically.

    Returns
    -------
    Path
        The report's path.

    Raises
    ------
    ReportError
        See :func:`render_report`.
    """
    out_dir = Path(out_dir)
    target = Path(path) if path is not None else out_dir / REPORT_NAME
    text = render_report(out_dir)
    return write_atomic(target, lambda tmp: tmp.write_text(text, encoding="utf-8"))
