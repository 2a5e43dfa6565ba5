"""Reader of OpenSim's marker files (``.trc``, "PathFileType 4").

The format (tab-separated text, as OpenSim's ``TRCFileAdapter`` writes it):

- line 1: ``PathFileType 4 (X/Y/Z) name``;
- lines 2–3: the names and values of ``DataRate``, ``CameraRate``, ``NumFrames``,
  ``NumMarkers``, ``Units`` (``mm``, ``cm`` or ``m``), ``OrigDataRate``,
  ``OrigDataStartFrame``, ``OrigNumFrames``;
- line 4: ``Frame#``, ``Time``, then each marker label followed by two empty cells;
- line 5: ``X1 Y1 Z1 X2 ...``; then (after an optional blank line) one row per frame:
  frame number, time (s), x y z of each marker. An empty cell or ``NaN`` is a
  missing sample; a row that stops early lacks its last markers.

The lab frame is the file's. OpenSim's ground has **Y up** (X forward, Z to the
right): that is the default vertical. Ground reactions come from a separate OpenSim
storage file (``.mot``/``.sto``) and, optionally, the ExternalLoads XML that says which
foot each column set loads (:mod:`musclecontrib.io.opensim_loads`); the lab vertical is
then the loaded plates' mean force direction (snapped to a lab axis) when it is clear,
else Y. A TRC holds no subject data: the body mass comes from the options, or from an
OpenSim model (``.osim``, the sum of its bodies' masses), said in :attr:`Trial.notes`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from musclecontrib.errors import TrialReadError
from musclecontrib.io.forceplates import POSITION_TO_M
from musclecontrib.trial import ForcePlate, Subject, Trial

__all__ = ["read_trc", "read_trc_markers", "OPENSIM_VERTICAL"]

#: OpenSim's ground: Y up.
OPENSIM_VERTICAL = np.array([0.0, 1.0, 0.0])


def _cell(text: str) -> float:
    text = text.strip()
    if not text:
        return math.nan
    return float(text)


def read_trc_markers(path: str | Path) -> tuple[tuple[str, ...], np.ndarray, float, float]:
    """The markers of a TRC file: labels, positions ``(n_frames, n_markers, 3)`` in m
    (NaN where missing), the rate (Hz) and the time of the first frame (s).

    Raises
    ------
    TrialReadError
        The file cannot be read, its header lacks ``DataRate`` or ``Units``, its unit is
        not a length, or a row is not numbers (naming the file and the line).
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as error:
        raise TrialReadError(f"{path}: cannot read the TRC file ({error.strerror})") from None
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise TrialReadError(f"{path}: not a TRC file (its first line does not start with 'PathFileType')")
    keys = [k.strip() for k in lines[1].split("\t")]
    values = [v.strip() for v in lines[2].split("\t")]
    # A header's value line may carry fewer (or more) tab-separated fields than its key line.
    header = dict(zip(keys, values, strict=False))
    for key in ("DataRate", "Units", "NumMarkers"):
        if not header.get(key):
            raise TrialReadError(f"{path}: line 2-3: the TRC header has no {key}")
    try:
        rate = float(header["DataRate"])
        declared = int(float(header["NumMarkers"]))
    except ValueError:
        raise TrialReadError(
            f"{path}: line 3: DataRate {header['DataRate']!r} or NumMarkers {header['NumMarkers']!r} is not a number"
        ) from None
    if not (math.isfinite(rate) and rate > 0):
        raise TrialReadError(f"{path}: line 3: DataRate must be a positive rate in Hz, got {header['DataRate']!r}")
    factor = POSITION_TO_M.get(header["Units"].lower())
    if factor is None:
        raise TrialReadError(f"{path}: line 3: Units {header['Units']!r} is not a length unit (mm, cm or m)")
    names = lines[3].split("\t")
    if len(names) < 2 or names[0].strip() != "Frame#":
        raise TrialReadError(f"{path}: line 4: expected 'Frame#<TAB>Time<TAB>labels...'")
    labels = tuple(names[k].strip() for k in range(2, len(names), 3) if names[k].strip())
    if len(labels) != declared:
        raise TrialReadError(f"{path}: line 4 names {len(labels)} markers, the header's NumMarkers says {declared}")
    if len(set(labels)) != len(labels):
        twice = sorted({label for label in labels if labels.count(label) > 1})
        raise TrialReadError(f"{path}: line 4: marker label(s) {', '.join(twice)} appear twice")
    width = 2 + 3 * len(labels)
    rows: list[list[float]] = []
    for number, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        cells = line.split("\t")[:width]
        try:
            row = [_cell(c) for c in cells]
        except ValueError:
            raise TrialReadError(f"{path}: line {number}: a cell is not a number") from None
        rows.append(row + [math.nan] * (width - len(row)))
    if not rows:
        raise TrialReadError(f"{path}: the TRC file has no frames")
    data = np.array(rows, dtype=float)
    markers = data[:, 2:].reshape(len(rows), len(labels), 3) * factor
    first_time = float(data[0, 1]) if np.isfinite(data[0, 1]) else 0.0
    return labels, markers, rate, first_time


