"""The participant's anthropometry from a C3D file's SUBJECT, SUBJECTS and PROCESSING groups.

Sources, first found wins:

- a SUBJECT (or SUBJECTS) table: LABELS / VALUES / UNITS (``age``, ``gender`` 0 woman /
  1 man, ``weight`` kg, ``height`` m, ``R_legLength``, ``L_legLength``), as the
  Schreiber & Moissenet (2019) files store it;
- single SUBJECT / SUBJECTS parameters (``MASS``, ``WEIGHT``, ``HEIGHT``, ``GENDER``/``SEX``,
  ``AGE``);
- Vicon's PROCESSING group: ``Bodymass`` (kg), ``Height``, ``LLegLength``/``RLegLength``,
  ``LKneeWidth``/``RKneeWidth``, ``LAnkleWidth``/``RAnkleWidth`` (lengths in mm).

Values may be stored as numbers or as text (``'67'``). Lengths without a unit are read
as m, cm or mm from their size (:func:`length_m`). A length in a group whose unit is a
convention, not stated (PROCESSING's mm), that is implausible in that unit but
plausible in the unit its size implies (``Height = 1.65``: 0.00165 m as mm, 1.65 m as
m) is read in the plausible unit, with a note.

**Implausible values are never used silently**: a mass outside
:data:`PLAUSIBLE_RANGES` (e.g. 0 kg), a height of 67 m, a leg length of 5 m... are set
aside (the field stays None), recorded in :attr:`Subject.implausible` and returned as a
note naming the parameter; the analysis then needs ``--mass``. So is a value whose
parameter is defined twice with different values (a PROCESSING group written twice). When one entry of a
LABELS/VALUES table is implausible, the whole table is distrusted (values shifted by
one against their labels give a plausible mass next to an impossible height).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.io.c3d_structure import Layout
from musclecontrib.trial import Subject

__all__ = ["PLAUSIBLE_RANGES", "subject_from_parameters", "length_m", "parse_sex"]

#: Accepted ranges of each quantity (SI): outside, the value is set aside with a note.
PLAUSIBLE_RANGES: dict[str, tuple[float, float]] = {
    "mass_kg": (5.0, 350.0),
    "height_m": (0.5, 2.6),
    "leg_length_m": (0.25, 1.5),
    "knee_width_m": (0.03, 0.3),
    "ankle_width_m": (0.02, 0.25),
    "age_years": (0.0, 120.0),
}

_TYPICAL_M = {"height_m": 1.7, "leg_length_m": 0.9, "knee_width_m": 0.1, "ankle_width_m": 0.07}
_UNIT = {
    "mass_kg": "kg",
    "height_m": "m",
    "leg_length_m": "m",
    "knee_width_m": "m",
    "ankle_width_m": "m",
    "age_years": "years",
}

#: Normalised parameter names of each quantity; per side ``{side}`` is ``r``/``l``, ``right``/``left``.
_KEYS: dict[str, tuple[str, ...]] = {
    "mass_kg": ("weight", "mass", "bodymass", "bodyweight"),
    "height_m": ("height", "bodyheight", "stature"),
    "age_years": ("age",),
}
_SIDED_KEYS: dict[str, tuple[str, ...]] = {
    "leg_length_m": ("{s}leglength", "{side}leglength", "leglength{side}", "leglength{s}"),
    "knee_width_m": ("{s}kneewidth", "{side}kneewidth", "kneewidth{side}", "kneewidth{s}"),
    "ankle_width_m": ("{s}anklewidth", "{side}anklewidth", "anklewidth{side}", "anklewidth{s}"),
}
_BOTH_SIDES_KEYS = {"leg_length_m": "leglength", "knee_width_m": "kneewidth", "ankle_width_m": "anklewidth"}
_LENGTH_FIELDS = frozenset(_TYPICAL_M)


def _key(name: str) -> str:
    return re.sub(r"[\s_\-]", "", name).lower()


def length_m(value: float, unit: str, typical_m: float) -> float:
    """A length in metres: from its unit if stated, else from its size.

    Without a unit, ``value < 3 * typical_m`` is read as metres, ``< 300 * typical_m``
    as centimetres and larger values as millimetres (a 1.7 m height: < 5.1 -> m,
    < 510 -> cm, else mm).
    """
    factor = _LENGTH_FACTORS.get(unit.strip().lower())
    if factor is None:
        factor = _LENGTH_FACTORS[_unit_by_size(value, typical_m)]
    return value * factor


_LENGTH_FACTORS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}


def _unit_by_size(value: float, typical_m: float) -> str:
    """The length unit a number's size implies (:func:`length_m` without a unit)."""
    return "m" if value < 3 * typical_m else ("cm" if value < 300 * typical_m else "mm")


