"""Benchmark: the contributions of every line of action (METHOD.md §7).

Run on demand (not a test):

    python benchmarks/bench_contributions.py [--data ../shared/data] [--repeat 7]

For each trial (gait2.mat and the Schreiber walk, TLEM 2.0, the default settings) it
times :func:`musclecontrib.contributions.compute_contributions` — every line, gravity,
the motion and its support part, on all analysed frames — and, as the baseline in the
same process, a straightforward per-frame implementation of the same equations (one
``numpy.linalg`` SVD/pseudo-inverse per frame and per matrix, a Python loop over frames,
as one would first write it from METHOD.md). It checks that the two agree, then prints
the median time of each, their ratio, the time per frame and the peak memory of the
vectorised call (tracemalloc). The issue's goal: ≤ 50 ms for a cycle with TLEM 2.0.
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args(argv)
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
