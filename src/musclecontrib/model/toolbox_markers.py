"""Which anatomical landmark each unlabelled marker of a toolbox file is.

The authors' toolbox format groups the markers by segment (``Segment(i).rM``) without
labels, and the groups differ between files: gait2.mat has 3/4/4/3 markers on foot,
shank, thigh and pelvis (landmarks only), the Knee Grand Challenge files 4/5/5/3 in
another order, with technical (cluster) markers and no trochanter or fibular head. A
role taken from the position in the file (or from the count) is therefore wrong for
some file. Here the role comes from where the marker **sits in its segment**, from the
segment's own definition (METHOD.md §2: the toolbox builds ``rD`` as the midpoint of
the distal landmark pair and ``w`` along it):

- **distal pair** (thigh: epicondyles; shank: malleoli; foot: 1st/5th metatarsal heads):
  the two markers whose midpoint is ``rD`` (within ``0.1 L``) and which are at least
  ``0.1 L`` apart across the segment (along SCS Z); the more lateral (larger Z) is the
  lateral epicondyle / malleolus or the 5th metatarsal head;
- **foot calcaneus**: the most posterior marker (smallest SCS X), behind the ankle
  centre ``rP`` by more than ``0.2 L``;
- **thigh greater trochanter** / **shank fibular head**: the most lateral marker
  (SCS Z > 0) in the proximal fifth of the segment (SCS Y > −0.2 L), not one of the
  distal pair;
- **pelvis**: the two most anterior markers (SCS X) are the anterior iliac spines, the
  right one with the larger Z; markers more than ``0.3 ×`` the inter-ASIS distance
  behind them are the posterior spines: one near the mid-plane (|Z| < 0.15 × that
  distance) is the mid-PSIS, two on either side are the right and left PSIS;
- every other marker is a **tracking** marker: it takes part in the kinematics
  optimisation only, under the role ``marker<k>`` (``k`` its 1-based column in ``rM``).

SCS coordinates are taken from the trial-mean n-coordinates through the segment's
``B`` (:class:`~musclecontrib.model.segments.SegmentGeometry`), relative to ``rP``, m.
On gait2.mat the rules give the landmarks of ../shared/data/README.md (calcaneus and
metatarsal heads; fibular head and malleoli; trochanter and epicondyles; mid-PSIS and
ASIS); on the Grand Challenge files the calcaneus only on the foot (no metatarsal
head markers: rD is virtual there), the malleoli, the epicondyles and the spines.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.segments import SegmentGeometry

__all__ = ["toolbox_marker_roles", "describe_roles", "DISTAL_PAIRS"]

#: The landmark pair whose midpoint is each segment's ``rD`` (lateral, medial).
DISTAL_PAIRS: dict[str, tuple[str, str]] = {
    "thigh": ("lateral_epicondyle", "medial_epicondyle"),
    "shank": ("lateral_malleolus", "medial_malleolus"),
    "foot": ("fifth_metatarsal_head", "first_metatarsal_head"),
}

#: The proximal lateral landmark of a segment.
_PROXIMAL_LATERAL = {"thigh": "greater_trochanter", "shank": "fibular_head"}

_PAIR_MIDPOINT_TOL = 0.1  # × L
_PAIR_MIN_WIDTH = 0.1  # × L
_PROXIMAL_BAND = 0.2  # × L
_CALCANEUS_BEHIND = 0.2  # × L
_PSIS_BEHIND = 0.3  # × inter-ASIS distance
_MIDPLANE = 0.15  # × inter-ASIS distance


def toolbox_marker_roles(segment: str, n: ArrayLike, geometry: SegmentGeometry) -> tuple[str, ...]:
    """Role of each marker of one toolbox segment, from its mean n-coordinates.

    Parameters
    ----------
    segment
        ``"foot"``, ``"shank"``, ``"thigh"`` or ``"pelvis"``.
    n
        ``(k, 3)`` trial-mean n-coordinates of the segment's markers in the (u, v, w)
        basis from ``rP`` (:func:`~musclecontrib.model.segments.mean_n_from_positions`).
    geometry
        The segment's constant parameters (its ``B`` and ``L``).

    Returns
    -------
    tuple of str
        One role per marker, in file order: a landmark name (``"calcaneus"``,
        ``"lateral_epicondyle"``, ``"asis_right"`` …) or ``"marker<k>"`` for a tracking
        marker.

    Raises
    ------
    ModelError
        For an unknown segment or n-coordinates that are not ``(k, 3)`` finite numbers.
    """
    n = np.asarray(n, dtype=float)
    if n.ndim != 2 or n.shape[1] != 3 or not np.all(np.isfinite(n)):
        raise ModelError(f"toolbox markers of the {segment}: n-coordinates must be finite (k, 3), got {n.shape}")
    s = n @ geometry.B.T  # SCS from rP, m
    length = float(geometry.length_m)
    roles: dict[int, str] = {}
    if segment == "pelvis":
        roles.update(_pelvis_roles(s))
    elif segment in DISTAL_PAIRS:
        roles.update(_distal_pair(segment, s, geometry.B @ np.array([0.0, -1.0, 0.0]), length))
        if segment == "foot":
            roles.update(_calcaneus(s, length, taken=roles))
        else:
            roles.update(_proximal_lateral(segment, s, length, taken=roles))
    else:
        raise ModelError(f"unknown toolbox segment {segment!r}; expected foot, shank, thigh or pelvis")
    return tuple(roles.get(k, f"marker{k + 1}") for k in range(s.shape[0]))


def _distal_pair(segment: str, s: NDArray[np.float64], r_d: NDArray[np.float64], length: float) -> dict[int, str]:
    best: tuple[float, int, int] | None = None
    for i, j in itertools.combinations(range(s.shape[0]), 2):
        gap = np.linalg.norm(0.5 * (s[i] + s[j]) - r_d)
        if gap < _PAIR_MIDPOINT_TOL * length and abs(s[i, 2] - s[j, 2]) > _PAIR_MIN_WIDTH * length:
            if best is None or gap < best[0]:
                best = (float(gap), i, j)
    if best is None:
        return {}
    _, i, j = best
    lateral, medial = (i, j) if s[i, 2] > s[j, 2] else (j, i)
    names = DISTAL_PAIRS[segment]
    return {lateral: names[0], medial: names[1]}


def _calcaneus(s: NDArray[np.float64], length: float, *, taken: dict[int, str]) -> dict[int, str]:
    free = [k for k in range(s.shape[0]) if k not in taken]
    if not free:
        return {}
    k = min(free, key=lambda i: s[i, 0])
    return {k: "calcaneus"} if s[k, 0] < -_CALCANEUS_BEHIND * length else {}


def _proximal_lateral(segment: str, s: NDArray[np.float64], length: float, *, taken: dict[int, str]) -> dict[int, str]:
    free = [k for k in range(s.shape[0]) if k not in taken and s[k, 1] > -_PROXIMAL_BAND * length and s[k, 2] > 0]
    if not free:
        return {}
    return {max(free, key=lambda i: s[i, 2]): _PROXIMAL_LATERAL[segment]}


def _pelvis_roles(s: NDArray[np.float64]) -> dict[int, str]:
    if s.shape[0] < 2:
        return {}
    order = np.argsort(-s[:, 0])
    a, b = int(order[0]), int(order[1])
    right, left = (a, b) if s[a, 2] > s[b, 2] else (b, a)
    width = abs(s[right, 2] - s[left, 2])
    if width <= 0:
        return {}
    roles = {right: "asis_right", left: "asis_left"}
    front = min(s[right, 0], s[left, 0])
    back = [k for k in range(s.shape[0]) if k not in roles and s[k, 0] < front - _PSIS_BEHIND * width]
    mid_z = 0.5 * (s[right, 2] + s[left, 2])
    if len(back) == 1 and abs(s[back[0], 2] - mid_z) < _MIDPLANE * width:
        roles[back[0]] = "mid_psis"
    elif len(back) == 2:
        p, q = back
        if (s[p, 2] - mid_z) * (s[q, 2] - mid_z) < 0:
            roles[p if s[p, 2] > s[q, 2] else q] = "psis_right"
            roles[q if s[p, 2] > s[q, 2] else p] = "psis_left"
    return roles


def describe_roles(roles: dict[str, tuple[str, ...]]) -> str:
    """One line per segment: ``foot: 1 calcaneus, 2 marker2 …`` (for messages and logs)."""
    return "; ".join(f"{seg}: " + ", ".join(f"{k + 1} {r}" for k, r in enumerate(rs)) for seg, rs in roles.items())
