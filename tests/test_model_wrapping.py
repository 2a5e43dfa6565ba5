"""Wrapping over a cylinder: the shortest path, its onset, winding and exact gradients."""

from __future__ import annotations

import numpy as np
import pytest

from musclecontrib.model.wrapping import wrap_cylinder


def test_wrap_cylinder_is_the_shortest_path() -> None:
    """Tangent points on the surface, straight parts tangent to it and continuous with
    the helix (the conditions of a shortest path over a convex surface), the length as
    the sum of the parts, and the gradient of the envelope theorem."""
    rng = np.random.default_rng(0)
    axis = np.array([0.1, 0.2, 1.0])
    axis /= np.linalg.norm(axis)
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    centre, radius = np.array([0.01, -0.02, 0.03]), 0.025

    def radial(x: np.ndarray) -> np.ndarray:
        r = x - centre - ((x - centre) @ axis) * axis
        return r / np.linalg.norm(r)

    for _ in range(10):
        a1, a2 = rng.uniform(-0.4, 0.4, 2) + np.array([0.0, np.pi])
        p = centre + 0.06 * (np.cos(a1) * e1 + np.sin(a1) * e2) + rng.uniform(-0.03, 0.03) * axis
        s = centre + 0.07 * (np.cos(a2) * e1 + np.sin(a2) * e2) + rng.uniform(-0.03, 0.03) * axis
        wrap = wrap_cylinder(p, s, centre, axis, radius)
        assert bool(wrap.wrapped) and wrap.length > np.linalg.norm(s - p)
        for t in (wrap.t1, wrap.t2):
            d = t - centre
            assert np.linalg.norm(d - (d @ axis) * axis) == pytest.approx(radius, abs=1e-12)
        assert abs(wrap.e_in @ radial(wrap.t1)) < 1e-9 and abs(wrap.e_out @ radial(wrap.t2)) < 1e-9
        # helix between the tangent points: unrolled, a straight line
        rise = (wrap.t2 - wrap.t1) @ axis
        helix = np.hypot(radius * wrap.arc_rad, rise)
        assert wrap.length == pytest.approx(
            np.linalg.norm(wrap.t1 - p) + helix + np.linalg.norm(s - wrap.t2), abs=1e-12
        )
        sense = np.sign(np.cross(radial(wrap.t1), radial(wrap.t2)) @ axis)
        for t, e in ((wrap.t1, wrap.e_in), (wrap.t2, wrap.e_out)):
            tangent = radius * wrap.arc_rad * sense * np.cross(axis, radial(t)) + rise * axis
            np.testing.assert_allclose(e, tangent / np.linalg.norm(tangent), atol=1e-9)
        # envelope theorem: dℓ/dP = −e_in, dℓ/dS = e_out
        h = 1e-7
        for k in range(3):
            dp = np.eye(3)[k] * h
            g_p = (
                wrap_cylinder(p + dp, s, centre, axis, radius).length
                - wrap_cylinder(p - dp, s, centre, axis, radius).length
            ) / (2 * h)
            g_s = (
                wrap_cylinder(p, s + dp, centre, axis, radius).length
                - wrap_cylinder(p, s - dp, centre, axis, radius).length
            ) / (2 * h)
            assert g_p == pytest.approx(-wrap.e_in[k], abs=1e-6)
            assert g_s == pytest.approx(wrap.e_out[k], abs=1e-6)


