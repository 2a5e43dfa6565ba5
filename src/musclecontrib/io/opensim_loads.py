"""OpenSim's ground reactions: storage files (``.mot``/``.sto``), ExternalLoads XML,
and a model's body mass (``.osim``).

- :func:`read_storage`: an OpenSim storage, header up to ``endheader``, then a line of
  column labels (the first ``time``) and rows of numbers (tab- or space-separated).
- :func:`read_external_loads`: each enabled ``ExternalForce`` of an ExternalLoads XML:
  the body it is applied to, the frames its force and point are expressed in, and the
  identifiers of its columns (OpenSim appends ``x``, ``y``, ``z``: ``ground_force_v`` →
  ``ground_force_vx/vy/vz``), and the data file it names (relative to the XML).
- :func:`load_plates`: one :class:`~musclecontrib.trial.ForcePlate` per external force,
  at the marker times: the foot it loads from its body (``calcn_r``, ``talus_r``,
  ``toes_r`` → right; ``_l`` → left), its force (N), the point (m) and the torque
  (N·m) expressed in ground.

OpenSim applies each external force at its point, plus its torque. That wrench is
carried to the marker rate as the force and the moment about the lab origin,
``M₀ = p × F + T``, each averaged over the marker frame (a box of one marker period
centred on the frame's time, the signal linear between samples; marker frames outside
the storage's time range are NaN). The centre of pressure is then the point, at the
median height of the given points over the loaded samples, where the moment of the
wrench has no horizontal component, and the free moment the vertical moment left there
(as for a C3D plate, :func:`musclecontrib.io.forceplates.finish_plate`); for a point
on that plane with a vertical torque (OpenSim's examples) this is the given point and
torque. Forces and points expressed in a body other than ``ground`` are refused: they
need the model's kinematics.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from musclecontrib.errors import TrialReadError
from musclecontrib.io.forceplates import RawPlate, finish_plate
from musclecontrib.trial import ForcePlate, Side

__all__ = [
    "ExternalForceSpec",
    "Storage",
    "foot_of_body",
    "load_plates",
    "osim_body_mass",
    "read_external_loads",
    "read_storage",
]


@dataclass(frozen=True, eq=False)
class Storage:
    """An OpenSim storage file: ``time`` (s) and the other columns by label."""

    source: Path
    time_s: np.ndarray
    columns: dict[str, np.ndarray]
    in_degrees: bool

    def column(self, label: str, what: str) -> np.ndarray:
        """One column, or a :class:`TrialReadError` naming the file, the column and ``what``."""
        if label not in self.columns:
            raise TrialReadError(
                f"{self.source}: no column {label!r} ({what}); it has {', '.join(list(self.columns)[:8])}..."
            )
        return self.columns[label]

    def vector(self, prefix: str, what: str) -> np.ndarray:
        """Columns ``prefix`` + ``x``, ``y``, ``z`` as ``(n, 3)``."""
        return np.stack([self.column(prefix + axis, what) for axis in "xyz"], axis=1)


def read_storage(path: str | Path) -> Storage:
    """Read an OpenSim ``.mot``/``.sto`` storage file.

    Raises
    ------
    TrialReadError
        No ``endheader`` line, no ``time`` column, a row that is not numbers or has the
        wrong number of cells, or times that do not increase (naming file and line).
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as error:
        raise TrialReadError(f"{path}: cannot read the storage file ({error.strerror})") from None
    end = next((k for k, line in enumerate(lines) if line.strip().lower() == "endheader"), None)
    if end is None:
        raise TrialReadError(f"{path}: not an OpenSim storage file (no 'endheader' line)")
    header = {}
    for line in lines[:end]:
        if "=" in line:
            key, _, value = line.partition("=")
            header[key.strip().lower()] = value.strip().lower()
    k = end + 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    if k == len(lines):
        raise TrialReadError(f"{path}: no column labels after 'endheader'")
    labels = lines[k].split("\t") if "\t" in lines[k] else lines[k].split()
    labels = [label.strip() for label in labels]
    while labels and not labels[-1]:
        labels.pop()
    if not labels or labels[0].lower() != "time":
        raise TrialReadError(f"{path}: line {k + 1}: the first column must be 'time', got {labels[:1]}")
    rows = []
    for number, line in enumerate(lines[k + 1 :], start=k + 2):
        if not line.strip():
            continue
        cells = line.split()
        if len(cells) != len(labels):
            raise TrialReadError(f"{path}: line {number}: {len(cells)} values for {len(labels)} columns")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise TrialReadError(f"{path}: line {number}: a value is not a number") from None
    if not rows:
        raise TrialReadError(f"{path}: the storage has no rows")
    data = np.array(rows)
    if np.any(np.diff(data[:, 0]) <= 0):
        bad = int(np.flatnonzero(np.diff(data[:, 0]) <= 0)[0]) + k + 3
        raise TrialReadError(f"{path}: line {bad}: time does not increase")
    return Storage(
        source=path,
        time_s=data[:, 0],
        columns={label: data[:, j] for j, label in enumerate(labels) if j > 0},
        in_degrees=header.get("indegrees", "no") == "yes",
    )


