"""Reader of C3D gait trials (through ezc3d) into a :class:`~musclecontrib.trial.Trial`.

Conventions of :func:`read_c3d` (each checked on the Schreiber & Moissenet 2019 trial
and on synthetic files written with ezc3d):

Robustness
    ezc3d 1.7.2 can crash the interpreter (segmentation fault) or loop for ever on a
    corrupt parameter section, and it silently returns fewer frames for a file
    truncated in its data section. Measured on 2014001_C1_01.c3d (every byte of the
    parameter section flipped, header bytes flipped, 3-5 random bytes changed, records'
    structural bytes changed): the crashes and hangs come from a parameter's dimension
    count or group id or name length out of place, a description length of 128 or more
    (ezc3d reads that byte signed), a text parameter without dimensions, an empty
    ``USED``, POINT:SCALE/RATE/FRAMES, ANALOG:GEN_SCALE/RATE or POINT:UNITS, a missing
    or empty ANALOG:SCALE or ANALOG:OFFSET, and a negative or huge ROTATION:RATIO (the
    ROTATION group that ezc3d itself writes). Before
    ezc3d sees the file, :func:`read_c3d` therefore checks its structure in pure
    Python: the header key, the parameter section (records that tile the section
    exactly, each with a printable name, a known data type, at most 7 dimensions, data
    and a description of at most 127 characters inside the record, a group id that names
    a defined group, a terminating record), the agreement of the header with
    POINT:USED, POINT:DATA_START and ANALOG:USED, the values above, the FORCE_PLATFORM
    group (TYPE, CHANNEL, CORNERS, ORIGIN, CAL_MATRIX sizes), the ROTATION group and the
    file size the data section needs; after ezc3d, the number of frames read. Any
    failure is a :class:`~musclecontrib.errors.TrialReadError` naming the file. A C3D
    file has no checksum: a flipped byte inside a stored value (a marker coordinate,
    an analog sample) can only be caught when the value becomes implausible (a force
    above :data:`MAX_PLAUSIBLE_FORCE_N`, a marker farther than
    :data:`MAX_PLAUSIBLE_POSITION_M`); otherwise it is read as it is.

Markers
    POINT:UNITS must be ``mm`` or ``m`` (else :class:`~musclecontrib.errors.UnitsError`);
    positions are returned in metres, ``(n_frames, n_markers, 3)``. A sample is NaN
    where ezc3d marks it invalid (residual < 0, which ezc3d already turns into NaN),
    where all three coordinates are exactly 0 (the legacy "missing" value of several
    writers) or where it is not finite.

Force platforms
    TYPE 2 (six channels Fx, Fy, Fz, Mx, My, Mz), TYPE 3 (Kistler, eight channels) and
    TYPE 4 (six channels and a 6x6 CAL_MATRIX, W = C·V as the C3D manual states) are
    converted by ezc3d into the force and the moment about the plate's surface centre
    (mean of the four corners), lab frame. With standard plates (plate z axis into the
    floor, Fz < 0 under load) this is the ground reaction on the body: in the Schreiber
    trial its vertical component is positive, peaking at 666 N (1.01 BW of 67 kg).
    Other TYPEs raise :class:`~musclecontrib.errors.UnknownPlateTypeError`.
    Units come from ezc3d's ``unit_force``/``unit_moment``/``unit_position`` and are
    checked against ANALOG:UNITS of the plate channels where those are force or moment
    units. Analog samples are brought to the marker rate by a centred moving average of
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
    SUBJECT:LABELS/VALUES/UNITS tables (``age``, ``gender`` 0 woman / 1 man, ``weight``
    kg, ``height`` m, ``R_legLength``, ``L_legLength``), single SUBJECT parameters
    (``MASS``, ``WEIGHT``, ``HEIGHT``, ``GENDER``/``SEX``, ``AGE``) and Vicon's PROCESSING
    group (``Bodymass`` kg, ``Height`` and ``LeftLegLength``/``RightLegLength`` in mm).
    Lengths without a unit are read as m, cm or mm from their size (documented in
    :func:`_length_m`). Keyword arguments override the file's values.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.errors import TrialReadError, UnitsError, UnknownPlateTypeError
from musclecontrib.trial import Event, ForcePlate, Subject, Trial

__all__ = ["read_c3d"]

#: Force-platform TYPEs this reader supports (ezc3d computes their wrench).
SUPPORTED_PLATE_TYPES: tuple[int, ...] = (2, 3, 4)

#: Larger ground-reaction magnitudes are refused as corrupt (about 60 BW of 80 kg), N.
MAX_PLAUSIBLE_FORCE_N: float = 5.0e4

#: Larger marker coordinates are refused as corrupt, m.
MAX_PLAUSIBLE_POSITION_M: float = 1.0e3

#: Parameters whose first value ezc3d 1.7 reads without a check (crash if empty).
_SCALAR_PARAMETERS = frozenset(
    [
        ("POINT", "SCALE"),
        ("POINT", "RATE"),
        ("POINT", "FRAMES"),
        ("ANALOG", "GEN_SCALE"),
        ("ANALOG", "RATE"),
        ("ROTATION", "DATA_START"),
        ("ROTATION", "RATIO"),
        ("ROTATION", "RATE"),
    ]
)

#: Largest ROTATION:RATIO accepted (ezc3d 1.7 loops over frames x ratio).
_MAX_ROTATION_RATIO = 1000

_POSITION_TO_M = {"mm": 1e-3, "m": 1.0}
_PLATE_POSITION_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
_FORCE_TO_N = {"n": 1.0, "kn": 1e3}
_MOMENT_TO_NM = {"nmm": 1e-3, "ncm": 1e-2, "nm": 1.0, "knm": 1e3, "knmm": 1.0}
_VOLTAGE_TO_V = {"": 1.0, "v": 1.0, "mv": 1e-3, "uv": 1e-6, "µv": 1e-6, "μv": 1e-6}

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
    data = _read_bytes(path)
    layout = _check_structure(path, data)
    c3d = _load_with_ezc3d(path, layout)

    point_rate = float(c3d["header"]["points"]["frame_rate"])
    if not math.isfinite(point_rate) or point_rate <= 0:
        raise TrialReadError(f"{path}: invalid point rate {point_rate!r} Hz")
    labels, markers_m = _markers(path, c3d, layout)
    n_frames = markers_m.shape[0]

    ratio = layout.analog_ratio
    analog = np.asarray(c3d["data"]["analogs"], dtype=float)
    analog = analog[0].T if analog.ndim == 3 and analog.shape[1] > 0 else np.zeros((n_frames * ratio, 0))
    analog_rate = float(c3d["header"]["analogs"]["frame_rate"]) if layout.n_analog > 0 else None

    raw_plates = _raw_plates(path, c3d, layout, n_frames)
    lab_vertical = _lab_vertical(path, vertical, raw_plates, labels, markers_m, threshold)
    plates = tuple(_finish_plate(raw, lab_vertical, threshold) for raw in raw_plates)

    emg_labels, emg_v = _emg(path, c3d, layout, analog, emg_channels)
    first_frame = _first_frame(c3d, layout)
    events = _events(c3d, point_rate, first_frame)
    subject = _subject(path, c3d).updated(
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
    )


# --------------------------------------------------------------------------------------
# Structure check (pure Python, before ezc3d)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Param:
    """One parameter record of the file: data type code, dimensions and raw data."""

    type_code: int
    dims: tuple[int, ...]
    raw: bytes
    processor: int

    def numbers(self) -> np.ndarray:
        """Numeric values in file order (Fortran order of ``dims``), float64."""
        if self.type_code == 1:
            return np.frombuffer(self.raw, dtype=np.int8).astype(float)
        if self.type_code == 2:
            return np.frombuffer(self.raw, dtype="<i2").astype(float)
        if self.type_code == 4:
            if self.processor == 85:  # DEC: swap the 16-bit words, then divide by 4
                b = np.frombuffer(self.raw, dtype=np.uint8).reshape(-1, 4)[:, [2, 3, 0, 1]]
                return np.frombuffer(b.tobytes(), dtype="<f4").astype(float) / 4.0
            return np.frombuffer(self.raw, dtype="<f4").astype(float)
        return np.zeros(0)

    def first_int(self, *, unsigned: bool = False) -> int | None:
        """The first value as an integer (16-bit words read unsigned if asked)."""
        values = self.numbers()
        if values.size == 0 or not np.isfinite(values[0]):
            return None
        value = int(round(values[0]))
        if unsigned and self.type_code == 2 and value < 0:
            value += 65536
        return value


@dataclass(frozen=True)
class _Layout:
    """What the header and the parameter section say about the file."""

    processor: int
    n_points: int
    n_analog: int
    analog_ratio: int
    header_first_frame: int
    n_frames: int
    params: dict[tuple[str, str], _Param]
    plate_types: tuple[int, ...]

    def param(self, group: str, name: str) -> _Param | None:
        return self.params.get((group.upper(), name.upper()))


def _read_bytes(path: Path) -> bytes:
    if not path.exists():
        raise TrialReadError(f"{path}: file not found")
    if not path.is_file():
        raise TrialReadError(f"{path}: not a regular file")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise TrialReadError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _check_structure(path: Path, data: bytes) -> _Layout:
    """Validate the header and the parameter section; raise TrialReadError if corrupt."""
    size = len(data)
    if size < 512:
        raise TrialReadError(f"{path}: not a C3D file ({size} bytes, shorter than the 512-byte header)")
    if data[1] != 0x50:
        raise TrialReadError(f"{path}: not a C3D file (header byte 2 is 0x{data[1]:02X}, expected 0x50)")
    param_block = data[0]
    param_start = (param_block - 1) * 512
    if param_block < 2 or param_start + 4 > size:
        raise TrialReadError(f"{path}: corrupt header (parameter section at block {param_block})")
    n_param_blocks = data[param_start + 2]
    processor = data[param_start + 3]
    if processor == 86:
        raise TrialReadError(f"{path}: big-endian (MIPS) C3D files are not supported")
    if processor not in (84, 85):
        raise TrialReadError(f"{path}: corrupt parameter section (processor type {processor})")
    param_end = param_start + 512 * n_param_blocks
    if n_param_blocks < 1 or param_end > size:
        raise TrialReadError(
            f"{path}: truncated or corrupt parameter section ({n_param_blocks} blocks from "
            f"byte {param_start}, file has {size} bytes)"
        )

    def word(index: int) -> int:  # header words, 1-based as in the C3D manual
        return int.from_bytes(data[2 * (index - 1) : 2 * index], "little")

    n_points, analog_total = word(2), word(3)
    first_frame, last_frame = word(4), word(5)
    scale_raw = data[12:16] if processor == 84 else bytes(data[14:16] + data[12:14])
    is_float = struct.unpack("<f", scale_raw)[0] < 0
    data_start, analog_ratio = word(9), word(10)

    params = _walk_parameters(path, data, param_start, param_end, processor)

    def check_equal(group: str, name: str, expected: int, what: str) -> None:
        param = params.get((group, name))
        if param is None:
            return
        value = param.first_int(unsigned=True)
        if value != expected:
            raise TrialReadError(
                f"{path}: corrupt file: the header gives {expected} {what} but {group}:{name} is {value}"
            )

    check_equal("POINT", "USED", n_points, "markers")
    if analog_total:
        if analog_ratio < 1 or analog_total % analog_ratio:
            raise TrialReadError(
                f"{path}: corrupt header ({analog_total} analog samples per frame, "
                f"{analog_ratio} per channel)"
            )
        n_analog = analog_total // analog_ratio
    else:
        n_analog = 0
        analog_ratio = max(analog_ratio, 1)
    check_equal("ANALOG", "USED", n_analog, "analog channels")
    _check_parameter_values(path, params, n_analog)
    if data_start < param_block + n_param_blocks:
        raise TrialReadError(
            f"{path}: corrupt header (data section at block {data_start}, inside the parameter section)"
        )
    check_equal("POINT", "DATA_START", data_start, "as data start block,")

    n_frames = _frame_count(path, params, first_frame, last_frame)
    bytes_per_frame = (4 * n_points + analog_total) * (4 if is_float else 2)
    needed = (data_start - 1) * 512 + n_frames * bytes_per_frame
    if size < needed:
        complete = max(0, (size - (data_start - 1) * 512) // max(bytes_per_frame, 1))
        raise TrialReadError(
            f"{path}: truncated file: {n_frames} frames need {needed} bytes but the file has "
            f"{size} (only {complete} complete frames)"
        )
    _check_rotation_parameters(path, params, n_frames, size, point_rate=_header_rate(data, processor))
    plate_types = _check_plate_parameters(path, params, n_analog)
    return _Layout(
        processor=processor,
        n_points=n_points,
        n_analog=n_analog,
        analog_ratio=analog_ratio,
        header_first_frame=first_frame,
        n_frames=n_frames,
        params=params,
        plate_types=plate_types,
    )


def _check_parameter_values(path: Path, params: dict[tuple[str, str], _Param], n_analog: int) -> None:
    """Values that ezc3d 1.7 uses without a check (each one crashed it when absent)."""
    for (group, name), param in params.items():  # ezc3d 1.7 reads their first value unchecked
        if (group, name) in _SCALAR_PARAMETERS or name == "USED":
            if param.type_code == -1 or param.numbers().size == 0:
                raise TrialReadError(f"{path}: corrupt file: {group}:{name} has no numeric value")
    for group in ("POINT", "FORCE_PLATFORM"):  # ezc3d 1.7 reads UNITS[0] when UNITS has a length
        units = params.get((group, "UNITS"))
        if units is not None and units.dims and units.dims[0] > 0 and math.prod(units.dims[1:]) == 0:
            raise TrialReadError(f"{path}: corrupt file: {group}:UNITS {list(units.dims)} holds no text")
    for name in ("SCALE", "OFFSET"):  # one per channel; ezc3d 1.7 crashes without them
        count = sum(
            (params[("ANALOG", key)].type_code != -1) * params[("ANALOG", key)].numbers().size
            for key in (name, *(f"{name}{i}" for i in range(2, 10)))
            if ("ANALOG", key) in params
        )
        if count < n_analog:
            raise TrialReadError(
                f"{path}: ANALOG:{name} has {count} values for {n_analog} analog channels"
            )


def _walk_parameters(
    path: Path, data: bytes, start: int, end: int, processor: int
) -> dict[tuple[str, str], _Param]:
    """Parse every group and parameter record, checking that each lies in the section."""
    groups: dict[int, str] = {}
    raw_params: list[tuple[int, str, _Param, int]] = []
    pos = start + 4

    def corrupt(why: str, at: int) -> TrialReadError:
        return TrialReadError(f"{path}: corrupt parameter section at byte {at}: {why}")

    while True:
        if pos + 2 > end:
            raise corrupt("the section ends without a terminating record", pos)
        n_name = struct.unpack_from("b", data, pos)[0]
        if n_name == 0:
            break
        gid = struct.unpack_from("b", data, pos + 1)[0]
        n = abs(n_name)
        name_end = pos + 2 + n
        if gid == 0 or name_end + 2 > end:
            raise corrupt(f"record with group id {gid} and a {n}-character name", pos)
        raw_name = data[pos + 2 : name_end]
        if any(b < 0x20 or b > 0x7E for b in raw_name) or not raw_name.strip():
            raise corrupt(f"invalid characters in the name {raw_name!r}", pos)
        name = raw_name.decode("ascii").strip().upper()
        offset = int.from_bytes(data[name_end : name_end + 2], "little")
        next_pos = name_end + offset if offset else None
        body = name_end + 2
        if gid < 0:
            if body + 1 > end:
                raise corrupt(f"group {name} overruns the section", pos)
            description_at = body
        else:
            if body + 2 > end:
                raise corrupt(f"parameter {name} overruns the section", pos)
            type_code = struct.unpack_from("b", data, body)[0]
            n_dims = data[body + 1]
            if type_code not in (-1, 1, 2, 4):
                raise corrupt(f"parameter {name} has an unknown data type {type_code}", pos)
            if n_dims > 7:
                raise corrupt(f"parameter {name} has {n_dims} dimensions (at most 7)", pos)
            if type_code == -1 and n_dims == 0:  # ezc3d 1.7 crashes on these
                raise corrupt(f"text parameter {name} has no dimensions", pos)
            dims = tuple(data[body + 2 : body + 2 + n_dims])
            n_values = math.prod(dims) if n_dims else 1
            data_at = body + 2 + n_dims
            data_end = data_at + n_values * abs(type_code)
            if data_end + 1 > end:
                raise corrupt(f"parameter {name} {list(dims)} overruns the section", pos)
            description_at = data_end
            raw_params.append((gid, name, _Param(type_code, dims, data[data_at:data_end], processor), pos))
        if data[description_at] > 127:  # ezc3d 1.7 reads this byte signed: hangs or crashes
            raise corrupt(f"record {name} has a {data[description_at]}-character description (at most 127)", pos)
        record_end = description_at + 1 + data[description_at]
        if record_end > end or (next_pos is not None and record_end > next_pos):
            raise corrupt(f"record {name} overlaps the next record", pos)
        if next_pos is not None and record_end != next_pos:  # ezc3d requires records to tile
            raise corrupt(f"record {name} ends at byte {record_end}, the next one starts at {next_pos}", pos)
        if gid < 0:
            known = groups.get(-gid)
            if known is not None and known != name:
                raise corrupt(f"group id {-gid} names both {known} and {name}", pos)
            # A group name defined twice under two ids (Vicon writes PROCESSING twice in
            # some files): ezc3d merges them, so do we (parameters are keyed by name).
            groups[-gid] = name
        if next_pos is None:
            break
        if next_pos >= end:  # ezc3d would go on reading in the data section
            raise corrupt(f"record {name} points outside the parameter section", pos)
        pos = next_pos

    params: dict[tuple[str, str], _Param] = {}
    for gid, name, param, at in raw_params:
        group = groups.get(gid)
        if group is None:
            raise corrupt(f"parameter {name} belongs to undefined group {gid}", at)
        params[(group, name)] = param
    return params


def _frame_count(
    path: Path, params: dict[tuple[str, str], _Param], first_frame: int, last_frame: int
) -> int:
    """Number of frames stored (header words 4-5; TRIAL or POINT:FRAMES past 65535)."""
    if last_frame == 65535:
        start, end = params.get(("TRIAL", "ACTUAL_START_FIELD")), params.get(("TRIAL", "ACTUAL_END_FIELD"))
        if start is not None and end is not None:
            s, e = _long_field(start), _long_field(end)
            if s is not None and e is not None and e >= s:
                return e - s + 1
        frames = params.get(("POINT", "FRAMES"))
        if frames is not None and (value := frames.first_int(unsigned=True)):
            return value
    first0 = first_frame - 1 if first_frame else 0
    last0 = last_frame - 1 if last_frame else 0
    if last0 < first0:
        raise TrialReadError(f"{path}: corrupt header (last frame {last_frame} before first frame {first_frame})")
    return last0 - first0 + 1


def _header_rate(data: bytes, processor: int) -> float:
    """Point rate from header words 11-12 (Hz)."""
    raw = data[20:24] if processor == 84 else bytes(data[22:24] + data[20:22])
    rate = struct.unpack("<f", raw)[0] / (1.0 if processor == 84 else 4.0)
    return rate if math.isfinite(rate) else 0.0


def _check_rotation_parameters(
    path: Path, params: dict[tuple[str, str], _Param], n_frames: int, size: int, point_rate: float
) -> None:
    """The ROTATION group (ezc3d reads its USED, DATA_START and RATIO unchecked)."""
    if not any(group == "ROTATION" for group, _ in params):
        return
    values = {}
    for name in ("USED", "DATA_START"):
        param = params.get(("ROTATION", name))
        if param is None:
            raise TrialReadError(f"{path}: corrupt file: ROTATION:{name} is missing")
        values[name] = param.first_int(unsigned=name == "DATA_START")
    ratio_param, rate_param = params.get(("ROTATION", "RATIO")), params.get(("ROTATION", "RATE"))
    if ratio_param is not None:
        ratio = ratio_param.first_int()
    elif rate_param is not None and point_rate > 0:
        ratio = int(round(float(rate_param.numbers()[0]) / point_rate))
    else:
        raise TrialReadError(f"{path}: corrupt file: ROTATION:RATIO (or RATE) is missing")
    used, start = values["USED"], values["DATA_START"]
    if used is None or used < 0 or ratio is None or not 0 <= ratio <= _MAX_ROTATION_RATIO:
        raise TrialReadError(f"{path}: corrupt file: ROTATION:USED {used}, RATIO {ratio}")
    if used and (start is None or start < 1 or (start - 1) * 512 + n_frames * ratio * used * 68 > size):
        raise TrialReadError(
            f"{path}: truncated or corrupt file: {used} rotations x {ratio} per frame from block {start} "
            f"do not fit in {size} bytes"
        )


def _long_field(param: _Param) -> int | None:
    """A 32-bit frame number stored as two unsigned 16-bit words (TRIAL group)."""
    values = param.numbers()
    if values.size < 2 or not np.all(np.isfinite(values[:2])):
        return None
    low, high = (int(v) % 65536 for v in values[:2])
    return high * 65536 + low


def _check_plate_parameters(path: Path, params: dict[tuple[str, str], _Param], n_analog: int) -> tuple[int, ...]:
    """TYPE of each used plate; raise on sizes that ezc3d would misread."""
    used_param = params.get(("FORCE_PLATFORM", "USED"))
    n_used = used_param.first_int() if used_param is not None else 0
    if not n_used:
        return ()
    if n_used < 0:
        raise TrialReadError(f"{path}: FORCE_PLATFORM:USED is {n_used}")

    def values(name: str) -> tuple[np.ndarray, tuple[int, ...]]:
        param = params.get(("FORCE_PLATFORM", name))
        if param is None:
            raise TrialReadError(f"{path}: FORCE_PLATFORM:{name} is missing ({n_used} plates used)")
        return param.numbers(), param.dims

    types, _ = values("TYPE")
    if types.size < n_used:
        raise TrialReadError(f"{path}: FORCE_PLATFORM:TYPE has {types.size} values for {n_used} plates")
    plate_types = tuple(int(t) for t in types[:n_used])
    for number, plate_type in enumerate(plate_types, start=1):
        if plate_type not in SUPPORTED_PLATE_TYPES:
            raise UnknownPlateTypeError(
                f"{path}: force platform {number} has TYPE {plate_type}; only TYPE 2, 3 and 4 are supported"
            )
    channels, channel_dims = values("CHANNEL")
    rows = channel_dims[0] if channel_dims else channels.size
    corners, _ = values("CORNERS")
    origin, _ = values("ORIGIN")
    if corners.size < 12 * n_used or origin.size < 3 * n_used:
        raise TrialReadError(f"{path}: FORCE_PLATFORM:CORNERS or ORIGIN too short for {n_used} plates")
    for index, plate_type in enumerate(plate_types):
        number = index + 1
        needed = 8 if plate_type == 3 else 6
        if rows < needed or channels.size < rows * number:
            raise TrialReadError(
                f"{path}: FORCE_PLATFORM:CHANNEL lists fewer than {needed} channels for plate {number}"
            )
        plate_channels = channels[index * rows : index * rows + needed]
        bad = [int(c) for c in plate_channels if not 1 <= c <= n_analog]
        if bad:
            raise TrialReadError(
                f"{path}: force platform {number} uses analog channel(s) {bad}, the file has {n_analog}"
            )
        if plate_type == 4:
            cal = params.get(("FORCE_PLATFORM", "CAL_MATRIX"))
            if cal is None or len(cal.dims) < 3 or cal.dims[0] != 6 or cal.dims[1] != 6 or cal.dims[2] < number:
                dims = None if cal is None else list(cal.dims)
                raise TrialReadError(
                    f"{path}: force platform {number} is TYPE 4 but FORCE_PLATFORM:CAL_MATRIX is "
                    f"{dims} (expected 6x6x{number} or more)"
                )
    return plate_types


def _load_with_ezc3d(path: Path, layout: _Layout) -> Any:
    """Read with ezc3d (force-platform extraction on); any failure -> TrialReadError."""
    import ezc3d  # imported here: nothing but imports at module import time is heavy

    try:
        c3d = ezc3d.c3d(str(path), extract_forceplat_data=True)
    except Exception as exc:  # ezc3d raises RuntimeError, OSError, ValueError, IndexError...
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise TrialReadError(f"{path}: ezc3d cannot read the file ({message})") from None
    points, analogs = c3d["data"]["points"], c3d["data"]["analogs"]
    if layout.n_points and points.shape[2] != layout.n_frames:
        raise TrialReadError(f"{path}: ezc3d read {points.shape[2]} frames, the file declares {layout.n_frames}")
    if layout.n_analog and analogs.shape[2] != layout.n_frames * layout.analog_ratio:
        raise TrialReadError(
            f"{path}: ezc3d read {analogs.shape[2]} analog samples, the file declares "
            f"{layout.n_frames * layout.analog_ratio}"
        )
    return c3d


# --------------------------------------------------------------------------------------
# Parameters as ezc3d gives them
# --------------------------------------------------------------------------------------


def _group(c3d: Any, group: str) -> dict[str, Any]:
    params = c3d["parameters"]
    for name in params.keys():
        if name.upper() == group.upper():
            return params[name]
    return {}


def _value(c3d: Any, group: str, name: str) -> Any:
    """Value of a parameter (ndarray for numbers, list of str for text), or None."""
    for key, param in _group(c3d, group).items():
        if key.upper() == name.upper() and isinstance(param, dict) and "value" in param:
            return param["value"]
    return None


def _strings(value: Any) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return [value.strip()]
    if isinstance(value, np.ndarray):
        return [str(v).strip() for v in value.ravel(order="F")]
    return [str(v).strip() for v in value]


def _numbers(value: Any) -> np.ndarray:
    if value is None or isinstance(value, (list, str)):
        return np.zeros(0)
    return np.asarray(value, dtype=float).ravel(order="F")


def _labels(c3d: Any, group: str, count: int, fallback: str) -> list[str]:
    """LABELS, LABELS2, ... of a group, padded with ``fallback{i}`` to ``count``."""
    labels = _strings(_value(c3d, group, "LABELS"))
    suffix = 2
    while len(labels) < count and (more := _value(c3d, group, f"LABELS{suffix}")) is not None:
        labels.extend(_strings(more))
        suffix += 1
    labels = labels[:count]
    labels.extend(f"{fallback}{i}" for i in range(len(labels), count))
    return labels


# --------------------------------------------------------------------------------------
# Markers
# --------------------------------------------------------------------------------------


def _markers(path: Path, c3d: Any, layout: _Layout) -> tuple[tuple[str, ...], np.ndarray]:
    points = np.asarray(c3d["data"]["points"], dtype=float)
    n_markers = int(points.shape[1]) if points.ndim == 3 else 0
    n_frames = int(points.shape[2]) if points.ndim == 3 else layout.n_frames
    if n_markers == 0:
        return (), np.zeros((n_frames, 0, 3))
    units = _strings(_value(c3d, "POINT", "UNITS"))
    unit = units[0] if units else ""
    scale = _POSITION_TO_M.get(unit.lower())
    if scale is None:
        raise UnitsError(f"{path}: POINT:UNITS is {unit!r}; expected 'mm' or 'm'")
    xyz = np.transpose(points[:3], (2, 1, 0)) * scale  # (n_frames, n_markers, 3)
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)
    invalid = ~np.all(np.isfinite(xyz), axis=2) | np.all(xyz == 0.0, axis=2)
    if residuals.shape == (1, n_markers, n_frames):
        invalid |= residuals[0].T < 0
    xyz[invalid] = np.nan
    labels = tuple(_labels(c3d, "POINT", n_markers, "unlabeled_point_"))
    far = np.nan_to_num(np.abs(xyz)).max(axis=2) > MAX_PLAUSIBLE_POSITION_M
    if far.any():
        frame, marker = (int(i[0]) for i in np.nonzero(far))
        raise TrialReadError(
            f"{path}: marker {labels[marker]!r} is {np.abs(xyz[frame, marker]).max():.3g} m from the "
            f"origin at frame {frame} (corrupt data or wrong POINT:UNITS)"
        )
    return labels, xyz


# --------------------------------------------------------------------------------------
# Force platforms
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _RawPlate:
    """A plate's wrench at the marker rate before the vertical is known (SI, lab frame)."""

    name: str
    force_n: np.ndarray  # (n_frames, 3)
    moment_centre_nm: np.ndarray  # (n_frames, 3), about ``centre_m``
    centre_m: np.ndarray  # (3,)
    corners_m: np.ndarray  # (4, 3)
    normal_up: np.ndarray  # (3,), minus the plate z axis


