"""Building the lines of action of a registered source geometry on a subject.

Part of :mod:`musclecontrib.model.muscles`. :func:`muscle_paths` registers (if needed)
a source geometry (TLEM 2.0, Delp 1990) on the subject
(:mod:`musclecontrib.model.registration`), turns every path point into n-coordinates in
a model segment (fixed points; Delp's moving points as splines of a source coordinate;
Delp's conditional points as alternative compiled paths with their switching ranges;
TLEM's wrapping cylinders with their scaled radius) and compiles the result into a
:class:`~musclecontrib.model.muscles.paths.MusclePaths`, together with the pattern
of the end contributions into the blocks of ``L``. Points are in metres in the source bone
frames on input and n-coordinates (dimensionless) in the model segments on output.

Delp has no patella
-------------------
Its quadriceps insert on the tibia through moving points whose tibial coordinates are
splines of the knee angle (they trace where the patella would be). By default
(``quadriceps="patella"``) each quadriceps line is re-routed to insert on the model's
patella at a fixed point: the position of Delp's moving insertion at full extension
(``knee_angle_r = 0``), taken in the registered shank at the model's reference pose
(:func:`~musclecontrib.model.poses.neutral_pose`) and expressed in the patella's coordinates there. The
patellar-tendon constraint of the model then carries the force to the tibia, as with
TLEM, whose quadriceps insert on its patella. ``quadriceps="tibia"`` keeps Delp's
original moving insertions (used for comparisons with OpenSim).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.angles import _PELVIS, _SEGMENTS
from musclecontrib.model.geometry import LineOfAction, MuscleGeometry, PathPoint
from musclecontrib.model.joints import LowerLimbModel
from musclecontrib.model.muscles.paths import (
    _SOURCE_COORDINATES,
    MusclePaths,
    QuadricepsRouting,
    _MovingPoint,
    _point_coefficients,
)
from musclecontrib.model.poses import neutral_pose
from musclecontrib.model.registration import GeometryRegistration, register_geometry
from musclecontrib.model.segments import n_from_positions, segment_slice
from musclecontrib.model.subject import SubjectModel
from musclecontrib.model.wrapping import InsideTreatment

__all__ = ["muscle_paths"]

_QUADRICEPS = ("rectus_femoris", "vastus_medialis", "vastus_intermedius", "vastus_lateralis")

#: Segment name given to the re-routed Delp quadriceps insertions (n-coordinates in the
#: model's patella rather than a point in a source bone).
_MODEL_PATELLA = "<model patella>"


def _open_limit(geometry: MuscleGeometry, point: PathPoint) -> tuple[float, float]:
    """The conditional range with limits at (or beyond) the coordinate range made open."""
    assert point.active_range is not None and point.coordinate is not None
    lo, hi = point.active_range
    coord = geometry.coordinates.get(point.coordinate)
    if coord is not None:
        c_lo, c_hi = coord.range
        if lo <= c_lo + 1e-9:
            lo = -np.inf
        if hi >= c_hi - 1e-9:
            hi = np.inf
    return lo, hi


def _untwisted_over_range(point: PathPoint, bone: Any, geometry: MuscleGeometry) -> bool:
    """True when a moving point stays, over its coordinate's range, where the bone's twist
    is zero (Delp's quadriceps insertions lie above the knee end of the twisted tibia)."""
    (name,) = {f.coordinate for f in point.functions or () if f.coordinate is not None}
    coord = geometry.coordinates.get(name)
    if coord is None:
        return False
    values = np.linspace(coord.range[0], coord.range[1], 101)
    locations = point.location({name: values}) + bone.hosted[point.segment]
    return bool(np.array_equal(bone.untwisted(locations), locations))


def _delp_patella_insertion(
    point: PathPoint,
    registration: GeometryRegistration,
    model: LowerLimbModel,
    reference: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> NDArray[np.float64]:
    """n-coordinates in the patella of Delp's moving quadriceps insertion at full
    extension, placed at the model's reference pose."""
    q_ref, _ = reference
    location = point.location({name: np.array(0.0) for name in point.coordinates})
    n_shank = registration.to_n(point.segment, location)
    shank = q_ref[segment_slice("shank")]
    u, rp, rd, w = shank[0:3], shank[3:6], shank[6:9], shank[9:12]
    r = rp + n_shank[0] * u + n_shank[1] * (rp - rd) + n_shank[2] * w
    patella = q_ref[segment_slice("patella")]
    n_patella: NDArray[np.float64] = n_from_positions(patella[None], r[None])[0]
    return n_patella


def muscle_paths(
    subject: SubjectModel,
    geometry: MuscleGeometry,
    registration: GeometryRegistration | None = None,
    *,
    switch_band_deg: float = 20.0,
    quadriceps: QuadricepsRouting = "patella",
    wrapping: bool = True,
    wrap_inside: InsideTreatment = "lift",
) -> MusclePaths:
    """Register (if needed) and compile the lines of action of ``geometry`` on a subject.

    Parameters
    ----------
    subject
        The subject model.
    geometry
        ``load_geometry("tlem2")`` or ``load_geometry("delp1990")``.
    registration
        A registration of ``geometry`` on ``subject`` (default:
        :func:`~musclecontrib.model.registration.register_geometry`).
    switch_band_deg
        Width of the band over which a conditional point fades in or out, degrees
        (> 0).
    quadriceps
        ``"patella"``: Delp's quadriceps insert on the model's patella (module
        docstring); ``"tibia"``: Delp's original moving insertions on the tibia.
        Ignored for geometries with a patella.
    wrapping
        Use the source's wrapping cylinders (TLEM); False leaves every segment straight.
    wrap_inside
        ``"lift"`` (default): an end point near or inside a cylinder is lifted onto its
        surface; ``"shrink"``: the cylinder's radius is reduced instead (before 2026-12;
        it cancels most of TLEM's psoas moment arm in hip extension, see
        :mod:`musclecontrib.model.wrapping`).

    Returns
    -------
    MusclePaths

    Raises
    ------
    ModelError
        For a path point on an unregistered segment, a point depending on a coordinate
        the model cannot provide, or a line wrapping over more than one cylinder.
    """
    if not switch_band_deg > 0:
        raise ModelError(f"switch_band_deg must be > 0, got {switch_band_deg!r}")
    if quadriceps not in ("patella", "tibia"):
        raise ModelError(f"quadriceps routing must be 'patella' or 'tibia', got {quadriceps!r}")
    if wrap_inside not in ("lift", "shrink"):
        raise ModelError(f"wrap_inside must be 'lift' or 'shrink', got {wrap_inside!r}")
    model = subject.model
    reg = registration or register_geometry(subject, geometry)
    if reg.geometry_name != geometry.name:
        raise ModelError(f"registration is for {reg.geometry_name!r}, not {geometry.name!r}")
    seg_index = {name: i for i, name in enumerate(_SEGMENTS)}
    has_patella = any(s.model_segment == "patella" for s in geometry.segments.values())
    reroute = quadriceps == "patella" and not has_patella
    reference = neutral_pose(model) if reroute else None
    notes: list[str] = []

    coordinates: list[str] = []

    def coordinate_index(name: str, line: LineOfAction) -> int:
        if name not in _SOURCE_COORDINATES:
            raise ModelError(
                f"line {line.name}: depends on coordinate {name!r}, which the model "
                f"does not provide (supported: {', '.join(_SOURCE_COORDINATES)})"
            )
        if name not in coordinates:
            coordinates.append(name)
        return coordinates.index(name)

    pt_seg: list[int] = []
    pt_coef: list[NDArray[np.float64]] = []
    moving: list[_MovingPoint] = []
    cond_coord: list[int] = []
    cond_lo: list[float] = []
    cond_hi: list[float] = []
    sp_a: list[int] = []
    sp_b: list[int] = []
    sp_var: list[int] = []
    sp_cyl: list[int] = []
    var_line: list[int] = []
    var_conds: list[tuple[tuple[int, bool], ...]] = []
    cylinders: dict[str, int] = {}
    cyl_seg: list[int] = []
    cyl_centre: list[NDArray[np.float64]] = []
    cyl_axis: list[NDArray[np.float64]] = []
    cyl_radius: list[float] = []
    rerouted: list[str] = []
    source_points: dict[str, list[tuple[int, Any]]] = {}  # fixed points by source segment

    def cylinder_index(name: str) -> int:
        if name not in cylinders:
            surface = geometry.wrapping_surfaces[name]
            if surface.shape != "cylinder":
                raise ModelError(f"wrapping surface {name!r}: shape {surface.shape!r} is not supported")
            bone = reg.bone(surface.segment)
            if bone.twist_rad != 0.0:
                raise ModelError(f"wrapping surface {name!r} is on a twisted bone ({bone.host})")
            n_c = reg.to_n(surface.segment, surface.centre)
            n_a = reg.direction_to_n(surface.segment, surface.axis)
            cylinders[name] = len(cyl_seg)
            cyl_seg.append(seg_index[bone.model_segment])
            cyl_centre.append(_point_coefficients(n_c))
            cyl_axis.append(np.array([n_a[0], n_a[1], -n_a[1], n_a[2]]))
            cyl_radius.append(bone.scale * surface.radius_m)
        return cylinders[name]

    for j, line in enumerate(geometry.lines):
        cyl = -1
        if wrapping and line.wrapping:
            if len(line.wrapping) > 1:
                raise ModelError(
                    f"line {line.name}: wrapping over {len(line.wrapping)} surfaces "
                    "is not supported (one cylinder per line)"
                )
            cyl = cylinder_index(line.wrapping[0])
        points = list(line.points)
        if reroute and line.muscle in _QUADRICEPS and points[-1].kind == "moving":
            assert reference is not None
            n_pat = _delp_patella_insertion(points[-1], reg, model, reference)
            points[-1] = PathPoint(
                segment=_MODEL_PATELLA,
                role="insertion",
                kind="fixed",
                xyz=n_pat,
                note="re-routed to the model's patella",
            )
            rerouted.append(line.name)
        # compile the points of this line
        local: list[int] = []
        conds: list[int] = []
        for point in points:
            idx = len(pt_seg)
            if point.segment == _MODEL_PATELLA:
                assert point.xyz is not None
                pt_seg.append(seg_index["patella"])
                pt_coef.append(_point_coefficients(np.asarray(point.xyz)))
            else:
                bone = reg.bone(point.segment)
                pt_seg.append(seg_index[bone.model_segment])
                if point.kind == "moving":
                    assert point.functions is not None
                    names = {f.coordinate for f in point.functions if f.coordinate is not None}
                    if len(names) != 1:
                        raise ModelError(
                            f"line {line.name}: a moving point must depend on one coordinate, got {sorted(names)}"
                        )
                    if bone.twist_rad != 0.0 and not _untwisted_over_range(point, bone, geometry):
                        raise ModelError(f"line {line.name}: moving point on a twisted part of a bone")
                    b_inv = reg.segment_geometry_B_inv[bone.model_segment]
                    a_mat = b_inv @ (bone.scale * bone.rotation)
                    b_vec = b_inv @ (bone.scale * bone.rotation @ bone.hosted[point.segment] + bone.translation)
                    moving.append(_MovingPoint(idx, coordinate_index(names.pop(), line), point.functions, a_mat, b_vec))
                    pt_coef.append(np.zeros(4))
                else:
                    assert point.xyz is not None
                    pt_coef.append(np.zeros(4))  # below, all points of a source segment at once
                    source_points.setdefault(point.segment, []).append((idx, point.xyz))
                if point.kind == "conditional":
                    assert point.coordinate is not None
                    lo, hi = _open_limit(geometry, point)
                    cond_coord.append(coordinate_index(point.coordinate, line))
                    cond_lo.append(lo)
                    cond_hi.append(hi)
                    conds.append(len(cond_lo) - 1)
            local.append(idx)
        # variants: all subsets of the conditional points
        cond_positions = [k for k, p in enumerate(points) if p.kind == "conditional"]
        for mask in range(2 ** len(cond_positions)):
            active = {cond_positions[i] for i in range(len(cond_positions)) if mask >> i & 1}
            path = [local[k] for k, p in enumerate(points) if p.kind != "conditional" or k in active]
            v = len(var_line)
            var_line.append(j)
            var_conds.append(tuple((conds[i], bool(mask >> i & 1)) for i in range(len(cond_positions))))
            for a, b in zip(path[:-1], path[1:], strict=True):
                sp_a.append(a)
                sp_b.append(b)
                sp_var.append(v)
                sp_cyl.append(cyl)
    for segment, located in source_points.items():
        # (k, 1, 3): each point a (1, 3) row of the products, as when transformed alone
        n_coords = reg.to_n(segment, np.array([xyz for _, xyz in located], dtype=float).reshape(-1, 1, 3))
        for (idx, _), coefficients in zip(located, _point_coefficients(n_coords[:, 0]), strict=True):
            pt_coef[idx] = coefficients
    if rerouted:
        notes.append(
            f"Quadriceps lines re-routed to insert on the model's patella: {', '.join(rerouted)} "
            "(Delp's moving tibial insertion at full extension, at the model's reference pose)."
        )
    if cond_lo:
        notes.append(
            f"{len(cond_lo)} conditional points fade in/out over a {switch_band_deg:g}° band "
            "around their switching angles."
        )
    if moving:
        notes.append(
            f"{len(moving)} moving points follow their splines of the knee angle; L includes their ∂ℓ/∂θ·∂θ/∂Q term."
        )
    if cylinders:
        notes.append(
            f"Wrapping over {len(cylinders)} cylinders ({', '.join(cylinders)}), "
            "shortest path (tangent points, helical arc)."
        )
    elif geometry.wrapping_surfaces and not wrapping:
        notes.append("Wrapping surfaces ignored (wrapping=False): straight segments.")

    arrays = dict(
        _pt_seg=np.asarray(pt_seg, dtype=np.intp),
        _pt_coef=np.asarray(pt_coef, dtype=float).reshape(-1, 4),
        _sp_a=np.asarray(sp_a, dtype=np.intp),
        _sp_b=np.asarray(sp_b, dtype=np.intp),
        _sp_var=np.asarray(sp_var, dtype=np.intp),
        _sp_cyl=np.asarray(sp_cyl, dtype=np.intp),
        _var_line=np.asarray(var_line, dtype=np.intp),
        _cond_coord=np.asarray(cond_coord, dtype=np.intp),
        _cond_lo=np.asarray(cond_lo, dtype=float),
        _cond_hi=np.asarray(cond_hi, dtype=float),
        _cyl_seg=np.asarray(cyl_seg, dtype=np.intp),
        _cyl_centre=np.asarray(cyl_centre, dtype=float).reshape(-1, 4),
        _cyl_axis=np.asarray(cyl_axis, dtype=float).reshape(-1, 4),
        _cyl_radius=np.asarray(cyl_radius, dtype=float),
    )
    ends = _compile_ends(
        arrays["_pt_seg"],
        arrays["_sp_a"],
        arrays["_sp_b"],
        arrays["_sp_var"],
        arrays["_sp_cyl"],
        arrays["_cyl_seg"],
        len(var_line),
        arrays["_pt_coef"],
        arrays["_cyl_centre"],
        arrays["_cyl_axis"],
        np.asarray([mp.index for mp in moving], dtype=np.intp),
    )
    paths = MusclePaths(
        geometry=geometry,
        registration=reg,
        model=model,
        line_names=geometry.line_names,
        muscle_names=geometry.muscle_names,
        switch_band_deg=float(switch_band_deg),
        quadriceps=quadriceps,
        wrapping=bool(wrapping),
        wrap_inside=wrap_inside,
        notes=tuple(notes),
        _moving=tuple(moving),
        _coordinates=tuple(coordinates),
        _var_conds=tuple(var_conds),
        _ends=ends,
        _sp_side=np.zeros(len(sp_a)),
        **arrays,
    )
    if cylinders:
        # each wrapped span keeps the side its straight segment passes on at the neutral pose
        q_ref, p_ref = reference if reference is not None else neutral_pose(model)
        paths = replace(paths, _sp_side=paths._sides(q_ref[None], p_ref[None]))
    return paths


def _compile_ends(
    pt_seg: NDArray[np.intp],
    sp_a: NDArray[np.intp],
    sp_b: NDArray[np.intp],
    sp_var: NDArray[np.intp],
    sp_cyl: NDArray[np.intp],
    cyl_seg: NDArray[np.intp],
    n_var: int,
    pt_coef: NDArray[np.float64],
    cyl_centre: NDArray[np.float64],
    cyl_axis: NDArray[np.float64],
    moving_points: NDArray[np.intp],
) -> dict[str, Any]:
    """Which span ends contribute to which block of ``L``, and how (the evaluation plan
    of :meth:`~musclecontrib.model.muscles.paths.MusclePaths.state`).

    End groups: ``a`` (start point, along ``e_in``), ``b`` (end point, along
    ``−e_out``), ``s`` (same-segment correction of a wrapped span: ``−N_aᵀe + N_bᵀe``),
    then for the wrapped spans the tangent points ``T1`` (``−e_in``) and ``T2``
    (``+e_out``) and the reduced-radius terms at the end points, the cylinder centre and
    its axis. Pelvis ends are dropped.

    Each end adds ``c ⊗ d`` (its 4 point coefficients ``c``, its direction ``d``, m⁻¹·m)
    to the 12-row block of ``L`` of its (segment, compiled path) pair. ``pair_seg`` and
    ``pair_var`` list the pairs that have ends. The directions are rows of a table
    computed once per evaluation, each ``(n, 3)``: the straight unit vectors of the
    spans ``e_spans`` (rows ``0 … S_e − 1``), then, over the wrapped spans
    ``cyl_spans`` (W of them), ``e_in``, ``e_out``, ``grad_p``, ``grad_s``,
    ``grad_p + grad_s`` and the axis term (``W`` rows each; ``in_row``/``out_row``:
    the rows of each span's ``e_in``/``e_out``, −1 where not computed). ``fixed`` is the
    sparse ``(4·pairs, rows)`` matrix of the constant coefficients (fixed points,
    cylinder centres and axes) times the ends' signs, so that the blocks of those ends
    are ``fixed @ table``. The ends whose coefficients change with the frame (the
    tangent points, then ends on moving points at ``moving_points``) take the table
    rows ``var_rows`` with the signs ``var_sign``; ``var`` sums them into the pairs
    ``var_pairs``. ``columns`` ``(4, 3, pairs)`` are the flat positions of the block
    entries in one frame of ``L`` (``48 × n_var``); ``seg_points`` the fixed points of
    each segment and their coefficients (positions as one product per segment);
    ``span_sum`` (a 0/1 sparse matrix) and ``cyl_var``/``cyl_starts`` sum spans into
    compiled paths.
    """
    seg_a, seg_b = pt_seg[sp_a], pt_seg[sp_b]
    n_spans = sp_a.size
    wrapped = sp_cyl >= 0
    keep_straight = seg_a != seg_b
    a_mask = (keep_straight | wrapped) & (seg_a != _PELVIS)
    b_mask = (keep_straight | wrapped) & (seg_b != _PELVIS)
    same = wrapped & ~keep_straight & (seg_a != _PELVIS)
    a_span = np.flatnonzero(a_mask)
    b_span = np.flatnonzero(b_mask)
    s_idx = np.flatnonzero(same)
    # same-segment correction: −N_a e + N_b e, two ends per span
    s_span = np.concatenate([s_idx, s_idx])
    s_point = np.concatenate([sp_a[s_idx], sp_b[s_idx]])
    s_sign = np.concatenate([-np.ones(s_idx.size), np.ones(s_idx.size)])
    w_spans = np.flatnonzero(wrapped)
    n_w = w_spans.size
    c_seg = cyl_seg[sp_cyl[w_spans]] if n_w else np.zeros(0, dtype=np.intp)
    w_var = sp_var[w_spans]
    # positions among the wrapped spans (the order of wrap_cylinder's outputs)
    t_wpos = np.flatnonzero(c_seg != _PELVIS)
    rp_wpos = np.flatnonzero(seg_a[w_spans] != _PELVIS)
    rs_wpos = np.flatnonzero(seg_b[w_spans] != _PELVIS)
    w_cyl = sp_cyl[w_spans[t_wpos]]
    # rows of the direction table
    moving_span = np.isin(sp_a, moving_points) | np.isin(sp_b, moving_points)
    straight_used = np.zeros(n_spans, dtype=bool)
    straight_used[a_span] = True
    straight_used[b_span] = True
    straight_used[moving_span] = True
    straight_used &= ~wrapped
    straight_used[s_idx] = True
    e_spans = np.flatnonzero(straight_used)
    n_e = e_spans.size
    straight_row = np.full(n_spans, -1, dtype=np.intp)
    straight_row[e_spans] = np.arange(n_e)
    in_row = np.where(wrapped, -1, straight_row)
    out_row = in_row.copy()
    in_row[w_spans] = n_e + np.arange(n_w)
    out_row[w_spans] = n_e + n_w + np.arange(n_w)
    g_row = n_e + 2 * n_w  # grad_p, grad_s, grad_p + grad_s, axis term: W rows each
    no_point = np.full(t_wpos.size, -1, dtype=np.intp)
    # (segment, compiled path, point whose coefficients it takes or −1, constant
    # coefficients, table row, sign)
    groups = [
        (pt_seg[sp_a[a_span]], sp_var[a_span], sp_a[a_span], pt_coef[sp_a[a_span]], in_row[a_span], 1.0),
        (pt_seg[sp_b[b_span]], sp_var[b_span], sp_b[b_span], pt_coef[sp_b[b_span]], out_row[b_span], -1.0),
        (pt_seg[s_point], sp_var[s_span], s_point, pt_coef[s_point], straight_row[s_span], s_sign),
        (c_seg[t_wpos], w_var[t_wpos], no_point, np.full((t_wpos.size, 4), np.nan), n_e + t_wpos, -1.0),  # T1
        (c_seg[t_wpos], w_var[t_wpos], no_point, np.full((t_wpos.size, 4), np.nan), n_e + n_w + t_wpos, 1.0),  # T2
        (
            seg_a[w_spans][rp_wpos],
            w_var[rp_wpos],
            sp_a[w_spans[rp_wpos]],  # reduced radius: P
            pt_coef[sp_a[w_spans[rp_wpos]]],
            g_row + rp_wpos,
            -1.0,
        ),
        (
            seg_b[w_spans][rs_wpos],
            w_var[rs_wpos],
            sp_b[w_spans[rs_wpos]],  # S
            pt_coef[sp_b[w_spans[rs_wpos]]],
            g_row + n_w + rs_wpos,
            -1.0,
        ),
        (  # cylinder centre
            c_seg[t_wpos],
            w_var[t_wpos],
            no_point,
            cyl_centre[w_cyl].reshape(-1, 4),
            g_row + 2 * n_w + t_wpos,
            1.0,
        ),
        (  # cylinder axis
            c_seg[t_wpos],
            w_var[t_wpos],
            no_point,
            cyl_axis[w_cyl].reshape(-1, 4),
            g_row + 3 * n_w + t_wpos,
            1.0,
        ),
    ]
    segs = np.concatenate([g[0] for g in groups]).astype(np.intp)
    vars_ = np.concatenate([g[1] for g in groups]).astype(np.intp)
    points = np.concatenate([g[2] for g in groups]).astype(np.intp)
    const = np.concatenate([g[3] for g in groups]).reshape(-1, 4)
    table_rows = np.concatenate([g[4] for g in groups]).astype(np.intp)
    signs = np.concatenate([np.broadcast_to(np.asarray(g[5], dtype=float), g[0].shape) for g in groups])
    assert np.all(table_rows >= 0)
    n_ends = segs.size
    n_rows = n_e + 6 * n_w
    pair_keys, pair = np.unique(segs * n_var + vars_, return_inverse=True)
    pair = pair.ravel()
    n_pairs = pair_keys.size
    moving = np.isin(points, moving_points) & (points >= 0)
    tangent = np.zeros(n_ends, dtype=bool)
    first_t = sum(g[0].size for g in groups[:3])
    tangent[first_t : first_t + 2 * t_wpos.size] = True
    import scipy.sparse as sp  # here: not needed before a model is built

    # each row of ``fixed`` sums its ends in the order of the groups (not by table row,
    # and without merging two ends on one row of the table), as the sparse sum of the
    # end-major directions did before: the same sums, rounded the same way
    fixed_ends = np.flatnonzero(~moving & ~tangent)
    rows = pair[fixed_ends, None] * 4 + np.arange(4)[None, :]  # (ends, 4)
    order = np.argsort(rows.ravel(), kind="stable")  # by row, then by end
    entry_rows = rows.ravel()[order]
    entry_cols = np.repeat(table_rows[fixed_ends], 4)[order]
    entry_values = (const[fixed_ends] * signs[fixed_ends, None]).ravel()[order]
    indptr = np.r_[0, np.cumsum(np.bincount(entry_rows, minlength=4 * n_pairs))]
    fixed = sp.csr_matrix((entry_values, entry_cols, indptr), shape=(4 * n_pairs, n_rows))
    moving_ends = np.flatnonzero(moving)
    var_ends = np.concatenate([np.flatnonzero(tangent), moving_ends])
    var_pairs, var_pair = np.unique(pair[var_ends], return_inverse=True)
    var = sp.csr_matrix(
        (np.ones(var_ends.size), (var_pair.ravel(), np.arange(var_ends.size))), shape=(var_pairs.size, var_ends.size)
    )
    pair_seg, pair_var = pair_keys // n_var, pair_keys % n_var
    columns = (
        pair_seg[None, None, :] * 12 + 3 * np.arange(4)[:, None, None] + np.arange(3)[None, :, None]
    ) * n_var + pair_var[None, None, :]  # (4, 3, pairs)
    fixed_points = np.setdiff1d(np.arange(pt_seg.size), moving_points)
    seg_points = tuple(
        (int(s), fixed_points[pt_seg[fixed_points] == s], pt_coef[fixed_points[pt_seg[fixed_points] == s]])
        for s in np.unique(pt_seg[fixed_points])
    )
    if np.any(np.diff(sp_var) < 0) or np.unique(sp_var).size != n_var:
        raise ModelError("compiled paths: spans are not grouped by compiled path")  # a bug, not bad input
    span_sum = sp.csr_matrix((np.ones(n_spans), (sp_var, np.arange(n_spans))), shape=(n_var, n_spans))
    cyl_var = sp_var[w_spans]
    cyl_starts = np.flatnonzero(np.r_[True, np.diff(cyl_var) != 0]) if n_w else np.zeros(0, dtype=np.intp)
    return {
        "t_wpos": t_wpos,
        "t_seg": c_seg[t_wpos],
        "cyl_spans": w_spans,
        "e_spans": e_spans,
        "in_row": in_row,
        "out_row": out_row,
        "n_rows": n_rows,
        "pair_seg": pair_seg,
        "pair_var": pair_var,
        "columns": columns,
        "fixed": fixed,
        "var": var,
        "var_pairs": var_pairs,
        "var_rows": table_rows[var_ends],
        "var_sign": signs[var_ends],
        "moving_points": points[moving_ends],
        "seg_points": seg_points,
        "span_sum": span_sum,
        "cyl_var": cyl_var[cyl_starts] if n_w else cyl_var,
        "cyl_starts": cyl_starts,
    }
