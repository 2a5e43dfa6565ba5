"""Joint centres of the Plug-in-Gait / Conventional Gait Model (CGM 1.0) lower body.

Lab frame, metres; every function is vectorised over frames (points ``(n_frames, 3)``).
Implemented from the published descriptions, not from any program's code:

- Davis RB, Õunpuu S, Tyburski D, Gage JR (1991) A gait analysis data collection and
  reduction technique. Hum Mov Sci 10:575–587 (hip centre from leg length and the
  ASIS distance; the angles θ = 28.4°, β = 18°);
- Vicon Motion Systems, *Plug-in Gait Reference Guide* (Plug-in Gait model details:
  the ``AsisTrocanterDistance`` regression 0.1288·LL − 48.56 mm, ``C`` = 0.115·LL −
  15.3 mm with the mean leg length, the marker radius in the offsets, the chord
  function for the knee and ankle with ``KneeWidth/2`` and ``AnkleWidth/2`` plus the
  marker radius);
- Baker R (2013) *Measuring Walking: A Handbook of Clinical Gait Analysis*, Mac Keith
  Press, ch. 4–5, and the pyCGM documentation (Kainz H et al. 2017 / pyCGM 2) for the
  same rules written out.

The chord function places a joint centre J from a wand (or shank) marker a, the
proximal joint centre b and the lateral joint marker c: J lies in the plane (a, b, c),
at distance δ from c (δ = half the joint width + the marker radius), with ∠bJc = 90°
and on the side of the line b–c away from the wand. Solving the right triangle:
J = c + δ·(cos θ·e1 − sin θ·e2), cos θ = δ/|b − c|, e1 = (b − c)/|b − c|, e2 the unit
component of a − c perpendicular to e1.

Not implemented (they are zero in the files we have and rarely used): the tibial
torsion and the thigh/shank rotation offsets of PROCESSING, and the static foot
offsets (``StaticPlantFlex``/``StaticRotOff``); the natural coordinates of the foot do
not need them (METHOD.md §2 builds the foot from the heel and forefoot markers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.landmarks import pelvis_axes, unit
from musclecontrib.protocol import SubjectMeasurements

#: Davis et al. (1991) angles of the hip-centre vector in the pelvis frame, rad
#: (28.4° and 18°, as the Plug-in-Gait guide gives them).
DAVIS_THETA_RAD = 0.5
DAVIS_BETA_RAD = 0.314


def asis_trochanter_distance_m(leg_length_m: float) -> float:
    """Plug-in-Gait regression of the ASIS–greater trochanter distance, m:
    0.1288·LL − 48.56 mm (LL in mm)."""
    return (0.1288 * 1000.0 * leg_length_m - 48.56) / 1000.0


def davis_hip_offsets_m(
    mean_leg_length_m: float, inter_asis_m: float, asis_trochanter_m: float, marker_radius_m: float, side: str
) -> NDArray[np.float64]:
    """Hip centre of one side in the ISB pelvis frame (X anterior, Y superior, Z right;
    origin mid-ASIS), m, by Davis et al. (1991) as Plug-in-Gait applies it.

    In Plug-in-Gait's pelvis frame (X anterior, Y left, Z up), with C = 0.115·LL̄ −
    15.3 mm (LL̄ the mean leg length), a the half ASIS distance, AT the ASIS–trochanter
    distance and r the marker radius:
    X = C cos θ sin β − (AT + r) cos β, Y = ∓(C sin θ − a) (− right, + left),
    Z = −(AT + r) sin β − C cos θ cos β.
    """
    c = 0.115 * 1000.0 * mean_leg_length_m - 15.3
    half = 500.0 * inter_asis_m
    at = 1000.0 * (asis_trochanter_m + marker_radius_m)
    x = c * np.cos(DAVIS_THETA_RAD) * np.sin(DAVIS_BETA_RAD) - at * np.cos(DAVIS_BETA_RAD)
    lateral = half - c * np.sin(DAVIS_THETA_RAD)  # towards the side's own ASIS
    z_up = -at * np.sin(DAVIS_BETA_RAD) - c * np.cos(DAVIS_THETA_RAD) * np.cos(DAVIS_BETA_RAD)
    sign = 1.0 if side == "right" else -1.0
    return np.array([x, z_up, sign * lateral]) / 1000.0


def davis_hip_centres(
    asis_right: NDArray[np.float64],
    asis_left: NDArray[np.float64],
    psis_right: NDArray[np.float64],
    psis_left: NDArray[np.float64],
    measurements: SubjectMeasurements,
    inter_asis_m: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Right and left hip centres, lab frame, ``(n_frames, 3)`` each, m.

    ``inter_asis_m`` is the measured ASIS distance or, when not measured, the mean
    distance of the ASIS markers over the reference (static) trial. A sacrum marker is
    passed as both PSIS (only their midpoint is used).
    """
    legs = measurements.leg_length_m
    if not {"right", "left"} <= set(legs):
        raise ModelError("the Davis hip centre needs both leg lengths (their mean)")
    mean_leg = 0.5 * (legs["right"] + legs["left"])
    radius = 0.5 * measurements.marker_diameter_m
    origin, x, y, z = pelvis_axes(asis_right, asis_left, psis_right, psis_left)
    out = []
    for side in ("right", "left"):
        measured = measurements.asis_trochanter_m.get(side)
        at = measured if measured is not None and measured > 0 else asis_trochanter_distance_m(legs[side])
        o = davis_hip_offsets_m(mean_leg, inter_asis_m, at, radius, side)
        out.append(origin + o[0] * x + o[1] * y + o[2] * z)
    return out[0], out[1]