def _raw_plates(path: Path, c3d: Any, layout: _Layout, n_frames: int) -> list[_RawPlate]:
    platforms = list(c3d["data"]["platform"]) if "platform" in c3d["data"].keys() else []
    platforms = platforms[: len(layout.plate_types)]
    units = _strings(_value(c3d, "ANALOG", "UNITS"))
    channel_param = layout.param("FORCE_PLATFORM", "CHANNEL")
    channel_rows = channel_param.dims[0] if channel_param is not None and channel_param.dims else 6
    channels = channel_param.numbers() if channel_param is not None else np.zeros(0)
    plates = []
    for index, platform in enumerate(platforms):
        number = index + 1
        force_scale = _unit_factor(path, platform["unit_force"], _FORCE_TO_N, f"force platform {number} force")
        moment_scale = _unit_factor(path, platform["unit_moment"], _MOMENT_TO_NM, f"force platform {number} moment")
        position_scale = _unit_factor(
            path, platform["unit_position"], _PLATE_POSITION_TO_M, f"force platform {number} position"
        )
        plate_type = layout.plate_types[index]
        plate_channels = [int(c) for c in channels[index * channel_rows : index * channel_rows + 6]]
        if plate_type == 2:
            _check_channel_units(path, number, plate_channels, units, platform)
        corners = np.asarray(platform["corners"], dtype=float).T * position_scale  # (4, 3)
        axis_x, axis_y = corners[0] - corners[1], corners[0] - corners[3]
        normal = np.cross(axis_x, axis_y)
        if not np.all(np.isfinite(corners)) or np.linalg.norm(normal) < 1e-9:
            raise TrialReadError(f"{path}: force platform {number} has degenerate CORNERS {corners.tolist()}")
        force = _to_marker_rate(np.asarray(platform["force"], dtype=float).T, layout.analog_ratio, n_frames)
        moment = _to_marker_rate(np.asarray(platform["moment"], dtype=float).T, layout.analog_ratio, n_frames)
        force, moment = force * force_scale, moment * moment_scale
        magnitude = np.linalg.norm(np.nan_to_num(force), axis=1)
        if np.any(magnitude > MAX_PLAUSIBLE_FORCE_N):
            frame = int(np.argmax(magnitude))
            raise TrialReadError(
                f"{path}: force platform {number} gives {magnitude[frame]:.3g} N at frame {frame} "
                f"(more than {MAX_PLAUSIBLE_FORCE_N:g} N: corrupt data or wrong units)"
            )
        plates.append(
            _RawPlate(
                name=f"plate{number}",
                force_n=force,
                moment_centre_nm=moment,
                centre_m=corners.mean(axis=0),
                corners_m=corners,
                normal_up=-normal / np.linalg.norm(normal),
            )
        )
    return plates


