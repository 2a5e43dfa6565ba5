"""Issue 12's reconstruction check, printed: the Schreiber walking trial without R_IAS,
R_FTC and L_FTC (rebuilt from its static trial) against the full-marker run.

    python benchmarks/reconstruction_check.py [--data ../shared/data]

Prints the rebuilt markers' mean distance from the real ones, the QP frames that fail,
and every peak of the mean cycle (BW) of both runs with their relative difference.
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
from musclecontrib.pipeline import run_kinematics, run_static_optimisation  # noqa: E402
from test_reconstruction import _drop, _peaks  # noqa: E402

REMOVED = ("R_IAS", "R_FTC", "L_FTC")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    args = parser.parse_args()
    walk_path = Path(args.data) / "schreiber2019" / "2014001_C1_01.c3d"
    static_path = Path(args.data) / "schreiber2019" / "2014001_ST.c3d"
    if not walk_path.exists() or not static_path.exists():
        print(f"reconstruction_check: skipped: {walk_path} or {static_path} is absent")
        return 0
    full_kin = run_kinematics(read_trial(walk_path), static=read_trial(static_path))
    full = _peaks(run_static_optimisation(full_kin))
    kin = run_kinematics(_drop(read_trial(walk_path), REMOVED), static=read_trial(static_path))
    dyn = run_static_optimisation(kin)
    rebuilt = _peaks(dyn)
    print(f"removed {', '.join(REMOVED)}; QP frames failed: {dyn.result.failed_frames.size} (full run: 0 expected)")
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