@dataclass(frozen=True)
class ExternalForceSpec:
    """One ``ExternalForce`` of an ExternalLoads file.

    Attributes
    ----------
    name
        Its name (``"right"``).
    body
        ``applied_to_body`` (``"calcn_r"``).
    force_identifier, point_identifier, torque_identifier
        Column prefixes (``"ground_force_v"``: ``ground_force_vx/vy/vz``); the point and
        torque may be empty (no such columns).
    force_frame, point_frame
        The bodies force and point are expressed in (``"ground"``).
    """

    name: str
    body: str
    force_identifier: str
    point_identifier: str
    torque_identifier: str
    force_frame: str = "ground"
    point_frame: str = "ground"


def _text(element: ET.Element, tag: str) -> str:
    found = element.find(tag)
    return "" if found is None or found.text is None else found.text.strip()


def _xml_root(path: Path, what: str) -> ET.Element:
    """The root element of an XML file, or one line naming the file and why not."""
    try:
        return ET.parse(path).getroot()
    except OSError as error:
        raise TrialReadError(f"{path}: cannot read {what} ({error.strerror})") from None
    except ET.ParseError as error:
        raise TrialReadError(f"{path}: not a valid XML file ({error})") from None


def read_external_loads(path: str | Path) -> tuple[list[ExternalForceSpec], Path | None]:
    """The enabled external forces of an ExternalLoads XML and the data file it names
    (resolved against the XML's folder; None when it names none).

    Raises
    ------
    TrialReadError
        Not XML, no ``ExternalLoads`` element, or an external force without a body or a
        force identifier (naming the file and the force).
    """
    path = Path(path)
    root = _xml_root(path, "the ExternalLoads file")
    loads = root if root.tag == "ExternalLoads" else root.find(".//ExternalLoads")
    if loads is None:
        raise TrialReadError(f"{path}: no <ExternalLoads> element (not an OpenSim ExternalLoads file)")
    specs = []
    for element in loads.iter("ExternalForce"):
        name = element.get("name", "?")
        if _text(element, "isDisabled").lower() == "true" or _text(element, "appliesForce").lower() == "false":
            continue
        body = _text(element, "applied_to_body")
        force = _text(element, "force_identifier")
        if not body or not force:
            raise TrialReadError(
                f"{path}: ExternalForce {name!r} has no {'applied_to_body' if not body else 'force_identifier'}"
            )
        specs.append(
            ExternalForceSpec(
                name=name,
                body=body,
                force_identifier=force,
                point_identifier=_text(element, "point_identifier"),
                torque_identifier=_text(element, "torque_identifier"),
                force_frame=_text(element, "force_expressed_in_body") or "ground",
                point_frame=_text(element, "point_expressed_in_body") or "ground",
            )
        )
    if not specs:
        raise TrialReadError(f"{path}: no enabled ExternalForce")
    datafile = _text(loads, "datafile")
    return specs, (path.parent / datafile) if datafile else None


def foot_of_body(body: str) -> Side | None:
    """The foot an OpenSim body belongs to (``calcn_r``, ``toes_l``, ``r_foot``), or None."""
    name = body.lower()
    if not re.search(r"calcn|talus|toe|foot", name):
        return None
    if re.search(r"(_r$|^r_|_r_)", name):
        return "right"
    if re.search(r"(_l$|^l_|_l_)", name):
        return "left"
    return None