def parse_sex(value: Any) -> str | None:
    """``"male"``, ``"female"`` or None from 0/1 or a word (English, French)."""
    if value is None:
        return None
    if isinstance(value, (int, float, np.floating, np.integer)):
        return {0: "female", 1: "male"}.get(int(value)) if float(value) in (0.0, 1.0) else None
    text = str(value).strip().lower()
    if text in ("0", "1"):
        return "female" if text == "0" else "male"
    if text in ("m", "male", "man", "h", "homme", "masculin"):
        return "male"
    if text in ("f", "female", "woman", "w", "femme", "feminin", "féminin"):
        return "female"
    return None


class _Entry:
    __slots__ = ("value", "unit", "where", "table", "conflict", "assumed_unit")

    def __init__(
        self,
        value: Any,
        unit: str,
        where: str,
        table: str | None,
        conflict: str | None = None,
        assumed_unit: bool = False,
    ) -> None:
        self.value, self.unit, self.where, self.table, self.conflict = value, unit, where, table, conflict
        #: ``unit`` is the group's convention (PROCESSING lengths in mm), not stated by the file.
        self.assumed_unit = assumed_unit


def subject_from_parameters(path: Path, layout: Layout) -> tuple[Subject, list[str]]:
    """The subject's anthropometry and the notes on values set aside (see the module docstring)."""
    entries: dict[str, _Entry] = {}
    for group in ("SUBJECT", "SUBJECTS"):
        labels = layout.value(group, "LABELS")
        values = layout.param(group, "VALUES")
        if labels and values is not None:
            units = layout.value(group, "UNITS") or []
            vals = values.strings() if values.type_code == -1 else list(values.numbers())
            for i, label in enumerate(labels[: len(vals)]):
                unit = units[i] if i < len(units) else ""
                entries.setdefault(_key(label), _Entry(vals[i], unit, f"{group}:VALUES ({label})", f"{group}:VALUES"))
    for group in ("SUBJECT", "SUBJECTS", "PROCESSING"):
        for name, param in layout.group(group).items():
            if name in ("LABELS", "VALUES", "UNITS", "USED"):
                continue
            first = param.strings()[:1] if param.type_code == -1 else list(param.numbers()[:1])
            if not first:
                continue
            key = _key(name)
            unit = "mm" if group == "PROCESSING" and _is_length_key(key) else ""
            where = f"{group}:{_original_name(name)}"
            conflict = f"{where} (defined twice, with different values)" if (group, name) in layout.conflicts else None
            entries.setdefault(key, _Entry(first[0], unit, where, None, conflict, assumed_unit=bool(unit)))

    found: dict[str, tuple[float, _Entry]] = {}  # field (or field:side) -> (SI value, entry)

    def take(field: str, keys: tuple[str, ...], slot: str) -> None:
        for key in keys:
            entry = entries.get(key)
            if entry is None:
                continue
            try:
                number = float(entry.value)
            except (TypeError, ValueError):
                continue
            if not math.isfinite(number):
                continue
            if field == "mass_kg" and entry.unit.strip().lower() == "g":
                number /= 1000.0
            elif field in _LENGTH_FIELDS and number > 0:
                number = length_m(number, entry.unit, _TYPICAL_M[field])
            found[slot] = (number, entry)
            return

    for field, keys in _KEYS.items():
        take(field, keys, field)
    for field, templates in _SIDED_KEYS.items():
        for side, s in (("right", "r"), ("left", "l")):
            keys = tuple(t.format(s=s, side=side) for t in templates) + (_BOTH_SIDES_KEYS[field],)
            take(field, keys, f"{field}:{side}")

    implausible: dict[str, str] = {}
    bad_tables: set[str] = set()
    unit_notes: list[str] = []
    for slot, (number, entry) in list(found.items()):
        field = slot.split(":")[0]
        low, high = PLAUSIBLE_RANGES[field]
        other = _plausible_other_unit(field, entry)
        if not entry.conflict and not low <= number <= high and other is not None:
            # The group's convention (PROCESSING lengths in mm) gives an implausible
            # value and the size of the number a plausible one: read in that unit, said.
            value, unit = other
            unit_notes.append(
                f"{entry.where} = {_shown(entry.value)} read as {unit} ({value:g} {_UNIT[field]}): as "
                f"{entry.unit}, the group's usual unit, it would be {number:g} {_UNIT[field]}, outside the "
                f"plausible {low:g}-{high:g} {_UNIT[field]}"
            )
            found[slot] = (number := value, entry)
        if entry.conflict:
            implausible[slot] = f"{entry.conflict}: the first gives {number:g} {_UNIT[field]}"
        elif not low <= number <= high:
            implausible[slot] = (
                f"{entry.where} = {_shown(entry.value)} gives {number:g} {_UNIT[field]}, outside "
                f"the plausible {low:g}-{high:g} {_UNIT[field]}"
            )
            if entry.table:
                bad_tables.add(entry.table)
    for slot, (_number, entry) in found.items():
        if slot not in implausible and entry.table in bad_tables:
            implausible[slot] = (
                f"{entry.where} = {_shown(entry.value)} comes from {entry.table}, whose other values are "
                "implausible (values shifted against their labels?)"
            )
    kept = {slot: number for slot, (number, _) in found.items() if slot not in implausible}

    def sided(field: str) -> dict[str, float]:
        return {side: kept[f"{field}:{side}"] for side in ("right", "left") if f"{field}:{side}" in kept}

    sex_entry = entries.get("gender") or entries.get("sex")
    sex = parse_sex(sex_entry.value if sex_entry else None)
    if sex_entry is not None and sex_entry.table in bad_tables:
        sex = None
    subject = Subject(
        mass_kg=kept.get("mass_kg"),
        height_m=kept.get("height_m"),
        sex=sex,  # type: ignore[arg-type]
        leg_length_m=sided("leg_length_m"),
        age_years=kept.get("age_years"),
        knee_width_m=sided("knee_width_m"),
        ankle_width_m=sided("ankle_width_m"),
        implausible={slot.replace(":", "_"): why for slot, why in implausible.items()},
    )
    notes = unit_notes + [f"{why}: not used" for why in implausible.values()]
    return subject, notes