def _unit_factor(path: Path, unit: str, table: dict[str, float], what: str) -> float:
    key = re.sub(r"[\s.*·\-]", "", str(unit)).lower()
    factor = table.get(key)
    if factor is None:
        raise UnitsError(f"{path}: unknown unit {unit!r} for the {what}")
    return factor


def _check_channel_units(
    path: Path, number: int, channels: list[int], units: list[str], platform: Mapping[str, Any]
) -> None:
    """ANALOG:UNITS of a TYPE 2 plate's channels must agree with ezc3d's units."""
    expected = [str(platform["unit_force"])] * 3 + [str(platform["unit_moment"])] * 3
    tables = [_FORCE_TO_N] * 3 + [_MOMENT_TO_NM] * 3
    for channel, want, table in zip(channels, expected, tables):
        unit = units[channel - 1] if channel - 1 < len(units) else ""
        key = re.sub(r"[\s.*·\-]", "", unit).lower()
        if key in table and table[key] != table.get(re.sub(r"[\s.*·\-]", "", want).lower()):
            raise UnitsError(
                f"{path}: force platform {number}: analog channel {channel} is in {unit!r} "
                f"but the platform's units imply {want!r}; fix ANALOG:UNITS or POINT:UNITS"
            )


def _to_marker_rate(samples: np.ndarray, ratio: int, n_frames: int) -> np.ndarray:
    """Centred moving average of ``ratio`` analog samples at each marker frame.

    Parameters
    ----------
    samples
        Analog-rate series, ``(n_frames * ratio, k)``.
    ratio
        Analog samples per marker frame.
    n_frames
        Number of marker frames.

    Returns
    -------
    ndarray
        ``(n_frames, k)``: the weighted mean over the window centred on the analog
        sample ``i * ratio`` that coincides with marker frame ``i`` (odd ``ratio``:
        ``ratio`` equal taps; even: ``ratio + 1`` taps, half weight at both ends),
        renormalised where the window runs past the ends.
    """
    samples = np.asarray(samples, dtype=float)
    k = samples.shape[1] if samples.ndim == 2 else 0
    if samples.shape[0] < n_frames * ratio:
        samples = np.vstack([samples, np.full((n_frames * ratio - samples.shape[0], k), np.nan)])
    if ratio <= 1:
        return samples[:n_frames].copy()
    half = ratio // 2
    weights = np.ones(2 * half + 1)
    if ratio % 2 == 0:
        weights[0] = weights[-1] = 0.5
    n = samples.shape[0]
    centres = np.arange(n_frames) * ratio
    offsets = np.arange(-half, half + 1)
    index = centres[:, None] + offsets[None, :]  # (n_frames, taps)
    inside = (index >= 0) & (index < n)
    w = np.where(inside, weights[None, :], 0.0)
    taken = samples[np.clip(index, 0, n - 1)]  # (n_frames, taps, k)
    return np.einsum("ft,ftk->fk", w, taken) / w.sum(axis=1)[:, None]


