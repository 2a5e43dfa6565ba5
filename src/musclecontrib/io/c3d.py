"""Reader of C3D gait trials (through ezc3d) into a :class:`~musclecontrib.trial.Trial`.

Conventions of :func:`read_c3d` (each checked on the Schreiber & Moissenet 2019 trial
and on synthetic files written with ezc3d):

Reading
    :func:`~musclecontrib.io.c3d_structure.check_structure` walks the header and the
    parameter section in pure Python (refusing what no writer produces, noting the
    oddities that ezc3d must not be trusted with in-process);
    :func:`~musclecontrib.io.c3d_backends.read_samples` reads the markers and analog
    samples with ezc3d, in a child process when the structure is doubtful, else with
    the pure-Python ``c3d`` package (big-endian files; files that ezc3d cannot read or
    reads incompletely). Parameters are always decoded by the pure-Python walk, so
    the metadata do not depend on the reader. Any failure is a
    :class:`~musclecontrib.errors.TrialReadError` naming the file. A C3D file has no
    checksum: a flipped byte inside a stored value (a marker coordinate, an analog
    sample) can only be caught when the value becomes implausible (a force above
    :data:`~musclecontrib.io.forceplates.MAX_PLAUSIBLE_FORCE_N`, a marker farther than
    :data:`MAX_PLAUSIBLE_POSITION_M`); otherwise it is read as it is.

Markers
    POINT:UNITS ``mm``, ``cm`` or ``m`` (spelled out or cut short: ``millimeters``,
    ``mete``); absent or empty, it is read as mm with a note in :attr:`Trial.notes`;
    another unit is a :class:`~musclecontrib.errors.UnitsError`. Positions are
    returned in metres, ``(n_frames, n_markers, 3)``. A sample is NaN where the file
    marks it invalid (residual < 0),
    where all three coordinates are exactly 0 (the legacy "missing" value of several
    writers) or where it is not finite.

Force platforms
    TYPE 1 (Fx, Fy, Fz, CoP x, CoP y, Tz), TYPE 2 (Fx, Fy, Fz, Mx, My, Mz), TYPE 3
    (Kistler, eight channels) and TYPE 4 (six channels and a 6x6 CAL_MATRIX, W = C·V)
    give the force and the moment about the plate's surface centre (mean of the four
    corners), lab frame (:mod:`musclecontrib.io.forceplates`; equal to ezc3d's own
    extraction to 1e-10 on every TYPE 2 and 3 file it reads). With standard plates
    (plate z axis into the floor, Fz < 0 under load) this is the ground reaction on
    the body: in the Schreiber trial its vertical component is positive, peaking at
    666 N (1.01 BW of 67 kg). Other TYPEs raise
    :class:`~musclecontrib.errors.UnknownPlateTypeError`.
    Units: FORCE_PLATFORM:UNITS (N when absent) and POINT:UNITS, checked against
    ANALOG:UNITS of a TYPE 2 plate's channels where those are force or moment units.
    Analog samples are brought to the marker rate by a centred moving average of
    ``r`` samples (``r`` = analog samples per marker frame; for an even ``r`` the window
    has ``r + 1`` taps with half weight at both ends), evaluated at the analog sample
    that coincides with each marker frame; at the ends of the trial the window is
    truncated and renormalised. The force and the moment are averaged (both are linear
    in the measured channels), then the CoP and the free moment are computed from the
    averaged wrench: with ``v`` the upward vertical, ``c`` the plate centre, ``F`` and
    ``M_c``, the CoP is ``p = c + (v × M_c) / (v · F)`` (the point of the horizontal plane
    through ``c`` where the moment is vertical) and the free moment is
    ``((M_c − (p − c) × F) · v) v``. Both are NaN where ``v · F`` is below the threshold.
    A plate whose loaded vertical force points down along the vertical (a file that
    stores the force on the plate) is negated to give the ground reaction.

Lab vertical
    The ``vertical`` argument if given. Otherwise, from the force plates: the mean
    direction (unit vectors, so that a spike cannot dominate) of the force at the marker
    frames where its magnitude exceeds the threshold, snapped to the nearest signed lab
    axis (the ground pushes the body up); without loaded frames, the
    plates' normal (minus the plate z axis from the corners, the C3D convention).
    Otherwise, from the markers: pelvis markers (``*IAS``, ``*IPS``, ``*ASI``, ``*PSI``,
    ``SACR``) above foot markers (``*FCC``, ``*FM1``, ``*FM2``, ``*FM5``, ``*HEE``, ``*TOE``,
    ``*MT1``, ``*MT5``), median over frames, snapped to a signed axis. When both the
    plates and the markers give a vertical and they disagree, the file is refused (pass
    ``vertical`` explicitly).

EMG
    The analog channels that no used force platform lists in FORCE_PLATFORM:CHANNEL and
    whose ANALOG:UNITS is a voltage (``V``, ``mV``, ``uV``/``µV``; an empty unit counts
    as V), or exactly the ``emg_channels`` requested. Returned in volts at the analog
    rate, ``(n_analog_samples, n_emg)``.

Events and first frame
    ``first_frame`` is the C3D number of the first stored frame (1-based, as in the
    file): TRIAL:ACTUAL_START_FIELD when present and positive (32-bit, it survives
    65535 frames), else header word 4. EVENT:TIMES are seconds from capture frame 1
    (the C3D manual: "frame 1 is time 0.0"; BTK reads frame = round(t·rate) + 1), so the
    time from the first stored frame is ``t − (first_frame − 1) / rate``. Labels
    ``Foot Strike``/``Foot Off`` (any suffix digits, case, spaces or underscores; also
    ``Heel Strike``, ``Toe Off``) with contexts ``Right``/``Left`` are kept; others are
    skipped silently.

Subject
    :mod:`musclecontrib.io.c3d_metadata` (SUBJECT, SUBJECTS, PROCESSING; implausible
    values set aside with a note). Keyword arguments override the file's values.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from musclecontrib.errors import TrialReadError, UnitsError
from musclecontrib.io.c3d_backends import read_samples
from musclecontrib.io.c3d_metadata import parse_sex, subject_from_parameters
from musclecontrib.io.c3d_structure import Layout, check_structure, clean_text, long_field, read_bytes
from musclecontrib.io.forceplates import (
    MAX_PLAUSIBLE_FORCE_N,
    SUPPORTED_PLATE_TYPES,
    RawPlate,
    finish_plate,
    length_factor,
    plate_channel_indices,
    plate_types,
    raw_plates,
    to_marker_rate,
)
from musclecontrib.trial import Event, Trial

__all__ = ["read_c3d", "SUPPORTED_PLATE_TYPES", "MAX_PLAUSIBLE_FORCE_N", "MAX_PLAUSIBLE_POSITION_M"]

# Names kept for the tests and callers of the earlier single-module reader.
_RawPlate = RawPlate
_finish_plate = finish_plate
_to_marker_rate = to_marker_rate

#: Larger marker coordinates are refused as corrupt, m.
MAX_PLAUSIBLE_POSITION_M: float = 1.0e3

_VOLTAGE_TO_V = {"": 1.0, "v": 1.0, "volt": 1.0, "volts": 1.0, "mv": 1e-3, "uv": 1e-6, "µv": 1e-6, "μv": 1e-6}

_PELVIS_MARKERS = {"IAS", "IPS", "ASI", "PSI", "ASIS", "PSIS", "SACR", "SACRUM"}
_FOOT_MARKERS = {"FCC", "FM1", "FM2", "FM5", "HEE", "HEEL", "TOE", "MT1", "MT2", "MT5"}

_FOOT_STRIKE_LABELS = {"footstrike", "heelstrike", "footcontact", "initialcontact"}
_FOOT_OFF_LABELS = {"footoff", "toeoff", "footlift"}
_SIDE_CONTEXTS = {"right": "right", "r": "right", "left": "left", "l": "left"}


# --------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------


def read_c3d(
    path: str | Path,
    *,
    force_threshold_n: float = 20.0,
    emg_channels: Sequence[str] | None = None,
    vertical: Sequence[float] | np.ndarray | None = None,
    mass_kg: float | None = None,
    height_m: float | None = None,
    sex: str | None = None,
    leg_length_m: float | Mapping[str, float] | None = None,
    require_vertical: bool = True,
) -> Trial:
    """Read a C3D gait trial.

    Parameters
    ----------
    path
        The ``.c3d`` file.
    force_threshold_n
        Vertical force under which a plate counts as unloaded (CoP and free moment NaN), N.
    emg_channels
        Labels of the analog channels to return as EMG, in this order. None selects the
        channels not used by a force platform whose unit is a voltage.
    vertical
        Upward vertical of the lab frame, ``(3,)`` (normalised here). None determines it
        from the force plates, else from the markers (see the module docstring).
    require_vertical
        False: where neither the plates, the markers nor POINT:Y_SCREEN give the lab
        vertical, assume +Z and say so in :attr:`Trial.notes` (for ``inspect``) instead
        of raising.
    mass_kg, height_m, sex, leg_length_m
        Override the subject's body mass (kg), height (m), sex (``"male"``/``"female"``)
        and leg length (m; one value for both sides or ``{"right": .., "left": ..}``).

    Returns
    -------
    Trial
        Markers ``(n_frames, n_markers, 3)`` m, plates at the marker rate (ground
        reaction on the body, N; CoP, m; free moment along ``vertical``, N·m), raw EMG
        ``(n_analog_samples, n_emg)`` V, events (s from the first stored frame), subject.

    Raises
    ------
    TrialReadError
        The file is missing, truncated, corrupt or inconsistent, or a requested EMG
        channel is absent.
    UnknownPlateTypeError
        A used force platform has a TYPE other than 2, 3 or 4.
    UnitsError
        POINT:UNITS is not ``mm`` or ``m``, or a plate or EMG unit is unknown.

    Examples
    --------
    >>> trial = read_c3d("2014001_C1_01.c3d")  # doctest: +SKIP
    >>> trial.marker("R_IAS").shape  # doctest: +SKIP
    (387, 3)
    """
    path = Path(path)
    threshold = float(force_threshold_n)
    if not math.isfinite(threshold) or threshold < 0:
        raise ValueError(f"force_threshold_n must be a non-negative number, got {force_threshold_n!r}")
    data = read_bytes(path)
    layout = check_structure(path, data)
    types = plate_types(path, layout)  # unsupported TYPEs fail before the samples are read
    samples = read_samples(path, layout)
    notes: list[str] = []
    if samples.reader != "ezc3d":
        notes.append(f"read with the c3d package ({'; '.join(samples.fallback)})")
    notes.extend(f"structure: {doubt}" for doubt in layout.doubts)
    notes.extend(layout.notes)

    point_rate = layout.point_rate_hz
    if not math.isfinite(point_rate) or point_rate <= 0:
        rate = layout.param("POINT", "RATE")
        point_rate = float(rate.numbers()[0]) if rate is not None and rate.numbers().size else float("nan")
    if not math.isfinite(point_rate) or point_rate <= 0:
        raise TrialReadError(f"{path}: invalid point rate {point_rate!r} Hz")
    labels, markers_m = _markers(path, layout, samples.points, notes)
    n_frames = layout.n_frames

    analog = samples.analog
    analog_rate = point_rate * layout.analog_ratio if layout.n_analog > 0 else None

    raw = raw_plates(path, layout, analog, n_frames, notes) if types else []
    try:
        lab_vertical = _lab_vertical(path, vertical, raw, labels, markers_m, threshold)
    except _AmbiguousVertical as error:
        if require_vertical:
            raise
        # inspect: the markers' vertical (a plate storing the action on it rather than
        # the ground reaction is the usual cause), the disagreement noted.
        lab_vertical = error.from_markers
        notes.append(
            f"lab vertical ambiguous: {error.source} gives {error.from_plates.tolist()}, the markers (pelvis above "
            f"feet) give {error.from_markers.tolist()}; the markers' is shown (a plate storing the force on the "
            "plate instead of the ground reaction?)"
        )
    except _NoVertical as error:
        screen_vertical = _screen_vertical(layout)
        if screen_vertical is not None:
            lab_vertical = screen_vertical
            notes.append(f"lab vertical {lab_vertical.tolist()} from POINT:Y_SCREEN (no plate, no pelvis/foot markers)")
        elif require_vertical:
            raise TrialReadError(str(error)) from None
        else:
            lab_vertical = np.array([0.0, 0.0, 1.0])
            notes.append("lab vertical unknown (no plate, no pelvis/foot markers, no POINT:Y_SCREEN): +Z assumed")
    plates = tuple(finish_plate(plate, lab_vertical, threshold) for plate in raw)

    emg_labels, emg_v = _emg(path, layout, types, analog, emg_channels)
    first_frame = _first_frame(layout)
    events = _events(layout, point_rate, first_frame)
    subject, subject_notes = subject_from_parameters(path, layout)
    notes.extend(subject_notes)
    subject = subject.updated(
        source=path,
        mass_kg=None if mass_kg is None else float(mass_kg),
        height_m=None if height_m is None else float(height_m),
        sex=_override_sex(sex),
        leg_length_m=_override_leg_length(leg_length_m),
    )
    return Trial(
        source=path,
        point_rate_hz=point_rate,
        marker_labels=labels,
        markers_m=markers_m,
        vertical=lab_vertical,
        plates=plates,
        analog_rate_hz=analog_rate,
        emg_labels=emg_labels,
        emg_v=emg_v,
        events=events,
        subject=subject,
        first_frame=first_frame,
        analog_labels=tuple(_labels(layout, "ANALOG", analog.shape[1], "unlabeled_analog_")),
        reader=samples.reader,
        notes=tuple(notes),
    )


# --------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------


def _strings(value: str | np.ndarray | Iterable[object] | None) -> list[str]:
    """A parameter's value (text, numbers or a list of either) as a list of strings."""
    if value is None:
        return []
    if isinstance(value, str):
        return [clean_text(value)]
    if isinstance(value, np.ndarray):
        return [f"{v:g}" for v in value.ravel(order="F")]
    return [clean_text(str(v)) for v in value]


