"""The model variants the benchmarks measure side by side: label → extra ``analyse``
options (one dictionary for ``bench_in_vivo.py`` and ``bench_paper_contributors.py``,
so that a row of one table is the same analysis as the row of the other), and the one
way both run an analysis (:func:`run_analyse`). One more option set is one more line
here.

``{knee_contact_file}`` stands for the participant's implant contact points
(``bench_in_vivo.py`` replaces it; the paper's participant has none)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

#: This checkout, whose package the analyses run.
ROOT = Path(__file__).resolve().parents[1]

#: The variants of one setting each (the default's value for the others).
VARIANTS: dict[str, list[str]] = {
    "default": [],
    "preset moissenet2017": ["--preset", "moissenet2017"],
    "joint-alignment estimated": ["--joint-alignment", "estimated"],
    "delp1990": ["--model", "delp1990"],
    "ankle universal": ["--ankle", "universal"],
    "ankle points method": ["--ankle-points", "method"],
    "ankle points auto": ["--ankle-points", "auto"],
    "ankle points authors_offset": ["--ankle-points", "authors_offset"],
    "ankle points tlem_talocrural": ["--ankle-points", "tlem_talocrural"],
    "knee contact trajectories": ["--knee-contact-points", "{knee_contact_file}"],
    "patellofemoral tlem2": ["--patellofemoral", "tlem2"],
    "muscle cost lines": ["--muscle-cost", "lines"],
    "muscle cost muscle": ["--muscle-cost", "muscle"],
    "muscle cost activation2": ["--muscle-cost", "activation2"],
    "muscle cost activation3": ["--muscle-cost", "activation3"],
    "grf-filter none": ["--grf-filter", "none"],
    "grf-filter kinetics": ["--grf-filter", "kinetics"],
    "grf-filter consistent": ["--grf-filter", "consistent"],
    # Issue 22: the measured EMG in the optimisation (leave-one-out off: it grades the
    # EMG, not the contact forces, and costs one more QP per muscle).
    "emg_informed": ["--emg-informed", "--no-emg-loo"],
    "emg_informed weight 10": ["--emg-informed", "--emg-weight", "10", "--no-emg-loo"],
    "emg_informed weight 0.1": ["--emg-informed", "--emg-weight", "0.1", "--no-emg-loo"],
    # Combinations weighed for the default (docs/default_choice.md).
    "auto + consistent + lines": ["--ankle-points", "auto", "--grf-filter", "consistent", "--muscle-cost", "lines"],
    "auto + consistent + muscle": ["--ankle-points", "auto", "--grf-filter", "consistent", "--muscle-cost", "muscle"],
    "auto + consistent + activation2": [
        "--ankle-points",
        "auto",
        "--grf-filter",
        "consistent",
        "--muscle-cost",
        "activation2",
    ],
    "method + consistent + muscle": [
        "--ankle-points",
        "method",
        "--grf-filter",
        "consistent",
        "--muscle-cost",
        "muscle",
    ],
}


def run_analyse(trial: Path, out: Path, options: list[str], *, done_when: str, force: bool = False) -> float:
    """``musclecontrib analyse trial --out out *options`` in a subprocess on this
    checkout's ``src``, unless ``out/done_when`` exists (and not ``force``); the wall
    time, s (0 when reused).

    Raises
    ------
    RuntimeError
        The analysis failed (its error message).
    """
    if not force and (out / done_when).exists():
        return 0.0
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    command = [sys.executable, "-m", "musclecontrib.cli", "analyse", str(trial), "--out", str(out), *options]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{trial}: analyse {' '.join(options)} failed: {done.stderr.strip() or done.stdout.strip()}")
    return elapsed