def _finish_plate(raw: _RawPlate, vertical: np.ndarray, threshold: float) -> ForcePlate:
    """Ground reaction, CoP and free moment of one plate once the vertical is known."""
    force, moment = raw.force_n, raw.moment_centre_nm
    fz = force @ vertical
    strong = np.abs(fz) > threshold
    if strong.any() and np.nanmean(fz[strong]) < 0:  # the file stores the force on the plate
        force, moment, fz = -force, -moment, -fz
    loaded = np.nan_to_num(fz, nan=0.0) > threshold
    cop = np.full(force.shape, np.nan)
    free = np.full(force.shape, np.nan)
    if loaded.any():
        r = np.cross(vertical, moment[loaded]) / fz[loaded, None]
        cop[loaded] = raw.centre_m + r
        tau = np.einsum("fi,i->f", moment[loaded] - np.cross(r, force[loaded]), vertical)
        free[loaded] = tau[:, None] * vertical[None, :]
    return ForcePlate(
        name=raw.name,
        force_n=force,
        cop_m=cop,
        free_moment_nm=free,
        corners_m=raw.corners_m,
        threshold_n=threshold,
    )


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
    plates: list[_RawPlate],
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
            raise TrialReadError(
                f"{path}: {source} gives the vertical {from_plates.tolist()} but the markers (pelvis "
                f"above feet) give {from_markers.tolist()}; pass the lab vertical explicitly"
            )
        return from_plates
    if from_markers is not None:
        return from_markers
    raise TrialReadError(
        f"{path}: cannot determine the lab vertical (no force plate and no pelvis/foot markers); "
        "pass it explicitly"
    )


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
        return total / count