def _numbers(value: object) -> np.ndarray:
    if value is None or isinstance(value, (list, str)):
        return np.zeros(0)
    return np.asarray(value, dtype=float).ravel(order="F")


def _labels(layout: Layout, group: str, count: int, fallback: str) -> list[str]:
    """LABELS, LABELS2, ... of a group, padded with ``fallback{i}`` to ``count``."""
    labels = _strings(layout.value(group, "LABELS"))
    suffix = 2
    while len(labels) < count and (more := layout.value(group, f"LABELS{suffix}")) is not None:
        labels.extend(_strings(more))
        suffix += 1
    labels = labels[:count]
    labels.extend(f"{fallback}{i}" for i in range(len(labels), count))
    seen: dict[str, int] = {}
    for i, label in enumerate(labels):  # empty or repeated labels get a unique name
        if not label:
            labels[i] = label = f"{fallback}{i}"
        if label in seen:
            labels[i] = f"{label}#{i}"
        seen.setdefault(label, i)
    return labels


# --------------------------------------------------------------------------------------
# Markers
# --------------------------------------------------------------------------------------


def _markers(path: Path, layout: Layout, points: np.ndarray, notes: list[str]) -> tuple[tuple[str, ...], np.ndarray]:
    n_frames, n_markers = layout.n_frames, points.shape[1]
    if n_markers == 0:
        return (), np.zeros((n_frames, 0, 3))
    units = _strings(layout.value("POINT", "UNITS"))
    unit = units[0] if units else ""
    if unit:
        scale = length_factor(unit)
        if scale is None:
            raise UnitsError(f"{path}: POINT:UNITS is {unit!r}; expected 'mm', 'cm' or 'm'")
    else:
        scale = 1e-3
        notes.append("POINT:UNITS is absent or empty: read as mm")
    xyz = points * scale  # (n_frames, n_markers, 3)
    invalid = ~np.all(np.isfinite(xyz), axis=2) | np.all(xyz == 0.0, axis=2)
    xyz[invalid] = np.nan
    labels = _without_subject_prefix(tuple(_labels(layout, "POINT", n_markers, "unlabeled_point_")), layout, notes)
    far = np.nan_to_num(np.abs(xyz)).max(axis=2) > MAX_PLAUSIBLE_POSITION_M
    if far.any():
        frame, marker = (int(i[0]) for i in np.nonzero(far))
        raise TrialReadError(
            f"{path}: marker {labels[marker]!r} is {np.abs(xyz[frame, marker]).max():.3g} m from the "
            f"origin at frame {frame} (corrupt data or wrong POINT:UNITS)"
        )
    return labels, xyz


