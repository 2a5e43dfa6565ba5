"""Force platforms of a C3D file: the wrench of TYPE 1, 2, 3 and 4 plates from their channels.

Computed here from the analog channels (whichever library read them) and the
FORCE_PLATFORM group, after the C3D manual (C3D.org, "The C3D File Format User Guide",
force platform chapter) and with ezc3d's conventions, so that a file gives the same
wrench whether ezc3d or the ``c3d`` package read it (tested against ezc3d's own
extraction on the TYPE 2 files of the corpus and the Schreiber trial):

- plate frame ``R`` from the corners c1..c4: ``x = c1 - c2``, ``y = c1 - c4``,
  ``z = x × y`` (into the floor on a standard plate), ``y = z × x``; surface centre
  ``c`` = mean of the corners;
- ORIGIN ``o`` (plate frame, POINT units): negated when ``o_z > 0`` (TYPE 1–4), so that
  it is the vector from the transducer origin to the surface centre as ezc3d reads it;
- TYPE 1 (channels Fx, Fy, Fz, CoPx, CoPy, Tz): ``M_c = p × F + Tz·z`` with the CoP
  ``p = (CoPx, CoPy, 0)`` from the surface centre, plate frame;
- TYPE 2 (Fx, Fy, Fz, Mx, My, Mz about the transducer origin): ``M_c = M + F × o``;
- TYPE 4: the same after ``W = C·V`` (C = FORCE_PLATFORM:CAL_MATRIX, 6×6 per plate);
- TYPE 3 (Kistler, fx12, fx34, fy14, fy23, fz1..fz4; ``a, b, az0 = o``):
  ``F = (fx12 + fx34, fy14 + fy23, Σfz)``, ``M = (b(fz1 + fz2 − fz3 − fz4),
  a(fz2 + fz3 − fz1 − fz4), b(fx34 − fx12) + a(fy14 − fy23)) + F × (0, 0, az0)``.
  The Kistler CoP correction polynomial (FORCE_PLATFORM:FPCOPPOLY) is not applied;
- lab frame: ``F_lab = R F``, ``M_lab = R M_c``, about ``c``.

Units: the force in FORCE_PLATFORM:UNITS (N when absent), moments in force unit ×
POINT:UNITS, positions in POINT:UNITS, as ezc3d; ANALOG:UNITS of a TYPE 2 plate's
channels must agree where they name a force or moment unit.

The analog-rate wrench is brought to the marker rate by :func:`to_marker_rate`, and
:func:`finish_plate` computes the CoP and the free moment once the lab vertical is known.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from musclecontrib.errors import TrialReadError, UnitsError, UnknownPlateTypeError
from musclecontrib.io.c3d_structure import Layout
from musclecontrib.trial import ForcePlate

__all__ = [
    "SUPPORTED_PLATE_TYPES",
    "MAX_PLAUSIBLE_FORCE_N",
    "RawPlate",
    "plate_types",
    "plate_channel_indices",
    "raw_plates",
    "to_marker_rate",
    "finish_plate",
]

#: Force-platform TYPEs whose wrench this module computes.
SUPPORTED_PLATE_TYPES: tuple[int, ...] = (1, 2, 3, 4)

#: Larger ground-reaction magnitudes are refused as corrupt (about 60 BW of 80 kg), N.
MAX_PLAUSIBLE_FORCE_N: float = 5.0e4

POSITION_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
FORCE_TO_N = {"n": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1e3}
MOMENT_TO_NM = {"nmm": 1e-3, "ncm": 1e-2, "nm": 1.0, "knm": 1e3, "knmm": 1.0}

_N_CHANNELS = {1: 6, 2: 6, 3: 8, 4: 6}


@dataclass(frozen=True)
class RawPlate:
    """A plate's wrench at the marker rate before the vertical is known (SI, lab frame)."""

    name: str
    force_n: np.ndarray  # (n_frames, 3)
    moment_centre_nm: np.ndarray  # (n_frames, 3), about ``centre_m``
    centre_m: np.ndarray  # (3,)
    corners_m: np.ndarray  # (4, 3)
    normal_up: np.ndarray  # (3,), minus the plate z axis
    plate_type: int = 2


def _unit_key(unit: str) -> str:
    return re.sub(r"[\s.*·\-]", "", str(unit)).lower()


def length_factor(unit: str) -> float | None:
    """Metres per unit of a length unit (``mm``, ``cm``, ``m``, spelled out or cut short
    as old writers store it: ``millimeters``, ``mete``), or None."""
    key = _unit_key(unit)
    if key in POSITION_TO_M:
        return POSITION_TO_M[key]
    if key.startswith("milli"):
        return 1e-3
    if key.startswith("centi"):
        return 1e-2
    if len(key) >= 2 and ("meters".startswith(key) or "metres".startswith(key)):
        return 1.0
    return None


def _unit_factor(path: Path, unit: str, table: dict[str, float], what: str) -> float:
    factor = table.get(_unit_key(unit))
    if factor is None:
        raise UnitsError(f"{path}: unknown unit {unit!r} for the {what}")
    return factor