# --------------------------------------------------------------------------------------
# EMG
# --------------------------------------------------------------------------------------


def _emg(
    path: Path, c3d: Any, layout: _Layout, analog: np.ndarray, requested: Sequence[str] | None
) -> tuple[tuple[str, ...], np.ndarray | None]:
    n_channels = analog.shape[1]
    labels = _labels(c3d, "ANALOG", n_channels, "unlabeled_analog_")
    units = _strings(_value(c3d, "ANALOG", "UNITS"))
    units = (units + [""] * n_channels)[:n_channels]
    plate_channels: set[int] = set()
    channel_param = layout.param("FORCE_PLATFORM", "CHANNEL")
    if channel_param is not None and layout.plate_types:
        values = channel_param.numbers()
        rows = channel_param.dims[0] if channel_param.dims else values.size
        for index, plate_type in enumerate(layout.plate_types):
            used = values[index * rows : index * rows + (8 if plate_type == 3 else 6)]
            plate_channels.update(int(c) - 1 for c in used)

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


def _first_frame(c3d: Any, layout: _Layout) -> int:
    """C3D number (1-based) of the first stored frame."""
    start = layout.param("TRIAL", "ACTUAL_START_FIELD")
    if start is not None and (value := _long_field(start)):
        return value
    return max(layout.header_first_frame, 1)


