"""Profile the whole ``analyse`` of gait2.mat's cycle tiled N× (pyinstrument call tree).

Run on demand (not a test; ``pip install pyinstrument``):

    python benchmarks/profile_analyse.py [--copies 5] [--data ../shared/data]

Point ``PYTHONPATH`` at another source tree (e.g. an export of ``main``'s ``src``) to
profile it with the same trial: the script uses ``musclecontrib.pipeline.analyse``, or
the older ``musclecontrib.cli.run_analysis``. One warm-up run on the one-cycle trial
comes first (imports and first-use costs are not profiled).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--copies", type=int, default=5)
    args = parser.parse_args(argv)
    gait2 = args.data / "moissenet_example" / "gait2.mat"
    if not gait2.exists():
        print(f"reference data absent ({gait2})")
        return 0
    try:
        from pyinstrument import Profiler
    except ImportError:
        print("pyinstrument not installed (pip install pyinstrument)")
        return 0
    from bench_pipeline import tile_trial

    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings

    try:
        from musclecontrib.pipeline import analyse

        def run(trial, out):  # type: ignore[no-untyped-def]
            return analyse(trial, None, AnalysisSettings(), out)
    except ImportError:
        from musclecontrib.cli import run_analysis

        def run(trial, out):  # type: ignore[no-untyped-def]
            return run_analysis(trial, None, AnalysisSettings(), out, show_progress=False)

    import musclecontrib

    walk = read_trial(gait2)
    trial = tile_trial(walk, args.copies)
    with tempfile.TemporaryDirectory() as tmp:
        run(walk, Path(tmp) / "warm")
        profiler = Profiler(interval=0.002)
        tic = time.perf_counter()
        profiler.start()
        data = run(trial, Path(tmp) / "run")
        profiler.stop()
        wall = time.perf_counter() - tic
    print(
        f"{musclecontrib.__file__}: {data['qp']['frames']} frames in {wall:.3f} s; "
        f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    print(profiler.output_text(unicode=False, color=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