def _without_subject_prefix(labels: tuple[str, ...], layout: Layout, notes: list[str]) -> tuple[str, ...]:
    """The marker labels without the subject's name prefix (Vicon Nexus: ``Jane:LASI``).

    Nexus writes the prefixes in SUBJECTS:LABEL_PREFIXES (``"Jane:"``) and, in files
    without that group, labels still carry ``name:`` (taken as a prefix when at least
    half of the labels carry one). One subject's prefix is removed
    from every label that has it (the removal is noted); a label that would then collide
    with another keeps its prefix. Several subjects' prefixes are left as they are, with
    a note (a marker map picks one subject's markers).
    """
    declared = [p for p in _strings(layout.value("SUBJECTS", "LABEL_PREFIXES")) if p]
    # Undeclared, prefixes count when at least half of the labels carry one.
    carried = [label.split(":", 1)[0] + ":" for label in labels if ":" in label[1:]]
    found = sorted(set(carried)) if len(carried) >= len(labels) / 2 else []
    prefixes = [p for p in declared if any(label.startswith(p) for label in labels)] or found
    if not prefixes:
        return labels
    if len(prefixes) > 1:
        notes.append(
            f"marker labels carry several subjects' prefixes ({', '.join(prefixes)}): kept as they are "
            "(select one subject's markers with --marker-map)"
        )
        return labels
    prefix = prefixes[0]
    stripped = [label[len(prefix) :] if label.startswith(prefix) else label for label in labels]
    taken = {label for label in labels if not label.startswith(prefix)}
    out = tuple(
        new if new and (new not in taken and stripped.count(new) == 1) else old
        for old, new in zip(labels, stripped, strict=True)
    )
    kept = sum(1 for old, new in zip(labels, out, strict=True) if old == new and old.startswith(prefix))
    changed = sum(1 for old, new in zip(labels, out, strict=True) if old != new)
    if changed:
        notes.append(
            f"subject prefix {prefix!r} removed from {changed} marker label(s)"
            + (f" ({kept} kept it: the name without it is taken)" if kept else "")
        )
    return out


