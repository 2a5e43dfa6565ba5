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
      "frames": "METHOD.md §3 SCS (X anterior, Y proximal, Z lateral; right limb); tibia: rP_shank, femur: rD_thigh",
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

Flexion-dependent points (the authors' subject-specific definition)
-------------------------------------------------------------------
A file with a ``"polynomials"`` key describes contact-point trajectories instead
(Zeighami et al. 2018; the Knee Grand Challenge implants in the authors' toolbox,
docs/knee_contact_points.md step by step)::

    {
      "description": "...", "source": "...",
      "polynomials": "../../data/grand_challenge/contact_points/p_JW.mat",
      "tibia_implant_to_bone": [[0.9947, 0.0212, -0.1002, -0.0029], [...], [...], [0, 0, 0, 1]],
      "femur_implant_to_bone": [[0.9937, -0.0474, -0.1015, -0.0029], [...], [...], [0, 0, 0, 1]]
    }

- ``polynomials``: a MATLAB file (path absolute or relative to the JSON file's folder)
  with the twelve row vectors ``pCM3x``, ``pCM3y``, ``pCM3z``, ``pCL3x`` … (medial and
  lateral contact point on the tibia, segment 3 of the authors' model) and ``pCM5x`` …
  ``pCL5z`` (on the femur, segment 5), MATLAB ``polyval`` order (highest power first),
  of the knee angle FE in degrees (extension +, flexion −), giving a point in m in the
  implant's frame;
- ``tibia_implant_to_bone``, ``femur_implant_to_bone``: the 4×4 homogeneous matrices as
  the authors print them (``T_implant2bone``; for the femur the one with its "origin at
  distal endpoint", before their shift to the hip): the point in the bone's SCS is
  ``T⁻¹·[p; 1]`` — shank SCS from ``rP_shank`` (tibia), thigh SCS from ``rD_thigh``
  (femur), both at the mid-epicondyles;
- optional ``scale`` (default 1): a factor applied to the mapped points (the authors
  multiply by their model's uniform scale, ≈ 1 for a model built on the subject's CT;
  here the implant is the subject's own, so 1);
- the plateau normal is the tibial implant's Y axis mapped to the shank SCS.

The transforms must be rigid (rotation part orthonormal to 1e-3, det > 0, last row
0 0 0 1) and the mapped points right-limb ones at FE = 0 (medial Z < 0 < lateral Z).
:func:`knee_contact_parameters` returns the :class:`JointParameters` with
``tibiofemoral_polynomials`` set (the contact rows are then those of
:mod:`musclecontrib.model.contact_trajectories`; the fixed points are unused).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.contact_trajectories import CONTACT_POINTS, TibiofemoralPolynomials, Vec3
from musclecontrib.model.joints import JointParameters

__all__ = [
    "KNEE_CONTACT_FIELDS",
    "POLYNOMIAL_NAMES",
    "knee_contact_parameters",
    "read_contact_polynomials",
    "read_knee_contact_points",
]

#: The polynomial variables of the authors' ``p_XX.mat``: point name → (x, y, z) names.
POLYNOMIAL_NAMES: dict[str, tuple[str, str, str]] = {
    "tibia_medial": ("pCM3x", "pCM3y", "pCM3z"),
    "tibia_lateral": ("pCL3x", "pCL3y", "pCL3z"),
    "femur_medial": ("pCM5x", "pCM5y", "pCM5z"),
    "femur_lateral": ("pCL5x", "pCL5y", "pCL5z"),
}
_TRANSFORMS = {"shank": "tibia_implant_to_bone", "thigh": "femur_implant_to_bone"}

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
    if "polynomials" in data:
        return data
    for key in KNEE_CONTACT_FIELDS:
        if key not in data:
            raise ModelError(f"{path}: {key!r} is missing (the four points are required, mm)")
        point = np.asarray(data[key], dtype=float) if _numeric_list(data[key]) else None
        if point is None or point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ModelError(f"{path}: {key!r} must be three finite numbers (mm), got {data[key]!r}")
        side = key.split("_")[1]
        if (side == "medial" and point[2] >= 0) or (side == "lateral" and point[2] <= 0):
            raise ModelError(f"{path}: {key!r} has Z = {point[2]:g} mm; right-limb SCS: medial Z < 0, lateral Z > 0")
    return data


def _numeric_list(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)


def knee_contact_parameters(path: str | Path, base: JointParameters | None = None) -> JointParameters:
    """``base`` (default METHOD.md §3) with the file's four tibiofemoral points, or with its
    flexion-dependent contact points (a file with ``"polynomials"``).

    Raises
    ------
    ModelError
        See :func:`read_knee_contact_points`; or a sphere radius outside 1–100 mm.
    """
    data = read_knee_contact_points(path)
    if "polynomials" in data:
        return replace(base or JointParameters(), tibiofemoral_polynomials=read_contact_polynomials(path, data))
    # (3,) points, m (checked on reading); Any as mypy checks a ** dict against every field
    values: dict[str, Any] = {
        field: tuple(float(v) * 1e-3 for v in data[key]) for key, field in KNEE_CONTACT_FIELDS.items()
    }
    params = replace(base or JointParameters(), **values)
    for side, radius in (("medial", params.medial_radius_m), ("lateral", params.lateral_radius_m)):
        if not _RADIUS_RANGE_M[0] <= radius <= _RADIUS_RANGE_M[1]:
            raise ModelError(
                f"{path}: the {side} condyle centre is {radius * 1e3:.1f} mm from its tibial contact point; "
                "expected 1-100 mm (the sphere radius)"
            )
    return params


def _transform(path: Path, data: dict[str, Any], key: str) -> np.ndarray:
    value = data.get(key)
    if value is None:
        raise ModelError(f"{path}: {key!r} is missing (the 4x4 implant-to-bone matrix)")
    ok = isinstance(value, list) and len(value) == 4 and all(_numeric_list(r) and len(r) == 4 for r in value)
    t = np.asarray(value, dtype=float) if ok else None
    if t is None or not np.all(np.isfinite(t)):
        raise ModelError(f"{path}: {key!r} must be a 4x4 list of finite numbers")
    rot = t[:3, :3]
    if (
        not np.allclose(t[3], [0.0, 0.0, 0.0, 1.0])
        or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-3)
        or np.linalg.det(rot) <= 0
    ):
        raise ModelError(
            f"{path}: {key!r} is not a rigid transform (rotation orthonormal to 1e-3, det > 0, last row 0 0 0 1)"
        )
    return t


def _polynomial(path: Path, mat: Path, content: dict[str, Any], name: str) -> np.ndarray:
    if name not in content:
        raise ModelError(f"{path}: polynomial {name!r} is missing from {mat}")
    c = np.asarray(content[name], dtype=float).reshape(-1) if np.size(content[name]) else np.zeros(0)
    if c.size == 0 or not np.all(np.isfinite(c)):
        raise ModelError(f"{path}: polynomial {name!r} in {mat} must be a non-empty row of finite numbers")
    return c[::-1]  # ascending powers


def read_contact_polynomials(path: str | Path, data: dict[str, Any] | None = None) -> TibiofemoralPolynomials:
    """The flexion-dependent contact points of a ``"polynomials"`` file, in this model's SCS.

    Raises
    ------
    ModelError
        One line naming the file and the field: a missing or unreadable ``.mat``, a
        missing or non-numeric polynomial, a transform that is missing or not rigid, a
        bad scale, mapped points on the wrong side at FE = 0.
    """
    import scipy.io

    path = Path(path)
    data = read_knee_contact_points(path) if data is None else data
    ref = data["polynomials"]
    if not isinstance(ref, str) or not ref:
        raise ModelError(f"{path}: 'polynomials' must be the path of a .mat file")
    mat = Path(ref) if Path(ref).is_absolute() else path.parent / ref
    try:
        content = scipy.io.loadmat(str(mat))
    except FileNotFoundError:
        raise ModelError(f"{path}: 'polynomials' file {mat} not found") from None
    except Exception as error:  # scipy raises ValueError, OSError, MatReadError…
        raise ModelError(f"{path}: 'polynomials' file {mat} is not a readable MATLAB file ({error})") from None
    scale = data.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (0.5 <= float(scale) <= 2.0):
        raise ModelError(f"{path}: 'scale' must be a number in [0.5, 2], got {scale!r}")
    transforms = {seg: _transform(path, data, key) for seg, key in _TRANSFORMS.items()}
    raw = {name: [_polynomial(path, mat, content, v) for v in POLYNOMIAL_NAMES[name]] for name in CONTACT_POINTS}
    degree = max(len(c) for cs in raw.values() for c in cs) - 1
    coefficients: list[tuple[str, tuple[Vec3, ...]]] = []
    for name, (segment, side) in CONTACT_POINTS.items():
        implant = np.zeros((degree + 1, 3))
        for axis, c in enumerate(raw[name]):
            implant[: len(c), axis] = c
        t = transforms[segment]
        rot, shift = t[:3, :3], t[:3, 3]
        # s = T⁻¹·[p; 1] = Rᵀ(p − t): the translation enters the constant term only
        bone = implant @ np.linalg.inv(rot).T
        bone[0] -= np.linalg.solve(rot, shift)
        bone *= float(scale)
        z0 = bone[0, 2]
        if (side == "medial" and z0 >= 0) or (side == "lateral" and z0 <= 0):
            raise ModelError(
                f"{path}: {POLYNOMIAL_NAMES[name][2]!r} gives Z = {z0 * 1e3:.1f} mm at FE = 0 in the "
                f"{segment} SCS; right limb: medial Z < 0, lateral Z > 0"
            )
        coefficients.append((name, tuple(_vec3(row) for row in bone)))
    normal = np.linalg.solve(transforms["shank"][:3, :3], [0.0, 1.0, 0.0])
    normal /= np.linalg.norm(normal)
    return TibiofemoralPolynomials(tuple(coefficients), _vec3(normal), source=path.name)


def _vec3(values: NDArray[np.float64]) -> Vec3:
    """A ``(3,)`` array as a tuple of three floats."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)
