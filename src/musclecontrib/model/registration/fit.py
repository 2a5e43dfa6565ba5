"""The registration fit: anchor, isotropic scale, weighted rotation and twist per bone.

Part of :mod:`musclecontrib.model.registration` (its docstring gives the method and
why). :func:`register_geometry` fits every recipe of
:mod:`~musclecontrib.model.registration.recipes` on the subject's targets: the anchor
matched exactly, the scale from a ratio of joint-centre distances, the rotation by a
weighted Wahba/Kabsch fit about the anchor (with a weak prior), the tibia's twist from
the malleoli (TLEM) or the knee alignment (Delp), and the residual of every
correspondence. :func:`talocrural_offset` places the model's ankle on the registered
tibia's talocrural centre. Points are in m (source bone frames in, model segment SCS
relative to ``rP`` out), weights dimensionless or m² (the rotation prior).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry import MuscleGeometry
from musclecontrib.model.registration.points import _unit, source_origin_in, subject_targets
from musclecontrib.model.registration.recipes import _RECIPES, PelvisFit, _Pair, _Recipe
from musclecontrib.model.registration.transforms import (
    BoneRegistration,
    Correspondence,
    GeometryRegistration,
)
from musclecontrib.model.subject import SubjectModel

__all__ = ["register_geometry", "talocrural_offset"]

#: Length that turns a direction correspondence into the equivalent of a landmark at
#: this distance from the anchor (m).
_DIRECTION_LEVER_M = 0.1


def _rotation_fit(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation R maximising tr(Rᵀ M) (proper, det = +1)."""
    u, _, vt = np.linalg.svd(matrix)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    rotation: NDArray[np.float64] = u @ np.diag([1.0, 1.0, d]) @ vt
    return rotation


def _fit(
    recipe: _Recipe,
    geometry: MuscleGeometry,
    targets: Mapping[str, NDArray[np.float64]],
    joint_weight: float,
    prior_m2: float,
    prior: NDArray[np.float64],
) -> BoneRegistration:
    seg = recipe.model_segment
    what = f"{geometry.name} {recipe.host} → {seg}"
    for name in (recipe.anchor_target, *recipe.scale_target):
        if name not in targets:
            raise ModelError(f"registration {what}: the subject has no {name!r} on the {seg}")
    a_src = recipe.anchor_source
    a_tgt = targets[recipe.anchor_target]
    s0, s1 = recipe.scale_source
    t0, t1 = (targets[n] for n in recipe.scale_target)
    if recipe.scale_axis is None:
        src_len, tgt_len = float(np.linalg.norm(s1 - s0)), float(np.linalg.norm(t1 - t0))
    else:  # distances along the same anatomical direction in both
        src_dir, (head, tail) = recipe.scale_axis
        if head not in targets or (tail and tail not in targets):
            raise ModelError(f"registration {what}: the subject has no {head!r}/{tail!r} on the {seg}")
        tgt_dir = _unit(targets[head] - (targets[tail] if tail else 0.0))
        src_len, tgt_len = abs(float((s1 - s0) @ src_dir)), abs(float((t1 - t0) @ tgt_dir))
    if not (src_len > 1e-6 and tgt_len > 1e-6):
        raise ModelError(f"registration {what}: zero length for the scale ({recipe.scale_label})")
    scale = float(tgt_len / src_len)

    used: list[tuple[_Pair, NDArray[np.float64], float]] = []
    matrix = prior_m2 * prior
    for pair in recipe.pairs:
        if pair.unless and pair.unless in targets:
            continue
        if pair.kind == "direction":
            assert isinstance(pair.target, tuple)  # a direction's target is (head, tail)
            head, tail = pair.target
            if head not in targets or (tail and tail not in targets):
                continue
            target = targets[head] - (targets[tail] if tail else 0.0)
            target = _unit(target)
            weight = float(pair.weight)
            matrix += weight * _DIRECTION_LEVER_M**2 * np.outer(target, pair.source)
        else:
            target_name = pair.target
            assert isinstance(target_name, str)  # a point's target is a name
            if target_name not in targets:
                continue
            if target_name == "mid_psis" and "psis_right" in targets and "psis_left" in targets:
                continue  # both spines are fitted individually
            target = targets[target_name]
            weight = {"joint": joint_weight, "landmark": float(pair.weight), "report": 0.0}[pair.kind]
            matrix += weight * np.outer(target - a_tgt, scale * (pair.source - a_src))
        used.append((pair, target, weight))
        if pair.twist:
            matrix -= weight * np.outer(target - a_tgt, scale * (pair.source - a_src))
    rotation = _rotation_fit(matrix)
    translation = a_tgt - scale * rotation @ a_src
    twist: dict[str, Any] = {}
    if recipe.twist_axis is not None:
        twist = (
            _prior_twist(recipe, prior)
            if recipe.prior_twist
            else _twist_fit(recipe, used, scale, rotation, translation)
        )

    hosted = {name: source_origin_in(geometry, name, recipe.host) for name in recipe.hosted}
    for value in hosted.values():
        value.setflags(write=False)
    rotation.setflags(write=False)
    translation.setflags(write=False)
    bone = BoneRegistration(
        host=recipe.host,
        model_segment=seg,
        hosted=hosted,
        scale=scale,
        rotation=rotation,
        translation=translation,
        anchor=recipe.anchor_label,
        scale_from=recipe.scale_label,
        correspondences=(),
        **twist,
    )
    correspondences = []
    for pair, target, weight in used:
        if pair.kind == "direction":
            moved = bone.directions_to_scs(pair.source)
            residual = float(np.arccos(np.clip(moved @ target, -1.0, 1.0)))
        else:
            residual = float(np.linalg.norm(bone.to_scs(pair.source) - target))
        correspondences.append(
            Correspondence(
                pair.label, pair.kind, weight, pair.source.copy(), np.asarray(target, dtype=float).copy(), residual
            )
        )
    return replace(bone, correspondences=tuple(correspondences))


