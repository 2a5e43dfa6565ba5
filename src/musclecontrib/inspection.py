"""What any readable trial holds, before judging it (``musclecontrib inspect``).

Unlike the analysis, nothing here requires a marker protocol: markers (count, rate,
gaps), plates (TYPE, peak in N and BW when the mass is known, contacts), analog and
EMG channels, events, gait cycles where they can be found, the subject (with the
values set aside as implausible), what the reader noted, and for **each packaged
protocol** (every ``data/protocols/*.json``, found at run time) the landmarks found
and missing per limb, with the protocol that fits best. What the analysis would
require but the file lacks (a pelvis, a foot) is listed under ``analysis_needs``,
not raised.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.errors import MuscleContribError
from musclecontrib.protocol import MARKER_SEGMENTS, Protocol, available_protocols, load_protocol
from musclecontrib.signals import contact_intervals, cycle_events, cycles_from_events, gait_cycles, plate_contacts
from musclecontrib.trial import Trial

__all__ = ["read_for_inspection", "inspect_trial", "protocol_fit", "format_inspection"]


def read_for_inspection(
    path: str | Path,
    *,
    mass_kg: float | None = None,
    height_m: float | None = None,
    marker_map: str | Path | None = None,
    emg_path: str | Path | None = None,
    **reader_options: Any,
) -> Trial:
    """Read a trial as ``inspect`` does: a C3D whose lab vertical cannot be found is
    read with +Z assumed (and a note), instead of refused. ``reader_options`` go to the
    reader (an OpenSim ``.trc``'s ``grf``, ``external_loads``, ``osim``)."""
    from musclecontrib.io import read_trial
    from musclecontrib.protocol import read_label_mapping, rename_markers

    path = Path(path)
    options: dict[str, Any] = {"mass_kg": mass_kg, "height_m": height_m, **reader_options}
    if emg_path is not None:
        options["emg_path"] = emg_path
    if path.suffix.lower() == ".c3d":
        options["require_vertical"] = False
    trial = read_trial(path, **options)
    if marker_map is not None:
        trial = rename_markers(trial, read_label_mapping(marker_map))
    return trial


def _round(value: float | None, digits: int = 4) -> float | None:
    return None if value is None or not np.isfinite(value) else round(float(value), digits)


def protocol_fit(trial: Trial, protocol: Protocol) -> dict[str, Any]:
    """Landmarks of one protocol found and missing in the trial, per limb.

    Returns
    -------
    dict
        ``name``, ``title``, ``found`` / ``required`` (both limbs and the pelvis),
        ``fraction``, ``missing`` (labels), ``alternatives`` ``{landmark: marker
        standing in}``, ``static_only_absent`` (static-only landmarks the trial lacks:
        rebuilt from a static trial, not missing), ``limbs`` ``{side: {"complete":
        bool, "missing": [...], "from_static": [...]}}``, ``segments_missing`` ``{side: [segments without any
        landmark]}``. Labels that differ from the protocol's only in case count
        (:meth:`Protocol.match_case`, as in the analysis).
    """
    labels = set(protocol.match_case(trial).marker_labels)
    limbs: dict[str, Any] = {}
    required: dict[str, None] = {}
    segments_missing: dict[str, list[str]] = {}
    stand_in: dict[str, str] = {}  # landmark → the alternative marker the file has
    for segment in MARKER_SEGMENTS:
        for side in ("right", "left"):
            labels_side = "right" if segment == "pelvis" else side
            for role, label in protocol.segment_labels(segment, labels_side).items():  # type: ignore[arg-type]
                alternative = protocol.alternative_label(segment, role, labels_side)  # type: ignore[arg-type]
                if label not in labels and alternative in labels:
                    stand_in[label] = alternative
    from_static: dict[str, None] = {}
    for side in ("right", "left"):
        needed = protocol.required_labels(side)  # type: ignore[arg-type]
        required.update(dict.fromkeys(needed))
        static_only = set(protocol.static_only_labels(side))  # type: ignore[arg-type]
        missing = [label for label in needed if label not in labels and label not in stand_in]
        from_static.update(dict.fromkeys(label for label in missing if label in static_only))
        missing = [label for label in missing if label not in static_only]
        limbs[side] = {
            "complete": not missing,
            "missing": missing,
            "from_static": [label for label in needed if label in static_only and label not in labels],
        }
        segments_missing[side] = [
            segment
            for segment in MARKER_SEGMENTS
            if segment in protocol.landmarks
            and not any(label in labels for label in protocol.segment_labels(segment, side).values())  # type: ignore[arg-type]
            and set(protocol.segment_labels(segment, side)) - set(protocol.static_only.get(segment, ()))  # type: ignore[arg-type]
        ]
    found = [label for label in required if label in labels or label in stand_in]
    return {
        "name": protocol.name,
        "title": protocol.title,
        "found": len(found),
        "required": len(required),
        "fraction": round(len(found) / len(required), 3) if required else 0.0,
        "missing": [
            label for label in required if label not in labels and label not in stand_in and label not in from_static
        ],
        "alternatives": dict(stand_in),
        "static_only_absent": list(from_static),
        "limbs": limbs,
        "segments_missing": segments_missing,
    }


def _protocols(trial: Trial) -> tuple[list[dict[str, Any]], list[str]]:
    fits, problems = [], []
    for name in available_protocols():
        try:
            fits.append(protocol_fit(trial, load_protocol(name)))
        except MuscleContribError as error:  # a packaged file this version cannot use
            problems.append(f"protocol {name}: {error}")
    fits.sort(key=lambda fit: (-fit["fraction"], fit["name"]))
    return fits, problems


def _gaps(trial: Trial) -> dict[str, Any]:
    """Per marker: frames missing and the longest gap; summary over markers."""
    if not trial.marker_labels or trial.markers_m.size == 0:
        return {"markers_with_gaps": 0, "worst": []}
    missing = ~np.all(np.isfinite(trial.markers_m), axis=2)  # (n_frames, n_markers)
    count = missing.sum(axis=0)
    # longest run of True per column, vectorised over markers
    padded = np.vstack([np.zeros((1, missing.shape[1]), bool), missing, np.zeros((1, missing.shape[1]), bool)])
    edges = np.diff(padded.astype(np.int8), axis=0)
    longest = np.zeros(missing.shape[1], dtype=int)
    starts_f, starts_m = np.nonzero(edges == 1)
    ends_f, ends_m = np.nonzero(edges == -1)
    order_s, order_e = np.lexsort((starts_f, starts_m)), np.lexsort((ends_f, ends_m))
    runs = ends_f[order_e] - starts_f[order_s]
    np.maximum.at(longest, starts_m[order_s], runs)
    worst = np.argsort(-count, kind="stable")[:10]
    return {
        "markers_with_gaps": int(np.count_nonzero(count)),
        "markers_never_seen": [trial.marker_labels[i] for i in np.nonzero(count == trial.n_frames)[0]][:50],
        "worst": [
            {"label": trial.marker_labels[i], "missing_frames": int(count[i]), "longest_gap_frames": int(longest[i])}
            for i in worst
            if count[i] > 0
        ],
    }


def _present(trial: Trial, protocol: Protocol, segment: str) -> dict[str, list[str]]:
    """Per side, the protocol's landmarks of ``segment`` that the trial has (its order)."""
    labels = set(protocol.match_case(trial).marker_labels)
    return {
        side: [label for label in protocol.segment_labels(segment, side).values() if label in labels]
        for side in ("right", "left")
    }


def inspect_trial(trial: Trial, protocol: Protocol | None = None) -> dict[str, Any]:
    """Summarise any readable trial (see the module docstring).

    Parameters
    ----------
    protocol
        The protocol used to find contacts and cycles from markers; None: the packaged
        protocol that fits best.

    Returns
    -------
    dict
        JSON-ready: ``source``, ``reader``, ``subject``, ``point_rate_hz``, ``frames``,
        ``duration_s``, ``vertical``, ``markers`` (``count``, gaps),
        ``markers_missing`` (labels of the protocol used, either limb, that the file
        lacks; empty for the toolbox format, whose markers come grouped by segment:
        ``marker_groups``), ``plates``,
        ``analog_channels``, ``emg_channels``, ``events``, ``cycles`` (per side, s),
        ``cycle_events`` (per side and cycle, where each event comes from: ``file``,
        ``plate`` or ``markers``),
        ``cycle_notes``, ``protocols`` (best first), ``best_protocol``,
        ``analysis_needs`` (per side: what an analysis would lack), ``notes``.
    """
    rate = trial.point_rate_hz
    subject = trial.subject
    weight = subject.body_weight_n() if subject.mass_kg else None
    fits, problems = _protocols(trial)
    best = fits[0] if fits and fits[0]["found"] else None
    chosen = protocol
    if chosen is None and best is not None:
        chosen = load_protocol(best["name"])
    chosen_fit = protocol_fit(trial, chosen) if chosen is not None else None
    if chosen_fit is not None and all(fit["name"] != chosen_fit["name"] for fit in fits):
        fits = [chosen_fit, *fits]  # a lab's own protocol file: shown first, as it is the one asked for
    if chosen is not None:
        trial = chosen.match_case(trial)  # contacts and cycles read the protocol's labels
    notes = list(trial.notes) + problems

    # contacts and detected cycles use the landmarks found, so that a foot missing one
    # landmark still counts; a side without any foot landmark cannot be told apart
    feet = _present(trial, chosen, "foot") if chosen is not None else {"right": [], "left": []}
    pelvis = _present(trial, chosen, "pelvis")["right"] if chosen is not None else []
    both_feet = all(feet.values())
    contacts = []
    if trial.plates and both_feet:
        try:
            contacts = plate_contacts(trial, foot_marker_labels=feet)
        except MuscleContribError as error:
            notes.append(f"contacts: {error}")
    plates = []
    for index, plate in enumerate(trial.plates):
        vertical = plate.force_n @ trial.vertical
        peak = float(np.nanmax(vertical)) if np.any(np.isfinite(vertical)) else float("nan")
        mine = [c for c in contacts if c.plate_index == index]
        if mine:
            stance = [[_round(c.start_frame / rate), _round((c.end_frame - 1) / rate)] for c in mine]
            sides = [c.side for c in mine]
        else:
            runs = contact_intervals(plate.loaded(trial.vertical))
            stance = [[_round(a / rate), _round((b - 1) / rate)] for a, b in runs]
            sides = [None for _ in runs]
        plates.append(
            {
                "name": plate.name,
                "type": plate.plate_type,
                "foot": plate.foot,
                "stance": stance,
                "stance_side": sides,
                "peak_vertical_n": _round(peak, 1),
                "peak_vertical_bw": _round(peak / weight, 3) if weight else None,
            }
        )

    cycles: dict[str, list[list[float | None]]] = {}
    events_of_cycles: dict[str, list[dict[str, str | None] | None]] = {}
    cycle_notes: dict[str, str] = {}
    for side in ("right", "left"):
        try:
            if both_feet and pelvis:
                found = gait_cycles(
                    trial,
                    side,
                    foot_marker_labels=feet,
                    pelvis_marker_labels=pelvis,
                )
            else:
                found = cycles_from_events(trial, side)
        except MuscleContribError as error:
            cycles[side] = []
            cycle_notes[side] = str(error)
            continue
        cycles[side] = [[_round(c.start_frame / rate), _round(c.end_frame / rate)] for c in found]
        events_of_cycles[side] = [cycle_events(c) for c in found]

    needs: dict[str, list[str]] = {}
    for side in ("right", "left"):
        lacks = []
        if chosen_fit is None:
            lacks.append("no packaged protocol's landmark is in the file")
        else:
            lacks.extend(
                f"{segment} markers ({chosen_fit['name']})" for segment in chosen_fit["segments_missing"][side]
            )
            missing = chosen_fit["limbs"][side]["missing"]
            if missing and not chosen_fit["segments_missing"][side]:
                lacks.append(f"{len(missing)} landmark(s) of {chosen_fit['name']}: {', '.join(missing)}")
        if not trial.plates and not trial.segment_q:
            lacks.append("a force plate")
        if not cycles[side]:
            lacks.append("a full gait cycle")
        if subject.mass_kg is None:
            lacks.append("the body mass (--mass)")
        needs[side] = lacks

    if trial.segment_q or chosen_fit is None:
        markers_missing: list[str] = []  # toolbox format: markers grouped by segment
    else:
        markers_missing = list(chosen_fit["missing"])
    report: dict[str, Any] = {
        "source": str(trial.source),
        "reader": trial.reader or None,
        "subject": {
            "mass_kg": subject.mass_kg,
            "height_m": subject.height_m,
            "sex": subject.sex,
            "age_years": subject.age_years,
            "leg_length_m": dict(subject.leg_length_m),
            "knee_width_m": dict(subject.knee_width_m),
            "ankle_width_m": dict(subject.ankle_width_m),
            "implausible": dict(subject.implausible),
        },
        "point_rate_hz": rate,
        "frames": trial.n_frames,
        "duration_s": _round((trial.n_frames - 1) / rate) if trial.n_frames else 0.0,
        "vertical": [float(x) for x in trial.vertical],
        "markers": {"count": len(trial.marker_labels), **_gaps(trial)},
        "markers_missing": markers_missing,
        "plates": plates,
        "analog_rate_hz": trial.analog_rate_hz,
        "analog_channels": list(trial.analog_labels),
        "emg_channels": list(trial.emg_labels) or sorted(trial.emg_envelopes),
        "events": [{"time_s": _round(e.time_s), "side": e.side, "kind": e.kind} for e in trial.events],
        "cycles": cycles,
        "cycle_events": events_of_cycles,
        "cycle_notes": cycle_notes,
        "protocols": fits,
        "best_protocol": best["name"] if best else None,
        "protocol_used": chosen.name if chosen is not None else None,
        "analysis_needs": needs,
        "notes": notes,
    }
    if trial.segment_markers_m:
        report["marker_groups"] = {name: int(m.shape[1]) for name, m in trial.segment_markers_m.items()}
    return report


def _text(value: float | None, digits: int) -> str:
    return "unknown" if value is None else f"{value:.{digits}f}"


def _detected(events: dict[str, str | None] | None) -> str:
    """`` (detected: strike plate, off plate, next strike markers)`` for a cycle whose
    events were not all the file's, else ``""``."""
    if not events or all(v in ("file", None) for v in events.values()):
        return ""
    names = {"foot_strike": "strike", "foot_off": "off", "next_foot_strike": "next strike"}
    return " (detected: " + ", ".join(f"{names[k]} {v}" for k, v in events.items() if v is not None) + ")"


def format_inspection(report: dict[str, Any]) -> str:
    """Readable lines of :func:`inspect_trial`'s result."""
    s = report["subject"]
    m = report["markers"]
    lines = [
        f"trial      {report['source']}" + (f" (read with {report['reader']})" if report["reader"] else ""),
        f"subject    mass {_text(s['mass_kg'], 1)} kg, height {_text(s['height_m'], 3)} m, sex {s['sex']}",
        f"markers    {m['count']} at {report['point_rate_hz']:g} Hz, {report['frames']} frames "
        f"({report['duration_s']} s); {m.get('markers_with_gaps', 0)} with gaps",
    ]
    for why in s["implausible"].values():
        lines.append(f"not used   {why}")
    for plate in report["plates"]:
        stances = "; ".join(
            f"{a:.2f}-{b:.2f} s ({side or '?'})"
            for (a, b), side in zip(plate["stance"], plate["stance_side"], strict=True)
        )
        peak = f"{plate['peak_vertical_n']} N" + (
            f" = {plate['peak_vertical_bw']} BW" if plate["peak_vertical_bw"] else ""
        )
        kind = (
            f"TYPE {plate['type']}"
            if plate.get("foot") is None
            else f"load on the {plate['foot']} foot (the file says)"
        )
        lines.append(f"{plate['name']:<10} {kind}, peak {peak}; stances: {stances or 'none'}")
    lines.append(
        f"analog     {len(report['analog_channels'])} channels; emg: {', '.join(report['emg_channels']) or 'none'}"
    )
    lines.append(f"events     {len(report['events'])}")
    for side in ("right", "left"):
        spans = ", ".join(
            f"{a:.2f}-{b:.2f} s" + _detected(events)
            for (a, b), events in zip(
                report["cycles"][side],
                report.get("cycle_events", {}).get(side) or [None] * len(report["cycles"][side]),
                strict=True,
            )
        )
        note = report["cycle_notes"].get(side)
        lines.append(f"{side + ' cycles':<10} {spans or 'none'}" + (f" ({note})" if note and not spans else ""))
    for fit in report["protocols"]:
        best = " (best)" if fit["name"] == report["best_protocol"] else ""
        extra = (
            f"; {len(fit['static_only_absent'])} from the static trial only" if fit.get("static_only_absent") else ""
        )
        lines.append(f"protocol   {fit['name']}{best}: {fit['found']}/{fit['required']} landmarks{extra}")
    for side, lacks in report["analysis_needs"].items():
        if lacks:
            lines.append(f"{side + ' needs':<10} {'; '.join(lacks)}")
    for note in report["notes"]:
        lines.append(f"note       {note}")
    return "\n".join(lines)
