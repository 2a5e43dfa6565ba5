"""The tables the commands print: the kinematics and the analysis summaries."""

from __future__ import annotations

from typing import Any


def _format_kinematics(summary: dict[str, Any]) -> str:
    lines = [
        f"trial      {summary['source']} ({summary['side']} limb, {summary['model']['ankle']} ankle"
        + (
            ""
            if summary["model"].get("ankle_points", "method") == "method"
            else f" at {summary['model']['ankle_points']}"
        )
        + f", {summary['model']['dof']} DoF)",
        f"frames     {summary['frames']}, not converged: {len(summary['failed_frames'])}, "
        f"max constraint residual {summary['max_constraint_residual']:.1e}",
        f"markers    RMS residual {summary['marker_rms_mm']['mean']:.1f} mm (mean over frames)",
        "segments   " + ", ".join(f"{k} {v * 1000:.1f} mm" for k, v in summary["segment_lengths_m"].items()),
    ]
    spikes = summary.get("marker_spikes")
    if spikes is not None:
        found = [
            f"{s['marker']} frame{'s' if s['last_frame'] > s['first_frame'] else ''} {s['first_frame']}"
            + (f"-{s['last_frame']}" if s["last_frame"] > s["first_frame"] else "")
            + f" ({s['deviation_mm']:.0f} mm)"
            for s in spikes
        ]
        shown = ", ".join(found[:10]) + (f", and {len(found) - 10} more" if len(found) > 10 else "")
        lines.append(
            f"spikes     {len(found)} removed and treated as gaps: {shown}" if found else "spikes     none found"
        )
    lines += _landmark_lines(summary.get("landmarks"))
    if summary.get("window"):
        lines.append(f"gaps       {summary['window']['note']}")
    for k, cycle in enumerate(summary["cycles"], start=1):
        r = cycle["angle_ranges_deg"]
        lines.append(
            f"cycle {k}    {cycle['start_s']:.2f}-{cycle['end_s']:.2f} s: ranges hip flexion "
            f"{r['hip_flexion']:.1f}°, knee flexion {r['knee_flexion']:.1f}°, ankle dorsiflexion "
            f"{r['ankle_dorsiflexion']:.1f}°; marker RMS {cycle['marker_rms_mm']['mean']:.1f} mm "
            f"(worst {cycle['marker_rms_mm']['worst_marker']} {cycle['marker_rms_mm']['worst_marker_mean']:.1f} mm)"
        )
    return "\n".join(lines)


def _landmark_lines(report: dict[str, Any] | None) -> list[str]:
    """Lines on the landmarks rebuilt from the static trial, absent optional ones and
    alternatives (nothing when every landmark was measured)."""
    if not report:
        return []
    lines = [
        f"landmarks  {', '.join(r['reconstructed'])} rebuilt from the static trial through "
        f"{', '.join(r['from'])} (fit residual {r['residual_mm']['mean']} mm mean, {r['residual_mm']['max']} max)"
        for r in report["reconstructed_from_static"]
    ]
    lines += [f"landmarks  {a['label']} absent: {a['substitute']}" for a in report["optional_absent"]]
    lines += [f"landmarks  {a['label']} absent: {a['marker']} stands in" for a in report["alternatives"]]
    return lines


def _sci(value: float | None) -> str:
    """``1.5e-12``, or ``n/a`` for a value the summary holds as null."""
    return "n/a" if value is None else f"{value:.1e}"


def _format_analysis(data: dict[str, Any]) -> str:
    qp = data["qp"]
    lines = [
        f"trial      {data['source']} ({data['subject']['side']} limb, {data['model']['geometry']}, "
        f"{data['model']['lines']} lines in {data['model']['muscles']} muscles)",
        f"qp         {qp['frames']} frames with {qp['solver']}, failed {len(qp['failed'])}, "
        f"max equality residual {_sci(qp['max_equality_residual'])} N, median {qp['median_solve_ms']:.2f} ms/frame",
    ]
    lines += [
        f"qp failed  frames {run['frames'][0]}–{run['frames'][1]} ({run['count']}): {run['why']}"
        for run in qp.get("infeasibility") or []
    ]
    lines += _landmark_lines(data.get("kinematics", {}).get("landmarks"))
    window = data.get("kinematics", {}).get("window")
    if window:
        lines.append(f"gaps       {window['note']}")
    closure = data.get("closure")
    if closure:
        lines.append(
            f"closure    ground reaction {closure['grf_max_abs_error_bw']:.1e} BW, "
            f"joint forces {closure['lambda1_max_abs_error_bw']:.1e} BW"
        )
    emg = data.get("emg_concordance_percent")
    if emg:
        lines.append(f"emg        concordance {emg['mean']:.1f} ± {emg['sd']:.1f} % over {emg['cycles']} cycle(s)")
    elif data.get("emg_concordance_note"):
        lines.append(f"emg        no concordance: {data['emg_concordance_note']}")
    lines.append("stance peaks (BW, mean cycle; summary.json stance_peaks has the shares at each):")
    for key, peak in data["peaks_bw"].items():
        if peak.get("percent") is None:
            why = "not computed in stance" if peak.get("value") is None else "zero in stance"
            lines.append(f"  {key:<36}    none ({why})")
            continue
        edge = f" (at the {peak['at_edge'].replace('_', ' ')})" if peak.get("at_edge") else ""
        lines.append(f"  {key:<36} {peak['value']:+7.2f} at {peak['percent']:.0f} %{edge}")
    return "\n".join(lines)
