"""Reader of the authors' MATLAB toolbox format (``gait2.mat``, ``emg.mat``).

The format (Moissenet's MSK toolbox, as measured on ``gait2.mat``): one right gait
cycle at ``freq`` Hz, lab frame with Y up and the ground plane at Y = 0.

- ``Segment(1..5)``: 1 = force plate, 2 = foot, 3 = shank, 4 = thigh, 5 = pelvis. Each
  ``Q`` is ``(12, 1, n)`` natural coordinates [u; rP; rD; w] (m); the plate's ``Q(4:6)``
  is the centre of pressure. ``rM`` holds the segment's markers, ``(3, k, n)`` m.
- ``Joint(1).F``, ``Joint(1).M``, ``(3, 1, n)``: force (N) and moment (N·m) of the
  **foot on the ground** at the CoP, lab frame. On gait2.mat the moment is purely
  vertical (its horizontal components are exactly zero): it is the free moment.
- ``gender`` (``'Homme'``/``'Femme'``), ``height`` (cm in gait2.mat; m, cm or mm are
  told apart by size), ``weight`` (kg), ``freq`` (Hz), ``frames``.

Variants of the same format read as well (the Knee Grand Challenge files the authors
converted): ``f``/``n`` for ``freq``/``frames``, ``mass`` for ``weight``, any number of
markers per segment (``Segment(2..5).rM`` holds 4/5/5/3 there; the markers are named by
where they sit, see :mod:`musclecontrib.model.toolbox_markers`), and a struct ``Force``
whose ``KneeMedial``/``KneeLateral`` (N per frame, measured in vivo by an instrumented
prosthesis) become :attr:`Trial.measured_forces_n` under the model's force names
``knee.medial_contact``/``knee.lateral_contact``.

:func:`read_toolbox` stores the **ground on foot** wrench (the negated ``Joint(1)``)
as the trial's single plate ``plate1``: force, CoP (NaN where the vertical force is
below the threshold) and free moment along Y. Should a file's ``Joint(1).M`` have
horizontal components (more than 1e-6 N·m), the CoP is moved in the ground plane to
the point where the moment of the same wrench is vertical, ``p' = p + (v × M)/(v · F)``
(ground-on-foot ``F``, ``M``), so that CoP + force + vertical free moment still
represent the full wrench exactly.

Events: the file is one right gait cycle from foot strike to foot strike. The right
foot strikes are the cycle bounds, t = 0 and t = (n − 1)/freq (the first one is moved
to the plate's loading time if the plate is still unloaded more than two frames into
the cycle). The right foot off is the first time after loading at which the plate's
vertical force falls below the threshold, linearly interpolated between frames. On
gait2.mat (5 N): strikes at 0 and 1.02 s, foot off at 0.619 s (61 % of the cycle).

EMG envelopes are read from an explicit ``emg_path``: an ``emg.mat`` beside the
trial is *not* picked up automatically, because one envelope file often serves
several trial files of a folder and a silent pairing could attach the wrong cycle.
A trial file that holds its own ``Emg`` struct (the Grand Challenge files: for each
muscle a raw field ``<name>_raw`` and its envelope ``<name>``, one value per frame) has
those envelopes read, with the ``Mvc`` struct's value of each (same units) when given;
an ``emg_path`` takes precedence.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.constants import CYCLE_POINTS
from musclecontrib.errors import TrialReadError
from musclecontrib.trial import Event, ForcePlate, Subject, Trial

__all__ = ["read_toolbox", "TOOLBOX_SEGMENTS", "TOOLBOX_EMG_FIELDS", "TOOLBOX_MEASURED_FORCES"]

#: Names given to ``Segment(2..5)`` (``Segment(1)`` is the force plate).
TOOLBOX_SEGMENTS: tuple[str, ...] = ("foot", "shank", "thigh", "pelvis")

#: Measured joint forces of the ``Force`` struct (Knee Grand Challenge files: the
#: instrumented prosthesis, N per frame) and the model force each one measures.
TOOLBOX_MEASURED_FORCES: dict[str, str] = {
    "KneeMedial": "knee.medial_contact",
    "KneeLateral": "knee.lateral_contact",
}

#: Fields of the ``Emg`` struct of ``emg.mat`` (101-point envelopes of the cycle).
TOOLBOX_EMG_FIELDS: tuple[str, ...] = ("tibant", "soleus", "medgas", "vasmed", "rf", "semimem", "gmed", "gmax")

_VERTICAL = np.array([0.0, 1.0, 0.0])
_HORIZONTAL_MOMENT_TOL_NM = 1e-6


def read_toolbox(
    path: str | Path,
    *,
    emg_path: str | Path | None = None,
    force_threshold_n: float = 5.0,
    mass_kg: float | None = None,
    height_m: float | None = None,
    sex: str | None = None,
) -> Trial:
    """Read one gait cycle stored in the authors' toolbox format.

    Parameters
    ----------
    path
        The trial ``.mat`` file (``Segment``, ``Joint``, ``freq``, ...).
    emg_path
        The ``emg.mat`` of the same cycle (struct ``Emg`` with the fields
        :data:`TOOLBOX_EMG_FIELDS`, 101 points each); None reads no envelope.
    force_threshold_n
        Vertical force under which the plate counts as unloaded, N (the authors use 5).
    mass_kg, height_m, sex
        Override the file's weight (kg), height (m) and gender (``"male"``/``"female"``).

    Returns
    -------
    Trial
        ``segment_q`` ``{name: (n, 12)}`` m; ``segment_markers_m`` ``{name: (n, k, 3)}`` m;
        an empty marker array ``(n, 0, 3)``; vertical (0, 1, 0); one plate ``plate1``
        with the ground-on-foot force ``(n, 3)`` N, CoP ``(n, 3)`` m and free moment
        ``(n, 3)`` N·m; right foot strikes and foot off; ``emg_envelopes``
        ``{field: (101,)}``.

    Raises
    ------
    TrialReadError
        The file is missing or not a MATLAB file, or a variable or field is missing or
        has the wrong shape (the message names the file and the field).

    Examples
    --------
    >>> trial = read_toolbox("gait2.mat", emg_path="emg.mat")  # doctest: +SKIP
    >>> trial.segment_q["foot"].shape  # doctest: +SKIP
    (103, 12)
    """
    path = Path(path)
    threshold = float(force_threshold_n)
    if not math.isfinite(threshold) or threshold < 0:
        raise ValueError(f"force_threshold_n must be a non-negative number, got {force_threshold_n!r}")
    content = _load_mat(path)

    segments = _struct_elements(path, content, "Segment", 1 + len(TOOLBOX_SEGMENTS))
    freq_name, freq = _first_scalar(path, content, ("freq", "f"))
    if freq is None or not math.isfinite(freq) or freq <= 0:
        raise TrialReadError(f"{path}: the rate ('freq' or 'f') is missing or not a positive rate ({freq!r})")
    plate_q = _q(path, segments[0], "Segment(1).Q")
    n = plate_q.shape[0]
    segment_q: dict[str, np.ndarray] = {}
    segment_markers: dict[str, np.ndarray] = {}
    for index, name in enumerate(TOOLBOX_SEGMENTS, start=2):
        segment_q[name] = _q(path, segments[index - 1], f"Segment({index}).Q", n)
        segment_markers[name] = _markers(path, segments[index - 1], f"Segment({index}).rM", n)
    frames_name, frames = _first_scalar(path, content, ("frames", "n"))
    if frames is not None and int(frames) != n:
        raise TrialReadError(f"{path}: {frames_name!r} is {frames:g} but Segment(1).Q has {n} frames")

    joint = _struct_elements(path, content, "Joint", 1)[0]
    foot_on_ground_f = _vector_series(path, joint, "F", "Joint(1).F", n)
    foot_on_ground_m = _vector_series(path, joint, "M", "Joint(1).M", n)
    plate = _plate(plate_q[:, 3:6], -foot_on_ground_f, -foot_on_ground_m, threshold)
    events = _events(plate, freq)

    subject = _subject(path, content).updated(
        source=path,
        mass_kg=None if mass_kg is None else float(mass_kg),
        height_m=None if height_m is None else float(height_m),
        sex=_override_sex(sex),
    )
    mvc: dict[str, float]
    if emg_path is not None:
        envelopes, mvc = read_toolbox_emg(emg_path), {}
    else:
        envelopes, mvc = _embedded_emg(path, content, n)
    measured = _measured_forces(path, content, n)
    return Trial(
        source=path,
        point_rate_hz=float(freq),
        marker_labels=(),
        markers_m=np.zeros((n, 0, 3)),
        vertical=_VERTICAL.copy(),
        plates=(plate,),
        events=events,
        subject=subject,
        emg_envelopes=envelopes,
        emg_mvc=mvc,
        segment_q=segment_q,
        segment_markers_m=segment_markers,
        measured_forces_n=measured,
    )


def read_toolbox_emg(path: str | Path) -> dict[str, np.ndarray]:
    """EMG envelopes of a toolbox ``emg.mat``.

    Parameters
    ----------
    path
        A ``.mat`` file with a struct ``Emg`` whose fields :data:`TOOLBOX_EMG_FIELDS`
        are each a vector of 101 points over the gait cycle.

    Returns
    -------
    dict
        ``{field: (101,)}`` float arrays, in the order of :data:`TOOLBOX_EMG_FIELDS`.

    Raises
    ------
    TrialReadError
        Missing file, no ``Emg`` struct, or a missing or malformed field.
    """
    path = Path(path)
    content = _load_mat(path)
    emg = _struct_elements(path, content, "Emg", 1)[0]
    envelopes: dict[str, np.ndarray] = {}
    for field in TOOLBOX_EMG_FIELDS:
        value = _field(path, emg, field, f"Emg.{field}")
        try:
            envelope = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TrialReadError(f"{path}: Emg.{field} is not numeric") from None
        if envelope.size != CYCLE_POINTS:
            raise TrialReadError(
                f"{path}: Emg.{field} has {envelope.size} points, expected {CYCLE_POINTS} (0-100 % of the cycle)"
            )
        envelopes[field] = envelope
    return envelopes


def _embedded_emg(path: Path, content: dict[str, Any], n: int) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The trial file's own ``Emg`` envelopes (``{name: (n,)}``, the fields that have a
    ``<name>_raw`` partner) and ``Mvc`` values (``{name: value}``); empty when absent."""
    if "Emg" not in content:
        return {}, {}
    emg = _struct_elements(path, content, "Emg", 1)[0]
    fields = emg.dtype.names or ()
    names = [name for name in fields if not name.endswith("_raw") and f"{name}_raw" in fields]
    envelopes: dict[str, np.ndarray] = {}
    for name in names:
        envelope = _numeric(path, _field(path, emg, name, f"Emg.{name}"), f"Emg.{name}").reshape(-1)
        if envelope.size != n:
            raise TrialReadError(f"{path}: Emg.{name} has {envelope.size} values, expected one per frame ({n})")
        envelopes[name] = envelope
    mvc: dict[str, float] = {}
    if "Mvc" in content:
        values = _struct_elements(path, content, "Mvc", 1)[0]
        for name in envelopes:
            if name in (values.dtype.names or ()):
                value = _numeric(path, _field(path, values, name, f"Mvc.{name}"), f"Mvc.{name}").reshape(-1)
                if value.size == 1 and np.isfinite(value[0]) and value[0] > 0:
                    mvc[name] = float(value[0])
    return envelopes, mvc