def _twist_fit(
    recipe: _Recipe,
    used: list[tuple[_Pair, NDArray[np.float64], float]],
    scale: float,
    rotation: NDArray[np.float64],
    translation: NDArray[np.float64],
) -> dict[str, Any]:
    """Twist about the source long axis that best aligns the ``twist`` landmarks."""
    assert recipe.twist_axis is not None
    origin, distal = recipe.twist_axis
    length = float(np.linalg.norm(distal - origin))
    axis = (distal - origin) / length
    num = den = 0.0
    heights = []
    for pair, target, weight in used:
        if not pair.twist or weight == 0.0:
            continue
        # target back in the (untwisted) source frame
        back = rotation.T @ (target - translation) / scale
        v, w = pair.source - origin, back - origin
        v_perp, w_perp = v - (v @ axis) * axis, w - (w @ axis) * axis
        num += weight * float(np.cross(v_perp, w_perp) @ axis)
        den += weight * float(v_perp @ w_perp)
        heights.append(float(np.clip((v @ axis) / length, 0.0, 1.0)))
    if not heights or max(heights) <= 0.0:
        return {}
    angle = float(np.arctan2(num, den)) / float(np.mean(heights))
    return {"twist_rad": angle, "twist_origin": origin.copy(), "twist_axis": axis, "twist_length_m": length}


def _prior_twist(recipe: _Recipe, prior: NDArray[np.float64]) -> dict[str, Any]:
    """Twist about the source long axis that brings the distal end of a bone rotated by
    ``prior`` back to the model segment's SCS (Delp tibia: the knee alignment's axial
    rotation). The angle ``t`` maximises ``tr(prior·Rot(axis, t))``; none for an
    identity prior."""
    assert recipe.twist_axis is not None
    origin, distal = recipe.twist_axis
    length = float(np.linalg.norm(distal - origin))
    axis = (distal - origin) / length
    skew = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    angle = float(np.arctan2(np.trace(prior @ skew), np.trace(prior) - axis @ prior @ axis))
    if angle == 0.0:
        return {}
    return {"twist_rad": angle, "twist_origin": origin.copy(), "twist_axis": axis, "twist_length_m": length}


