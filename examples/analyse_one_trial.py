"""Notebook-style example: one trial from file to labelled results and contributions.

Run from the repository root (reads the reference data in ../shared/data):

    python examples/analyse_one_trial.py

Each block below is one notebook cell.
"""

# %% Read a trial: SI units, lab frame, the vertical an explicit vector.
from pathlib import Path

from musclecontrib.io import read_trial

data = Path(__file__).resolve().parents[1].parent / "shared" / "data"
walk = read_trial(data / "schreiber2019" / "2014001_C1_01.c3d")
static = read_trial(data / "schreiber2019" / "2014001_ST.c3d")
print(walk.subject, walk.point_rate_hz, "Hz,", walk.n_frames, "frames, vertical", walk.vertical)

# %% Kinematics: subject model, multibody kinematics optimisation, joint angles.
from musclecontrib.pipeline import AnalysisSettings, KinematicsSettings, kinematics_summary, run_kinematics  # noqa: E402 (notebook cell: imported where first used)

settings = AnalysisSettings(kinematics=KinematicsSettings(side="right"), geometry="tlem2")
kin = run_kinematics(walk, static=static, settings=settings.kinematics)
report = kinematics_summary(kin)
print("frames not converged:", report["failed_frames"], "| marker RMS (mm):", report["marker_rms_mm"]["mean"])

# %% Static optimisation: musculo-tendon, joint contact, ligament and bone forces.
from musclecontrib.pipeline import run_static_optimisation  # noqa: E402 (notebook cell: imported where first used)
from musclecontrib.results import static_dataset, summary  # noqa: E402 (notebook cell: imported where first used)

dyn = run_static_optimisation(kin, settings)
ds = static_dataset(dyn, settings)  # an xarray.Dataset with named dims and units
hip = ds["joint_force_mean_bw"].sel(force="hip_contact_superior_inferior")
print("hip contact, mean cycle peak:", float(hip.max()), hip.attrs["units"])
print(summary(dyn, ds, settings)["peaks_bw"]["tibiofemoral_total"])

# %% Contributions of each muscle (METHOD.md §7), pooled over its lines of action.
from musclecontrib.contributions import closure_errors, compute_contributions, muscle_contributions  # noqa: E402 (notebook cell: imported where first used)

contrib = compute_contributions(dyn)
print("closure (BW):", closure_errors(contrib, dyn)["grf_max_abs_error_bw"])
muscles = muscle_contributions(contrib, dyn).to_dataset()
print(muscles)

# %% Figures like the paper's, written next to this script's output folder.
from musclecontrib.report.figures import plot_comparison_panels, save_figure  # noqa: E402 (notebook cell: imported where first used)

out = Path("example-output")
save_figure(plot_comparison_panels(muscle_contributions(contrib, dyn), dyn), out / "comparison.png")
print("wrote", out / "comparison.png")