def plate_types(path: Path, layout: Layout) -> tuple[int, ...]:
    """TYPE of each used plate (FORCE_PLATFORM:USED of them).

    Raises
    ------
    UnknownPlateTypeError
        A used plate has a TYPE other than 1, 2, 3 or 4.
    TrialReadError
        FORCE_PLATFORM:TYPE is missing or too short.
    """
    used_param = layout.param("FORCE_PLATFORM", "USED")
    n_used = used_param.first_int() if used_param is not None else 0
    if not n_used:
        return ()
    if n_used < 0:
        raise TrialReadError(f"{path}: FORCE_PLATFORM:USED is {n_used}")
    types_param = layout.param("FORCE_PLATFORM", "TYPE")
    types = types_param.numbers() if types_param is not None else np.zeros(0)
    if types.size < n_used:
        raise TrialReadError(f"{path}: FORCE_PLATFORM:TYPE has {types.size} values for {n_used} plates")
    result = tuple(int(t) for t in types[:n_used])
    for number, plate_type in enumerate(result, start=1):
        if plate_type not in SUPPORTED_PLATE_TYPES:
            raise UnknownPlateTypeError(
                f"{path}: force platform {number} has TYPE {plate_type}; only TYPE 1, 2, 3 and 4 are supported"
            )
    return result


def plate_channel_indices(layout: Layout, types: Sequence[int]) -> list[list[int]]:
    """0-based analog channel indices of each plate (FORCE_PLATFORM:CHANNEL)."""
    param = layout.param("FORCE_PLATFORM", "CHANNEL")
    if param is None:
        return [[] for _ in types]
    values = param.numbers()
    rows = param.dims[0] if param.dims else values.size
    return [[int(c) - 1 for c in values[i * rows : i * rows + _N_CHANNELS[t]]] for i, t in enumerate(types)]


def raw_plates(
    path: Path, layout: Layout, analog: np.ndarray, n_frames: int, notes: list[str] | None = None
) -> list[RawPlate]:
    """Every used plate's ground-reaction wrench at the marker rate, lab frame, SI.

    A plate whose FORCE_PLATFORM:CHANNEL names analog channels the file does not store
    is skipped, with a note in ``notes`` (the other plates and the markers are still
    read); without ``notes`` it is an error.

    Parameters
    ----------
    analog
        Scaled analog samples, ``(n_frames * analog_ratio, n_analog)``.
    notes
        Where to say which plates were skipped and why.
    """
    types = plate_types(path, layout)
    if not types:
        return []
    n_analog = analog.shape[1]
    point_units = layout.value("POINT", "UNITS") or []
    position_unit = point_units[0] if point_units and point_units[0] else "mm"
    fp_units = layout.value("FORCE_PLATFORM", "UNITS") or []
    force_unit = fp_units[0] if fp_units and fp_units[0] else "N"
    force_scale = _unit_factor(path, force_unit, FORCE_TO_N, "force platforms' force")
    position_scale = length_factor(position_unit)
    if position_scale is None:
        raise UnitsError(f"{path}: unknown unit {position_unit!r} for the force platforms' positions")
    moment_unit = f"{force_unit}·{position_unit}"
    moment_scale = force_scale * position_scale
    analog_units = list(layout.value("ANALOG", "UNITS") or [])

    corners_all = _numbers(layout, "CORNERS")
    origin_all = _numbers(layout, "ORIGIN")
    n_used = len(types)
    if corners_all.size < 12 * n_used or origin_all.size < 3 * n_used:
        raise TrialReadError(f"{path}: FORCE_PLATFORM:CORNERS or ORIGIN too short for {n_used} plates")
    channel_param = layout.param("FORCE_PLATFORM", "CHANNEL")
    if channel_param is None:
        raise TrialReadError(f"{path}: FORCE_PLATFORM:CHANNEL is missing ({n_used} plates used)")
    rows = channel_param.dims[0] if channel_param.dims else channel_param.numbers().size
    all_channels = plate_channel_indices(layout, types)
    plates = []
    for index, (plate_type, channels) in enumerate(zip(types, all_channels, strict=True)):
        number = index + 1
        needed = _N_CHANNELS[plate_type]
        if rows < needed or len(channels) < needed:
            raise TrialReadError(
                f"{path}: FORCE_PLATFORM:CHANNEL lists fewer than {needed} channels for plate {number}"
            )
        bad = [c + 1 for c in channels if not 0 <= c < n_analog]
        if bad:
            message = f"force platform {number} uses analog channel(s) {bad}, the file has {n_analog}"
            if notes is None:
                raise TrialReadError(f"{path}: {message}")
            notes.append(f"{message}: plate{number} skipped")
            continue
        if plate_type == 2:
            _check_channel_units(path, number, channels, analog_units, (force_scale, moment_scale), moment_unit)
        corners = corners_all[12 * index : 12 * index + 12].reshape(4, 3)
        rot = _plate_frame(path, number, corners)
        origin = origin_all[3 * index : 3 * index + 3].copy()
        if origin[2] > 0:
            origin = -origin
        v = analog[:, channels]
        if plate_type == 1:
            force = v[:, 0:3]
            cop = np.column_stack([v[:, 3], v[:, 4], np.zeros(len(v))])
            moment = np.cross(cop, force)
            moment[:, 2] += v[:, 5]
        elif plate_type == 3:
            a, b, az0 = origin
            force = np.column_stack([v[:, 0] + v[:, 1], v[:, 2] + v[:, 3], v[:, 4:8].sum(axis=1)])
            moment = np.column_stack(
                [
                    b * (v[:, 4] + v[:, 5] - v[:, 6] - v[:, 7]),
                    a * (v[:, 5] + v[:, 6] - v[:, 4] - v[:, 7]),
                    b * (v[:, 1] - v[:, 0]) + a * (v[:, 2] - v[:, 3]),
                ]
            ) + np.cross(force, np.array([0.0, 0.0, az0]))
        else:
            if plate_type == 4:
                v = v @ _cal_matrix(path, layout, number).T
            force, moment = v[:, 0:3], v[:, 3:6] + np.cross(v[:, 0:3], origin)
        force_lab = to_marker_rate(force @ rot.T, layout.analog_ratio, n_frames) * force_scale
        moment_lab = to_marker_rate(moment @ rot.T, layout.analog_ratio, n_frames) * moment_scale
        magnitude = np.linalg.norm(np.nan_to_num(force_lab), axis=1)
        if np.any(magnitude > MAX_PLAUSIBLE_FORCE_N):
            frame = int(np.argmax(magnitude))
            raise TrialReadError(
                f"{path}: force platform {number} gives {magnitude[frame]:.3g} N at frame {frame} "
                f"(more than {MAX_PLAUSIBLE_FORCE_N:g} N: corrupt data or wrong units)"
            )
        corners_m = corners * position_scale
        plates.append(
            RawPlate(
                name=f"plate{number}",
                force_n=force_lab,
                moment_centre_nm=moment_lab,
                centre_m=corners_m.mean(axis=0),
                corners_m=corners_m,
                normal_up=-rot[:, 2],
                plate_type=plate_type,
            )
        )
    return plates