def _event_kind(label: str) -> str | None:
    key = re.sub(r"[\s_\-\d]", "", label).lower()
    if key in _FOOT_STRIKE_LABELS:
        return "foot_strike"
    if key in _FOOT_OFF_LABELS:
        return "foot_off"
    return None


def _events(c3d: Any, point_rate: float, first_frame: int) -> tuple[Event, ...]:
    labels = _strings(_value(c3d, "EVENT", "LABELS"))
    contexts = _strings(_value(c3d, "EVENT", "CONTEXTS"))
    times = _value(c3d, "EVENT", "TIMES")
    if not labels or times is None or isinstance(times, list):
        return ()
    times = np.asarray(times, dtype=float)
    if times.ndim == 1 and times.size == 2 * len(labels) and len(labels) > 1:
        # TIMES (2, n) handed over flattened (ezc3d does for some Vicon files): the
        # (minutes, seconds) pairs follow each other.
        seconds = times[0::2] * 60.0 + times[1::2]
    elif times.ndim == 1:
        seconds = times
    elif times.ndim == 2 and times.shape[0] >= 2:
        seconds = times[0] * 60.0 + times[1]  # (minutes, seconds) per event
    elif times.ndim == 2 and times.shape[0] == 1:
        seconds = times[0]
    else:
        return ()
    used_param = _numbers(_value(c3d, "EVENT", "USED"))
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


