"""Benchmark: the paper's figure set per limb (what ``analyse --figures`` writes), this
tree against a baseline version of ``musclecontrib/report/figures.py``, in one process.

Run on demand (not a test):

    python benchmarks/bench_figures.py [--data ../shared/data] [--repeats 3] [--baseline REV]
                                       [--out DIR]

For each trial (gait2.mat; Schreiber's ``2014001_C1_01.c3d`` with its static trial,
when present) the pipeline runs once (kinematics, static optimisation, contributions
pooled into muscles); then, alternating between the two implementations, the figure
set is drawn and written as ``analyse --figures`` writes it: ``comparison.png``
(Fig. 1) and one PNG per group of the paper's Figs. 2–7, 120 dpi
(:func:`musclecontrib.report.figures.write_paper_figures`, or for an older baseline
the same calls as its pipeline made). The fastest of ``--repeats`` runs of each is
kept (after a garbage collection, outside the timing) and their ratio printed. The
baseline is ``figures.py`` at git revision
``--baseline`` (default :data:`BASELINE_REV`, the version before the fixed layout),
loaded from ``git show`` as a separate module beside this tree's package; the rest of
the package is this tree's, so only the figure code differs. The machine's load
average is printed before and after: on a shared machine only ratios measured in the
same run are comparable. ``--out`` keeps the PNGs of both (``DIR/new``, ``DIR/old``).
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
#: figures.py before the fixed layout (constrained layout, two draws per PNG).
BASELINE_REV = "0a39f7a"


def _load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def baseline_module(rev: str) -> ModuleType:
    """``src/musclecontrib/report/figures.py`` at git revision ``rev`` as a module."""
    source = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:src/musclecontrib/report/figures.py"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    folder = Path(tempfile.mkdtemp(prefix="bench_figures_"))
    path = folder / "baseline_figures.py"
    path.write_text(source, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("baseline_figures", path)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def writer(module: ModuleType) -> Callable[[Any, Any, Path], None]:
    """The module's way of writing the ``--figures`` set into a folder."""
    if hasattr(module, "write_paper_figures"):
        return lambda pooled, dyn, out: module.write_paper_figures(pooled, dyn, out, dpi=120)

    def old(pooled: Any, dyn: Any, out: Path) -> None:  # what pipeline.py did before write_paper_figures
        module.save_figure(module.plot_comparison_panels(pooled, dyn), out / "comparison.png", dpi=120)
        for group, fig in module.plot_paper_figures(pooled, dyn).items():
            module.save_figure(fig, out / f"{group}.png", dpi=120)

    return old


def cases(data: Path) -> dict[str, tuple[Any, Any]]:
    from musclecontrib.contributions import compute_contributions, muscle_contributions
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import run_kinematics, run_static_optimisation

    found: dict[str, tuple[Any, Any]] = {}
    gait2 = data / "moissenet_example" / "gait2.mat"
    walk, static = data / "schreiber2019" / "2014001_C1_01.c3d", data / "schreiber2019" / "2014001_ST.c3d"
    for name, trial, stat in (("gait2.mat", gait2, None), ("schreiber 2014001_C1_01", walk, static)):
        if not trial.exists():
            print(f"{trial}: absent, skipped")
            continue
        kin = run_kinematics(read_trial(trial), static=read_trial(stat) if stat and stat.exists() else None)
        dyn = run_static_optimisation(kin)
        found[name] = (muscle_contributions(compute_contributions(dyn), dyn), dyn)
    return found


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", default=BASELINE_REV, help="git revision of the baseline figures.py")
    parser.add_argument("--out", type=Path, default=None, help="keep the PNGs here (new/, old/)")
    args = parser.parse_args(argv)

    import musclecontrib.report.figures as new_module

    implementations = {"new": writer(new_module), "old": writer(baseline_module(args.baseline))}
    print(f"load average before: {_load()}")
    print(f"baseline: figures.py at {args.baseline}; new: {new_module.__file__}")
    for name, (pooled, dyn) in cases(args.data).items():
        best = {k: float("inf") for k in implementations}
        with tempfile.TemporaryDirectory() as tmp:
            for k, write in implementations.items():  # warm-up (font cache, imports)
                write(pooled, dyn, Path(tmp) / k)
            for _ in range(args.repeats):
                for k, write in implementations.items():
                    out = (args.out / k) if args.out else Path(tmp) / k
                    gc.collect()  # the other implementation's garbage is not this one's cost
                    start = time.perf_counter()
                    write(pooled, dyn, out / name.split()[0])
                    best[k] = min(best[k], time.perf_counter() - start)
        print(
            f"{name:26s} new {best['new']:.3f} s per limb, old {best['old']:.3f} s per limb, "
            f"old/new = {best['old'] / best['new']:.1f}×"
        )
    print(f"load average after: {_load()}")


if __name__ == "__main__":
    sys.exit(main())