# --------------------------------------------------------------------------------------
# Lab vertical
# --------------------------------------------------------------------------------------


def _snap(direction: np.ndarray, dominance: float = 0.7) -> np.ndarray | None:
    """The signed lab axis nearest ``direction``, or None if no axis dominates."""
    norm = float(np.linalg.norm(direction))
    if not np.isfinite(norm) or norm == 0:
        return None
    axis = int(np.argmax(np.abs(direction)))
    if abs(direction[axis]) < dominance * norm:
        return None
    snapped = np.zeros(3)
    snapped[axis] = math.copysign(1.0, direction[axis])
    return snapped


def _lab_vertical(
    path: Path,
    vertical: Sequence[float] | np.ndarray | None,
    plates: list[RawPlate],
    labels: tuple[str, ...],
    markers_m: np.ndarray,
    threshold: float,
) -> np.ndarray:
    if vertical is not None:
        v = np.asarray(vertical, dtype=float).reshape(-1)
        norm = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
        if v.shape != (3,) or not np.isfinite(norm) or norm == 0:
            raise ValueError(f"vertical must be a non-zero 3-vector, got {vertical!r}")
        return v / norm
    from_markers = _vertical_from_markers(labels, markers_m)
    from_plates, source = None, ""
    if plates:
        # mean direction (unit vectors: a spike cannot dominate) of the loaded samples
        directions = []
        for plate in plates:
            force = np.nan_to_num(plate.force_n)
            magnitude = np.linalg.norm(force, axis=1)
            strong = magnitude > max(threshold, 1e-9)
            directions.append(force[strong] / magnitude[strong, None])
        stacked = np.vstack(directions)
        from_plates = _snap(stacked.mean(axis=0)) if len(stacked) else None
        source = "the loaded plates' force"
        if from_plates is None:
            from_plates = _snap(sum((p.normal_up for p in plates), np.zeros(3)))
            source = "the plates' normal"
    if from_plates is not None:
        if from_markers is not None and float(from_markers @ from_plates) < 0.5:
            raise _AmbiguousVertical(
                f"{path}: {source} gives the vertical {from_plates.tolist()} but the markers (pelvis "
                f"above feet) give {from_markers.tolist()}; in Python, read_c3d(path, vertical=...) gives the "
                "lab's upward axis",
                from_plates,
                from_markers,
                source,
            )
        return from_plates
    if from_markers is not None:
        return from_markers
    raise _NoVertical(
        f"{path}: cannot determine the lab vertical (no force plate, no pelvis/foot markers, "
        "no POINT:Y_SCREEN): nothing to analyse a gait from; in Python, read_c3d(path, vertical=(0, 0, 1)) "
        "gives the lab's upward axis"
    )


