"""How far ``analyse``'s results move when the lever arms move by rounding only.

Run on demand (not a test), with any source tree on ``PYTHONPATH``::

    PYTHONPATH=src python tools/lever_arm_ulp.py TRIAL OUT_DIR [--seed 1]
    python tools/compare_results.py REFERENCE/results.nc OUT_DIR/results.nc

Runs the default analysis of TRIAL (no static trial) with every non-zero entry of the
lever-arm matrix L moved by one unit in the last place, up or down at random, and
writes OUT_DIR/results.nc. Compared with the unperturbed results.nc of the same tree it
gives the noise floor of the results against rounding-level changes of L (the batched
QP's answer is only determined to its stopping tolerance).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from musclecontrib.io import read_trial
from musclecontrib.model import muscles
from musclecontrib.pipeline import AnalysisSettings, analyse


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trial", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    original = muscles.lever_arms

    def perturbed(q, pelvis_q, paths):  # type: ignore[no-untyped-def]
        lever = original(q, pelvis_q, paths)
        up = rng.random(lever.shape) < 0.5
        moved = np.where(up, np.nextafter(lever, np.inf), np.nextafter(lever, -np.inf))
        return np.where(lever != 0.0, moved, 0.0)

    muscles.lever_arms = perturbed  # the pipeline imports it from the package at call time
    analyse(read_trial(args.trial), None, AnalysisSettings(), args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
