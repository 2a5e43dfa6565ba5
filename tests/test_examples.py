"""The examples in examples/ run as they are (they read ../shared/data)."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest
from conftest import PROJECT_ROOT


def test_analyse_one_trial_example(tmp_path: Path, schreiber_walk: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if schreiber_walk.parents[2] != PROJECT_ROOT.parent / "shared":
        pytest.skip("the example reads ../shared/data next to the repository")
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(PROJECT_ROOT / "examples" / "analyse_one_trial.py"), run_name="__main__")
    assert (tmp_path / "example-output" / "comparison.png").read_bytes()[:4] == b"\x89PNG"


def test_contribution_diagnostics_example(moissenet_gait: Path, capsys: pytest.CaptureFixture[str]) -> None:
    if moissenet_gait.parents[2] != PROJECT_ROOT.parent / "shared":
        pytest.skip("the example reads ../shared/data next to the repository")
    runpy.run_path(str(PROJECT_ROOT / "examples" / "contribution_diagnostics.py"), run_name="__main__")
    out = capsys.readouterr().out
    # The support line passes through the hip centre (a property of w0, printed in mm).
    hip = next(line for line in out.splitlines() if "distance to the hip centre" in line)
    assert max(float(v) for v in hip.split("centre")[1].replace("mm", "").split("/")) < 0.01
    assert "N per N·m" in out and "iliacus" in out


def test_contribution_metrics_example(moissenet_gait: Path) -> None:
    """examples/contribution_metrics.py (docs/contribution_metric.md's tables): its table
    builders on the paper's participant, two metrics."""
    module = runpy.run_path(str(PROJECT_ROOT / "examples" / "contribution_metrics.py"))
    data = moissenet_gait.parents[1]
    name, dyn = module["trials"](data)[0]
    assert name == "gait2.mat"
    settings = dict(module["VARIANTS"])
    results = {label: module["evaluate"](dyn, settings[label]) for label in ("newton_metre", "subject_length")}
    table = module["remainder_table"](results)
    assert table.count("\n") == len(module["FORCES"]) + 3 and "closure" in table
    assert (
        results["subject_length"]["remainder"]["tibiofemoral_medial"]
        < results["newton_metre"]["remainder"]["tibiofemoral_medial"]
    )
    assert (
        module["invariance"](dyn, settings["subject_length"])
        < 1e-9
        < 1e-2
        < module["invariance"](dyn, settings["newton_metre"])
    )
    assert "vastus_medialis" in module["contributors_table"](results, dyn)
