"""Compiled lines of action and their evaluation: lengths ℓ(Q) and the lever-arm matrix L(Q).

Part of :mod:`musclecontrib.model.muscles`. :class:`MusclePaths` (built by
:func:`musclecontrib.model.muscles.build.muscle_paths`) holds every path point as
n-coordinates in a model segment and evaluates, vectorised over frames, the
muscle–tendon lengths (m) and the lever-arm matrix ``L`` of METHOD.md §5
(``G·Q̈ − Kᵀλ = R + P + L·f``), from natural coordinates in the lab frame (m).

Lever arms: exact virtual work
------------------------------
``L`` is built with the pair formula of METHOD.md §5: for consecutive points ``a`` (on
segment A) and ``b`` (on B), A ≠ B, ``e = (r_b − r_a)/|r_b − r_a|``, ``N_aᵀe`` is added
to block A and ``−N_bᵀe`` to block B; pelvis blocks are dropped (the pelvis is
prescribed). For fixed points this is ``−∂ℓ/∂Q`` along every motion that keeps the
segments rigid (pairs inside one segment only add rows of the rigid-body Jacobian).
Two kinds of points make the length depend on Q in other ways, and ``L`` carries the
corresponding terms so that ``L_j = −∂ℓ_j/∂Q`` exactly (virtual work: ``(L f)·δQ =
−f δℓ`` for every admissible ``δQ``, which the tests check by finite differences along
constrained motions):

- **tangent points** on a wrapping cylinder (TLEM, :mod:`musclecontrib.model.wrapping`):
  treated as points fixed in the cylinder's segment at each instant. By the envelope
  theorem this is exact (the path is the shortest one). The contributions through the
  tangent points are kept even when the cylinder belongs to an end point's segment,
  and when both end points are on one segment the straight pair is subtracted, so that
  ``L`` is continuous at the onset of wrapping and equals the METHOD.md pair formula
  whenever the segment does not wrap; the difference from dropping same-segment pairs
  lies in the rows of the rigid-body Jacobian (it moves only the rigid-body
  multipliers). Where an end point comes near or inside the cylinder it is lifted
  smoothly onto the surface (``wrap_inside="lift"``; ``"shrink"`` reduces the radius
  instead) and the length's extra dependence on it is added (exact gradient). Each
  wrapped segment keeps the side of its cylinder that it passes at the neutral pose,
  so that a path wound by more than half a turn (TLEM's psoas in hip extension) does
  not flip to the other side;
- **points that move with a joint angle** θ (Delp: moving points, splines of the knee
  angle; and the smooth blending of conditional points below): the pair formula misses
  ``∂ℓ/∂θ · ∂θ/∂Q``; it is added (**deviation from METHOD.md §5**, which gives the pair
  formula only). θ is computed from Q with the sequence of the kinematics
  (:func:`musclecontrib.joint_angles.joint_angles_deg`: Z–X–Y Cardan angles of the
  distal SCS in the proximal one) and differentiated analytically.

Conditional points (Delp) are switched smoothly: a point active for θ in
``[θ_lo, θ_hi]`` gets the weight ``s(θ) = S((θ − θ_lo)/β + ½)·S((θ_hi − θ)/β + ½)`` with
the C¹ smoothstep ``S(x) = 3x² − 2x³`` on [0, 1] and a band ``β`` (default 20°,
``switch_band_deg``); a range limit at the coordinate's own range limit is not a switch.
The length is the multilinear blend of the paths with and without each conditional
point, ``ℓ = Σ_A w_A(θ) ℓ_A``, and ``L = Σ_A w_A L_A − (Σ_A w_A' ℓ_A + Σ_A w_A ∂ℓ_A/∂θ)·∇θ``:
continuous in Q, exactly the source's path outside the bands (METHOD.md §9: no jumps).
Where the source's length jumps at a switch, the blend spreads the jump over the band
and adds about ``Δℓ/β`` to the moment arm inside it: Delp's medial gastrocnemius gains
1.4 mm at 45° of knee flexion (≈ +4 mm of knee moment arm over 35–55° with β = 20°,
+10 mm with 10°); the hamstrings' and gracilis' points lie within 0.1 mm of the
straight path at their switches (no visible effect).

The Delp knee coordinate ``knee_angle_r`` is the rotation of the tibia about the femur's
Z axis, negative in flexion: here ``knee_angle_r = −knee flexion`` (rad), the first
Cardan angle of the shank in the thigh; ``hip_flexion_r = hip flexion``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.angles import _as_frames, _blocks, _cardan_with_gradient
from musclecontrib.model.geometry import CoordinateFunction, MuscleGeometry
from musclecontrib.model.joints import N_Q, LowerLimbModel
from musclecontrib.model.registration import GeometryRegistration
from musclecontrib.model.wrapping import InsideTreatment, _norm, wrap_cylinder

__all__ = ["MusclePaths", "PathState", "lever_arms", "muscle_lengths", "path_state"]

#: Source coordinates that path points may depend on: name → (proximal, distal,
#: Cardan index, sign) of the model angle that gives it (rad).
_SOURCE_COORDINATES: dict[str, tuple[str, str, int, float]] = {
    "knee_angle_r": ("thigh", "shank", 0, 1.0),  # = −knee flexion
    "hip_flexion_r": ("pelvis", "thigh", 0, 1.0),
}

QuadricepsRouting = Literal["patella", "tibia"]


@dataclass(frozen=True, eq=False)
class _MovingPoint:
    index: int
    coordinate: int
    functions: tuple[CoordinateFunction, CoordinateFunction, CoordinateFunction]
    A: NDArray[np.float64]  # n = A p(θ) + b
    b: NDArray[np.float64]


@dataclass(frozen=True)
class PathState:
    """Lengths and lever arms of all lines at a set of frames.

    Attributes
    ----------
    lengths
        ``(n_frames, n_lines)`` muscle–tendon lengths (path lengths), m.
    L
        ``(n_frames, 48, n_lines)`` lever-arm matrix (``L_j = −∂ℓ_j/∂Q``); the
        generalised force of tensions ``f`` (N) is ``L @ f``.
    wrapped
        ``(n_frames, n_lines)`` number of wrapped spans of each line (over all its
        compiled paths).
    reduced_radius
        ``(n_frames, n_lines)`` number of spans whose cylinder radius was reduced
        because an end point is near or inside the surface (see
        :mod:`musclecontrib.model.wrapping`).
    """

    lengths: NDArray[np.float64]
    L: NDArray[np.float64] | None
    wrapped: NDArray[np.int_]
    reduced_radius: NDArray[np.int_]


@dataclass(frozen=True, eq=False)
class MusclePaths:
    """The lines of action of a source geometry, registered on a subject and compiled.

    Build with :func:`~musclecontrib.model.muscles.build.muscle_paths`. Evaluate with
    :meth:`state` (or the functions :func:`lever_arms`, :func:`muscle_lengths`,
    :func:`~musclecontrib.model.muscles.moment_arms.moment_arms`).

    Attributes
    ----------
    geometry
        The source geometry.
    registration
        Its registration on the subject.
    model
        The subject's lower-limb model.
    line_names, muscle_names
        Names of the lines (columns of ``L``) and of the muscles.
    switch_band_deg
        Width of the band over which conditional points fade in and out, degrees.
    quadriceps
        ``'patella'`` (Delp quadriceps re-routed to the patella) or ``'tibia'``.
    wrapping
        Whether the wrapping cylinders are used.
    wrap_inside
        ``'lift'`` or ``'shrink'``: end points near or inside a cylinder
        (:mod:`musclecontrib.model.wrapping`).
    notes
        What was done to the source paths.
    """

    geometry: MuscleGeometry
    registration: GeometryRegistration
    model: LowerLimbModel
    line_names: tuple[str, ...]
    muscle_names: tuple[str, ...]
    switch_band_deg: float
    quadriceps: QuadricepsRouting
    wrapping: bool
    wrap_inside: InsideTreatment
    notes: tuple[str, ...]
    _pt_seg: NDArray[np.intp] = field(repr=False)
    _pt_coef: NDArray[np.float64] = field(repr=False)
    _moving: tuple[_MovingPoint, ...] = field(repr=False)
    _coordinates: tuple[str, ...] = field(repr=False)
    _sp_a: NDArray[np.intp] = field(repr=False)
    _sp_b: NDArray[np.intp] = field(repr=False)
    _sp_var: NDArray[np.intp] = field(repr=False)
    _sp_cyl: NDArray[np.intp] = field(repr=False)
    _sp_side: NDArray[np.float64] = field(repr=False)
    _var_line: NDArray[np.intp] = field(repr=False)
    _var_conds: tuple[tuple[tuple[int, bool], ...], ...] = field(repr=False)
    _cond_coord: NDArray[np.intp] = field(repr=False)
    _cond_lo: NDArray[np.float64] = field(repr=False)
    _cond_hi: NDArray[np.float64] = field(repr=False)
    _cyl_seg: NDArray[np.intp] = field(repr=False)
    _cyl_centre: NDArray[np.float64] = field(repr=False)
    _cyl_axis: NDArray[np.float64] = field(repr=False)
    _cyl_radius: NDArray[np.float64] = field(repr=False)
    _ends: dict[str, Any] = field(repr=False)

    # ------------------------------------------------------------------ metadata
    @property
    def n_lines(self) -> int:
        """Number of lines of action."""
        return len(self.line_names)

    @property
    def n_variants(self) -> int:
        """Number of compiled paths (a line with c conditional points has 2**c)."""
        return int(self._var_line.size)

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Source coordinates the paths depend on (e.g. ``knee_angle_r``)."""
        return self._coordinates

    def counts(self) -> dict[str, int]:
        """Numbers of lines, units, muscles, source points by kind, moving points still
        evaluated (0 when Delp's quadriceps are re-routed), wrapped lines, compiled paths."""
        lines = self.geometry.lines
        kinds = [p.kind for line in lines for p in line.points]
        return {
            "lines": self.n_lines,
            "units": len(self.geometry.unit_names),
            "muscles": len(self.muscle_names),
            "fixed_points": kinds.count("fixed"),
            "conditional_points": kinds.count("conditional"),
            "moving_points": kinds.count("moving"),
            "moving_points_evaluated": int(len(self._moving)),
            "wrapped_lines": int(sum(1 for line in lines if line.wrapping)) if self.wrapping else 0,
            "compiled_paths": self.n_variants,
        }

    # ---------------------------------------------------------------- evaluation
    def state(self, q: ArrayLike, pelvis_q: ArrayLike, *, lever_arms: bool = True) -> PathState:
        """Lengths (and lever arms) at every frame.

        Parameters
        ----------
        q
            ``(n_frames, 48)`` natural coordinates (lab frame, m).
        pelvis_q
            ``(n_frames, 12)`` pelvis coordinates (or one row for all frames).
        lever_arms
            Also compute ``L`` (else ``PathState.L`` is None).

        Returns
        -------
        PathState
        """
        q2, p2 = _as_frames(q, pelvis_q)
        return self._evaluate(q2, p2, lever_arms)

    def _coordinate_values(
        self, q: NDArray[np.float64], blocks: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        n = q.shape[0]
        values = np.zeros((n, len(self._coordinates)))
        grads = np.zeros((n, len(self._coordinates), N_Q))
        for c, name in enumerate(self._coordinates):
            prox, dist, k, sign = _SOURCE_COORDINATES[name]
            angles, grad = _cardan_with_gradient(self.model, blocks, prox, dist)
            values[:, c] = sign * angles[:, k]
            grads[:, c] = sign * grad[:, k]
        return values, grads

    def _points(self, q: NDArray[np.float64], pelvis_q: NDArray[np.float64]) -> dict[str, Any]:
        """Segment blocks, coordinates, point coefficients and positions at each frame.

        Positions are point-major, ``r`` of shape ``(P, n, 3)`` (m), so that the spans'
        gathers copy contiguous rows; moving points' coefficients ``coef`` and their
        rates ``moving_rate`` (per θ) are ``(n, 4)`` per moving point."""
        n = q.shape[0]
        blocks = _blocks(q, pelvis_q)  # (n, 5, 4, 3)
        theta, grad_theta = self._coordinate_values(q, blocks)
        # fixed points: r = c·[u, rP, rD, w] of their segment, one (points × 4) @ (4 × n·3)
        # product per segment (bit for bit the rows of a (points × 5·4) @ (5·4 × 3)
        # product per frame, whose zeros add nothing), in column chunks of at most
        # 2**18 multiply-adds: OpenBLAS runs larger products on several threads, whose
        # spinning costs more CPU time than the product itself on a busy machine
        by_segment = np.ascontiguousarray(blocks.transpose(1, 2, 0, 3)).reshape(blocks.shape[1], 4, 3 * n)
        r = np.empty((self._pt_seg.size, n, 3))
        for seg, index, coefficients in self._ends["seg_points"]:
            # (a matrix–vector product, with one row or one column, is summed differently)
            coefficients = coefficients if index.size > 1 else np.vstack([coefficients, np.zeros(4)])
            rows = np.empty((coefficients.shape[0], 3 * n))
            chunks = -(-3 * n * coefficients.shape[0] // 2**16)  # ceil
            bounds = np.linspace(0, 3 * n, chunks + 1).round().astype(int)
            for j, k in zip(bounds[:-1], bounds[1:], strict=True):
                np.matmul(coefficients, by_segment[seg, :, j:k], out=rows[:, j:k])
            r[index] = rows[: index.size].reshape(index.size, n, 3)
        coef: dict[int, NDArray[np.float64]] = {}
        moving_rate: dict[int, NDArray[np.float64]] = {}
        for mp in self._moving:
            th = theta[:, mp.coordinate]
            p = np.stack([f(th) for f in mp.functions], axis=1)
            dp = np.stack([f.derivative(th) for f in mp.functions], axis=1)
            nn = p @ mp.A.T + mp.b
            dn = dp @ mp.A.T
            coef[mp.index] = np.stack([nn[:, 0], 1.0 + nn[:, 1], -nn[:, 1], nn[:, 2]], axis=1)
            moving_rate[mp.index] = np.stack([dn[:, 0], dn[:, 1], -dn[:, 1], dn[:, 2]], axis=1)
            r[mp.index] = np.einsum("nk,nkd->nd", coef[mp.index], blocks[:, self._pt_seg[mp.index]])
        return {
            "blocks": blocks,
            "theta": theta,
            "grad_theta": grad_theta,
            "coef": coef,
            "moving_rate": moving_rate,
            "r": r,
        }

    def _cylinder_frames(
        self, blocks: NDArray[np.float64], spans: NDArray[np.intp]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Axis points and (unnormalised) axis directions of the spans' cylinders,
        ``(W, n, 3)`` (m; computed per cylinder, then gathered per span)."""
        cb = blocks[:, self._cyl_seg]  # (n, cylinders, 4, 3)
        centre = np.einsum("wk,nwkd->nwd", self._cyl_centre, cb).transpose(1, 0, 2)
        axis = np.einsum("wk,nwkd->nwd", self._cyl_axis, cb).transpose(1, 0, 2)
        cyl = self._sp_cyl[spans]
        return centre[cyl], axis[cyl]

    def _sides(self, q: NDArray[np.float64], pelvis_q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Side (±1) of each wrapped span's cylinder that its straight segment passes on
        at one configuration (``(1, 48)``, ``(1, 12)``); 0 for other spans."""
        pts = self._points(q, pelvis_q)
        sides = np.zeros(self._sp_a.size)
        spans = np.flatnonzero(self._sp_cyl >= 0)
        if spans.size:
            centre, axis = self._cylinder_frames(pts["blocks"], spans)
            a = axis / _norm(axis)[..., None]
            rp = pts["r"][self._sp_a[spans]] - centre
            rs = pts["r"][self._sp_b[spans]] - centre
            # sense of rotation about the axis from P to S
            turn = np.einsum("wnd,wnd->wn", np.cross(rp, rs), a)[:, 0]
            sides[spans] = np.where(turn >= 0.0, 1.0, -1.0)
        return sides

    def _evaluate(self, q: NDArray[np.float64], pelvis_q: NDArray[np.float64], want_l: bool) -> PathState:
        # Span-major throughout: (spans, n, 3) arrays, rows of the direction table of
        # build._compile_ends, the blocks of L as (pairs, 4, n, 3).
        n = q.shape[0]
        pts = self._points(q, pelvis_q)
        blocks, theta, grad_theta = pts["blocks"], pts["theta"], pts["grad_theta"]
        coef, moving_rate, r = pts["coef"], pts["moving_rate"], pts["r"]
        ends = self._ends

        d = r[self._sp_b] - r[self._sp_a]  # (S, n, 3)
        span_len = _norm(d)  # (S, n)
        if np.any(span_len <= 1e-9):
            span, frame = np.argwhere(span_len <= 1e-9)[0]
            line = self.line_names[self._var_line[self._sp_var[span]]]
            raise ModelError(f"line {line}: two consecutive path points coincide at frame {frame}")
        cyl_spans = ends["cyl_spans"]
        n_w = cyl_spans.size
        e_spans = ends["e_spans"]
        n_e = e_spans.size
        # direction table: straight e of e_spans, then over the wrapped spans e_in, e_out,
        # grad_p, grad_s, grad_p + grad_s, axis term
        table = np.empty((ends["n_rows"], n, 3))
        np.divide(d[e_spans], span_len[e_spans][..., None], out=table[:n_e])
        wrap = None
        if n_w:
            cyl = self._sp_cyl[cyl_spans]
            centre, axis = self._cylinder_frames(blocks, cyl_spans)
            wrap = wrap_cylinder(
                r[self._sp_a[cyl_spans]],
                r[self._sp_b[cyl_spans]],
                centre,
                axis,
                self._cyl_radius[cyl][:, None],
                self._sp_side[cyl_spans][:, None],
                inside=self.wrap_inside,
            )
            span_len[cyl_spans] = wrap.length
            w = n_e
            for part in (wrap.e_in, wrap.e_out, wrap.grad_p, wrap.grad_s):
                table[w : w + n_w] = part
                w += n_w
            np.add(wrap.grad_p, wrap.grad_s, out=table[w : w + n_w])
            # turning the axis: δâ = (I − â âᵀ) δa / |a|
            np.divide(wrap.grad_axis, -_norm(axis)[..., None], out=table[w + n_w :])

        n_var = self.n_variants
        var_len = (ends["span_sum"] @ span_len).T  # (n, V), each path's spans summed in order
        weights, dweights = self._variant_weights(theta)
        lengths = _line_sum(var_len * weights if self._cond_lo.size else var_len, self._var_line, self.n_lines)
        wrapped_var = np.zeros((n, n_var))
        reduced_var = np.zeros((n, n_var))
        if wrap is not None:
            starts, cyl_var = ends["cyl_starts"], ends["cyl_var"]
            wrapped_var[:, cyl_var] = np.add.reduceat(wrap.wrapped.astype(float), starts, axis=0).T
            reduced_var[:, cyl_var] = np.add.reduceat((wrap.shrunk | wrap.inside).astype(float), starts, axis=0).T
        wrapped_count = _line_sum(wrapped_var, self._var_line, self.n_lines).round().astype(int)
        reduced_count = _line_sum(reduced_var, self._var_line, self.n_lines).round().astype(int)
        if not want_l:
            return PathState(np.ascontiguousarray(lengths), None, wrapped_count, reduced_count)

        # ---- end contributions -> the non-zero 12-row blocks of L, one per (segment,
        # compiled path) pair: block = Σ over the pair's ends of N(coefficients)ᵀ·direction.
        # Ends with constant coefficients: one sparse product with the direction table.
        n_pairs = ends["pair_seg"].size
        blocks_l = (ends["fixed"] @ table.reshape(ends["n_rows"], -1)).reshape(n_pairs, 4, n, 3)
        var_coefs: list[NDArray[np.float64]] = []
        if wrap is not None:
            # tangent points, as points fixed in the cylinder's segment: their
            # n-coordinates in the segment's [u, rP − rD, w] basis, from its inverse
            # (adjugate over determinant, once per frame and segment; equal to the
            # per-point LU solves to rounding, not bit for bit)
            tw, t_seg = ends["t_wpos"], ends["t_seg"]
            n12 = np.empty((2, tw.size, n, 3))
            for seg in np.unique(t_seg):
                at = np.flatnonzero(t_seg == seg)
                inverse = _inverse_basis(blocks[:, seg])  # (3, 3, n): rows, columns, frames
                origin = blocks[:, seg, 1]
                for k, tangent in enumerate((wrap.t1, wrap.t2)):
                    x = (tangent[tw[at]] - origin).transpose(2, 0, 1)  # (3, T_seg, n)
                    for i in range(3):
                        n12[k, at, :, i] = inverse[i, 0] * x[0] + inverse[i, 1] * x[1] + inverse[i, 2] * x[2]
            var_coefs.append(_point_coefficients_major(n12.reshape(-1, n, 3)))  # T1, T2
        if ends["moving_points"].size:
            var_coefs.append(np.stack([coef[int(p)].T for p in ends["moving_points"]]))  # (E_m, 4, n)
        if var_coefs:
            # ends whose coefficients change with the frame (tangent points, moving points)
            # (outer products as (E_v, 4, 3, n): frames innermost, a long inner loop)
            vc = np.concatenate(var_coefs, axis=0)  # (E_v, 4, n)
            directions = table[ends["var_rows"]].transpose(0, 2, 1) * ends["var_sign"][:, None, None]  # (E_v, 3, n)
            outer = vc[:, :, None, :] * directions[:, None]  # (E_v, 4, 3, n)
            summed = ends["var"] @ outer.reshape(outer.shape[0], -1)
            blocks_l[ends["var_pairs"]] += summed.reshape(-1, 4, 3, n).transpose(0, 1, 3, 2)
        if self._cond_lo.size:
            blocks_l *= weights.T[ends["pair_var"]][:, None, :, None]
        # the blocks into L: entry (k, d) of pair p goes to column columns[k, d, p] of a
        # frame's flattened (48, V) matrix
        lv: NDArray[np.float64] = np.zeros((n, N_Q * n_var))
        lv[:, ends["columns"]] = blocks_l.transpose(2, 1, 3, 0)
        lv = lv.reshape(n, N_Q, n_var)

        # ---- coordinate terms: moving points and conditional blending
        coord_terms = np.zeros((n, len(self._coordinates), n_var))
        in_row, out_row = ends["in_row"], ends["out_row"]
        for mp in self._moving:
            rate = np.einsum("nk,nkd->nd", moving_rate[mp.index], blocks[:, self._pt_seg[mp.index]])
            for span in np.flatnonzero(self._sp_a == mp.index):
                coord_terms[:, mp.coordinate, self._sp_var[span]] -= np.sum(table[in_row[span]] * rate, axis=1)
            for span in np.flatnonzero(self._sp_b == mp.index):
                coord_terms[:, mp.coordinate, self._sp_var[span]] += np.sum(table[out_row[span]] * rate, axis=1)
        L = _line_sum(lv, self._var_line, self.n_lines)  # weights applied to the blocks
        if self._coordinates:
            dl_dtheta = _line_sum(coord_terms * weights[:, None, :], self._var_line, self.n_lines) + _line_sum(
                dweights * var_len[:, None, :], self._var_line, self.n_lines
            )
            L -= np.einsum("ncq,ncl->nql", grad_theta, dl_dtheta)
        return PathState(np.ascontiguousarray(lengths), L, wrapped_count, reduced_count)

    def _variant_weights(self, theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(n, V)`` weights of the compiled paths and ``(n, n_coords, V)`` derivatives."""
        n = theta.shape[0]
        n_var = self.n_variants
        weights = np.ones((n, n_var))
        dweights = np.zeros((n, len(self._coordinates), n_var))
        if self._cond_lo.size == 0:
            return weights, dweights
        band = np.radians(self.switch_band_deg)
        th = theta[:, self._cond_coord]  # (n, C)
        s_lo, ds_lo = _smoothstep((th - self._cond_lo) / band + 0.5)
        s_hi, ds_hi = _smoothstep((self._cond_hi - th) / band + 0.5)
        s = s_lo * s_hi
        ds = (ds_lo * s_hi - s_lo * ds_hi) / band
        for v, conds in enumerate(self._var_conds):
            if not conds:
                continue
            factors = [(s[:, k] if active else 1.0 - s[:, k]) for k, active in conds]
            derivs = [(ds[:, k] if active else -ds[:, k]) for k, active in conds]
            weights[:, v] = np.prod(factors, axis=0)
            for j, (k, _) in enumerate(conds):
                others = np.prod([f for i, f in enumerate(factors) if i != j], axis=0) if len(conds) > 1 else 1.0
                dweights[:, self._cond_coord[k], v] += derivs[j] * others
        return weights, dweights


def _smoothstep(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """C¹ smoothstep 3x² − 2x³ clipped to [0, 1], and its derivative."""
    xc = np.clip(x, 0.0, 1.0)
    inside = (x > 0.0) & (x < 1.0)
    return xc * xc * (3.0 - 2.0 * xc), np.where(inside, 6.0 * xc * (1.0 - xc), 0.0)


def _point_coefficients(n: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., 4)`` coefficients [n1, 1 + n2, −n2, n3] of a point's N(n)."""
    return np.stack([n[..., 0], 1.0 + n[..., 1], -n[..., 1], n[..., 2]], axis=-1)


def _point_coefficients_major(n: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(E, 4, n)`` coefficients [n1, 1 + n2, −n2, n3] of points' N(n), from ``(E, n, 3)``."""
    out = np.empty((n.shape[0], 4, n.shape[1]))
    out[:, 0] = n[..., 0]
    np.add(n[..., 1], 1.0, out=out[:, 1])
    np.negative(n[..., 1], out=out[:, 2])
    out[:, 3] = n[..., 2]
    return out


def _inverse_basis(block: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(3, 3, n)`` inverse of the basis ``[u, rP − rD, w]`` (columns) of a segment's
    ``(n, 4, 3)`` blocks [u, rP, rD, w]: rows ``v×w, w×u, u×v`` over ``u·(v×w)``."""
    u, v, w = block[:, 0], block[:, 1] - block[:, 2], block[:, 3]
    rows = np.stack([np.cross(v, w), np.cross(w, u), np.cross(u, v)])  # (3, n, 3)
    det = np.einsum("nd,nd->n", u, rows[0])
    inverse: NDArray[np.float64] = (rows / det[:, None]).transpose(0, 2, 1)
    return inverse


def _line_sum(x: NDArray[np.float64], var_line: NDArray[np.intp], n_lines: int) -> NDArray[np.float64]:
    """Sum compiled paths (contiguous per line) into lines along the last axis."""
    if var_line.size == n_lines:
        return x
    starts = np.flatnonzero(np.r_[True, np.diff(var_line) != 0])
    return np.add.reduceat(x, starts, axis=-1)


def path_state(q: ArrayLike, pelvis_q: ArrayLike, paths: MusclePaths) -> PathState:
    """Lengths and lever arms in one pass (see :meth:`MusclePaths.state`)."""
    return paths.state(q, pelvis_q)


def lever_arms(q: ArrayLike, pelvis_q: ArrayLike, paths: MusclePaths) -> NDArray[np.float64]:
    """Lever-arm matrix ``L(Q)``, ``(n_frames, 48, n_lines)``.

    Parameters
    ----------
    q
        ``(n_frames, 48)`` natural coordinates, m.
    pelvis_q
        ``(n_frames, 12)`` pelvis coordinates, m.
    paths
        Compiled lines of action (:func:`~musclecontrib.model.muscles.build.muscle_paths`).

    Returns
    -------
    ndarray
        Column *j* is ``−∂ℓ_j/∂Q`` (dimensionless for the point blocks, m for the
        direction blocks u and w); the generalised muscle force is ``L @ f``.
    """
    state = paths.state(q, pelvis_q)
    assert state.L is not None
    return state.L


def muscle_lengths(q: ArrayLike, pelvis_q: ArrayLike, paths: MusclePaths) -> NDArray[np.float64]:
    """Muscle–tendon (path) lengths, ``(n_frames, n_lines)``, m."""
    return paths.state(q, pelvis_q, lever_arms=False).lengths