# --------------------------------------------------------------------------------------
# Subject
# --------------------------------------------------------------------------------------


def _subject(path: Path, c3d: Any) -> Subject:
    """Anthropometry from SUBJECT tables, single SUBJECT parameters or PROCESSING."""
    entries: dict[str, tuple[Any, str]] = {}  # normalised key -> (value, unit)
    labels = _strings(_value(c3d, "SUBJECT", "LABELS"))
    values = _value(c3d, "SUBJECT", "VALUES")
    if labels and values is not None:
        units = _strings(_value(c3d, "SUBJECT", "UNITS"))
        vals = _strings(values) if isinstance(values, list) else list(_numbers(values))
        for i, label in enumerate(labels[: len(vals)]):
            entries[_key(label)] = (vals[i], units[i] if i < len(units) else "")
    for group in ("SUBJECT", "PROCESSING"):
        for name, param in _group(c3d, group).items():
            if name in ("__METADATA__", "LABELS", "VALUES", "UNITS", "USED") or not isinstance(param, dict):
                continue
            value = param.get("value")
            first = _strings(value)[:1] if isinstance(value, list) else list(_numbers(value)[:1])
            if first:
                unit = "mm" if group == "PROCESSING" and _key(name) in _LENGTH_KEYS else ""
                entries.setdefault(_key(name), (first[0], unit))

    def number(keys: tuple[str, ...]) -> tuple[float | None, str]:
        for key in keys:
            if key in entries:
                value, unit = entries[key]
                try:
                    result = float(value)
                except (TypeError, ValueError):
                    continue
                if math.isfinite(result) and result > 0:
                    return result, unit
        return None, ""

    mass, mass_unit = number(("weight", "mass", "bodymass", "bodyweight"))
    if mass is not None and mass_unit.strip().lower() == "g":
        mass /= 1000.0
    height, height_unit = number(("height", "bodyheight", "stature"))
    age, _ = number(("age",))
    legs: dict[str, float] = {}
    for side, keys in (("right", _RIGHT_LEG_KEYS), ("left", _LEFT_LEG_KEYS)):
        length, unit = number(keys)
        if length is None:
            length, unit = number(("leglength",))
        if length is not None and (metres := _length_m(length, unit, typical_m=0.9)) is not None:
            legs[side] = metres
    return Subject(
        mass_kg=mass,
        height_m=None if height is None else _length_m(height, height_unit, typical_m=1.7),
        sex=_sex(entries.get("gender", entries.get("sex", (None, "")))[0]),
        leg_length_m=legs,
        age_years=age,
    )