class _NoVertical(Exception):
    """Neither the plates nor the markers give the lab vertical."""


class _AmbiguousVertical(TrialReadError):
    """The plates and the markers give different lab verticals."""

    def __init__(self, message: str, from_plates: np.ndarray, from_markers: np.ndarray, source: str) -> None:
        super().__init__(message)
        self.from_plates, self.from_markers, self.source = from_plates, from_markers, source


def _screen_vertical(layout: Layout) -> np.ndarray | None:
    """The lab vertical from POINT:Y_SCREEN (``+Z``, ``-Y``...: the screen's up axis)."""
    screen = _strings(layout.value("POINT", "Y_SCREEN"))
    text = screen[0].strip().upper() if screen else ""
    if len(text) != 2 or text[0] not in "+-" or text[1] not in "XYZ":
        return None
    axis = np.zeros(3)
    axis["XYZ".index(text[1])] = 1.0 if text[0] == "+" else -1.0
    return axis


def _marker_kind(label: str) -> str:
    name = label.split(":")[-1].upper()
    for core in (name, re.sub(r"^(RIGHT|LEFT|R|L)_?", "", name)):
        if core in _PELVIS_MARKERS:
            return "pelvis"
        if core in _FOOT_MARKERS:
            return "foot"
    return ""


def _vertical_from_markers(labels: tuple[str, ...], markers_m: np.ndarray) -> np.ndarray | None:
    kinds = np.array([_marker_kind(label) for label in labels])
    if not labels or not np.any(kinds == "pelvis") or not np.any(kinds == "foot"):
        return None
    pelvis = markers_m[:, kinds == "pelvis", :]
    foot = markers_m[:, kinds == "foot", :]
    ok = np.any(np.isfinite(pelvis[..., 0]), axis=1) & np.any(np.isfinite(foot[..., 0]), axis=1)
    if not ok.any():
        return None
    with np.errstate(invalid="ignore"):
        diff = _nanmean(pelvis[ok], axis=1) - _nanmean(foot[ok], axis=1)
    return _snap(np.median(diff, axis=0))


