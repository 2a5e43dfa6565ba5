"""Issue 12's reconstruction check, printed: the Schreiber walking trial without R_IAS,
R_FTC and L_FTC (rebuilt from its static trial) against the full-marker run.

    python benchmarks/reconstruction_check.py [--data ../shared/data]
        [--ankle parallel|universal] [--ankle-points method|authors_offset|tlem_talocrural]

Prints the rebuilt markers' mean distance from the real ones, the QP frames that fail
(with the diagnosis of why), and every peak of the mean cycle (BW) of both runs with
their relative difference.
Without the data it says so and exits 0.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from musclecontrib.io import read_trial  # noqa: E402
from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation  # noqa: E402
from musclecontrib.qp_infeasibility import summary as infeasibility_summary  # noqa: E402
from musclecontrib.stage_data import KinematicsSettings  # noqa: E402
from test_reconstruction import _drop, _peaks  # noqa: E402

REMOVED = ("R_IAS", "R_FTC", "L_FTC")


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
    print(f"removed {', '.join(REMOVED)}; QP frames failed: {dyn.result.failed_frames.size} "
          f"(full run: {full_dyn.result.failed_frames.size})")
    for run in infeasibility_summary(dyn.infeasibility, dyn.frames):
        print(f"  frames {run['frames'][0]}-{run['frames'][1]} ({run['count']}): {run['why']}")
    for label in ("R_IAS", "R_FTC"):
        error = np.linalg.norm(kin.trial.marker(label) - full_kin.trial.marker(label), axis=1)
        print(f"{label}: rebuilt {1000 * np.nanmean(error):.1f} mm from the real marker (mean over frames)")
    print(f"{'peak (BW)':40s} {'full':>7s} {'rebuilt':>8s} {'diff':>8s}")
    for key, value in full.items():
        diff = 100 * (rebuilt[key] - value) / abs(value) if value else 0.0
        print(f"{key:40s} {value:+7.2f} {rebuilt[key]:+8.2f} {diff:+7.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
