"""Defects written into real C3D files of ../shared/data/c3d_corpus, for the reader's
tests: each function takes a file's bytes and returns them with one defect that files
from other labs and vendors carry (issue 20).

The value editors (:func:`set_int16`, :func:`scale_floats`, :func:`set_header_word`)
take Intel (processor 84) files; :func:`to_sgi` turns an Intel file into its SGI/MIPS
big-endian (processor 86) twin, and the record editors (:func:`lock_names`,
:func:`end_at_last_parameter`, :func:`last_offset_past_section`,
:func:`set_parameter_blocks`) take either byte order."""

from __future__ import annotations

import math
import struct

import numpy as np

INTEL, MIPS = 84, 86


def _parameter_start(data: bytes) -> int:
    return (data[0] - 1) * 512


def _order(data: bytes) -> str:
    processor = data[_parameter_start(data) + 3]
    if processor not in (INTEL, MIPS):
        raise ValueError(f"only Intel (84) or SGI/MIPS (86) C3D files, not processor {processor}")
    return ">" if processor == MIPS else "<"


def walk_records(data: bytes) -> list[dict[str, int]]:
    """Every group and parameter record in the order of the chain: ``{"start", "n_name",
    "gid", "offset_at", "next", ...}`` (``next`` 0 on a record whose offset is 0);
    parameters also have ``"type", "n_dims", "dims_at", "data_at"``. Byte offsets in
    ``data``; Intel or SGI files."""
    order = _order(data)
    records: list[dict[str, int]] = []
    pos = _parameter_start(data) + 4
    while pos + 2 <= len(data):
        n_name, gid = struct.unpack_from("bb", data, pos)
        if n_name == 0 or gid == 0:
            break
        at = pos + 2 + abs(n_name)
        offset = struct.unpack_from(f"{order}h", data, at)[0]
        record = {"start": pos, "n_name": n_name, "gid": gid, "offset_at": at, "next": at + offset if offset else 0}
        if gid > 0:
            n_dims = data[at + 3]
            record.update(
                type=struct.unpack_from("b", data, at + 2)[0], n_dims=n_dims, dims_at=at + 4, data_at=at + 4 + n_dims
            )
        records.append(record)
        if offset == 0:
            break
        pos = at + offset
    return records


def parameter_records(data: bytes) -> dict[tuple[str, str], dict[str, int]]:
    """``{(GROUP, NAME): {"start", "dims_at", "n_dims", "data_at", "type", ...}}`` of a
    C3D's parameter records (byte offsets in ``data``)."""
    records = walk_records(data)
    groups = {-r["gid"]: _name(data, r) for r in records if r["gid"] < 0}
    return {(groups.get(r["gid"], "?"), _name(data, r)): r for r in records if r["gid"] > 0}


def _name(data: bytes, record: dict[str, int]) -> str:
    return data[record["start"] + 2 : record["offset_at"]].decode("latin-1").upper()


def _intel_only(data: bytes) -> None:
    if _order(data) != "<":
        raise ValueError("this editor takes Intel files (edit, then to_sgi)")


def _swap(out: bytearray, start: int, end: int, dtype: str) -> None:
    """The little-endian values of ``dtype`` (``"i2"``, ``"u2"``, ``"f4"``) in
    ``out[start:end]`` rewritten big-endian."""
    out[start:end] = np.frombuffer(bytes(out[start:end]), dtype=f"<{dtype}").astype(f">{dtype}").tobytes()


