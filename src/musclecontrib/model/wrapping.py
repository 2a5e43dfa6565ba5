"""Shortest path of a muscle segment over a cylinder (TLEM 2.0 wrapping surfaces).

A straight segment from ``P`` to ``S`` that would pass through an infinite cylinder
(axis point ``C``, unit axis ``a``, radius ``R``) is replaced by the shortest path around
it: a straight part from ``P`` to the tangent point ``T1``, a helical arc on the surface
from ``T1`` to ``T2``, and a straight part from ``T2`` to ``S`` (the geodesic of the
obstacle set; Garner & Pandy 2000, J Biomech 33:1013–1017, single-cylinder case).

In the plane perpendicular to the axis, with ``P`` at polar angle 0 and distance ``dP``
and ``S`` at angle ``φ ∈ (−π, π]`` and distance ``dS`` from the axis, the tangent points
are at ``σ·αP`` and ``φ − σ·αS`` with ``α = arccos(R/d)`` and ``σ = sign φ``; the path
wraps when the arc ``Δ = |φ| − αP − αS`` is positive, which is exactly when the straight
segment crosses the cylinder, and it goes round the side of the shorter arc (the side the
straight segment passes on). Unrolled, the helix is straight, so with the planar length
``Λ = √(dP² − R²) + R·Δ + √(dS² − R²)`` and the axial rise ``Δz`` the length is
``√(Λ² + Δz²)``, and the tangent points' axial coordinates divide ``Δz`` in proportion.

Smoothness: as ``Δ → 0⁺`` both tangent points meet at the point where the straight
segment touches the surface, so the length and its gradient (the unit directions
``P → T1`` and ``T2 → S``) are continuous at the onset of wrapping. By the envelope
theorem ``∂ℓ/∂P = −(T1 − P)/|T1 − P|`` and ``∂ℓ/∂S = (S − T2)/|S − T2|``, and a rigid
motion of the cylinder acts through the tangent points as if they were fixed on it.

End points near or inside the surface. After registration an end point can lie inside
a cylinder (a patella insertion of TLEM's vastus lateralis inside the femoral cylinder,
the lateral gastrocnemius origin 2 % inside its own cylinder, the psoas' pelvic via
point inside the femoral-head cylinder in hip extension): no path around the surface
exists then. Two treatments (``inside``):

- ``"lift"`` (default): the end point is lifted radially onto the surface, as the bone
  lifts the muscle that lies on it: its distance from the axis becomes
  ``d_eff = R·M(d/R, 1/k)`` with the C¹ smooth maximum ``M(a, b) = −m(−a, −b)``
  (``k = 0.99``, ``δ = 0.05``; ``d_eff = d`` while the point is more than ≈ 6 % of
  ``R`` outside), at the same axial coordinate and polar angle, and the path is the one
  from the lifted point. The radius stays ``R``, so the moment arm of a muscle held by
  the surface stays ≈ ``R`` (a tendon on a pulley) however deep the point goes.
- ``"shrink"`` (before 2026-12): the radius is reduced, ``R_eff = R·m(m(1, k·dP/R),
  k·dS/R)`` with the C¹ smooth minimum ``m(a, b) = min(a, b) − max(δ − |a − b|, 0)²/(4δ)``.
  When the end point moves relative to the cylinder (the psoas' pelvic point and the
  femoral cylinder), ``R_eff`` follows the joint angle and its term
  ``(∂ℓ/∂R)(∂R_eff/∂θ)``, with a wrap angle Δ of 2–2.5 rad, cancels most of the moment
  arm: TLEM's psoas fell from 28 to 7 mm between 0° and 20° of hip extension on the
  Grand Challenge subject GC1.

Either way the length stays C¹ and the extra dependence of the length on the end
points' positions relative to the axis is returned (``grad_p``, ``grad_s``: the part
of ``∂ℓ/∂P`` beyond the envelope term ``−e_in``, a vector perpendicular to the axis) so
that callers keep the exact gradient. Only a flip between the two sides when the
segment passes exactly through the axis, or an end point on the axis itself (flagged
``inside``; the segment is then straight), can make the path jump.

All functions are vectorised: leading dimensions broadcast.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CylinderWrap", "InsideTreatment", "wrap_cylinder"]

#: Treatment of an end point near or inside the cylinder (module docstring).
InsideTreatment = Literal["lift", "shrink"]

#: Factor k of the reduced radius (R_eff ≤ k·d for an end point at distance d).
_SHRINK_FACTOR = 0.99
#: Width δ (fraction of R) of the smooth minimum.
_SHRINK_WIDTH = 0.05
#: Distance (fraction of R) below which an end point counts as on the axis.
_AXIS_EPS = 1e-6


@dataclass(frozen=True)
class CylinderWrap:
    """The shortest path of segments over a cylinder (arrays of shape ``S`` or ``S + (3,)``).

    Attributes
    ----------
    length
        Path length, m.
    e_in
        Unit direction of the first straight part, ``P → T1`` (``P → S`` when unwrapped).
    e_out
        Unit direction of the last straight part, ``T2 → S`` (``P → S`` when unwrapped).
    t1, t2
        Tangent points, lab frame, m (both equal to ``P`` when unwrapped).
    wrapped
        Whether the segment wraps.
    inside
        Whether ``P`` or ``S`` lies on the axis (the segment is then left straight).
    shrunk
        Whether an end point is near or inside the surface (its distance lifted, or the
        radius reduced).
    arc_rad
        Planar angle of the arc on the surface, rad (0 when unwrapped).
    radius
        The radius used, ``R_eff`` (m; ``R`` with ``inside="lift"``).
    dl_ddp, dl_dds
        Radial components of :attr:`grad_p` and :attr:`grad_s` (dimensionless).
    grad_p, grad_s
        ``(..., 3)`` the length's extra sensitivity to the end points' positions
        relative to the axis, beyond the envelope terms ``−e_in`` and ``e_out``
        (perpendicular to the axis; zero unless an end point is near the surface):
        ``δℓ = −e_in·δP + e_out·δS + grad_p·δw_P + grad_s·δw_S + (tangent points fixed
        on the cylinder) + grad_axis·δâ``, ``w`` the component of ``P − C``
        perpendicular to the axis.
    grad_axis
        ``(..., 3)`` the same for a turn ``δâ`` (⊥ ``â``) of the unit axis about ``C``
        (m; perpendicular to the axis).
    radial_p, radial_s
        Unit vectors from the axis to ``P`` and to ``S``, perpendicular to the axis.
    axial_p, axial_s
        Axial coordinates of ``P`` and ``S`` relative to ``centre`` along the unit axis, m.
    """

    length: NDArray[np.float64]
    e_in: NDArray[np.float64]
    e_out: NDArray[np.float64]
    t1: NDArray[np.float64]
    t2: NDArray[np.float64]
    wrapped: NDArray[np.bool_]
    inside: NDArray[np.bool_]
    shrunk: NDArray[np.bool_]
    arc_rad: NDArray[np.float64]
    radius: NDArray[np.float64]
    dl_ddp: NDArray[np.float64]
    dl_dds: NDArray[np.float64]
    grad_p: NDArray[np.float64]
    grad_s: NDArray[np.float64]
    grad_axis: NDArray[np.float64]
    radial_p: NDArray[np.float64]
    radial_s: NDArray[np.float64]
    axial_p: NDArray[np.float64]
    axial_s: NDArray[np.float64]


def _smooth_min(
    a: NDArray[np.float64], b: NDArray[np.float64], width: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """C¹ smooth minimum and its derivative with respect to ``a`` (that to ``b`` is 1 − it)."""
    gap = np.abs(a - b)
    value = np.minimum(a, b) - np.maximum(width - gap, 0.0) ** 2 / (4.0 * width)
    d_a = np.clip(0.5 - (a - b) / (2.0 * width), 0.0, 1.0)
    return value, d_a


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Dot product over the last axis (of length 3)."""
    dot: NDArray[np.float64] = np.einsum("...i,...i->...", a, b)
    return dot


