"""Joint angles for the user: hip, knee and ankle (ISB / Grood & Suntay).

The joint coordinate systems of Grood & Suntay (1983), as recommended by the ISB (Wu
et al. 2002): the first axis is the proximal segment's Z (mediolateral), the third the
distal segment's Y (longitudinal), the second floats perpendicular to both. This is the
Z–X–Y Cardan sequence of the rotation of the distal segment relative to the proximal
one. Right-limb signs (a left limb is mirrored into a right one beforehand):

- hip: flexion +, adduction +, internal rotation +;
- knee: flexion + (the negative of the rotation about the femur's Z), adduction +,
  internal rotation +;
- ankle: dorsiflexion +, inversion +, internal rotation +.

The knee's translations follow Grood & Suntay: the vector from the femur's origin
(mid-epicondyles, rD of the thigh) to the tibia's origin (rP of the shank),
decomposed on the three (non-orthogonal) joint axes; the component on the floating
axis is the anterior (+) / posterior drawer.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: Names of the three angles of each joint, in the order of the arrays returned.
ANGLE_NAMES: dict[str, tuple[str, str, str]] = {
    "hip": ("flexion", "adduction", "internal_rotation"),
    "knee": ("flexion", "adduction", "internal_rotation"),
    "ankle": ("dorsiflexion", "inversion", "internal_rotation"),
}

_FLEXION_SIGN = {"hip": 1.0, "knee": -1.0, "ankle": 1.0}


def cardan_zxy(rotation: np.ndarray) -> NDArray[np.float64]:
    """Angles (a, b, c) of ``R = Rz(a)·Rx(b)·Ry(c)``, radians.

    Parameters
    ----------
    rotation
        ``(..., 3, 3)`` rotation matrices.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)``: a about Z, b about the floating X, c about Y; b in [−π/2, π/2].
    """
    r = np.asarray(rotation, dtype=float)
    b = np.arcsin(np.clip(r[..., 2, 1], -1.0, 1.0))
    a = np.arctan2(-r[..., 0, 1], r[..., 1, 1])
    c = np.arctan2(-r[..., 2, 0], r[..., 2, 2])
    angles: NDArray[np.float64] = np.stack([a, b, c], axis=-1)
    return angles


def joint_angles_deg(proximal: np.ndarray, distal: np.ndarray, joint: str) -> NDArray[np.float64]:
    """Joint angles of one joint, degrees.

    Parameters
    ----------
    proximal, distal
        Orientation of the proximal and distal segment coordinate systems in the lab,
        ``(n_frames, 3, 3)``, columns X, Y, Z (ISB: anterior, proximal, lateral-right).
    joint
        ``"hip"``, ``"knee"`` or ``"ankle"``: selects the sign of the first angle.

    Returns
    -------
    numpy.ndarray
        ``(n_frames, 3)`` in the order of :data:`ANGLE_NAMES` [joint], degrees.
    """
    relative = np.swapaxes(proximal, -1, -2) @ distal
    angles: NDArray[np.float64] = np.degrees(cardan_zxy(relative))
    angles[..., 0] *= _FLEXION_SIGN[joint]
    return angles


def grood_suntay_translation_m(
    femur: np.ndarray, tibia: np.ndarray, femur_origin: np.ndarray, tibia_origin: np.ndarray
) -> NDArray[np.float64]:
    """Knee translations on the joint coordinate system axes, m.

    Parameters
    ----------
    femur, tibia
        Orientations ``(n_frames, 3, 3)`` (columns X, Y, Z).
    femur_origin, tibia_origin
        Origins ``(n_frames, 3)`` (thigh rD and shank rP), lab frame, m.

    Returns
    -------
    numpy.ndarray
        ``(n_frames, 3)``: mediolateral shift along the femur's Z, anterior drawer along
        the floating axis, distraction along the tibia's Y.
    """
    e1 = femur[..., :, 2]
    e3 = tibia[..., :, 1]
    e2 = np.cross(e3, e1)
    e2 /= np.linalg.norm(e2, axis=-1, keepdims=True)
    axes = np.stack([e1, e2, e3], axis=-1)
    displacement = tibia_origin - femur_origin
    translation: NDArray[np.float64] = np.linalg.solve(axes, displacement[..., None])[..., 0]
    return translation