def to_sgi(data: bytes) -> bytes:
    """The Intel file's SGI/MIPS (processor 86) big-endian twin: every 16-bit word and
    float of the header, the parameters and the data section byte-swapped; bytes and
    text as they are.

    Header (C3D manual, words of 2 bytes, 1-based): word 1 is two bytes (kept); words
    2-6, 9-10, 13-152 16-bit integers; 7-8 (POINT scale) and 11-12 (rate) floats; the
    18 event times (bytes 304-375) floats, their display flags (376-393) bytes, word 198
    an integer, the event labels (396-467) text, words 235-256 integers. Data: int16
    words when the header's scale is positive (x, y, z and the camera/residual word of
    each marker, then the analog samples), float32 when negative. Measured:
    ``to_sgi(Eb015pi.c3d)`` equals c3d.org's own SGI file ``Eb015si.c3d`` byte for byte
    in the parameters and the data, and in the header except word 152 (reserved).
    """
    order = _order(data)
    if order != "<":
        raise ValueError("to_sgi takes an Intel file")
    out = bytearray(data)
    for start, end, dtype in (
        (2, 12, "u2"),
        (12, 16, "f4"),
        (16, 20, "u2"),
        (20, 24, "f4"),
        (24, 304, "u2"),
        (304, 376, "f4"),
        (394, 396, "u2"),
        (468, 512, "u2"),
    ):
        _swap(out, start, end, dtype)
    out[_parameter_start(data) + 3] = MIPS
    for record in walk_records(data):
        at = record["offset_at"]
        out[at : at + 2] = struct.pack(">h", struct.unpack_from("<h", data, at)[0])
        if record["gid"] > 0 and record["type"] in (2, 4):
            count = math.prod(dims(data, record)) if record["n_dims"] else 1
            width = record["type"]
            _swap(out, record["data_at"], record["data_at"] + width * count, "i2" if width == 2 else "f4")
    n_points, n_analog, first, last = struct.unpack_from("<4H", data, 2)
    (scale,) = struct.unpack_from("<f", data, 12)
    (data_block,) = struct.unpack_from("<H", data, 16)
    words = (last - first + 1) * (4 * n_points + n_analog)
    start = (data_block - 1) * 512
    width = 4 if scale < 0 else 2
    _swap(out, start, start + width * words, "f4" if scale < 0 else "i2")
    return bytes(out)


def lock_names(data: bytes) -> bytes:
    """Every group and parameter locked: its name length written negative (the manual's
    lock flag, as Vicon and Motion Analysis write their locked POINT/ANALOG records)."""
    out = bytearray(data)
    for record in walk_records(data):
        out[record["start"]] = struct.pack("b", -abs(record["n_name"]))[0]
    return bytes(out)


def end_at_last_parameter(data: bytes) -> bytes:
    """The chain ended by the last record's next-record offset 0 (the manual's other
    terminator), instead of by a record with a 0 name length after it."""
    last = walk_records(data)[-1]
    out = bytearray(data)
    out[last["offset_at"] : last["offset_at"] + 2] = b"\x00\x00"
    return bytes(out)


def last_offset_past_section(data: bytes, extra: int = 0) -> bytes:
    """The last record's next-record offset pointing ``extra`` bytes past the end of the
    declared parameter section (into the data section): what old SGI writers leave
    (the offset counted to the end of the section, not to a terminating record)."""
    last = walk_records(data)[-1]
    start = _parameter_start(data)
    end = start + 512 * data[start + 2]
    out = bytearray(data)
    out[last["offset_at"] : last["offset_at"] + 2] = struct.pack(f"{_order(data)}h", end + extra - last["offset_at"])
    return bytes(out)


def set_parameter_blocks(data: bytes, blocks: int) -> bytes:
    """The parameter section's block count (byte 3 of its first block) set to ``blocks``."""
    out = bytearray(data)
    out[_parameter_start(data) + 2] = blocks
    return bytes(out)


def dims(data: bytes, record: dict[str, int]) -> tuple[int, ...]:
    """A parameter record's dimensions."""
    return tuple(data[record["dims_at"] : record["dims_at"] + record["n_dims"]])


def pad_text_with_nul(data: bytes, group: str, name: str) -> bytes:
    """The text parameter's trailing spaces written as NUL bytes (``'mm  '`` → ``'mm\\0\\0'``)."""
    record = parameter_records(data)[(group, name)]
    width = dims(data, record)[0]
    count = 1
    for d in dims(data, record)[1:]:
        count *= d
    out = bytearray(data)
    for i in range(count):
        at = record["data_at"] + i * width
        text = bytes(out[at : at + width])
        stripped = text.rstrip(b" ")
        out[at : at + width] = stripped + b"\x00" * (width - len(stripped))
    return bytes(out)


def set_int16(data: bytes, group: str, name: str, value: int, index: int = 0) -> bytes:
    """An int16 parameter's ``index``-th value set to ``value``."""
    _intel_only(data)
    record = parameter_records(data)[(group, name)]
    if record["type"] != 2:
        raise ValueError(f"{group}:{name} is not int16")
    out = bytearray(data)
    at = record["data_at"] + 2 * index
    out[at : at + 2] = struct.pack("<h", value)
    return bytes(out)