def _plausible_other_unit(field: str, entry: _Entry) -> tuple[float, str] | None:
    """``(SI value, unit)`` of a length whose unit was assumed (not stated by the file),
    read in the unit its size implies (:func:`length_m` without a unit: m, cm or mm),
    when that differs from the assumed unit and is plausible; None otherwise."""
    if field not in _LENGTH_FIELDS or not entry.assumed_unit:
        return None
    try:
        raw = float(entry.value)
    except (TypeError, ValueError):
        return None
    if not math.isfinite(raw) or raw <= 0:
        return None
    typical = _TYPICAL_M[field]
    unit = _unit_by_size(raw, typical)
    if unit == entry.unit.strip().lower():
        return None
    value = length_m(raw, unit, typical)
    low, high = PLAUSIBLE_RANGES[field]
    return (value, unit) if low <= value <= high else None


def _shown(value: Any) -> str:
    """A stored value as written in a message: text quoted, numbers plain (``'67'``, ``67``)."""
    if isinstance(value, str):
        return repr(value)
    try:
        return f"{float(value):g}"
    except (TypeError, ValueError):
        return repr(value)


def _is_length_key(key: str) -> bool:
    if key in ("height", "bodyheight"):
        return True
    return any(part in key for part in ("leglength", "kneewidth", "anklewidth"))


def _original_name(name: str) -> str:
    """Vicon's spelling of a PROCESSING parameter where known (names are upper-cased)."""
    known = {
        "BODYMASS": "Bodymass",
        "HEIGHT": "Height",
        "LLEGLENGTH": "LLegLength",
        "RLEGLENGTH": "RLegLength",
        "LKNEEWIDTH": "LKneeWidth",
        "RKNEEWIDTH": "RKneeWidth",
        "LANKLEWIDTH": "LAnkleWidth",
        "RANKLEWIDTH": "RAnkleWidth",
    }
    return known.get(name, name)
