"""Structure of a C3D file, read in pure Python before any C3D library sees it.

ezc3d 1.7.2 can crash the interpreter (segmentation fault) or loop for ever on a
corrupt parameter section, and it silently returns fewer frames for a file truncated
in its data section. Measured on 2014001_C1_01.c3d (every byte of the parameter section
flipped, header bytes flipped, 3-5 random bytes changed, records' structural bytes
changed): the crashes and hangs come from a parameter's dimension count or group id or
name length out of place, a description length of 128 or more (ezc3d reads that byte
signed), a text parameter without dimensions, an empty ``USED``, POINT:SCALE/RATE/FRAMES,
ANALOG:GEN_SCALE/RATE or POINT:UNITS, a missing or empty ANALOG:SCALE or ANALOG:OFFSET,
and a negative or huge ROTATION:RATIO.

But real writers produce some of the same layouts without any corruption (measured on
the 21 files of ``c3d_corpus``: a group defined twice, a parameter of an undefined
group, a description longer than its record, records that do not tile, a parameter
section longer than its declared block count, or none at all, a data section starting
inside the declared parameter section, text where a number is expected). A pure-Python
walk cannot tell those from corruption, so :func:`check_structure` sorts its findings:

- **refusals** (:class:`~musclecontrib.errors.TrialReadError`): what no writer
  produces and no reader can read: not a C3D key, a header or parameter section past
  the end of the file, a record name with non-printable bytes, an unknown data type,
  more than 7 dimensions, a group id 0 before the end of the section, a record that
  runs past the end of the file, the header and POINT:USED / ANALOG:USED /
  POINT:DATA_START disagreeing, a data section too short for the declared frames;
- **doubts** (:attr:`Layout.doubts`, one sentence each): the layouts above, and the
  values ezc3d reads unchecked. The reader (:mod:`musclecontrib.io.c3d_backends`)
  then parses with ezc3d in a child process with a timeout, so that a crash or a hang
  costs the child only, and falls back to the pure-Python ``c3d`` package.

Byte orders: Intel (processor 84), DEC (85; floats with swapped 16-bit words and a
factor 4) and SGI/MIPS big-endian (86). Parameters are decoded here for every byte
order (:meth:`Parameter.value`), so that the metadata do not depend on the library
that reads the samples.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.errors import TrialReadError

__all__ = ["Layout", "Parameter", "check_structure", "read_bytes", "long_field"]

#: Processor codes of the parameter section.
INTEL, DEC, MIPS = 84, 85, 86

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

#: Largest ROTATION:RATIO that ezc3d is given in-process (it loops over frames x ratio).
_MAX_ROTATION_RATIO = 1000


def clean_text(text: str) -> str:
    """A C3D text value without its padding: spaces and NUL bytes at either end (writers
    pad with either; ezc3d trims both: ``'mm\\x00\\x00'`` is ``'mm'``)."""
    return text.strip(" \t\r\n\x00")


def _dec_floats(raw: bytes) -> np.ndarray:
    """DEC (VAX F) floats: swap the 16-bit words, read as IEEE, divide by 4."""
    b = np.frombuffer(raw, dtype=np.uint8).reshape(-1, 4)[:, [2, 3, 0, 1]]
    return np.frombuffer(b.tobytes(), dtype="<f4").astype(float) / 4.0


@dataclass(frozen=True)
class Parameter:
    """One parameter record: data type code (-1 text, 1 byte, 2 int16, 4 float), dims, raw data."""

    type_code: int
    dims: tuple[int, ...]
    raw: bytes
    processor: int

    def numbers(self) -> np.ndarray:
        """Numeric values in file order (Fortran order of ``dims``), float64 (empty for text)."""
        big = self.processor == MIPS
        if self.type_code == 1:
            return np.frombuffer(self.raw, dtype=np.int8).astype(float)
        if self.type_code == 2:
            return np.frombuffer(self.raw, dtype=">i2" if big else "<i2").astype(float)
        if self.type_code == 4:
            if self.processor == DEC:
                return _dec_floats(self.raw)
            return np.frombuffer(self.raw, dtype=">f4" if big else "<f4").astype(float)
        return np.zeros(0)

    def strings(self) -> list[str]:
        """Text values (``dims[0]`` characters each), stripped; numbers as text otherwise."""
        if self.type_code != -1:
            return [f"{v:g}" for v in self.numbers()]
        if not self.dims:
            return [clean_text(self.raw.decode("latin-1"))] if self.raw else []
        width = self.dims[0]
        if width == 0:
            return []
        text = self.raw.decode("latin-1")
        return [clean_text(text[i : i + width]) for i in range(0, len(text), width)]

    def value(self) -> Any:
        """The value as ezc3d gives it: list of str for text, else ndarray shaped by ``dims``."""
        if self.type_code == -1:
            return self.strings()
        values = self.numbers()
        if len(self.dims) > 1 and values.size == math.prod(self.dims):
            return values.reshape(self.dims, order="F")
        return values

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
class Layout:
    """What the header and the parameter section say about the file.

    Attributes
    ----------
    processor
        84 Intel, 85 DEC, 86 MIPS (big-endian).
    n_points, n_analog, analog_ratio
        Markers, analog channels, analog samples per marker frame (header).
    header_first_frame, n_frames
        First frame number of the header (1-based) and the number of frames stored.
    point_rate_hz, point_scale, is_float, data_start_block
        Header words 11-12, 7-8 and 9.
    params
        ``{(GROUP, NAME): Parameter}``; the first definition wins when one is repeated.
    doubts
        Layouts that a writer may produce but that ezc3d must not be trusted with
        in-process (see the module docstring).
    hazards
        The doubts that made ezc3d 1.7.2 crash or hang in the measurements above
        (a description of 128 characters or more, a text parameter without
        dimensions, an empty USED or scalar, a UNITS without text, missing ANALOG:SCALE
        or OFFSET values, a bad ROTATION group): ezc3d is not tried at all.
    conflicts
        Parameters defined more than once with different values (a group defined
        twice): the first definition is in ``params``, but its value is doubtful.
    notes
        How disagreements between the header and the parameters were resolved (the
        parameters win, as ezc3d resolves them), for the trial's notes.
    parameter_blocks, parameter_blocks_used
        The block count the parameter section declares (byte 3 of its first block) and
        the blocks its records fill (more when records run past the declared end: ezc3d
        follows the records, the ``c3d`` package stops at the declared count, so it is
        given the count the records need; see :mod:`musclecontrib.io.c3d_backends`).
    """

    processor: int
    n_points: int
    n_analog: int
    analog_ratio: int
    header_first_frame: int
    n_frames: int
    point_rate_hz: float
    point_scale: float
    is_float: bool
    data_start_block: int
    params: dict[tuple[str, str], Parameter]
    doubts: tuple[str, ...]
    hazards: tuple[str, ...] = ()
    conflicts: frozenset[tuple[str, str]] = frozenset()
    notes: tuple[str, ...] = ()
    parameter_blocks: int = 0
    parameter_blocks_used: int = 0

    def param(self, group: str, name: str) -> Parameter | None:
        """A parameter, or None."""
        return self.params.get((group.upper(), name.upper()))

    def value(self, group: str, name: str) -> Any:
        """A parameter's value (:meth:`Parameter.value`), or None."""
        param = self.param(group, name)
        return None if param is None else param.value()

    def group(self, group: str) -> dict[str, Parameter]:
        """``{NAME: Parameter}`` of one group (empty if absent)."""
        wanted = group.upper()
        return {name: p for (g, name), p in self.params.items() if g == wanted}

    @property
    def byte_order(self) -> str:
        """``"big-endian"`` (MIPS) or ``"little-endian"``."""
        return "big-endian" if self.processor == MIPS else "little-endian"


