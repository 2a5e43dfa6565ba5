#!/usr/bin/env python
"""Convert OpenSim's gait2392 model into ``src/musclecontrib/data/geometry/delp1990.json``.

Reads ``gait2392_thelen2003muscle.osim`` (OpenSim 4 XML; the Delp et al. 1990 lower-limb
muscle geometry) with the standard-library XML parser and keeps the right leg: the
bodies pelvis, femur_r, tibia_r, talus_r, calcn_r and toes_r, the joints between them
(with the coordinates and the knee's spline translations), and the 43 right-leg
muscles with their path points (fixed, conditional and moving), maximal isometric
force, optimal fibre length, tendon slack length and pennation angle.

Usage::

    python tools/convert_delp1990.py [OSIM_FILE] [--output FILE] [--check]

``OSIM_FILE`` defaults to ``../shared/data/delp1990/gait2392_thelen2003muscle.osim``.
With ``--check`` nothing is written: the exit status is 1 when the committed file
differs from the conversion. Dev tool: the package never imports it.
"""

from __future__ import annotations

import hashlib
import sys
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.model.geometry import (
    FORMAT,
    FORMAT_VERSION,
    SimmSpline,
    format_geometry_document,
    geometry_from_document,
    run_converter,
)

#: Version of this converter, written in the file header. Bump it when the output changes.
CONVERTER_VERSION = "1.0.0"

PROJECT_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SOURCE = PROJECT_ROOT.parent / "shared" / "data" / "delp1990" / "gait2392_thelen2003muscle.osim"
DEFAULT_OUTPUT = PROJECT_ROOT / "src" / "musclecontrib" / "data" / "geometry" / "delp1990.json"

CITATION = (
    "Delp SL, Loan JP, Hoy MG, Zajac FE, Topp EL, Rosen JM (1990) An interactive "
    "graphics-based model of the lower extremity to study orthopaedic surgical procedures. "
    "IEEE Trans Biomed Eng 37(8):757-767. doi:10.1109/10.102791. As implemented in the "
    "OpenSim gait2392 model (gait2392_thelen2003muscle.osim; Delp, Loan, Hoy, Zajac, Topp, "
    "Rosen, Thelen, Anderson, Seth)."
)
LICENCE = (
    "Creative Commons Attribution 3.0 (CC BY 3.0), as stated in the model's credits: free to "
    "distribute, remix, tweak and build upon, even commercially, with credit to the authors."
)

#: Right-leg bodies kept, with (description, model segment, origin description).
BODIES = {
    "pelvis": (
        "pelvis: right and left hip bones and sacrum",
        "pelvis",
        "gait2392 pelvis frame: X anterior, Y superior, Z to the right; per the model's "
        "documentation the origin is the midpoint of the anterior superior iliac spines (the "
        "file has no landmark to check it; the sartorius origin, on the right anterior superior "
        "iliac spine, lies at Y ~ 0, Z = 0.124 m). Right hip centre at (-0.0707, -0.0661, 0.0835).",
    ),
    "femur_r": (
        "right femur",
        "thigh",
        "right hip centre (origin of the hip joint's child frame); X anterior, Y superior, "
        "Z lateral, parallel to the pelvis frame when the hip coordinates are zero.",
    ),
    "tibia_r": (
        "right tibia and fibula",
        "shank",
        "knee joint frame: its position in the femur frame is the spline translation of the "
        "knee (joint 'knee_r') and the tibia rotates about the femur Z axis by knee_angle_r; "
        "X anterior, Y superior, Z lateral. The ankle centre is 0.43 m below the origin.",
    ),
    "talus_r": (
        "right talus",
        "foot",
        "ankle (talocrural) joint centre (0, -0.43, 0) in the tibia frame; axes parallel to "
        "the tibia's when ankle_angle_r = 0. No path point is fixed to it.",
    ),
    "calcn_r": (
        "right calcaneus with the rest of the foot except the toes",
        "foot",
        "subtalar joint frame origin (-0.04877, -0.04195, 0.00792) in the talus frame; axes "
        "parallel to the talus's when subtalar_angle_r = 0.",
    ),
    "toes_r": (
        "right toes (phalanges)",
        "foot",
        "metatarsophalangeal joint frame origin (0.1788, -0.002, 0.00108) in the calcaneus "
        "frame; axes parallel to the calcaneus's when mtp_angle_r = 0.",
    ),
}
LEG_BODIES = {"femur_r", "tibia_r", "talus_r", "calcn_r", "toes_r"}

