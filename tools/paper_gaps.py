"""Measurements behind docs/paper_gaps.md: the patellar tendon and the ankle on gait2.mat.

Run from the repository root (reads ../shared/data):

    PYTHONPATH=src python tools/paper_gaps.py [--tendon-experiment]
    PYTHONPATH=src python tools/paper_gaps.py --in-vivo OUT_DIR [OUT_DIR ...]

Prints, for the paper's participant (the authors' gait2.mat, TLEM 2.0 registered):

1. the patellar tendon's knee moment arm and the quadriceps' over 0–60° of knee flexion,
   the tendon's geometry at extension (tibial insertion, patellar apex, the knee's
   instantaneous axis) in the shank SCS, beside TLEM 2.0's patellar ligament registered
   on the same subject, and the arm with TLEM's tibial insertion in place of METHOD.md's;
2. where the ankle mechanism's sphere centre sits against TLEM 2.0's talocrural centre
   (shank SCS, from the mid-malleoli) for each ``--ankle-points`` choice, and the ankle
   moment arms of the main plantar- and dorsiflexors at the neutral pose.

Nothing here changes a model constant: the replaced tendon insertion is a measurement.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from musclecontrib.io import read_trial
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.joints import LowerLimbModel
from musclecontrib.model.muscles import (
    constrained_motion,
    model_angles,
    moment_arms,
    muscle_paths,
    patellar_tendon_moment_arm,
    pose_at_angles,
)
from musclecontrib.model.registration import register_geometry
from musclecontrib.model.segments import segment_slice
from musclecontrib.pipeline import KinematicsSettings, run_kinematics

GAIT2 = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "moissenet_example" / "gait2.mat"
FLEXION_DEG = (0.0, 10.0, 20.0, 30.0, 45.0, 60.0)


def _mm(x: np.ndarray) -> str:
    return "(" + ", ".join(f"{1e3 * v:+.1f}" for v in np.ravel(x)) + ")"


def _scs_axes(q_seg: np.ndarray, geom) -> tuple[np.ndarray, np.ndarray]:
    """Origin rP and orthonormal axes (columns X, Y, Z) of one segment block."""
    from musclecontrib.model.segments import scs_axes

    return q_seg[3:6], scs_axes(q_seg[None], geom)[0]


def _in_shank(point: np.ndarray, q: np.ndarray, model: LowerLimbModel) -> np.ndarray:
    origin, axes = _scs_axes(q[segment_slice("shank")], model.segments["shank"])
    return axes.T @ (point - origin)


def _knee_axis_in_shank(model: LowerLimbModel, q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Instantaneous (helical) axis of the shank relative to the thigh: a point nearest the
    knee centre and the direction, shank SCS from rP (the knee centre), m."""
    knee = model_angles(model).index("knee_flexion")
    dq = constrained_motion(model, q[None], p[None])[0][:, knee]
    thigh, dthigh = q[segment_slice("thigh")], dq[segment_slice("thigh")]
    shank, dshank = q[segment_slice("shank")], dq[segment_slice("shank")]

    def kinematics(seg: np.ndarray, dseg: np.ndarray, geom) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from musclecontrib.model.segments import scs_axes

        axes = scs_axes(seg[None], geom)[0]
        eps = 1e-7
        axes2 = scs_axes((seg + eps * dseg)[None], geom)[0]
        omega_mat = (axes2 - axes) / eps @ axes.T
        omega = np.array([omega_mat[2, 1], omega_mat[0, 2], omega_mat[1, 0]])
        return seg[3:6], dseg[3:6], omega

    r_t, v_t, w_t = kinematics(thigh, dthigh, model.segments["thigh"])
    r_s, v_s, w_s = kinematics(shank, dshank, model.segments["shank"])
    w = w_s - w_t
    # velocity of the shank's rP relative to the thigh frame
    v_rel = v_s - (v_t + np.cross(w_t, r_s - r_t))
    point = r_s + np.cross(w, v_rel) / (w @ w)
    _, axes = _scs_axes(shank, model.segments["shank"])
    return axes.T @ (point - r_s), axes.T @ (w / np.linalg.norm(w))


