"""Body segment inertial parameters (Dumas, Chèze & Verriest 2007; METHOD.md §5).

Scaling equations of [D07] (adjusted McConville et al. data), in the segment coordinate
systems of that paper (X anterior, Y proximal, Z lateral; origin at the proximal joint
centre), as percentages of the segment length ``L`` (mass: percentage of body mass):

- mass ``m = m% · body mass``;
- centre of mass ``r_C = CoM% · L / 100`` from the proximal endpoint, in the SCS;
- inertia tensor at the CoM ``I_jk = ±m·(r_jk·L/100)²``; products marked ``(−)`` in the
  paper (written with an "i") are negative.

Segments: ``pelvis``, ``thigh``, ``shank`` (the paper's "leg"), ``foot``; and the
patella, a point mass of 0.0975 kg (METHOD.md §3) at its proximal endpoint with zero
inertia (the location is not given by the paper; a point mass at the hinge-side pole
is a choice, documented here).

Reference: Dumas R, Chèze L, Verriest JP (2007) J Biomech 40:543–553.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import MissingSubjectDataError, ModelError

Sex = Literal["male", "female"]

#: Patella point mass, kg (METHOD.md §3).
PATELLA_MASS_KG: float = 0.0975


@dataclass(frozen=True)
class _Table:
    """One row of [D07]: mass %, CoM % (x, y, z), radii % (xx, yy, zz, xy, xz, yz) with
    the sign of each product (+1 or −1)."""

    mass_pct: float
    com_pct: tuple[float, float, float]
    radii_pct: tuple[float, float, float, float, float, float]
    product_signs: tuple[int, int, int]


#: [D07] tables (METHOD.md §5). ``"shank"`` is the paper's "leg".
DUMAS_2007: dict[str, dict[str, _Table]] = {
    "male": {
        "pelvis": _Table(14.2, (-0.2, -28.2, -0.6), (102, 106, 96, 25, 12, 8), (-1, -1, -1)),
        "thigh": _Table(12.3, (-4.1, -42.9, 3.3), (29, 15, 30, 7, 2, 7), (1, -1, -1)),
        "shank": _Table(4.8, (-4.8, -41.0, 0.7), (28, 10, 28, 4, 2, 4), (-1, -1, 1)),
        "foot": _Table(1.2, (50.2, -19.9, 3.4), (22, 49, 48, 17, 11, 0), (1, -1, 1)),
    },
    "female": {
        "pelvis": _Table(14.7, (-7.2, -22.8, 0.2), (95, 105, 82, 35, 3, 2), (-1, -1, -1)),
        "thigh": _Table(14.6, (-7.7, -37.7, 0.8), (31, 19, 32, 7, 2, 7), (-1, 1, -1)),
        "shank": _Table(4.5, (-4.9, -40.4, 3.1), (28, 10, 28, 2, 1, 6), (1, 1, 1)),
        "foot": _Table(1.0, (38.2, -30.9, 5.5), (24, 50, 50, 15, 9, 5), (-1, 1, -1)),
    },
}


@dataclass(frozen=True, eq=False)
class SegmentInertia:
    """Inertial parameters of one segment, in its SCS.

    Attributes
    ----------
    mass_kg
        Mass, kg.
    com_scs_m
        ``(3,)`` centre of mass from the proximal endpoint ``rP``, SCS, m.
    inertia_com_scs_kgm2
        ``(3, 3)`` inertia tensor at the CoM, SCS axes, kg·m².
    """

    mass_kg: float
    com_scs_m: NDArray[np.float64]
    inertia_com_scs_kgm2: NDArray[np.float64]


def segment_inertia(segment: str, sex: Sex, body_mass_kg: float, length_m: float) -> SegmentInertia:
    """Inertial parameters of a segment from [D07] (or the patella point mass).

    Parameters
    ----------
    segment
        ``"pelvis"``, ``"thigh"``, ``"shank"`` (``"leg"`` accepted), ``"foot"`` or
        ``"patella"``.
    sex
        ``"male"`` or ``"female"`` (ignored for the patella).
    body_mass_kg
        Body mass, kg.
    length_m
        Segment length ``L`` as [D07] defines it (joint centre to joint centre; for the
        foot, ankle centre to the mid-point of the 1st and 5th metatarsal heads; for the
        pelvis, hip-centre mid-point to the lumbar joint centre), m. Unused for the
        patella.

    Returns
    -------
    SegmentInertia

    Raises
    ------
    MissingSubjectDataError
        For a missing or non-positive body mass.
    ModelError
        For an unknown segment or sex, or a non-positive length.
    """
    if not np.isfinite(body_mass_kg) or body_mass_kg <= 0:
        raise MissingSubjectDataError(f"inertial parameters need a positive body mass, got {body_mass_kg!r} kg")
    name = "shank" if segment == "leg" else segment
    if name == "patella":
        return SegmentInertia(PATELLA_MASS_KG, np.zeros(3), np.zeros((3, 3)))
    if sex not in DUMAS_2007:
        raise ModelError(f"inertial parameters: sex must be 'male' or 'female', got {sex!r}")
    table = DUMAS_2007[sex].get(name)
    if table is None:
        raise ModelError(
            f"inertial parameters: unknown segment {segment!r}; expected pelvis, thigh, shank, foot or patella"
        )
    if not np.isfinite(length_m) or length_m <= 0:
        raise ModelError(f"inertial parameters: {name} length must be positive, got {length_m!r} m")
    mass = table.mass_pct / 100.0 * body_mass_kg
    com = np.asarray(table.com_pct) / 100.0 * length_m
    rxx, ryy, rzz, rxy, rxz, ryz = (r / 100.0 * length_m for r in table.radii_pct)
    sxy, sxz, syz = table.product_signs
    inertia = mass * np.array(
        [
            [rxx**2, sxy * rxy**2, sxz * rxz**2],
            [sxy * rxy**2, ryy**2, syz * ryz**2],
            [sxz * rxz**2, syz * ryz**2, rzz**2],
        ]
    )
    return SegmentInertia(float(mass), com, inertia)