def chord_joint_centre(
    wand: NDArray[np.float64], proximal_centre: NDArray[np.float64], lateral_marker: NDArray[np.float64], delta_m: float
) -> NDArray[np.float64]:
    """Plug-in-Gait chord function: the joint centre from three points, lab frame, m.

    Parameters
    ----------
    wand
        The segment's wand marker (THI for the knee, TIB for the ankle), ``(n, 3)``.
    proximal_centre
        The proximal joint centre (hip for the knee, knee for the ankle), ``(n, 3)``.
    lateral_marker
        The lateral joint marker (KNE, ANK), ``(n, 3)``.
    delta_m
        Distance of the centre from the lateral marker: half the joint width plus the
        marker radius, m.

    Returns
    -------
    ndarray
        ``(n, 3)``: in the plane of the three points, ``delta_m`` from the lateral
        marker, with a right angle at the centre between the proximal centre and the
        marker (module docstring). NaN where the three points are collinear or the
        proximal centre is nearer than ``delta_m``.
    """
    along = proximal_centre - lateral_marker
    length = np.linalg.norm(along, axis=-1, keepdims=True)
    e1 = unit(along)
    towards_wand = wand - lateral_marker
    e2 = unit(towards_wand - np.sum(towards_wand * e1, axis=-1, keepdims=True) * e1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_t = delta_m / length
        sin_t = np.sqrt(np.where(cos_t <= 1.0, 1.0 - cos_t**2, np.nan))
    centre: NDArray[np.float64] = lateral_marker + delta_m * (cos_t * e1 - sin_t * e2)
    return centre


def virtual_pair(
    centre: NDArray[np.float64], lateral_marker: NDArray[np.float64], width_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lateral and medial virtual landmarks at ± half the joint width from the joint
    centre along the joint axis (centre → lateral marker): the epicondyles from the
    knee width, the malleoli from the ankle width. ``(n, 3)`` each, m."""
    axis = unit(lateral_marker - centre)
    return centre + 0.5 * width_m * axis, centre - 0.5 * width_m * axis


@dataclass(frozen=True, eq=False)
class PigLandmarks:
    """Joint centres and virtual landmarks of one right (or mirrored) limb, lab frame, m.

    Every array is ``(n_frames, 3)``.
    """

    hip_right: NDArray[np.float64]
    hip_left: NDArray[np.float64]
    knee: NDArray[np.float64]
    ankle: NDArray[np.float64]
    lateral_epicondyle: NDArray[np.float64]
    medial_epicondyle: NDArray[np.float64]
    lateral_malleolus: NDArray[np.float64]
    medial_malleolus: NDArray[np.float64]


def pig_landmarks(
    pelvis: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    thigh_wand: NDArray[np.float64],
    knee_marker: NDArray[np.float64],
    tibia_wand: NDArray[np.float64],
    ankle_marker: NDArray[np.float64],
    measurements: SubjectMeasurements,
    inter_asis_m: float,
    hips: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> PigLandmarks:
    """The Plug-in-Gait lower-body joint centres of the right limb and its virtual
    epicondyles and malleoli (module docstring for the rules and references).

    Parameters
    ----------
    pelvis
        ASIS right, ASIS left, PSIS right, PSIS left (or the sacrum twice), ``(n, 3)``.
    thigh_wand, knee_marker, tibia_wand, ankle_marker
        RTHI, RKNE, RTIB, RANK, ``(n, 3)``.
    measurements
        The subject's measurements (right = the analysed limb).
    inter_asis_m
        ASIS distance used by the hip rule, m.
    hips
        Right and left hip centres from another rule (``--hip-centre harrington``);
        None: Davis et al. (1991), the Plug-in-Gait rule.
    """
    for name, table in (("knee width", measurements.knee_width_m), ("ankle width", measurements.ankle_width_m)):
        if "right" not in table:
            raise ModelError(f"Plug-in-Gait needs the {name} of the analysed limb")
    hip_r, hip_l = hips if hips is not None else davis_hip_centres(*pelvis, measurements, inter_asis_m)
    radius = 0.5 * measurements.marker_diameter_m
    knee_width = measurements.knee_width_m["right"]
    ankle_width = measurements.ankle_width_m["right"]
    knee = chord_joint_centre(thigh_wand, hip_r, knee_marker, 0.5 * knee_width + radius)
    ankle = chord_joint_centre(tibia_wand, knee, ankle_marker, 0.5 * ankle_width + radius)
    lat_epi, med_epi = virtual_pair(knee, knee_marker, knee_width)
    lat_mal, med_mal = virtual_pair(ankle, ankle_marker, ankle_width)
    return PigLandmarks(hip_r, hip_l, knee, ankle, lat_epi, med_epi, lat_mal, med_mal)


def foot_lateral_direction(u: NDArray[np.float64], ankle_axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """Foot w for a heel–toe foot: the ankle flexion axis (medial → lateral malleolus)
    made perpendicular to the foot's u, as Plug-in-Gait takes the foot's flexion axis
    from the tibia's ankle axis. ``(n, 3)`` unit vectors."""
    return unit(ankle_axis - np.sum(ankle_axis * u, axis=-1, keepdims=True) * u)
