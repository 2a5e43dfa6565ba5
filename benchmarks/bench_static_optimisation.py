"""Benchmark: static optimisation solvers and the stages of ``analyse``.

Run on demand (not a test):

    python benchmarks/bench_static_optimisation.py [--data ../shared/data] [--repeat 3] [--slsqp-frames 10]

For each trial and geometry it builds the per-frame QPs once, then solves all frames
with every candidate solver (warm-started along the frames, as the pipeline does; the
``batched`` solver takes all frames at once), and prints the mean and median solve time
per frame (the best of ``--repeat`` runs of each solver, interleaved), its ratio
against DAQP and against SciPy's SLSQP measured in the same run, the iterations per
frame, the frames handed to a fallback, and the agreement of each solution with DAQP's
(max |x − x_DAQP| and max equality residual, N). The batched solver's time per frame
is its whole call (the frames it hands to DAQP included) divided by the frames. It then
times the whole analysis split by stage.

Against a baseline source tree (e.g. an export of ``main``'s ``src``)::

    python benchmarks/bench_static_optimisation.py --baseline BASE/src [--copies 5] [--rounds 3] [--stage-runs 5]

times the stage alone — ``build_problem`` and the default (batched) QP solve, CPU time
(``time.process_time``), fastest of ``--stage-runs`` in one process — on the same
inputs (gait2.mat's cycle tiled ``--copies`` times, and the Schreiber trial, TLEM 2.0),
in paired subprocesses (``PYTHONPATH`` = the baseline, then this tree) alternating for
``--rounds`` rounds, and prints ms per frame of each tree, their ratio, and how far the
solutions are apart (max |Δx| N, the same statuses and iterations).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from musclecontrib.io import read_trial
from musclecontrib.optimisation import OptimisationSettings, available_solvers, solve_problem
from musclecontrib.pipeline import run_kinematics, run_static_optimisation
from musclecontrib.settings import AnalysisSettings

ROOT = Path(__file__).resolve().parents[1]


def _trials(data: Path) -> list[tuple[str, Path, Path | None]]:
    out = []
    gait2 = data / "moissenet_example" / "gait2.mat"
    if gait2.exists():
        out.append(("gait2.mat", gait2, None))
    walk = data / "schreiber2019" / "2014001_C1_01.c3d"
    if walk.exists():
        out.append(("schreiber2019", walk, data / "schreiber2019" / "2014001_ST.c3d"))
    return out


def _problem(dyn):  # type: ignore[no-untyped-def]
    """Rebuild the QP the pipeline solved (same inputs) for timing each solver alone."""
    from musclecontrib.optimisation import build_problem

    kin = dyn.kinematics
    return build_problem(
        dyn.lever_arms,
        dyn.k1,
        dyn.z,
        dyn.mass_matrix,
        kin.qddot[dyn.frames],
        dyn.gravity,
        dyn.ground,
        kin.subject.model.forces_of_interest,
    )


def bench_solvers(dyn, slsqp_frames: int, repeat: int = 3) -> None:  # type: ignore[no-untyped-def]
    """Every solver on every frame, except SLSQP (seconds per frame) on the first few."""
    from dataclasses import replace

    problem = _problem(dyn)
    subsets = {
        solver: replace(problem, a_eq=problem.a_eq[:slsqp_frames], b_eq=problem.b_eq[:slsqp_frames])
        if solver == "slsqp"
        else problem
        for solver in available_solvers()
    }
    results, best = {}, {}
    for run in range(repeat):
        for solver in available_solvers():
            if solver == "slsqp" and run > 0:
                continue
            res = solve_problem(subsets[solver], OptimisationSettings(solver=solver, fallback_solver=None))
            total = float(np.sum(res.solve_time_s))
            if solver not in best or total < best[solver]:
                results[solver], best[solver] = res, total
    reference = np.concatenate([results["daqp"].muscle_forces_n, results["daqp"].forces_n], axis=1)
    daqp_mean = np.mean(results["daqp"].solve_time_s)
    slsqp_median = np.median(results["slsqp"].solve_time_s)
    print(
        f"  {'solver':<10} {'frames':>6} {'mean ms':>8} {'median ms':>10} {'vs DAQP':>8} {'vs SLSQP':>9} "
        f"{'iter mean':>9} {'iter med':>8} {'fallback':>8} {'failed':>6} {'max |dx| N':>11} {'max resid N':>12}"
    )
    for solver, res in results.items():
        times = res.solve_time_s
        x = np.concatenate([res.muscle_forces_n, res.forces_n], axis=1)
        diff = np.nanmax(np.abs(x - reference[: x.shape[0]])) if np.isfinite(x).any() else float("nan")
        print(
            f"  {solver:<10} {times.size:>6d} {1e3 * np.mean(times):>8.3f} {1e3 * np.median(times):>10.3f} "
            f"{daqp_mean / np.mean(times):>7.1f}x {slsqp_median / np.median(times):>8.1f}x "
            f"{np.mean(res.iterations):>9.1f} {np.median(res.iterations):>8.0f} {res.fallback_frames.size:>8d} "
            f"{res.failed_frames.size:>6d} {diff:>11.2e} {np.nanmax(res.equality_residual_n):>12.2e}"
        )


def bench_stages(path: Path, static: Path | None, geometry: str) -> None:
    from musclecontrib.contributions import compute_contributions
    from musclecontrib.results import contribution_summary, static_dataset, summary

    tic = time.perf_counter()
    walk = read_trial(path)
    still = read_trial(static) if static else None
    t_read = time.perf_counter()
    settings = AnalysisSettings(geometry=geometry)
    kin = run_kinematics(walk, static=still, settings=settings.kinematics)
    t_kin = time.perf_counter()
    dyn = run_static_optimisation(kin, settings)
    t_so = time.perf_counter()
    contrib = compute_contributions(dyn)
    t_con = time.perf_counter()
    ds = static_dataset(dyn, settings)
    summary(dyn, ds, settings)
    contribution_summary(dyn, contrib)
    t_res = time.perf_counter()
    qp = float(np.sum(dyn.result.solve_time_s))
    print(
        f"  stages: read {t_read - tic:.3f} s, kinematics {t_kin - t_read:.3f} s, "
        f"dynamics+L+QP {t_so - t_kin:.3f} s (of which QP solves {qp:.3f} s), "
        f"contributions {1e3 * (t_con - t_so):.1f} ms ({len(contrib.contributor_names)} contributors), "
        f"results {t_res - t_con:.3f} s; total {t_res - tic:.3f} s for {dyn.frames.size} analysed of "
        f"{kin.result.q.shape[0]} frames"
    )


def _stage_inputs(path: Path, static: Path | None, copies: int, out: Path) -> int:
    """The inputs of ``build_problem`` for a trial (``copies`` > 1: its cycle tiled), saved
    to ``out`` (npz); returns the number of frames."""
    from musclecontrib.pipeline import static_problem

    trial = read_trial(path)
    if copies > 1:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_pipeline import tile_trial

        trial = tile_trial(trial, copies)
    kin = run_kinematics(trial, static=read_trial(static) if static else None)
    dyn = run_static_optimisation(kin, AnalysisSettings())
    problem = static_problem(dyn)
    np.savez(
        out,
        lever=dyn.lever_arms,
        k1=dyn.k1,
        z=dyn.z,
        g=dyn.mass_matrix,
        qddot=kin.qddot[dyn.frames],
        p=dyn.gravity,
        r=dyn.ground,
        names=np.array(kin.subject.model.forces_of_interest),
        max_force_n=problem.max_force_n,
        line_muscle_index=dyn.paths.geometry.line_muscle_index,
    )
    return int(dyn.frames.size)


def _stage_worker(inputs: Path, out: Path, runs: int) -> None:
    """In the tree of ``PYTHONPATH``: CPU time of ``build_problem`` and of the QP solve
    (fastest of ``runs``, after one warm-up), the solution saved to ``out`` (npz)."""
    from musclecontrib.optimisation import build_problem

    try:  # the command line's allocator settings, where the tree has them
        from musclecontrib.process import keep_freed_memory

        keep_freed_memory()
    except ImportError:
        pass
    d = dict(np.load(inputs))
    args = (d["lever"], d["k1"], d["z"], d["g"], d["qddot"], d["p"], d["r"], [str(n) for n in d["names"]])
    kwargs = {"max_force_n": d["max_force_n"], "line_muscle_index": d["line_muscle_index"]}
    best_build = best_qp = np.inf
    for _ in range(runs + 1):
        tic = time.process_time()
        problem = build_problem(*args, **kwargs)
        toc = time.process_time()
        result = solve_problem(problem, OptimisationSettings())
        best_build, best_qp = min(best_build, toc - tic), min(best_qp, time.process_time() - toc)
    x = np.concatenate([result.muscle_forces_n, result.forces_n], axis=1)
    np.savez(out, x=x, status=result.status, iterations=result.iterations, build_s=best_build, qp_s=best_qp)


def bench_stage_baseline(args: argparse.Namespace, trials: list[tuple[str, Path, Path | None]]) -> None:
    """This tree's static-optimisation stage against ``args.baseline``'s, paired subprocesses."""
    trees = {"baseline": Path(args.baseline).resolve(), "this": ROOT / "src"}
    print(f"stage (build_problem + batched QP), baseline {trees['baseline']} vs this tree, CPU ms per frame:")
    print(
        f"  {'trial':<24} {'frames':>6} {'build base':>10} {'build this':>10} {'ratio':>6} "
        f"{'QP base':>8} {'QP this':>8} {'ratio':>6} {'stage ratio':>11} {'max |dx| N':>11} {'same status/iter':>16}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for name, path, static in trials:
            copies = args.copies if static is None else 1
            label = f"{name} x{copies}" if copies > 1 else name
            inputs = Path(tmp) / f"{name}_inputs.npz"
            frames = _stage_inputs(path, static, copies, inputs)
            best: dict[str, list[float]] = {tree: [np.inf, np.inf] for tree in trees}
            for _ in range(args.rounds):
                for tree, src in trees.items():
                    env = {**os.environ, "PYTHONPATH": str(src)}
                    out = Path(tmp) / f"{name}_{tree}.npz"
                    command = [sys.executable, __file__, "--stage-worker", str(inputs), str(out)]
                    subprocess.run([*command, "--stage-runs", str(args.stage_runs)], env=env, check=True)
                    got = np.load(out)
                    best[tree] = [min(best[tree][0], float(got["build_s"])), min(best[tree][1], float(got["qp_s"]))]
            base, this = (np.load(Path(tmp) / f"{name}_{tree}.npz") for tree in trees)
            same = np.array_equal(base["status"], this["status"]) and np.array_equal(
                base["iterations"], this["iterations"]
            )
            (b_build, b_qp), (t_build, t_qp) = best["baseline"], best["this"]
            print(
                f"  {label:<24} {frames:>6d} {1e3 * b_build / frames:>10.4f} {1e3 * t_build / frames:>10.4f} "
                f"{b_build / t_build:>5.2f}x {1e3 * b_qp / frames:>8.4f} {1e3 * t_qp / frames:>8.4f} "
                f"{b_qp / t_qp:>5.2f}x {(b_build + b_qp) / (t_build + t_qp):>10.2f}x "
                f"{np.nanmax(np.abs(base['x'] - this['x'])):>11.2e} {str(same):>16}"
            )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--slsqp-frames", type=int, default=10, help="frames solved by SLSQP (about 6 s each)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each solver (the best is kept)")
    parser.add_argument("--baseline", type=Path, help="source tree to time the stage against (then only that)")
    parser.add_argument("--copies", type=int, default=5, help="with --baseline: gait2.mat's cycle tiled so often")
    parser.add_argument("--rounds", type=int, default=3, help="with --baseline: alternations of the two trees")
    parser.add_argument("--stage-runs", type=int, default=5, help="with --baseline: runs per subprocess (fastest)")
    parser.add_argument("--stage-worker", nargs=2, type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.stage_worker is not None:
        _stage_worker(*args.stage_worker, args.stage_runs)
        return 0
    trials = _trials(args.data)
    if not trials:
        print(f"no reference data under {args.data}: nothing to benchmark")
        return 0
    if args.baseline is not None:
        bench_stage_baseline(args, trials)
        return 0
    for name, path, static in trials:
        for geometry in ("tlem2", "delp1990"):
            print(f"{name}, {geometry}:")
            kin = run_kinematics(read_trial(path), static=read_trial(static) if static else None)
            dyn = run_static_optimisation(kin, AnalysisSettings(geometry=geometry))
            bench_solvers(dyn, args.slsqp_frames, args.repeat)
            bench_stages(path, static, geometry)
    return 0


if __name__ == "__main__":
    sys.exit(main())
