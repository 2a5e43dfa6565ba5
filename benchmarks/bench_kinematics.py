"""Benchmark: the kinematics optimisation with and without continuation along time.

Run on demand (not a test):

    python benchmarks/bench_kinematics.py [--data ../shared/data] [--repeats 3]

For gait2.mat tiled 5× (``bench_pipeline.tile_trial``, 511 frames) and the Schreiber
walk with its static trial (387 frames), it runs ``pipeline.run_kinematics`` with the
MKO solved on every frame from its marker-built start
(:func:`~musclecontrib.kinematics.solve_kinematics`, the path before continuation) and
with :func:`~musclecontrib.kinematics.solve_kinematics_continuation` (strides 8, 16,
32), alternately in this process (the restart of frames that fail,
``solve_kinematics_with_restarts``, is left out of all four), and prints the CPU time of the whole stage
(``time.process_time``, fastest of ``--repeats``; preprocessing included), the Newton
iterations summed over frames, the frames converged and the largest difference of Q
from the plain solve.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    gait2 = args.data / "moissenet_example" / "gait2.mat"
    walk = args.data / "schreiber2019" / "2014001_C1_01.c3d"
    static = args.data / "schreiber2019" / "2014001_ST.c3d"
    if not (gait2.exists() and walk.exists() and static.exists()):
        print(f"reference data absent under {args.data}: nothing to benchmark")
        return 0
    from bench_pipeline import tile_trial

    from musclecontrib import kinematics, pipeline
    from musclecontrib.io import read_trial

    cases = {
        "gait2.mat tiled 5x": (tile_trial(read_trial(gait2), 5), None),
        "schreiber2019 walk": (read_trial(walk), read_trial(static)),
    }
    original = pipeline.solve_kinematics_with_restarts
    variants = {"plain": 1, "stride 8": 8, "stride 16 (default)": 16, "stride 32": 32}
    print(f"{os.cpu_count()} CPUs, load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for name, (trial, still) in cases.items():
        best = {label: np.inf for label in variants}
        results = {}
        for _ in range(max(args.repeats, 1)):
            for label, stride in variants.items():

                def solver(*a, _stride=stride, **k):  # type: ignore[no-untyped-def]
                    k.pop("continuation", None)  # the pipeline's choice is replaced by the variant's
                    return kinematics.solve_kinematics_continuation(*a, **k, stride=_stride)

                pipeline.solve_kinematics_with_restarts = solver
                tic = time.process_time()
                out = pipeline.run_kinematics(trial, static=still)
                best[label] = min(best[label], time.process_time() - tic)
                results[label] = out.result
        pipeline.solve_kinematics_with_restarts = original
        plain = results["plain"]
        print(
            f"{name} ({plain.q.shape[0]} frames): run_kinematics CPU s (fastest of {args.repeats}), "
            "Newton iterations, converged, max |Q − Q_plain|"
        )
        for label, res in results.items():
            diff = float(np.nanmax(np.abs(res.q - plain.q)))
            print(
                f"  {label:<20} {best[label]:7.3f} s ({best['plain'] / best[label]:4.2f}x)  "
                f"{int(res.iterations.sum()):6d} it  {int(res.converged.sum())}/{res.converged.size}  {diff:.1e} m"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
