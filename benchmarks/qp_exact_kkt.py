"""Diagnostic: which QP solution is right where the batched solver and DAQP disagree.

Run on demand (not a test; needs mpmath, a test dependency):

    PYTHONPATH=src python benchmarks/qp_exact_kkt.py [--data ../shared/data] [--geometry tlem2] TRIAL [STATIC]

TRIAL (and the optional static trial) relative to ``--data``. For every frame where the
batched solution (default settings: DAQP then quadprog as fallbacks) and DAQP's differ by
more than 1e-6 N, the QP is solved in 60-digit arithmetic on each solution's active set
(``tests/test_qp_batched.py::_exact_kkt``) and the script prints, per frame, the
distance of the batched, DAQP and quadprog solutions to the exact solution on the
batched active set, whether KKT holds exactly on each solver's active set, the equality
residuals (N), and cond(B_F·B_Fᵀ) of the row-equilibrated active-set system; then a
summary line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_qp_batched import _exact_kkt, _quadprog, _real_problem, _x

from musclecontrib.optimisation import OptimisationSettings, solve_problem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trial")
    parser.add_argument("static", nargs="?")
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--geometry", default="tlem2")
    args = parser.parse_args()
    problem = _real_problem(args.data / args.trial, args.data / args.static if args.static else None, args.geometry)
    daqp = solve_problem(problem, OptimisationSettings(solver="daqp", fallback_solver=None))
    batched = solve_problem(problem, OptimisationSettings(solver="batched"))
    x, xd = _x(batched), _x(daqp)
    diff = np.max(np.abs(x - xd), axis=1)
    rows = []
    for k in np.flatnonzero(~(diff <= 1e-6)):
        xq = np.maximum(_quadprog(problem, k), problem.lower)
        exact, ok_b, cond = _exact_kkt(problem, k, x[k])
        _, ok_d, _ = _exact_kkt(problem, k, np.maximum(xd[k], problem.lower))
        _, ok_q, _ = _exact_kkt(problem, k, xq)
        res_q = float(np.max(np.abs(problem.a_eq[k] @ xq - problem.b_eq[k])))
        dist = [float(np.max(np.abs(v - exact))) for v in (x[k], xd[k], xq)]
        rows.append((k, *dist, ok_b, ok_d, ok_q, cond))
        print(
            f"frame {k}: |x−x_exact| batched {dist[0]:.1e} daqp {dist[1]:.1e} quadprog {dist[2]:.1e} N; "
            f"KKT exact batched {ok_b} daqp {ok_d} quadprog {ok_q}; "
            f"residual batched {batched.equality_residual_n[k]:.1e} "
            f"daqp {daqp.equality_residual_n[k]:.1e} quadprog {res_q:.1e} N; "
            f"cond {cond:.1e}; {batched.status[k]}"
        )
    print(
        f"{args.trial} {args.geometry}: {problem.n_frames} frames, {len(rows)} differ from DAQP by > 1e-6 N; "
        f"batched failed {batched.failed_frames.size}, handed over {batched.fallback_frames.size}, "
        f"max residual {np.nanmax(batched.equality_residual_n):.1e} N "
        f"(DAQP {np.nanmax(daqp.equality_residual_n):.1e} N)"
    )
    if rows:
        r = np.array(rows, dtype=float)
        print(
            f"  on those frames max |x−x_exact|: batched {r[:, 1].max():.1e}, daqp {r[:, 2].max():.1e}, quadprog "
            f"{r[:, 3].max():.1e} N; exact KKT fails on the active set of batched {int((r[:, 4] == 0).sum())}, "
            f"daqp {int((r[:, 5] == 0).sum())}, quadprog {int((r[:, 6] == 0).sum())} frames; "
            f"cond {r[:, 7].min():.1e}–{r[:, 7].max():.1e}"
        )


if __name__ == "__main__":
    main()