def register_geometry(
    subject: SubjectModel,
    geometry: MuscleGeometry,
    *,
    joint_weight: float = 100.0,
    rotation_prior_m2: float = 1e-4,
    pelvis_fit: PelvisFit = "directions",
) -> GeometryRegistration:
    """Register every source bone of ``geometry`` onto the subject's segments.

    Parameters
    ----------
    subject
        The subject model (its segments' ``B``, its hip centre, its landmark markers).
    geometry
        ``load_geometry("tlem2")`` or ``load_geometry("delp1990")``.
    joint_weight
        Weight of the fitted joint centres relative to a landmark (dimensionless).
    rotation_prior_m2
        Weight of the prior towards the source axes, m² (1e-4 ≈ one landmark 14 mm from
        the anchor): only decides rotations that no correspondence constrains.
    pelvis_fit
        ``"directions"`` (default): the TLEM pelvis is turned about the subject's right
        hip centre so that its ASIS axis and its PSIS → ASIS direction match the
        subject's (the pelvic frame of the markers); the spines' positions are reported.
        ``"points"``: least squares on the spines' positions about the hip centre. When
        the subject's hip centre sits elsewhere relative to the spines than TLEM's
        acetabulum (hip-centre regressions differ by 2–4 cm), ``"points"`` tilts the
        whole TLEM pelvis about the hip (9–16° posteriorly on the example and Grand
        Challenge files) and turns the hip flexors' origins behind the hip: see
        docs/in_vivo.md, "Hip flexors on GC1".

    Returns
    -------
    GeometryRegistration

    Raises
    ------
    ModelError
        For a geometry without a registration recipe, a source bone that moves with no
        model segment, or a subject without the needed points.
    """
    recipe_fn = _RECIPES.get(geometry.name)
    if recipe_fn is None:
        raise ModelError(f"no registration recipe for geometry {geometry.name!r}; known: {', '.join(_RECIPES)}")
    if not (joint_weight > 0 and rotation_prior_m2 >= 0):
        raise ModelError("registration: joint_weight must be > 0 and rotation_prior_m2 >= 0")
    if pelvis_fit not in ("directions", "points"):
        raise ModelError(f"registration: pelvis_fit must be 'directions' or 'points', not {pelvis_fit!r}")
    targets = subject_targets(subject)
    bones: dict[str, BoneRegistration] = {}
    host_of: dict[str, str] = {}
    for recipe in recipe_fn(geometry, pelvis_fit):
        prior = np.asarray(subject.model.alignment[recipe.prior], dtype=float).T if recipe.prior else np.eye(3)
        bone = _fit(recipe, geometry, targets[recipe.model_segment], joint_weight, rotation_prior_m2, prior)
        bones[recipe.host] = bone
        for name in recipe.hosted:
            if geometry.segments[name].model_segment != recipe.model_segment:
                raise ModelError(
                    f"{geometry.name}: source segment {name!r} moves with "
                    f"{geometry.segments[name].model_segment}, not {recipe.model_segment}"
                )
            host_of[name] = recipe.host
    missing = sorted(set(geometry.segments) - set(host_of))
    if missing:
        raise ModelError(f"{geometry.name}: source segments {missing} have no registration")
    notes: list[str] = []
    if geometry.name == "delp1990":
        notes.append(
            "Delp 1990 has no bony landmarks: rotations are the source axes "
            "(identity prior, or the joint alignments; the tibia twisted by the knee "
            "alignment's axial rotation); only joint centres are fitted."
        )
        notes.append(
            "Delp 1990 has no patella: the quadriceps are re-routed to the model's "
            "patella (see musclecontrib.model.muscles)."
        )
    if geometry.name == "tlem2":
        notes.append("TLEM talus carries no muscle point; it is placed with the foot.")
    b_inv = {name: np.asarray(g.B_inv, dtype=float) for name, g in subject.model.segments.items()}
    return GeometryRegistration(
        geometry_name=geometry.name,
        subject_source=subject.source,
        bones=bones,
        segment_host=host_of,
        segment_geometry_B_inv=b_inv,
        notes=tuple(notes),
    )


def talocrural_offset(subject: SubjectModel, geometry: MuscleGeometry) -> NDArray[np.float64]:
    """Translation of the ankle mechanism onto the geometry's talocrural centre, m.

    The source tibia is registered on the subject's shank (:func:`register_geometry`; the
    registration does not depend on the ankle points) and its ``talocrural`` joint centre
    (TLEM 2.0) expressed in the shank SCS from ``rD_shank``; the returned translation
    moves the model's ankle centre there: the parallel ankle's sphere centre
    (:attr:`~musclecontrib.model.joints.JointParameters.shank_sphere_centre`), or the
    universal ankle's centre (``rD_shank``). Apply it with
    :func:`musclecontrib.model.subject.with_ankle_offset`.

    Raises
    ------
    ModelError
        When the geometry's tibia has no talocrural centre (Delp 1990 has none).
    """
    tibia = geometry.segments.get("tibia")
    if tibia is None or "talocrural" not in tibia.joint_centres:
        raise ModelError(f"{geometry.name}: no tibia with a talocrural joint centre (TLEM 2.0 has one)")
    bone = register_geometry(subject, geometry).bones["tibia"]
    centre = bone.to_scs(bone.untwisted(np.asarray(tibia.joint_centres["talocrural"], dtype=float)))
    shank = subject.model.segments["shank"]
    from_distal = centre + np.asarray(shank.B, dtype=float)[:, 1]  # rD_shank is n = (0, −1, 0)
    model = subject.model
    current = (
        np.asarray(model.parameters.shank_sphere_centre, dtype=float) if model.ankle == "parallel" else np.zeros(3)
    )
    offset: NDArray[np.float64] = (
        from_distal - current - np.asarray(model.parameters.ankle_points_offset_m, dtype=float)
    )
    return offset
