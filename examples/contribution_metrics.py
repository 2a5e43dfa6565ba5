"""The comparison that chooses the metric of the contributions (issue 14, METHOD.md §7).

Run from the repository root (reads ../shared/data):

    python examples/contribution_metrics.py [--data ../shared/data] [--out docs/contribution_metric_tables.md]

For gait2.mat (the paper's participant) and the Schreiber walk, TLEM 2.0 and the paper's
weights, and for every metric of :mod:`musclecontrib.contributions.metric` (with the
authors' "five at s_r, the sixth at 1" as a second ``authors_bstar`` row), it prints in
Markdown:

1. closure (BW), the motion remainder and its support part per force (peaks over the
   computed frames, BW) and the cancellation ratio per force (muscles pooled);
2. the top contributors of the paper's forces on the mean cycle (muscles and gravity,
   BW; the motion's value beside them);
3. the invariance check: the same dynamics expressed in millimetres
   (:func:`millimetre_dynamics`), the largest change of a contribution, BW;
4. for the default metric, a sweep of the reaction weight (1e-3 … 1) and of the
   subject-length factor (0.25 … 4).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from musclecontrib.contributions import (
    DEFAULT_METRIC,
    ContributionSettings,
    cancellation_ratios,
    closure_errors,
    compute_contributions,
    muscle_contributions,
)
from musclecontrib.force_curves import force_curves
from musclecontrib.io import read_trial
from musclecontrib.pipeline import (
    AnalysisSettings,
    run_kinematics,
    run_static_optimisation,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from unit_scaling import millimetre_dynamics  # noqa: E402 (tests/ helper, on the path just above)

#: (label, settings) compared; the reaction weight is the paper's 1e-2.
VARIANTS: tuple[tuple[str, ContributionSettings], ...] = (
    ("newton_metre", ContributionSettings(metric="newton_metre")),
    ("authors_bstar", ContributionSettings(metric="authors_bstar")),
    ("authors_bstar, sixth at 1", ContributionSettings(metric="authors_bstar", reaction_columns="all_but_sixth")),
    ("subject_length", ContributionSettings(metric="subject_length")),
    ("gyration_radius", ContributionSettings(metric="gyration_radius")),
    ("gauss", ContributionSettings(metric="gauss")),
)

#: Forces of the remainder / cancellation table (readable names of closure_errors).
FORCES: tuple[tuple[str, str], ...] = (
    ("vertical GRF", "grf.vertical"),
    ("ankle contact, normal", "ankle_contact_superior_inferior"),
    ("ankle contact, ant.–post.", "ankle_contact_anterior_posterior"),
    ("ankle contact, med.–lat.", "ankle_contact_medial_lateral"),
    ("TiCaL", "tical"),
    ("tibiofemoral medial", "tibiofemoral_medial"),
    ("tibiofemoral lateral", "tibiofemoral_lateral"),
    ("hip contact, sup.–inf.", "hip_contact_superior_inferior"),
    ("hip contact, ant.–post.", "hip_contact_anterior_posterior"),
    ("hip contact, med.–lat.", "hip_contact_medial_lateral"),
    ("patellofemoral (patella X)", "patellofemoral_anterior_posterior"),
    ("tibia", "tibia_bone"),
)

#: The paper's forces (README table) and their force_curves names.
PAPER_FORCES: tuple[tuple[str, str], ...] = (
    ("free torque", "free_moment"),
    ("hip superior–inferior", "hip_contact_superior_inferior"),
    ("tibiofemoral total", "tibiofemoral_total"),
    ("patellofemoral", "patellofemoral_anterior_posterior"),
    ("patellar tendon", "patellar_tendon"),
    ("tibia compression", "tibia_bone"),
)


def trials(data: Path) -> list[tuple[str, Any]]:
    """``[(name, DynamicsOutput)]`` of the reference trials present in ``data``."""
    settings = AnalysisSettings(geometry="tlem2")
    out = []
    for name, walk, static in (
        ("gait2.mat", data / "moissenet_example" / "gait2.mat", None),
        ("Schreiber", data / "schreiber2019" / "2014001_C1_01.c3d", data / "schreiber2019" / "2014001_ST.c3d"),
    ):
        if walk.exists():
            kin = run_kinematics(
                read_trial(walk), static=read_trial(static) if static else None, settings=settings.kinematics
            )
            out.append((name, run_static_optimisation(kin, settings)))
    return out


def _vertical_split(contrib: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(n, n_c)`` vertical ground force of every share and ``(n,)`` of the support, N."""
    return contrib.wrench[:, :, :3] @ contrib.vertical, contrib.support_wrench[:, :3] @ contrib.vertical