_RIGHT_LEG_KEYS = ("rleglength", "rightleglength", "leglengthright", "leglengthr")
_LEFT_LEG_KEYS = ("lleglength", "leftleglength", "leglengthleft", "leglengthl")
_LENGTH_KEYS = frozenset(("height", "bodyheight", "leglength", *_RIGHT_LEG_KEYS, *_LEFT_LEG_KEYS))


def _key(name: str) -> str:
    return re.sub(r"[\s_\-]", "", name).lower()


def _length_m(value: float, unit: str, typical_m: float) -> float | None:
    """A length in metres: from its unit if stated, else from its size.

    Without a unit, ``value < 3 * typical_m`` is read as metres, ``< 300 * typical_m``
    as centimetres and larger values as millimetres (a 1.7 m height: < 5.1 -> m,
    < 510 -> cm, else mm).
    """
    factor = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}.get(unit.strip().lower())
    if factor is None:
        factor = 1.0 if value < 3 * typical_m else (1e-2 if value < 300 * typical_m else 1e-3)
    return value * factor


def _sex(value: Any) -> str | None:
    if value is None:
        return None
    if isinstance(value, (int, float, np.floating, np.integer)):
        return {0: "female", 1: "male"}.get(int(value)) if float(value) in (0.0, 1.0) else None
    text = str(value).strip().lower()
    if text in ("0", "1"):
        return "female" if text == "0" else "male"
    if text in ("m", "male", "man", "h", "homme", "masculin"):
        return "male"
    if text in ("f", "female", "woman", "w", "femme", "feminin", "féminin"):
        return "female"
    return None


def _override_sex(sex: str | None) -> str | None:
    if sex is None:
        return None
    value = _sex(sex)
    if value is None:
        raise ValueError(f"sex must be 'male' or 'female', got {sex!r}")
    return value


def _override_leg_length(leg_length_m: float | Mapping[str, float] | None) -> dict[str, float] | None:
    if leg_length_m is None:
        return None
    if isinstance(leg_length_m, Mapping):
        return {str(side): float(length) for side, length in leg_length_m.items()}
    return {"right": float(leg_length_m), "left": float(leg_length_m)}
