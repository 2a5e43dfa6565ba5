#!/usr/bin/env python
"""Convert the TLEM 2.0 tables into ``src/musclecontrib/data/geometry/tlem2.json``.

Reads the TLEM 2.0 dataset (Carbone et al. 2015) as distributed: Table 1 (muscle parts),
Table 2 (ligaments), A1 (used only to check the patella and talus origins), A2 (bony
landmarks), A3 (muscle-tendon elements), A4 (ligament elements), A5 (wrapping
cylinders), A6 (joint centres and axes), A7 (architecture), and
``Additional_bony_landmarks.mat``. It checks the counts (166 elements, 55 parts,
38 muscles) and the frame conventions, and writes the geometry document that
:mod:`musclecontrib.model.geometry` reads.

Usage::

    python tools/convert_tlem2.py [SOURCE_DIR] [--output FILE] [--check]

``SOURCE_DIR`` defaults to ``../shared/data/tlem2``. With ``--check`` nothing is
written: the exit status is 1 when the committed file differs from the conversion.

Dev tool: needs openpyxl (the ``tools`` extra) and scipy; the package never imports it.
"""

from __future__ import annotations

import hashlib
import re
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.model.geometry import (
    FORMAT,
    FORMAT_VERSION,
    format_geometry_document,
    geometry_from_document,
    run_converter,
)

#: Version of this converter, written in the file header. Bump it when the output changes.
CONVERTER_VERSION = "1.0.0"

PROJECT_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SOURCE = PROJECT_ROOT.parent / "shared" / "data" / "tlem2"
DEFAULT_OUTPUT = PROJECT_ROOT / "src" / "musclecontrib" / "data" / "geometry" / "tlem2.json"

TABLE_1 = "Table_1_Muscle_list.xlsx"
TABLE_2 = "Table_2_Ligaments_list.xlsx"
TABLE_A1 = "Table_A1_Inertial_Parameters.xlsx"
TABLE_A2 = "Table_A2_Bony_landmarks.xlsx"
TABLE_A3 = "Table_A3_Muscle-tendon_lines-of-action.xlsx"
TABLE_A4 = "Table_A4_Ligament_lines-of-action.xlsx"
TABLE_A5 = "Table_A5_Wrapping_Surfaces.xlsx"
TABLE_A6 = "Table_A6_Joint_Center_and_Axes.xlsx"
TABLE_A7 = "Table_A7_Muscle-tendon_architecture.xlsx"
EXTRA_LANDMARKS = "Additional_bony_landmarks.mat"
SOURCE_FILES = (
    TABLE_1, TABLE_2, TABLE_A1, TABLE_A2, TABLE_A3, TABLE_A4, TABLE_A5, TABLE_A6, TABLE_A7,
    EXTRA_LANDMARKS,
)  # fmt: skip

CITATION = (
    "Carbone V, Fluit R, Pellikaan P, van der Krogt MM, Janssen D, Damsgaard M, Vigneron L, "
    "Feilkas T, Koopman HFJM, Verdonschot N (2015) TLEM 2.0 - A comprehensive musculoskeletal "
    "geometry dataset for subject-specific modeling of lower extremity. J Biomech 48(5):734-741. "
    "doi:10.1016/j.jbiomech.2014.12.034"
)
LICENCE = (
    "TLEM 2.0 dataset (TLEMsafe project), as redistributed in a public repository under the "
    "European Union Public Licence EUPL-1.2; research use with citation of Carbone et al. (2015)."
)

#: Source segment names (A3, A4, A5, A6) -> names in the geometry file.
SEGMENTS = {
    "Pelvis": "pelvis",
    "Femur": "femur",
    "Patella": "patella",
    "Tibia": "tibia",
    "Talus": "talus",
    "Foot": "foot",
}
#: Segment of A3 that is not a bone of the dataset (Psoas Major origins, no coordinates).
SPINE = "Spine*"

