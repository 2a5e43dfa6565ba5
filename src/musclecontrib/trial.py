"""The :class:`Trial`: one gait trial as read from a file, in SI units and the lab frame.

Every reader (:mod:`musclecontrib.io`) returns a :class:`Trial`. Nothing here depends
on the file format. Conventions:

- Positions in metres, forces in newtons, moments in newton-metres, times in seconds.
- The lab frame is the file's; its upward vertical is the explicit unit vector
  :attr:`Trial.vertical` (C3D files often have Z up, the authors' toolbox Y up).
- Marker arrays are ``(n_frames, n_markers, 3)``; a missing sample is NaN.
- Force-plate quantities are given at the marker (point) rate, as the **ground
  reaction**: the force and moment of the ground on the body.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from musclecontrib.constants import STANDARD_GRAVITY_M_S2
from musclecontrib.errors import MissingMarkerError, MissingSubjectDataError

Side = Literal["right", "left"]
EventKind = Literal["foot_strike", "foot_off"]


@dataclass(frozen=True)
class Subject:
    """Anthropometry of the participant.

    Attributes
    ----------
    mass_kg
        Body mass, kg (None when the file does not give it).
    height_m
        Standing height, m.
    sex
        ``"male"``, ``"female"`` or None; selects the inertial-parameter table.
    leg_length_m
        Leg length per side (``{"right": 0.73, "left": 0.73}``), m (Vicon
        ``LLegLength``/``RLegLength``, SUBJECT ``R_legLength``...).
    age_years
        Age, years.
    knee_width_m
        Knee width (epicondyles) per side, ``{"right": .., "left": ..}``, m (Vicon
        PROCESSING ``RKneeWidth``/``LKneeWidth``, mm in the file); empty when unknown.
    ankle_width_m
        Ankle width (malleoli) per side, m (``RAnkleWidth``/``LAnkleWidth``).
    implausible
        Values the file gives but that were not used because they are implausible,
        ``{field: reason}`` (e.g. ``{"mass_kg": "PROCESSING:Bodymass = 0 kg ..."}``);
        the field itself is then None (or lacks the side).
    """

    mass_kg: float | None = None
    height_m: float | None = None
    sex: Literal["male", "female"] | None = None
    leg_length_m: dict[str, float] = field(default_factory=dict)
    age_years: float | None = None
    knee_width_m: dict[str, float] = field(default_factory=dict)
    ankle_width_m: dict[str, float] = field(default_factory=dict)
    implausible: dict[str, str] = field(default_factory=dict)

    def require_mass(self, source: str | Path = "") -> float:
        """Body mass in kg, or a :class:`MissingSubjectDataError` naming ``source``."""
        if self.mass_kg is None or not np.isfinite(self.mass_kg) or self.mass_kg <= 0:
            where = f"{source}: " if source else ""
            why = self.implausible.get("mass_kg")
            state = f"not used: {why}" if why else f"missing or not positive ({self.mass_kg!r})"
            raise MissingSubjectDataError(f"{where}body mass is {state}; give it with --mass KG or a subjects CSV")
        return float(self.mass_kg)

    def body_weight_n(self, source: str | Path = "") -> float:
        """Body weight m·g, N."""
        return self.require_mass(source) * STANDARD_GRAVITY_M_S2

    def updated(self, *, source: str | Path = "", **changes: object) -> "Subject":
        """A copy with the given fields replaced (None values are ignored).

        A given body mass or height must be finite and positive
        (:class:`MissingSubjectDataError` naming ``source`` otherwise).
        """
        kept: dict[str, Any] = {k: v for k, v in changes.items() if v is not None}
        where = f"{source}: " if source else ""
        for name, unit in (("mass_kg", "kg"), ("height_m", "m")):
            value = kept.get(name)
            if value is not None and not (np.isfinite(float(value)) and float(value) > 0):
                what = "body mass" if name == "mass_kg" else "height"
                raise MissingSubjectDataError(f"{where}the given {what} ({value!r} {unit}) must be a positive number")
        implausible = {k: v for k, v in self.implausible.items() if k not in kept}
        return replace(self, **kept, implausible=implausible)


@dataclass(frozen=True)
class ForcePlate:
    """One force platform, resampled to the marker rate, lab frame.

    Attributes
    ----------
    name
        ``"plate1"``, ``"plate2"``, ...
    force_n
        Ground reaction force on the body, ``(n_frames, 3)``, N.
    cop_m
        Centre of pressure, ``(n_frames, 3)``, m; NaN where the vertical force is below
        the threshold.
    free_moment_nm
        Free moment: moment of the ground on the body about the vertical axis through
        the CoP, as a vector ``(n_frames, 3)`` along :attr:`Trial.vertical`, N·m; NaN
        where the CoP is undefined.
    corners_m
        The plate's four corners, ``(4, 3)``, m, lab frame.
    threshold_n
        Vertical force under which the plate counts as unloaded, N.
    plate_type
        FORCE_PLATFORM:TYPE of the file (1-4), None when unknown.
    foot
        The foot the file says this wrench loads (an OpenSim ExternalForce applied to
        ``calcn_r``: ``"right"``), None for a physical plate, whose contacts are given
        to the foot nearest the CoP. A wrench with a foot has no outline
        (``corners_m`` NaN): all of it is that foot's.
    """

    name: str
    force_n: np.ndarray
    cop_m: np.ndarray
    free_moment_nm: np.ndarray
    corners_m: np.ndarray
    threshold_n: float
    plate_type: int | None = None
    foot: Side | None = None

    def loaded(self, vertical: np.ndarray) -> np.ndarray:
        """Boolean ``(n_frames,)``: the vertical force exceeds the threshold."""
        fz = self.force_n @ np.asarray(vertical, dtype=float)
        return np.asarray(np.nan_to_num(fz, nan=0.0) > self.threshold_n, dtype=bool)


@dataclass(frozen=True)
class Event:
    """A gait event read from the file (or detected).

    Attributes
    ----------
    time_s
        Time from the first frame of the trial (frame 0 at t = 0), s.
    side
        ``"right"`` or ``"left"``.
    kind
        ``"foot_strike"`` or ``"foot_off"``.
    """

    time_s: float
    side: Side
    kind: EventKind


@dataclass(frozen=True)
class Trial:
    """One gait trial in SI units, lab frame.

    Attributes
    ----------
    source
        Path of the file the trial was read from.
    point_rate_hz
        Marker sampling rate, Hz.
    marker_labels
        Marker labels, in the order of the marker axis.
    markers_m
        Marker positions, ``(n_frames, n_markers, 3)``, m, NaN where missing.
    vertical
        Upward vertical unit vector of the lab frame, ``(3,)``.
    plates
        Force platforms (may be empty).
    analog_rate_hz
        Analog sampling rate, Hz (None without analog data).
    emg_labels
        EMG channel labels.
    emg_v
        Raw EMG, ``(n_analog_samples, n_emg)``, V (None without EMG).
    events
        Gait events, sorted by time.
    subject
        Anthropometry.
    first_frame
        Number of the file's first frame (C3D header; frame 0 of the arrays).
    emg_envelopes
        Already-processed EMG envelopes by channel (e.g. the authors' ``emg.mat``),
        ``{label: (n_points,)}`` over a normalised cycle; empty for raw data. The file
        is one cycle from foot strike to foot strike: ``n_points`` is 101 for
        ``emg.mat``, one per frame for the Grand Challenge files' own ``Emg`` struct.
    emg_mvc
        Maximum voluntary contraction of each envelope channel as the file gives it, in
        the envelope's units (the Grand Challenge files' ``Mvc``); empty when not given.
    segment_q
        Natural coordinates given by the file (the authors' toolbox format), by segment
        name (``"foot"``, ``"shank"``, ``"thigh"``, ``"pelvis"``), ``(n_frames, 12)``,
        [u; rP; rD; w] in m; empty for marker files.
    segment_markers_m
        Markers grouped by segment as in the authors' toolbox format, by segment name,
        ``(n_frames, k, 3)`` m; empty for marker files.
    measured_forces_n
        Joint forces measured in the participant (e.g. by an instrumented knee
        prosthesis), by the name of the model force they measure
        (``"knee.medial_contact"``, ``"knee.lateral_contact"``), ``(n_frames,)`` N at the
        marker rate, compression > 0, NaN where not measured; empty when the file has
        none. They are carried to the results for comparison, never used by the model.
    analog_labels
        Labels of every analog channel of the file (plates' and EMG's included).
    reader
        The library that read the samples (``"ezc3d"``, ``"c3d"``; empty otherwise).
    notes
        What the reader assumed or left out, one sentence each (an implausible subject
        value, a missing unit read as mm, a structure oddity, a fallback reader).
    """

    source: Path
    point_rate_hz: float
    marker_labels: tuple[str, ...]
    markers_m: np.ndarray
    vertical: np.ndarray
    plates: tuple[ForcePlate, ...] = ()
    analog_rate_hz: float | None = None
    emg_labels: tuple[str, ...] = ()
    emg_v: np.ndarray | None = None
    events: tuple[Event, ...] = ()
    subject: Subject = field(default_factory=Subject)
    first_frame: int = 0
    emg_envelopes: dict[str, np.ndarray] = field(default_factory=dict)
    emg_mvc: dict[str, float] = field(default_factory=dict)
    segment_q: dict[str, np.ndarray] = field(default_factory=dict)
    segment_markers_m: dict[str, np.ndarray] = field(default_factory=dict)
    measured_forces_n: dict[str, np.ndarray] = field(default_factory=dict)
    analog_labels: tuple[str, ...] = ()
    reader: str = ""
    notes: tuple[str, ...] = ()

    @property
    def n_frames(self) -> int:
        """Number of marker frames."""
        return int(self.markers_m.shape[0]) if self.markers_m.size else _frames_from_q(self)

    @property
    def times_s(self) -> np.ndarray:
        """Time of each marker frame from the first, ``(n_frames,)``, s."""
        return np.arange(self.n_frames) / self.point_rate_hz

    @property
    def gravity_m_s2(self) -> np.ndarray:
        """Gravity acceleration vector in the lab frame, ``(3,)``, m/s²."""
        return -STANDARD_GRAVITY_M_S2 * np.asarray(self.vertical, dtype=float)

    def has_marker(self, label: str) -> bool:
        """Whether a marker of this label exists."""
        return label in self.marker_labels

    def marker(self, label: str) -> np.ndarray:
        """Trajectory of one marker, ``(n_frames, 3)``, m.

        Raises
        ------
        MissingMarkerError
            When the trial has no marker of this label.
        """
        try:
            index = self.marker_labels.index(label)
        except ValueError:
            raise MissingMarkerError(
                f"{self.source}: marker {label!r} is missing "
                f"(the file has {len(self.marker_labels)} markers; "
                "rename labels with a protocol mapping file if it is called otherwise)"
            ) from None
        return self.markers_m[:, index, :]

    def missing_markers(self, required: tuple[str, ...] | list[str]) -> list[str]:
        """Labels of ``required`` that the trial does not have."""
        return [label for label in required if label not in self.marker_labels]

    def with_markers(self, markers_m: np.ndarray) -> "Trial":
        """A copy with the marker array replaced (same labels)."""
        if markers_m.shape != self.markers_m.shape:
            raise ValueError(f"marker array shape {markers_m.shape} != {self.markers_m.shape}")
        return replace(self, markers_m=markers_m)

    def replace(self, **changes: Any) -> "Trial":
        """A copy with the given fields replaced (any of the dataclass's fields, each of its own type)."""
        return replace(self, **changes)

    def cropped(self, start: int, stop: int) -> "Trial":
        """The frames ``[start, stop)`` as a trial of their own: markers, plates, EMG,
        file coordinates and measured forces cut to them, events shifted to the new first
        frame (those outside dropped), :attr:`first_frame` advanced by ``start``."""
        n = self.n_frames
        if not 0 <= start < stop <= n:
            raise ValueError(f"frames [{start}, {stop}) outside the trial's {n}")
        window = slice(start, stop)
        t0, t1 = start / self.point_rate_hz, (stop - 1) / self.point_rate_hz
        emg = self.emg_v
        if emg is not None and self.analog_rate_hz:
            ratio = self.analog_rate_hz / self.point_rate_hz
            emg = emg[int(round(start * ratio)) : int(round(stop * ratio))]
        half = 0.5 / self.point_rate_hz
        return replace(
            self,
            markers_m=self.markers_m[window] if self.markers_m.size else self.markers_m,
            plates=tuple(
                replace(p, force_n=p.force_n[window], cop_m=p.cop_m[window], free_moment_nm=p.free_moment_nm[window])
                for p in self.plates
            ),
            emg_v=emg,
            events=tuple(replace(e, time_s=e.time_s - t0) for e in self.events if t0 - half <= e.time_s <= t1 + half),
            first_frame=self.first_frame + start,
            segment_q={k: v[window] for k, v in self.segment_q.items()},
            segment_markers_m={k: v[window] for k, v in self.segment_markers_m.items()},
            measured_forces_n={k: v[window] for k, v in self.measured_forces_n.items()},
        )

    def events_of(self, side: Side, kind: EventKind) -> np.ndarray:
        """Times of the events of one side and kind, sorted, s."""
        return np.array(sorted(e.time_s for e in self.events if e.side == side and e.kind == kind))


def _frames_from_q(trial: Trial) -> int:
    for q in trial.segment_q.values():
        return int(q.shape[0])
    return 0
