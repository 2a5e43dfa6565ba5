"""The samples of a C3D file (markers, analog channels), read by ezc3d or the ``c3d`` package.

Order of the readers (:func:`read_samples`):

1. **ezc3d** (C++), in-process, when :func:`~musclecontrib.io.c3d_structure.check_structure`
   found nothing doubtful;
2. **ezc3d in a child process** with a timeout (:data:`CHILD_TIMEOUT_S`) when the
   structure has doubts: a crash or a hang ends the child only. When the child reads
   the file, the parent reads it in-process (the parse is deterministic);
3. the pure-Python **c3d** package (PyPI ``c3d``), when ezc3d cannot read the file
   (big-endian SGI/MIPS files, which ezc3d 1.7 refuses; a failure in the child) or
   returns fewer markers, channels or frames than the header declares (measured:
   ``sample28__standing.C3D``, analog channels dropped; ``sample20__phasespace_sample.c3d``,
   a file without parameters, read with no marker). A pure-Python parser cannot crash
   the interpreter; its end-of-file warnings are turned into errors. It reads the
   parameter records only within the block count the section declares, where ezc3d
   follows the records: when it fails on a file whose records run past that count, it
   is given the file again with the count its records fill
   (:attr:`~musclecontrib.io.c3d_structure.Layout.parameter_blocks_used`), so that it
   reads every parameter ezc3d reads (measured: Eb015si.c3d with its count lowered by
   one, "inconsistent analog count" with the declared count, ANALOG:USED being past
   it). The declared count is tried first: ``sample13__golfswing.c3d`` (3 blocks
   declared, records in 4) is read with it, and not with the records' count (its
   ANALOG:OFFSET, past the declared end, is 8 floats, which the c3d package reads as
   16 integers for 8 channels).

Either way the result is checked against the header: the declared markers, analog
channels and frames must all be there.
"""

from __future__ import annotations

import io
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from musclecontrib.errors import TrialReadError
from musclecontrib.io.c3d_structure import MIPS, Layout

__all__ = ["C3DSamples", "read_samples", "CHILD_TIMEOUT_S"]

#: Longest time the child process may take to parse a doubtful file with ezc3d, s.
CHILD_TIMEOUT_S: float = 30.0

_CHILD_CODE = (
    "import sys, ezc3d\n"
    "c = ezc3d.c3d(sys.argv[1])\n"
    "print(c['data']['points'].shape[1], c['data']['analogs'].shape[1])\n"
)


@dataclass(frozen=True)
class C3DSamples:
    """Markers and analog samples as stored, scaled but in the file's units.

    Attributes
    ----------
    reader
        ``"ezc3d"`` or ``"c3d"`` (the PyPI package).
    isolated
        Whether ezc3d was first tried in a child process.
    points
        ``(n_frames, n_points, 3)`` in POINT:UNITS, NaN where the sample is invalid
        (negative residual) or not finite.
    analog
        ``(n_frames * analog_ratio, n_analog)``: ``(raw - OFFSET) * SCALE * GEN_SCALE``.
    fallback
        Why the first reader(s) were not used (empty when ezc3d read the file).
    """

    reader: str
    isolated: bool
    points: np.ndarray
    analog: np.ndarray
    fallback: tuple[str, ...] = ()


def read_samples(path: Path, layout: Layout) -> C3DSamples:
    """Read the samples with the first reader that can (see the module docstring).

    Raises
    ------
    TrialReadError
        When no reader reads the file completely; the message gives each reader's cause.
    """
    failures: list[str] = []
    isolated = False
    if layout.processor == MIPS:
        failures.append("ezc3d does not read big-endian (SGI/MIPS) files")
    elif layout.hazards:
        failures.append(f"ezc3d not tried: {layout.hazards[0]} (crashes or hangs ezc3d 1.7)")
    else:
        usable = True
        if layout.doubts:
            isolated = True
            usable, why = _ezc3d_in_child(path)
            if not usable:
                failures.append(f"ezc3d {why}")
        if usable:
            try:
                samples = _read_ezc3d(path, layout)
            except Exception as exc:  # ezc3d raises RuntimeError, OSError, ValueError, IndexError...
                failures.append(f"ezc3d: {_message(exc)}")
            else:
                missing = _incomplete(samples, layout)
                if missing is None:
                    return C3DSamples("ezc3d", isolated, samples[0], samples[1])
                if "frames" in missing or "analog samples" in missing:  # header vs parameters: corrupt
                    raise TrialReadError(f"{path}: corrupt file: ezc3d {missing}")
                failures.append(f"ezc3d {missing}")
    counts = [layout.parameter_blocks]
    if layout.parameter_blocks_used > layout.parameter_blocks:  # see the module docstring
        counts.append(layout.parameter_blocks_used)
    for blocks in counts:
        reader = "the c3d package" + (f" given {blocks} parameter blocks" if blocks != counts[0] else "")
        try:
            samples = _read_c3d_package(path, layout, blocks)
        except Exception as exc:  # the c3d package raises ValueError, KeyError, struct.error...
            failures.append(f"{reader}: {_message(exc).removeprefix(f'{path}: ')}")
            continue
        missing = _incomplete(samples, layout)
        if missing is None:
            return C3DSamples("c3d", isolated, samples[0], samples[1], tuple(failures))
        failures.append(f"{reader} {missing}")
    raise TrialReadError(f"{path}: no C3D reader can read the file ({'; '.join(failures)})")