def _conventional_specs(storage: Storage) -> list[ExternalForceSpec]:
    """External forces from OpenSim's column naming when no XML is given: every
    ``<prefix>vx`` with ``vy``/``vz``, its point ``<prefix minus v>px``, its torque
    with ``force_v`` → ``torque_``."""
    specs = []
    for label in storage.columns:
        if not label.endswith("vx"):
            continue
        force = label[:-1]
        if not all(force + axis in storage.columns for axis in "yz"):
            continue
        point = force[:-1] + "p"
        torque = force.replace("force_v", "torque_") if "force_v" in force else ""
        if not all(point + axis in storage.columns for axis in "xyz"):
            raise TrialReadError(f"{storage.source}: force columns {force}x/y/z have no point columns {point}x/y/z")
        if torque and not all(torque + axis in storage.columns for axis in "xyz"):
            torque = ""
        specs.append(
            ExternalForceSpec(
                name=force.rstrip("_v") or force,
                body="",
                force_identifier=force,
                point_identifier=point,
                torque_identifier=torque,
            )
        )
    if not specs:
        raise TrialReadError(f"{storage.source}: no ground-reaction columns (*_vx, *_vy, *_vz); give --external-loads")
    return specs


def _box_average(time_s: np.ndarray, values: np.ndarray, at_s: np.ndarray, width_s: float) -> np.ndarray:
    """Mean of ``values`` (linear between samples) over ``[t − w/2, t + w/2]`` at each
    ``t`` of ``at_s`` (clipped to the samples' span; NaN outside it), ``(len(at), k)``."""
    steps = np.diff(time_s)[:, None] * 0.5 * (values[1:] + values[:-1])
    integral = np.vstack([np.zeros((1, values.shape[1])), np.cumsum(steps, axis=0)])
    lo = np.clip(at_s - 0.5 * width_s, time_s[0], time_s[-1])
    hi = np.clip(at_s + 0.5 * width_s, time_s[0], time_s[-1])
    out = np.empty((at_s.size, values.shape[1]))
    for j in range(values.shape[1]):  # over the six wrench components, not frames
        c_lo, c_hi = np.interp(lo, time_s, integral[:, j]), np.interp(hi, time_s, integral[:, j])
        point = np.interp(at_s, time_s, values[:, j])
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, j] = np.where(hi > lo, (c_hi - c_lo) / np.maximum(hi - lo, 1e-300), point)
    out[(at_s < time_s[0] - 1e-9) | (at_s > time_s[-1] + 1e-9)] = np.nan
    return out


def _plate(
    storage: Storage, spec: ExternalForceSpec, times_s: np.ndarray, threshold_n: float, vertical: np.ndarray, index: int
) -> ForcePlate:
    for frame, what in ((spec.force_frame, "force"), (spec.point_frame, "point")):
        if frame.lower() != "ground":
            raise TrialReadError(
                f"{storage.source}: ExternalForce {spec.name!r}: its {what} is expressed in {frame!r}; only 'ground' "
                "is supported (a body frame needs the model's kinematics)"
            )
    force = storage.vector(spec.force_identifier, f"force of {spec.name!r}")
    point = storage.vector(spec.point_identifier, f"point of {spec.name!r}") if spec.point_identifier else None
    torque = (
        storage.vector(spec.torque_identifier, f"torque of {spec.name!r}")
        if spec.torque_identifier
        else np.zeros_like(force)
    )
    if point is None:
        raise TrialReadError(
            f"{storage.source}: ExternalForce {spec.name!r} has no point_identifier: "
            "its point of application is unknown"
        )
    moment0 = np.cross(point, force) + torque
    rate = 1.0 / float(np.median(np.diff(times_s))) if times_s.size > 1 else 1.0
    wrench = _box_average(storage.time_s, np.hstack([force, moment0]), times_s, 1.0 / rate)
    fv = force @ vertical
    loaded = fv > threshold_n
    height = float(np.median(point[loaded] @ vertical)) if loaded.any() else 0.0
    centre = height * vertical
    f, m0 = wrench[:, :3], wrench[:, 3:]
    raw = RawPlate(
        name=f"{spec.name or f'force{index + 1}'}",
        force_n=f,
        moment_centre_nm=m0 - np.cross(centre, f),
        centre_m=centre,
        corners_m=np.full((4, 3), np.nan),
        normal_up=vertical,
    )
    plate = finish_plate(raw, vertical, threshold_n)
    return replace(plate, plate_type=None, foot=foot_of_body(spec.body) if spec.body else None)


