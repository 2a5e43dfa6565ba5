"""Diagnostic: how close the batched solver's solutions are to the exact ones, per variant.

Run on demand (not a test; needs mpmath, a test dependency):

    PYTHONPATH=src python benchmarks/qp_finish_accuracy.py [--data ../shared/data] [--geometry tlem2]
        [--copies 1] [--every 1] [--variant OTHER_qp_batched.py ...] TRIAL [STATIC]

TRIAL (and the optional static trial) relative to ``--data``; ``--copies`` > 1 tiles its
cycle (``bench_pipeline.tile_trial``). The QPs are built as the pipeline builds them
(default settings), solved by this tree's :func:`musclecontrib.qp_batched.solve_sequence`
and by that of each ``--variant`` file (e.g. ``git show main:src/musclecontrib/qp_batched.py``),
and on every ``--every``-th frame each solution is compared with the QP solved in 60-digit
arithmetic on its active set (``tests/test_qp_batched.py::_exact_kkt``). Prints, per
solver, the median, 90th percentile and largest distance (N), whether KKT holds exactly
on every set, and whether the active sets and iterations are those of this tree's.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_qp_batched import _exact_kkt

from musclecontrib import qp_batched
from musclecontrib.io import read_trial
from musclecontrib.pipeline import run_kinematics, run_static_optimisation, static_problem
from musclecontrib.settings import AnalysisSettings


def _load(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"variant_{path.stem}_{abs(hash(path))}", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trial")
    parser.add_argument("static", nargs="?")
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--geometry", default="tlem2")
    parser.add_argument("--copies", type=int, default=1)
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--variant", type=Path, action="append", default=[])
    args = parser.parse_args()
    trial = read_trial(args.data / args.trial)
    if args.copies > 1:
        from bench_pipeline import tile_trial

        trial = tile_trial(trial, args.copies)
    static = read_trial(args.data / args.static) if args.static else None
    kin = run_kinematics(trial, static=static)
    problem = static_problem(run_static_optimisation(kin, AnalysisSettings(geometry=args.geometry)))
    qp = (problem.a_eq, problem.b_eq, problem.weights, problem.lower, problem.upper)
    solvers = {"this tree": qp_batched, **{str(path): _load(path) for path in args.variant}}
    out = {name: module.solve_sequence(*qp) for name, module in solvers.items()}
    ref = out["this tree"]
    frames = np.arange(0, problem.n_frames, args.every)
    print(f"{args.trial} x{args.copies}, {args.geometry}: {frames.size} of {problem.n_frames} frames")
    for name, result in out.items():
        distance, holds = [], True
        sets = np.array_equal(result.x > problem.lower, ref.x > problem.lower)
        for frame in frames:
            exact, kkt, _ = _exact_kkt(problem, int(frame), result.x[frame])
            distance.append(np.max(np.abs(result.x[frame] - exact)))
            holds &= kkt
        d = np.array(distance)
        print(
            f"  {name}: |x − x_exact| N median {np.median(d):.1e}, 90% {np.quantile(d, 0.9):.1e}, "
            f"max {d.max():.1e} (frame {frames[d.argmax()]}); exact KKT on every set {holds}; "
            f"active sets as this tree's {sets}, iterations {np.array_equal(result.iterations, ref.iterations)}"
        )


if __name__ == "__main__":
    main()
