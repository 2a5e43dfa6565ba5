"""Flexion-dependent tibiofemoral contact points and their constraint rows.

Zeighami, Aissaoui & Dumas (2018, J Biomech 69:138–145) give a knee with an instrumented
implant subject-specific contact-point *trajectories*: the medial and lateral contact
points on the tibia and on the femur are cubic polynomials of the knee angle, fitted on
fluoroscopy of the implant. :mod:`musclecontrib.model.knee_contact` reads them into a
:class:`TibiofemoralPolynomials` (points in this model's SCS, m); this module writes the
tibiofemoral contacts of the parallel mechanism (METHOD.md §3) with them.

The angle
    ``FE = (180/π)·atan2(−X_thigh·Y_shank, Y_thigh·Y_shank)``, degrees, extension +,
    flexion −: the first angle of the Z–X–Y mobile sequence of the shank SCS in the
    thigh SCS (the authors' ``FE``; minus :mod:`musclecontrib.model.angles`'
    ``knee_flexion``). Both arguments are quadratic forms of Q, so FE(Q) has an exact
    gradient and Hessian (:class:`musclecontrib.model.constraints.FlexionTerms`). The raw
    SCS are used, without the knee alignment (the polynomials were fitted on them). The
    authors build the thigh's rotation from (w, u) rather than (u, v); on the rigid
    manifold the two differ by the small adduction α − 90°, which leaves the Z angle
    almost unchanged (deviation, stated).

The rows
    ``φ = (r_femur(FE) − r_tibia(FE))·n − d₀`` for each side: the femoral contact point
    (thigh SCS from ``rD_thigh``) stays on the plane through the tibial contact point
    (shank SCS from ``rP_shank``) of normal ``n`` (the tibial implant's Y axis in the shank
    SCS), at the normal distance ``d₀`` it has at the reference pose (FE = 0, SCS aligned
    up to the knee alignment, ``rD_thigh = rP_shank``), where the ligament lengths are
    defined too. The authors' polynomials make the two points coincide (d₀ = 0) at their
    own reference pose; here d₀ is measured on this model's (−2.0 mm medial, +1.3 mm
    lateral for GC1/JW; 0.1 and 1.1 mm for GC2/DM), so that the mechanism assembles at
    the pose where its ligaments are defined (the sphere radius of METHOD.md, which is
    also "the distance at the reference pose"). Written like the fixed rows,
    ``d·n − (d₀/2)(n·n + 1)``. The multiplier is the contact force along the plateau
    normal, N, compression > 0, as with fixed points; the exact Jacobian adds to it the
    generalised force ``λ·(∂φ/∂FE)·∂FE/∂Q`` — the flexion moment that the contact
    points' drift with the angle implies (the authors evaluate the points at the
    marker-based angle and drop this term: a deviation from their code, in favour of the
    exact derivative).

The authors' own subject-specific mechanism is different: the two pairs of points
coincide (medial X, Y, Z and lateral X, Y in the shank SCS, five rows) and there are no
ligaments. This module keeps METHOD.md's parallel mechanism (two contacts + ACL, PCL,
MCL) and changes only where its contacts are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.constraints import ConstraintRow, LinearExpr, dot_form
from musclecontrib.model.segments import Origin

__all__ = ["CONTACT_POINTS", "TibiofemoralPolynomials", "add_polynomial_contact_rows"]

#: The four trajectories: name → (segment, side).
CONTACT_POINTS: dict[str, tuple[str, str]] = {
    "tibia_medial": ("shank", "medial"),
    "tibia_lateral": ("shank", "lateral"),
    "femur_medial": ("thigh", "medial"),
    "femur_lateral": ("thigh", "lateral"),
}

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class TibiofemoralPolynomials:
    """Contact-point trajectories in this model's SCS (right limb).

    Attributes
    ----------
    coefficients
        Point name (:data:`CONTACT_POINTS`) → ``D + 1`` coefficient vectors in ascending
        powers of FE (degrees): ``s(FE) = Σ_k c_k FE^k``, m. Tibial points in the shank
        SCS from ``rP_shank``; femoral points in the thigh SCS from ``rD_thigh``.
    tibia_normal
        Unit plateau normal in the shank SCS.
    source
        Where they come from (named in messages and in the rows' meanings).
    """

    coefficients: tuple[tuple[str, tuple[Vec3, ...]], ...]
    tibia_normal: Vec3
    source: str = ""

    def __post_init__(self) -> None:
        names = [n for n, _ in self.coefficients]
        if sorted(names) != sorted(CONTACT_POINTS):
            raise ModelError(f"{self.source}: contact trajectories must be {', '.join(CONTACT_POINTS)}, got {names}")
        degrees = {len(c) for _, c in self.coefficients}
        if len(degrees) != 1 or min(degrees) < 1:
            raise ModelError(f"{self.source}: the four trajectories need the same number of coefficients")

    @property
    def degree(self) -> int:
        """Polynomial degree D."""
        return len(self.coefficients[0][1]) - 1

    def coefficient_array(self, name: str) -> NDArray[np.float64]:
        """``(D + 1, 3)`` coefficients of point ``name``, ascending powers, m."""
        return np.asarray(dict(self.coefficients)[name], dtype=float)

    def points(self, fe_deg: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """The four points at the angles ``fe_deg`` (degrees, extension +): ``(n, 3)`` m each."""
        fe = np.atleast_1d(np.asarray(fe_deg, dtype=float))
        powers = fe[:, None] ** np.arange(self.degree + 1)[None, :]
        return {name: powers @ self.coefficient_array(name) for name in CONTACT_POINTS}

    def reference_offsets(self, knee: NDArray[np.float64]) -> dict[str, float]:
        """``d₀`` per side (m): normal distance of the femoral from the tibial point at the
        reference pose (FE = 0, ``R_shank = R_thigh·knee``, ``rD_thigh = rP_shank``)."""
        n = np.asarray(self.tibia_normal)
        return {
            side: float(
                (knee.T @ self.coefficient_array(f"femur_{side}")[0] - self.coefficient_array(f"tibia_{side}")[0]) @ n
            )
            for side in ("medial", "lateral")
        }


class _Expressions(Protocol):
    b: Any

    def point(self, segment: str, s: ArrayLike, origin: Origin = "proximal") -> LinearExpr: ...

    def direction(self, segment: str, d: ArrayLike) -> LinearExpr: ...

    def axis(self, segment: str, k: int) -> LinearExpr: ...


def add_polynomial_contact_rows(ex: _Expressions, poly: TibiofemoralPolynomials, knee: NDArray[np.float64]) -> None:
    """Add ``knee.medial_contact`` and ``knee.lateral_contact`` with flexion-dependent points
    (module docstring) to the builder of ``ex``.

    Parameters
    ----------
    ex
        The limb's expression helper (:class:`musclecontrib.model.joint_rows.LimbExpressions`).
    poly
        The trajectories.
    knee
        The knee alignment (enters ``d₀`` only: the points are in the raw SCS).
    """
    builder = ex.b
    normal = ex.direction("shank", np.asarray(poly.tibia_normal))
    # FE = (180/π)·atan2(−X_thigh·Y_shank, Y_thigh·Y_shank)
    y_shank = ex.axis("shank", 1)
    builder.set_angle(-dot_form(ex.axis("thigh", 0), y_shank), dot_form(ex.axis("thigh", 1), y_shank), 180.0 / np.pi)
    offsets = poly.reference_offsets(knee)
    for side in ("medial", "lateral"):
        fem, tib = poly.coefficient_array(f"femur_{side}"), poly.coefficient_array(f"tibia_{side}")
        d0 = offsets[side]
        diff0 = ex.point("thigh", fem[0], "distal") - ex.point("shank", tib[0], "proximal")
        forms = [dot_form(diff0, normal) - 0.5 * d0 * dot_form(normal, normal)]
        for k in range(1, poly.degree + 1):
            forms.append(dot_form(ex.direction("thigh", fem[k]) - ex.direction("shank", tib[k]), normal))
        row = ConstraintRow(
            f"knee.{side}_contact",
            "knee",
            "contact",
            ("thigh", "shank"),
            f"tibiofemoral {side} contact force (N) along the tibial plateau normal, ≥ 0 in "
            f"compression (flexion-dependent contact points of {poly.source}; normal offset "
            f"{d0 * 1e3:.2f} mm at the reference pose)",
            "N",
            "shank",
            "y",
        )
        builder.add_polynomial(row, forms, -0.5 * d0)