def _nanmean(values: np.ndarray, axis: int) -> np.ndarray:
    """Mean ignoring NaN, without the warning of empty slices (those give NaN)."""
    finite = np.isfinite(values)
    count = finite.sum(axis=axis)
    total = np.where(finite, values, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(total / count)


# --------------------------------------------------------------------------------------
# EMG
# --------------------------------------------------------------------------------------


def _emg(
    path: Path, layout: Layout, types: tuple[int, ...], analog: np.ndarray, requested: Sequence[str] | None
) -> tuple[tuple[str, ...], np.ndarray | None]:
    n_channels = analog.shape[1]
    labels = _labels(layout, "ANALOG", n_channels, "unlabeled_analog_")
    units = _strings(layout.value("ANALOG", "UNITS"))
    units = (units + [""] * n_channels)[:n_channels]
    plate_channels: set[int] = set()
    for channels in plate_channel_indices(layout, types):
        plate_channels.update(channels)

    def unit_key(index: int) -> str:
        return re.sub(r"\s", "", units[index]).lower()

    if requested is None:
        chosen = [i for i in range(n_channels) if i not in plate_channels and unit_key(i) in _VOLTAGE_TO_V]
    else:
        chosen = []
        for label in requested:
            if label not in labels:
                available = [labels[i] for i in range(n_channels) if i not in plate_channels]
                raise TrialReadError(
                    f"{path}: EMG channel {label!r} is not in the file (analog channels not used by "
                    f"force plates: {', '.join(available) or 'none'})"
                )
            index = labels.index(label)
            if index in plate_channels:
                raise TrialReadError(f"{path}: channel {label!r} is a force-platform channel, not EMG")
            if unit_key(index) not in _VOLTAGE_TO_V:
                raise UnitsError(f"{path}: EMG channel {label!r} is in {units[index]!r}, not a voltage")
            chosen.append(index)
    if not chosen:
        return (), None
    scale = np.array([_VOLTAGE_TO_V[unit_key(i)] for i in chosen])
    return tuple(labels[i] for i in chosen), analog[:, chosen] * scale[None, :]


# --------------------------------------------------------------------------------------
# First frame and events
# --------------------------------------------------------------------------------------


def _first_frame(layout: Layout) -> int:
    """C3D number (1-based) of the first stored frame."""
    start = layout.param("TRIAL", "ACTUAL_START_FIELD")
    if start is not None and (value := long_field(start)):
        return value
    return max(layout.header_first_frame, 1)


def _event_kind(label: str) -> str | None:
    key = re.sub(r"[\s_\-\d]", "", label).lower()
    if key in _FOOT_STRIKE_LABELS:
        return "foot_strike"
    if key in _FOOT_OFF_LABELS:
        return "foot_off"
    return None


def _events(layout: Layout, point_rate: float, first_frame: int) -> tuple[Event, ...]:
    labels = _strings(layout.value("EVENT", "LABELS"))
    contexts = _strings(layout.value("EVENT", "CONTEXTS"))
    times = layout.value("EVENT", "TIMES")
    if not labels or times is None or isinstance(times, list):
        return ()
    times = np.asarray(times, dtype=float)
    if times.ndim == 1 and times.size == 2 * len(labels) and len(labels) > 1:
        times = times.reshape(2, -1, order="F")  # (minutes, seconds) pairs stored flat (Vicon)
    if times.ndim == 1:
        seconds = times
    elif times.ndim == 2 and times.shape[0] >= 2:
        seconds = times[0] * 60.0 + times[1]  # (minutes, seconds) per event
    elif times.ndim == 2 and times.shape[0] == 1:
        seconds = times[0]
    else:
        return ()
    used_param = _numbers(layout.value("EVENT", "USED"))
    n_used = int(used_param[0]) if used_param.size and np.isfinite(used_param[0]) else len(labels)
    offset = (first_frame - 1) / point_rate
    events = []
    for i in range(min(n_used, len(labels), len(contexts), seconds.size)):
        kind = _event_kind(labels[i])
        side = _SIDE_CONTEXTS.get(contexts[i].strip().lower())
        if kind is None or side is None or not np.isfinite(seconds[i]):
            continue
        events.append(Event(time_s=float(seconds[i]) - offset, side=side, kind=kind))  # type: ignore[arg-type]
    return tuple(sorted(events, key=lambda e: (e.time_s, e.side, e.kind)))


def _override_sex(sex: str | None) -> str | None:
    if sex is None:
        return None
    value = parse_sex(sex)
    if value is None:
        raise ValueError(f"sex must be 'male' or 'female', got {sex!r}")
    return value


def _override_leg_length(leg_length_m: float | Mapping[str, float] | None) -> dict[str, float] | None:
    if leg_length_m is None:
        return None
    if isinstance(leg_length_m, Mapping):
        return {str(side): float(length) for side, length in leg_length_m.items()}
    return {"right": float(leg_length_m), "left": float(leg_length_m)}
