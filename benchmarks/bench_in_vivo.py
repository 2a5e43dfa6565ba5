"""Benchmark: estimated against in-vivo tibiofemoral contact forces (Knee Grand Challenge).

Run on demand (not a timed test), from a clean clone:

    python benchmarks/bench_in_vivo.py [--data ../shared/data] [--out bench-in-vivo]
                                       [--variants default,delp1990] [--figures docs/figures]

For every Grand Challenge trial (``DATA/grand_challenge/*.mat``: two participants with an
instrumented knee prosthesis, the medial and lateral contact forces measured frame by
frame) and every variant of :data:`VARIANTS` it runs ``musclecontrib analyse`` (a
subprocess, exactly as a user would), reads ``results.nc`` and computes the metrics of
:mod:`musclecontrib.validation`: RMSE over the cycle and over stance (medial, lateral,
total; BW and N), the errors of the first and second stance peaks (BW and % of the
cycle), Pearson r and R². It prints, per trial and as mean ± SD over trials, the
default variant in full, then one table of the variants side by side; it writes
``OUT/metrics.json`` and one figure per participant
(measured vs estimated medial and lateral contact over the cycle, mean ± SD band of the
trials, one curve per variant) into ``--figures``. Without the data it says so and exits 0.

Goals of issue 13 (reported, never tuned for): medial and lateral RMSE ≤ 0.35 BW over
the cycle (mean over trials), medial R² ≥ 0.8, first- and second-peak errors ≤ 0.3 BW.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))  # this checkout's package, as the analyses it runs

from variants import VARIANTS, run_analyse  # noqa: E402  (benchmarks/variants.py: one table for both benchmarks)

#: Per participant, the file that ``{knee_contact_file}`` stands for in a variant's options:
#: the implant's flexion-dependent contact points (docs/knee_contact_points.md).
KNEE_CONTACT_FILES: dict[str, Path] = {
    "GC1": ROOT / "docs" / "knee_contact_points" / "GC1_JW.json",
    "GC2": ROOT / "docs" / "knee_contact_points" / "GC2_DM.json",
}


def trial_options(options: list[str], participant: str) -> list[str]:
    """``options`` with ``{knee_contact_file}`` replaced by the participant's file."""
    if not any("{knee_contact_file}" in o for o in options):
        return options
    if participant not in KNEE_CONTACT_FILES:
        raise RuntimeError(f"no knee contact points file for participant {participant}")
    return [o.replace("{knee_contact_file}", str(KNEE_CONTACT_FILES[participant])) for o in options]


#: Goals of issue 13 (BW; R² dimensionless).
GOALS = {"rmse_cycle_bw": 0.35, "medial_r2": 0.8, "peak_error_bw": 0.3}


