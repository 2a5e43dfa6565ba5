"""Benchmark: the muscle paths' build and the lever arms L(Q), against a baseline tree.

Run on demand (not a test):

    python benchmarks/bench_lever_arms.py [--baseline /tmp/main/src] [--runs 5] [--pairs 3]

The kinematics of gait2.mat's cycle tiled 5× (511 frames, ``bench_pipeline.tile_trial``)
and of the Schreiber trial (``2014001_C1_01.c3d`` with its static trial) are solved once
with this tree; the subject and the analysed frames' coordinates are pickled. Then, for
each trial, ``--pairs`` pairs of child processes, this tree and the baseline alternating,
each time ``muscle_paths`` (TLEM 2.0) and ``lever_arms`` on all the frames: CPU time
(``time.process_time``, all threads), minimum of ``--runs`` calls after a warm-up, and
the first call on all frames (whose memory is new to the process: page faults). It
prints ms per analysis (build), ms per frame (lever arms), the ratios of the paired
minima, and the largest difference of L between the trees (absolute, and relative to
the largest |L| of its line).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

_CHILD = r"""
import json, pickle, sys, time
import numpy as np
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.muscles import lever_arms, muscle_paths
source, runs, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
with open(source, "rb") as f:
    subject, q, pelvis_q = pickle.load(f)
paths = muscle_paths(subject, load_geometry("tlem2"))
lever_arms(q[:3], pelvis_q[:3], paths)  # imports and first-use costs
tic = time.process_time()
lever = lever_arms(q, pelvis_q, paths)  # the first call on all frames: its memory is new
first = time.process_time() - tic
build, lever_s = [], []
for _ in range(runs):
    tic = time.process_time()
    paths = muscle_paths(subject, load_geometry("tlem2"))
    build.append(time.process_time() - tic)
    tic = time.process_time()
    lever = lever_arms(q, pelvis_q, paths)
    lever_s.append(time.process_time() - tic)
np.save(out, lever)
print(json.dumps({"build": min(build), "lever": min(lever_s), "first": first}))
"""


def _prepare(data: Path, tmp: Path) -> dict[str, Path]:
    from bench_pipeline import tile_trial

    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import run_kinematics
    from musclecontrib.pipeline_optimisation import _analysed_frames

    trials = {}
    gait2 = data / "moissenet_example" / "gait2.mat"
    if gait2.exists():
        trials["gait2.mat tiled 5x"] = (tile_trial(read_trial(gait2), 5), None)
    walk, static = data / "schreiber2019" / "2014001_C1_01.c3d", data / "schreiber2019" / "2014001_ST.c3d"
    if walk.exists() and static.exists():
        trials["Schreiber 2014001_C1_01"] = (read_trial(walk), read_trial(static))
    out = {}
    for k, (name, (trial, static_trial)) in enumerate(trials.items()):
        kin = run_kinematics(trial, static=static_trial)
        frames = _analysed_frames(kin).frames
        path = tmp / f"trial{k}.pkl"
        with open(path, "wb") as f:
            pickle.dump((kin.subject, kin.result.q[frames], kin.pelvis_q[frames]), f)
        out[name] = path
    return out


def _child(tree: Path, source: Path, runs: int, out: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(source), str(runs), str(out)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    result: dict[str, float] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--baseline", type=Path, default=None, help="src directory of the baseline tree")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--pairs", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"load average: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    trees = {"this tree": ROOT / "src"}
    if args.baseline is not None:
        trees["baseline"] = args.baseline.resolve()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        sources = _prepare(args.data, tmp)
        if not sources:
            print(f"reference data absent ({args.data})")
            return 0
        for name, source in sources.items():
            with open(source, "rb") as f:
                n = pickle.load(f)[1].shape[0]
            best: dict[str, dict[str, float]] = {}
            for _ in range(args.pairs):
                for label, tree in trees.items():
                    got = _child(tree, source, args.runs, tmp / f"{label.replace(' ', '_')}.npy")
                    old = best.get(label, {"build": np.inf, "lever": np.inf, "first": np.inf})
                    best[label] = {key: min(old[key], got[key]) for key in old}
            print(f"\n{name}: {n} frames, TLEM 2.0 (min of {args.runs} calls × {args.pairs} processes)")
            for label, times in best.items():
                print(
                    f"  {label:10s} muscle_paths {1e3 * times['build']:6.1f} ms per analysis   "
                    f"lever_arms {1e3 * times['lever']:6.1f} ms = {1e3 * times['lever'] / n:.4f} ms per frame "
                    f"(first call {1e3 * times['first']:6.1f} ms)"
                )
            if "baseline" in best:
                mine, base = best["this tree"], best["baseline"]
                print(
                    f"  ratio baseline / this tree: muscle_paths {base['build'] / mine['build']:.2f}x, "
                    f"lever_arms {base['lever'] / mine['lever']:.2f}x (first call {base['first'] / mine['first']:.2f}x)"
                )
                a, b = np.load(tmp / "this_tree.npy"), np.load(tmp / "baseline.npy")
                d = np.abs(a - b)
                scale = np.abs(b).max(axis=(0, 1), keepdims=True)
                print(
                    f"  L against the baseline: max |dL| {d.max():.2e} (L up to {np.abs(b).max():.2f}), "
                    f"max |dL| / max |L| of its line {np.max(d / np.where(scale > 0, scale, 1.0)):.2e}, "
                    f"{int(np.count_nonzero(d))} of {d.size} entries differ"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
