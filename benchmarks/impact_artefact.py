"""The heel-strike artefact of the Grand Challenge trials, before and after the ground
reaction is filtered like the accelerations (docs/impact_artefact.md).

Run on demand (not a test), from a clean clone (about 1 min on a quiet machine):

    python benchmarks/impact_artefact.py [--data ../shared/data] [--out impact.json]
                                         [--figure docs/figures/impact_before_after.png]
                                         [--trial JW_GC1_ngait2]

For every Grand Challenge trial (``DATA/grand_challenge/*.mat``) it solves the
kinematics once and the static optimisation once per ground-reaction variant:

- ``none``: the plate as read (what the toolbox trials had before ``grf_filter``);
- ``kinetics``: one low-pass at ``kinetics_cutoff_hz`` (METHOD.md §8, 10 Hz);
- ``consistent``: the default, the low-passes of the accelerations (5 Hz twice);
- ``consistent, odd edges``: the same, each contact padded by an odd reflection of its
  own ends instead of zeros (:func:`musclecontrib.signals.filter_plate_wrench`).

It prints, per trial and variant: the failed frames; the largest estimated − measured
medial and lateral contact in the first 10 % and in the first 5 % of the cycle (BW,
with the % of the cycle where it is); the medial and lateral RMSE over the cycle (BW).
Then, at the heel-strike spike of each trial (the frame of the largest medial excess in
the first 5 % of the cycle without filtering): how much the generalised ground forces
R change when the plate is filtered, against the size of the inertial terms G·Q̈ there,
the raw and filtered shear (the heel-strike transient), and the lines of action whose
force changes most. It writes everything to ``--out`` (JSON) and the before/after
figure of ``--trial`` to ``--figure``. Last, for gait2.mat and the Schreiber C3D trial,
the peaks of the knee and hip contact per ``grf_filter``. Without the data it says so
and exits 0.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from musclecontrib.io import read_trial  # noqa: E402
from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation  # noqa: E402
from musclecontrib.signals import filter_plate_wrench  # noqa: E402

#: The variants: label → (grf_filter, edges of filter_plate_wrench).
VARIANTS: dict[str, tuple[str, str]] = {
    "none": ("none", "zero"),
    "kinetics": ("kinetics", "zero"),
    "consistent": ("consistent", "zero"),
    "consistent, odd edges": ("consistent", "odd"),
}

CONTACTS = ("medial", "lateral")


def _data_dir(given: str | None) -> Path:
    if given:
        return Path(given)
    env = os.environ.get("MUSCLECONTRIB_SHARED_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def _settings(grf_filter: str) -> AnalysisSettings:
    base = AnalysisSettings()
    return replace(base, kinematics=replace(base.kinematics, grf_filter=grf_filter))  # type: ignore[arg-type]


def _dynamics(raw_kin: Any, raw_trial: Any, grf_filter: str, edges: str) -> Any:
    """The static optimisation of the (unfiltered) kinematics with the plate filtered as
    the variant says (the toolbox kinematics do not depend on the plate)."""
    settings = _settings(grf_filter)
    cutoffs = settings.kinematics.grf_cutoffs_hz(markers_filtered=False)
    plates = tuple(
        filter_plate_wrench(p, raw_trial.point_rate_hz, cutoffs, raw_trial.vertical, edges=edges)  # type: ignore[arg-type]
        for p in raw_trial.plates
    )
    kin = replace(raw_kin, trial=raw_trial.replace(plates=plates), settings=settings.kinematics)
    return run_static_optimisation(kin, settings)


def _curves(dyn: Any, trial: Any) -> dict[str, Any]:
    names = list(dyn.result.force_names)
    bw = dyn.body_weight_n
    start, end = dyn.frames[0], dyn.frames[-1]
    pct = 100.0 * (dyn.frames - start) / (end - start)
    out: dict[str, Any] = {"percent": pct}
    for contact in CONTACTS:
        key = f"knee.{contact}_contact"
        out[contact] = {
            "estimated": dyn.result.forces_n[:, names.index(key)] / bw,
            "measured": trial.measured_forces_n[key][dyn.frames] / bw,
        }
    return out


def metrics(dyn: Any, trial: Any) -> dict[str, Any]:
    """Failed frames; per contact the largest excess in the first 10 % and 5 % of the
    cycle (BW, and where, % of the cycle) and the RMSE over the cycle (BW)."""
    curves = _curves(dyn, trial)
    pct = curves["percent"]
    out: dict[str, Any] = {"failed_frames": int(dyn.result.failed_frames.size)}
    for contact in CONTACTS:
        excess = curves[contact]["estimated"] - curves[contact]["measured"]
        entry: dict[str, float] = {"rmse_bw": float(np.sqrt(np.nanmean(excess**2)))}
        for limit in (10, 5):
            window = np.flatnonzero(pct <= limit)
            i = window[int(np.nanargmax(excess[window]))]
            entry[f"max_excess_first{limit}_bw"] = float(excess[i])
            entry[f"max_excess_first{limit}_percent"] = float(pct[i])
        out[contact] = entry
    return out


def spike_anatomy(before: Any, after: Any, kin: Any, trial: Any) -> dict[str, Any]:
    """What changes at the heel-strike spike (the largest medial excess in the first
    5 % without filtering) when the plate is filtered."""
    curves = _curves(before, trial)
    window = np.flatnonzero(curves["percent"] <= 5)
    excess = curves["medial"]["estimated"] - curves["medial"]["measured"]
    i = int(window[int(np.nanargmax(excess[window]))])
    frame = int(before.frames[i])
    bw = before.body_weight_n
    inertial = before.mass_matrix @ kin.qddot[frame]
    names = list(before.result.force_names)
    change = before.result.muscle_forces_n[i] - after.result.muscle_forces_n[i]
    top = np.argsort(-np.abs(change))[:6]
    ap = 0  # the toolbox lab frame: X forward (the CoP moves along +X during stance), Y up
    return {
        "frame": frame,
        "percent": float(curves["percent"][i]),
        "ground_change_n": float(np.linalg.norm(before.ground[i] - after.ground[i])),
        "ground_n": float(np.linalg.norm(before.ground[i])),
        "inertial_n": float(np.linalg.norm(inertial)),
        "shear_raw_bw": float(before.wrench[i, ap] / bw),
        "shear_filtered_bw": float(after.wrench[i, ap] / bw),
        "vertical_raw_bw": float(before.wrench[i, 1] / bw),
        "vertical_filtered_bw": float(after.wrench[i, 1] / bw),
        "medial_change_bw": float(
            (
                before.result.forces_n[i, names.index("knee.medial_contact")]
                - after.result.forces_n[i, names.index("knee.medial_contact")]
            )
            / bw
        ),
        "lateral_change_bw": float(
            (
                before.result.forces_n[i, names.index("knee.lateral_contact")]
                - after.result.forces_n[i, names.index("knee.lateral_contact")]
            )
            / bw
        ),
        "lines_changed_n": {before.paths.line_names[k]: float(change[k]) for k in top},
    }


def other_trials(data: Path) -> dict[str, Any]:
    """gait2.mat (toolbox, 100 Hz) and the Schreiber C3D trial (with its static trial),
    per ``grf_filter``: failed frames and the peaks (BW) of the medial, lateral and
    total tibiofemoral contact and of the hip contact's magnitude."""
    cases = {
        "gait2.mat": (data / "moissenet_example" / "gait2.mat", None),
        "schreiber 2014001_C1_01": (
            data / "schreiber2019" / "2014001_C1_01.c3d",
            data / "schreiber2019" / "2014001_ST.c3d",
        ),
    }
    out: dict[str, Any] = {}
    for name, (walk, static) in cases.items():
        if not walk.exists():
            continue
        trial = read_trial(walk)
        still = read_trial(static) if static is not None and static.exists() else None
        for grf_filter in ("none", "kinetics", "consistent"):
            settings = _settings(grf_filter)
            dyn = run_static_optimisation(run_kinematics(trial, static=still, settings=settings.kinematics), settings)
            names = list(dyn.result.force_names)
            f = dyn.result.forces_n / dyn.body_weight_n
            med, lat = f[:, names.index("knee.medial_contact")], f[:, names.index("knee.lateral_contact")]
            hip = np.linalg.norm(f[:, [names.index(f"hip.contact.{a}") for a in "xyz"]], axis=1)
            out[f"{name} / {grf_filter}"] = {
                "failed_frames": int(dyn.result.failed_frames.size),
                "peak_medial_bw": float(np.nanmax(med)),
                "peak_lateral_bw": float(np.nanmax(lat)),
                "peak_total_bw": float(np.nanmax(med + lat)),
                "peak_hip_bw": float(np.nanmax(hip)),
            }
    return out


