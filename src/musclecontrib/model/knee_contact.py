"""Subject-specific tibiofemoral contact points (a known implant, a subject-specific model).

METHOD.md §3 gives the tibiofemoral parallel mechanism generic contact points: the
medial and lateral tibial contact points (shank SCS, from ``rP_shank``) and the
condyle sphere centres (thigh SCS, from ``rD_thigh``), the radii being their distances
at the reference pose. A user who knows them for the participant (the geometry of an
instrumented prosthesis, a segmented MRI) sets them with a JSON file
(``--knee-contact-points FILE.json``)::

    {
      "description": "what these points are",
      "source": "where the numbers come from",
      "frames": "METHOD.md §3 SCS: X anterior, Y proximal, Z lateral (right limb); tibia from rP_shank, femur from rD_thigh",
      "tibia_medial_contact_mm":  [-5.0, -20.2, -22.3],
      "tibia_lateral_contact_mm": [ 5.0, -20.2,  22.3],
      "femur_medial_condyle_mm":  [-5.0,   0.6, -22.3],
      "femur_lateral_condyle_mm": [ 5.0,  -0.6,  22.3]
    }

All four points are required, in mm, for a right limb (a left limb is mirrored into a
right one before the model is built, so the file stays a right-limb one: medial Z < 0,
lateral Z > 0). The ligaments, the patellofemoral joint and the ankle keep METHOD.md's
constants. :func:`knee_contact_parameters` returns the :class:`JointParameters` with the
four points replaced; the sphere radii follow (distance of each condyle centre to its
tibial contact point, which must lie between 1 and 100 mm).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.errors import ModelError
from musclecontrib.model.joints import JointParameters

__all__ = ["KNEE_CONTACT_FIELDS", "knee_contact_parameters", "read_knee_contact_points"]

#: JSON keys (mm) → :class:`JointParameters` fields (m).
KNEE_CONTACT_FIELDS: dict[str, str] = {
    "tibia_medial_contact_mm": "tibia_medial_contact",
    "tibia_lateral_contact_mm": "tibia_lateral_contact",
    "femur_medial_condyle_mm": "femur_medial_condyle",
    "femur_lateral_condyle_mm": "femur_lateral_condyle",
}

_RADIUS_RANGE_M = (1e-3, 0.1)


def read_knee_contact_points(path: str | Path) -> dict[str, Any]:
    """The JSON file of contact points, checked (see the module docstring).

    Raises
    ------
    ModelError
        Missing or unreadable file, a missing point, a point that is not three finite
        numbers, a medial point with Z ≥ 0 or a lateral one with Z ≤ 0 (right limb).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelError(f"{path}: knee contact points file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ModelError(f"{path}: not a readable JSON file ({error})") from None
    if not isinstance(data, dict):
        raise ModelError(f"{path}: expected a JSON object with {', '.join(KNEE_CONTACT_FIELDS)}")
    for key in KNEE_CONTACT_FIELDS:
        if key not in data:
            raise ModelError(f"{path}: {key!r} is missing (the four points are required, mm)")
        point = np.asarray(data[key], dtype=float) if _numeric_list(data[key]) else None
        if point is None or point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ModelError(f"{path}: {key!r} must be three finite numbers (mm), got {data[key]!r}")
        side = key.split("_")[1]
        if (side == "medial" and point[2] >= 0) or (side == "lateral" and point[2] <= 0):
            raise ModelError(
                f"{path}: {key!r} has Z = {point[2]:g} mm; right-limb SCS: medial Z < 0, lateral Z > 0"
            )
    return data


def _numeric_list(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)


def knee_contact_parameters(path: str | Path, base: JointParameters | None = None) -> JointParameters:
    """``base`` (default METHOD.md §3) with the file's four tibiofemoral points.

    Raises
    ------
    ModelError
        See :func:`read_knee_contact_points`; or a sphere radius outside 1–100 mm.
    """
    data = read_knee_contact_points(path)
    values = {field: tuple(float(v) * 1e-3 for v in data[key]) for key, field in KNEE_CONTACT_FIELDS.items()}
    params = replace(base or JointParameters(), **values)
    for side, radius in (("medial", params.medial_radius_m), ("lateral", params.lateral_radius_m)):
        if not _RADIUS_RANGE_M[0] <= radius <= _RADIUS_RANGE_M[1]:
            raise ModelError(
                f"{path}: the {side} condyle centre is {radius * 1e3:.1f} mm from its tibial contact point; "
                "expected 1-100 mm (the sphere radius)"
            )
    return params
