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

With ``--baseline SRC`` (another tree's ``src``, e.g. ``/work/main/src``) it compares
instead the kinematics stage itself (``pipeline_kinematics._solve``, ``pipeline._solve``
in trees before pipeline.py was split: MKO with continuation and
restarts, Q̇, Q̈, joint angles; the preprocessing is done once, outside the timing) of
that tree and of this one, in paired child processes run alternately ``--pairs`` times
(each the fastest of ``--repeats`` CPU times, ``time.process_time``), and prints ms per
frame, the ratio of the fastest times, the Newton iterations and converged frames of
each, and the largest difference of Q between them:

    python benchmarks/bench_kinematics.py --baseline /work/main/src [--pairs 3] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", type=Path, default=None, help="another tree's src: compare the stage with it")
    parser.add_argument("--pairs", type=int, default=3, help="with --baseline: rounds of paired child processes")
    parser.add_argument("--child", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    gait2 = args.data / "moissenet_example" / "gait2.mat"
    walk = args.data / "schreiber2019" / "2014001_C1_01.c3d"
    static = args.data / "schreiber2019" / "2014001_ST.c3d"
    if not (gait2.exists() and walk.exists() and static.exists()):
        print(f"reference data absent under {args.data}: nothing to benchmark")
        return 0
    if args.child is not None:
        return _child(args.data, args.repeats, args.child)
    if args.baseline is not None:
        return _compare(args.data, args.baseline, args.pairs, args.repeats)
    from bench_pipeline import tile_trial

    from musclecontrib import kinematics, pipeline, pipeline_kinematics
    from musclecontrib.io import read_trial

    cases = {
        "gait2.mat tiled 5x": (tile_trial(read_trial(gait2), 5), None),
        "schreiber2019 walk": (read_trial(walk), read_trial(static)),
    }
    original = pipeline_kinematics.solve_kinematics_with_restarts  # what run_kinematics calls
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

                pipeline_kinematics.solve_kinematics_with_restarts = solver
                tic = time.process_time()
                out = pipeline.run_kinematics(trial, static=still)
                best[label] = min(best[label], time.process_time() - tic)
                results[label] = out.result
        pipeline_kinematics.solve_kinematics_with_restarts = original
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


CASES = ("gait2.mat tiled 5x", "schreiber2019 walk")


def _child(data: Path, repeats: int, out: Path) -> int:
    """Time the kinematics stage of this process's musclecontrib on both cases; write
    the fastest CPU times and the results to ``out`` (npz + json)."""
    from bench_pipeline import tile_trial

    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import KinematicsSettings

    try:  # the stage's homes since pipeline.py was split by topic
        from musclecontrib import pipeline_kinematics as stage
        from musclecontrib import pipeline_preparation as preparation
    except ImportError:  # a baseline tree from before the split
        from musclecontrib import pipeline as stage

        preparation = stage

    trials = {
        CASES[0]: (tile_trial(read_trial(data / "moissenet_example" / "gait2.mat"), 5), None),
        CASES[1]: (
            read_trial(data / "schreiber2019" / "2014001_C1_01.c3d"),
            read_trial(data / "schreiber2019" / "2014001_ST.c3d"),
        ),
    }
    settings = KinematicsSettings()
    summary, arrays = {}, {}
    for i, (name, (trial, still)) in enumerate(trials.items()):
        prepared, subject, frames, cycles, *_ = preparation._prepare(trial, still, settings)
        result = stage._solve(prepared, subject, frames, cycles, settings).result  # warm-up
        best = np.inf
        for _ in range(max(repeats, 1)):
            tic = time.process_time()
            result = stage._solve(prepared, subject, frames, cycles, settings).result
            best = min(best, time.process_time() - tic)
        summary[name] = {
            "seconds": best,
            "frames": int(result.q.shape[0]),
            "iterations": int(result.iterations.sum()),
            "converged": int(result.converged.sum()),
        }
        arrays[f"q{i}"] = result.q
    out.with_suffix(".json").write_text(json.dumps(summary))
    np.savez(out.with_suffix(".npz"), **arrays)
    return 0


def _compare(data: Path, baseline: Path, pairs: int, repeats: int) -> int:
    """Paired child processes of the baseline tree and this one, alternately."""
    trees = {"baseline": baseline.resolve(), "this tree": ROOT / "src"}
    best: dict[str, dict[str, float]] = {label: dict.fromkeys(CASES, np.inf) for label in trees}
    last: dict[str, dict[str, dict[str, int]]] = {}
    q: dict[str, Any] = {}  # the children's npz files
    print(f"{os.cpu_count()} CPUs, load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(max(pairs, 1)):
            order = list(trees) if round_ % 2 == 0 else list(trees)[::-1]
            for label in order:
                out = Path(tmp) / label.replace(" ", "_")
                env = dict(os.environ, PYTHONPATH=str(trees[label]))
                command = [sys.executable, __file__, "--data", str(data), "--repeats", str(repeats)]
                command += ["--child", str(out)]
                subprocess.run(command, env=env, check=True)
                summary = json.loads(out.with_suffix(".json").read_text())
                for name in CASES:
                    best[label][name] = min(best[label][name], summary[name]["seconds"])
                last[label] = summary
                q[label] = np.load(out.with_suffix(".npz"))
        print(f"kinematics stage CPU time, fastest of {pairs} paired processes x {repeats} runs")
        for i, name in enumerate(CASES):
            frames = last["baseline"][name]["frames"]
            base, new = best["baseline"][name], best["this tree"][name]
            diff = float(np.nanmax(np.abs(q["this tree"][f"q{i}"] - q["baseline"][f"q{i}"])))
            print(f"{name} ({frames} frames):")
            for label, seconds in (("baseline", base), ("this tree", new)):
                info = last[label][name]
                print(
                    f"  {label:<10} {1e3 * seconds / frames:6.3f} ms/frame  {info['iterations']:5d} it  "
                    f"{info['converged']}/{frames} converged"
                )
            print(f"  ratio {base / new:4.2f}x   max |Q - Q_baseline| {diff:.1e} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
