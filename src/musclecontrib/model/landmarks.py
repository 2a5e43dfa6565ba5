"""Joint centres and segment bases from labelled skin markers (lab frame, m).

All functions are vectorised over frames: a marker is an ``(n_frames, 3)`` array.
Right-limb conventions (METHOD.md §1–2); a left limb is mirrored beforehand
(:func:`musclecontrib.preprocess.mirror_trial`).

Hip joint centre
----------------
The hip centre is not palpable; it comes from the Harrington et al. (2007) regression
on pelvic width and depth:

    x = −0.24·PD − 9.9 mm,  y = −0.30·PW − 10.9 mm,  z = ±(0.33·PW + 7.3) mm

in the pelvis frame (origin mid-ASIS, X anterior, Y superior, Z right), with PW the
distance between the anterior superior iliac spines and PD the distance between the
midpoints of the anterior and posterior spines. We use it because, of the published
predictive methods, it was the most accurate against imaging in adults and children
(Harrington et al. 2007, J Biomech 40:595–602; Sangeux et al. 2014, Gait Posture
40:20–25), it needs only the four pelvic markers that the protocol has, and it does
not depend on a leg length measured by hand.
"""

from __future__ import annotations

import numpy as np

from musclecontrib.errors import ModelError


def unit(x: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis; zero-length vectors give NaN."""
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 0, x / np.where(norm > 0, norm, 1.0), np.nan)


def pelvis_axes(
    asis_right: np.ndarray, asis_left: np.ndarray, psis_right: np.ndarray, psis_left: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ISB pelvis frame from the four iliac spines.

    Returns
    -------
    origin, x, y, z
        Origin at mid-ASIS; Z from left to right ASIS; X anterior, in the plane of the
        spines, perpendicular to Z; Y = Z × X (superior). Each ``(n_frames, 3)``.
    """
    mid_asis = 0.5 * (asis_right + asis_left)
    mid_psis = 0.5 * (psis_right + psis_left)
    z = unit(asis_right - asis_left)
    forward = mid_asis - mid_psis
    x = unit(forward - np.sum(forward * z, axis=-1, keepdims=True) * z)
    y = np.cross(z, x)
    return mid_asis, x, y, z


def hip_joint_centre_harrington(
    asis_right: np.ndarray,
    asis_left: np.ndarray,
    psis_right: np.ndarray,
    psis_left: np.ndarray,
    side: str = "right",
) -> np.ndarray:
    """Hip joint centre of one side by Harrington et al. (2007), lab frame, m.

    Parameters
    ----------
    asis_right, asis_left, psis_right, psis_left
        Iliac spine markers, ``(n_frames, 3)``, m.
    side
        ``"right"`` or ``"left"``.

    Returns
    -------
    numpy.ndarray
        ``(n_frames, 3)``, m. Pelvic width and depth are taken per frame; callers that
        want constant offsets pass trial means or a static trial.
    """
    origin, x, y, z = pelvis_axes(asis_right, asis_left, psis_right, psis_left)
    width_mm = 1000.0 * np.linalg.norm(asis_right - asis_left, axis=-1)
    depth_mm = 1000.0 * np.linalg.norm(0.5 * (asis_right + asis_left) - 0.5 * (psis_right + psis_left), axis=-1)
    if np.any((width_mm < 100) | (width_mm > 500)):
        bad = np.flatnonzero((width_mm < 100) | (width_mm > 500))
        raise ModelError(
            f"pelvic width (ASIS distance) of {width_mm[bad[0]]:.0f} mm at frame {bad[0]} is "
            "implausible: check the iliac spine labels and the units"
        )
    sign = 1.0 if side == "right" else -1.0
    offset_x = (-0.24 * depth_mm - 9.9) / 1000.0
    offset_y = (-0.30 * width_mm - 10.9) / 1000.0
    offset_z = sign * (0.33 * width_mm + 7.3) / 1000.0
    centre: np.ndarray = origin + offset_x[:, None] * x + offset_y[:, None] * y + offset_z[:, None] * z
    return centre


def natural_q(u: np.ndarray, rp: np.ndarray, rd: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Stack natural coordinates ``[u; rP; rD; w]`` into ``(n_frames, 12)``."""
    return np.concatenate([u, rp, rd, w], axis=-1)


def thigh_q(hip: np.ndarray, lateral_epicondyle: np.ndarray, medial_epicondyle: np.ndarray) -> np.ndarray:
    """Thigh natural coordinates from markers (METHOD.md §2).

    rP = hip centre, rD = mid-epicondyles, w = medial → lateral epicondyle,
    u = normal to the plane (rP, epicondyles), anterior (u = v × w / |v × w|).
    """
    knee = 0.5 * (lateral_epicondyle + medial_epicondyle)
    w = unit(lateral_epicondyle - medial_epicondyle)
    u = unit(np.cross(hip - knee, w))
    return natural_q(u, hip, knee, w)


def shank_q(knee: np.ndarray, lateral_malleolus: np.ndarray, medial_malleolus: np.ndarray) -> np.ndarray:
    """Shank natural coordinates: rP = knee centre, rD = mid-malleoli, w = medial → lateral malleolus."""
    ankle = 0.5 * (lateral_malleolus + medial_malleolus)
    w = unit(lateral_malleolus - medial_malleolus)
    u = unit(np.cross(knee - ankle, w))
    return natural_q(u, knee, ankle, w)


def foot_q(
    ankle: np.ndarray, calcaneus: np.ndarray, first_metatarsal: np.ndarray, fifth_metatarsal: np.ndarray
) -> np.ndarray:
    """Foot natural coordinates: rP = ankle centre, rD = mid 1st/5th metatarsal heads,
    u = calcaneus → rD (along the sole), w = 1st → 5th metatarsal head."""
    toe = 0.5 * (first_metatarsal + fifth_metatarsal)
    u = unit(toe - calcaneus)
    w = unit(fifth_metatarsal - first_metatarsal)
    return natural_q(u, ankle, toe, w)


def pelvis_q(
    asis_right: np.ndarray,
    asis_left: np.ndarray,
    psis_right: np.ndarray,
    psis_left: np.ndarray,
    hip_right: np.ndarray,
    hip_left: np.ndarray,
) -> np.ndarray:
    """Pelvis natural coordinates (prescribed segment).

    rP = mid-ASIS, rD = midpoint of the two hip centres, w = left → right ASIS,
    u = the ISB X axis (anterior, in the plane of the spines, ⟂ w). This follows the
    authors' toolbox: their pelvis u is the ISB X axis (checked on gait2.mat, where it
    agrees with ours to 1e-4) and their rD lies between the hip centres. Their rP sits
    between mid-ASIS and mid-PSIS; ours is mid-ASIS. The pelvis is prescribed, so this
    only changes the basis in which hip centre and muscle origins are expressed.
    """
    origin, x, _, z = pelvis_axes(asis_right, asis_left, psis_right, psis_left)
    return natural_q(x, origin, 0.5 * (hip_right + hip_left), z)