#: Right-leg joints kept (name in the file -> short joint name used for joint centres).
JOINTS = {"hip_r": "hip", "knee_r": "knee", "ankle_r": "ankle", "subtalar_r": "subtalar",
          "mtp_r": "mtp"}  # fmt: skip
#: Other joints whose location in the pelvis is stored as a pelvis joint centre.
PELVIS_CENTRES = {"hip_l": "hip_left", "back": "lumbar"}

COORDINATE_NOTES = {
    "hip_flexion_r": "rotation of the femur about the pelvis Z axis (first of Z, X, Y); flexion positive.",
    "hip_adduction_r": "second rotation of the hip (about X); adduction positive.",
    "hip_rotation_r": "third rotation of the hip (about Y); internal rotation positive.",
    "knee_angle_r": "rotation of the tibia about the femur Z axis; 0 at full extension, "
    "flexion negative (range -120 to +10 degrees). The tibia origin translates in the femur "
    "frame along X and Y as splines of this angle (joint 'knee_r').",
    "ankle_angle_r": "rotation of the talus about the ankle axis; dorsiflexion positive.",
    "subtalar_angle_r": "rotation of the calcaneus about the subtalar axis; inversion positive.",
    "mtp_angle_r": "rotation of the toes about the metatarsophalangeal axis; extension positive.",
}
# The signs above are checked against the joint axes (SIGN_CHECKS) at conversion.