def _patella_flexion_deg(model: LowerLimbModel, q: np.ndarray) -> np.ndarray:
    """Patella rotation about the thigh's Z axis relative to the thigh, per pose, degrees."""
    from musclecontrib.model.segments import scs_axes

    rt = scs_axes(q[:, segment_slice("thigh")], model.segments["thigh"])
    rp = scs_axes(q[:, segment_slice("patella")], model.segments["patella"])
    rel = np.swapaxes(rt, 1, 2) @ rp
    return np.degrees(np.arctan2(rel[:, 1, 0], rel[:, 0, 0]))


def patellar_tendon() -> None:
    walk = read_trial(GAIT2)
    kin = run_kinematics(walk)
    subject, model = kin.subject, kin.subject.model
    tlem = load_geometry("tlem2")
    reg = register_geometry(subject, tlem)
    paths = muscle_paths(subject, tlem, registration=reg)
    angles = np.radians(np.asarray(FLEXION_DEG))
    q, p = pose_at_angles(model, {"knee_flexion": angles})
    tendon = -patellar_tendon_moment_arm(model, q, p)
    arms = moment_arms(q, p, paths)
    per_muscle = arms.per_muscle()
    print("1. Patellar tendon (gait2.mat, TLEM 2.0)")
    print("   knee flexion (deg)        " + "  ".join(f"{a:5.0f}" for a in FLEXION_DEG))
    print("   tendon extensor arm (mm)  " + "  ".join(f"{1e3 * a:5.1f}" for a in tendon))
    quad = ("rectus_femoris", "vastus_medialis", "vastus_intermedius", "vastus_lateralis")
    knee = arms.angle_index("knee_flexion")
    for m in quad:
        k = arms.muscle_names.index(m)
        print(f"   {m + ' arm (mm)':<26} " + "  ".join(f"{-1e3 * a:5.1f}" for a in per_muscle[:, knee, k]))
    flex = _patella_flexion_deg(model, q)
    print(
        "   patella flexion (deg)     "
        + "  ".join(f"{a - flex[0]:5.1f}" for a in flex)
        + "   (change from extension, about the thigh's Z; negative = flexing)"
    )
    # the patella: hinge point to apex, METHOD.md against TLEM 2.0 (source, unscaled)
    pf = np.asarray(tlem.segments["patella"].joint_centres["patellofemoral"])
    lig0 = next(lg for lg in tlem.ligaments if lg.ligament == "patellar_ligament")
    apex_src = next(np.asarray(pt.xyz) for pt in lig0.points if pt.segment == "patella")
    hinge = np.asarray(model.parameters.patella_hinge)
    ours = np.array([0.0, -model.segments["patella"].length_m, 0.0]) - hinge
    print(
        f"   patella hinge → apex (mm): METHOD.md {_mm(ours)} |{1e3 * np.linalg.norm(ours):.1f}|; "
        f"TLEM 2.0 {_mm(apex_src - pf)} |{1e3 * np.linalg.norm(apex_src - pf):.1f}| "
        f"(registered scale {reg.bones['patella'].scale:.3f})"
    )
    # geometry at extension, shank SCS from the knee centre (rP)
    q0 = q[0]
    prm = model.parameters
    apex = q0[segment_slice("patella")][6:9]
    print("   at extension, shank SCS from the knee centre (mm; X anterior, Y proximal, Z lateral):")
    print(f"     tibial insertion (METHOD.md §3)      {_mm(np.asarray(prm.tibia_tendon))}")
    bone = reg.bones["tibia"]
    lig = next(lg for lg in tlem.ligaments if lg.ligament == "patellar_ligament")
    tib_pt = next(np.asarray(pt.xyz) for pt in lig.points if pt.segment == "tibia")
    tlem_tib = bone.to_scs(bone.untwisted(tib_pt))
    tuberosity = bone.to_scs(bone.untwisted(np.asarray(tlem.segments["tibia"].landmarks["tibial_tuberosity"])))
    print(f"     TLEM 2.0 patellar-ligament insertion {_mm(tlem_tib)}  (tibial tuberosity landmark {_mm(tuberosity)})")
    print(f"     patellar apex (rD_patella, model)    {_mm(_in_shank(apex, q0, model))}")
    for k, angle in enumerate(FLEXION_DEG):
        if angle in (0.0, 10.0, 30.0):
            axis_pt, axis_dir = _knee_axis_in_shank(model, q[k], p[k])
            print(
                f"     knee instantaneous screw axis at {angle:.0f}°: point {_mm(axis_pt)} mm, "
                f"direction {np.round(axis_dir, 3)} (shank SCS)"
            )
    r_tib = np.asarray(prm.tibia_tendon)
    apex_s = _in_shank(apex, q0, model)
    e = (r_tib - apex_s) / np.linalg.norm(r_tib - apex_s)
    print(
        f"     tendon line direction (apex → tibia) {np.round(e, 3)}; angle to the shank's −Y "
        f"{np.degrees(np.arccos(-e[1])):.1f}°"
    )
    # the arm with TLEM's tibial insertion (tendon length kept at its value at extension)
    trial_params = replace(
        prm,
        tibia_tendon=tuple(float(v) for v in tlem_tib),
        patellar_tendon_length_m=float(np.linalg.norm(tlem_tib - apex_s)),
    )
    alt = LowerLimbModel.build(
        model.segments,
        model.hip_centre_n,
        {m.segment: [] for m in model.markers},
        ankle=model.ankle,
        parameters=trial_params,
        alignment=model.alignment,
    )
    qa, pa = pose_at_angles(alt, {"knee_flexion": angles})
    alt_arm = -patellar_tendon_moment_arm(alt, qa, pa)
    print(f"   with TLEM 2.0's tibial insertion (length {1e3 * trial_params.patellar_tendon_length_m:.1f} mm):")
    print("   tendon extensor arm (mm)  " + "  ".join(f"{1e3 * a:5.1f}" for a in alt_arm))
    flex_alt = _patella_flexion_deg(alt, qa)
    print("   patella flexion (deg)     " + "  ".join(f"{a - flex_alt[0]:5.1f}" for a in flex_alt))