def _data_dir(given: str | None) -> Path:
    if given:
        return Path(given)
    env = os.environ.get("MUSCLECONTRIB_SHARED_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def participant_of(path: Path) -> str:
    """``GC1``/``GC2`` … from a Grand Challenge file name (``JW_GC1_ngait2.mat``)."""
    match = re.search(r"(GC\d+)", path.name)
    return match.group(1) if match else path.stem


def run_trial(trial: Path, out: Path, options: list[str], *, force: bool = False) -> tuple[dict[str, Any], float]:
    """``analyse`` one trial with ``options`` into ``out`` (reused unless ``force``), then
    its metrics (:func:`musclecontrib.validation.compare_dataset`) and the run time, s."""
    import xarray as xr

    from musclecontrib.validation import compare_dataset

    results = out / "results.nc"
    elapsed = run_analyse(trial, out, options, done_when=results.name, force=force)
    with xr.open_dataset(results) as ds:
        metrics = compare_dataset(ds.load())
    return metrics, elapsed


def _flat(metrics: dict[str, Any]) -> dict[str, float]:
    """One trial's metrics as ``{"medial.cycle.rmse_bw": …}``."""
    out: dict[str, float] = {"failed_frames": float(metrics["failed_frames"])}
    bw = metrics["body_weight_n"]
    for contact, entry in metrics["contacts"].items():
        for span in ("cycle", "stance"):
            for key, value in entry[span].items():
                out[f"{contact}.{span}.{key}"] = value
        for peak in ("first_peak", "second_peak"):
            for key in ("error_bw", "error_percent", "measured_bw", "estimated_bw"):
                out[f"{contact}.{peak}.{key}"] = entry[peak][key]
            out[f"{contact}.{peak}.error_n"] = entry[peak]["error_bw"] * bw
    return out


def _mean_sd(rows: list[dict[str, float]], key: str) -> tuple[float, float]:
    values = np.array([r[key] for r in rows if key in r], dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan")
    return float(values.mean()), float(values.std(ddof=1)) if values.size > 1 else 0.0


def print_trial_table(label: str, trials: list[str], rows: list[dict[str, float]]) -> None:
    """Per trial and mean ± SD: RMSE (cycle, stance; BW and N), peak errors, r, R²."""
    print(f"\n== {label}: per trial (RMSE in BW [N]; peak errors est − meas in BW [% cycle])")
    head = (
        f"{'trial':<24} {'failed':>6} "
        + " ".join(f"{c + ' cyc':>17} {c + ' st':>17}" for c in ("med", "lat", "tot"))
        + f" {'med P1':>14} {'med P2':>14} {'lat P1':>14} {'lat P2':>14}"
        f" {'med r/R²':>12} {'lat r/R²':>12} {'tot r/R²':>12}"
    )
    print(head)

    def line(name: str, get) -> str:  # type: ignore[no-untyped-def]
        cells = [f"{name:<24}", f"{get('failed_frames', 0):>6}"]
        for c in ("medial", "lateral", "total"):
            for span in ("cycle", "stance"):
                cells.append(f"{get(f'{c}.{span}.rmse_bw', 2)} [{get(f'{c}.{span}.rmse_n', 0)}]".rjust(17))
        for c in ("medial", "lateral"):
            for peak in ("first_peak", "second_peak"):
                cells.append(f"{get(f'{c}.{peak}.error_bw', 2)} [{get(f'{c}.{peak}.error_percent', 0)}]".rjust(14))
        for c in ("medial", "lateral", "total"):
            cells.append(f"{get(f'{c}.cycle.r', 2)}/{get(f'{c}.cycle.r2', 2)}".rjust(12))
        return " ".join(cells)

    for name, row in zip(trials, rows, strict=True):
        print(
            line(
                name,
                lambda k, d, row=row: f"{row.get(k, float('nan')):+.{d}f}" if d else f"{row.get(k, float('nan')):.0f}",
            )
        )

    def mean_sd(k: str, d: int) -> str:
        m, s = _mean_sd(rows, k)
        return f"{m:.{d}f}±{s:.{d}f}" if d else f"{m:.0f}±{s:.0f}"

    print(line("mean ± SD", mean_sd))


def print_variant_table(results: dict[str, list[dict[str, float]]]) -> None:
    """Mean ± SD over trials of the headline metrics, one row per variant."""
    print(
        "\n== variants side by side (mean ± SD over trials; BW; "
        "goals: RMSE ≤ 0.35, medial R² ≥ 0.8, |peak error| ≤ 0.3)"
    )
    keys = [
        ("failed", "failed_frames", 0),
        ("med RMSE", "medial.cycle.rmse_bw", 2),
        ("lat RMSE", "lateral.cycle.rmse_bw", 2),
        ("tot RMSE", "total.cycle.rmse_bw", 2),
        ("med R²", "medial.cycle.r2", 2),
        ("med r", "medial.cycle.r", 2),
        ("med P1 err", "medial.first_peak.error_bw", 2),
        ("med P2 err", "medial.second_peak.error_bw", 2),
        ("lat P1 err", "lateral.first_peak.error_bw", 2),
        ("lat P2 err", "lateral.second_peak.error_bw", 2),
    ]
    print(f"{'variant':<28}" + "".join(f"{k[0]:>16}" for k in keys))
    for label, rows in results.items():
        cells = []
        for _, key, d in keys:
            m, s = _mean_sd(rows, key)
            cells.append((f"{m:.{d}f}±{s:.{d}f}" if d else f"{m:.1f}±{s:.1f}").rjust(16))
        print(f"{label:<28}" + "".join(cells))


def participant_figure(name: str, by_variant: dict[str, list[dict[str, Any]]], path: Path) -> Path:
    """Measured vs estimated medial and lateral contact over the cycle (BW): mean ± SD
    band over the participant's trials, the measured curve and each variant's estimate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from musclecontrib.io.writers import write_atomic

    first = next(iter(by_variant.values()))
    pct = np.asarray(first[0]["cycle_percent"])
    colours = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, contact in zip(axes, ("medial", "lateral"), strict=True):
        curves_list = [("measured in vivo", "black", [m["contacts"][contact]["measured_mean_bw"] for m in first])]
        curves_list += [
            (
                f"estimated: {label}",
                colours[k % len(colours)],
                [m["contacts"][contact]["estimated_mean_bw"] for m in group],
            )
            for k, (label, group) in enumerate(by_variant.items())
        ]
        for text, colour, curves in curves_list:
            values = np.array(curves, dtype=float)
            mean = np.nanmean(values, axis=0)
            sd = np.nanstd(values, axis=0, ddof=1) if values.shape[0] > 1 else np.zeros_like(mean)
            ax.plot(pct, mean, color=colour, label=text, linewidth=2.0 if colour == "black" else 1.3)
            ax.fill_between(pct, mean - sd, mean + sd, color=colour, alpha=0.15, linewidth=0)
        ax.set_title(f"{name}: {contact} tibiofemoral contact ({len(first)} trials, mean ± SD)")
        ax.set_xlabel("gait cycle (%)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("contact force (BW)")
    top = max(3.5, min(6.0, axes[0].get_ylim()[1]))
    axes[0].set_ylim(-0.2, top)
    axes[1].legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--data", default=None, help="reference data folder (default ../shared/data or $MUSCLECONTRIB_SHARED_DATA)"
    )
    parser.add_argument("--out", default="bench-in-vivo", help="folder for the analyses and metrics.json")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated labels of VARIANTS")
    parser.add_argument(
        "--figures", default=str(ROOT / "docs" / "figures"), help="folder of the per-participant figures"
    )
    parser.add_argument("--force", action="store_true", help="rerun analyses already in --out")
    args = parser.parse_args(argv)

    folder = _data_dir(args.data) / "grand_challenge"
    trials = sorted(folder.glob("*.mat")) if folder.is_dir() else []
    if not trials:
        print(
            f"bench_in_vivo: skipped: no Grand Challenge trials in {folder} (set --data or MUSCLECONTRIB_SHARED_DATA)"
        )
        return 0
    labels = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in labels if v not in VARIANTS]
    if unknown:
        print(f"bench_in_vivo: unknown variant(s) {', '.join(unknown)}; known: {', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    out = Path(args.out)
    everything: dict[str, Any] = {"trials": [t.name for t in trials], "variants": {}}
    flat: dict[str, list[dict[str, float]]] = {}
    for label in labels:
        per_trial = []
        for trial in trials:
            target = out / re.sub(r"[^A-Za-z0-9]+", "_", label) / trial.stem
            metrics, seconds = run_trial(
                trial, target, trial_options(VARIANTS[label], participant_of(trial)), force=args.force
            )
            metrics["participant"] = participant_of(trial)
            metrics["seconds"] = seconds
            per_trial.append(metrics)
            print(
                f"{label:<28} {trial.name:<26} failed {metrics['failed_frames']:>3}  "
                f"medial RMSE {metrics['contacts']['medial']['cycle']['rmse_bw']:.2f} BW",
                flush=True,
            )
        everything["variants"][label] = {"options": VARIANTS[label], "trials": per_trial}
        flat[label] = [_flat(m) for m in per_trial]
    for label in labels:
        print_trial_table(label, [t.stem for t in trials], flat[label])
    print_variant_table(flat)
    for name in sorted({participant_of(t) for t in trials}):
        by_variant = {
            label: [m for m in everything["variants"][label]["trials"] if m["participant"] == name] for label in labels
        }
        figure = participant_figure(name, by_variant, Path(args.figures) / f"in_vivo_{name}.png")
        print(f"figure     {figure}")
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(everything, indent=1, default=float))
    print(f"metrics    {out / 'metrics.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
