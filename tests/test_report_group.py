"""The group report of a batch folder (musclecontrib.report.group), on a batch of
Grand Challenge trials: measured in-vivo forces against the estimates."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data_dir

from musclecontrib.report.folders import write_folder_report

CHROMIUM = Path("/usr/bin/chromium")
GC_TRIALS = ("JW_GC1_ngait2.mat", "DM_GC2_dm_ngait4.mat")  # one trial per participant


@pytest.fixture(scope="module")
def gc_batch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A batch folder of two Grand Challenge trials and its reports."""
    from musclecontrib.batch import run_batch

    paths = [shared_data_dir() / "grand_challenge" / name for name in GC_TRIALS]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        pytest.skip(f"Grand Challenge data absent: {', '.join(missing)}")
    out = tmp_path_factory.mktemp("gc_batch")
    report = run_batch(paths, out, scheduler="synchronous", progress=False)
    assert not report.failed, report.to_dict()["failed"]
    written = write_folder_report(out)
    assert written[0] == out / "report.html"
    assert sorted(p.parent.name for p in written[1:]) == sorted(Path(n).stem for n in GC_TRIALS)
    return out


def _group(out: Path) -> dict:
    return json.loads((out / "group_summary.json").read_text(encoding="utf-8"))


def test_group_summary_pools_the_measured_peaks(gc_batch: Path) -> None:
    group = _group(gc_batch)
    assert group["measured_trials"] == sorted(Path(n).stem for n in GC_TRIALS)
    summaries = {n: json.loads((gc_batch / n / "summary.json").read_text()) for n in group["measured_trials"]}
    medial = group["measured_vs_estimated"]["tibiofemoral_medial"]["value"]
    measured = [s["measured_peaks_bw"]["tibiofemoral_medial"]["value"] for s in summaries.values()]
    estimated = [s["peaks_bw"]["tibiofemoral_medial"]["value"] for s in summaries.values()]
    assert medial["measured"]["mean"] == pytest.approx(np.mean(measured), abs=1e-4)
    assert medial["measured"]["sd"] == pytest.approx(np.std(measured, ddof=1), abs=1e-4)
    assert medial["estimated_minus_measured"]["mean"] == pytest.approx(np.mean(estimated) - np.mean(measured), abs=2e-4)
    assert group["measured_peaks_bw"]["tibiofemoral_total"]["value"]["n"] == 2


def test_group_report_shows_measured_against_estimated(gc_batch: Path) -> None:
    text = (gc_batch / "report.html").read_text(encoding="utf-8")
    assert (
        "Measured in vivo against estimated" in text and "2 trial(s) carry tibiofemoral contact forces measured" in text
    )
    medial = _group(gc_batch)["measured_vs_estimated"]["tibiofemoral_medial"]["value"]
    row = re.search(
        r'<table id="group-measured-peaks">.*?<tr><td>tibiofemoral medial</td><td>over the cycle</td>(.*?)</tr>',
        text,
        re.S,
    ).group(1)
    cells = re.findall(r'<td class="num">([^<]*)</td>', row)
    assert cells[0] == f"{medial['measured']['mean']:.3f} ± {medial['measured']['sd']:.3f}"
    assert cells[2] == f"{medial['estimated']['mean']:.3f} ± {medial['estimated']['sd']:.3f}"
    assert (
        cells[4]
        == f"{medial['estimated_minus_measured']['mean']:+.3f} ± {medial['estimated_minus_measured']['sd']:.3f}"
    )
    assert 'id="group-measured-metrics"' in text and 'id="group-peaks"' in text
    # Mean ± SD curves of the joint forces, contributors at the peaks, links to the trial reports.
    assert "mean ± SD over 2 cycles of 2 trials" in text
    assert 'id="group-contrib-tibiofemoral_medial"' in text and "largest shares at the group mean" in text
    for name in GC_TRIALS:
        assert f'href="{Path(name).stem}/report.html"' in text
    assert not re.search(r'(src|href)="(https?:)?//', text)  # self-contained


def test_trial_reports_show_the_measured_forces(gc_batch: Path) -> None:
    stem = Path(GC_TRIALS[0]).stem
    text = (gc_batch / stem / "report.html").read_text(encoding="utf-8")
    summary = json.loads((gc_batch / stem / "summary.json").read_text())
    assert 'id="measured"' in text and 'id="measured-metrics"' in text
    measured = summary["measured_peaks_bw"]["tibiofemoral_medial"]["value"]
    estimated = summary["peaks_bw"]["tibiofemoral_medial"]["value"]
    row = re.search(
        r'<table class="measured-peaks">.*?<tr><td>tibiofemoral medial</td><td>over the cycle</td>(.*?)</tr>',
        text,
        re.S,
    ).group(1)
    cells = re.findall(r'<td class="num">([^<]*)</td>', row)
    assert float(cells[0]) == pytest.approx(measured, abs=1e-3) and float(cells[2]) == pytest.approx(
        estimated, abs=1e-3
    )
    assert float(cells[4]) == pytest.approx(estimated - measured, abs=2e-3)


@pytest.mark.skipif(
    not CHROMIUM.exists(), reason="/usr/bin/chromium absent (apt-get install chromium) — headless render not checked"
)
def test_group_report_renders_in_headless_chromium(gc_batch: Path, tmp_path: Path) -> None:
    """The page renders, and its first figure (measured in black, estimated in blue,
    each with its SD band) is drawn where the measured section is."""
    from matplotlib.image import imread

    shot = tmp_path / "shot.png"
    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        f"--screenshot={shot}",
        "--window-size=1200,1600",
        (gc_batch / "report.html").resolve().as_uri(),
    ]
    done = subprocess.run(cmd, capture_output=True, timeout=90, check=False)
    assert shot.is_file(), done.stderr.decode(errors="replace")[-2000:]
    pixels = (imread(str(shot))[..., :3] * 255).round()
    assert pixels.shape[:2] == (1600, 1200)
    # Below the trial table (two rows) comes the measured-vs-estimated figure: its
    # estimated curve's blue (#1f5fbf) and the measured curve's black both show.
    figure = pixels[450:1100]
    blue = (np.abs(figure - np.array([31, 95, 191])) < 30).all(axis=-1)
    black = (figure < 40).all(axis=-1)
    assert blue.sum() > 500 and black.sum() > 500
