"""Small synthetic C3D files written with ezc3d, for the tests of the C3D reader.

:func:`write_c3d` writes markers, analog channels, force platforms (TYPE 2, 3, 4 or
any other TYPE number), events and SUBJECT/PROCESSING parameters. :func:`plate_channels`
computes the analog channels that make ezc3d report a chosen ground reaction (force,
CoP, free moment) for a plate of a given TYPE, inverting ezc3d's own model:

- plate frame R from the corners c0..c3 (x = c0 - c1, y = c0 - c3, z = x × y; the C3D
  convention puts z into the floor), centre c = mean of the corners, ORIGIN o in the
  plate frame (ezc3d negates it when o_z > 0);
- TYPE 2: channels (F_raw, M_raw) with F_lab = R F_raw, M_lab(c) = R (M_raw + F_raw × o);
- TYPE 4: channels V with C V = (F_raw, M_raw) (C = CAL_MATRIX, W = C·V);
- TYPE 3 (Kistler): fx12, fx34, fy14, fy23, fz1..fz4 with a, b, az0 = o and
  F_raw = (fx12 + fx34, fy14 + fy23, Σfz), M_raw = (b(fz1 + fz2 - fz3 - fz4),
  a(fz2 + fz3 - fz1 - fz4), b(fx34 - fx12) + a(fy14 - fy23)) + F_raw × (0, 0, az0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Corners (mm) of a 600 x 400 mm plate whose z axis points down (C3D convention),
#: lab frame Z up: x_plate = lab +Y, y_plate = lab +X.
DEFAULT_CORNERS_MM = np.array([[600.0, 400.0, 0.0], [600.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 400.0, 0.0]])
DEFAULT_ORIGIN_MM = np.array([0.0, 0.0, -40.0])

_INT, _FLOAT, _CHAR = 2, 4, -1  # ezc3d parameter type codes


@dataclass(frozen=True)
class PlateSpec:
    """One force platform to write.

    Attributes
    ----------
    plate_type
        FORCE_PLATFORM:TYPE.
    channels
        Analog channels as stored, ``(n_analog_samples, 6)`` (``8`` for TYPE 3).
    corners
        Corners, ``(4, 3)``, POINT units, lab frame.
    origin
        FORCE_PLATFORM:ORIGIN, ``(3,)``, POINT units, plate frame.
    cal_matrix
        ``(6, 6)`` calibration matrix (TYPE 4); identity is written for other types.
    channel_units
        ANALOG:UNITS of the channels (default from the TYPE and the POINT units).
    """

    plate_type: int
    channels: np.ndarray
    corners: np.ndarray = field(default_factory=lambda: DEFAULT_CORNERS_MM.copy())
    origin: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -40.0]))
    cal_matrix: np.ndarray | None = None
    channel_units: tuple[str, ...] | None = None


def plate_frame(corners: np.ndarray) -> np.ndarray:
    """Rotation ``(3, 3)`` whose columns are the plate's x, y, z axes in the lab (as ezc3d)."""
    corners = np.asarray(corners, dtype=float)
    x = corners[0] - corners[1]
    y = corners[0] - corners[3]
    z = np.cross(x, y)
    y = np.cross(z, x)
    return np.column_stack([x / np.linalg.norm(x), y / np.linalg.norm(y), z / np.linalg.norm(z)])