def test_wrap_cylinder_clear_onset_and_winding() -> None:
    axis, centre, radius = np.array([0.0, 0.0, 1.0]), np.zeros(3), 1.0
    # clear of the cylinder: straight
    wrap = wrap_cylinder([-2.0, 1.5, 0.0], [2.0, 1.5, 0.3], centre, axis, radius)
    assert not wrap.wrapped and wrap.length == pytest.approx(np.linalg.norm([4.0, 0.0, 0.3]))
    # the length and directions are continuous through the onset (tangent line y = 1)
    heights = np.linspace(0.98, 1.02, 401)
    p = np.stack([np.full_like(heights, -2.0), heights, np.zeros_like(heights)], axis=1)
    s = np.stack([np.full_like(heights, 2.0), heights, np.zeros_like(heights)], axis=1)
    wrap = wrap_cylinder(p, s, centre, axis, radius)
    assert wrap.wrapped[0] and not wrap.wrapped[-1]
    assert np.max(np.abs(np.diff(wrap.length))) < 1e-3
    assert np.max(np.linalg.norm(np.diff(wrap.e_in, axis=0), axis=1)) < 1e-2
    # a fixed side keeps winding past half a turn; the shortest side flips
    angles = np.radians(np.linspace(150.0, 210.0, 61))
    s = np.stack([2 * np.cos(angles), 2 * np.sin(angles), np.zeros_like(angles)], axis=1)
    fixed = wrap_cylinder([2.0, 0.0, 0.0], s, centre, axis, radius, side=np.ones_like(angles))
    free = wrap_cylinder([2.0, 0.0, 0.0], s, centre, axis, radius)
    assert np.max(np.abs(np.diff(fixed.length))) < 0.05
    assert np.max(np.abs(np.diff(free.length))) < 0.05  # symmetric: same length both sides...
    assert np.max(np.linalg.norm(np.diff(free.e_in, axis=0), axis=1)) > 0.99  # ...but it jumps sides
    assert np.max(np.linalg.norm(np.diff(fixed.e_in, axis=0), axis=1)) < 0.05


@pytest.mark.parametrize("inside", ["lift", "shrink"])
def test_wrap_cylinder_near_the_surface_keeps_an_exact_gradient(inside: str) -> None:
    """∂ℓ/∂P = −e_in + grad_p and ∂ℓ/∂S = e_out + grad_s (finite differences), from just
    outside to well inside the surface, on the wrapped and the straight side."""
    axis, centre, radius = np.array([0.1, 0.2, 1.0]), np.array([0.05, -0.02, 0.1]), 1.0
    for s in (np.array([-3.0, 0.4, 0.5]), np.array([0.6, 2.5, 0.5])):  # wraps; clears
        for x in (1.03, 1.0, 0.9, 0.7):
            p = np.array([x, 0.3, 0.0])
            wrap = wrap_cylinder(p, s, centre, axis, radius, inside=inside)
            if s[0] < 0:
                assert wrap.wrapped and wrap.shrunk
            if inside == "shrink":
                assert wrap.radius < np.hypot(x, 0.3)
            else:
                assert wrap.radius == radius
            h = 1e-7
            for k in range(3):
                d = np.eye(3)[k] * h
                fd_p = (
                    wrap_cylinder(p + d, s, centre, axis, radius, inside=inside).length
                    - wrap_cylinder(p - d, s, centre, axis, radius, inside=inside).length
                ) / (2 * h)
                fd_s = (
                    wrap_cylinder(p, s + d, centre, axis, radius, inside=inside).length
                    - wrap_cylinder(p, s - d, centre, axis, radius, inside=inside).length
                ) / (2 * h)
                assert fd_p == pytest.approx(-wrap.e_in[k] + wrap.grad_p[k], abs=1e-6)
                assert fd_s == pytest.approx(wrap.e_out[k] + wrap.grad_s[k], abs=1e-6)
            # a rigid motion of the cylinder (tangent points fixed on it): translation δC, turn δΩ
            rng = np.random.default_rng(7)
            d_c, d_o = rng.normal(size=3), rng.normal(size=3)
            unit = axis / np.linalg.norm(axis)

            # (p, s, d_c, d_o, unit bound as defaults: the loops rebind them)
            def moved(t: float, p=p, s=s, d_c=d_c, d_o=d_o, unit=unit) -> float:
                angle = np.linalg.norm(d_o) * t
                k_ = d_o / np.linalg.norm(d_o)
                turned = (
                    unit * np.cos(angle) + np.cross(k_, unit) * np.sin(angle) + k_ * (k_ @ unit) * (1 - np.cos(angle))
                )
                return float(wrap_cylinder(p, s, centre + t * d_c, turned, radius, inside=inside).length)

            fd = (moved(1e-6) - moved(-1e-6)) / 2e-6
            analytic = (
                wrap.e_in @ (d_c + np.cross(d_o, wrap.t1 - centre))
                - wrap.e_out @ (d_c + np.cross(d_o, wrap.t2 - centre))
                - (wrap.grad_p + wrap.grad_s) @ d_c
                + wrap.grad_axis @ np.cross(d_o, unit)
            )
            assert fd == pytest.approx(analytic, abs=1e-6)