#: Muscles (label) -> their parts in Table 1. 55 parts, 38 muscles. The two gemelli are
#: pooled into one muscle: A7 gives them the same fibre length and PCSA.
MUSCLES: dict[str, tuple[str, ...]] = {
    "Adductor Brevis": (
        "Adductor Brevis Distal", "Adductor Brevis Mid", "Adductor Brevis Proximal",
    ),
    "Adductor Longus": ("Adductor Longus",),
    "Adductor Magnus": (
        "Adductor Magnus Distal", "Adductor Magnus Mid", "Adductor Magnus Proximal",
    ),
    "Biceps Femoris Caput Breve": ("Biceps Femoris Caput Breve",),
    "Biceps Femoris Caput Longum": ("Biceps Femoris Caput Longum",),
    "Extensor Digitorum Longus": ("Extensor Digitorum Longus",),
    "Extensor Hallucis Longus": ("Extensor Hallucis Longus",),
    "Flexor Digitorum Longus": ("Flexor Digitorum Longus",),
    "Flexor Hallucis Longus": ("Flexor Hallucis Longus",),
    "Gastrocnemius Lateralis": ("Gastrocnemius Lateralis",),
    "Gastrocnemius Medialis": ("Gastrocnemius Medialis",),
    "Gemelli": ("Gemellus Inferior", "Gemellus Superior"),
    "Gluteus Maximus": ("Gluteus Maximus Inferior", "Gluteus Maximus Superior"),
    "Gluteus Medius": ("Gluteus Medius Anterior", "Gluteus Medius Posterior"),
    "Gluteus Minimus": (
        "Gluteus Minimus Anterior", "Gluteus Minimus Mid", "Gluteus Minimus Posterior",
    ),
    "Gracilis": ("Gracilis",),
    "Iliacus": ("Iliacus Lateralis", "Iliacus Medialis", "Iliacus Mid"),
    "Obturator Externus": ("Obturator Externus Inferior", "Obturator Externus Superior"),
    "Obturator Internus": ("Obturator Internus",),
    "Pectineus": ("Pectineus",),
    "Peroneus Brevis": ("Peroneus Brevis",),
    "Peroneus Longus": ("Peroneus Longus",),
    "Piriformis": ("Piriformis",),
    "Plantaris": ("Plantaris",),
    "Popliteus": ("Popliteus",),
    "Psoas Major": ("Psoas Major",),
    "Quadratus Femoris": ("Quadratus Femoris",),
    "Rectus Femoris": ("Rectus Femoris",),
    "Sartorius": ("Sartorius",),
    "Semimembranosus": ("Semimembranosus",),
    "Semitendinosus": ("Semitendinosus",),
    "Soleus": ("Soleus Lateralis", "Soleus Medialis"),
    "Tensor Fasciae Latae": ("Tensor Fasciae Latae",),
    "Tibialis Anterior": ("Tibialis Anterior",),
    "Tibialis Posterior": ("Tibialis Posterior Lateralis", "Tibialis Posterior Medialis"),
    "Vastus Intermedius": ("Vastus Intermedius",),
    "Vastus Lateralis": ("Vastus Lateralis Inferior", "Vastus Lateralis Superior"),
    "Vastus Medialis": (
        "Vastus Medialis Inferior", "Vastus Medialis Mid", "Vastus Medialis Superior",
    ),
}  # fmt: skip

#: A3 element names whose A7 row is not the name without spaces.
A7_NAMES = {
    # A7 splits the rectus femoris by insertion side; element 1 inserts on the lateral
    # side of the patella (Z > 0), element 2 on the medial side (checked below).
    "Rectus Femoris 1": "RectusFemorisLateralis1",
    "Rectus Femoris 2": "RectusFemorisMedialis1",
}

#: A5 cylinders -> the Table 1 parts that wrap over them (by name).
WRAPPING = {
    "Gluteus Maximus": ("Gluteus Maximus Inferior", "Gluteus Maximus Superior"),
    "Iliopsoas": ("Iliacus Lateralis", "Iliacus Medialis", "Iliacus Mid", "Psoas Major"),
    "Quadriceps Femoris": (
        "Rectus Femoris", "Vastus Intermedius", "Vastus Lateralis Inferior",
        "Vastus Lateralis Superior", "Vastus Medialis Inferior", "Vastus Medialis Mid",
        "Vastus Medialis Superior",
    ),
    "Gastrocnemius": ("Gastrocnemius Lateralis", "Gastrocnemius Medialis"),
}  # fmt: skip

#: A2 sections and labels -> (segment, landmark key).
A2_LANDMARKS = {
    ("PELVIS", "Right Anterior Superior Iliac Spine"): "right_asis",
    ("PELVIS", "Left Anterior Superior Iliac Spine"): "left_asis",
    ("PELVIS", "Right Posterior Superior Iliac Spine"): "right_psis",
    ("PELVIS", "Left Posterior Superior Iliac Spine"): "left_psis",
    ("PELVIS", "Right Anterior Inferior Iliac Spine"): "right_aiis",
    ("PELVIS", "Right Pubic Tubercle"): "right_pubic_tubercle",
    ("PELVIS", "Right Ischial Spine"): "right_ischial_spine",
    ("FEMUR", "Medial Epicondyle"): "medial_epicondyle",
    ("FEMUR", "Lateral Epicondyle"): "lateral_epicondyle",
    ("FEMUR", "Lesser Trochanter"): "lesser_trochanter",
    ("FEMUR", "Greater Trochanter"): "greater_trochanter",
    ("TIBIA", "Medial Condyle"): "medial_condyle",
    ("TIBIA", "Lateral Condyle"): "lateral_condyle",
    ("TIBIA", "Tibial Tuberosity"): "tibial_tuberosity",
    ("TIBIA", "Fibular Head"): "fibular_head",
    ("TIBIA", "Medial Malleolus"): "medial_malleolus",
    ("TIBIA", "Lateral Malleolus"): "lateral_malleolus",
    ("FOOT", "First Metatarsal Contact"): "first_metatarsal_contact",
    ("FOOT", "Second Metatarsal Contact"): "second_metatarsal_contact",
    ("FOOT", "Fifth Metatarsal Contact"): "fifth_metatarsal_contact",
    ("FOOT", "Heel Contact"): "heel_contact",
    ("FOOT", "Big Toe"): "big_toe",
}
A2_SECTIONS = {"PELVIS": "pelvis", "FEMUR": "femur", "TIBIA": "tibia", "FOOT": "foot"}