def _ligament_moments(model: LowerLimbModel, kin) -> None:
    """Moment of 1 kN of TiCaL / CaFiL tension on the foot about the sphere centre, shank SCS,
    N·m, mean over 35–50 % of the first cycle (late stance), from the solved kinematics."""
    from musclecontrib.model.segments import interpolation_matrix, n_from_scs, scs_axes

    prm = model.parameters
    t = np.asarray(prm.ankle_points_offset_m)
    foot_rot = model.alignment["ankle"].T
    cyc = kin.cycles[0]
    n = cyc.end_frame - cyc.start_frame
    frames = np.arange(cyc.start_frame + int(0.35 * n), cyc.start_frame + int(0.50 * n) + 1)
    q = kin.result.q[frames]

    def lab(segment: str, s: np.ndarray, origin: str) -> np.ndarray:
        nn = n_from_scs(model.segments[segment], s, origin)
        return np.einsum("ij,nj->ni", interpolation_matrix(nn), q[:, segment_slice(segment)])

    centre = lab("foot", foot_rot @ (np.asarray(prm.foot_sphere_centre) + t), "proximal")
    axes = scs_axes(q[:, segment_slice("shank")], model.segments["shank"])
    out = []
    for name, fp, sp in (("TiCaL", prm.foot_tical, prm.shank_tical), ("CaFiL", prm.foot_cafil, prm.shank_cafil)):
        rf = lab("foot", foot_rot @ (np.asarray(fp) + t), "proximal")
        rs = lab("shank", np.asarray(sp) + t, "distal")
        e = (rs - rf) / np.linalg.norm(rs - rf, axis=1, keepdims=True)  # pull on the foot
        moment = np.cross(rf - centre, 1000.0 * e)
        local = np.einsum("nji,nj->ni", axes, moment).mean(axis=0)
        out.append(f"{name} ({local[0]:+.1f}, {local[1]:+.1f}, {local[2]:+.1f})")
    print(
        "     1 kN of ligament tension on the foot about the sphere centre, shank SCS (N·m, "
        "mean 35–50 % of the cycle): " + "; ".join(out)
    )