def plate_channels(
    plate_type: int,
    force_n: np.ndarray,
    cop: np.ndarray,
    free_moment: np.ndarray,
    *,
    corners: np.ndarray = DEFAULT_CORNERS_MM,
    origin: np.ndarray = DEFAULT_ORIGIN_MM,
    cal_matrix: np.ndarray | None = None,
) -> np.ndarray:
    """Analog channels giving a chosen ground reaction on a plate.

    Parameters
    ----------
    plate_type
        2, 3 or 4.
    force_n
        Ground reaction on the body, lab frame, ``(n, 3)`` N.
    cop
        Centre of pressure, lab frame, ``(n, 3)`` POINT units, on the plate surface.
    free_moment
        Free moment about the upward vertical (minus the plate z axis), ``(n,)``,
        N·(POINT unit).
    corners, origin, cal_matrix
        As in :class:`PlateSpec`.

    Returns
    -------
    ndarray
        ``(n, 6)`` channels (``(n, 8)`` for TYPE 3).
    """
    rot = plate_frame(corners)
    up = -rot[:, 2]
    centre = np.asarray(corners, dtype=float).mean(axis=0)
    force = np.atleast_2d(np.asarray(force_n, dtype=float))
    moment_c = np.cross(np.atleast_2d(cop) - centre, force) + np.asarray(free_moment, dtype=float)[:, None] * up
    f_raw = force @ rot  # R^T F for each row
    m_raw_c = moment_c @ rot
    o = np.asarray(origin, dtype=float)
    if o[2] > 0:
        o = -o
    if plate_type in (2, 4):
        m_raw = m_raw_c - np.cross(f_raw, o)
        wrench = np.hstack([f_raw, m_raw])
        if plate_type == 4:
            if cal_matrix is None:
                raise ValueError("a TYPE 4 plate needs a calibration matrix")
            wrench = np.linalg.solve(np.asarray(cal_matrix, dtype=float), wrench.T).T
        return wrench
    if plate_type == 3:
        a, b, az0 = o
        m_sensor = m_raw_c - np.cross(f_raw, np.array([0.0, 0.0, az0]))
        d_x = m_sensor[:, 2] / b  # fx34 - fx12 (fy14 - fy23 chosen 0)
        fx12, fx34 = (f_raw[:, 0] - d_x) / 2, (f_raw[:, 0] + d_x) / 2
        fy14 = fy23 = f_raw[:, 1] / 2
        system = np.array([[1, 1, 1, 1], [1, 1, -1, -1], [-1, 1, 1, -1], [1, -1, 1, -1]], dtype=float)
        rhs = np.column_stack([f_raw[:, 2], m_sensor[:, 0] / b, m_sensor[:, 1] / a, np.zeros(len(force))])
        fz = np.linalg.solve(system, rhs.T).T
        return np.column_stack([fx12, fx34, fy14, fy23, fz])
    raise ValueError(f"no channel model for TYPE {plate_type}")


def _set(c3d: object, group: str, name: str, value: object) -> None:
    """Set a parameter with an explicit ezc3d type (ints stay INT, text CHAR)."""
    if isinstance(value, str):
        value = [value]
    if isinstance(value, (list, tuple)) and (len(value) == 0 or isinstance(value[0], str)):
        type_code, stored = _CHAR, list(value)
    else:
        array = np.asarray(value)
        if np.issubdtype(array.dtype, np.integer):
            type_code, stored = _INT, array.astype(int)
        else:
            type_code, stored = _FLOAT, array.astype(float)
        if stored.ndim == 0:
            stored = stored.reshape(1)
    c3d["parameters"].create_group_if_needed(group)  # type: ignore[index]
    c3d["parameters"][group][name] = {  # type: ignore[index]
        "type": type_code,
        "description": "",
        "is_locked": False,
        "value": stored,
    }