def set_header_word(data: bytes, word: int, value: int) -> bytes:
    """The 1-based 16-bit header word ``word`` set to ``value``."""
    _intel_only(data)
    out = bytearray(data)
    out[2 * (word - 1) : 2 * word] = struct.pack("<H", value)
    return bytes(out)


def scale_floats(data: bytes, group: str, name: str, factor: float, indices: list[int] | None = None) -> bytes:
    """A float parameter's values (those at ``indices``, or all) multiplied by ``factor``."""
    _intel_only(data)
    record = parameter_records(data)[(group, name)]
    if record["type"] != 4:
        raise ValueError(f"{group}:{name} is not float")
    count = 1
    for d in dims(data, record):
        count *= d
    out = bytearray(data)
    for i in indices if indices is not None else range(count):
        at = record["data_at"] + 4 * i
        (value,) = struct.unpack("<f", out[at : at + 4])
        out[at : at + 4] = struct.pack("<f", value * factor)
    return bytes(out)


def unsigned_analog(data: bytes, shift: int = 32768 - 2048) -> bytes:
    """An integer Intel file whose analog samples are 16-bit *unsigned*: ANALOG:FORMAT
    'UNSIGNED' appended as the last record of the chain, every analog sample and
    ANALOG:OFFSET value moved up by ``shift`` (the default takes Eb015pi's 12-bit
    samples about 2048 to about 32768, half of them past 32767, so that reading them
    signed is off by 65536). The scaled analog values are unchanged."""
    _intel_only(data)
    records = walk_records(data)
    params = parameter_records(data)
    if ("ANALOG", "FORMAT") in params:
        raise ValueError("the file has an ANALOG:FORMAT already")
    last = records[-1]
    (analog_gid,) = [-r["gid"] for r in records if r["gid"] < 0 and _name(data, r) == "ANALOG"]
    start = _parameter_start(data)
    end_of_last = last["next"] or _record_end(data, last)
    body = struct.pack("<bbB", -1, 1, 8) + b"UNSIGNED" + b"\x00"
    record = struct.pack("<bb", 6, analog_gid) + b"FORMAT" + struct.pack("<h", 2 + len(body)) + body
    if end_of_last + len(record) + 2 > start + 512 * data[start + 2]:
        raise ValueError("no room for ANALOG:FORMAT in the parameter section")
    out = bytearray(data)
    out[last["offset_at"] : last["offset_at"] + 2] = struct.pack("<h", end_of_last - last["offset_at"])
    out[end_of_last : end_of_last + len(record) + 2] = record + b"\x00\x00"
    offsets = params[("ANALOG", "OFFSET")]
    count = math.prod(dims(data, offsets))
    at = offsets["data_at"]
    values = np.frombuffer(data[at : at + 2 * count], dtype="<i2").astype(np.int64) + shift
    n_points, n_analog, first, last_frame = struct.unpack_from("<4H", data, 2)
    (scale,) = struct.unpack_from("<f", data, 12)
    (data_block,) = struct.unpack_from("<H", data, 16)
    if scale < 0:
        raise ValueError("unsigned_analog takes an integer file (POINT:SCALE > 0)")
    per_frame = 4 * n_points + n_analog
    frames = last_frame - first + 1
    begin = (data_block - 1) * 512
    samples = np.frombuffer(data[begin : begin + 2 * frames * per_frame], dtype="<i2").reshape(frames, per_frame)
    samples = samples.astype(np.int64)
    samples[:, 4 * n_points :] += shift
    analog = samples[:, 4 * n_points :]
    if values.max() > 65535 or analog.min() < 0 or analog.max() > 65535:
        raise ValueError(f"a shift of {shift} takes the samples out of 0..65535")
    out[at : at + 2 * count] = values.astype("<u2").tobytes()
    out[begin : begin + samples.nbytes // 4] = samples.astype("<u2").tobytes()
    return bytes(out)


def _record_end(data: bytes, record: dict[str, int]) -> int:
    """The byte after a record's description."""
    if record["gid"] < 0:
        description_at = record["offset_at"] + 2
    else:
        count = math.prod(dims(data, record)) if record["n_dims"] else 1
        description_at = record["data_at"] + abs(record["type"]) * count
    return description_at + 1 + data[description_at]