def ankle() -> None:
    walk = read_trial(GAIT2)
    tlem = load_geometry("tlem2")
    print("2. Ankle mechanism against TLEM 2.0's talocrural centre (gait2.mat)")
    for choice in ("method", "authors_offset", "tlem_talocrural"):
        kin = run_kinematics(walk, settings=KinematicsSettings(ankle_points=choice))
        subject, model = kin.subject, kin.subject.model
        reg = register_geometry(subject, tlem)
        bone = reg.bones["tibia"]
        talocrural = bone.to_scs(bone.untwisted(np.asarray(tlem.segments["tibia"].joint_centres["talocrural"])))
        g = model.segments["shank"]
        rd = -np.asarray(g.B)[:, 1]  # SCS of rD_shank from rP (n = (0, −1, 0))
        centre = np.asarray(model.parameters.shank_sphere_centre) + np.asarray(model.parameters.ankle_points_offset_m)
        tc = talocrural - rd
        print(
            f"   {choice:<15} sphere centre {_mm(centre)} mm from the mid-malleoli; TLEM talocrural "
            f"{_mm(tc)}; centre − talocrural {_mm(centre - tc)} (|d| {1e3 * np.linalg.norm(centre - tc):.1f} mm)"
        )
        _ligament_moments(model, kin)
        paths = muscle_paths(subject, tlem, registration=reg)
        q0, p0 = pose_at_angles(model, {"ankle_dorsiflexion": np.radians([-15.0, 0.0, 15.0])})
        arms = moment_arms(q0, p0, paths)
        per_muscle = arms.per_muscle()
        ank = arms.angle_index("ankle_dorsiflexion")
        for m in (
            "soleus",
            "gastrocnemius_medialis",
            "tibialis_anterior",
            "extensor_digitorum_longus",
            "peroneus_longus",
        ):
            if m in arms.muscle_names:
                k = arms.muscle_names.index(m)
                print(
                    f"     {m:<27} dorsiflexion arm at −15/0/+15° (mm): "
                    + " / ".join(f"{1e3 * a:+.1f}" for a in per_muscle[:, ank, k])
                )