def opensim_companions(path: str | Path) -> dict[str, Path]:
    """The ground reactions of an OpenSim marker trial by OpenSim's naming, for a batch:
    ``<stem>_grf.mot`` (or ``.sto``) beside ``<stem>.trc``, with its ExternalLoads XML
    ``<stem>_grf.xml`` when it exists (``{"grf": …, "external_loads": …}``, as
    :func:`read_trc` takes them).

    Raises
    ------
    TrialReadError
        No ground-reaction file beside the trial (naming the files looked for).
    """
    path = Path(path)
    found: dict[str, Path] = {}
    for suffix in (".mot", ".sto"):
        candidate = path.with_name(f"{path.stem}_grf{suffix}")
        if candidate.is_file():
            found["grf"] = candidate
            break
    if "grf" not in found:
        raise TrialReadError(
            f"{path}: no ground reactions beside it: a batch looks for {path.stem}_grf.mot or "
            f"{path.stem}_grf.sto (with {path.stem}_grf.xml, OpenSim's ExternalLoads) in {path.parent}"
        )
    loads = path.with_name(f"{path.stem}_grf.xml")
    if loads.is_file():
        found["external_loads"] = loads
    return found


def read_trc(
    path: str | Path,
    *,
    grf: str | Path | None = None,
    external_loads: str | Path | None = None,
    osim: str | Path | None = None,
    mass_kg: float | None = None,
    height_m: float | None = None,
    sex: str | None = None,
    vertical: Sequence[float] | np.ndarray | None = None,
    force_threshold_n: float = 20.0,
) -> Trial:
    """Read an OpenSim marker trial, with its ground reactions when given.

    Parameters
    ----------
    path
        The ``.trc`` file.
    grf
        OpenSim storage (``.mot``/``.sto``) of the ground reactions; None: the data
        file named by ``external_loads``, or no plates.
    external_loads
        OpenSim ExternalLoads XML saying which columns load which body (``calcn_r``:
        the right foot); without it, the column sets are found by OpenSim's naming
        (``*_vx``, ``*_px``, ``*_torque_x``) and each contact goes to the nearest foot.
    osim
        OpenSim model: the body mass is the sum of its bodies' masses (``mass_kg``
        overrides it).
    mass_kg, height_m, sex
        Subject values (kg, m, ``"male"``/``"female"``).
    vertical
        Upward lab axis ``(3,)``; None: the loaded plates' force direction, else
        OpenSim's Y.
    force_threshold_n
        Vertical force under which a foot counts as unloaded, N.

    Returns
    -------
    Trial
        Markers in m, lab frame; one plate per external force, at the marker rate, with
        the foot it loads (:attr:`ForcePlate.foot`) when the XML names it.

    Raises
    ------
    TrialReadError
        A file cannot be read or is malformed (naming the file and the line, column or
        element).
    """
    from musclecontrib.io.opensim_loads import load_plates, osim_body_mass

    path = Path(path)
    labels, markers, rate, first_time = read_trc_markers(path)
    notes: list[str] = []
    times = first_time + np.arange(markers.shape[0]) / rate
    up = OPENSIM_VERTICAL.copy()
    if vertical is not None:
        up = np.asarray(vertical, dtype=float).reshape(-1)
        if up.shape != (3,) or not np.isfinite(up).all() or np.linalg.norm(up) == 0:
            raise ValueError(f"vertical must be a non-zero 3-vector, got {vertical!r}")
        up = up / np.linalg.norm(up)
    plates: tuple[ForcePlate, ...] = ()
    if grf is not None or external_loads is not None:
        plates, load_notes, up = load_plates(
            grf, external_loads, times, force_threshold_n, None if vertical is None else up
        )
        notes += load_notes
    subject = Subject()
    if osim is not None and mass_kg is None:
        body_mass, count = osim_body_mass(osim)
        subject = subject.updated(source=osim, mass_kg=body_mass)
        notes.append(f"body mass {body_mass:.1f} kg: the sum of the {count} bodies' masses of {osim}")
    elif osim is not None:
        notes.append(f"body mass {mass_kg} kg given; {osim} not used for the mass")
    subject = subject.updated(source=path, mass_kg=mass_kg, height_m=height_m, sex=_sex(sex))
    if first_time != 0.0:
        notes.append(f"the file's first frame is at t = {first_time:g} s; times here count from it")
    return Trial(
        source=path,
        point_rate_hz=rate,
        marker_labels=labels,
        markers_m=markers,
        vertical=up,
        plates=plates,
        subject=subject,
        reader="trc",
        notes=tuple(notes),
    )


def _sex(sex: str | None) -> str | None:
    if sex is None:
        return None
    if sex not in ("male", "female"):
        raise ValueError(f"sex must be 'male' or 'female', got {sex!r}")
    return sex