def _vertical(storage: Storage, specs: list[ExternalForceSpec]) -> np.ndarray:
    """The lab axis the reactions mostly point along (OpenSim's Y when unclear)."""
    total = np.zeros(3)
    for spec in specs:
        force = np.nan_to_num(storage.vector(spec.force_identifier, f"force of {spec.name!r}"))
        size = np.linalg.norm(force, axis=1)
        strong = size > 0.2 * (size.max() if size.size else 0.0)
        total += (force[strong] / size[strong, None]).sum(axis=0) if strong.any() else 0.0
    axis = int(np.argmax(np.abs(total)))
    if not np.isfinite(total).all() or abs(total[axis]) < 0.7 * np.linalg.norm(total):
        return np.array([0.0, 1.0, 0.0])
    out = np.zeros(3)
    out[axis] = math.copysign(1.0, total[axis])
    return out


def load_plates(
    grf: str | Path | None,
    external_loads: str | Path | None,
    times_s: np.ndarray,
    threshold_n: float = 20.0,
    vertical: np.ndarray | None = None,
) -> tuple[tuple[ForcePlate, ...], list[str], np.ndarray]:
    """The ground reactions of an OpenSim storage as plates at the marker times.

    Parameters
    ----------
    grf
        The storage (``.mot``/``.sto``); None: the ExternalLoads' data file.
    external_loads
        The ExternalLoads XML, or None (columns found by OpenSim's naming, feet by the
        CoP).
    times_s
        Times of the marker frames, ``(n_frames,)``, s, on the storage's clock.
    threshold_n
        Vertical force under which a foot counts as unloaded, N.
    vertical
        Upward lab axis; None: the axis the reactions mostly point along (OpenSim's Y
        when unclear).

    Returns
    -------
    plates, notes, vertical
        One plate per external force; what was assumed, one sentence each; the upward
        axis used.
    """
    notes: list[str] = []
    if external_loads is not None:
        specs, datafile = read_external_loads(external_loads)
        if grf is None:
            if datafile is None:
                raise TrialReadError(f"{external_loads}: names no <datafile>; give the ground reactions with --grf")
            grf = datafile
        for spec in specs:
            if foot_of_body(spec.body) is None:
                raise TrialReadError(
                    f"{external_loads}: ExternalForce {spec.name!r} is applied to {spec.body!r}, not a foot body "
                    "(calcn_r, talus_l, toes_r...): only ground reactions on the feet can be analysed"
                )
        storage = read_storage(grf)
    else:
        assert grf is not None
        storage = read_storage(grf)
        specs = _conventional_specs(storage)
        notes.append(
            f"{grf}: no ExternalLoads file: {len(specs)} force set(s) found by OpenSim's column names, each contact "
            "given to the foot nearest its CoP"
        )
    if vertical is None:
        vertical = _vertical(storage, specs)
        if not np.allclose(vertical, (0.0, 1.0, 0.0)):
            notes.append(f"{grf}: the ground reactions point along {vertical.tolist()}, not OpenSim's Y: taken as up")
    plates = tuple(
        _plate(storage, spec, np.asarray(times_s, float), threshold_n, vertical, k) for k, spec in enumerate(specs)
    )
    outside = (times_s < storage.time_s[0] - 1e-9) | (times_s > storage.time_s[-1] + 1e-9)
    if outside.any():
        notes.append(
            f"{grf}: the ground reactions cover t = {storage.time_s[0]:g}-{storage.time_s[-1]:g} s; "
            f"{int(outside.sum())} marker frame(s) outside it have none (NaN)"
        )
    return plates, notes, vertical


def osim_body_mass(path: str | Path) -> tuple[float, int]:
    """Sum of the masses (kg) of an OpenSim model's bodies, and their count.

    Raises
    ------
    TrialReadError
        Not XML, no ``BodySet``, or a body mass that is not a non-negative number.
    """
    path = Path(path)
    root = _xml_root(path, "the OpenSim model")
    body_set = root.find(".//BodySet")
    if body_set is None:
        raise TrialReadError(f"{path}: no <BodySet> (not an OpenSim model)")
    total, count = 0.0, 0
    for body in body_set.iter("Body"):
        text = _text(body, "mass")
        try:
            mass = float(text) if text else 0.0
        except ValueError:
            raise TrialReadError(f"{path}: body {body.get('name', '?')!r}: mass {text!r} is not a number") from None
        if not math.isfinite(mass) or mass < 0:
            raise TrialReadError(f"{path}: body {body.get('name', '?')!r}: mass {text!r} is not a non-negative number")
        total += mass
        count += 1
    if total <= 0:
        raise TrialReadError(f"{path}: its bodies have no mass")
    return total, count