def evaluate(dyn: Any, settings: ContributionSettings) -> dict[str, Any]:
    """Closure, remainder, support and cancellation per force, BW (and the contributions)."""
    contrib = compute_contributions(dyn, settings)
    muscles = muscle_contributions(contrib, dyn)
    closure = closure_errors(contrib, dyn)
    ratios = cancellation_ratios(muscles, dyn)
    bw = float(dyn.body_weight_n)
    idx = np.flatnonzero(contrib.computed)
    shares, support = _vertical_split(muscles)
    remainder = dict(closure["remainder_peak_bw"])
    support_peak = dict(closure["remainder_support_peak_bw"])
    remainder["grf.vertical"] = float(np.max(np.abs(shares[idx, -1])) / bw)
    support_peak["grf.vertical"] = float(np.max(np.abs(support[idx])) / bw)
    gross = np.max(np.sum(np.abs(shares[idx]), axis=1))
    net = np.max(np.abs(np.sum(shares[idx], axis=1)))
    ratios = dict(ratios) | {"grf.vertical": float(gross / net)}
    return {
        "contrib": contrib,
        "muscles": muscles,
        "closure": closure,
        "remainder": remainder,
        "support": support_peak,
        "cancellation": ratios,
    }


def _fmt(v: float, digits: int = 2) -> str:
    return "—" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def remainder_table(results: dict[str, dict[str, Any]]) -> str:
    """Markdown: per force, motion (support) and cancellation for every variant."""
    labels = list(results)
    head = "| force | " + " | ".join(labels) + " |\n| --- |" + " --- |" * len(labels) + "\n"
    rows = []
    for title, key in FORCES:
        cells = [
            f"{_fmt(r['remainder'][key])} ({_fmt(r['support'][key])}); ×{_fmt(r['cancellation'][key], 1)}"
            for r in results.values()
        ]
        rows.append(f"| {title} | " + " | ".join(cells) + " |")
    closure = [
        f"{r['closure']['grf_max_abs_error_bw']:.0e} / {r['closure']['lambda1_max_abs_error_bw']:.0e}"
        for r in results.values()
    ]
    rows.append("| closure GRF / λ1 (BW) | " + " | ".join(closure) + " |")
    return head + "\n".join(rows) + "\n"


def _top_text(fc: Any, k: int = 4) -> str:
    pos = ", ".join(f"{e['name']} {e['peak']:.2f}" for e in fc.top["positive"][:k])
    neg = ", ".join(f"{e['name']} {e['peak']:.2f}" for e in fc.top["negative"][:k])
    motion = fc.motion
    peak = float(np.nanmax(np.abs(motion))) if np.any(np.isfinite(motion)) else float("nan")
    return f"{pos or '—'} / {neg or '—'}; motion ≤ {_fmt(peak)}"


def _at_peak_text(fc: Any, window: tuple[float, float], k: int = 4) -> str:
    """Contributors at the force's peak inside ``window`` (% of the cycle)."""
    inside = (fc.percent >= window[0]) & (fc.percent <= window[1])
    i = int(np.flatnonzero(inside)[np.argmax(fc.total[inside])])
    values = fc.curves[i]
    order = [j for j in np.argsort(-values) if fc.contributor_names[j] != "motion" and np.isfinite(values[j])]
    cells = ", ".join(f"{fc.contributor_names[j]} {values[j]:.2f}" for j in order[:k])
    motion = fc.curve("motion")[i]
    # The largest over the window (a contributor may peak before the force does).
    window_max = np.nanmax(np.where(inside[:, None], fc.curves, np.nan), axis=0)
    ranked = [j for j in np.argsort(-np.nan_to_num(window_max, nan=-np.inf)) if fc.contributor_names[j] != "motion"]
    peaks = ", ".join(f"{fc.contributor_names[j]} {window_max[j]:.2f}" for j in ranked[:k])
    return (
        f"at {fc.percent[i]:.0f} % (force {fc.total[i]:.2f}): {cells}; motion {motion:.2f}. "
        f"Largest in {window[0]:.0f}–{window[1]:.0f} %: {peaks}"
    )