def read_bytes(path: Path) -> bytes:
    """The file's bytes, or a :class:`TrialReadError` naming it."""
    if not path.exists():
        raise TrialReadError(f"{path}: file not found")
    if not path.is_file():
        raise TrialReadError(f"{path}: not a regular file")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise TrialReadError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _float(raw: bytes, processor: int) -> float:
    if processor == MIPS:
        return float(struct.unpack(">f", raw)[0])
    if processor == DEC:
        return float(_dec_floats(raw)[0])
    return float(struct.unpack("<f", raw)[0])


def check_structure(path: Path, data: bytes) -> Layout:
    """Walk the header and the parameter section (see the module docstring).

    Raises
    ------
    TrialReadError
        For the refusals of the module docstring; doubts are returned in the layout.
    """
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
    if processor not in (INTEL, DEC, MIPS):
        raise TrialReadError(f"{path}: corrupt parameter section (processor type {processor})")
    doubts: list[str] = []
    param_end = param_start + 512 * n_param_blocks
    if param_end > size:
        raise TrialReadError(
            f"{path}: truncated or corrupt parameter section ({n_param_blocks} blocks from "
            f"byte {param_start}, file has {size} bytes)"
        )
    if n_param_blocks < 1:
        doubts.append("the parameter section declares 0 blocks")
    order = ">" if processor == MIPS else "<"

    def word(index: int) -> int:  # header words, 1-based as in the C3D manual
        return int(struct.unpack_from(f"{order}H", data, 2 * (index - 1))[0])

    n_points, analog_total = word(2), word(3)
    first_frame, last_frame = word(4), word(5)
    point_scale = _float(data[12:16], processor)
    is_float = point_scale < 0
    data_start, analog_ratio = word(9), word(10)
    header_rate = _float(data[20:24], processor)

    conflicts: set[tuple[str, str]] = set()
    params, walk_end = _walk_parameters(
        path, data, param_start, max(param_end, param_start + 4), processor, (data_start - 1) * 512, doubts, conflicts
    )

    notes: list[str] = []

    def parameter_int(group: str, name: str) -> int | None:
        param = params.get((group, name))
        if param is None or param.type_code == -1:
            return None
        return param.first_int(unsigned=True)

    def check_equal(group: str, name: str, expected: int, what: str) -> None:
        value = parameter_int(group, name)
        if value is not None and value != expected:
            raise TrialReadError(
                f"{path}: corrupt file: the header gives {expected} {what} but {group}:{name} is {value}"
            )

    # Header and parameters disagreeing on the marker count: the parameters win, as
    # ezc3d resolves it (it overwrites the header's count with POINT:USED), unless only
    # the header's count lays the frames out to the file's size (ezc3d would then read
    # every frame shifted).
    point_used = parameter_int("POINT", "USED")
    if point_used is not None and point_used != n_points:
        frames = _frame_count(path, params, first_frame, last_frame)

        def fits(count: int) -> bool:
            needed = (data_start - 1) * 512 + frames * (4 * count + analog_total) * (4 if is_float else 2)
            return needed <= size < needed + 512

        if fits(n_points) and not fits(point_used):
            notes.append(
                f"the header gives {n_points} markers, POINT:USED {point_used}: the header's count used, the only "
                "one that fits the file's size"
            )
        else:
            notes.append(f"the header gives {n_points} markers, POINT:USED {point_used}: POINT:USED used (as ezc3d)")
            n_points = point_used
    analog_used = parameter_int("ANALOG", "USED")
    if analog_total:
        if (
            analog_ratio < 1
            or analog_total % analog_ratio
            or (analog_used and analog_total // analog_ratio != analog_used)
        ):
            # Header word 10 disagrees with word 3: the samples per channel from the
            # parameters (word 3 / ANALOG:USED), as ezc3d reads such files.
            if analog_used and analog_total % analog_used == 0:
                ratio = analog_total // analog_used
                notes.append(
                    f"the header gives {analog_total} analog samples per frame and {analog_ratio} per channel, "
                    f"ANALOG:USED {analog_used}: read as {ratio} samples per channel (as ezc3d)"
                )
                analog_ratio = ratio
            else:
                raise TrialReadError(
                    f"{path}: corrupt header ({analog_total} analog samples per frame, "
                    f"{analog_ratio} per channel, ANALOG:USED {analog_used})"
                )
        n_analog = analog_total // analog_ratio
    else:
        n_analog = 0
        analog_ratio = max(analog_ratio, 1)
    check_equal("ANALOG", "USED", n_analog, "analog channels")
    _doubt_parameter_values(params, n_analog, doubts)
    if data_start < 2 or (data_start - 1) * 512 > size:
        raise TrialReadError(f"{path}: corrupt header (data section at block {data_start})")
    if data_start < param_block + n_param_blocks:
        doubts.append(f"the data section starts at block {data_start}, inside the declared parameter section")
    start_param = params.get(("POINT", "DATA_START"))
    if start_param is not None and start_param.first_int(unsigned=True) == 0:
        doubts.append(f"POINT:DATA_START is 0 (the header gives block {data_start})")
    else:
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
    _doubt_rotation(params, n_frames, size, header_rate, doubts)
    return Layout(
        processor=processor,
        n_points=n_points,
        n_analog=n_analog,
        analog_ratio=analog_ratio,
        header_first_frame=first_frame,
        n_frames=n_frames,
        point_rate_hz=header_rate if math.isfinite(header_rate) else 0.0,
        point_scale=point_scale,
        is_float=is_float,
        data_start_block=data_start,
        params=params,
        doubts=tuple(d.lstrip("!") for d in doubts),
        hazards=tuple(d.lstrip("!") for d in doubts if d.startswith("!")),
        notes=tuple(notes),
        conflicts=frozenset(conflicts),
        parameter_blocks=n_param_blocks,
        parameter_blocks_used=max(n_param_blocks, -(-(walk_end - param_start) // 512)),
    )


def _doubt_parameter_values(params: dict[tuple[str, str], Parameter], n_analog: int, doubts: list[str]) -> None:
    """Values that ezc3d 1.7 uses without a check (each one crashed it when absent)."""
    for (group, name), param in params.items():
        if (group, name) in _SCALAR_PARAMETERS or name == "USED":
            if param.type_code == -1:
                doubts.append(f"{group}:{name} is text ({' '.join(param.strings())!r}), not a number")
            elif param.numbers().size == 0:
                doubts.append(f"!{group}:{name} has no value")
    for group in ("POINT", "FORCE_PLATFORM"):  # ezc3d 1.7 reads UNITS[0] when UNITS has a length
        units = params.get((group, "UNITS"))
        if units is not None and units.dims and units.dims[0] > 0 and math.prod(units.dims[1:]) == 0:
            doubts.append(f"!{group}:UNITS {list(units.dims)} holds no text")
    for name in ("SCALE", "OFFSET"):  # one per channel; ezc3d 1.7 crashes without them
        count = sum(
            (params[("ANALOG", key)].type_code != -1) * params[("ANALOG", key)].numbers().size
            for key in (name, *(f"{name}{i}" for i in range(2, 10)))
            if ("ANALOG", key) in params
        )
        if count < n_analog:
            doubts.append(f"!ANALOG:{name} has {count} values for {n_analog} analog channels")


def _walk_parameters(
    path: Path,
    data: bytes,
    start: int,
    end: int,
    processor: int,
    data_section: int,
    doubts: list[str],
    conflicts: set[tuple[str, str]],
) -> tuple[dict[tuple[str, str], Parameter], int]:
    """Parse every group and parameter record; refusals raise, oddities go to ``doubts``.

    ``end`` is the declared end of the section; records may run past it (a doubt) as
    long as they stay inside the file. ``data_section`` is the data section's first byte
    (header word 9). Returns the parameters and the byte where the walk ended (after
    the last record, or at the terminating record).

    A record whose next-record offset points into the data section (``>= data_section``)
    or past the file, with nothing but zeros between its end and the data section, is
    the last record (a doubt, not a refusal): old SGI writers count the last offset to
    the end of the section. The ``c3d`` package reads such a file (it stops at the
    declared block count); ezc3d 1.7 refuses it ("format is not standard"), since it
    follows the offset into the samples; we resolve the disagreement as the ``c3d``
    package does: a parameter record cannot start inside the data section.
    """
    size = len(data)
    order = ">" if processor == MIPS else "<"
    groups: dict[int, str] = {}
    raw_params: list[tuple[int, str, Parameter]] = []
    pos = start + 4
    if end <= start + 4:  # no declared block: nothing to walk
        return {}, start

    def corrupt(why: str, at: int) -> TrialReadError:
        return TrialReadError(f"{path}: corrupt parameter section at byte {at}: {why}")

    def doubt(why: str, at: int) -> None:
        mark = "!" if why.startswith("!") else ""
        doubts.append(f"{mark}parameter section at byte {at}: {why.lstrip('!')}")

    past_end_noted = False
    seen = 0
    while True:
        seen += 1
        if pos + 2 > size or seen > 100_000:
            raise corrupt("the section ends without a terminating record", pos)
        if pos + 2 > end and not past_end_noted:
            doubt("records run past the declared end of the section", pos)
            past_end_noted = True
        n_name = struct.unpack_from("b", data, pos)[0]
        gid = struct.unpack_from("b", data, pos + 1)[0]
        if n_name == 0 or gid == 0:
            if n_name != 0 and gid == 0 and pos + 2 <= end - 2 and data[pos + 2 : end].strip(b"\x00"):
                raise corrupt(f"record with group id 0 and a {abs(n_name)}-character name", pos)
            break
        n = abs(n_name)
        name_end = pos + 2 + n
        if name_end + 2 > size:
            raise corrupt(f"record with group id {gid} and a {n}-character name", pos)
        raw_name = data[pos + 2 : name_end]
        if any(b < 0x20 or b > 0x7E for b in raw_name) or not raw_name.strip():
            raise corrupt(f"invalid characters in the name {raw_name!r}", pos)
        name = raw_name.decode("ascii").strip().upper()
        offset = int(struct.unpack_from(f"{order}H", data, name_end)[0])
        next_pos = name_end + offset if offset else None
        body = name_end + 2
        if gid < 0:
            if body + 1 > size:
                raise corrupt(f"group {name} overruns the file", pos)
            description_at = body
        else:
            if body + 2 > size:
                raise corrupt(f"parameter {name} overruns the file", pos)
            type_code = struct.unpack_from("b", data, body)[0]
            n_dims = data[body + 1]
            if type_code not in (-1, 1, 2, 4):
                raise corrupt(f"parameter {name} has an unknown data type {type_code}", pos)
            if n_dims > 7:
                raise corrupt(f"parameter {name} has {n_dims} dimensions (at most 7)", pos)
            if type_code == -1 and n_dims == 0:  # ezc3d 1.7 crashes on these
                doubt(f"!text parameter {name} has no dimensions", pos)
            dims = tuple(data[body + 2 : body + 2 + n_dims])
            n_values = math.prod(dims) if n_dims else 1
            data_at = body + 2 + n_dims
            data_end = data_at + n_values * abs(type_code)
            if data_end + 1 > size:
                raise corrupt(f"parameter {name} {list(dims)} overruns the file", pos)
            if data_end + 1 > end and not past_end_noted:
                doubt(f"parameter {name} {list(dims)} runs past the declared end of the section", pos)
                past_end_noted = True
            description_at = data_end
            raw_params.append((gid, name, Parameter(type_code, dims, data[data_at:data_end], processor)))
        n_description = data[description_at]
        record_end = description_at + 1 + n_description
        if n_description > 127:  # ezc3d 1.7 reads this byte signed: hangs or crashes
            doubt(f"!record {name} has a {n_description}-character description (ezc3d reads at most 127)", pos)
        if next_pos is not None and record_end > next_pos:
            doubt(f"the description of record {name} runs into the next record", pos)
        elif next_pos is not None and record_end != next_pos and next_pos < data_section:
            doubt(f"record {name} ends at byte {record_end}, the next one starts at {next_pos}", pos)
        if gid < 0:
            known = groups.get(-gid)
            if known is not None and known != name:
                doubt(f"group id {-gid} names both {known} and {name}", pos)
            elif known is None and name in groups.values():
                doubt(f"group {name} is defined twice", pos)
            groups.setdefault(-gid, name)
        if next_pos is None:
            pos = record_end
            break
        if next_pos >= data_section > record_end and not data[record_end:data_section].strip(b"\x00"):
            doubt(
                f"the last record {name} points to byte {next_pos}, past the parameter section (the data start "
                f"at byte {data_section}): the section ends after it",
                pos,
            )
            pos = record_end
            break
        if next_pos <= pos:
            raise corrupt(f"record {name} points back to byte {next_pos}", pos)
        if next_pos >= size:
            raise corrupt(f"record {name} points outside the file", pos)
        pos = next_pos

    params: dict[tuple[str, str], Parameter] = {}
    undefined: set[int] = set()
    for gid, name, param in raw_params:
        group = groups.get(gid)
        if group is None:
            undefined.add(gid)
            continue
        first = params.setdefault((group, name), param)
        if first is not param and (first.raw != param.raw or first.dims != param.dims):
            conflicts.add((group, name))
    for gid in sorted(undefined):
        doubts.append(f"parameters belong to the undefined group {gid} (ignored)")
    return params, pos


def _frame_count(path: Path, params: dict[tuple[str, str], Parameter], first_frame: int, last_frame: int) -> int:
    """Number of frames stored (header words 4-5; TRIAL or POINT:FRAMES past 65535)."""
    if last_frame == 65535:
        start, end = params.get(("TRIAL", "ACTUAL_START_FIELD")), params.get(("TRIAL", "ACTUAL_END_FIELD"))
        if start is not None and end is not None:
            s, e = long_field(start), long_field(end)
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


def _doubt_rotation(
    params: dict[tuple[str, str], Parameter], n_frames: int, size: int, point_rate: float, doubts: list[str]
) -> None:
    """The ROTATION group (ezc3d reads its USED, DATA_START and RATIO unchecked)."""
    if not any(group == "ROTATION" for group, _ in params):
        return
    values = {}
    for name in ("USED", "DATA_START"):
        param = params.get(("ROTATION", name))
        if param is None:
            doubts.append(f"!ROTATION:{name} is missing")
            return
        values[name] = param.first_int(unsigned=name == "DATA_START")
    ratio_param, rate_param = params.get(("ROTATION", "RATIO")), params.get(("ROTATION", "RATE"))
    if ratio_param is not None:
        ratio = ratio_param.first_int()
    elif rate_param is not None and point_rate > 0 and rate_param.numbers().size:
        ratio = int(round(float(rate_param.numbers()[0]) / point_rate))
    else:
        doubts.append("!ROTATION:RATIO (or RATE) is missing")
        return
    used, start = values["USED"], values["DATA_START"]
    if used is None or used < 0 or ratio is None or not 0 <= ratio <= _MAX_ROTATION_RATIO:
        doubts.append(f"!ROTATION:USED {used}, RATIO {ratio}")
    elif used and (start is None or start < 1 or (start - 1) * 512 + n_frames * ratio * used * 68 > size):
        doubts.append(f"!{used} rotations x {ratio} per frame from block {start} do not fit in {size} bytes")


def long_field(param: Parameter) -> int | None:
    """A 32-bit frame number stored as two unsigned 16-bit words (TRIAL group)."""
    values = param.numbers()
    if values.size < 2 or not np.all(np.isfinite(values[:2])):
        return None
    low, high = (int(v) % 65536 for v in values[:2])
    return high * 65536 + low