def _numbers(layout: Layout, name: str) -> np.ndarray:
    param = layout.param("FORCE_PLATFORM", name)
    return param.numbers() if param is not None else np.zeros(0)


def _plate_frame(path: Path, number: int, corners: np.ndarray) -> np.ndarray:
    x = corners[0] - corners[1]
    y = corners[0] - corners[3]
    z = np.cross(x, y)
    y = np.cross(z, x)
    norms = np.array([np.linalg.norm(x), np.linalg.norm(y), np.linalg.norm(z)])
    if not np.all(np.isfinite(corners)) or np.any(norms < 1e-9):
        raise TrialReadError(f"{path}: force platform {number} has degenerate CORNERS {corners.tolist()}")
    return np.column_stack([x / norms[0], y / norms[1], z / norms[2]])


def _cal_matrix(path: Path, layout: Layout, number: int) -> np.ndarray:
    cal = layout.param("FORCE_PLATFORM", "CAL_MATRIX")
    if cal is None or len(cal.dims) < 3 or cal.dims[0] != 6 or cal.dims[1] != 6 or cal.dims[2] < number:
        dims = None if cal is None else list(cal.dims)
        raise TrialReadError(
            f"{path}: force platform {number} is TYPE 4 but FORCE_PLATFORM:CAL_MATRIX is "
            f"{dims} (expected 6x6x{number} or more)"
        )
    return cal.numbers().reshape(cal.dims[:3], order="F")[:, :, number - 1]


def _check_channel_units(
    path: Path, number: int, channels: list[int], units: list[str], scales: tuple[float, float], moment_unit: str
) -> None:
    """ANALOG:UNITS of a TYPE 2 plate's channels must agree with the platform's units."""
    tables = [FORCE_TO_N] * 3 + [MOMENT_TO_NM] * 3
    for k, (channel, table) in enumerate(zip(channels, tables, strict=True)):
        unit = units[channel] if channel < len(units) else ""
        key = _unit_key(unit)
        want = moment_unit if k >= 3 else "N"
        if key in table and not np.isclose(table[key], scales[k >= 3]):
            raise UnitsError(
                f"{path}: force platform {number}: analog channel {channel + 1} is in {unit!r} "
                f"but the platform's units imply {want!r}; fix ANALOG:UNITS or POINT:UNITS"
            )


def to_marker_rate(samples: np.ndarray, ratio: int, n_frames: int) -> np.ndarray:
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
    return np.asarray(np.einsum("ft,ftk->fk", w, taken) / w.sum(axis=1)[:, None])


def finish_plate(raw: RawPlate, vertical: np.ndarray, threshold: float) -> ForcePlate:
    """Ground reaction, CoP and free moment of one plate once the vertical is known.

    With ``v`` the upward vertical, ``c`` the plate centre, ``F`` and ``M_c``, the CoP is
    ``p = c + (v × M_c) / (v · F)`` and the free moment ``((M_c − (p − c) × F) · v) v``;
    both NaN where ``v · F`` is below ``threshold``. A plate whose loaded vertical force
    points down (a file storing the force on the plate) is negated.
    """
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
        plate_type=raw.plate_type,
    )