#: Landmarks of the .mat file (mm) -> key; None where A2 already gives the landmark.
MAT_LANDMARKS = {
    "Pelvis": {
        "RightAnteriorSuperiorIliacSpine": "right_asis",
        "LeftAnteriorSuperiorIliacSpine": "left_asis",
        "RightPosteriorSuperiorIliacSpine": "right_psis",
        "LeftPosteriorSuperiorIliacSpine": "left_psis",
        "RightAnteriorInferiorIliacSpine": "right_aiis",
        "RightPubicTubercle": "right_pubic_tubercle",
        "RightIschialSpine": "right_ischial_spine",
        "RightAcetabularRoof": "right_acetabular_roof",
        "RightInferiorIschialTuberosity": "right_inferior_ischial_tuberosity",
        "RightPosteriorIschialTuberosity": "right_posterior_ischial_tuberosity",
        "RightPosteriorInferiorIliacSpine": "right_piis",
        "RightSuperiorIliacCrest": "right_superior_iliac_crest",
        "RightIliacTubercle": "right_iliac_tubercle",
        "RightMedialPubis": "right_medial_pubis",
        "RightMedialIlium": "right_medial_ilium",
    },
    "Femur": {
        "MedialEpicondyle": "medial_epicondyle",
        "LateralEpicondyle": "lateral_epicondyle",
        "LesserTrochanter": "lesser_trochanter",
        "GreaterTrochanter": "greater_trochanter",
        "SuperiorGreaterTrochanter": "superior_greater_trochanter",
        "MedialPosteriorCondyle": "medial_posterior_condyle",
        "LateralPosteriorCondyle": "lateral_posterior_condyle",
        "P1": "femur_p1",
        "P2": "femur_p2",
    },
}

#: A6 joint labels -> joint names.
JOINTS = {
    "Hip": "hip",
    "Knee": "knee",
    "Patella": "patellofemoral",
    "Talocrural": "talocrural",
    "Subtalar": "subtalar",
}

SEGMENT_INFO = {
    "pelvis": (
        "pelvis: right and left hip bones and sacrum",
        "pelvis",
        "right hip centre (A6: hip centre at 0, 0, 0 in the pelvis); X anterior (anterior "
        "above posterior superior iliac spines), Y superior, Z to the right; the anterior and "
        "posterior superior iliac spines lie at nearly the same Y (A2: 0.0807 and 0.0804 m).",
    ),
    "femur": (
        "right femur",
        "thigh",
        "midpoint of the femoral epicondyles (A2: at -/+ (0, 0.0043, 0.0408) m); Y from it to "
        "the hip centre (A6: hip at (0, 0.3591, 0) m); Z lateral, the epicondyles lying in the "
        "Y-Z plane; X anterior, normal to the plane of the hip centre and the epicondyles.",
    ),
    "patella": (
        "right patella",
        "patella",
        "patella centre of mass (A1 lists it at 0, 0, 0); axes parallel to the femur's at the "
        "dataset's reference pose (A6 gives the same patellofemoral axis in both frames). No "
        "bony landmark in A2.",
    ),
    "tibia": (
        "right tibia and fibula",
        "shank",
        "midpoint of the malleoli (A2: at -/+ (0.0171, 0.0050, -0.0276) m); Y from it to the "
        "midpoint of the tibial condyles (A2: condyles at X = 0, Y = 0.32 m); Z lateral, the "
        "condyles lying in the Y-Z plane; X anterior.",
    ),
    "talus": (
        "right talus",
        "foot",
        "talus centre of mass (A1 lists it at 0, 0, 0); axes parallel to the tibia's and the "
        "foot's at the dataset's reference pose (A6 gives the same talocrural and subtalar "
        "axes in both frames). No bony landmark in A2 and no muscle or ligament point.",
    ),
    "foot": (
        "right foot: calcaneus, navicular, cuboid, cuneiforms, metatarsals and phalanges",
        "foot",
        "subtalar joint centre (A6: 0, 0, 0 in the foot); X anterior (heel to toes), Y "
        "superior, normal to the sole (the A2 contact points all lie at Y = -0.0491 m), Z "
        "lateral (fifth metatarsal at Z > 0).",
    ),
}

FRAMES = (
    "Each point is in the local frame of its bone, in metres, right leg: X anterior, "
    "Y proximal (superior), Z lateral (to the right), right-handed. Origins: pelvis at the "
    "right hip centre, femur at the midpoint of the epicondyles, patella and talus at their "
    "centres of mass, tibia at the midpoint of the malleoli, foot at the subtalar centre. "
    "The joint axes of A6 are the same in the two frames of each joint: all frames are "
    "parallel at the dataset's reference pose, where the child origin lies at "
    "location_in_parent - location_in_child in the parent frame."
)

TOL = 1e-6  # m, tolerance of the frame checks on the source tables
MESH_DUPLICATE_M = 1e-4  # m, keep a .mat duplicate of an A2 landmark when farther than this


class ConversionError(RuntimeError):
    """The source tables do not have the expected content."""


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------


def _m(value: float) -> float:
    """Length in m, rounded to 0.1 micrometre."""
    return round(float(value), 7) + 0.0


def _xyz(values: Iterable[float]) -> list[float]:
    return [_m(v) for v in values]


def _unit_vector(values: Iterable[float], what: str) -> list[float]:
    vector = np.array(list(values), dtype=float)
    norm = float(np.linalg.norm(vector))
    if abs(norm - 1.0) > 0.02:
        raise ConversionError(f"{what}: axis {vector.tolist()} is not a unit vector")
    return [round(v, 8) + 0.0 for v in (vector / norm).tolist()]


