"""Benchmark: the contributions of every line of action (METHOD.md §7).

Run on demand (not a test):

    python benchmarks/bench_contributions.py [--data ../shared/data] [--repeat 7]
    python benchmarks/bench_contributions.py --baseline BASE/src [--pairs 5] [--copies 5]

For each trial (gait2.mat and the Schreiber walk, TLEM 2.0, the default settings) it
times :func:`musclecontrib.contributions.compute_contributions` — every line, gravity,
the motion and its support part, on all analysed frames — and, as the baseline in the
same process, a straightforward per-frame implementation of the same equations (one
``numpy.linalg`` SVD/pseudo-inverse per frame and per matrix, a Python loop over frames,
as one would first write it from METHOD.md). It checks that the two agree, then prints
the median time of each, their ratio, the time per frame and the peak memory of the
vectorised call (tracemalloc). The issue's goal: ≤ 50 ms for a cycle with TLEM 2.0.

With ``--baseline BASE/src`` (e.g. an export of ``main``'s ``src``) it times instead, in
processes that alternate between that tree and this one (``PYTHONPATH``), the stage's
CPU time (``time.process_time``, fastest of ``--repeat``) per frame: the dynamics of a
chunk as :func:`musclecontrib.pipeline_optimisation._solve_frames` computes them (``G``, ``P``,
``R``, the split of ``K`` and ``Z = null(K2)``; not the QP's problem), ``null_space``
alone, :func:`compute_contributions` and the pooling into muscles, on gait2.mat's cycle
tiled ``--copies`` times (``bench_pipeline.tile_trial``) and the Schreiber walk. It
prints the median over ``--pairs`` pairs of each tree's ms per frame and of the
ratios base / this (paired: the machine is shared). Each process first calls
:func:`musclecontrib.process.keep_freed_memory`, as the command line does.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from musclecontrib.contributions import ContributionSettings, compute_contributions, metric_factors
from musclecontrib.dynamics import com_wrench_matrix, cop_wrench_matrix
from musclecontrib.io import read_trial
from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_static_optimisation import _trials  # noqa: E402  (the same reference trials)

ROOT = Path(__file__).resolve().parents[1]


def per_frame_baseline(dyn, settings: ContributionSettings) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    """METHOD.md §7 steps 1–2 frame by frame (the metric's ``N`` of each frame): the ground wrench and λ1 of every line
    and of gravity, ``(n, n_lines + 1, 6)`` and ``(n, n_lines + 1, n_forces)``."""
    kin, subject = dyn.kinematics, dyn.kinematics.subject
    q = kin.result.q[dyn.frames]
    n, n_lines = dyn.frames.size, dyn.lever_arms.shape[2]
    n_forces = dyn.k1.shape[1]
    metric = metric_factors(settings, q, subject.model, subject.inertia, kin.trial.vertical).n  # x = N·y per frame
    wrench = np.zeros((n, n_lines + 1, 6))
    forces = np.zeros((n, n_lines + 1, n_forces))
    for k in range(n):
        z, k1 = dyn.z[k], dyn.k1[k]
        c = z.T @ k1.T
        c_pinv = np.linalg.pinv(c)
        u = np.linalg.svd(c, full_matrices=True)[0]
        z_k = z @ u[:, n_forces:]
        h = cop_wrench_matrix(q[k : k + 1], dyn.cop_m[k : k + 1])[0] if dyn.stance[k] else np.zeros((48, 6))
        lg = com_wrench_matrix(q[k : k + 1], subject.model, subject.inertia)[0]
        a = np.hstack([-(z_k.T @ h), z_k.T @ lg])
        solve = metric[k] @ np.linalg.pinv(a @ metric[k])
        if not dyn.stance[k]:
            solve[:6] = 0.0
        b = np.column_stack([dyn.lever_arms[k] * dyn.result.muscle_forces_n[k], dyn.gravity])
        x = solve @ (z_k.T @ b)
        w, y = x[:6], x[6:]
        lam = c_pinv @ (z.T @ (lg @ y - b - h @ w))
        wrench[k], forces[k] = w.T, lam.T
    return wrench, forces


def _median_time(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


STAGES = ("dynamics", "null_space", "contributions", "pooling")


def _fastest(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def _trial_times(kin, dyn, analysis: AnalysisSettings, repeat: int) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """Seconds of each of :data:`STAGES` on one trial (fastest of ``repeat``)."""
    from musclecontrib import dynamics
    from musclecontrib.contributions import muscle_contributions

    model, subject = kin.subject.model, kin.subject
    q, pelvis_q = kin.result.q[dyn.frames], kin.pelvis_q[dyn.frames]
    cop = np.where(dyn.stance[:, None], dyn.cop_m, np.nan)
    wrench = np.nan_to_num(dyn.wrench)

    def chunk_dynamics() -> None:  # pipeline_optimisation._solve_frames' "dynamics" but the QP's problem
        dynamics.mass_matrix(model, subject.inertia)
        dynamics.gravity_forces(model, subject.inertia, kin.trial.gravity_m_s2)
        dynamics.ground_reaction_forces(q, cop, wrench[:, :3], wrench[:, 3:])
        _, k2, _, _ = dynamics.split_constraints(model, q, pelvis_q)
        dynamics.null_space(k2)

    k2 = dynamics.split_constraints(model, q, pelvis_q)[1]
    contrib = compute_contributions(dyn, analysis.contributions)
    return {
        "dynamics": _fastest(chunk_dynamics, repeat),
        "null_space": _fastest(lambda: dynamics.null_space(k2), repeat),
        "contributions": _fastest(lambda: compute_contributions(dyn, analysis.contributions), repeat),
        "pooling": _fastest(lambda: muscle_contributions(contrib, dyn), repeat),
    }


def stage_times(data: Path, copies: int, repeat: int) -> dict[str, dict[str, float]]:
    """ms per frame of each of :data:`STAGES` (fastest of ``repeat``, CPU time) with the
    ``musclecontrib`` on ``sys.path``, per trial."""
    from bench_pipeline import tile_trial

    out: dict[str, dict[str, float]] = {}
    for name, path, static in _trials(data):
        trial = read_trial(path)
        label = name
        if static is None:
            trial, label = tile_trial(trial, copies), f"{name} x{copies}"
        analysis = AnalysisSettings()
        kin = run_kinematics(trial, static=read_trial(static) if static else None, settings=analysis.kinematics)
        dyn = run_static_optimisation(kin, analysis)
        seconds = _trial_times(kin, dyn, analysis, repeat)
        out[f"{label} ({dyn.frames.size} frames)"] = {k: 1e3 * v / dyn.frames.size for k, v in seconds.items()}
    return out


def paired(baseline: Path, data: Path, copies: int, repeat: int, pairs: int) -> int:
    """Alternate ``--worker`` processes of the baseline tree and this one; print medians."""
    import json
    import os
    import subprocess

    runs: dict[str, list[dict[str, dict[str, float]]]] = {"base": [], "this": []}
    trees = {"base": baseline.resolve(), "this": ROOT / "src"}
    print(f"load average before: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for _ in range(pairs):
        for tag, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=str(tree))
            cmd = [sys.executable, __file__, "--worker", "--data", str(data), "--copies", str(copies)]
            done = subprocess.run([*cmd, "--repeat", str(repeat)], env=env, capture_output=True, text=True, check=True)
            runs[tag].append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f"load average after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'trial':28s} {'stage':14s} {'base ms/frame':>14s} {'this ms/frame':>14s} {'ratio (min-max)':>20s}")
    for trial in runs["base"][0]:
        for stage in STAGES:
            base = [r[trial][stage] for r in runs["base"]]
            this = [r[trial][stage] for r in runs["this"]]
            ratios = [b / t for b, t in zip(base, this, strict=True)]
            print(
                f"{trial:28s} {stage:14s} {statistics.median(base):14.4f} {statistics.median(this):14.4f} "
                f"{statistics.median(ratios):9.2f}x ({min(ratios):.2f}-{max(ratios):.2f})"
            )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--baseline", type=Path, help="a source tree (its src) to time against, paired")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--copies", type=int, default=5, help="gait2.mat's cycle tiled this many times")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        import json

        try:  # as the command line runs (musclecontrib.cli.main): freed memory is reused
            from musclecontrib.process import keep_freed_memory

            keep_freed_memory()
        except ImportError:
            pass
        print(json.dumps(stage_times(args.data, args.copies, args.repeat)))
        return 0
    if args.baseline is not None:
        return paired(args.baseline, args.data, args.copies, args.repeat, args.pairs)
    trials = _trials(args.data)
    if not trials:
        print(f"no reference data in {args.data}: nothing to benchmark", file=sys.stderr)
        return 1
    settings = ContributionSettings()
    print(
        f"{'trial':15s} {'frames':>6s} {'contributors':>12s} {'vectorised ms':>14s} {'per frame ms':>13s} "
        f"{'loop baseline ms':>17s} {'speed-up':>9s} {'peak MiB':>9s} {'max |diff| N':>13s}"
    )
    for name, path, static in trials:
        analysis = AnalysisSettings(geometry="tlem2")
        kin = run_kinematics(
            read_trial(path), static=read_trial(static) if static else None, settings=analysis.kinematics
        )
        dyn = run_static_optimisation(kin, analysis)
        contrib = compute_contributions(dyn, settings)  # warm-up (imports, caches)
        w_ref, l_ref = per_frame_baseline(dyn, settings)
        ok = contrib.computed
        diff = max(
            float(np.max(np.abs(contrib.wrench[ok, :-1] - w_ref[ok]))),
            float(np.max(np.abs(contrib.forces_n[ok, :-1] - l_ref[ok]))),
        )
        fast = _median_time(lambda dyn=dyn: compute_contributions(dyn, settings), args.repeat)
        slow = _median_time(lambda dyn=dyn: per_frame_baseline(dyn, settings), max(1, args.repeat // 3))
        tracemalloc.start()
        compute_contributions(dyn, settings)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        n = dyn.frames.size
        print(
            f"{name:15s} {n:6d} {contrib.n_contributors:12d} {1e3 * fast:14.1f} {1e3 * fast / n:13.3f} "
            f"{1e3 * slow:17.1f} {slow / fast:8.1f}x {peak:9.1f} {diff:13.2e}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
