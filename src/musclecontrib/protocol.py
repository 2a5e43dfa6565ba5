"""Marker protocols as data: which label is which anatomical landmark.

A protocol is a JSON file (``data/protocols/*.json``) mapping, per segment, landmark
roles (``"lateral_epicondyle"``) to marker labels. Labels of the thigh, shank and foot
use ``{side}``, replaced by the side's prefix (``"R_"``, ``"L_"``). The default is the
IOR/ISB set of the Schreiber & Moissenet (2019) data. A lab with other labels renames
its markers with a mapping file (:func:`read_label_mapping`) instead of editing code.

Optional fields of a protocol file:

- ``"kind"``: ``"landmarks"`` (default: every landmark is a marker) or
  ``"plug-in-gait"`` (joint centres by the Conventional Gait Model rules from the
  subject's measurements, :mod:`musclecontrib.model.plug_in_gait`);
- ``"optional"``: ``{segment: {role: substitute}}``, landmarks the model can do
  without, with the sentence that says what replaces them (reported in the results);
- ``"alternatives"``: ``{segment: {role: label}}``, a marker that stands in for a
  missing landmark (Plug-in-Gait's SACR for the two PSIS: only their midpoint is used);
- ``"tracking"``: ``{segment: [label, ...]}``, extra markers of a segment (a pelvis
  cluster, a thigh wand) used to reconstruct missing landmarks from the static trial;
- ``"static_only"``: ``{segment: [role, ...]}``, landmarks palpated in the static trial
  only (OpenSim's example: the epicondyles and malleoli, with thigh and shank clusters
  in the walking trial): a walking trial without them is complete when a static trial
  is given, they are rebuilt through the segment's other points, and without a static
  trial the error says so;
- ``"measurements"``: the subject measurements the protocol needs (documentation).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from musclecontrib.errors import MissingMarkerError, MissingSubjectDataError, MuscleContribError
from musclecontrib.trial import Side, Trial

#: Segments of the model that carry markers, proximal to distal.
MARKER_SEGMENTS: tuple[str, ...] = ("pelvis", "thigh", "shank", "foot")

#: Protocol kinds: how the joint centres and segment axes come from the markers.
PROTOCOL_KINDS: tuple[str, ...] = ("landmarks", "plug-in-gait")

#: The landmark roles each kind builds the segments from (METHOD.md §2); a protocol
#: may have more (tracking landmarks such as the trochanter), optional or not.
KIND_ROLES: dict[str, dict[str, tuple[str, ...]]] = {
    "landmarks": {
        "pelvis": ("asis_right", "asis_left", "psis_right", "psis_left"),
        "thigh": ("lateral_epicondyle", "medial_epicondyle"),
        "shank": ("lateral_malleolus", "medial_malleolus"),
        "foot": ("calcaneus", "first_metatarsal_head", "fifth_metatarsal_head"),
    },
    "plug-in-gait": {
        "pelvis": ("asis_right", "asis_left", "psis_right", "psis_left"),
        "thigh": ("thigh_wand", "knee"),
        "shank": ("tibia_wand", "ankle"),
        "foot": ("calcaneus", "second_metatarsal_head"),
    },
}


@dataclass(frozen=True)
class Protocol:
    """A marker protocol.

    Attributes
    ----------
    name
        Short name (``"ior"``).
    title
        Human-readable title.
    landmarks
        ``{segment: {role: label template}}``.
    side_prefix
        ``{"right": "R_", "left": "L_"}``.
    """

    name: str
    title: str
    landmarks: dict[str, dict[str, str]]
    side_prefix: dict[str, str]
    kind: str = "landmarks"
    optional: dict[str, dict[str, str]] = field(default_factory=dict)
    alternatives: dict[str, dict[str, str]] = field(default_factory=dict)
    tracking: dict[str, tuple[str, ...]] = field(default_factory=dict)
    static_only: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def _format(self, template: str, side: Side) -> str:
        return template.format(side=self.side_prefix[side])

    def label(self, segment: str, role: str, side: Side) -> str:
        """Marker label of a landmark role on one side."""
        try:
            template = self.landmarks[segment][role]
        except KeyError:
            raise MuscleContribError(
                f"protocol {self.name!r} has no landmark {role!r} on segment {segment!r}"
            ) from None
        return self._format(template, side)

    def segment_labels(self, segment: str, side: Side) -> dict[str, str]:
        """``{role: label}`` of one segment on one side."""
        return {role: self.label(segment, role, side) for role in self.landmarks[segment]}

    def is_optional(self, segment: str, role: str) -> bool:
        """Whether the model can do without this landmark."""
        return role in self.optional.get(segment, {})

    def substitute(self, segment: str, role: str) -> str:
        """What replaces an optional landmark (a sentence for the results)."""
        return self.optional.get(segment, {}).get(role, "")

    def is_static_only(self, segment: str, role: str) -> bool:
        """Whether this landmark is palpated in the static trial only."""
        return role in self.static_only.get(segment, ())

    def static_only_labels(self, side: Side) -> tuple[str, ...]:
        """Labels of the static-only landmarks of one limb (and the pelvis)."""
        return tuple(
            self.label(segment, role, "right" if segment == "pelvis" else side)
            for segment in MARKER_SEGMENTS
            for role in self.static_only.get(segment, ())
        )

    def alternative_label(self, segment: str, role: str, side: Side) -> str | None:
        """The marker that stands in for a missing landmark, or None."""
        template = self.alternatives.get(segment, {}).get(role)
        return None if template is None else self._format(template, side)

    def tracking_labels(self, segment: str, side: Side) -> tuple[str, ...]:
        """Extra markers of a segment (clusters, wands), not landmarks."""
        return tuple(self._format(t, side) for t in self.tracking.get(segment, ()))

    def required_labels(self, side: Side) -> tuple[str, ...]:
        """Every label the model needs for one limb (and the pelvis), in segment order
        (optional landmarks excluded)."""
        labels: list[str] = []
        for segment in MARKER_SEGMENTS:
            labels.extend(
                label
                for role, label in self.segment_labels(segment, side).items()
                if not self.is_optional(segment, role)
            )
        return tuple(labels)

    def segment_markers(self, segment: str, side: Side) -> tuple[str, ...]:
        """Every marker of a segment the protocol knows: landmarks (optional ones
        included), alternatives and tracking markers, without repeats."""
        labels = list(self.segment_labels(segment, side).values())
        labels += [self._format(t, side) for t in self.alternatives.get(segment, {}).values()]
        labels += self.tracking_labels(segment, side)
        return tuple(dict.fromkeys(labels))

    def all_markers(self) -> tuple[str, ...]:
        """Every marker label the protocol knows, both sides, in segment order."""
        labels: list[str] = []
        for segment in MARKER_SEGMENTS:
            for side in ("right", "left"):
                labels.extend(self.segment_markers(segment, side))
        return tuple(dict.fromkeys(labels))

    def select(self, trial: Trial, keep: tuple[str, ...] | list[str] = ()) -> Trial:
        """The trial with only the protocol's markers, and those of ``keep`` (in the
        file's order).

        Other points (upper-body markers, a Plug-in-Gait file's angles, forces and
        powers stored as points) cannot change the analysis, and their gaps must not
        stop it; ``keep`` names the unknown markers that may track a segment (clusters,
        :func:`musclecontrib.model.marker_set.cluster_candidates`).
        """
        trial = self.match_case(trial)
        known = set(self.all_markers()) | set(keep)
        kept = [k for k, label in enumerate(trial.marker_labels) if label in known]
        if len(kept) == len(trial.marker_labels):
            return trial
        return replace(
            trial, marker_labels=tuple(trial.marker_labels[k] for k in kept), markers_m=trial.markers_m[:, kept]
        )

    def match_case(self, trial: Trial) -> Trial:
        """The trial with its labels that differ from the protocol's only in case renamed
        to the protocol's (``r_ias`` → ``R_IAS``), said in its notes.

        A label is renamed only when exactly one protocol label matches it without case
        and the trial does not already have that label.
        """
        by_upper: dict[str, list[str]] = {}
        for label in self.all_markers():
            by_upper.setdefault(label.upper(), []).append(label)
        present = set(trial.marker_labels)
        renamed: dict[str, str] = {}
        for label in trial.marker_labels:
            if label in by_upper.get(label.upper(), ()):
                continue
            candidates = by_upper.get(label.upper(), [])
            if len(candidates) == 1 and candidates[0] not in present and candidates[0] not in renamed.values():
                renamed[label] = candidates[0]
        if not renamed:
            return trial
        shown = ", ".join(f"{a} → {b}" for a, b in list(renamed.items())[:6]) + (", ..." if len(renamed) > 6 else "")
        return replace(
            trial,
            marker_labels=tuple(renamed.get(label, label) for label in trial.marker_labels),
            notes=(
                *trial.notes,
                f"{len(renamed)} marker label(s) matched to the {self.name} protocol without case: {shown}",
            ),
        )

    def missing_required(self, trial: Trial, side: Side) -> list[str]:
        """Required landmark labels the trial lacks (absent, or NaN in every frame) and
        that no alternative marker of the trial replaces."""
        missing = []
        for segment in MARKER_SEGMENTS:
            for role, label in self.segment_labels(segment, side).items():
                if self.is_optional(segment, role) or _present(trial, label):
                    continue
                alternative = self.alternative_label(segment, role, side)
                if alternative is not None and _present(trial, alternative):
                    continue
                missing.append(label)
        return list(dict.fromkeys(missing))

    def check(self, trial: Trial, side: Side) -> None:
        """Raise :class:`MissingMarkerError` listing every required label the trial lacks."""
        missing = self.missing_required(trial, side)
        static_only = [label for label in missing if label in self.static_only_labels(side)]
        if static_only and len(static_only) == len(missing):
            raise MissingMarkerError(
                f"{trial.source}: the {self.name} protocol takes {', '.join(static_only)} from the static trial "
                "only: give the static trial with --static"
            )
        if missing:
            raise MissingMarkerError(
                f"{trial.source}: the {self.name} protocol needs markers missing from the "
                f"file: {', '.join(missing)} (rename labels with --marker-map FILE, or give a "
                "static trial that has them and at least three other markers of the segment)"
            )

    def foot_labels(self, trial: Trial, side: Side) -> list[str]:
        """The foot markers of one side that the trial has (heel first)."""
        return [label for label in self.segment_markers("foot", side) if _present(trial, label)]

    def pelvis_labels(self, trial: Trial) -> list[str]:
        """The pelvis markers the trial has."""
        return [label for label in self.segment_markers("pelvis", "right") if _present(trial, label)]


def _present(trial: Trial, label: str) -> bool:
    """The trial has this marker with at least one finite sample."""
    if not trial.has_marker(label):
        return False
    return bool(np.isfinite(trial.marker(label)).any())


def load_protocol(name_or_path: str | Path = "ior") -> Protocol:
    """Load a packaged protocol by name, or a protocol JSON file by path."""
    path = Path(name_or_path)
    if path.suffix == ".json" and path.exists():
        text = path.read_text(encoding="utf-8")
        source = str(path)
    else:
        package = resources.files("musclecontrib") / "data" / "protocols" / f"{name_or_path}.json"
        if not package.is_file():
            raise MuscleContribError(
                f"unknown marker protocol {name_or_path!r} (packaged: {', '.join(available_protocols())})"
            )
        text = package.read_text(encoding="utf-8")
        source = str(name_or_path)
    try:
        data = json.loads(text)
        protocol = Protocol(
            name=str(data["name"]),
            title=str(data.get("title", data["name"])),
            landmarks={seg: dict(roles) for seg, roles in data["landmarks"].items()},
            side_prefix=dict(data["side_prefix"]),
            kind=str(data.get("kind", "landmarks")),
            optional={
                seg: {str(k): str(v) for k, v in roles.items()} for seg, roles in data.get("optional", {}).items()
            },
            alternatives={
                seg: {str(k): str(v) for k, v in roles.items()} for seg, roles in data.get("alternatives", {}).items()
            },
            tracking={seg: tuple(str(v) for v in labels) for seg, labels in data.get("tracking", {}).items()},
            static_only={seg: tuple(str(v) for v in roles) for seg, roles in data.get("static_only", {}).items()},
        )
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise MuscleContribError(f"{source}: not a valid protocol file ({error})") from None
    if protocol.kind not in PROTOCOL_KINDS:
        raise MuscleContribError(f"{source}: protocol kind {protocol.kind!r} is not one of {', '.join(PROTOCOL_KINDS)}")
    needed = KIND_ROLES[protocol.kind]
    for segment, roles in needed.items():
        have = set(protocol.landmarks.get(segment, {}))
        lacking = [role for role in roles if role not in have]
        if lacking:
            raise MuscleContribError(
                f"{source}: a {protocol.kind} protocol needs the {segment} landmarks {', '.join(lacking)}"
            )
    for segment, optional_roles in protocol.optional.items():
        for role in optional_roles:
            if role not in protocol.landmarks.get(segment, {}):
                raise MuscleContribError(f"{source}: optional landmark {role!r} is not a {segment} landmark")
            if role in needed.get(segment, ()):
                raise MuscleContribError(
                    f"{source}: the {segment} landmark {role!r} builds the segment; it cannot be optional"
                )
    for segment, roles in protocol.static_only.items():
        for role in roles:
            if role not in protocol.landmarks.get(segment, {}):
                raise MuscleContribError(f"{source}: static-only landmark {role!r} is not a {segment} landmark")
    return protocol


def available_protocols() -> tuple[str, ...]:
    """Names of the packaged protocols."""
    folder = resources.files("musclecontrib") / "data" / "protocols"
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".json")))


def other_protocol_hint(trial: Trial, current: Protocol, side: Side) -> str:
    """``"; the file has every landmark of the plug-in-gait protocol for the right limb:
    add --protocol plug-in-gait"`` when a packaged protocol other than ``current`` finds
    every required landmark of ``side`` in the trial (labels matched without case), else ""."""
    for name in available_protocols():
        if name == current.name:
            continue
        try:
            other = load_protocol(name)
        except MuscleContribError:
            continue
        if not other.missing_required(other.match_case(trial), side):
            return f"; the file has every landmark of the {name} protocol for the {side} limb: add --protocol {name}"
    return ""


def read_label_mapping(path: str | Path) -> dict[str, str]:
    """Read a label mapping file: ``{label in the file: protocol label}``.

    Two formats: a JSON object, or a CSV with two columns ``file_label,protocol_label``
    (a header line with these names is optional).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise MuscleContribError(f"{path}: cannot read the marker mapping ({error.strerror})") from None
    if path.suffix.lower() == ".json":
        try:
            mapping = json.loads(text)
        except ValueError as error:
            raise MuscleContribError(f"{path}: invalid JSON marker mapping ({error})") from None
        if not isinstance(mapping, dict) or not all(isinstance(v, str) for v in mapping.values()):
            raise MuscleContribError(f"{path}: a JSON marker mapping is an object of label strings")
        return {str(k): v for k, v in mapping.items()}
    mapping = {}
    for number, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or row[0].strip().startswith("#"):
            continue
        if len(row) != 2:
            raise MuscleContribError(f"{path}: line {number}: expected 'file_label,protocol_label'")
        source_label, target_label = (cell.strip() for cell in row)
        if number == 1 and (source_label, target_label) == ("file_label", "protocol_label"):
            continue
        mapping[source_label] = target_label
    return mapping


