"""Issue 12's reconstruction check, printed: the Schreiber walking trial without R_IAS,
R_FTC and L_FTC (rebuilt from its static trial) against the full-marker run.

    python benchmarks/reconstruction_check.py [--data ../shared/data]
        [--ankle parallel|universal] [--ankle-points method|authors_offset|tlem_talocrural]

Prints the rebuilt markers' mean distance from the real ones, the QP frames that fail
(with the diagnosis of why), and every peak of the mean cycle (BW) of both runs with
their relative difference. Then the floor of any rigid reconstruction on this trial:
the constant template (the four points' positions in their segment) that best predicts
each removed marker from the others over the walking trial's own frames, fitted to the
real marker (least squares, scipy); no rigid reconstruction from a static trial can do
better than this template trained on the answer.
Without the data it says so and exits 0.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_reconstruction import _drop, _peaks  # noqa: E402

from musclecontrib.io import read_trial  # noqa: E402
from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation  # noqa: E402
from musclecontrib.qp_infeasibility import summary as infeasibility_summary  # noqa: E402
from musclecontrib.reconstruction import rigid_fit  # noqa: E402
from musclecontrib.stage_data import KinematicsSettings  # noqa: E402

REMOVED = ("R_IAS", "R_FTC", "L_FTC")


def best_template_error_m(others_m: np.ndarray, target_m: np.ndarray) -> np.ndarray:
    """Per-frame error (m) of the best constant rigid template predicting ``target_m``
    (``(n, 3)``) from ``others_m`` (``(n, 3, 3)``), trained on these very frames."""
    ok = np.all(np.isfinite(others_m), axis=(1, 2)) & np.all(np.isfinite(target_m), axis=1)
    others_m, target_m = others_m[ok], target_m[ok]

    def predict(p: np.ndarray) -> np.ndarray:
        template = p.reshape(4, 3)
        rotation, translation, _ = rigid_fit(template[:3], others_m)
        return np.einsum("nij,j->ni", rotation, template[3]) + translation

    start = np.concatenate([others_m.mean(axis=0).ravel(), target_m.mean(axis=0)])
    fit = least_squares(lambda p: (predict(p) - target_m).ravel(), start, x_scale=0.01)
    return np.linalg.norm(predict(fit.x) - target_m, axis=1)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    parser.add_argument("--ankle", default="parallel", choices=("parallel", "universal"))
    parser.add_argument("--ankle-points", default="method", choices=("method", "authors_offset", "tlem_talocrural"))
    args = parser.parse_args()
    ks = KinematicsSettings(ankle=args.ankle, ankle_points=args.ankle_points)
    settings = AnalysisSettings(kinematics=ks)
    walk_path = Path(args.data) / "schreiber2019" / "2014001_C1_01.c3d"
    static_path = Path(args.data) / "schreiber2019" / "2014001_ST.c3d"
    if not walk_path.exists() or not static_path.exists():
        print(f"reconstruction_check: skipped: {walk_path} or {static_path} is absent")
        return 0
    full_kin = run_kinematics(read_trial(walk_path), static=read_trial(static_path), settings=ks)
    full_dyn = run_static_optimisation(full_kin, settings)
    full = _peaks(full_dyn)
    kin = run_kinematics(_drop(read_trial(walk_path), REMOVED), static=read_trial(static_path), settings=ks)
    dyn = run_static_optimisation(kin, settings)
    rebuilt = _peaks(dyn)
    print(f"--ankle {args.ankle} --ankle-points {args.ankle_points}")
    print(
        f"removed {', '.join(REMOVED)}; QP frames failed: {dyn.result.failed_frames.size} "
        f"(full run: {full_dyn.result.failed_frames.size})"
    )
    for run in infeasibility_summary(dyn.infeasibility, dyn.frames):
        print(f"  frames {run['frames'][0]}-{run['frames'][1]} ({run['count']}): {run['why']}")
    for label in ("R_IAS", "R_FTC"):
        error = np.linalg.norm(kin.trial.marker(label) - full_kin.trial.marker(label), axis=1)
        print(f"{label}: rebuilt {1000 * np.nanmean(error):.1f} mm from the real marker (mean over frames)")
    print(f"{'peak (BW)':40s} {'full':>7s} {'rebuilt':>8s} {'diff':>8s}")
    for key, value in full.items():
        diff = 100 * (rebuilt[key] - value) / abs(value) if value else 0.0
        print(f"{key:40s} {value:+7.2f} {rebuilt[key]:+8.2f} {diff:+7.1f}%")
    trial = full_kin.trial
    hip = full_kin.subject.model.hip_centre(full_kin.pelvis_q)
    floors = {
        "R_IAS": np.stack([trial.marker(m) for m in ("L_IAS", "R_IPS", "L_IPS")], axis=1),
        "L_IAS": np.stack([trial.marker(m) for m in ("R_IAS", "R_IPS", "L_IPS")], axis=1),
        "R_FTC": np.stack([trial.marker("R_FLE"), trial.marker("R_FME"), hip], axis=1),
    }
    alone = run_kinematics(_drop(read_trial(walk_path), ("R_FTC",)), static=read_trial(static_path), settings=ks)
    error = alone.trial.marker("R_FTC") - trial.marker("R_FTC")
    local = np.einsum("nji,nj->ni", full_kin.subject.model.scs_axes(full_kin.result.q, "thigh"), error)
    ok = np.all(np.isfinite(local), axis=1)
    local, flexion = local[ok], full_kin.angles_deg["knee"][ok, 0]
    size = np.linalg.norm(local, axis=1)
    mean = local.mean(axis=0)
    print(
        f"R_FTC rebuilt alone: {1000 * size.mean():.1f} mm mean; in the thigh SCS the mean error is "
        f"{1000 * np.linalg.norm(mean):.1f} mm (X, Y, Z = {', '.join(f'{1000 * c:+.1f}' for c in mean)} mm), "
        f"the varying part {1000 * np.sqrt(((local - mean) ** 2).sum(axis=1).mean()):.1f} mm RMS; "
        f"{1000 * size[flexion < 10].mean():.1f} mm below 10 deg of knee flexion, "
        f"{1000 * size[flexion > 40].mean():.1f} mm above 40 deg"
    )
    print("floor of any rigid reconstruction (best constant template, trained on the walking trial itself):")
    for label, others in floors.items():
        error = best_template_error_m(others, trial.marker(label))
        print(f"  {label}: mean {1000 * error.mean():.1f} mm, max {1000 * error.max():.1f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