def test_wrap_cylinder_lift_is_continuous_and_keeps_the_pulley_radius() -> None:
    """An end point moving into the cylinder: the lifted path's length is C¹ and the
    arm of the length about the axis (−∂ℓ/∂φ turning the cylinder) stays ≈ R, where the
    reduced radius lets it fall with the point's distance."""
    axis, centre, radius = np.array([0.0, 0.0, 1.0]), np.zeros(3), 1.0
    s = np.array([-3.0, 0.4, 0.0])
    xs = np.linspace(1.3, 0.6, 701)
    p = np.stack([xs, np.full_like(xs, 0.3), np.zeros_like(xs)], axis=1)
    lift = wrap_cylinder(p, s, centre, axis, radius, inside="lift")
    dl = np.diff(lift.length)
    assert np.max(np.abs(np.diff(dl))) < 1e-4  # no kink (C¹)

    # turning the cylinder with S fixed on it about its axis by δφ moves S: the length's
    # rate is the pulley arm; compare the two treatments with P deep inside (d = 0.67 R)
    def arm(inside: str) -> float:
        p0 = np.array([0.6, 0.3, 0.0])
        h = 1e-6
        rot = np.array([[np.cos(h), -np.sin(h), 0.0], [np.sin(h), np.cos(h), 0.0], [0.0, 0.0, 1.0]])
        return float(
            (
                wrap_cylinder(p0, rot @ s, centre, axis, radius, inside=inside).length
                - wrap_cylinder(p0, rot.T @ s, centre, axis, radius, inside=inside).length
            )
            / (2 * h)
        )

    assert abs(arm("lift")) == pytest.approx(radius / 0.99, rel=0.02)
    assert abs(arm("shrink")) < 0.75 * radius
    with pytest.raises(ValueError, match="inside"):
        wrap_cylinder(p[0], s, centre, axis, radius, inside="none")  # type: ignore[arg-type]


def test_wrap_cylinder_broadcasts_and_flags_only_points_near_the_surface() -> None:
    """Leading dimensions broadcast (each element as if alone), and with ``lift`` only end
    points within the smoothing band (d < R·(1/0.99 + 0.05)) count as near the surface:
    not points far outside, where R·(d/R) may exceed d by rounding."""
    rng = np.random.default_rng(7)
    radius = 0.0237
    angle = rng.uniform(0.0, 2.0 * np.pi, (4, 5))
    distance = radius * rng.uniform(1.0, 4.0, (4, 5))
    p = np.stack([distance * np.cos(angle), distance * np.sin(angle), rng.uniform(-0.1, 0.1, (4, 5))], axis=-1)
    s = np.array([-0.1, 0.013, 0.05])
    centre, axis = np.array([0.001, -0.002, 0.0]), np.array([0.1, 0.0, 1.0])
    together = wrap_cylinder(p, s, centre, axis, radius, side=1.0)
    assert together.e_in.shape == (4, 5, 3) and together.length.shape == (4, 5)
    for i, j in np.ndindex(4, 5):
        alone = wrap_cylinder(p[i, j], s, centre, axis, radius, side=1.0)
        for field in ("length", "e_in", "e_out", "t1", "t2", "grad_p", "grad_s", "grad_axis", "wrapped", "shrunk"):
            assert np.array_equal(getattr(alone, field), getattr(together, field)[i, j]), field
    far = wrap_cylinder(p * 10.0, s * 10.0, centre, axis, radius)
    assert not far.shrunk.any()
    d_axis = np.linalg.norm(np.cross(p - centre, axis / np.linalg.norm(axis)), axis=-1)
    near = d_axis < radius * (1.0 / 0.99 + 0.05)
    assert near.any() and not near.all()
    assert np.array_equal(together.shrunk, near)