def write_c3d(
    path: str | Path,
    *,
    markers: np.ndarray | None = None,
    labels: Sequence[str] = (),
    units: str | None = "mm",
    point_rate: float = 100.0,
    n_frames: int | None = None,
    analog_ratio: int = 10,
    analog: np.ndarray | None = None,
    analog_labels: Sequence[str] = (),
    analog_units: Sequence[str] = (),
    plates: Sequence[PlateSpec] = (),
    events: Sequence[tuple[str, str, float]] = (),
    subject: Mapping[str, tuple[float, str]] | None = None,
    groups: Mapping[str, Mapping[str, object]] | None = None,
    first_frame: int = 1,
) -> Path:
    """Write a synthetic C3D file with ezc3d.

    Parameters
    ----------
    path
        Output file (``.c3d``).
    markers
        ``(n_frames, n_markers, 3)`` in ``units``; NaN samples are written as invalid
        (residual -1).
    labels
        Marker labels.
    units
        POINT:UNITS (None leaves it empty).
    point_rate
        POINT:RATE, Hz.
    n_frames
        Number of frames when there are no markers.
    analog_ratio
        Analog samples per marker frame.
    analog
        Extra analog channels ``(n_frames * analog_ratio, k)`` (e.g. EMG), before the
        plate channels.
    analog_labels, analog_units
        Their ANALOG:LABELS and ANALOG:UNITS.
    plates
        Force platforms; their channels follow the extra analog channels.
    events
        ``(context, label, time_s)`` triples for the EVENT group.
    subject
        ``{label: (value, unit)}`` written as SUBJECT:LABELS/VALUES/UNITS.
    groups
        Other parameters, ``{group: {name: value}}``.
    first_frame
        Header first frame number (1-based).

    Returns
    -------
    Path
        ``path``.
    """
    import ezc3d

    c3d = ezc3d.c3d()
    if markers is None:
        if n_frames is None:
            n_frames = 0 if analog is None else len(analog) // analog_ratio
        markers = np.zeros((n_frames, 0, 3))
    markers = np.asarray(markers, dtype=float)
    n_frames = markers.shape[0]
    n_markers = markers.shape[1]
    c3d["parameters"]["POINT"]["RATE"]["value"] = np.array([float(point_rate)])
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [] if units is None else [units]
    points = np.ones((4, n_markers, n_frames))
    points[:3] = np.transpose(np.nan_to_num(markers, nan=0.0), (2, 1, 0))
    residuals = np.where(np.isnan(markers).any(axis=2).T[None, :, :], -1.0, 0.0)
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"]["residuals"] = residuals
    c3d["data"]["meta_points"]["camera_masks"] = np.zeros((7, n_markers, n_frames), dtype=bool)

    n_samples = n_frames * analog_ratio
    columns = [np.zeros((n_samples, 0)) if analog is None else np.asarray(analog, dtype=float)]
    all_labels, all_units = list(analog_labels), list(analog_units)
    channel_numbers = []
    length_unit = units or "mm"
    for number, plate in enumerate(plates, start=1):
        channels = np.asarray(plate.channels, dtype=float)
        first = sum(c.shape[1] for c in columns) + 1
        columns.append(channels)
        channel_numbers.append(list(range(first, first + channels.shape[1])))
        if plate.plate_type == 3:
            names = ["Fx12", "Fx34", "Fy14", "Fy23", "Fz1", "Fz2", "Fz3", "Fz4"]
            default_units = ["N"] * 8
        else:
            names = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]
            default_units = ["V"] * 6 if plate.plate_type == 4 else ["N"] * 3 + [f"N{length_unit}"] * 3
        all_labels.extend(f"{name}{number}" for name in names[: channels.shape[1]])
        all_units.extend(plate.channel_units or default_units[: channels.shape[1]])
    analog_all = np.hstack(columns) if columns else np.zeros((n_samples, 0))
    c3d["parameters"]["ANALOG"]["RATE"]["value"] = np.array([float(point_rate * analog_ratio)])
    c3d["parameters"]["ANALOG"]["LABELS"]["value"] = all_labels
    c3d["parameters"]["ANALOG"]["UNITS"]["value"] = all_units
    c3d["data"]["analogs"] = analog_all.T[None, :, :]

    if plates:
        rows = max(8 if p.plate_type == 3 else 6 for p in plates)
        channel_table = np.zeros((rows, len(plates)), dtype=int)
        for index, numbers in enumerate(channel_numbers):
            channel_table[: len(numbers), index] = numbers
        _set(c3d, "FORCE_PLATFORM", "USED", np.array([len(plates)]))
        _set(c3d, "FORCE_PLATFORM", "TYPE", np.array([p.plate_type for p in plates]))
        _set(c3d, "FORCE_PLATFORM", "CORNERS", np.stack([np.asarray(p.corners, float).T for p in plates], axis=2))
        _set(c3d, "FORCE_PLATFORM", "ORIGIN", np.stack([np.asarray(p.origin, float) for p in plates], axis=1))
        _set(c3d, "FORCE_PLATFORM", "CHANNEL", channel_table)
        cal = np.stack([np.eye(6) if p.cal_matrix is None else np.asarray(p.cal_matrix, float) for p in plates], axis=2)
        _set(c3d, "FORCE_PLATFORM", "CAL_MATRIX", cal)
    for context, label, time_s in events:
        c3d.add_event([0.0, float(time_s)], context=context, label=label)
    if subject:
        _set(c3d, "SUBJECT", "USED", np.array([len(subject)]))
        _set(c3d, "SUBJECT", "LABELS", list(subject))
        _set(c3d, "SUBJECT", "UNITS", [unit for _, unit in subject.values()])
        _set(c3d, "SUBJECT", "VALUES", np.array([float(value) for value, _ in subject.values()]))
    for group, params in (groups or {}).items():
        for name, value in params.items():
            _set(c3d, group, name, value)
    c3d["header"]["points"]["first_frame"] = int(first_frame) - 1
    path = Path(path)
    c3d.write(str(path))
    return path


def walking_markers(n_frames: int, units_per_m: float = 1000.0) -> tuple[list[str], np.ndarray]:
    """Pelvis and foot markers of a subject standing on the plate (Z up).

    Returns
    -------
    labels, markers
        Labels and ``(n_frames, 6, 3)`` positions in ``1 / units_per_m`` m.
    """
    labels = ["R_IAS", "L_IAS", "R_IPS", "R_FCC", "R_FM1", "R_FM5"]
    base = np.array(
        [
            [0.35, 0.30, 0.95],
            [0.35, 0.10, 0.95],
            [0.15, 0.25, 0.97],
            [0.20, 0.30, 0.03],
            [0.40, 0.28, 0.02],
            [0.38, 0.36, 0.02],
        ]
    )
    sway = 0.01 * np.sin(np.linspace(0, np.pi, n_frames))[:, None, None]
    return labels, (base[None, :, :] + sway) * units_per_m