#: Sign checks of the coordinate descriptions: a positive rotation (negative for the
#: knee) moves the body-fixed vector towards the direction (derivative axis x vector).
SIGN_CHECKS = {
    "hip_flexion_r": (1.0, (0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),  # distal femur forwards
    "hip_adduction_r": (1.0, (0.0, -1.0, 0.0), (0.0, 0.0, -1.0)),  # distal femur medially
    "hip_rotation_r": (1.0, (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),  # front of femur medially
    "knee_angle_r": (-1.0, (0.0, -1.0, 0.0), (-1.0, 0.0, 0.0)),  # flexion: tibia backwards
    "ankle_angle_r": (1.0, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),  # dorsiflexion: toes up
    "subtalar_angle_r": (1.0, (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)),  # inversion: lateral down
    "mtp_angle_r": (1.0, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),  # extension: toes up
}

#: OpenSim muscle (right leg, without '_r') -> (muscle name, muscle label).
MUSCLES = {
    "glut_med1": ("gluteus_medius", "Gluteus Medius"),
    "glut_med2": ("gluteus_medius", "Gluteus Medius"),
    "glut_med3": ("gluteus_medius", "Gluteus Medius"),
    "glut_min1": ("gluteus_minimus", "Gluteus Minimus"),
    "glut_min2": ("gluteus_minimus", "Gluteus Minimus"),
    "glut_min3": ("gluteus_minimus", "Gluteus Minimus"),
    "semimem": ("semimembranosus", "Semimembranosus"),
    "semiten": ("semitendinosus", "Semitendinosus"),
    "bifemlh": ("biceps_femoris_caput_longum", "Biceps Femoris Caput Longum"),
    "bifemsh": ("biceps_femoris_caput_breve", "Biceps Femoris Caput Breve"),
    "sar": ("sartorius", "Sartorius"),
    "add_long": ("adductor_longus", "Adductor Longus"),
    "add_brev": ("adductor_brevis", "Adductor Brevis"),
    "add_mag1": ("adductor_magnus", "Adductor Magnus"),
    "add_mag2": ("adductor_magnus", "Adductor Magnus"),
    "add_mag3": ("adductor_magnus", "Adductor Magnus"),
    "tfl": ("tensor_fasciae_latae", "Tensor Fasciae Latae"),
    "pect": ("pectineus", "Pectineus"),
    "grac": ("gracilis", "Gracilis"),
    "glut_max1": ("gluteus_maximus", "Gluteus Maximus"),
    "glut_max2": ("gluteus_maximus", "Gluteus Maximus"),
    "glut_max3": ("gluteus_maximus", "Gluteus Maximus"),
    "iliacus": ("iliacus", "Iliacus"),
    "psoas": ("psoas_major", "Psoas Major"),
    "quad_fem": ("quadratus_femoris", "Quadratus Femoris"),
    "gem": ("gemelli", "Gemelli"),
    "peri": ("piriformis", "Piriformis"),
    "rect_fem": ("rectus_femoris", "Rectus Femoris"),
    "vas_med": ("vastus_medialis", "Vastus Medialis"),
    "vas_int": ("vastus_intermedius", "Vastus Intermedius"),
    "vas_lat": ("vastus_lateralis", "Vastus Lateralis"),
    "med_gas": ("gastrocnemius_medialis", "Gastrocnemius Medialis"),
    "lat_gas": ("gastrocnemius_lateralis", "Gastrocnemius Lateralis"),
    "soleus": ("soleus", "Soleus"),
    "tib_post": ("tibialis_posterior", "Tibialis Posterior"),
    "flex_dig": ("flexor_digitorum_longus", "Flexor Digitorum Longus"),
    "flex_hal": ("flexor_hallucis_longus", "Flexor Hallucis Longus"),
    "tib_ant": ("tibialis_anterior", "Tibialis Anterior"),
    "per_brev": ("peroneus_brevis", "Peroneus Brevis"),
    "per_long": ("peroneus_longus", "Peroneus Longus"),
    "per_tert": ("peroneus_tertius", "Peroneus Tertius"),
    "ext_dig": ("extensor_digitorum_longus", "Extensor Digitorum Longus"),
    "ext_hal": ("extensor_hallucis_longus", "Extensor Hallucis Longus"),
}

FRAMES = (
    "Each point is in the frame of its OpenSim body, in metres, right leg: X anterior, "
    "Y superior, Z lateral (to the right), right-handed. All joint offset frames have zero "
    "orientation, so with all coordinates at zero every body frame is parallel to the "
    "pelvis frame. Body origins: femur_r at the hip centre, tibia_r at the knee joint frame "
    "(moving with knee_angle_r), talus_r at the ankle centre, calcn_r at the subtalar joint "
    "frame, toes_r at the metatarsophalangeal joint frame. Joint transforms follow OpenSim's "
    "CustomJoint: rotations 1-3 about their axes in order, then the translations, expressed "
    "in the parent offset frame."
)

MISSING_LANDMARKS = (
    "The model file has no bony landmarks (its marker set is empty and the bone meshes are "
    "not part of it): no anterior or posterior iliac spines, greater trochanter, femoral "
    "epicondyles, tibial tuberosity, fibular head, malleoli, calcaneus or metatarsal heads. "
    "Only joint centres and axes are available for registration (hip centres and lumbar "
    "joint in the pelvis, knee, ankle, subtalar and metatarsophalangeal joints), with the "
    "segment lengths they imply (hip to knee 0.396 m at full extension, knee to ankle 0.43 m)."
)


class ConversionError(RuntimeError):
    """The model file does not have the expected content."""


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------


def _m(value: float) -> float:
    """Length in m, rounded to 0.1 micrometre."""
    return round(float(value), 7) + 0.0


def _rad(value: float) -> float:
    """Angle in rad (or a unit-vector component), rounded to 1e-8."""
    return round(float(value), 8) + 0.0


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConversionError(message)


def _floats(text: str | None, what: str, size: int | None = None) -> list[float]:
    try:
        values = [float(v) for v in (text or "").split()]
    except ValueError as exc:
        raise ConversionError(f"{what}: expected numbers, got {text!r}") from exc
    _require(size is None or len(values) == size, f"{what}: expected {size} numbers, got {text!r}")
    return values


def _text(element: ET.Element, path: str, what: str) -> str:
    found = element.find(path)
    _require(found is not None and found.text is not None, f"{what}: missing <{path}>")
    assert found is not None and found.text is not None
    return found.text.strip()


def _body(socket: str) -> str:
    """'/bodyset/femur_r' -> 'femur_r'."""
    return socket.strip().rstrip("/").split("/")[-1]


def _function(element: ET.Element, coordinate: str | None, what: str) -> dict[str, Any]:
    """An OpenSim function element as a geometry-file function record."""
    kind = element.tag
    if kind == "Constant":
        return {"type": "constant", "value": _m(float(_text(element, "value", what)))}
    if kind == "LinearFunction":
        slope, intercept = _floats(_text(element, "coefficients", what), what, 2)
        return {"type": "linear", "coordinate": coordinate, "coefficients": [slope, intercept]}
    if kind == "SimmSpline":
        x = _floats(_text(element, "x", what), what)
        y = _floats(_text(element, "y", what), what)
        _require(len(x) == len(y) >= 2, f"{what}: spline needs matching x and y (>= 2 knots)")
        return {
            "type": "spline",
            "coordinate": coordinate,
            "x": [_rad(v) for v in x],
            "y": [_m(v) for v in y],
        }
    raise ConversionError(f"{what}: unsupported function type <{kind}>")


def _evaluate(record: dict[str, Any], q: float) -> float:
    if record["type"] == "constant":
        return float(record["value"])
    if record["type"] == "linear":
        slope, intercept = record["coefficients"]
        return slope * q + intercept
    spline = SimmSpline(np.array(record["x"]), np.array(record["y"]))
    return float(spline(q))


# --------------------------------------------------------------------------------------
# Model parts
# --------------------------------------------------------------------------------------


def read_joints(model: ET.Element) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """Right-leg joints (file records) and the coordinates they define."""
    joint_set = model.find("JointSet/objects")
    _require(joint_set is not None, "no <JointSet>")
    assert joint_set is not None
    joints: dict[str, dict[str, Any]] = {}
    coordinates: dict[str, dict[str, Any]] = {}
    for element in joint_set:
        name = element.get("name", "")
        if name not in JOINTS and name not in PELVIS_CENTRES:
            continue
        what = f"joint {name!r}"
        _require(element.tag == "CustomJoint", f"{what}: <{element.tag}> is not a CustomJoint")
        frames = {}
        for frame in element.findall("frames/PhysicalOffsetFrame"):
            orientation = _floats(_text(frame, "orientation", what), what, 3)
            _require(not any(orientation), f"{what}: offset frame with non-zero orientation")
            frames[frame.get("name")] = (
                _body(_text(frame, "socket_parent", what)),
                _floats(_text(frame, "translation", what), what, 3),
            )
        parent, location_parent = frames[_text(element, "socket_parent_frame", what)]
        child, location_child = frames[_text(element, "socket_child_frame", what)]
        names = []
        for coordinate in element.findall("coordinates/Coordinate"):
            cname = coordinate.get("name", "")
            low, high = _floats(_text(coordinate, "range", cname), cname, 2)
            default = float(_text(coordinate, "default_value", cname))
            _require(default == 0.0, f"coordinate {cname!r}: default value {default} is not 0")
            names.append(cname)
            coordinates[cname] = {
                "joint": name,
                "range": [_rad(low), _rad(high)],
                "default_value": 0.0,
                "unit": "rad",
                "description": COORDINATE_NOTES.get(cname, ""),
            }
        transform = []
        for axis in element.findall("SpatialTransform/TransformAxis"):
            axis_name = axis.get("name", "")
            coordinate = (axis.findtext("coordinates") or "").strip() or None
            functions = [child_el for child_el in axis if child_el.tag in (
                "Constant", "LinearFunction", "SimmSpline")]  # fmt: skip
            _require(len(functions) == 1, f"{what} {axis_name}: expected one function")
            record = _function(functions[0], coordinate, f"{what} {axis_name}")
            if axis_name.startswith("rotation"):
                _require(_evaluate(record, 0.0) == 0.0, f"{what} {axis_name}: rotated at q = 0")
            direction = np.array(_floats(_text(axis, "axis", what), what, 3))
            direction = direction / np.linalg.norm(direction)
            transform.append(
                {
                    "name": axis_name,
                    "kind": "rotation" if axis_name.startswith("rotation") else "translation",
                    "axis": [_rad(v) for v in direction],
                    "function": record,
                }
            )
        joints[name] = {
            "parent": parent,
            "child": child,
            "location_in_parent": [_m(v) for v in location_parent],
            "location_in_child": [_m(v) for v in location_child],
            "axis": None,
            "coordinates": names,
            "transform": transform,
        }
    for name in list(JOINTS) + list(PELVIS_CENTRES):
        _require(name in joints, f"joint {name!r} not found")
    _check_signs(joints)
    return joints, coordinates


def _check_signs(joints: dict[str, dict[str, Any]]) -> None:
    """Check the sign conventions stated in COORDINATE_NOTES against the joint axes."""
    for coordinate, (sign, vector, direction) in SIGN_CHECKS.items():
        axes = [
            (np.array(axis["axis"]), axis["function"])
            for name in JOINTS
            for axis in joints[name]["transform"]
            if axis["kind"] == "rotation" and axis["function"].get("coordinate") == coordinate
        ]
        _require(len(axes) == 1, f"coordinate {coordinate!r}: expected one rotation axis")
        axis, function = axes[0]
        _require(function["type"] == "linear", f"coordinate {coordinate!r}: not a linear rotation")
        rate = sign * function["coefficients"][0] * np.cross(axis, vector)
        _require(float(np.dot(rate, direction)) > 0.5, f"coordinate {coordinate!r}: sign differs")


def _translation_at_zero(joint: dict[str, Any]) -> np.ndarray:
    total = np.zeros(3)
    for axis in joint["transform"]:
        if axis["kind"] == "translation":
            total += np.array(axis["axis"]) * _evaluate(axis["function"], 0.0)
    return total


def _single_axis(joint: dict[str, Any]) -> list[float] | None:
    """Axis of a one-coordinate joint (its only coordinate-driven rotation)."""
    driven = [a for a in joint["transform"] if a["kind"] == "rotation" and a["function"]["type"]
              != "constant"]  # fmt: skip
    return driven[0]["axis"] if len(joint["coordinates"]) == 1 and len(driven) == 1 else None


def read_point(element: ET.Element, role: str, what: str) -> dict[str, Any]:
    """One path point (PathPoint, ConditionalPathPoint, MovingPathPoint)."""
    segment = _body(_text(element, "socket_parent_frame", what))
    record: dict[str, Any] = {"role": role, "segment": segment}
    if element.tag == "PathPoint":
        record["kind"] = "fixed"
        record["xyz"] = [_m(v) for v in _floats(_text(element, "location", what), what, 3)]
    elif element.tag == "ConditionalPathPoint":
        low, high = _floats(_text(element, "range", what), what, 2)
        record["kind"] = "conditional"
        record["xyz"] = [_m(v) for v in _floats(_text(element, "location", what), what, 3)]
        record["coordinate"] = _body(_text(element, "socket_coordinate", what))
        record["range"] = [_rad(low), _rad(high)]
    elif element.tag == "MovingPathPoint":
        record["kind"] = "moving"
        functions = {}
        for axis in "xyz":
            holder = element.find(f"{axis}_location")
            _require(holder is not None and len(holder) == 1, f"{what}: no {axis}_location")
            assert holder is not None
            socket = element.findtext(f"socket_{axis}_coordinate")
            coordinate = _body(socket) if socket and socket.strip() else None
            functions[axis] = _function(holder[0], coordinate, f"{what} {axis}")
        record["functions"] = functions
    else:
        raise ConversionError(f"{what}: unsupported path point <{element.tag}>")
    return record


def read_muscles(model: ET.Element) -> list[dict[str, Any]]:
    """The right-leg muscles, in file order."""
    force_set = model.find("ForceSet/objects")
    _require(force_set is not None, "no <ForceSet>")
    assert force_set is not None
    muscles = []
    for element in force_set:
        name = element.get("name", "")
        points_set = element.find("GeometryPath/PathPointSet/objects")
        if not name.endswith("_r") or points_set is None:
            continue
        bodies = {_body(p.findtext("socket_parent_frame") or "") for p in points_set}
        if not bodies & LEG_BODIES:
            continue  # trunk muscles (pelvis to torso)
        short = name[: -len("_r")]
        what = f"muscle {name!r}"
        _require(short in MUSCLES, f"{what}: not in the muscle map")
        _require(bodies <= set(BODIES), f"{what}: path point on {sorted(bodies - set(BODIES))}")
        wraps = element.find("GeometryPath/PathWrapSet/objects")
        _require(wraps is None or len(wraps) == 0, f"{what}: has wrapping (not converted)")
        elements = list(points_set)
        points = []
        for k, point in enumerate(elements):
            role = "origin" if k == 0 else "insertion" if k == len(elements) - 1 else "via"
            points.append(read_point(point, role, f"{what} point {point.get('name')}"))
        muscle, label = MUSCLES[short]
        muscles.append(
            {
                "name": short,
                "unit": short,
                "muscle": muscle,
                "label": label,
                "source_name": name,
                "max_isometric_force_n": round(float(_text(element, "max_isometric_force", what)), 3),
                "optimal_fibre_length_m": _m(float(_text(element, "optimal_fiber_length", what))),
                "tendon_slack_length_m": _m(float(_text(element, "tendon_slack_length", what))),
                "pennation_angle_rad": _rad(float(_text(element, "pennation_angle_at_optimal", what))),
                "points": points,
            }
        )
    _require(len(muscles) == 43, f"{len(muscles)} right-leg muscles, expected 43")
    return muscles


def _wrap_objects(model: ET.Element) -> int:
    """Number of wrap objects defined on all bodies."""
    return sum(len(wrap_set.findall("objects/*")) for wrap_set in model.iter("WrapObjectSet"))


def _point_coordinates(point: dict[str, Any]) -> set[str]:
    """Coordinates a path point record depends on."""
    if point["kind"] == "conditional":
        return {point["coordinate"]}
    if point["kind"] == "moving":
        return {f["coordinate"] for f in point["functions"].values() if f.get("coordinate")}
    return set()


# --------------------------------------------------------------------------------------
# Document
# --------------------------------------------------------------------------------------


def build_document(source: Path) -> dict[str, Any]:
    """Read the OpenSim model ``source`` and build the right-leg geometry document."""
    source = Path(source)
    _require(source.is_file(), f"{source}: file not found")
    try:
        root = ET.parse(source).getroot()
    except ET.ParseError as exc:
        raise ConversionError(f"{source}: not valid XML ({exc})") from exc
    model = root.find("Model")
    _require(model is not None, f"{source}: no <Model>")
    assert model is not None
    units = (model.findtext("length_units") or "").strip()
    _require(units == "meters", f"{source}: length units {units!r}, expected meters")
    credits = " ".join((model.findtext("credits") or "").split())
    _require("CCBY 3.0" in credits or "CC BY 3.0" in credits, f"{source}: licence not in credits")
    body_names = {b.get("name") for b in model.findall("BodySet/objects/Body")}
    _require(set(BODIES) <= body_names, f"{source}: missing bodies {set(BODIES) - body_names}")
    _require("patella_r" not in body_names, f"{source}: has a patella body (not converted)")

    joints, coordinates = read_joints(model)
    muscles = read_muscles(model)

    # ---- segments: joint centres and axes ------------------------------------------
    segments: dict[str, dict[str, Any]] = {}
    for name, (description, model_segment, origin) in BODIES.items():
        segments[name] = {
            "description": description,
            "model_segment": model_segment,
            "origin": origin,
            "landmarks": {},
            "joint_centres": {},
            "joint_axes": {},
        }
    for name, short in JOINTS.items():
        joint = joints[name]
        centre_parent = np.array(joint["location_in_parent"]) + _translation_at_zero(joint)
        segments[joint["parent"]]["joint_centres"][short] = [_m(v) for v in centre_parent]
        segments[joint["child"]]["joint_centres"][short] = joint["location_in_child"]
        axis = _single_axis(joint)
        if axis is not None:
            segments[joint["parent"]]["joint_axes"][short] = axis
            segments[joint["child"]]["joint_axes"][short] = axis
    for name, short in PELVIS_CENTRES.items():
        _require(joints[name]["parent"] == "pelvis", f"joint {name!r}: parent is not the pelvis")
        segments["pelvis"]["joint_centres"][short] = joints[name]["location_in_parent"]

    joint_records = {}
    for name in JOINTS:
        joint = joints[name]
        coordinate_list = ", ".join(joint["coordinates"])
        description = f"OpenSim CustomJoint {name!r}; coordinates {coordinate_list}."
        if name == "knee_r":
            description += (
                " The tibia origin lies at (tx(q), ty(q), 0) in the femur frame (splines of "
                "knee_angle_r, translation1 and translation2) and the tibia is rotated by "
                "knee_angle_r about the femur Z axis (rotation1)."
            )
        joint_records[name] = {**joint, "axis": _single_axis(joint), "description": description}

    used_coordinates = set().union(*(_point_coordinates(p) for m in muscles for p in m["points"]))
    for coordinate in sorted(used_coordinates):
        _require(coordinate in coordinates, f"path points use unknown coordinate {coordinate!r}")

    # ---- lines and muscles ---------------------------------------------------------
    lines = []
    grouped: dict[str, dict[str, Any]] = {}
    for m in muscles:
        notes = []
        kinds = {p["kind"] for p in m["points"]}
        if "conditional" in kinds:
            switching = sorted({p["coordinate"] for p in m["points"] if p["kind"] == "conditional"})
            notes.append(f"Conditional path point(s) switched by {', '.join(switching)}.")
        if "moving" in kinds:
            notes.append(
                "Moving insertion on the tibia (splines of knee_angle_r): gait2392 has no "
                "patella and routes the quadriceps to the tibia (Delp 1990)."
            )
        lines.append(
            {
                "name": m["name"],
                "unit": m["unit"],
                "muscle": m["muscle"],
                "source_name": m["source_name"],
                "path_type": None,
                "max_isometric_force_n": m["max_isometric_force_n"],
                "pcsa_m2": None,
                "optimal_fibre_length_m": m["optimal_fibre_length_m"],
                "tendon_slack_length_m": m["tendon_slack_length_m"],
                "pennation_angle_rad": m["pennation_angle_rad"],
                "wrapping": [],
                "notes": notes,
                "points": m["points"],
            }
        )
        entry = grouped.setdefault(m["muscle"], {"name": m["muscle"], "label": m["label"],
                                                 "units": []})  # fmt: skip
        entry["units"].append(m["unit"])

    header = {
        "name": "delp1990",
        "title": "Delp et al. (1990) lower-limb muscle geometry (OpenSim gait2392), right leg",
        "citation": CITATION,
        "licence": LICENCE,
        "side": "right",
        "units": {"length": "m", "area": "m^2", "angle": "rad", "force": "N"},
        "frames": FRAMES,
        "converter": {"script": "tools/convert_delp1990.py", "version": CONVERTER_VERSION},
        "source": {
            "description": "OpenSim gait2392 model with Thelen (2003) muscles; right leg",
            "files": [{"name": source.name, "sha256": hashlib.sha256(source.read_bytes()).hexdigest()}],
            "credits": credits,
        },
        "counts": {"lines": len(lines), "units": len(lines), "muscles": len(grouped)},
        "spline": "SimmSpline knots (OpenSim/SIMM cubic spline with Forsythe-Malcolm-Moler end "
        "conditions, linear extrapolation outside the knots; two knots: a straight line).",
        "notes": [
            MISSING_LANDMARKS,
            "Each OpenSim muscle is one line of action and its own unit; the three bundles of "
            "the gluteus maximus, medius and minimus and of the adductor magnus are pooled into "
            f"one muscle each: {len(lines)} lines in {len(grouped)} muscles.",
            "Roles: the first path point is the origin, the last the insertion, the others via "
            "points (the file does not label them).",
            "Conditional path points are in the path only while their coordinate is within "
            "their range (knee_angle_r for the hamstrings, gracilis, gastrocnemii and "
            "quadriceps; hip_flexion_r for the iliacus and psoas). They make the path, and the "
            "line-of-action matrix, switch at the range limits.",
            "No patella: the quadriceps insert on the tibia through moving path points whose "
            "tibia-frame coordinates are splines of knee_angle_r.",
            f"The model defines {_wrap_objects(model)} wrapping objects and no muscle wraps: no wrapping surface.",
            "Only the right leg is converted; the trunk muscles (erector spinae, obliques) and "
            "the left leg are left out.",
        ],
    }
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "header": header,
        "muscles": list(grouped.values()),
        "segments": segments,
        "joints": joint_records,
        "coordinates": {
            name: coordinates[name] for name in coordinates if coordinates[name]["joint"] in JOINTS
        },  # fmt: skip
        "wrapping_surfaces": {},
        "lines": lines,
        "ligaments": [],
    }


def convert(source: Path) -> str:
    """JSON text of the right-leg Delp geometry converted from the model ``source``."""
    document = build_document(Path(source))
    text = format_geometry_document(document)
    geometry_from_document(document, "converted Delp 1990 document")  # must load
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    return run_converter(
        argv,
        description=__doc__.split("\n\n")[0],
        convert=convert,
        default_source=DEFAULT_SOURCE,
        default_output=DEFAULT_OUTPUT,
        source_help="the gait2392 .osim file",
        errors=ConversionError,
    )


if __name__ == "__main__":
    sys.exit(main())