# --------------------------------------------------------------------------------------
# MATLAB content
# --------------------------------------------------------------------------------------


def _load_mat(path: Path) -> dict[str, Any]:
    import scipy.io
    from scipy.io.matlab import MatReadWarning

    if not path.exists():
        raise TrialReadError(f"{path}: file not found")
    if not path.is_file():
        raise TrialReadError(f"{path}: not a regular file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MatReadWarning)
            return scipy.io.loadmat(str(path))
    except NotImplementedError:
        raise TrialReadError(f"{path}: MATLAB v7.3 (HDF5) files are not supported; save with -v7") from None
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError, MatReadError...
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise TrialReadError(f"{path}: not a readable MATLAB file ({message})") from None


def _struct_elements(path: Path, content: dict[str, Any], name: str, count: int) -> list[Any]:
    value = content.get(name)
    if value is None:
        raise TrialReadError(f"{path}: variable {name!r} is missing (not a toolbox file?)")
    if not isinstance(value, np.ndarray) or value.dtype.names is None:
        raise TrialReadError(f"{path}: {name!r} is not a struct")
    if value.size < count:
        raise TrialReadError(f"{path}: {name!r} has {value.size} elements, expected at least {count}")
    return [value.flat[i] for i in range(count)]


def _field(path: Path, element: Any, field: str, where: str) -> Any:
    names = element.dtype.names or ()
    if field not in names:
        raise TrialReadError(f"{path}: field {where} is missing")
    return element[field]


def _numeric(path: Path, value: Any, where: str) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype == object and array.size == 1:
        array = np.asarray(array.item())
    if not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
        raise TrialReadError(f"{path}: {where} is not numeric")
    return array.astype(float)


def _q(path: Path, segment: Any, where: str, n: int | None = None) -> np.ndarray:
    q = _numeric(path, _field(path, segment, "Q", where), where)
    if q.ndim == 3 and q.shape[:2] == (12, 1):
        q = q[:, 0, :]
    if q.ndim != 2 or q.shape[0] != 12 or (n is not None and q.shape[1] != n):
        frames = "n" if n is None else str(n)
        raise TrialReadError(f"{path}: {where} has shape {q.shape}, expected (12, 1, {frames})")
    return q.T.copy()


def _markers(path: Path, segment: Any, where: str, n: int) -> np.ndarray:
    rm = _numeric(path, _field(path, segment, "rM", where), where)
    if rm.ndim == 2 and n == 1 and rm.shape[0] == 3:
        rm = rm[:, :, None]
    if rm.ndim != 3 or rm.shape[0] != 3 or rm.shape[2] != n:
        raise TrialReadError(f"{path}: {where} has shape {rm.shape}, expected (3, k, {n})")
    return np.transpose(rm, (2, 1, 0)).copy()


def _vector_series(path: Path, element: Any, field: str, where: str, n: int) -> np.ndarray:
    value = _numeric(path, _field(path, element, field, where), where)
    if value.ndim == 3 and value.shape[:2] == (3, 1):
        value = value[:, 0, :]
    if value.ndim != 2 or value.shape != (3, n):
        raise TrialReadError(f"{path}: {where} has shape {value.shape}, expected (3, 1, {n})")
    return value.T.copy()


def _first_scalar(path: Path, content: dict[str, Any], names: tuple[str, ...]) -> tuple[str, float | None]:
    """The first of ``names`` present in the file, and its value (None when none is)."""
    for name in names:
        if name in content:
            return name, _scalar(path, content, name)
    return names[0], None


def _measured_forces(path: Path, content: dict[str, Any], n: int) -> dict[str, np.ndarray]:
    """``Force.KneeMedial``/``Force.KneeLateral`` (N per frame) by model force name."""
    value = content.get("Force")
    if value is None:
        return {}
    if not isinstance(value, np.ndarray) or value.dtype.names is None or value.size < 1:
        raise TrialReadError(f"{path}: 'Force' is not a struct")
    element = value.flat[0]
    out: dict[str, np.ndarray] = {}
    for field, name in TOOLBOX_MEASURED_FORCES.items():
        if field not in (element.dtype.names or ()):
            continue
        series = _numeric(path, element[field], f"Force.{field}").reshape(-1)
        if series.size != n:
            raise TrialReadError(f"{path}: Force.{field} has {series.size} values, expected one per frame ({n})")
        out[name] = series.copy()
    return out


def _scalar(path: Path, content: dict[str, Any], name: str) -> float | None:
    if name not in content:
        return None
    array = _numeric(path, content[name], repr(name))
    if array.size != 1:
        raise TrialReadError(f"{path}: {name!r} should be a scalar, has shape {array.shape}")
    return float(array.reshape(-1)[0])


def _text(content: dict[str, Any], name: str) -> str | None:
    value = content.get(name)
    if value is None:
        return None
    array = np.asarray(value).reshape(-1)
    if array.size == 0:
        return None
    return str(array[0]).strip()


# --------------------------------------------------------------------------------------
# Plate, events, subject
# --------------------------------------------------------------------------------------


def _plate(cop: np.ndarray, force: np.ndarray, moment: np.ndarray, threshold: float) -> ForcePlate:
    """Ground-on-foot wrench as a ForcePlate (see the module docstring)."""
    fy = force @ _VERTICAL
    loaded = np.nan_to_num(fy, nan=0.0) > threshold
    vertical_part = (moment @ _VERTICAL)[:, None] * _VERTICAL[None, :]
    horizontal = moment - vertical_part
    cop = cop.copy()
    free = vertical_part.copy()
    shift = loaded & (np.linalg.norm(horizontal, axis=1) > _HORIZONTAL_MOMENT_TOL_NM)
    if shift.any():
        r = np.cross(_VERTICAL, moment[shift]) / fy[shift, None]
        cop[shift] += r
        tau = (moment[shift] - np.cross(r, force[shift])) @ _VERTICAL
        free[shift] = tau[:, None] * _VERTICAL[None, :]
    cop[~loaded] = np.nan
    free[~loaded] = np.nan
    return ForcePlate(
        name="plate1",
        force_n=force,
        cop_m=cop,
        free_moment_nm=free,
        corners_m=np.full((4, 3), np.nan),
        threshold_n=threshold,
    )


def _events(plate: ForcePlate, freq: float) -> tuple[Event, ...]:
    """Right foot strikes at the cycle bounds, foot off at the plate unloading."""
    loaded = plate.loaded(_VERTICAL)
    n = loaded.size
    end_time = (n - 1) / freq
    if not loaded.any():
        return (Event(0.0, "right", "foot_strike"), Event(end_time, "right", "foot_strike"))
    fy = np.nan_to_num(plate.force_n @ _VERTICAL, nan=0.0)
    first = int(np.argmax(loaded))
    start = 0.0 if first <= 2 else _crossing(fy, first - 1, plate.threshold_n) / freq
    events = [Event(start, "right", "foot_strike")]
    after = np.flatnonzero(~loaded[first:])
    if after.size:
        last_loaded = first + int(after[0]) - 1
        events.append(Event(_crossing(fy, last_loaded, plate.threshold_n) / freq, "right", "foot_off"))
    events.append(Event(end_time, "right", "foot_strike"))
    return tuple(events)


def _crossing(values: np.ndarray, i: int, level: float) -> float:
    """Fractional frame in [i, i + 1] where ``values`` crosses ``level``."""
    a, b = float(values[i]), float(values[i + 1])
    if a == b:
        return float(i)
    return i + min(max((level - a) / (b - a), 0.0), 1.0)


def _subject(path: Path, content: dict[str, Any]) -> Subject:
    gender = _text(content, "gender")
    sex = None
    if gender is not None:
        sex = {
            "homme": "male",
            "h": "male",
            "male": "male",
            "m": "male",
            "man": "male",
            "femme": "female",
            "f": "female",
            "female": "female",
            "woman": "female",
        }.get(gender.lower())
    height = _scalar(path, content, "height")
    if height is not None:
        # metres below 3, centimetres below 300, millimetres above
        height = height if height < 3 else (height / 100 if height < 300 else height / 1000)
        height = height if height > 0 else None
    _, weight = _first_scalar(path, content, ("weight", "mass"))
    return Subject(
        mass_kg=weight if weight is not None and weight > 0 else None,
        height_m=height,
        sex=sex,  # type: ignore[arg-type]
    )


def _override_sex(sex: str | None) -> str | None:
    if sex is None:
        return None
    text = str(sex).strip().lower()
    if text not in ("male", "female"):
        raise ValueError(f"sex must be 'male' or 'female', got {sex!r}")
    return text