def figure(trial_name: str, trial: Any, before: Any, after: Any, path: Path) -> Path:
    """Ground reaction (first 20 % of the cycle) and medial and lateral contact (whole
    cycle), measured, before (plate as read) and after (``consistent``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from musclecontrib.io.writers import write_atomic

    cb, ca = _curves(before, trial), _curves(after, trial)
    bw = before.body_weight_n
    pct = cb["percent"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    ax = axes[0]
    early = pct <= 20
    for k, (label, style) in enumerate((("vertical", "-"), ("antero-posterior", "--"))):
        axis = 1 if k == 0 else 0
        ax.plot(pct[early], before.wrench[early, axis] / bw, "tab:red", linestyle=style, label=f"{label}, as read")
        ax.plot(pct[early], after.wrench[early, axis] / bw, "tab:blue", linestyle=style, label=f"{label}, consistent")
    ax.set_title(f"{trial_name}: ground on foot, first 20 %")
    ax.set_xlabel("gait cycle (%)")
    ax.set_ylabel("force (BW)")
    ax.legend(fontsize=7)
    for ax, contact in zip(axes[1:], CONTACTS, strict=True):
        ax.axvspan(0, 10, color="0.9", zorder=0)
        ax.plot(pct, cb[contact]["measured"], "k", linewidth=2.0, label="measured in vivo")
        ax.plot(pct, cb[contact]["estimated"], "tab:red", label="estimated, plate as read")
        ax.plot(pct, ca[contact]["estimated"], "tab:blue", label="estimated, consistent (default)")
        ax.set_title(f"{contact} tibiofemoral contact")
        ax.set_xlabel("gait cycle (%)  (grey: first 10 %)")
        ax.set_ylabel("force (BW)")
    axes[2].legend(fontsize=7, loc="upper right")
    for ax in axes:
        ax.grid(alpha=0.3)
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
    parser.add_argument("--out", default="impact.json", help="JSON of every number printed")
    parser.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "impact_before_after.png"))
    parser.add_argument("--trial", default="JW_GC1_ngait2", help="trial (file stem) of the figure")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=RuntimeWarning)

    folder = _data_dir(args.data) / "grand_challenge"
    files = sorted(folder.glob("*.mat")) if folder.is_dir() else []
    if not files:
        print(f"impact_artefact: skipped: no Grand Challenge trials in {folder}")
        return 0
    everything: dict[str, Any] = {"variants": {k: list(v) for k, v in VARIANTS.items()}, "trials": {}}
    print(
        f"{'trial':<20} {'variant':<22} {'failed':>6}  max excess first 10 % / first 5 % (BW @ %cycle)"
        f"{'':<14} RMSE (BW)"
    )
    print(f"{'':<51}{'medial 10 %':>14}{'medial 5 %':>14}{'lateral 10 %':>14}{'lateral 5 %':>14}{'med':>7}{'lat':>7}")
    for path in files:
        trial = read_trial(path)
        kin = run_kinematics(trial, settings=_settings("none").kinematics)
        runs = {label: _dynamics(kin, trial, *spec) for label, spec in VARIANTS.items()}
        entry = {label: metrics(dyn, trial) for label, dyn in runs.items()}
        entry["spike"] = spike_anatomy(runs["none"], runs["consistent"], kin, trial)
        everything["trials"][path.stem] = entry
        for label in VARIANTS:
            m = entry[label]
            cells = "".join(
                f"{m[c][f'max_excess_first{w}_bw']:+8.2f} @{m[c][f'max_excess_first{w}_percent']:4.1f}"
                for c in CONTACTS
                for w in (10, 5)
            )
            print(
                f"{path.stem:<20} {label:<22} {m['failed_frames']:>6}  {cells}"
                f"{m['medial']['rmse_bw']:7.3f}{m['lateral']['rmse_bw']:7.3f}",
                flush=True,
            )
        if path.stem == args.trial:
            print(f"figure {figure(path.stem, trial, runs['none'], runs['consistent'], Path(args.figure))}")
    print("\nmean over trials")
    for label in VARIANTS:
        rows = [everything["trials"][t][label] for t in everything["trials"]]
        mean = {
            f"{c}.{k}": float(np.mean([r[c][k] for r in rows]))
            for c in CONTACTS
            for k in ("max_excess_first10_bw", "max_excess_first5_bw", "rmse_bw")
        }
        over = sum(max(r[c]["max_excess_first10_bw"] for c in CONTACTS) > 0.5 for r in rows)
        over5 = sum(max(r[c]["max_excess_first5_bw"] for c in CONTACTS) > 0.5 for r in rows)
        everything.setdefault("means", {})[label] = mean | {
            "trials_over_0.5_first10": over,
            "trials_over_0.5_first5": over5,
        }
        print(
            f"{label:<22} failed {sum(r['failed_frames'] for r in rows):>3}  "
            + "  ".join(f"{k} {v:+.3f}" for k, v in mean.items())
            + f"  trials > 0.5 BW: first 10 % {over}, first 5 % {over5}"
        )
    print("\nat the heel-strike spike (largest medial excess in the first 5 %, plate as read → consistent)")
    for name, entry in everything["trials"].items():
        s = entry["spike"]
        lines = ", ".join(f"{k} {v:+.0f}" for k, v in list(s["lines_changed_n"].items())[:4])
        print(
            f"{name:<20} frame {s['frame']:>2} ({s['percent']:.1f} %): |ΔR| {s['ground_change_n']:.0f} N of |R| "
            f"{s['ground_n']:.0f} N, |G·Q̈| {s['inertial_n']:.0f} N; shear {s['shear_raw_bw']:+.3f} → "
            f"{s['shear_filtered_bw']:+.3f} BW, "
            f"vertical {s['vertical_raw_bw']:.2f} → {s['vertical_filtered_bw']:.2f} BW; "
            f"medial −{s['medial_change_bw']:.2f}, lateral −{s['lateral_change_bw']:.2f} BW; lines (N): {lines}"
        )
    print("\nother trials (peaks over the analysed cycles, BW)")
    everything["other_trials"] = other_trials(_data_dir(args.data))
    for name, m in everything["other_trials"].items():
        print(
            f"{name:<38} failed {m['failed_frames']:>3}  medial {m['peak_medial_bw']:.2f}  lateral "
            f"{m['peak_lateral_bw']:.2f}  total {m['peak_total_bw']:.2f}  hip {m['peak_hip_bw']:.2f}"
        )
    Path(args.out).write_text(json.dumps(everything, indent=1))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
