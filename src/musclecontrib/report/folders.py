"""The HTML report of any output folder musclecontrib writes.

:func:`write_folder_report` recognises the folder (:func:`musclecontrib.folders.describe_folder`)
and writes:

- one analysis (``analyse TRIAL --out DIR``): ``DIR/report.html``
  (:func:`musclecontrib.report.html.write_report`);
- both limbs (``analyse TRIAL --side both --out DIR``): ``DIR/report.html`` with the two
  limbs side by side, section by section, after a table of both limbs' peaks
  (:func:`render_limbs_report`);
- a batch (``batch PATTERN --out DIR``): each analysed trial's own
  ``DIR/<trial>/report.html``, then the group report ``DIR/report.html``
  (:mod:`musclecontrib.report.group`) that links to them.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from musclecontrib.folders import OutputFolder, describe_folder
from musclecontrib.io.writers import write_atomic
from musclecontrib.report.html import REPORT_NAME, SYNTHETIC_BANNER, report_sections, write_report
from musclecontrib.report.html_parts import _e, _finite, _label, _num, _page

__all__ = ["render_limbs_report", "write_folder_report"]

#: Wider page and the two columns of the report of both limbs.
_LIMBS_CSS = """
main{max-width:2300px}
.limbs{display:grid;grid-template-columns:1fr 1fr;gap:1.5em;align-items:start}
.limbs>div{min-width:0;background:#fff;border:1px solid #d0d4dc;padding:0 .8em .8em}
.limb{font-size:1.1em;font-weight:700;margin:.6em 0 0;color:#0b4f9c}
"""

_ID = re.compile(r'\b(?:id="|href="#)')


def _prefix_ids(text: str, prefix: str) -> str:
    """Element ids (and links to them) made unique to one limb's column."""
    return _ID.sub(lambda m: m.group(0) + f"{prefix}-", text)


def _peak_leaves(entry: Any, prefix: tuple[str, ...] = ()) -> dict[tuple[str, ...], float]:
    if isinstance(entry, Mapping):
        out: dict[tuple[str, ...], float] = {}
        for key, value in entry.items():
            out.update(_peak_leaves(value, (*prefix, str(key))))
        return out
    return {prefix: float(entry)} if _finite(entry) else {}


def _limb_peaks_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """Both limbs' ``peaks_bw`` side by side, whatever its keys and nesting (left −
    right where both have the number)."""
    leaves = {
        limb: {key: _peak_leaves(entry) for key, entry in (data.get("peaks_bw") or {}).items()}
        for limb, data in summaries.items()
    }
    keys: list[str] = []
    for per in leaves.values():
        keys += [k for k in per if k not in keys]
    limbs = list(summaries)
    rows = []
    for key in keys:
        paths: list[tuple[str, ...]] = []
        for limb in limbs:
            paths += [p for p in leaves[limb].get(key, {}) if p not in paths]
        for path in paths:
            values = [leaves[limb].get(key, {}).get(path) for limb in limbs]
            fmt = ".0f" if path and path[-1] == "percent" else "+.3f"
            before, after = (values[0], values[1]) if len(values) == 2 else (None, None)
            diff = after - before if before is not None and after is not None else None
            cells = "".join(f'<td class="num">{_num(v, fmt)}</td>' for v in values)
            if len(limbs) == 2:
                cells += f'<td class="num">{_num(diff, fmt)}</td>'
            rows.append(f"<tr><td>{_e(_label(key))}</td><td>{_e(' → '.join(_label(p) for p in path))}</td>{cells}</tr>")
    head = "".join(f"<th>{_e(limb)}</th>" for limb in limbs) + (
        f"<th>{_e(limbs[1])} − {_e(limbs[0])}</th>" if len(limbs) == 2 else ""
    )
    return (
        '<h2 id="limb-peaks">Peaks of both limbs</h2><p class="sub">summary.json → peaks_bw of each limb '
        "(BW; percent: % of the limb's own cycle).</p>"
        f'<table id="limb-peaks-table"><tr><th>force</th><th>peak</th>{head}</tr>{"".join(rows)}</table>'
    )


def render_limbs_report(folder: OutputFolder) -> str:
    """The HTML text of the report of an ``analyse --side both`` folder: the peaks of
    both limbs in one table, then every section of the one-trial report
    (:func:`musclecontrib.report.html.report_sections`) with the right limb's on the
    left and the left limb's on the right. A limb that was not analysed (no folder)
    is said to be missing.

    Raises
    ------
    ReportError
        A limb's ``summary.json`` is missing or unreadable (as
        :func:`~musclecontrib.report.html.render_report`).
    """
    parts = {limb: report_sections(path) for limb, path in folder.members.items()}
    summaries = {limb: data for limb, (data, _) in parts.items()}
    keys: list[str] = []
    for _, sections in parts.values():
        keys += [k for k, _ in sections if k not in keys]
    columns = ("right", "left")
    body = [_limb_peaks_table(summaries)]
    missing = [limb for limb in columns if limb not in parts]
    if missing:
        body.append(
            f'<p class="warn">Not analysed: {_e(", ".join(missing))} limb (no {_e(folder.path / missing[0])}'
            "/summary.json; the analyse command said why).</p>"
        )
    for key in keys:
        cells = []
        for limb in columns:
            text = dict(parts[limb][1]).get(key) if limb in parts else None
            content = _prefix_ids(text, limb) if text else "<p>–</p>"
            cells.append(f'<div><p class="limb">{_e(limb)} limb</p>{content}</div>')
        body.append(f'<div class="limbs" id="limbs-{_e(key)}">{"".join(cells)}</div>')
    sources = sorted({str(d.get("source", "unknown trial")) for d in summaries.values()})
    synthetic = any(bool(d.get("synthetic")) for d in summaries.values())
    return _page(
        f"musclecontrib report — {', '.join(sources)} (both limbs)",
        "".join(body),
        banner=SYNTHETIC_BANNER if synthetic else "",
        css=_LIMBS_CSS,
        footer=f"Generated by musclecontrib from {_e(folder.path)}.",
    )


def write_folder_report(path: str | Path, *, target: str | Path | None = None) -> list[Path]:
    """Write the report of any output folder (module docstring).

    Parameters
    ----------
    path
        The folder: one analysis, both limbs, or a batch.
    target
        Where to write the folder's own report (default ``path/report.html``): the
        trial's, both limbs', or the group report. A batch's trial reports are always
        ``<trial>/report.html``.

    Returns
    -------
    list of Path
        The reports written: the folder's own first, then a batch's trial reports.

    Raises
    ------
    MuscleContribError
        The folder is not an output folder (naming what was looked for), or a file it
        needs is missing or unreadable.
    """
    folder = describe_folder(path)
    destination = Path(target) if target is not None else folder.path / REPORT_NAME
    if folder.kind == "trial":
        return [write_report(folder.path, path=destination)]
    if folder.kind == "limbs":
        text = render_limbs_report(folder)
        return [write_atomic(destination, lambda tmp: tmp.write_text(text, encoding="utf-8"))]
    from musclecontrib.report.group import write_group_report

    trials = [write_report(member) for member in folder.members.values() if (member / "summary.json").is_file()]
    links = {report.parent.name: Path(os.path.relpath(report, destination.parent)).as_posix() for report in trials}
    group = write_group_report(folder.path, folder.members, folder.failed, links, path=destination)
    return [group, *trials]
