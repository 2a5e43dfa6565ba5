"""Benchmark: the whole ``analyse`` per marginal frame, by stage, beside OpenSim's
StaticOptimization, and the batch throughput.

Run on demand (not a test):

    python benchmarks/bench_pipeline.py [--data ../shared/data] [--copies 1 2 5] [--repeats 2]
                                        [--cli-runs 5] [--baseline DIR] [--batch-trials 8] [--workers 1 2]
                                        [--no-opensim] [--no-batch]

What it measures (the machine's load average is printed before and after: on a shared
machine only the ratios measured in the same run are comparable):

* **The command line, as a user waits for it** (``--cli-runs``, first in the README):
  ``musclecontrib analyse gait2_xN.mat --timings`` as its own process for each
  ``--copies`` N, on toolbox files that :func:`tile_mat` writes (gait2.mat's cycle
  tiled N× as :func:`tile_trial` tiles it; the reader sees one long cycle), median of
  ``--cli-runs`` runs, the lengths (and, with ``--baseline``, the trees) alternating.
  Per run: wall time from spawn to exit, the child's CPU time, **start-up** (spawn to
  the first stage's start, recorded by a driver that wraps ``StageTimer.stage`` and
  then calls the console script's ``main()``), the stages' sum (``--timings``) and
  what lies outside them (start-up, printing, exit). The trees' bytecode is compiled
  first (``compileall``), as an installed package has it. The slope of median wall time
  against frames is the command line's cost of one more frame, also per stage.
* **Marginal ms per frame, warm in one process.** gait2.mat's one cycle (103 frames), and the same cycle
  tiled 2×, 5×, … (:func:`tile_trial`: the cycle's frames repeated, each copy shifted
  forward by the stride so that the walk stays continuous, one more cycle per copy).
  Each is analysed end to end as ``musclecontrib analyse`` does
  (:func:`musclecontrib.pipeline.analyse_with_dataset`: kinematics, lever arms, dynamics, QP,
  contributions, datasets and summary, ``results.nc`` and ``summary.json`` written into
  a temporary folder), TLEM 2.0, default settings, after one warm-up run; the fastest
  of ``--repeats`` runs per stage is kept. The slope of the least-squares line of wall
  time against analysed frames is the cost of one more frame (ms/frame), the
  intercept the fixed cost per trial; per stage and in total.
* **The results writer**, h5netcdf against netCDF4 on the 1× ``results.nc`` dataset,
  as a ratio.
* **OpenSim** (when ``import opensim`` works): StaticOptimization on gait2392
  (``benchmarks/bench_opensim.py``'s :func:`bench_opensim`: its marginal frame cost,
  ``(T_full − T_two) / (N_full − 2)``) and the ratios against the command line's and
  the in-process ``analyse``'s marginal frame, in the same run.
* **Against a baseline source tree** (``--baseline DIR``, e.g. an export of ``main``'s
  ``src``): the whole ``analyse`` (``musclecontrib.pipeline.analyse``, or the older
  ``musclecontrib.cli.run_analysis``) on the same tiled trials, timed in subprocesses
  that alternate between the baseline and this tree (``PYTHONPATH``), fastest of
  ``--repeats`` each; marginal ms/frame of each and their ratio.
* **Batch**: :func:`musclecontrib.batch.run_batch` on ``--batch-trials`` links of
  gait2.mat (one cycle each) with 1 and 2 local Dask workers; trials per minute over
  the wall time, cluster start and group step included.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def tile_trial(trial: Any, copies: int) -> Any:
    """A toolbox-format trial whose first cycle (first to last right foot strike) is
    repeated ``copies`` times, each copy shifted horizontally by the stride (the pelvis
    origin's displacement over the cycle) so that positions stay continuous; the last
    strike's frame closes the last cycle. Plates, CoP and events follow. For
    benchmarking only."""
    from musclecontrib.trial import Event

    rate = trial.point_rate_hz
    strikes = np.round(trial.events_of("right", "foot_strike") * rate).astype(int)
    offs = trial.events_of("right", "foot_off")
    start, end = int(strikes[0]), int(strikes[1])
    period = end - start
    stride = trial.segment_q["pelvis"][end, 3:6] - trial.segment_q["pelvis"][start, 3:6]
    vertical = np.asarray(trial.vertical, dtype=float)
    stride = stride - (stride @ vertical) * vertical
    index = np.concatenate([np.arange(start, end)] * copies + [[end]])
    copy = np.concatenate([np.full(period, k) for k in range(copies)] + [[copies - 1]])
    shift = copy[:, None] * stride  # (n, 3)

    def moved(values: np.ndarray, columns: tuple[int, ...] | None = None) -> np.ndarray:
        out = np.array(values[index], dtype=float)
        if columns is None:
            out += shift.reshape((len(index),) + (1,) * (out.ndim - 2) + (3,))
        else:
            for c in columns:
                out[:, c : c + 3] += shift
        return out

    segment_q = {name: moved(q, (3, 6)) for name, q in trial.segment_q.items()}  # rP, rD
    segment_markers = {name: moved(m) for name, m in trial.segment_markers_m.items()}
    plates = tuple(
        replace(p, force_n=p.force_n[index], cop_m=moved(p.cop_m), free_moment_nm=p.free_moment_nm[index])
        for p in trial.plates
    )
    offs_in = [float(o) - start / rate for o in offs if start / rate < o < end / rate]
    events = [Event((start + k * period) / rate, "right", "foot_strike") for k in range(copies + 1)]
    events += [Event((start + k * period) / rate + o, "right", "foot_off") for k in range(copies) for o in offs_in]
    markers = trial.markers_m[index] if trial.markers_m.size else np.zeros((len(index), 0, 3))
    return trial.replace(
        segment_q=segment_q,
        segment_markers_m=segment_markers,
        plates=plates,
        events=tuple(sorted(events, key=lambda e: e.time_s)),
        markers_m=markers,
    )


def tile_mat(source: Path, target: Path, copies: int) -> int:
    """Write ``target``, the toolbox ``.mat`` ``source`` (one cycle, first and last frame
    right foot strikes) with its cycle repeated ``copies`` times as :func:`tile_trial`
    does (frames 0…n−2 repeated, each copy shifted by the stride, the last frame closing
    the last copy), for timing the command line on a longer trial; returns its frames.
    The reader sees one long "cycle" (strike at the first and last frame): every frame
    is analysed. For benchmarking only."""
    import scipy.io

    content = {k: v for k, v in scipy.io.loadmat(str(source)).items() if not k.startswith("__")}
    segments, joint = content["Segment"], content["Joint"]
    n = segments.flat[0]["Q"].shape[-1]
    index = np.concatenate([np.arange(n - 1)] * copies + [[n - 1]])
    copy = np.concatenate([np.full(n - 1, k) for k in range(copies)] + [[copies - 1]])
    pelvis = segments.flat[4]["Q"][:, 0, :]
    stride = pelvis[3:6, n - 1] - pelvis[3:6, 0]
    stride[1] = 0.0  # Y is vertical in the toolbox format
    shift = stride[:, None] * copy[None, :]  # (3, n_tiled)
    for element in segments.flat:
        q = np.array(element["Q"][..., index], dtype=float)
        q[3:6, 0] += shift
        q[6:9, 0] += shift
        element["Q"] = q
        if element["rM"].size:
            element["rM"] = element["rM"][..., index] + shift[:, None, :]
        if element["T"].size:
            t = np.array(element["T"][..., index], dtype=float)
            t[0:3, 3] += shift
            element["T"] = t
    for name in ("F", "M"):
        joint.flat[0][name] = joint.flat[0][name][..., index]
    content["frames"] = np.array([[index.size]], dtype=float)
    scipy.io.savemat(str(target), content)
    return int(index.size)


def time_analysis(trial: Any, settings: Any, repeats: int) -> tuple[dict[str, float], int, Any]:
    """Fastest of ``repeats`` runs per stage, s; analysed frames; the dataset written."""
    from musclecontrib.pipeline import analyse_with_dataset
    from musclecontrib.timing import StageTimer

    best: dict[str, float] = {}
    frames, dataset = 0, None
    for _ in range(max(repeats, 1)):
        timer = StageTimer()
        with tempfile.TemporaryDirectory(prefix="bench_pipeline_") as tmp:
            data, dataset = analyse_with_dataset(trial, None, settings, Path(tmp), timer=timer)
        frames = int(data["timings"]["frames"])
        for stage, seconds in timer.seconds.items():
            best[stage] = min(best.get(stage, np.inf), seconds)
    return best, frames, dataset


def bench_writers(dataset: Any, repeats: int = 3) -> dict[str, float]:
    """Seconds to write ``dataset`` with each netCDF-4 engine (fastest of ``repeats``)."""
    from musclecontrib.results import write_dataset

    out = {}
    with tempfile.TemporaryDirectory(prefix="bench_writers_") as tmp:
        for engine in ("h5netcdf", "netcdf4"):
            times = []
            for _ in range(repeats):
                tic = time.perf_counter()
                write_dataset(dataset, Path(tmp) / f"{engine}.nc", engine=engine)
                times.append(time.perf_counter() - tic)
            out[engine] = min(times)
    return out


def bench_batch(gait2: Path, n_trials: int, workers: list[int]) -> dict[int, dict[str, float]]:
    """Trials per minute of run_batch on ``n_trials`` links of gait2.mat."""
    from musclecontrib.batch import run_batch

    out = {}
    for w in workers:
        with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
            paths = []
            for k in range(n_trials):
                link = Path(tmp) / f"gait2_{k}.mat"
                link.symlink_to(gait2)
                paths.append(link)
            tic = time.perf_counter()
            report = run_batch(paths, Path(tmp) / "out", workers=w, progress=False)
            wall = time.perf_counter() - tic
            tasks = [t.seconds for t in report.done if t.seconds is not None]
            out[w] = {
                "done": len(report.done),
                "failed": len(report.failed),
                "wall_s": wall,
                "trials_per_min": 60.0 * len(report.done) / wall,
                "mean_task_s": float(np.mean(tasks)) if tasks else float("nan"),
            }
    return out


_TOTAL_SCRIPT = """
import json, sys, tempfile, time
from pathlib import Path
sys.path.insert(0, {bench!r})
from bench_pipeline import tile_trial
try:
    from musclecontrib.pipeline import analyse as _analyse
    run_analysis = lambda *a, show_progress=False, **k: _analyse(*a, **k)
except ImportError:  # trees before the pipeline owned the analysis
    from musclecontrib.cli import run_analysis
from musclecontrib.io import read_trial
from musclecontrib.pipeline import AnalysisSettings
walk, settings = read_trial({gait2!r}), AnalysisSettings(geometry={geometry!r})
out = {{}}
with tempfile.TemporaryDirectory() as tmp:
    run_analysis(walk, None, settings, Path(tmp) / "warm", show_progress=False)
    for copies in {copies!r}:
        trial, best = tile_trial(walk, copies), float("inf")
        for k in range({repeats!r}):
            tic = time.perf_counter()
            data = run_analysis(trial, None, settings, Path(tmp) / f"{{copies}}_{{k}}", show_progress=False)
            best = min(best, time.perf_counter() - tic)
        out[copies] = (data["qp"]["frames"], best)
print("RESULT" + json.dumps(out))
"""


def bench_baseline(
    baseline: Path, gait2: Path, geometry: str, copies: list[int], repeats: int, rounds: int = 2
) -> dict[str, dict[int, tuple[int, float]]]:
    """Whole-analyse seconds per tiled trial for the baseline tree and this one, in
    alternating subprocesses (fastest over ``rounds``)."""
    import subprocess

    script = _TOTAL_SCRIPT.format(
        bench=str(Path(__file__).resolve().parent),
        gait2=str(gait2),
        geometry=geometry,
        copies=list(copies),
        repeats=repeats,
    )
    trees = {"baseline": Path(baseline).resolve(), "this": ROOT / "src"}
    best: dict[str, dict[int, tuple[int, float]]] = {name: {} for name in trees}
    for _ in range(rounds):
        for name, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=str(tree))
            done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
            line = [x for x in done.stdout.splitlines() if x.startswith("RESULT")][-1]
            for key, (frames, seconds) in json.loads(line[len("RESULT") :]).items():
                old = best[name].get(int(key))
                if old is None or seconds < old[1]:
                    best[name][int(key)] = (int(frames), float(seconds))
    return best


_CLI_DRIVER = """
import sys, time
import musclecontrib.timing as timing
_first = []
_stage = timing.StageTimer.stage
def stage(self, name):
    if not _first:
        _first.append(time.time())
    return _stage(self, name)
timing.StageTimer.stage = stage
import atexit
atexit.register(lambda: sys.stderr.write("FIRST_STAGE %r\\n" % _first[0]) if _first else None)
sys.argv = ["musclecontrib"] + sys.argv[1:]
from musclecontrib.cli import main
main()
"""


def bench_cli(
    files: dict[int, Path], trees: dict[str, Path], runs: int
) -> dict[str, dict[int, list[dict[str, float]]]]:
    """Each ``musclecontrib analyse FILE --timings`` as its own process, ``runs`` times per
    file and tree, alternating (tree by tree within a round, file by file within a tree).

    The process is ``python -c DRIVER analyse ...``: the console script's ``main()``,
    with the time of the first stage's start recorded (StageTimer.stage wrapped in the
    driver only). Per run: wall s (spawn to exit, measured here), CPU s of the child
    (user + sys, its rusage), start-up s (spawn to the first stage), the stages' seconds
    (summary.json → timings) and the analysed frames."""
    import compileall
    import resource
    import subprocess

    # Each tree's bytecode compiled first, as pip does when it installs a package: a
    # machine that sets PYTHONDONTWRITEBYTECODE (this one does) would otherwise compile
    # musclecontrib's modules from source in every process (0.15-0.2 s of start-up).
    for tree in trees.values():
        compileall.compile_dir(str(tree), quiet=1)
    out: dict[str, dict[int, list[dict[str, float]]]] = {name: {c: [] for c in files} for name in trees}
    with tempfile.TemporaryDirectory(prefix="bench_cli_") as tmp:
        for k in range(runs):
            for name, tree in trees.items():
                env = dict(os.environ, PYTHONPATH=str(tree))
                for copies, path in files.items():
                    folder = Path(tmp) / f"{name}_{copies}_{k}"
                    before = resource.getrusage(resource.RUSAGE_CHILDREN)
                    spawn = time.time()
                    tic = time.perf_counter()
                    done = subprocess.run(
                        [sys.executable, "-c", _CLI_DRIVER, "analyse", str(path), "--out", str(folder), "--timings"],
                        env=env,
                        capture_output=True,
                        text=True,
                    )
                    wall = time.perf_counter() - tic
                    after = resource.getrusage(resource.RUSAGE_CHILDREN)
                    if done.returncode != 0:
                        raise RuntimeError(f"{name} tree, {path.name}: exit {done.returncode}: {done.stderr[-2000:]}")
                    first = [float(x.split()[1]) for x in done.stderr.splitlines() if x.startswith("FIRST_STAGE ")]
                    timings = json.loads((folder / "summary.json").read_text(encoding="utf-8"))["timings"]
                    out[name][copies].append(
                        {
                            "wall_s": wall,
                            "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
                            "sys_s": after.ru_stime - before.ru_stime,
                            "startup_s": first[0] - spawn if first else float("nan"),
                            "stages_s": float(timings["total_s"]),
                            "frames": int(timings["frames"]),
                            **{f"stage_{stage}": float(v) for stage, v in timings["seconds"].items()},
                        }
                    )
    return out


def _median(runs: list[dict[str, float]], key: str) -> float:
    return float(np.median([r.get(key, 0.0) for r in runs]))


def _fit(frames: list[int], seconds: list[float]) -> tuple[float, float]:
    """Slope (s/frame) and intercept (s) of the least-squares line."""
    if len(frames) < 2:
        return float("nan"), float("nan")
    slope, intercept = np.polyfit(np.asarray(frames, float), np.asarray(seconds, float), 1)
    return float(slope), float(intercept)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--copies", type=int, nargs="+", default=[1, 2, 5])
    parser.add_argument("--repeats", type=int, default=2, help="runs per trial length (fastest kept per stage)")
    parser.add_argument("--geometry", default="tlem2")
    parser.add_argument("--batch-trials", type=int, default=8)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--no-opensim", action="store_true")
    parser.add_argument("--no-batch", action="store_true")
    parser.add_argument(
        "--baseline",
        type=Path,
        default=None,
        help="a source tree (the folder holding musclecontrib/) to compare the whole analyse with",
    )
    parser.add_argument(
        "--cli-runs",
        type=int,
        default=5,
        help="runs of the command line per trial length (and tree); 0: none (median kept)",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers to this JSON file")
    args = parser.parse_args(argv)

    gait2 = args.data / "moissenet_example" / "gait2.mat"
    if not gait2.exists():
        print(f"reference data absent ({gait2}): nothing to benchmark")
        return 0
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings
    from musclecontrib.timing import STAGES

    print(f"{os.cpu_count()} CPUs, load average {_load()} (start)")
    settings = AnalysisSettings(geometry=args.geometry)
    walk = read_trial(gait2)
    time_analysis(walk, settings, 1)  # warm-up: imports, caches, first-use costs
    rows: dict[int, dict[str, float]] = {}
    frames: dict[int, int] = {}
    base_dataset = None
    for copies in args.copies:
        seconds, n, dataset = time_analysis(tile_trial(walk, copies), settings, args.repeats)
        rows[copies], frames[copies] = seconds, n
        base_dataset = dataset if base_dataset is None else base_dataset
    stages = [s for s in STAGES if any(s in r for r in rows.values())]
    copies = list(args.copies)
    n_frames = [frames[c] for c in copies]
    result: dict[str, Any] = {"load_start": os.getloadavg(), "frames": n_frames, "stages": {}}
    print(
        f"\nanalyse, {args.geometry}, gait2.mat cycle tiled {copies}× = {n_frames} analysed frames "
        f"(fastest of {args.repeats} per stage), seconds:"
    )
    head = "".join(f"{f'{c}×':>9}" for c in copies)
    print(f"  {'stage':<14}{head} {'marginal ms/frame':>18} {'fixed s':>8}")
    total = [sum(rows[c].values()) for c in copies]
    for stage in stages + ["total"]:
        values = total if stage == "total" else [rows[c].get(stage, 0.0) for c in copies]
        slope, intercept = _fit(n_frames, values)
        result["stages"][stage] = {"seconds": values, "marginal_ms_per_frame": 1e3 * slope, "fixed_s": intercept}
        cells = "".join(f"{v:9.3f}" for v in values)
        print(f"  {stage:<14}{cells} {1e3 * slope:18.3f} {intercept:8.3f}")
    marginal = result["stages"]["total"]["marginal_ms_per_frame"] / 1e3
    others = [sum(v for k, v in rows[c].items() if k != "qp") for c in copies]
    slope, intercept = _fit(n_frames, others)
    result["stages"]["all_but_qp"] = {"seconds": others, "marginal_ms_per_frame": 1e3 * slope, "fixed_s": intercept}
    print(f"  {'all but qp':<14}{''.join(f'{v:9.3f}' for v in others)} {1e3 * slope:18.3f} {intercept:8.3f}")

    cli_marginal = None
    if args.cli_runs > 0:
        trees = {"this": ROOT / "src"}
        if args.baseline is not None:
            trees = {"baseline": Path(args.baseline).resolve(), **trees}
        with tempfile.TemporaryDirectory(prefix="bench_cli_trials_") as tmp:
            files = {c: Path(tmp) / f"gait2_x{c}.mat" for c in copies}
            for c, path in files.items():
                tile_mat(gait2, path, c)
            cli = bench_cli(files, trees, args.cli_runs)
        result["cli"] = {}
        print(
            f"\ncommand line: `musclecontrib analyse gait2_xN.mat --timings` (gait2.mat's cycle tiled N×, "
            f"tile_mat), each its own process, median of {args.cli_runs} runs alternating; load {_load()}:"
        )
        print(
            f"  {'tree':<9}{'N×':>4}{'frames':>8}{'wall s':>8}{'cpu s':>7}{'sys s':>7}{'start s':>8}"
            f"{'stages s':>9}{'outside s':>10}"
        )
        for name, by_copies in cli.items():
            fr = [int(by_copies[c][0]["frames"]) for c in copies]
            walls = [_median(by_copies[c], "wall_s") for c in copies]
            row: dict[str, Any] = {"frames": fr, "runs": {str(c): by_copies[c] for c in copies}}
            for c, f in zip(copies, fr, strict=True):
                m = {key: _median(by_copies[c], key) for key in ("wall_s", "cpu_s", "sys_s", "startup_s", "stages_s")}
                print(
                    f"  {name:<9}{c:>4}{f:>8}{m['wall_s']:8.3f}{m['cpu_s']:7.3f}{m['sys_s']:7.3f}{m['startup_s']:8.3f}"
                    f"{m['stages_s']:9.3f}{m['wall_s'] - m['stages_s']:10.3f}"
                )
            slope, intercept = _fit(fr, walls)
            cpu_slope, _ = _fit(fr, [_median(by_copies[c], "cpu_s") for c in copies])
            stage_slopes = {
                stage: 1e3 * _fit(fr, [_median(by_copies[c], f"stage_{stage}") for c in copies])[0]
                for stage in STAGES
                if any(f"stage_{stage}" in by_copies[c][0] for c in copies)
            }
            row.update(
                marginal_ms_per_frame=1e3 * slope,
                fixed_s=intercept,
                cpu_marginal_ms_per_frame=1e3 * cpu_slope,
                stage_marginal_ms_per_frame=stage_slopes,
                startup_s={str(c): _median(by_copies[c], "startup_s") for c in copies},
            )
            result["cli"][name] = row
            print(
                f"  {name}: {1e3 * slope:.3f} ms per marginal frame (wall; CPU {1e3 * cpu_slope:.3f}), fixed "
                f"{intercept:.3f} s; by stage (--timings) "
                + ", ".join(f"{stage} {v:.3f}" for stage, v in stage_slopes.items())
                + " ms/frame"
            )
        cli_marginal = result["cli"]["this"]["marginal_ms_per_frame"] / 1e3
        print(
            f"  this tree: command line {1e3 * cli_marginal:.3f} ms per marginal frame against "
            f"{1e3 * marginal:.3f} warm in one process ({cli_marginal / marginal:.2f}×)"
        )
        if "baseline" in result["cli"]:
            base = result["cli"]["baseline"]
            one_cycle = str(copies[0])
            this_wall = _median(cli["this"][copies[0]], "wall_s")
            print(
                f"  baseline/this: marginal frame {base['marginal_ms_per_frame'] / (1e3 * cli_marginal):.2f}×, "
                f"start-up {base['startup_s'][one_cycle] / result['cli']['this']['startup_s'][one_cycle]:.2f}×,"
                f" one cycle's wall {_median(cli['baseline'][copies[0]], 'wall_s') / this_wall:.2f}×"
            )

    if base_dataset is not None:
        writers = bench_writers(base_dataset)
        result["writers_s"] = writers
        print(
            f"\nresults.nc writer ({len(base_dataset.data_vars)} variables, {frames[copies[0]]} frames): "
            f"h5netcdf {1e3 * writers['h5netcdf']:.1f} ms, netCDF4 {1e3 * writers['netcdf4']:.1f} ms "
            f"({writers['h5netcdf'] / writers['netcdf4']:.1f}× faster)"
        )

    if args.baseline is not None:
        runs = bench_baseline(args.baseline, gait2, args.geometry, copies, args.repeats)
        result["baseline"] = {name: {str(c): v for c, v in r.items()} for name, r in runs.items()}
        print(f"\nwhole analyse, baseline {args.baseline} vs this tree, alternating subprocesses, seconds:")
        slopes = {}
        for name, r in runs.items():
            fr, sec = [r[c][0] for c in copies], [r[c][1] for c in copies]
            slopes[name], intercept = _fit(fr, sec)
            cells = "".join(f"{v:9.3f}" for v in sec)
            print(f"  {name:<14}{cells} {1e3 * slopes[name]:18.3f} {intercept:8.3f}")
        print(
            f"  marginal frame: this tree is {slopes['baseline'] / slopes['this']:.2f}× faster than the baseline; "
            f"one cycle ({runs['this'][copies[0]][0]} frames): "
            f"{runs['baseline'][copies[0]][1] / runs['this'][copies[0]][1]:.2f}× faster"
        )

    if not args.no_opensim:
        try:
            import opensim as osim
        except ImportError:
            print("\nopensim not installed: no OpenSim ratio (pip install opensim)")
        else:
            from bench_opensim import bench_opensim

            osim.Logger.setLevelString("error")
            timing = bench_opensim(osim, args.data / "opensim_gait2392")
            result["opensim"] = {
                "version": osim.__version__,
                "marginal_ms_per_frame": 1e3 * timing.marginal_per_frame_s,
                "per_frame_ms": 1e3 * timing.per_frame_s,
                "frames": timing.frames,
                "ratio_marginal": timing.marginal_per_frame_s / marginal,
            }
            print(
                f"\nOpenSim {osim.__version__} StaticOptimization, gait2392 ({timing.n_muscles} muscles + "
                f"{timing.n_other_actuators} reserves), {timing.frames} frames: marginal "
                f"{1e3 * timing.marginal_per_frame_s:.1f} ms/frame, "
                f"run()/frames {1e3 * timing.per_frame_s:.1f} ms/frame"
            )
            if cli_marginal is not None:
                result["opensim"]["ratio_cli_marginal"] = timing.marginal_per_frame_s / cli_marginal
                print(
                    f"  command line marginal {1e3 * cli_marginal:.3f} ms/frame: OpenSim SO alone is "
                    f"{timing.marginal_per_frame_s / cli_marginal:.1f}× slower per marginal frame (goal ≥ 100×)"
                )
            print(
                f"  whole analyse warm in one process, marginal {1e3 * marginal:.3f} ms/frame: OpenSim SO alone is "
                f"{timing.marginal_per_frame_s / marginal:.1f}× slower per marginal frame"
            )

    if not args.no_batch:
        batch = bench_batch(gait2, args.batch_trials, args.workers)
        result["batch"] = batch
        print(
            f"\nbatch of {args.batch_trials} one-cycle trials (gait2.mat links), local Dask cluster, "
            "wall time incl. cluster start and group step:"
        )
        for w, b in batch.items():
            print(
                f"  {w} worker(s): {b['done']} done, {b['failed']} failed in {b['wall_s']:.1f} s = "
                f"{b['trials_per_min']:.1f} trials/min (mean task {b['mean_task_s']:.2f} s)"
            )
    result["load_end"] = os.getloadavg()
    print(f"\nload average {_load()} (end)")
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2, default=float) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