def in_vivo(folders: list[str]) -> None:
    """RMSE (BW) of the mean-cycle medial, lateral and total tibiofemoral contact against
    the force measured in vivo, per ``analyse`` output folder, and mean ± SD over them.

    Reads ``results.nc`` (``joint_force_mean_bw`` and ``measured_force_mean_bw``, the
    latter written for trials that carry in-vivo knee forces, e.g. the Grand Challenge).
    """
    import xarray as xr

    rows = []
    for folder in folders:
        with xr.open_dataset(Path(folder) / "results.nc") as ds:
            if "measured_force_mean_bw" not in ds:
                print(f"   {folder}: no measured force")
                continue
            est = ds["joint_force_mean_bw"].sel(force=["tibiofemoral_medial", "tibiofemoral_lateral"]).values
            meas = ds["measured_force_mean_bw"].sel(measured=["tibiofemoral_medial", "tibiofemoral_lateral"]).values
            err = np.column_stack([est - meas, est.sum(axis=1) - meas.sum(axis=1)])
            rmse = np.sqrt(np.nanmean(err**2, axis=0))
            peaks = ds["joint_force_mean_bw"].sel(force=["ankle_contact_medial_lateral", "tical", "cafil"]).values
            rows.append(np.concatenate([rmse, np.nanmax(np.abs(peaks), axis=0)]))
            print(
                f"   {Path(folder).name:<24} RMSE medial {rmse[0]:.2f}, lateral {rmse[1]:.2f}, total {rmse[2]:.2f} BW; "
                f"|ankle M-L| {rows[-1][3]:.2f}, TiCaL {rows[-1][4]:.2f}, CaFiL {rows[-1][5]:.2f} BW"
            )
    if rows:
        a = np.asarray(rows)
        mean, sd = a.mean(axis=0), a.std(axis=0, ddof=1) if len(a) > 1 else np.zeros(a.shape[1])
        print(
            f"   mean ± SD over {len(a)}: RMSE medial {mean[0]:.2f} ± {sd[0]:.2f}, lateral {mean[1]:.2f} ± "
            f"{sd[1]:.2f}, total {mean[2]:.2f} ± {sd[2]:.2f} BW; |ankle M-L| {mean[3]:.2f} ± {sd[3]:.2f}, "
            f"TiCaL {mean[4]:.2f} ± {sd[4]:.2f}, CaFiL {mean[5]:.2f} ± {sd[5]:.2f} BW"
        )


def tendon_experiment() -> None:
    """The static optimisation with the tendon's tibial point at TLEM 2.0's registered
    patellar-ligament insertion (length: its distance to the apex at the neutral pose).

    An experiment, not a package option: it replaces the joint constants through the
    (private) hook that builds them, ``musclecontrib.model.subject._joint_parameters``.
    """
    import musclecontrib.model.subject as subject_module
    from musclecontrib.pipeline import AnalysisSettings, run_static_optimisation
    from musclecontrib.results import static_dataset, summary

    walk = read_trial(GAIT2)
    kin = run_kinematics(walk)
    model, tlem = kin.subject.model, load_geometry("tlem2")
    bone = register_geometry(kin.subject, tlem).bones["tibia"]
    lig = next(lg for lg in tlem.ligaments if lg.ligament == "patellar_ligament")
    tib = bone.to_scs(bone.untwisted(next(np.asarray(pt.xyz) for pt in lig.points if pt.segment == "tibia")))
    q, _ = pose_at_angles(model, {})
    apex = _in_shank(q[0, segment_slice("patella")][6:9], q[0], model)
    length = float(np.linalg.norm(tib - apex))
    original = subject_module._joint_parameters
    subject_module._joint_parameters = lambda choice, segments, base=None: replace(  # type: ignore[assignment]
        original(choice, segments, base), tibia_tendon=tuple(float(v) for v in tib), patellar_tendon_length_m=length
    )
    try:
        settings = AnalysisSettings()
        dyn = run_static_optimisation(run_kinematics(walk, settings=settings.kinematics), settings)
        data = summary(dyn, static_dataset(dyn, settings), settings)
    finally:
        subject_module._joint_parameters = original
    print(f"3. Experiment: tendon tibial point at TLEM 2.0's insertion {_mm(tib)} mm, length {1e3 * length:.1f} mm")
    print(f"   failed QP frames: {len(data['qp']['failed'])} of {data['qp']['frames']}")
    for key in ("patellar_tendon", "tibiofemoral_total", "hip_contact_superior_inferior"):
        print(f"   {key:<32} {data['peaks_bw'][key]['value']:+.2f} BW")


if __name__ == "__main__":
    import sys

    args = sys.argv[1:]
    if args[:1] == ["--in-vivo"]:
        in_vivo(args[1:])
    else:
        patellar_tendon()
        ankle()
        if "--tendon-experiment" in args:
            tendon_experiment()