def _message(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _ezc3d_in_child(path: Path) -> tuple[bool, str]:
    """Parse with ezc3d in a child process: (True, "") or (False, why)."""
    try:
        done = subprocess.run(
            [sys.executable, "-c", _CHILD_CODE, str(path)],
            capture_output=True,
            text=True,
            timeout=CHILD_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        return False, f"did not finish in {CHILD_TIMEOUT_S:g} s (run in a child process)"
    if done.returncode == 0:
        return True, ""
    if done.returncode < 0:
        return False, f"crashed (signal {-done.returncode}, in a child process)"
    lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
    return False, f"failed ({lines[-1].strip() if lines else f'exit status {done.returncode}'})"


def _incomplete(samples: tuple[np.ndarray, np.ndarray], layout: Layout) -> str | None:
    """What the reader left out of what the header declares, or None."""
    points, analog = samples
    if points.shape[1] != layout.n_points:
        return f"read {points.shape[1]} markers, the header declares {layout.n_points}"
    if layout.n_points and points.shape[0] != layout.n_frames:
        return f"read {points.shape[0]} frames, the file declares {layout.n_frames}"
    if analog.shape[1] != layout.n_analog:
        return f"read {analog.shape[1]} analog channels, the header declares {layout.n_analog}"
    if layout.n_analog and analog.shape[0] != layout.n_frames * layout.analog_ratio:
        return f"read {analog.shape[0]} analog samples, the file declares {layout.n_frames * layout.analog_ratio}"
    return None


def _read_ezc3d(path: Path, layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    import ezc3d  # imported here: nothing but imports at module import time is heavy

    c3d = ezc3d.c3d(str(path))
    raw_points = np.asarray(c3d["data"]["points"], dtype=float)
    if raw_points.ndim == 3 and raw_points.shape[1] > 0:
        points = np.transpose(raw_points[:3], (2, 1, 0)).copy()  # (n_frames, n_points, 3)
        residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)
        if residuals.shape == (1, points.shape[1], points.shape[0]):
            points[residuals[0].T < 0] = np.nan
    else:
        points = np.zeros((layout.n_frames, 0, 3))
    raw_analog = np.asarray(c3d["data"]["analogs"], dtype=float)
    if raw_analog.ndim == 3 and raw_analog.shape[1] > 0:
        analog = raw_analog[0].T.copy()
    else:
        analog = np.zeros((layout.n_frames * layout.analog_ratio, 0))
    return points, analog


def _read_c3d_package(path: Path, layout: Layout, blocks: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples by the c3d package, its parameter section ``blocks`` blocks long."""
    import c3d  # the pure-Python reader (PyPI "c3d")

    with open(path, "rb") as file, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        handle: BinaryIO = file
        if blocks != layout.parameter_blocks:
            data = bytearray(file.read())
            data[(data[0] - 1) * 512 + 2] = blocks
            handle = io.BytesIO(bytes(data))
        reader = c3d.Reader(handle)
        frames = list(reader.read_frames(copy=True, check_nan=True))
    if len(frames) < layout.n_frames:  # the header's frame count is the file's (checked)
        texts = [" ".join(str(w.message).split()) for w in caught]
        raise TrialReadError(f"read {len(frames)} of the {layout.n_frames} frames ({'; '.join(texts) or 'no warning'})")
    frames = frames[: layout.n_frames]  # POINT:FRAMES may count one more (sample13)
    n_points = int(reader.point_used)
    if not frames:
        return np.zeros((0, n_points, 3)), np.zeros((0, layout.n_analog))
    points = np.stack([p[:, :3] for _, p, _ in frames]).astype(float)
    invalid = np.stack([p[:, 3] for _, p, _ in frames]) < 0
    points[invalid] = np.nan
    analog_frames = [np.asarray(a, dtype=float) for _, _, a in frames]
    if analog_frames[0].size:
        analog = np.concatenate([a.T for a in analog_frames], axis=0)
    else:
        analog = np.zeros((len(frames) * layout.analog_ratio, 0))
    return points, analog
