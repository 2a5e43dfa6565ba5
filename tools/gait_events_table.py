"""Print docs/gait_events.md's table: each file event of the C3D trials of ../shared/data
that have events against the events detected with the file's removed.

Run from the project root: ``python tools/gait_events_table.py``. For every foot strike and
foot off stored in a trial, the nearest event detected by the plates (each
:data:`musclecontrib.signals.PlateStrike` rule) and by the markers (as detected and
shifted by the plate offset, :data:`musclecontrib.signals.MarkerStrikes`), in frames
(detected − file), and where the plate's stored force starts and stops (analog samples
in frames, and the smallest nonzero vertical force the file stores).
"""

from __future__ import annotations

from pathlib import Path

import ezc3d
import numpy as np

from musclecontrib.io import read_trial
from musclecontrib.protocol import load_protocol
from musclecontrib.signals import detect_events_from_markers, plate_contacts
from musclecontrib.signals.cycles import plate_offset_frames

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
TRIALS = (("schreiber2019/2014001_C1_01.c3d", "ior"), ("c3d_corpus/PiG__PiG_Motion-FlatFoot-Full.c3d", "plug-in-gait"))
TOLERANCE = 20  # frames: gait_cycles' merge tolerance (0.2 s) at 100 Hz


def _nearest(frames: np.ndarray, frame: int) -> int | None:
    frames = np.asarray(frames, dtype=int)
    if frames.size == 0 or np.min(np.abs(frames - frame)) > TOLERANCE:
        return None
    return int(frames[np.argmin(np.abs(frames - frame))])


def _stored_force(path: Path) -> tuple[int, list[np.ndarray]]:
    """Analog samples per frame and each plate's stored |Fz| (N)."""
    c3d = ezc3d.c3d(str(path))
    p = c3d["parameters"]
    ratio = round(p["ANALOG"]["RATE"]["value"][0] / p["POINT"]["RATE"]["value"][0])
    channels = np.array(p["FORCE_PLATFORM"]["CHANNEL"]["value"]).T - 1
    analog = c3d["data"]["analogs"][0]
    return ratio, [np.abs(analog[ch[2]].astype(float)) for ch in channels]


def main() -> None:
    print(
        "| file | side | event | file frame | plate (last unloaded / first loaded) "
        "| markers (as detected / plate offset) "
        "| stored plate force: first / last nonzero sample, frames | smallest stored |Fz|, N |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, protocol_name in TRIALS:
        path = DATA / name
        trial = read_trial(path)
        protocol = load_protocol(protocol_name)
        feet = {s: protocol.foot_labels(trial, s) for s in ("right", "left")}
        contacts = plate_contacts(trial, foot_marker_labels=feet)
        ratio, stored = _stored_force(path)
        rate = trial.point_rate_hz
        for side in ("right", "left"):
            mine = [c for c in contacts if c.side == side and not c.mixed]
            markers = detect_events_from_markers(
                trial,
                side,
                foot_marker_labels=feet,
                pelvis_marker_labels=protocol.pelvis_labels(trial),  # type: ignore[arg-type]
            )
            plate_last = np.array([c.start_frame - 1 for c in mine if c.start_frame > 0], dtype=int)
            offset = plate_offset_frames(plate_last, markers.foot_strike_frames, TOLERANCE) or 0
            for kind in ("foot_strike", "foot_off"):
                for frame in np.unique(np.rint(trial.events_of(side, kind) * rate).astype(int)):  # type: ignore[arg-type]
                    if kind == "foot_strike":
                        plate = (_nearest(plate_last, frame), _nearest(plate_last + 1, frame))
                        marker = (
                            _nearest(markers.foot_strike_frames, frame),
                            _nearest(markers.foot_strike_frames + offset, frame),
                        )
                        contact = next((c for c in mine if abs(c.start_frame - frame) <= TOLERANCE), None)
                    else:
                        ends = np.array([c.end_frame for c in mine if c.end_frame < trial.n_frames], dtype=int)
                        plate = (_nearest(ends, frame),) * 2
                        marker = (_nearest(markers.foot_off_frames, frame),) * 2
                        contact = next((c for c in mine if abs(c.end_frame - frame) <= TOLERANCE), None)

                    def show(pair: tuple[int | None, ...], frame: int = int(frame)) -> str:
                        return " / ".join("—" if f is None else f"{f} ({f - frame:+d})" for f in pair)

                    force = ""
                    smallest = ""
                    if contact is not None:
                        fz = stored[contact.plate_index]
                        window = np.arange(
                            max(0, (contact.start_frame - 5) * ratio), min(fz.size, (contact.end_frame + 5) * ratio)
                        )
                        nonzero = window[fz[window] > 0]
                        force = (
                            f"plate {contact.plate_index + 1}: "
                            f"{nonzero[0] / ratio:.2f} / {(nonzero[-1] + 1) / ratio:.2f}"
                        )
                        smallest = f"{fz[nonzero].min():.1f}"
                    print(
                        f"| {Path(name).name} | {side} | {kind.replace('_', ' ')} | {frame} "
                        f"| {show(plate) if contact else '— (off the plates)'} "
                        f"| {show(marker)} | {force} | {smallest} |"
                    )


if __name__ == "__main__":
    main()