def contributors_table(results: dict[str, dict[str, Any]], dyn: Any) -> str:
    """Markdown: the paper's forces, main contributors per variant."""
    labels = list(results)
    head = "| force | " + " | ".join(labels) + " |\n| --- |" + " --- |" * len(labels) + "\n"
    rows = []
    curves = {
        label: {name: force_curves(r["muscles"], dyn, name) for name in ("grf_vertical", *(n for _, n in PAPER_FORCES))}
        for label, r in results.items()
    }
    for title, window in (("vertical GRF, 1st peak", (0.0, 25.0)), ("vertical GRF, 2nd peak", (30.0, 60.0))):
        rows.append(
            f"| {title} | " + " | ".join(_at_peak_text(c["grf_vertical"], window) for c in curves.values()) + " |"
        )
    for title, name in PAPER_FORCES:
        rows.append(f"| {title} | " + " | ".join(_top_text(c[name]) for c in curves.values()) + " |")
    return head + "\n".join(rows) + "\n"


def invariance(dyn: Any, settings: ContributionSettings) -> float:
    """Largest change (BW) of a contribution (forces of interest and ground force) when
    the trial is expressed in millimetres."""
    a = compute_contributions(dyn, settings)
    mm = millimetre_dynamics(dyn)
    b = compute_contributions(mm, settings)
    bw_m, bw_mm = float(dyn.body_weight_n), float(mm.body_weight_n)
    idx = np.flatnonzero(a.computed)
    d_forces = np.max(np.abs(a.forces_n[idx] / bw_m - b.forces_n[idx] / bw_mm))
    d_wrench = np.max(np.abs(a.wrench[idx, :, :3] / bw_m - b.wrench[idx, :, :3] / bw_mm))
    return float(max(d_forces, d_wrench))


def sweep_table(dyn: Any, base: ContributionSettings) -> str:
    """Markdown: the default metric under a sweep of the reaction weight and of the length factor."""
    keys = (
        ("vertical GRF", "grf.vertical"),
        ("TF med.", "tibiofemoral_medial"),
        ("TF lat.", "tibiofemoral_lateral"),
        ("ankle", "ankle_contact_superior_inferior"),
        ("hip SI", "hip_contact_superior_inferior"),
    )
    head = "| setting | " + " | ".join(f"{t} motion; ×" for t, _ in keys) + " |\n| --- |" + " --- |" * len(keys) + "\n"
    rows = []
    for label, settings in (
        *(
            (f"reaction weight {w:g}", replace(base, reaction_weight=w))
            for w in (1e-3, 3e-3, 1e-2, 3e-2, 1e-1, 3e-1, 1.0)
        ),
        *((f"length factor {f:g}", replace(base, length_factor=f)) for f in (0.25, 0.5, 1.0, 2.0, 4.0)),
    ):
        r = evaluate(dyn, settings)
        rows.append(
            f"| {label} | "
            + " | ".join(f"{_fmt(r['remainder'][k])}; ×{_fmt(r['cancellation'][k], 1)}" for _, k in keys)
            + " |"
        )
    return head + "\n".join(rows) + "\n"


def report(data: Path) -> str:
    """The whole comparison as Markdown."""
    parts = []
    for name, dyn in trials(data):
        results = {label: evaluate(dyn, settings) for label, settings in VARIANTS}
        parts.append(
            f"## {name}\n\nMotion remainder peak (its support part), BW; cancellation ratio ×.\n\n"
            + remainder_table(results)
        )
        parts.append(
            "\nMain contributors (mean cycle, BW; positive / negative):\n\n" + contributors_table(results, dyn)
        )
        inv = " | ".join(f"{label} {invariance(dyn, settings):.1e}" for label, settings in VARIANTS)
        parts.append(f"\nSame trial in millimetres, largest change of a contribution (BW): {inv}\n")
        parts.append(f"\nSweep, default metric ({DEFAULT_METRIC}):\n\n" + sweep_table(dyn, ContributionSettings()))
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--out", type=Path, default=None, help="also write the Markdown here")
    args = parser.parse_args(argv)
    text = report(args.data)
    print(text)
    if args.out is not None:
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