def rename_markers(trial: Trial, mapping: dict[str, str]) -> Trial:
    """A copy of the trial with marker labels renamed by ``mapping`` (others kept).

    Raises
    ------
    MuscleContribError
        When two markers would end up with the same label.
    """
    labels = tuple(mapping.get(label, label) for label in trial.marker_labels)
    seen: set[str] = set()
    for label in labels:
        if label in seen:
            raise MuscleContribError(f"{trial.source}: the marker mapping gives two markers the label {label!r}")
        seen.add(label)
    return replace(trial, marker_labels=labels)


# --------------------------------------------------------------------------------------
# Subject measurements (Plug-in-Gait)
# --------------------------------------------------------------------------------------

#: Default marker diameter of Plug-in-Gait, m (PROCESSING ``MarkerDiameter`` overrides).
DEFAULT_MARKER_DIAMETER_M = 0.014


@dataclass(frozen=True)
class SubjectMeasurements:
    """The subject measurements Plug-in-Gait needs (one subject, both sides), m.

    Attributes
    ----------
    leg_length_m
        ``{"right": ..., "left": ...}`` leg length (ASIS to medial malleolus), m.
    knee_width_m, ankle_width_m
        ``{"right": ..., "left": ...}`` knee width (across the epicondyles) and ankle
        width (across the malleoli), m.
    inter_asis_m
        Measured ASIS distance, m; None: taken from the markers.
    asis_trochanter_m
        ``{"right": ..., "left": ...}`` measured ASIS–trochanter distance, m; a side
        that is absent uses the Plug-in-Gait regression 0.1288·LL − 48.56 mm.
    marker_diameter_m
        Marker diameter, m.
    source
        Where the values come from (for the results).
    """

    leg_length_m: dict[str, float]
    knee_width_m: dict[str, float]
    ankle_width_m: dict[str, float]
    inter_asis_m: float | None = None
    asis_trochanter_m: dict[str, float] = field(default_factory=dict)
    marker_diameter_m: float = DEFAULT_MARKER_DIAMETER_M
    source: str = ""

    def mirrored(self) -> "SubjectMeasurements":
        """The same measurements with right and left swapped (for a mirrored left limb)."""

        def swap(d: dict[str, float]) -> dict[str, float]:
            return {("left" if k == "right" else "right"): v for k, v in d.items()}

        return replace(
            self,
            leg_length_m=swap(self.leg_length_m),
            knee_width_m=swap(self.knee_width_m),
            ankle_width_m=swap(self.ankle_width_m),
            asis_trochanter_m=swap(self.asis_trochanter_m),
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready values in mm (the unit of Vicon's PROCESSING)."""

        def mm(d: dict[str, float]) -> dict[str, float]:
            return {k: round(1000.0 * v, 2) for k, v in d.items()}

        return {
            "leg_length_mm": mm(self.leg_length_m),
            "knee_width_mm": mm(self.knee_width_m),
            "ankle_width_mm": mm(self.ankle_width_m),
            "inter_asis_mm": None if self.inter_asis_m is None else round(1000.0 * self.inter_asis_m, 2),
            "asis_trochanter_mm": mm(self.asis_trochanter_m),
            "marker_diameter_mm": round(1000.0 * self.marker_diameter_m, 2),
            "source": self.source,
        }


#: PROCESSING parameters (Vicon, mm) of each measurement and side.
_PROCESSING_KEYS: dict[str, dict[str, str]] = {
    "leg_length_m": {"right": "RLEGLENGTH", "left": "LLEGLENGTH"},
    "knee_width_m": {"right": "RKNEEWIDTH", "left": "LKNEEWIDTH"},
    "ankle_width_m": {"right": "RANKLEWIDTH", "left": "LANKLEWIDTH"},
    "asis_trochanter_m": {"right": "RASISTROCANTERDISTANCE", "left": "LASISTROCANTERDISTANCE"},
}


def processing_parameters_mm(trial: Trial) -> dict[str, float]:
    """Positive numeric values of the C3D PROCESSING group of the trial's file (Vicon
    writes lengths there in mm), keys upper case; empty for other files.

    A zero means "not measured" in Plug-in-Gait and is left out.
    """
    path = Path(trial.source)
    if path.suffix.lower() != ".c3d" or not path.is_file():
        return {}
    import ezc3d  # the trial was read (and its parameter section checked) already

    group = ezc3d.c3d(str(path))["parameters"].get("PROCESSING", {})
    out: dict[str, float] = {}
    for name, param in group.items():
        if not isinstance(param, dict) or name.startswith("__"):
            continue
        value = np.atleast_1d(np.asarray(param.get("value", []), dtype=object))
        try:
            number = float(value[0]) if value.size else float("nan")
        except (TypeError, ValueError):
            continue
        if np.isfinite(number) and number > 0:
            out[name.upper()] = number
    return out


def subject_measurements(
    trial: Trial,
    *,
    static: Trial | None = None,
    leg_length_m: float | dict[str, float] | None = None,
    knee_width_m: float | dict[str, float] | None = None,
    ankle_width_m: float | dict[str, float] | None = None,
) -> SubjectMeasurements:
    """The Plug-in-Gait measurements of a subject, from the options, else the trial's
    subject, else the PROCESSING group of the walking then the static trial's file.

    A single option value applies to both sides.

    Raises
    ------
    MissingSubjectDataError
        A leg length, knee width or ankle width is unknown (names what and where to
        give it).
    """
    given = {"leg_length_m": leg_length_m, "knee_width_m": knee_width_m, "ankle_width_m": ankle_width_m}
    tables = [processing_parameters_mm(t) for t in (trial, static) if t is not None]
    values: dict[str, dict[str, float]] = {}
    origins: set[str] = set()
    for key, sides in _PROCESSING_KEYS.items():
        values[key] = {}
        option = given.get(key)
        from_subject = getattr(trial.subject, key, None)
        for side, parameter in sides.items():
            if option is not None:
                values[key][side] = float(option[side] if isinstance(option, dict) else option)
                origins.add("options")
            elif isinstance(from_subject, dict) and from_subject.get(side):
                values[key][side] = float(from_subject[side])
                origins.add("the trial's subject")
            else:
                for table in tables:
                    if parameter in table:
                        values[key][side] = table[parameter] / 1000.0
                        origins.add("PROCESSING")
                        break
    missing = [
        f"{_PROCESSING_KEYS[key][side]} ({flag})"
        for key, flag in (
            ("leg_length_m", "--leg-length"),
            ("knee_width_m", "--knee-width"),
            ("ankle_width_m", "--ankle-width"),
        )
        for side in ("right", "left")
        if side not in values[key]
    ]
    if missing:
        raise MissingSubjectDataError(
            f"{trial.source}: the plug-in-gait protocol needs the subject's leg length, knee width and ankle "
            f"width per side; missing: {', '.join(dict.fromkeys(missing))} (give them in the C3D PROCESSING "
            "group, or with the options in m)"
        )
    for key, low, high in (("leg_length_m", 0.3, 1.5), ("knee_width_m", 0.04, 0.25), ("ankle_width_m", 0.03, 0.2)):
        for side, value in values[key].items():
            if not low <= value <= high:
                raise MissingSubjectDataError(
                    f"{trial.source}: {key[:-2].replace('_', ' ')} of the {side} side is {value:.3f} m, outside "
                    f"{low}-{high} m: check its unit (the options take m, PROCESSING mm)"
                )
    inter_asis = next((t["INTERASISDISTANCE"] / 1000.0 for t in tables if "INTERASISDISTANCE" in t), None)
    diameter = next((t["MARKERDIAMETER"] / 1000.0 for t in tables if "MARKERDIAMETER" in t), DEFAULT_MARKER_DIAMETER_M)
    return SubjectMeasurements(
        leg_length_m=values["leg_length_m"],
        knee_width_m=values["knee_width_m"],
        ankle_width_m=values["ankle_width_m"],
        inter_asis_m=inter_asis,
        asis_trochanter_m=values["asis_trochanter_m"],
        marker_diameter_m=diameter,
        source=", ".join(sorted(origins)) or "PROCESSING",
    )
