"""The self-contained HTML report (musclecontrib.report.html)."""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from musclecontrib.errors import MuscleContribError
from musclecontrib.report.html import REPORT_NAME, ReportError, render_report, write_report

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DATA_URI = re.compile(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"')
CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def analysed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real ``analyse --figures`` output directory of the synthetic trial."""
    from musclecontrib.pipeline import AnalysisSettings, analyse
    from musclecontrib.synthetic import make_walking_trial

    out = tmp_path_factory.mktemp("analysed")
    analyse(make_walking_trial(), None, AnalysisSettings(), out, synthetic=True, figures=True)
    return out


@pytest.fixture(scope="module")
def report(analysed: Path) -> tuple[Path, str]:
    path = write_report(analysed)
    return path, path.read_text(encoding="utf-8")


@pytest.fixture()
def no_figures(analysed: Path, tmp_path: Path) -> Path:
    """The same results without the figures/ folder."""
    out = tmp_path / "nofig"
    out.mkdir()
    for name in ("summary.json", "results.nc"):
        shutil.copy2(analysed / name, out / name)
    return out


def _images(text: str) -> list[bytes]:
    return [base64.b64decode(b, validate=True) for b in DATA_URI.findall(text)]


def _distinct_colours(pixels: np.ndarray) -> int:
    """Number of distinct RGB colours of an (h, w, 3) float image in [0, 1]."""
    rgb = (pixels * 255).round().astype(np.uint32).reshape(-1, 3)
    return int(np.unique((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]).size)


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text(encoding="utf-8"))


def test_default_path_and_atomic_write(analysed: Path, report: tuple[Path, str]) -> None:
    path, text = report
    assert path == analysed / REPORT_NAME
    assert text.startswith("<!DOCTYPE html>")
    assert text.rstrip().endswith("</html>")
    assert not list(analysed.glob(f".{REPORT_NAME}.*.part"))


def test_synthetic_banner(report: tuple[Path, str]) -> None:
    _, text = report
    assert 'id="synthetic-banner"' in text
    assert text.index("SYNTHETIC DATA") < text.index("<h1>")


def test_trial_quality_and_solver_health(analysed: Path, report: tuple[Path, str]) -> None:
    _, text = report
    data = _summary(analysed)
    assert f"{data['subject']['mass_kg']:.1f} kg" in text
    assert html.escape(data["source"]) in text
    assert f"{data['kinematics']['marker_rms_mm']:.2f} mm" in text
    assert f"{data['kinematics']['max_constraint_residual']:.2e}" in text
    assert f"{data['qp']['max_equality_residual']:.2e} N" in text
    assert f"{data['qp']['median_solve_ms']:.3f} ms/frame" in text
    assert f"<th>QP frames</th><td>{data['qp']['frames']}</td>" in text
    for heading in ("failed frames", "fallback frames"):
        assert f"<th>{heading}</th>" in text


def test_peaks_table(analysed: Path, report: tuple[Path, str]) -> None:
    _, text = report
    peaks = _summary(analysed)["peaks_bw"]
    assert len(peaks) >= 10
    table = text[text.index('id="peaks-table"') :]
    table = table[: table.index("</table>")]

    def cells(entry: dict) -> str:
        value = "–" if entry.get("value") is None else f"{entry['value']:+.3f}"
        percent = "–" if entry.get("percent") is None else f"{entry['percent']:.0f}"
        return f'<td class="num">{value}</td><td class="num">{percent}</td>'

    data = _summary(analysed)
    for key, peak in peaks.items():
        edge = f'<span class="warn">at the {peak["at_edge"].replace("_", " ")}</span>' if peak.get("at_edge") else ""
        row = (
            f"<tr><td>{key.replace('_', ' ')}</td>{cells(peak)}<td>{edge}</td>"
            f"{cells(data['swing_peaks_bw'][key])}{cells(data['cycle_extremes_bw'][key])}</tr>"
        )
        assert row in table, key


def test_shares_at_the_peaks(analysed: Path, report: tuple[Path, str]) -> None:
    """Every force's first, second and swing peak with its shares (summary.json →
    stance_peaks): the value, the largest shares inline, every muscle in the fold."""
    _, text = report
    forces = _summary(analysed)["stance_peaks"]
    assert "tibiofemoral_medial" in forces
    for force, entry in forces.items():
        for key in ("first_peak", "second_peak", "swing_peak"):
            peak = entry.get(key)
            if not peak:
                continue
            start = text.index(f'<tr id="shares-{force}-{key}">')
            row = text[start : text.index("</tr>", start)]
            assert f'<td class="num">{peak["value"]:+.3f}</td>' in row
            listed = re.findall(r'<li class="(?:pos|neg)">([^<]+) [-+][0-9.]+</li>', row)
            shares = list(peak["shares"])
            assert listed[: min(6, len(shares))] == [n.replace("_", " ") for n in shares[:6]], (force, key)
            if len(shares) > 6:
                assert f"all {len(shares)} muscles" in row and len(listed) == 6 + len(shares)
        if entry["second_peak"] is None and entry["note"]:
            assert entry["note"] in text[text.index(f'<tr id="shares-{force}-second_peak">') :]


def test_every_force_lists_its_contributors(analysed: Path, report: tuple[Path, str]) -> None:
    _, text = report
    top = _summary(analysed)["top_contributors"]
    assert top
    n_negative = 0
    for force, entry in top.items():
        start = text.index(f'<tr id="contrib-{force}">')
        row = text[start : text.index("</tr>", start)]
        for side, css in (("positive", "pos"), ("negative", "neg")):
            listed = re.findall(rf'<li class="{css}">([^<(]+) \(', row)
            # Every contributor, in the summary's (ranked) order, with its peak.
            assert [name.strip() for name in listed] == [n.replace("_", " ") for n in entry[side]], (force, side)
        n_negative += len(entry["negative"])
    assert n_negative > 0


def test_figures_embedded_as_png(analysed: Path, report: tuple[Path, str]) -> None:
    _, text = report
    files = sorted((analysed / "figures").glob("*.png"))
    images = _images(text)
    assert len(files) >= 7
    assert len(images) == len(files)
    assert all(png.startswith(PNG_SIGNATURE) for png in images)
    assert sorted(images) == sorted(p.read_bytes() for p in files)


def test_no_external_resources(report: tuple[Path, str]) -> None:
    _, text = report
    assert not re.search(r'(src|href)\s*=\s*["\']?\s*(https?:|//)', text, re.IGNORECASE)
    assert "<script" not in text.lower()
    assert "<link" not in text.lower()
    assert "@import" not in text and "url(" not in text


def test_emg_closure_and_settings(analysed: Path, report: tuple[Path, str]) -> None:
    _, text = report
    data = _summary(analysed)
    emg = data["emg_concordance_percent"]
    assert emg is not None
    assert f"{emg['mean']:.1f} ± {emg['sd']:.1f} %" in text
    table = text[text.index('id="emg-table"') :]
    for muscle, value in emg["per_muscle"].items():
        assert f"<td>{muscle.replace('_', ' ')}</td>" in table
        assert f'<td class="num">{value:.1f}</td>' in table
    assert f"{data['closure']['lambda1_max_abs_error_bw']:.2e}" in text
    assert f"with the metric <code>{data['contribution_metric']}</code>" in text
    # One row per force: motion, support, rest and cancellation ratio, in that order.
    remainder = text[text.index('id="remainder-table"') :]
    remainder = remainder[: remainder.index("</table>")]
    closure = data["closure"]
    row = remainder[remainder.index("<td>tibia bone</td>") :]
    row = row[: row.index("</tr>")]
    expected = [
        closure[k]["tibia_bone"]
        for k in ("remainder_peak_bw", "remainder_support_peak_bw", "remainder_inertial_peak_bw", "cancellation_ratio")
    ]
    assert row.count('<td class="num">') == 4
    assert [float(v.split("<")[0]) for v in row.split('<td class="num">')[1:]] == pytest.approx(expected, rel=1e-2)
    settings = html.escape(json.dumps(data["settings"], indent=2, sort_keys=True, ensure_ascii=False))
    assert f"<pre>{settings}</pre>" in text
    assert text.index("<details>") > text.index('id="settings"')


def test_figures_drawn_from_results_when_absent(no_figures: Path) -> None:
    path = write_report(no_figures, path=no_figures / "elsewhere" / "r.html")
    text = path.read_text(encoding="utf-8")
    assert not (no_figures / REPORT_NAME).exists()
    images = _images(text)
    # Hip, knee, patellofemoral, ankle and bone forces, and the muscle forces.
    assert len(images) == 6
    assert all(png.startswith(PNG_SIGNATURE) for png in images)
    assert "drawn from results.nc" in text
    import io

    from matplotlib.image import imread

    pixels = imread(io.BytesIO(images[-1]))
    assert pixels.shape[0] > 300 and pixels.shape[1] > 600
    assert np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0).shape[0] > 50


def test_text_is_escaped_and_no_banner_for_real_data(no_figures: Path) -> None:
    data = _summary(no_figures)
    data["synthetic"] = False
    data["source"] = '<script>alert("x")</script>.c3d'
    data["emg_concordance_percent"] = None
    (no_figures / "summary.json").write_text(json.dumps(data), encoding="utf-8")
    (no_figures / "results.nc").unlink()
    text = render_report(no_figures)
    assert "<script" not in text
    assert html.escape(data["source"]) in text
    assert 'id="synthetic-banner"' not in text
    assert "No EMG" in text
    assert not _images(text)
    assert "no figures to show" in text


def test_missing_or_bad_summary(tmp_path: Path) -> None:
    with pytest.raises(ReportError, match=re.escape(str(tmp_path / "summary.json"))):
        write_report(tmp_path)
    (tmp_path / "summary.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(MuscleContribError, match="not a readable summary.json"):
        write_report(tmp_path)
    assert not (tmp_path / REPORT_NAME).exists()


def test_bad_figure_is_refused(no_figures: Path) -> None:
    (no_figures / "figures").mkdir()
    (no_figures / "figures" / "hip.png").write_bytes(b"GIF89a not a png")
    with pytest.raises(ReportError, match=r"hip\.png: not a PNG"):
        write_report(no_figures)


@pytest.mark.skipif(
    not CHROMIUM.exists(), reason="/usr/bin/chromium absent (apt-get install chromium) — headless render not checked"
)
def test_headless_chromium_renders(report: tuple[Path, str], tmp_path: Path) -> None:
    from matplotlib.image import imread

    path, _ = report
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
        "--window-size=1200,3000",
        path.resolve().as_uri(),
    ]
    done = subprocess.run(cmd, capture_output=True, timeout=60, check=False)
    assert shot.is_file(), done.stderr.decode(errors="replace")[-2000:]
    assert shot.read_bytes().startswith(PNG_SIGNATURE)
    pixels = imread(str(shot))[..., :3]
    assert pixels.shape[:2] == (3000, 1200)
    assert _distinct_colours(pixels) > 2000  # text, tables and anti-aliased figure curves
    # The banner's red (#b00020) fills the top of the page.
    top = (pixels[:60] * 255).round()
    red = (np.abs(top - np.array([176, 0, 32])) < 12).all(axis=-1)
    assert red.mean() > 0.5
    # Below the tables (from y = 2000 px the page shows the comparison and ground-reaction
    # figures): the figures' curves and legends give thousands of colours, where text and
    # tables alone (the report without figures) give about 1,500.
    assert _distinct_colours(pixels[2000:]) > 4000


def test_failed_frames_come_with_their_cause(no_figures: Path) -> None:
    data = _summary(no_figures)
    data["qp"]["failed"] = [330, 331]
    data["qp"]["infeasibility"] = [
        {
            "frames": [330, 331],
            "count": 2,
            "consistent": False,
            "joint": "ankle",
            "axis_proximal_scs": [0.15, -0.94, 0.3],
            "blocking_forces": ["ankle.tical", "ankle.cafil"],
            "violation_n": [0.26, 0.5],
            "why": "infeasible by 0.26–0.5 N: no admissible force drives the ankle <x>",
        }
    ]
    (no_figures / "summary.json").write_text(json.dumps(data), encoding="utf-8")
    text = render_report(no_figures)
    assert "why frames 330–331 failed" in text
    assert "no admissible force drives the ankle &lt;x&gt;" in text