def _norm(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean norm over the last axis (of length 3): bit for bit ``np.linalg.norm(x,
    axis=-1)`` (the same products, summed in the same order), without its generic
    reduction (about 5× faster on ``(n, spans, 3)`` arrays)."""
    return np.sqrt(x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1] + x[..., 2] * x[..., 2])


# Component-major 3-vectors: arrays of shape (3, ...), so that a scalar field of shape
# (...) broadcasts against them over contiguous memory (a (..., 1) × (..., 3) product
# runs numpy's inner loop 3 elements at a time).
def _dot_c(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    # summed in the order of numpy's einsum over a last axis of 3 (``_dot``), so that
    # the results are bit for bit those of the (..., 3) formulation
    dot: NDArray[np.float64] = a[0] * b[0] + a[2] * b[2]
    dot += a[1] * b[1]
    return dot


def _norm_c(x: NDArray[np.float64]) -> NDArray[np.float64]:
    norm: NDArray[np.float64] = np.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    return norm


def _cross_c(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.cross`` of component-major vectors (the same products and differences)."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def wrap_cylinder(
    p: ArrayLike,
    s: ArrayLike,
    centre: ArrayLike,
    axis: ArrayLike,
    radius: ArrayLike,
    side: ArrayLike | None = None,
    inside: InsideTreatment = "lift",
) -> CylinderWrap:
    """Shortest path from ``p`` to ``s`` around an infinite cylinder.

    Parameters
    ----------
    p, s
        ``(..., 3)`` end points, m.
    centre
        ``(..., 3)`` a point of the cylinder axis, m.
    axis
        ``(..., 3)`` axis direction (normalised here).
    radius
        ``(...)`` radius, m (> 0).
    side
        ``(...)`` +1 or −1: the side the path goes round (the sense of rotation about
        ``axis`` from ``p`` to ``s``), kept whatever the configuration, so that a path
        wound by more than half a turn does not flip to the other side; the segment is
        straight when it clears the cylinder. None: the side of the shorter arc (the
        side the straight segment passes on), which flips when that arc exceeds π.
    inside
        ``"lift"`` or ``"shrink"``: end points near or inside the surface (module
        docstring).

    Returns
    -------
    CylinderWrap
        Arrays of the broadcast shape ``(...)`` (points and directions ``(..., 3)``,
        views of component-major arrays).
    """
    if inside not in ("lift", "shrink"):
        raise ValueError(f"wrap_cylinder: inside must be 'lift' or 'shrink', not {inside!r}")
    vectors = [np.asarray(x, dtype=float) for x in (p, s, centre, axis)]
    shape = np.broadcast_shapes(*(v.shape for v in vectors))[:-1]
    # component-major copies, (3, ...)
    p, s, c, a = (np.ascontiguousarray(np.moveaxis(np.broadcast_to(v, shape + (3,)), -1, 0)) for v in vectors)
    a = a / _norm_c(a)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), shape)

    rp, rs = p - c, s - c
    zp, zs = _dot_c(rp, a), _dot_c(rs, a)
    pp = rp - zp * a
    ps = rs - zs * a
    dp = _norm_c(pp)
    ds = _norm_c(ps)
    inside_axis = (dp <= _AXIS_EPS * radius) | (ds <= _AXIS_EPS * radius)
    ok = ~inside_axis
    safe_dp = np.where(ok, dp, radius)
    safe_ds = np.where(ok, ds, radius)
    radial_p = pp / safe_dp
    radial_s = ps / safe_ds

    if inside == "shrink":
        # reduced radius near the surface (smooth minimum of 1, k dP/R, k dS/R)
        m1, dm1 = _smooth_min(np.ones_like(safe_dp), _SHRINK_FACTOR * safe_dp / radius, _SHRINK_WIDTH)
        dm1_dp = (1.0 - dm1) * _SHRINK_FACTOR / radius  # d m1 / d dP
        m2, dm2_da = _smooth_min(m1, _SHRINK_FACTOR * safe_ds / radius, _SHRINK_WIDTH)
        dm2_ds = (1.0 - dm2_da) * _SHRINK_FACTOR / radius
        r_eff = radius * m2
        dr_ddp = radius * dm2_da * dm1_dp
        dr_dds = radius * dm2_ds
        shrunk = ok & (m2 < 1.0)
        dp_eff, ds_eff = safe_dp, safe_ds
        gdp, gds = np.ones_like(safe_dp), np.ones_like(safe_ds)
    else:
        # end points lifted onto the surface: d_eff = R·M(d/R, 1/k), M the smooth maximum
        floor = np.full_like(safe_dp, 1.0 / _SHRINK_FACTOR)
        mp_, dmp = _smooth_min(-safe_dp / radius, -floor, _SHRINK_WIDTH)
        ms_, dms = _smooth_min(-safe_ds / radius, -floor, _SHRINK_WIDTH)
        dp_eff, ds_eff = -radius * mp_, -radius * ms_
        gdp, gds = dmp, dms  # d d_eff / d d
        r_eff = radius.astype(float).copy()
        dr_ddp = dr_dds = np.zeros_like(safe_dp)
        # lifted where the smooth maximum departs from d (d/R < 1/k + δ), not where
        # d_eff > d by rounding (R·(d/R) can exceed d by one unit in the last place)
        near = radius * (1.0 / _SHRINK_FACTOR + _SHRINK_WIDTH)
        shrunk = ok & ((safe_dp < near) | (safe_ds < near))
    # lifted end points (identical to p and s with "shrink" or away from the surface)
    h_p = np.where(ok, dp_eff - dp, 0.0)
    h_s = np.where(ok, ds_eff - ds, 0.0)
    p_lift: NDArray[np.float64] = p + h_p * radial_p
    s_lift: NDArray[np.float64] = s + h_s * radial_s
    straight = s_lift - p_lift
    straight_len = _norm_c(straight)
    e_straight = straight / np.where(straight_len > 0, straight_len, 1.0)

    e1 = radial_p
    e2 = _cross_c(a, e1)
    phi = np.arctan2(_dot_c(ps, e2), _dot_c(ps, e1))
    alpha_p = np.arccos(np.clip(r_eff / dp_eff, -1.0, 1.0))
    alpha_s = np.arccos(np.clip(r_eff / ds_eff, -1.0, 1.0))
    clears = np.abs(phi) <= alpha_p + alpha_s  # the straight segment misses the cylinder
    if side is None:
        sigma = np.where(phi >= 0.0, 1.0, -1.0)
        sweep = np.abs(phi)
    else:
        sigma = np.where(np.broadcast_to(np.asarray(side, dtype=float), shape) >= 0.0, 1.0, -1.0)
        sweep = np.mod(sigma * phi, 2.0 * np.pi)  # angle from P to S in the sense sigma
    arc = sweep - alpha_p - alpha_s
    wrapped = ok & ~clears & (arc > 0.0)
    arc = np.where(wrapped, arc, 0.0)

    l1 = np.sqrt(np.maximum(dp_eff**2 - r_eff**2, 0.0))
    l2 = np.sqrt(np.maximum(ds_eff**2 - r_eff**2, 0.0))
    planar = l1 + r_eff * arc + l2
    dz = zs - zp
    wrapped_len = np.sqrt(planar**2 + dz**2)
    safe_planar = np.where(planar > 0, planar, 1.0)
    frac1 = l1 / safe_planar
    frac2 = (l1 + r_eff * arc) / safe_planar
    ang1 = sigma * alpha_p
    ang2 = sigma * (sweep - alpha_s)

    def surface(angle: NDArray[np.float64], frac: NDArray[np.float64]) -> NDArray[np.float64]:
        point = (zp + dz * frac) * a
        point += c  # c + (axial part)
        rim = np.cos(angle) * e1
        rim += np.sin(angle) * e2
        rim *= r_eff
        point += rim
        np.copyto(point, p_lift, where=~wrapped)
        return point

    t1 = surface(ang1, frac1)
    t2 = surface(ang2, frac2)
    d_in, d_out = t1 - p_lift, s_lift - t2
    n_in = _norm_c(d_in)
    n_out = _norm_c(d_out)
    e_in = np.where(wrapped, d_in / np.where(n_in > 0, n_in, 1.0), e_straight)
    e_out = np.where(wrapped, d_out / np.where(n_out > 0, n_out, 1.0), e_straight)
    length = np.where(wrapped, wrapped_len, straight_len)
    # ∂ℓ/∂R at fixed end points = (Λ/ℓ)·Δ (belt over a pulley, unrolled helix)
    dl_dr = np.where(wrapped, planar / np.where(wrapped_len > 0, wrapped_len, 1.0) * arc, 0.0)

    # lifted end points: δℓ = −e_in·δP_eff + …, δP_eff = δP + δ(h u), h = d_eff − d:
    # δ(h u) = [h' u uᵀ + (h/d)(I − u uᵀ − a aᵀ)] δw
    def lift_gradient(
        e: NDArray[np.float64],
        u: NDArray[np.float64],
        d: NDArray[np.float64],
        h: NDArray[np.float64],
        g: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        eu = _dot_c(e, u)
        e_plane = e - _dot_c(e, a) * a
        dh = np.where(ok, g - 1.0, 0.0)
        e_plane -= eu * u
        e_plane *= h / d
        gradient: NDArray[np.float64] = (dh * eu) * u
        gradient += e_plane
        return gradient

    grad_p = (dl_dr * dr_ddp) * radial_p - lift_gradient(e_in, radial_p, safe_dp, h_p, gdp)
    grad_s = (dl_dr * dr_dds) * radial_s + lift_gradient(e_out, radial_s, safe_ds, h_s, gds)
    # turning the axis (δâ ⊥ â) moves w by −(w·δâ)â − z δâ; the axial part turns the lift
    grad_axis = -zp * grad_p - zs * grad_s + (h_p * _dot_c(e_in, a)) * radial_p - (h_s * _dot_c(e_out, a)) * radial_s

    def last(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.moveaxis(x, 0, -1)

    return CylinderWrap(
        length=length,
        e_in=last(e_in),
        e_out=last(e_out),
        t1=last(t1),
        t2=last(t2),
        wrapped=wrapped,
        inside=inside_axis,
        shrunk=shrunk,
        arc_rad=arc,
        radius=r_eff,
        dl_ddp=_dot_c(grad_p, radial_p),
        dl_dds=_dot_c(grad_s, radial_s),
        grad_p=last(grad_p),
        grad_s=last(grad_s),
        grad_axis=last(grad_axis),
        radial_p=last(radial_p),
        radial_s=last(radial_s),
        axial_p=zp,
        axial_s=zs,
    )
