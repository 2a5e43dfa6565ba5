"""Peak memory and time of ``musclecontrib analyse`` on long trials (issue 21.6).

gait2.mat's cycle tiled N× (:func:`bench_pipeline.tile_mat`: each copy shifted by the
stride, so the walk goes on along the walkway; 300× is 30,601 frames, a 5-minute trial
at 100 Hz), each analysed by the command line in a new process; its peak resident
memory (``ru_maxrss`` of that process, from ``os.wait4``) and wall time are printed
with the marginal time per frame from the previous row (linear time: the same figure
on every row), with their ratios to the first run of the same invocation, and, with ``--baseline SRC``, to
the same trials analysed by another source tree (``PYTHONPATH=SRC``) in the same run.

    python benchmarks/bench_memory.py                      # 1×, 20×, 300×
    python benchmarks/bench_memory.py --copies 1 20 --baseline /path/to/old/src

Goals of issue 21: 300× within 1.5 GB peak, time linear in the frames. Run on demand;
nothing here is asserted.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_pipeline import tile_mat  # noqa: E402  (the benchmarks' own helper, beside this file)

ROOT = Path(__file__).resolve().parents[1]


def run_analyse(trial: Path, out: Path, src: Path | None) -> tuple[float, float]:
    """Wall seconds and peak resident memory (MiB) of one ``analyse`` process."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    command = [sys.executable, "-m", "musclecontrib.cli", "analyse", str(trial), "--out", str(out)]
    tic = time.perf_counter()
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    elapsed = time.perf_counter() - tic
    stderr = process.stderr.read().decode() if process.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"analyse of {trial} failed: {stderr.strip().splitlines()[-1:]}")
    return elapsed, usage.ru_maxrss / 1024.0  # Linux: KiB


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, nargs="+", default=[1, 20, 300])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--baseline", type=Path, default=None, help="another tree's src/ to run beside this one")
    args = parser.parse_args()
    source = args.data / "moissenet_example" / "gait2.mat"
    if not source.is_file():
        raise SystemExit(f"skipped: {source} is absent (the reference data, ../shared/data)")
    trees: list[tuple[str, Path | None]] = [("this tree", ROOT / "src")]
    if args.baseline is not None:
        trees.append(("baseline", args.baseline))
    print(f"load {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(
        f"{'tree':10s} {'copies':>6s} {'frames':>7s} {'s':>8s} {'marginal ms/frame':>18s} {'peak MiB':>9s} "
        f"{'s vs first':>11s} {'peak vs first':>14s}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        trials = {}
        for copies in args.copies:
            trials[copies] = (
                folder / f"gait2_x{copies}.mat",
                tile_mat(source, folder / f"gait2_x{copies}.mat", copies),
            )
        for name, src in trees:
            first: tuple[float, float] | None = None
            previous: tuple[float, int] | None = None
            for copies, (trial, frames) in trials.items():
                seconds, peak = run_analyse(trial, folder / f"out_{name}_{copies}", src)
                marginal = "" if previous is None else f"{1e3 * (seconds - previous[0]) / (frames - previous[1]):.3f}"
                first = first or (seconds, peak)
                previous = (seconds, frames)
                print(
                    f"{name:10s} {copies:6d} {frames:7d} {seconds:8.2f} {marginal:>18s} {peak:9.0f} "
                    f"{seconds / first[0]:11.2f} {peak / first[1]:14.2f}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
