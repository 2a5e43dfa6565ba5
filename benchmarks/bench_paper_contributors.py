"""Benchmark: the paper's statements on the main contributors, and the EMG concordance.

Run on demand (not a timed test), from a clean clone:

    python benchmarks/bench_paper_contributors.py [--data ../shared/data] [--out bench-paper-contributors]
                                                  [--variants default muscle activation2] [--force]

It analyses the authors' example trial (``DATA/moissenet_example/gait2.mat`` with its
``emg.mat``) with ``musclecontrib analyse`` (a subprocess, as a user would) once per
variant of :data:`VARIANTS` (label → extra ``analyse`` options), reads each
``summary.json`` and checks the statements of ``DATA/moissenet_example/paper_contributors.json``
(Moissenet et al. 2017, Results and Discussion: 44 (force, part of the cycle, muscle
group) statements) with :func:`musclecontrib.validation.paper_statements`: a statement is
met when one muscle of the group is among the force's six largest contributors of that
sign (``any``: either sign) with its peak inside the window. It prints one row per
statement (✓ met, · not met, per variant), the number met per variant and the EMG
concordance (``summary.json`` → ``emg_concordance_percent``: METHOD.md §8, % of the
cycle where the estimated force and the EMG envelope are both on or both off) and the
failed QP frames; it writes ``OUT/paper_contributors.json``. Without the data it says
so and exits 0. The counts are reported, never tuned for.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))  # this checkout's package, as the analyses it runs

from variants import VARIANTS, run_analyse  # noqa: E402  (benchmarks/variants.py: one table for both benchmarks)


def _data_dir(given: str | None) -> Path:
    if given:
        return Path(given)
    env = os.environ.get("MUSCLECONTRIB_SHARED_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def run_variant(
    trial: Path, emg: Path | None, out: Path, options: list[str], *, force: bool = False
) -> tuple[dict[str, Any], float]:
    """``analyse`` the trial with ``options`` into ``out`` (reused unless ``force``);
    its ``summary.json`` and the run time, s (0 when reused)."""
    summary = out / "summary.json"
    elapsed = run_analyse(
        trial, out, options + (["--emg", str(emg)] if emg is not None else []), done_when=summary.name, force=force
    )
    return json.loads(summary.read_text()), elapsed


def failed_frames(summary: dict[str, Any]) -> int:
    """Frames whose QP failed, from ``summary.json``'s ``qp`` entry."""
    qp = summary.get("qp", {})
    for key in ("failed_frames", "failed"):
        if key in qp:
            value = qp[key]
            return len(value) if isinstance(value, list) else int(value)
    return -1


def print_table(
    table: dict[str, Any], checked: dict[str, list[dict[str, Any]]], summaries: dict[str, dict[str, Any]]
) -> None:
    """Per statement: met (✓) or not (·) per variant; then the totals, EMG and failures."""
    labels = list(checked)
    width = max(8, *(len(label) for label in labels)) + 1
    print(f"\n== paper statements ({table.get('rule', '')})")
    print(f"{'force':<36} {'window %':>9} {'sign':>8} {'group':<24}" + "".join(f"{label:>{width}}" for label in labels))
    first = checked[labels[0]]
    for k, entry in enumerate(first):
        lo, hi = entry["window_percent"]
        cells = "".join(f"{('✓' if checked[label][k]['met'] else '·'):>{width}}" for label in labels)
        window = f"{lo:.0f}-{hi:.0f}"
        print(f"{entry['force']:<36} {window:>9} {entry['sign']:>8} {entry['group']:<24}" + cells)
    n = len(first)
    met = {label: f"{sum(e['met'] for e in checked[label])}/{n}" for label in labels}
    print(f"{'statements met':<80}" + "".join(f"{met[label]:>{width}}" for label in labels))

    def emg(label: str) -> str:
        value = summaries[label].get("emg_concordance_percent")
        return f"{value['mean']:.1f}" if value else "n/a"

    print(f"{'EMG concordance (%)':<80}" + "".join(f"{emg(label):>{width}}" for label in labels))
    print(f"{'failed QP frames':<80}" + "".join(f"{failed_frames(summaries[label]):>{width}}" for label in labels))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--data", default=None, help="reference data folder (default ../shared/data or $MUSCLECONTRIB_SHARED_DATA)"
    )
    parser.add_argument("--out", default="bench-paper-contributors", help="folder for the analyses and the JSON")
    parser.add_argument(
        "--variants", nargs="+", default=["default"], help=f"labels of VARIANTS ({', '.join(VARIANTS)})"
    )
    parser.add_argument("--force", action="store_true", help="rerun analyses already in --out")
    args = parser.parse_args(argv)

    from musclecontrib.validation import paper_statements

    folder = _data_dir(args.data) / "moissenet_example"
    trial, emg, statements = folder / "gait2.mat", folder / "emg.mat", folder / "paper_contributors.json"
    if not trial.exists() or not statements.exists():
        print(
            f"bench_paper_contributors: skipped: no {trial.name} or {statements.name} in {folder} "
            "(set --data or MUSCLECONTRIB_SHARED_DATA)"
        )
        return 0
    labels = [v for part in args.variants for v in part.split(",") if v.strip()]
    unknown = [v for v in labels if v not in VARIANTS]
    if unknown:
        print(
            f"bench_paper_contributors: unknown variant(s) {', '.join(unknown)}; known: {', '.join(VARIANTS)}",
            file=sys.stderr,
        )
        return 2
    table = json.loads(statements.read_text())
    out = Path(args.out)
    checked: dict[str, list[dict[str, Any]]] = {}
    summaries: dict[str, dict[str, Any]] = {}
    for label in labels:
        summary, seconds = run_variant(
            trial,
            emg if emg.exists() else None,
            out / re.sub(r"[^A-Za-z0-9]+", "_", label),
            VARIANTS[label],
            force=args.force,
        )
        summaries[label] = summary
        checked[label] = paper_statements(summary["top_contributors"], table)
        print(
            f"{label:<16} {sum(e['met'] for e in checked[label])}/{len(checked[label])} statements met  "
            f"({seconds:.0f} s)",
            flush=True,
        )
    print_table(table, checked, summaries)
    everything = {
        "trial": trial.name,
        "variants": {
            label: {
                "options": VARIANTS[label],
                "met": sum(e["met"] for e in checked[label]),
                "statements": checked[label],
                "emg_concordance_percent": summaries[label].get("emg_concordance_percent"),
                "failed_frames": failed_frames(summaries[label]),
            }
            for label in labels
        },
    }
    out.mkdir(parents=True, exist_ok=True)
    from musclecontrib.io.writers import write_atomic

    target = out / "paper_contributors.json"
    write_atomic(target, lambda tmp: Path(tmp).write_text(json.dumps(everything, indent=1)))
    print(f"results    {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