def _snake(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _rows(path: Path) -> list[tuple[Any, ...]]:
    """All rows of the first worksheet of an .xlsx file, as value tuples."""
    import openpyxl  # dev dependency (the 'tools' extra)

    if not path.is_file():
        raise ConversionError(f"{path}: file not found")
    workbook = openpyxl.load_workbook(path, read_only=True, data_only=True)
    try:
        return [tuple(row) for row in workbook.worksheets[0].iter_rows(values_only=True)]
    finally:
        workbook.close()


def _numbers(values: Sequence[Any], what: str) -> list[float]:
    try:
        return [float(v) for v in values]
    except (TypeError, ValueError) as exc:
        raise ConversionError(f"{what}: expected numbers, got {list(values)}") from exc


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConversionError(message)


# --------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------


def read_table_1(source: Path) -> dict[str, dict[str, Any]]:
    """Muscle parts of Table 1: {part: {'elements': n, 'type': 'S'|'VP'|'WS'}}."""
    parts: dict[str, dict[str, Any]] = {}
    for row in _rows(source / TABLE_1)[2:]:
        if row[0] is None:
            continue
        parts[str(row[0]).strip()] = {"elements": int(row[1]), "type": str(row[2]).strip()}
    return parts


def read_table_a3(source: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """Muscle-tendon elements of A3, in order, and the notes on skipped points."""
    elements: list[dict[str, Any]] = []
    skipped: list[str] = []
    part = None
    for number, row in enumerate(_rows(source / TABLE_A3)[2:], start=3):
        if all(v is None for v in row[:7]):
            continue
        if row[0] is not None:
            part = str(row[0]).strip()
        if row[1] is not None:
            elements.append({"part": part, "name": str(row[1]).strip(), "points": []})
        _require(bool(elements) and row[2] is not None, f"{TABLE_A3} row {number}: no point")
        role, segment = str(row[2]).strip().lower(), str(row[3]).strip()
        if segment == SPINE:
            skipped.append(elements[-1]["name"])
            continue
        _require(segment in SEGMENTS, f"{TABLE_A3} row {number}: unknown segment {segment!r}")
        _require(role in ("origin", "via", "insertion"), f"{TABLE_A3} row {number}: {role!r}")
        xyz = _numbers(row[4:7], f"{TABLE_A3} row {number}")
        elements[-1]["points"].append({"role": role, "segment": SEGMENTS[segment], "xyz": xyz})
    return elements, skipped


def read_table_a7(source: Path) -> dict[str, dict[str, float]]:
    """Architecture of A7 by element key (cm, cm^2 in the table; m, m^2 here)."""
    rows = {}
    for number, row in enumerate(_rows(source / TABLE_A7)[2:], start=3):
        if row[0] is None:
            continue
        fibre, tendon, pennation, pcsa = _numbers(row[1:5], f"{TABLE_A7} row {number}")
        _require(fibre > 0 and tendon > 0 and pcsa > 0, f"{TABLE_A7} row {number}: not positive")
        rows[str(row[0]).strip()] = {
            "optimal_fibre_length_m": fibre * 1e-2,
            "tendon_slack_length_m": tendon * 1e-2,
            "pennation_angle_rad": pennation,
            "pcsa_m2": pcsa * 1e-4,
        }
    return rows


def read_table_2(source: Path) -> dict[str, tuple[str, int]]:
    """Ligaments of Table 2: {lower-case name: (name, number of elements)}."""
    ligaments = {}
    for row in _rows(source / TABLE_2)[2:]:
        if row[0] is not None and row[1] is not None:
            label = str(row[0]).strip()
            ligaments[label.lower()] = (label, int(row[1]))
    return ligaments


def read_table_a4(source: Path) -> list[dict[str, Any]]:
    """Ligament elements of A4, in order."""
    elements: list[dict[str, Any]] = []
    joint = ligament = None
    for number, row in enumerate(_rows(source / TABLE_A4)[2:], start=3):
        if all(v is None for v in row[:7]):
            continue
        if row[0] is not None and row[2] is None:  # section header, e.g. 'HIP JOINT'
            joint = str(row[0]).strip().split()[0].lower()
            continue
        if row[0] is not None:
            ligament = str(row[0]).strip()
        if row[1] is not None:
            elements.append({"joint": joint, "ligament": ligament, "source_name": str(row[1]), "points": []})
        role, segment = str(row[2]).strip().lower(), str(row[3]).strip()
        _require(segment in SEGMENTS, f"{TABLE_A4} row {number}: unknown segment {segment!r}")
        xyz = _numbers(row[4:7], f"{TABLE_A4} row {number}")
        elements[-1]["points"].append({"role": role, "segment": SEGMENTS[segment], "xyz": xyz})
    return elements


def read_table_a2(source: Path) -> dict[str, dict[str, tuple[list[float], str]]]:
    """Bony landmarks of A2: {segment: {key: (xyz m, source label)}}."""
    landmarks: dict[str, dict[str, tuple[list[float], str]]] = {}
    section = None
    for number, row in enumerate(_rows(source / TABLE_A2)[3:], start=4):
        if row[0] is None:
            continue
        label = str(row[0]).strip()
        if row[1] is None and label in A2_SECTIONS:
            section = label
            continue
        key = A2_LANDMARKS.get((section, label))
        _require(key is not None, f"{TABLE_A2} row {number}: unknown landmark {label!r}")
        xyz = _numbers(row[1:4], f"{TABLE_A2} row {number}")
        segment = A2_SECTIONS[section]
        landmarks.setdefault(segment, {})[key] = (xyz, f"A2 '{label}'")
    return landmarks


def read_extra_landmarks(source: Path) -> dict[str, dict[str, tuple[list[float], str]]]:
    """Landmarks of Additional_bony_landmarks.mat (mm), in m: {segment: {key: ...}}."""
    import scipy.io

    path = source / EXTRA_LANDMARKS
    _require(path.is_file(), f"{path}: file not found")
    data = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    result: dict[str, dict[str, tuple[list[float], str]]] = {}
    for entry in np.atleast_1d(data["TLEM2_0_Landmarks"]):
        bone = str(entry.Name)
        names = MAT_LANDMARKS.get(bone)
        _require(names is not None, f"{path}: unknown segment {bone!r}")
        landmarks = entry.Landmarks
        for label in landmarks._fieldnames:
            key = names.get(label)
            _require(key is not None, f"{path}: unknown landmark {bone}.{label}")
            record = getattr(landmarks, label)
            position = np.asarray(record.Pos, dtype=float).ravel()
            _require(position.shape == (3,), f"{path}: {bone}.{label} is not a 3-D point")
            node = getattr(record, "Node", None)
            origin = f"{EXTRA_LANDMARKS} {bone}.{label}"
            if node is not None:
                origin += f" (mesh node {int(node)})"
            result.setdefault(SEGMENTS[bone], {})[key] = ((position * 1e-3).tolist(), origin)
    return result


def read_table_a6(source: Path) -> dict[str, dict[str, Any]]:
    """Joints of A6: {joint: {parent, child, centres (parent, child), axis or None}}."""
    entries: dict[str, list[tuple[str, list[float], list[float] | None]]] = {}
    joint = None
    for number, row in enumerate(_rows(source / TABLE_A6)[3:], start=4):
        if row[1] is None:
            continue
        if row[0] is not None:
            joint = JOINTS.get(str(row[0]).strip())
            _require(joint is not None, f"{TABLE_A6} row {number}: unknown joint {row[0]!r}")
        segment = SEGMENTS.get(str(row[1]).strip())
        _require(segment is not None, f"{TABLE_A6} row {number}: unknown segment {row[1]!r}")
        centre = _numbers(row[2:5], f"{TABLE_A6} row {number}")
        axis = None if row[5] == "-" else _numbers(row[5:8], f"{TABLE_A6} row {number}")
        entries.setdefault(joint, []).append((segment, centre, axis))
    joints = {}
    for name, rows in entries.items():
        _require(len(rows) == 2, f"{TABLE_A6}: joint {name!r} needs a parent and a child row")
        (parent, centre_p, axis_p), (child, centre_c, axis_c) = rows
        if axis_p is not None or axis_c is not None:
            _require(
                axis_p is not None and axis_c is not None and np.allclose(axis_p, axis_c, atol=1e-9),
                f"{TABLE_A6}: joint {name!r} has different axes in its two frames",
            )
        joints[name] = {
            "parent": parent,
            "child": child,
            "centre_parent": centre_p,
            "centre_child": centre_c,
            "axis": axis_p,
        }
    return joints


def read_table_a5(source: Path) -> list[dict[str, Any]]:
    """Wrapping cylinders of A5."""
    cylinders = []
    for number, row in enumerate(_rows(source / TABLE_A5)[3:], start=4):
        if row[0] is None:
            continue
        values = _numbers(row[2:9], f"{TABLE_A5} row {number}")
        segment = SEGMENTS.get(str(row[1]).strip())
        _require(segment is not None, f"{TABLE_A5} row {number}: unknown segment {row[1]!r}")
        cylinders.append(
            {
                "source_name": str(row[0]).strip(),
                "segment": segment,
                "centre": values[0:3],
                "axis": values[3:6],
                "radius": values[6],
            }
        )
    return cylinders


def read_centre_of_mass(source: Path) -> dict[str, list[float]]:
    """Centres of mass of A1 (used only to check the patella and talus origins)."""
    centres = {}
    for row in _rows(source / TABLE_A1)[3:]:
        label = str(row[0]).strip().rstrip("*") if row[0] is not None else ""
        if label in SEGMENTS and row[2] is not None:
            centres[SEGMENTS[label]] = _numbers(row[2:5], f"{TABLE_A1} {label}")
    return centres


# --------------------------------------------------------------------------------------
# Checks of the frame conventions
# --------------------------------------------------------------------------------------


def check_frames(
    landmarks: dict[str, dict[str, tuple[list[float], str]]],
    joints: dict[str, dict[str, Any]],
    centres_of_mass: dict[str, list[float]],
) -> None:
    """Raise ConversionError unless the tables follow the documented frames."""

    def lm(segment: str, key: str) -> np.ndarray:
        return np.array(landmarks[segment][key][0])

    def centre(joint: str, side: str) -> np.ndarray:
        return np.array(joints[joint][f"centre_{side}"])

    # Pelvis: origin at the right hip centre; X anterior, Y superior, Z right.
    _require(np.allclose(centre("hip", "parent"), 0, atol=TOL), "pelvis origin != hip centre")
    _require(lm("pelvis", "right_asis")[2] > lm("pelvis", "left_asis")[2], "pelvis Z not right")
    _require(lm("pelvis", "right_asis")[0] > lm("pelvis", "right_psis")[0], "pelvis X not ant.")
    _require(
        lm("pelvis", "right_superior_iliac_crest")[1] > lm("pelvis", "right_inferior_ischial_tuberosity")[1],
        "pelvis Y not superior",
    )
    # Femur: origin mid-epicondyles, Y to the hip centre, epicondyles in the Y-Z plane.
    medial, lateral = lm("femur", "medial_epicondyle"), lm("femur", "lateral_epicondyle")
    _require(np.allclose(medial + lateral, 0, atol=TOL), "femur origin != mid-epicondyles")
    _require(abs(medial[0]) < TOL and lateral[2] > 0, "femur epicondyles not on the Z side")
    hip = centre("hip", "child")
    _require(abs(hip[0]) < TOL and abs(hip[2]) < TOL and hip[1] > 0.3, "femur Y not to the hip")
    # Tibia: origin mid-malleoli, Y to mid-condyles, condyles in the Y-Z plane.
    medial, lateral = lm("tibia", "medial_malleolus"), lm("tibia", "lateral_malleolus")
    _require(np.allclose(medial + lateral, 0, atol=TOL), "tibia origin != mid-malleoli")
    condyles = lm("tibia", "medial_condyle") + lm("tibia", "lateral_condyle")
    _require(abs(condyles[0]) < TOL and abs(condyles[2]) < TOL, "tibia Y not to mid-condyles")
    _require(lateral[2] > 0 and lm("tibia", "fibular_head")[2] > 0, "tibia Z not lateral")
    _require(lm("tibia", "tibial_tuberosity")[0] > 0, "tibia X not anterior")
    # Foot: origin at the subtalar centre; sole contacts in one horizontal plane.
    _require(np.allclose(centre("subtalar", "child"), 0, atol=TOL), "foot origin != subtalar")
    soles = [lm("foot", k)[1] for k in ("first_metatarsal_contact", "heel_contact")]
    _require(abs(soles[0] - soles[1]) < TOL, "foot sole contacts not at one Y")
    _require(lm("foot", "fifth_metatarsal_contact")[2] > lm("foot", "first_metatarsal_contact")[2],
             "foot Z not lateral")  # fmt: skip
    _require(lm("foot", "big_toe")[0] > lm("foot", "heel_contact")[0], "foot X not anterior")
    # Patella and talus: origin at the centre of mass.
    for segment in ("patella", "talus"):
        _require(np.allclose(centres_of_mass[segment], 0, atol=TOL), f"{segment} origin != its CoM")


# --------------------------------------------------------------------------------------
# Document
# --------------------------------------------------------------------------------------


def _point(point: dict[str, Any], note: str | None = None) -> dict[str, Any]:
    record = {
        "role": point["role"],
        "segment": point["segment"],
        "kind": "fixed",
        "xyz": _xyz(point["xyz"]),
    }
    if note:
        record["note"] = note
    return record


def build_document(source: Path) -> dict[str, Any]:
    """Read the TLEM 2.0 tables in ``source`` and build the geometry document."""
    source = Path(source)
    for name in SOURCE_FILES:
        _require((source / name).is_file(), f"{source / name}: file not found")
    parts = read_table_1(source)
    elements, spine_elements = read_table_a3(source)
    architecture = read_table_a7(source)
    landmarks = read_table_a2(source)
    extra = read_extra_landmarks(source)
    joints = read_table_a6(source)
    cylinders = read_table_a5(source)
    ligament_counts = read_table_2(source)
    ligament_elements = read_table_a4(source)

    notes: list[str] = []
    all_landmarks = {seg: dict(values) for seg, values in landmarks.items()}
    duplicates = []
    for segment, values in extra.items():
        for key, (xyz, label) in values.items():
            if key in all_landmarks.get(segment, {}):
                gap = float(np.linalg.norm(np.subtract(xyz, all_landmarks[segment][key][0])))
                duplicates.append((gap, f"{segment}.{key}"))
                if gap > MESH_DUPLICATE_M:
                    all_landmarks[segment][f"{key}_mesh"] = (xyz, label)
            else:
                all_landmarks.setdefault(segment, {})[key] = (xyz, label)
    check_frames(all_landmarks, joints, read_centre_of_mass(source))
    for name, joint in joints.items():
        if joint["axis"] is not None and abs(np.linalg.norm(joint["axis"]) - 1.0) > 1e-6:
            notes.append(
                f"A6 gives the {name} axis with norm {np.linalg.norm(joint['axis']):.4f}; it is normalised here."
            )
    largest = max(duplicates)
    differing = sorted(name for gap, name in duplicates if gap > MESH_DUPLICATE_M)
    notes.append(
        f"{EXTRA_LANDMARKS} repeats {len(duplicates)} landmarks of A2 (mostly as mesh nodes, in "
        f"mm). The A2 values are kept under the plain key; where the .mat point differs by more "
        f"than {MESH_DUPLICATE_M * 1e3:.1f} mm it is kept too, with the suffix '_mesh' "
        f"({', '.join(differing)}). The largest difference is {largest[0] * 1e3:.1f} mm "
        f"({largest[1]}: the A2 point lies nearly on the midline). The A2 pelvic spines are "
        "given to 0.1 mm and the A2 right and left posterior superior iliac spines share X and Y."
    )

    # ---- muscles and parts ---------------------------------------------------------
    part_to_muscle = {part: muscle for muscle, ps in MUSCLES.items() for part in ps}
    _require(len(MUSCLES) == 38 and len(part_to_muscle) == 55, "muscle map: not 38 / 55")
    _require(set(parts) == set(part_to_muscle), f"{TABLE_1}: parts differ from the muscle map")
    _require(len(elements) == 166, f"{TABLE_A3}: {len(elements)} elements, expected 166")
    counts: dict[str, int] = {}
    for element in elements:
        counts[element["part"]] = counts.get(element["part"], 0) + 1
    for part, info in parts.items():
        _require(
            counts.get(part) == info["elements"],
            f"{TABLE_A3}: {counts.get(part)} elements of {part!r}, Table 1 says {info['elements']}",
        )

    # ---- wrapping surfaces ---------------------------------------------------------
    surfaces: dict[str, dict[str, Any]] = {}
    wrapping_of_part: dict[str, list[str]] = {}
    for cylinder in cylinders:
        label = cylinder["source_name"]
        wrapped = WRAPPING.get(label)
        _require(wrapped is not None, f"{TABLE_A5}: no part assignment for cylinder {label!r}")
        for part in wrapped:
            _require(parts[part]["type"] == "WS", f"{TABLE_1}: {part!r} is not of type WS")
            wrapping_of_part.setdefault(part, []).append(_snake(label))
        surfaces[_snake(label)] = {
            "source_name": label,
            "shape": "cylinder",
            "segment": cylinder["segment"],
            "centre": _xyz(cylinder["centre"]),
            "axis": _unit_vector(cylinder["axis"], f"{TABLE_A5} {label}"),
            "radius_m": _m(cylinder["radius"]),
            "units": [_snake(p) for p in wrapped],
            "note": "Parts assigned by name: Table 1 gives them the line type WS (wrapping "
            "surface) and the cylinder is named after their muscle or muscle group.",
        }
    unwrapped = sorted(p for p, info in parts.items() if info["type"] == "WS" and p not in
                       wrapping_of_part)  # fmt: skip
    if unwrapped:
        notes.append(
            f"Table 1 gives the line type WS to {', '.join(unwrapped)}, but A5 has no cylinder "
            "named for it: no wrapping surface is attached to its lines."
        )

    # ---- lines of action -----------------------------------------------------------
    used_a7: set[str] = set()
    tibialis_posterior_insertions = {
        tuple(e["points"][-1]["xyz"])
        for e in elements
        if e["part"].startswith("Tibialis Posterior") and e["points"][-1]["role"] == "insertion"
    }
    lines = []
    for element in elements:
        name, part = element["name"], element["part"]
        line_notes: list[str] = []
        points = [_point(p) for p in element["points"]]
        if name in spine_elements:
            line_notes.append(
                "A3 gives the origin on the lumbar spine (segment 'Spine*') without coordinates: "
                "the line starts at its pelvic via point (the spine moves with the pelvis here)."
            )
        if element["points"][-1]["role"] != "insertion":
            _require(
                part.startswith("Tibialis Posterior") and len(tibialis_posterior_insertions) == 1,
                f"{TABLE_A3}: element {name!r} has no insertion",
            )
            insertion = {"role": "insertion", "segment": "foot",
                         "xyz": list(next(iter(tibialis_posterior_insertions)))}  # fmt: skip
            note = ("absent from A3; copied from the other tibialis posterior elements, which "
                    "all share this insertion")  # fmt: skip
            points.append(_point(insertion, note))
            line_notes.append("A3 omits the insertion: completed (see the last point).")
        roles = [p["role"] for p in points]
        _require(roles[-1] == "insertion" and "insertion" not in roles[:-1],
                 f"{name}: bad point roles {roles}")  # fmt: skip
        key = A7_NAMES.get(name, name.replace(" ", ""))
        _require(key in architecture, f"{TABLE_A7}: no row {key!r} for element {name!r}")
        used_a7.add(key)
        if name in A7_NAMES:
            side = points[-1]["xyz"][2]
            _require((side > 0) == ("Lateralis" in key), f"{name}: insertion side vs {key}")
            line_notes.append(f"A7 row {key!r} (A7 names the rectus femoris by insertion side).")
        values = architecture[key]
        lines.append(
            {
                "name": _snake(name),
                "unit": _snake(part),
                "muscle": _snake(part_to_muscle[part]),
                "source_name": name,
                "path_type": parts[part]["type"],
                "max_isometric_force_n": None,
                "pcsa_m2": round(values["pcsa_m2"], 10),
                "optimal_fibre_length_m": _m(values["optimal_fibre_length_m"]),
                "tendon_slack_length_m": _m(values["tendon_slack_length_m"]),
                "pennation_angle_rad": round(values["pennation_angle_rad"], 8) + 0.0,
                "wrapping": wrapping_of_part.get(part, []),
                "notes": line_notes,
                "points": points,
            }
        )
    unused = set(architecture) - used_a7
    _require(not unused, f"{TABLE_A7}: rows not used {sorted(unused)}")

    muscles = []
    for element in elements:
        muscle = part_to_muscle[element["part"]]
        if not muscles or muscles[-1]["label"] != muscle:
            if any(m["label"] == muscle for m in muscles):
                raise ConversionError(f"{TABLE_A3}: parts of {muscle!r} are not contiguous")
            muscles.append({"name": _snake(muscle), "label": muscle, "units": []})
        unit = _snake(element["part"])
        if unit not in muscles[-1]["units"]:
            muscles[-1]["units"].append(unit)

    # ---- ligaments -----------------------------------------------------------------
    ligaments = []
    numbering: dict[str, int] = {}
    for element in ligament_elements:
        key = element["ligament"].lower()
        _require(key in ligament_counts, f"{TABLE_A4}: {element['ligament']!r} not in Table 2")
        label = ligament_counts[key][0]
        numbering[key] = numbering.get(key, 0) + 1
        name = f"{label} {numbering[key]}"
        ligament_notes = []
        if element["source_name"].lower() != name.lower():
            ligament_notes.append(f"A4 names this element {element['source_name']!r}.")
        ligaments.append(
            {
                "name": _snake(name),
                "ligament": _snake(label),
                "joint": element["joint"],
                "source_name": element["source_name"],
                "notes": ligament_notes,
                "points": [_point(p) for p in element["points"]],
            }
        )
    for key, (label, count) in ligament_counts.items():
        found = numbering.get(key, 0)
        _require(found == count, f"{TABLE_A4}: {found} elements of {label!r}, Table 2: {count}")

    # ---- segments and joints -------------------------------------------------------
    segments: dict[str, dict[str, Any]] = {}
    for segment, (description, model_segment, origin) in SEGMENT_INFO.items():
        record: dict[str, Any] = {
            "description": description,
            "model_segment": model_segment,
            "origin": origin,
            "landmarks": {
                key: {"xyz": _xyz(xyz), "source": label} for key, (xyz, label) in all_landmarks.get(segment, {}).items()
            },
            "joint_centres": {},
            "joint_axes": {},
        }
        segments[segment] = record
    joint_records = {}
    for name, joint in joints.items():
        for side in ("parent", "child"):
            segments[joint[side]]["joint_centres"][name] = _xyz(joint[f"centre_{side}"])
            if joint["axis"] is not None:
                segments[joint[side]]["joint_axes"][name] = _unit_vector(joint["axis"], name)
        joint_records[name] = {
            "parent": joint["parent"],
            "child": joint["child"],
            "location_in_parent": _xyz(joint["centre_parent"]),
            "location_in_child": _xyz(joint["centre_child"]),
            "axis": None if joint["axis"] is None else _unit_vector(joint["axis"], name),
            "description": (
                "A6 centre of rotation in each frame"
                + (
                    "; spherical (no axis)."
                    if joint["axis"] is None
                    else "; A6 axis of rotation, the same in both frames."
                )  # fmt: skip
            ),
        }

    notes.extend(
        [
            "Units: A3, A4, A5, A6 and A2 in m; the .mat landmarks in mm; A7 fibre and tendon "
            "slack lengths in cm and PCSA in cm^2, converted to m and m^2.",
            "Muscles: the 55 parts of Table 1 are pooled into 38 muscles; the gemellus "
            "superior and inferior form one muscle, 'gemelli' (A7 gives them the same fibre "
            "length and PCSA); the heads of the biceps femoris and of the gastrocnemius stay "
            "separate muscles.",
            "The patella carries the quadriceps insertions and the patellar ligament origin; "
            "the talus carries no muscle or ligament point (it only links the talocrural and "
            "subtalar joints).",
            "Foot landmarks: A2 gives plantar contact points under the first, second and fifth "
            "metatarsal heads and under the heel (all at the sole, Y = -0.0491 m), and the big "
            "toe tip, not the heads or the posterior calcaneus themselves.",
            "A1 gives the pelvis centre of mass relative to the midpoint of the anterior "
            "superior iliac spines, not to the pelvis frame origin; A1 is used here only to "
            "check that the patella and talus origins are their centres of mass.",
            "A4 spells two names differently from Table 2 ('Fibular Collatera1', 'Ligament of "
            "the head of the Femur'); the Table 2 names are used.",
        ]
    )

    header = {
        "name": "tlem2",
        "title": "TLEM 2.0 lower-extremity musculoskeletal geometry, right leg",
        "citation": CITATION,
        "licence": LICENCE,
        "side": "right",
        "units": {"length": "m", "area": "m^2", "angle": "rad", "force": "N"},
        "frames": FRAMES,
        "converter": {"script": "tools/convert_tlem2.py", "version": CONVERTER_VERSION},
        "source": {
            "description": "TLEM 2.0 tables (Carbone et al. 2015) and additional landmarks",
            "files": [{"name": name, "sha256": _sha256(source / name)} for name in SOURCE_FILES],
        },
        "counts": {
            "lines": len(lines),
            "units": len(parts),
            "muscles": len(muscles),
            "ligament_elements": len(ligaments),
        },
        "notes": notes,
    }
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "header": header,
        "muscles": muscles,
        "segments": segments,
        "joints": joint_records,
        "coordinates": {},
        "wrapping_surfaces": surfaces,
        "lines": lines,
        "ligaments": ligaments,
    }


def convert(source: Path) -> str:
    """JSON text of the TLEM 2.0 geometry converted from the tables in ``source``."""
    document = build_document(Path(source))
    text = format_geometry_document(document)
    geometry_from_document(document, "converted TLEM 2.0 document")  # must load
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    return run_converter(
        argv,
        description=__doc__.split("\n\n")[0],
        convert=convert,
        default_source=DEFAULT_SOURCE,
        default_output=DEFAULT_OUTPUT,
        source_help="folder of the TLEM 2.0 tables",
        errors=ConversionError,
    )


if __name__ == "__main__":
    sys.exit(main())
