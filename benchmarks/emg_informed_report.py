"""Per-trial facts of EMG-informed analyses (issue 22, docs/emg_informed.md).

    python benchmarks/emg_informed_report.py DIR [DIR ...]

Each DIR holds ``summary.json`` and ``results.nc`` of one ``musclecontrib analyse
--emg-informed`` run (e.g. the folders ``bench_in_vivo.py --out OUT`` writes under
``OUT/emg_informed/``). Prints per trial: the coupled QP's time and its ratio to the
per-frame solve, whether the polish ran, the gastrocnemii's gains (BW per unit of
normalised envelope), the gastrocnemii's rank and share among the muscle contributors
of the total tibiofemoral contact at its second stance peak (the measured second peak's
time when the trial has in-vivo forces, else the estimate's), the EMG concordance
(flagged: not independent) and the leave-one-out concordance.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def second_peak_contributors(results: Path) -> tuple[float, list[tuple[str, float]]]:
    """Cycle % of the second stance peak of the total tibiofemoral contact (40–70 % of
    the cycle) and the muscles' mean contributions there, BW, largest first."""
    import xarray as xr

    with xr.open_dataset(results) as ds:
        pct = ds["cycle_percent"].values
        contrib = ds["contribution_mean_bw"].sel(target="tibiofemoral_total")
        kinds = ds["contributor_kind"].values
        names = ds["contributor"].values
        total = contrib.sum("contributor").values
        window = (pct >= 40) & (pct <= 70)
        k = int(np.flatnonzero(window)[np.argmax(total[window])])
        values = contrib.isel(cycle_percent=k).values
        muscles = [(str(n), float(v)) for n, v, kind in zip(names, values, kinds, strict=True) if kind == "muscle"]
    return float(pct[k]), sorted(muscles, key=lambda item: -item[1])


def main(argv: list[str]) -> int:
    for folder in map(Path, argv):
        data = json.loads((folder / "summary.json").read_text())
        info = data.get("emg_informed", {})
        if not info.get("applied"):
            print(f"{folder}: not EMG-informed ({'; '.join(info.get('notes', []))})")
            continue
        pct, ranked = second_peak_contributors(folder / "results.nc")
        names = [n for n, _ in ranked]
        positive = sum(v for _, v in ranked if v > 0)
        gas = {
            m: (names.index(m) + 1, dict(ranked)[m] / positive if positive else float("nan"))
            for m in ("gastrocnemius_medialis", "gastrocnemius_lateralis")
        }
        gains = {m: info["muscles"][m]["gain_bw"] for m in gas if m in info["muscles"]}
        loo = info.get("leave_one_out_concordance_percent") or {}
        conc = info.get("concordance_percent") or {}
        print(
            f"{folder.name:<22} coupled {info['coupled_qp_s']:.2f} s / per frame {info['per_frame_qp_s']:.2f} s "
            f"= {info['time_ratio']}x polished {info['polished']} failed {len(data['qp']['failed'])} | "
            f"P2 at {pct:.0f} %: "
            + ", ".join(f"{m.split('_')[1][:3]} rank {r} share {s:+.2f}" for m, (r, s) in gas.items())
            + f" top3 {names[:3]} | gains {gains} | concordance {conc.get('mean')} (not independent), "
            f"leave-one-out {loo.get('mean')}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
