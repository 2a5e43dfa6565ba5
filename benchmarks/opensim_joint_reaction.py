"""Comparison: our hip and knee forces beside OpenSim's JointReaction on StaticOptimization,
for OpenSim's example trial (``opensim_gait2392/``), same frames.

Run on demand (OpenSim is an optional dependency, ``pip install opensim``)::

    python benchmarks/opensim_joint_reaction.py [--data ../shared/data] [--sex male]

* OpenSim: the ``AnalyzeTool`` + ``StaticOptimization`` of ``bench_opensim.py`` (scaled
  gait2392, reserve actuators, inverse kinematics filtered at 6 Hz, t = 0.5-1.5 s), then
  a second ``AnalyzeTool`` with a ``JointReaction`` analysis on the muscle forces it
  found: the reaction of ``hip_r`` and ``knee_r`` on their child bodies, in ground; its
  magnitude per frame over the body weight of the model's mass.
* musclecontrib: ``subject01_walk1.trc`` with ``subject01_walk1_grf.mot`` and ``.xml``,
  the static trial ``subject01_static.trc``, the packaged ``opensim-gait2392`` protocol,
  the model's mass (``--osim``: 72.6 kg), the default settings. The trial has no events
  and its markers stay in place (treadmill-like: the pelvis moves 19 mm in 2.5 s), for
  which the marker event detection refuses to run; the right foot's strikes are
  therefore taken here, in this script only, as the frames where the right foot's
  ground reaction (the ExternalLoads file says which foot) rises above the plate
  threshold (20 N), its foot offs where it falls below it.

Both peaks are taken over the frames both analyses solved: t from our cycle's first
frame (the right strike) to 1.5 s. Ours: the hip contact force's magnitude and the
tibiofemoral contact force (medial + lateral); OpenSim's: the magnitude of the joint's
whole reaction force (its knee carries what our model splits between the tibiofemoral
contacts, the ligaments and the patellofemoral joint).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
G = 9.80665


def opensim_reactions(folder: Path) -> tuple[np.ndarray, dict[str, np.ndarray], float]:
    """Times (s), ``{"hip", "knee"}`` reaction magnitudes (N) and the model mass (kg)."""
    import opensim as osim
    from bench_opensim import T_END, T_START, _analyze_setup

    with tempfile.TemporaryDirectory(prefix="opensim_jr_") as tmp, contextlib.chdir(tmp):
        work = Path(tmp)
        setup = _analyze_setup(osim, folder, work, "so", T_END)
        tool = osim.AnalyzeTool(str(setup), True)
        mass = float(tool.getModel().getTotalMass(tool.getModel().initSystem()))
        if not tool.run():
            raise RuntimeError("OpenSim StaticOptimization failed")
        forces = work / "results" / "so_StaticOptimization_force.sto"
        tool = osim.AnalyzeTool(str(setup), False)  # the same settings, without loading the model
        tool.setName("jr")
        tool.getAnalysisSet().clearAndDestroy()
        jr = osim.JointReaction()
        jr.setName("JointReaction")
        jr.setStartTime(T_START)
        jr.setEndTime(T_END)
        jr.setForcesFileName(str(forces))
        names = osim.ArrayStr()
        for joint in ("hip_r", "knee_r"):
            names.append(joint)
        jr.setJointNames(names)
        on = osim.ArrayStr()
        on.append("child")
        jr.setOnBody(on)
        frame = osim.ArrayStr()
        frame.append("ground")
        jr.setInFrame(frame)
        tool.getAnalysisSet().cloneAndAppend(jr)
        jr_setup = work / "jr_setup.xml"
        tool.printToXML(str(jr_setup))
        tool = osim.AnalyzeTool(str(jr_setup), True)
        if not tool.run():
            raise RuntimeError("OpenSim JointReaction failed")
        found = sorted((work / "results").glob("*JointReaction_ReactionLoads.sto"))
        if not found:
            raise RuntimeError(f"no JointReaction output in {sorted(p.name for p in (work / 'results').iterdir())}")
        table = osim.TimeSeriesTable(str(found[0]))
        times = np.array(table.getIndependentColumn())
        labels = list(table.getColumnLabels())
        out = {}
        for key, joint, body in (("hip", "hip_r", "femur_r"), ("knee", "knee_r", "tibia_r")):
            cols = [labels.index(f"{joint}_on_{body}_in_ground_f{a}") for a in "xyz"]
            f = np.stack([table.getDependentColumnAtIndex(c).to_numpy() for c in cols], axis=1)
            out[key] = np.linalg.norm(f, axis=1)
    return times, out, mass


def ours(folder: Path, sex: str) -> tuple[np.ndarray, dict[str, np.ndarray], float, dict]:
    """Times (s), ``{"hip", "knee"}`` forces (N), the mass (kg) and the summary."""
    import xarray as xr

    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings, KinematicsSettings, analyse
    from musclecontrib.signals import contact_intervals
    from musclecontrib.trial import Event

    walk = read_trial(
        folder / "subject01_walk1.trc",
        external_loads=folder / "subject01_walk1_grf.xml",
        osim=folder / "subject01.osim",
        sex=sex,
    )
    events = []
    for plate in walk.plates:  # this script only: see the module docstring
        for start, end in contact_intervals(plate.loaded(walk.vertical)):
            if start > 0:
                events.append(Event(start / walk.point_rate_hz, plate.foot, "foot_strike"))
            if end < walk.n_frames:
                events.append(Event(end / walk.point_rate_hz, plate.foot, "foot_off"))
    walk = walk.replace(events=tuple(sorted(events, key=lambda e: e.time_s)))
    static = read_trial(folder / "subject01_static.trc", sex=sex)
    settings = AnalysisSettings(kinematics=KinematicsSettings(protocol="opensim-gait2392"))
    with tempfile.TemporaryDirectory(prefix="ours_jr_") as tmp:
        data = analyse(walk, static, settings, Path(tmp))
        with xr.open_dataset(Path(tmp) / "results.nc", engine="h5netcdf") as ds:
            force = ds["joint_force"].load()
            times = ds["time_s"].values
    hip = np.linalg.norm(
        np.stack(
            [
                force.sel(force=f"hip_contact_{a}").values
                for a in ("anterior_posterior", "superior_inferior", "medial_lateral")
            ],
            axis=1,
        ),
        axis=1,
    )
    knee = force.sel(force="tibiofemoral_medial").values + force.sel(force="tibiofemoral_lateral").values
    return times, {"hip": hip, "knee": knee}, float(walk.subject.mass_kg), data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--sex", default="male", choices=("male", "female"))
    args = parser.parse_args()
    folder = args.data / "opensim_gait2392"
    t_os, f_os, m_os = opensim_reactions(folder)
    t_us, f_us, m_us, data = ours(folder, args.sex)
    start, end = float(t_us[0]), float(t_os[-1])
    print(f"OpenSim model mass {m_os:.1f} kg; ours {m_us:.1f} kg; frames t = {start:.3f}-{end:.3f} s")
    qp = data["qp"]
    print(
        f"ours: {qp['frames']} frames, {len(qp['failed'])} failed QP frames; cycle(s) "
        + ", ".join(f"{c['start_s']:.3f}-{c['end_s']:.3f} s" for c in data.get("cycles", []))
    )
    for r in data["kinematics"]["landmarks"]["reconstructed_from_static"]:
        print(
            f"rebuilt {', '.join(r['reconstructed'])} through {', '.join(r['from'])}: residual "
            f"{r['residual_mm']['mean']} mm mean, {r['residual_mm']['max']} mm max"
        )
    print("\n| joint | OpenSim JointReaction peak (BW) | at t (s) | musclecontrib peak (BW) | at t (s) |")
    print("|---|---|---|---|---|")
    for key, ours_name in (
        ("hip", "hip contact force (magnitude)"),
        ("knee", "tibiofemoral contact (medial + lateral)"),
    ):
        w_os = (t_os >= start - 1e-9) & (t_os <= end + 1e-9)
        w_us = (t_us >= start - 1e-9) & (t_us <= end + 1e-9)
        bw_os, bw_us = f_os[key] / (m_os * G), f_us[key] / (m_us * G)
        i, j = np.argmax(np.where(w_os, bw_os, -np.inf)), np.argmax(np.where(w_us, bw_us, -np.inf))
        print(f"| {key} (ours: {ours_name}) | {bw_os[i]:.2f} | {t_os[i]:.3f} | {bw_us[j]:.2f} | {t_us[j]:.3f} |")
    print(
        f"\nOpenSim over its whole window t = {t_os[0]:.2f}-{t_os[-1]:.2f} s: hip "
        f"{np.max(f_os['hip']) / (m_os * G):.2f} BW, knee {np.max(f_os['knee']) / (m_os * G):.2f} BW"
    )
    print(
        f"ours over the whole cycle: hip {np.max(f_us['hip']) / (m_us * G):.2f} BW, "
        f"tibiofemoral {np.max(f_us['knee']) / (m_us * G):.2f} BW"
    )


if __name__ == "__main__":
    main()
