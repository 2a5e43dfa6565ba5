"""What is matched for each source geometry: the registration recipes.

Part of :mod:`musclecontrib.model.registration`. A recipe names, for one host source
bone, the model segment it goes onto, the source bones it carries, the exactly matched
anchor, the two points (and, for the foot, the direction) whose distance gives the
scale, and the correspondences of the rotation fit (joint centres, landmarks,
directions, reported points) with their kinds and weights; the fit itself is
:mod:`musclecontrib.model.registration.fit`. Source points are in the host source
bone's frame (m); subject targets are named points of
:func:`~musclecontrib.model.registration.points.subject_targets`.

Per geometry:

- TLEM 2.0: pelvis → pelvis (ASIS, PSIS or mid-PSIS; the left hip centre mirrored
  about the mid-plane of the ASIS), femur → thigh (hip and knee centres, epicondyles),
  patella → patella (hinge point, patellar-ligament origin ↔ ``rD_patella``, hinge
  axis), tibia → shank (knee and ankle centres, twist from the malleoli; fibular
  head and tibial tuberosity reported), foot (and talus) → foot (directions; the
  plantar contact points of TLEM ↔ calcaneus and metatarsal markers reported). The
  greater trochanter is reported, not fitted (a skin marker over a large, soft
  prominence; TLEM's femoral anteversion cannot be changed by a rigid rotation).
- Delp 1990: pelvis (both hip centres; the frame origin, documented as the mid-ASIS,
  is only reported), femur_r → thigh (hip, knee), tibia_r → shank (knee, ankle),
  talus_r with calcn_r and toes_r → foot (ankle; the metatarsophalangeal joint is
  only reported and gives the scale). Delp has no patella; the quadriceps are
  re-routed to the model's patella by :mod:`musclecontrib.model.muscles`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry import MuscleGeometry
from musclecontrib.model.registration.points import (
    _joint_axis,
    _joint_centre,
    _landmark,
    _unit,
    source_origin_in,
)
from musclecontrib.model.registration.transforms import CorrespondenceKind

__all__ = ["PelvisFit"]

#: How the TLEM pelvis is oriented about the anchored right hip centre (see
#: :func:`~musclecontrib.model.registration.fit.register_geometry`): ``"directions"``
#: (default) the directions of the anterior superior iliac spines' axis and of the
#: posterior → anterior spines; ``"points"`` the spines' positions (least squares about
#: the hip centre; before 2026-12).
PelvisFit = Literal["directions", "points"]


@dataclass
class _Pair:
    label: str
    kind: CorrespondenceKind
    source: NDArray[np.float64]
    target: str | tuple[str, str]  # a target name, or (head, tail) for a direction
    weight: float = 1.0
    twist: bool = False  # fits the twist about the long axis, not the rotation
    unless: str = ""  # skipped when the subject has this target (a fallback pair)


@dataclass
class _Recipe:
    host: str
    model_segment: str
    hosted: tuple[str, ...]
    anchor_label: str
    anchor_source: NDArray[np.float64]
    anchor_target: str
    scale_source: tuple[NDArray[np.float64], NDArray[np.float64]]
    scale_target: tuple[str, str]
    scale_axis: tuple[NDArray[np.float64], tuple[str, str]] | None
    scale_label: str
    pairs: list[_Pair]
    twist_axis: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    prior: str | None = None  # joint whose alignment gives the prior rotation (Aᵀ)
    prior_twist: bool = False  # twist (about twist_axis) undoes the prior's axial rotation distally


def _tlem_recipes(g: MuscleGeometry, pelvis_fit: PelvisFit = "directions") -> list[_Recipe]:
    recipes: list[_Recipe] = []
    # pelvis: right hip centre at the origin; left hip mirrored about the ASIS mid-plane
    r_asis, l_asis = _landmark(g, "pelvis", "right_asis"), _landmark(g, "pelvis", "left_asis")
    r_psis, l_psis = _landmark(g, "pelvis", "right_psis"), _landmark(g, "pelvis", "left_psis")
    spines = [
        ("asis_right", r_asis, "asis_right"),
        ("asis_left", l_asis, "asis_left"),
        ("psis_right", r_psis, "psis_right"),
        ("psis_left", l_psis, "psis_left"),
        ("mid_psis", 0.5 * (r_psis + l_psis), "mid_psis"),
    ]
    if pelvis_fit == "points":
        pelvis_pairs = [_Pair(label, "landmark", src, tgt) for label, src, tgt in spines]
    else:  # the orientation of the spines' frame; their positions only reported
        pelvis_pairs = [
            _Pair("ASIS axis (left → right)", "direction", _unit(r_asis - l_asis), ("asis_right", "asis_left")),
            _Pair(
                "PSIS → ASIS",
                "direction",
                _unit(0.5 * (r_asis + l_asis) - 0.5 * (r_psis + l_psis)),
                ("mid_asis", "mid_psis"),
            ),
            *[_Pair(label, "report", src, tgt) for label, src, tgt in spines],
        ]
    hip = _joint_centre(g, "pelvis", "hip")
    mid_z = 0.5 * (r_asis[2] + l_asis[2])
    hip_left = hip * np.array([1.0, 1.0, -1.0]) + np.array([0.0, 0.0, 2.0 * mid_z])
    recipes.append(
        _Recipe(
            "pelvis",
            "pelvis",
            ("pelvis",),
            "right hip centre",
            hip,
            "hip_right",
            (hip, hip_left),
            ("hip_right", "hip_left"),
            None,
            "distance between the hip centres",
            [
                _Pair("left hip centre", "joint", hip_left, "hip_left"),
                *pelvis_pairs,
            ],
        )
    )
    # femur -> thigh
    f_hip = _joint_centre(g, "femur", "hip")
    recipes.append(
        _Recipe(
            "femur",
            "thigh",
            ("femur",),
            "hip centre",
            f_hip,
            "rP",
            (f_hip, np.zeros(3)),
            ("rP", "rD"),
            None,
            "hip centre to mid-epicondyles",
            [
                _Pair("knee centre (mid-epicondyles)", "joint", np.zeros(3), "rD"),
                _Pair(
                    "lateral_epicondyle", "landmark", _landmark(g, "femur", "lateral_epicondyle"), "lateral_epicondyle"
                ),
                _Pair("medial_epicondyle", "landmark", _landmark(g, "femur", "medial_epicondyle"), "medial_epicondyle"),
                _Pair(
                    "greater_trochanter", "report", _landmark(g, "femur", "greater_trochanter"), "greater_trochanter"
                ),
            ],
        )
    )
    # patella: hinge point, patellar-ligament origin (apex) and hinge axis
    pf = _joint_centre(g, "patella", "patellofemoral")
    ligament = next((lig for lig in g.ligaments if lig.ligament == "patellar_ligament"), None)
    if ligament is None:
        raise ModelError(f"{g.name}: no patellar_ligament among the ligaments")
    apex = next(np.asarray(p.xyz, dtype=float) for p in ligament.points if p.segment == "patella")
    recipes.append(
        _Recipe(
            "patella",
            "patella",
            ("patella",),
            "patellofemoral hinge point",
            pf,
            "hinge",
            (pf, apex),
            ("hinge", "rD"),
            None,
            "hinge point to patellar-ligament origin",
            [
                _Pair("patellar ligament origin (rD)", "joint", apex, "rD"),
                _Pair("hinge axis", "direction", _joint_axis(g, "patella", "patellofemoral"), ("hinge_axis", "")),
            ],
        )
    )
    # tibia -> shank: knee centre = femur origin in the tibia frame at the reference pose
    knee = source_origin_in(g, "femur", "tibia")
    recipes.append(
        _Recipe(
            "tibia",
            "shank",
            ("tibia",),
            "knee centre (mid-epicondyles)",
            knee,
            "rP",
            (knee, np.zeros(3)),
            ("rP", "rD"),
            None,
            "knee centre to mid-malleoli",
            [
                _Pair("ankle centre (mid-malleoli)", "joint", np.zeros(3), "rD"),
                _Pair(
                    "lateral_malleolus",
                    "landmark",
                    _landmark(g, "tibia", "lateral_malleolus"),
                    "lateral_malleolus",
                    twist=True,
                ),
                _Pair(
                    "medial_malleolus",
                    "landmark",
                    _landmark(g, "tibia", "medial_malleolus"),
                    "medial_malleolus",
                    twist=True,
                ),
                _Pair("fibular_head", "report", _landmark(g, "tibia", "fibular_head"), "fibular_head"),
                _Pair("tibial_tuberosity", "report", _landmark(g, "tibia", "tibial_tuberosity"), "tibial_tuberosity"),
            ],
            twist_axis=(knee, np.zeros(3)),
            prior="knee",
        )
    )
    # foot (and talus) -> foot: ankle centre = tibia origin (mid-malleoli) in the foot frame
    ankle = source_origin_in(g, "tibia", "foot")
    first = _landmark(g, "foot", "first_metatarsal_contact")
    fifth = _landmark(g, "foot", "fifth_metatarsal_contact")
    second = _landmark(g, "foot", "second_metatarsal_contact")
    heel = _landmark(g, "foot", "heel_contact")
    mid = 0.5 * (first + fifth)
    recipes.append(
        _Recipe(
            "foot",
            "foot",
            ("foot", "talus"),
            "ankle centre (mid-malleoli)",
            ankle,
            "rP",
            (ankle, mid),
            ("rP", "rD"),
            (_unit(mid - heel), ("rD", "calcaneus")),
            "distance from the ankle centre to the metatarsal heads along the heel → metatarsal heads direction",
            [
                _Pair("heel to metatarsal heads", "direction", _unit(mid - heel), ("rD", "calcaneus")),
                _Pair(
                    "first to fifth metatarsal head",
                    "direction",
                    _unit(fifth - first),
                    ("fifth_metatarsal_head", "first_metatarsal_head"),
                ),
                # Without metatarsal-head markers (the Grand Challenge toolbox files), the
                # foot's w is that direction by the toolbox's definition (METHOD.md §2).
                _Pair(
                    "first to fifth metatarsal head ↔ foot w",
                    "direction",
                    _unit(fifth - first),
                    ("axis_w", ""),
                    unless="fifth_metatarsal_head",
                ),
                _Pair("metatarsal heads (rD) / plantar contacts", "report", mid, "rD"),
                _Pair("calcaneus / heel contact", "report", heel, "calcaneus"),
                _Pair("first_metatarsal_head / contact", "report", first, "first_metatarsal_head"),
                _Pair("second_metatarsal_head / contact", "report", second, "second_metatarsal_head"),
                _Pair("fifth_metatarsal_head / contact", "report", fifth, "fifth_metatarsal_head"),
            ],
        )
    )
    return recipes


def _delp_recipes(g: MuscleGeometry, pelvis_fit: PelvisFit = "directions") -> list[_Recipe]:
    hip = _joint_centre(g, "pelvis", "hip")
    hip_left = _joint_centre(g, "pelvis", "hip_left")
    knee = source_origin_in(g, "tibia_r", "femur_r")
    ankle = source_origin_in(g, "talus_r", "tibia_r")
    mtp = source_origin_in(g, "toes_r", "talus_r")
    return [
        _Recipe(
            "pelvis",
            "pelvis",
            ("pelvis",),
            "right hip centre",
            hip,
            "hip_right",
            (hip, hip_left),
            ("hip_right", "hip_left"),
            None,
            "distance between the hip centres",
            [
                _Pair("left hip centre", "joint", hip_left, "hip_left"),
                _Pair("frame origin / mid_asis", "report", np.zeros(3), "mid_asis"),
            ],
        ),
        _Recipe(
            "femur_r",
            "thigh",
            ("femur_r",),
            "hip centre",
            np.zeros(3),
            "rP",
            (np.zeros(3), knee),
            ("rP", "rD"),
            None,
            "hip centre to knee centre",
            [_Pair("knee centre", "joint", knee, "rD")],
        ),
        _Recipe(
            "tibia_r",
            "shank",
            ("tibia_r",),
            "knee centre",
            np.zeros(3),
            "rP",
            (np.zeros(3), ankle),
            ("rP", "rD"),
            None,
            "knee centre to ankle centre",
            [_Pair("ankle centre", "joint", ankle, "rD")],
            prior="knee",
            twist_axis=(np.zeros(3), ankle),
            prior_twist=True,
        ),
        _Recipe(
            "talus_r",
            "foot",
            ("talus_r", "calcn_r", "toes_r"),
            "ankle centre",
            np.zeros(3),
            "rP",
            (np.zeros(3), mtp),
            ("rP", "rD"),
            (np.array([1.0, 0.0, 0.0]), ("axis_x", "")),
            "anterior (X) distance from the ankle to the metatarsophalangeal joint",
            [_Pair("metatarsophalangeal joint / metatarsal heads (rD)", "report", mtp, "rD")],
            prior="ankle",
        ),
    ]


_RECIPES = {"tlem2": _tlem_recipes, "delp1990": _delp_recipes}
