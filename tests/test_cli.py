"""The command-line interface, run as a user would (``musclecontrib ...``)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr
from click.testing import CliRunner

from musclecontrib.cli import app

runner = CliRunner()


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "musclecontrib.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_inspect_json_on_the_schreiber_trial(schreiber_walk: Path) -> None:
    result = runner.invoke(app, ["inspect", str(schreiber_walk), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["subject"]["mass_kg"] == pytest.approx(67.0)
    assert data["subject"]["height_m"] == pytest.approx(1.655, abs=1e-3)
    assert data["point_rate_hz"] == 100.0
    assert data["frames"] == 387
    assert data["markers_missing"] == []
    assert len(data["plates"]) == 2
    for plate in data["plates"]:
        assert len(plate["stance"]) == 1
        assert 0.95 <= plate["peak_vertical_bw"] <= 1.25
    assert len(data["emg_channels"]) == 8
    assert len(data["cycles"]["right"]) == 1
    start, end = data["cycles"]["right"][0]
    assert start == pytest.approx(1.33, abs=0.011) and end == pytest.approx(3.81, abs=0.011)
    assert {e["kind"] for e in data["events"]} == {"foot_strike", "foot_off"}


def test_inspect_reports_a_missing_file_on_one_line(tmp_path: Path) -> None:
    missing = tmp_path / "nope.c3d"
    result = _run("inspect", str(missing))
    assert result.returncode == 2
    assert "nope.c3d" in result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_inspect_rejects_a_corrupt_file(tmp_path: Path, schreiber_walk: Path) -> None:
    broken = tmp_path / "broken.c3d"
    broken.write_bytes(schreiber_walk.read_bytes()[:3000])
    result = _run("inspect", str(broken))
    assert result.returncode == 2
    assert "broken.c3d" in result.stderr and "Traceback" not in result.stderr


def test_ankle_points_choice_is_checked(moissenet_gait: Path, tmp_path: Path) -> None:
    for command in (
        ["kinematics", str(moissenet_gait)],
        ["analyse", str(moissenet_gait), "--out", str(tmp_path / "o")],
    ):
        result = runner.invoke(app, [*command, "--ankle-points", "talus"])
        assert result.exit_code == 2
        assert "--ankle-points must be one of method, authors_offset, tlem_talocrural" in result.output


def test_patellofemoral_choice_is_checked(moissenet_gait: Path, tmp_path: Path) -> None:
    for command in (
        ["kinematics", str(moissenet_gait)],
        ["analyse", str(moissenet_gait), "--out", str(tmp_path / "o")],
        ["batch", str(moissenet_gait), "--out", str(tmp_path / "b")],
    ):
        result = runner.invoke(app, [*command, "--patellofemoral", "sancisi"])
        assert result.exit_code == 2
        assert "--patellofemoral must be one of method, tlem2, tlem2_a6, got 'sancisi'" in result.output


def test_kinematics_rejects_a_bad_side(schreiber_walk: Path) -> None:
    result = runner.invoke(app, ["kinematics", str(schreiber_walk), "--side", "middle"])
    assert result.exit_code == 2
    assert "--side must be one of right, left" in result.output


def test_kinematics_reports_a_missing_marker(tmp_path: Path, schreiber_walk: Path) -> None:
    mapping = tmp_path / "map.csv"
    mapping.write_text("R_FLE,R_KNEE_LAT\n")
    result = runner.invoke(app, ["kinematics", str(schreiber_walk), "--marker-map", str(mapping)])
    assert result.exit_code == 2
    assert "R_FLE" in result.output and "2014001_C1_01.c3d" in result.output


def test_demo_runs_without_any_file(tmp_path: Path) -> None:
    result = runner.invoke(app, ["demo", "--out", str(tmp_path / "demo")])
    assert result.exit_code == 0, result.output
    assert "SYNTHETIC" in result.output
    summary = json.loads((tmp_path / "demo" / "kinematics.json").read_text())
    assert summary["synthetic"] is True
    assert summary["failed_frames"] == []
    assert summary["max_constraint_residual"] < 1e-8
    report = (tmp_path / "demo" / "report.html").read_text()
    assert "SYNTHETIC DATA" in report and "data:image/png;base64," in report
    analysis = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert analysis["synthetic"] is True
    assert analysis["qp"]["failed"] == []
    assert analysis["closure"]["grf_max_abs_error_bw"] < 1e-6


def test_analyse_writes_results_and_summary(tmp_path: Path, moissenet_gait: Path) -> None:
    out = tmp_path / "out"
    result = runner.invoke(app, ["analyse", str(moissenet_gait), "--out", str(out), "--json", "--figures"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["qp"]["failed"] == [] and data["qp"]["frames"] == 103
    assert data["qp"]["max_equality_residual"] < 1e-6
    for key in ("subject", "model", "cycles", "qp", "peaks_bw"):
        assert key in data
    assert 3.0 < data["peaks_bw"]["hip_contact_superior_inferior"]["value"] < 6.0
    # Contributions (METHOD.md §7): closure, and the paper's finding that only the
    # quadriceps contribute to the patellar tendon.
    assert data["closure"]["grf_max_abs_error_bw"] < 1e-6
    assert data["closure"]["lambda1_max_abs_error_bw"] < 1e-6
    top = data["top_contributors"]
    assert {"grf_vertical", "free_moment", "patellar_tendon", "tibia_bone"} <= set(top)
    assert set(top["patellar_tendon"]["positive"]) <= {
        "vastus_medialis",
        "vastus_intermedius",
        "vastus_lateralis",
        "rectus_femoris",
    }
    assert top["patellar_tendon"]["negative"] == []
    assert (out / "results.nc").stat().st_size > 0
    assert json.loads((out / "summary.json").read_text()) == data
    # results.nc holds the contributions: per frame they add up to the optimised forces
    # and to the measured ground reaction; the mean cycle's to the force's mean curve.
    import xarray as xr

    with xr.open_dataset(out / "results.nc") as ds:
        total = ds["contribution_force"].sum("contributor")
        assert float(abs(total - ds["joint_force"]).max()) < 1e-6 * ds.attrs["body_weight_n"]
        force = (
            ds["contribution_ground_wrench"].sum("contributor").sel(wrench_component=["force.x", "force.y", "force.z"])
        )
        measured = ds["ground_reaction_force"].where(ds["stance"], 0.0)
        assert float(abs(force.values - measured.values).max()) < 1e-6 * ds.attrs["body_weight_n"]
        mean = ds["contribution_mean_bw"].sum("contributor")
        assert float(abs(mean - ds["target_mean_bw"]).max()) < 1e-6
        assert set(ds["contributor"].values[-2:]) == {"gravity", "motion"}
        support = ds["support_mean_bw"].sel(target="grf_vertical")
        assert float(support.max()) == pytest.approx(
            data["closure"]["remainder_support_peak_bw"]["grf.force.y"], rel=0.2
        )
        assert ds["contribution_mean_bw"].attrs["units"] == "BW"
    assert data["settings"]["contributions"]["reaction_columns"] == "all"
    assert data["contribution_metric"] == data["settings"]["contributions"]["metric"] == "subject_length"
    assert data["closure"]["cancellation_ratio"]["patellar_tendon"] == pytest.approx(1.0, abs=0.01)
    assert not list(out.glob(".*.part"))
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "comparison.png" in figures and "patellofemoral.png" in figures
    assert all((out / "figures" / name).read_bytes()[:4] == b"\x89PNG" for name in figures)


def test_analyse_contribution_weights(tmp_path: Path, moissenet_gait: Path) -> None:
    out = tmp_path / "out"
    result = runner.invoke(
        app,
        [
            "analyse",
            str(moissenet_gait),
            "--out",
            str(out),
            "--json",
            "--reaction-columns",
            "all_but_free_moment",
            "--reaction-weight",
            "0.02",
        ],
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["contribution_settings"]["reaction_columns"] == "all_but_free_moment"
    assert data["settings"]["contributions"]["reaction_weight"] == 0.02
    assert data["closure"]["lambda1_max_abs_error_bw"] < 1e-6
    assert data["contribution_metric"] == "subject_length"
    import xarray as xr

    with xr.open_dataset(out / "results.nc") as ds:
        assert ds.attrs["contribution_metric"] == "subject_length"
    authors = runner.invoke(
        app,
        [
            "analyse",
            str(moissenet_gait),
            "--out",
            str(tmp_path / "authors"),
            "--json",
            "--contribution-metric",
            "authors_bstar",
            "--reaction-columns",
            "all_but_sixth",
        ],
    )
    assert authors.exit_code == 0, authors.output
    assert json.loads(authors.stdout)["contribution_metric"] == "authors_bstar"
    with xr.open_dataset(tmp_path / "authors" / "results.nc") as ds:
        assert ds.attrs["contribution_metric"] == "authors_bstar"
    bad = runner.invoke(app, ["analyse", str(moissenet_gait), "--out", str(out), "--contribution-metric", "metre"])
    assert bad.exit_code == 2 and "--contribution-metric" in bad.output
    bad = runner.invoke(app, ["analyse", str(moissenet_gait), "--out", str(out), "--reaction-columns", "five"])
    assert bad.exit_code == 2 and "--reaction-columns" in bad.output
    bad = runner.invoke(app, ["analyse", str(moissenet_gait), "--out", str(out), "--reaction-weight", "0"])
    assert bad.exit_code == 2 and "reaction_weight" in bad.output


def test_geometry_command_checks_and_figure(tmp_path: Path) -> None:
    figure = tmp_path / "arms.png"
    result = runner.invoke(app, ["geometry", "--model", "delp1990", "--figure", str(figure), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["counts"]["lines"] == 43
    assert {c["check"] for c in data["checks"]} >= {"gluteus_medius_abduction", "soleus_plantarflexion"}
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_batch_and_export_commands(tmp_path: Path, moissenet_gait: Path, schreiber_walk: Path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    (data / "gait2.mat").write_bytes(moissenet_gait.read_bytes())
    (data / "corrupt.c3d").write_bytes(schreiber_walk.read_bytes()[:3000])
    out = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(data / "*"), "--out", str(out), "--json"])
    assert result.exit_code == 1, result.output  # one trial failed, the other was analysed
    report = json.loads(result.stdout)
    outcome = {Path(t["file"]).name: t for t in report["trials"]}
    assert outcome["gait2.mat"]["status"] == "done"
    assert outcome["corrupt.c3d"]["status"] == "failed" and "corrupt.c3d" in outcome["corrupt.c3d"]["error"]
    again = json.loads(runner.invoke(app, ["batch", str(data / "*"), "--out", str(out), "--json"]).stdout)
    assert {Path(t["file"]).name: t["status"] for t in again["trials"]}["gait2.mat"] == "skipped"
    folder = out / "gait2"
    exported = runner.invoke(
        app, ["export", str(folder), "--quantities", "muscle_forces,contributions,frame_contributions"]
    )
    assert exported.exit_code == 0, exported.output
    assert (folder / "muscle_forces.csv").read_text().startswith("frame,time_s [s],adductor_brevis [N],")
    assert not (folder / "joint_forces.csv").exists()  # not among the chosen quantities
    frame_header, frame_rows = (folder / "frame_contributions.csv").read_text().split("\n", 1)
    assert ",patellar_tendon [N]," in frame_header and "\nvastus_medialis,muscle," in frame_rows
    assert (
        ",grf_vertical mean [BW],grf_vertical sd [BW]," in (folder / "contributions.csv").read_text().split("\n", 1)[0]
    )
    assert "version=1\nnRows=103" in (folder / "joint_forces.sto").read_text()
    assert (folder / "muscle_forces.sto").read_text().count("\t") > 38 * 103  # per muscle by default
    unknown = runner.invoke(app, ["export", str(folder), "--quantities", "forces"])
    assert unknown.exit_code == 2 and "'forces'" in unknown.output and "muscle_forces" in unknown.output
    missing = runner.invoke(app, ["export", str(tmp_path / "nowhere")])
    assert missing.exit_code == 2 and "results.nc" in missing.output
    # The batch folder itself: each analysed trial exported, then the group report.
    (out / "gait2" / "joint_forces.csv").unlink(missing_ok=True)
    exported = runner.invoke(app, ["export", str(out), "--no-sto"])
    assert exported.exit_code == 0, exported.output
    assert (out / "gait2" / "joint_forces.csv").is_file() and not (out / "corrupt").joinpath(
        "joint_forces.csv"
    ).exists()
    reported = runner.invoke(app, ["report", str(out)])
    assert reported.exit_code == 0, reported.output
    assert f"wrote {out / 'report.html'}, {out / 'gait2' / 'report.html'}" in reported.output
    group = (out / "report.html").read_text(encoding="utf-8")
    assert "group report" in group and 'href="gait2/report.html"' in group
    assert "<td>corrupt</td>" in group  # the failed trial, with its error
    foreign = runner.invoke(app, ["report", str(tmp_path / "data")])
    assert foreign.exit_code == 2 and "not a musclecontrib output folder: looked for" in foreign.output


def test_analyse_emg_map(tmp_path: Path, moissenet_gait: Path) -> None:
    emg = moissenet_gait.parent / "emg.mat"
    if not emg.exists():
        pytest.skip(f"{emg} absent")
    table = tmp_path / "channels.json"
    table.write_text(json.dumps({"channels": {"soleus": "gastrocnemius_lateralis"}}))
    result = runner.invoke(
        app,
        [
            "analyse",
            str(moissenet_gait),
            "--emg",
            str(emg),
            "--emg-map",
            str(table),
            "--out",
            str(tmp_path / "out"),
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["emg_concordance_percent"]["channels"] == {"soleus": "gastrocnemius_lateralis"}
    assert data["settings"]["emg_mapping"] == str(table.absolute())
    bad = tmp_path / "bad.json"
    bad.write_text('{"labels": {}}')
    refused = runner.invoke(app, ["analyse", str(moissenet_gait), "--emg-map", str(bad), "--out", str(tmp_path / "x")])
    assert refused.exit_code == 2 and "bad.json" in refused.output and not (tmp_path / "x").exists()


def test_analyse_timings(tmp_path: Path, moissenet_gait: Path) -> None:
    """--timings prints the stage split and stores it in summary.json; without it the
    summary has no timings."""
    from musclecontrib.timing import STAGES

    result = runner.invoke(app, ["analyse", str(moissenet_gait), "--out", str(tmp_path / "t"), "--timings"])
    assert result.exit_code == 0, result.output
    assert "timings" in result.output and "ms/frame" in result.output
    split = json.loads((tmp_path / "t" / "summary.json").read_text())["timings"]
    expected = ["read", "preprocess", "kinematics", "lever_arms", "dynamics", "qp", "contributions", "results", "write"]
    assert list(split["seconds"]) == expected and all(s in STAGES for s in expected)
    assert split["frames"] == 103
    assert all(v >= 0 for v in split["seconds"].values())
    assert abs(sum(split["seconds"].values()) - split["total_s"]) < 1e-5
    assert split["ms_per_frame"]["qp"] == pytest.approx(1e3 * split["seconds"]["qp"] / 103, rel=1e-3, abs=1e-4)
    plain = runner.invoke(app, ["analyse", str(moissenet_gait), "--out", str(tmp_path / "p"), "--json"])
    assert plain.exit_code == 0 and "timings" not in json.loads(plain.stdout)


def test_analyse_both_sides_reports_the_limb_it_cannot_analyse(
    tmp_path: Path, pig_walk: Path, pig_static: Path
) -> None:
    """The Plug-in-Gait pair's right stance is off its plate: --side both analyses the
    left limb into DIR/left, says why the right one is not analysed, and exits 1."""
    walk, static = pig_walk, pig_static
    out = tmp_path / "both"
    result = runner.invoke(
        app,
        [
            "analyse",
            str(walk),
            "--static",
            str(static),
            "--protocol",
            "plug-in-gait",
            "--sex",
            "female",
            "--side",
            "both",
            "--out",
            str(out),
            "--json",
        ],
    )
    assert result.exit_code == 1, result.output
    data = json.loads(result.output)
    assert "no full right cycle" in data["right"]["error"] and "--side left" in data["right"]["error"]
    assert data["left"]["subject"]["side"] == "left"
    assert (out / "left" / "results.nc").is_file() and not (out / "right").exists()


def test_analyse_both_sides_fails_with_both_reasons(tmp_path: Path, moissenet_gait: Path) -> None:
    """gait2.mat (the authors' toolbox format) holds a right limb only."""
    result = runner.invoke(app, ["analyse", str(moissenet_gait), "--side", "both", "--out", str(tmp_path / "o")])
    assert result.exit_code == 1, result.output
    assert "== right limb →" in result.output and "== left limb: not analysed:" in result.output
    assert "right limb only" in result.output
    bad = runner.invoke(app, ["analyse", str(moissenet_gait), "--side", "middle", "--out", str(tmp_path / "o")])
    assert bad.exit_code == 2 and "--side" in bad.output


def test_report_and_export_on_a_both_limbs_folder(tmp_path: Path, schreiber_walk: Path, schreiber_static: Path) -> None:
    """The folder analyse --side both wrote: report puts both limbs side by side, export
    writes each limb's files in its folder (issue 23: both said DIR/results.nc was missing)."""
    out = tmp_path / "both"
    result = runner.invoke(
        app,
        [
            "analyse",
            str(schreiber_walk),
            "--static",
            str(schreiber_static),
            "--side",
            "both",
            "--out",
            str(out),
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    exported = runner.invoke(app, ["export", str(out)])
    assert exported.exit_code == 0, exported.output
    for limb in ("right", "left"):
        assert (out / limb / "joint_forces.csv").read_text().startswith("frame,time_s [s],")
        assert (out / limb / "joint_forces.sto").is_file()
    reported = runner.invoke(app, ["report", str(out)])
    assert reported.exit_code == 0, reported.output
    text = (out / "report.html").read_text(encoding="utf-8")
    assert "(both limbs)" in text and 'id="limb-peaks-table"' in text
    assert 'id="right-peaks-table"' in text and 'id="left-peaks-table"' in text
    right = json.loads((out / "right" / "summary.json").read_text())["peaks_bw"]["tibiofemoral_total"]["value"]
    left = json.loads((out / "left" / "summary.json").read_text())["peaks_bw"]["tibiofemoral_total"]["value"]
    assert (
        "<tr><td>tibiofemoral total</td><td>value</td>"
        f'<td class="num">{right:+.3f}</td><td class="num">{left:+.3f}</td>' in text
    )


@pytest.mark.parametrize(
    ("option", "value", "words"), [("--emg-weight", "-1", "--emg-weight"), ("--emg-delay", "2", "--emg-delay")]
)
def test_analyse_refuses_bad_emg_informed_options(tmp_path, option, value, words) -> None:
    from musclecontrib.cli import app

    result = runner.invoke(app, ["analyse", "missing.mat", "--out", str(tmp_path), "--emg-informed", option, value])
    assert result.exit_code == 2
    assert words in result.output and "Traceback" not in result.output


def test_no_arguments_print_the_help_and_exit_2() -> None:
    result = runner.invoke(app, [])
    assert result.exit_code == 2
    assert result.output.startswith("Usage: ") and "Commands:" in result.output
    commands = ["inspect", "kinematics", "analyse", "batch", "export", "report", "geometry", "demo"]
    listed = [line.split()[0] for line in result.output.split("Commands:")[1].splitlines() if line[2:3].isalpha()]
    assert listed == commands  # in the order they were registered, not sorted
    # each command's first paragraph in full, not cut to one line
    assert "and how well each packaged protocol fits." in " ".join(result.output.split())


def test_help_shows_the_arguments_types_flags_and_defaults() -> None:
    result = runner.invoke(app, ["analyse", "--help"], terminal_width=200)
    assert result.exit_code == 0, result.output
    text = result.output
    arguments, options = text.split("Arguments:")[1].split("Options:")
    assert "TRIAL" in arguments and "Trial file: .c3d, the authors' toolbox .mat" in arguments
    assert "[required]" in arguments
    assert "--out <path>" in options and "--mass <float>" in options and "--max-gap <int>" in options
    assert "--side <str>" in options and "[default: right]" in options
    assert "--emg-loo / --no-emg-loo" in options and "[default: emg-loo]" in options
    assert "--json " in options and "--json <" not in options  # a flag alone, no value


def test_a_run_of_the_command_line_imports_neither_typer_nor_pydantic(tmp_path: Path) -> None:
    """The command line is plain click: Typer (and the pydantic it builds one adapter
    per option with) cost 0.2-0.3 s of start-up (issue #21)."""
    code = (
        "import sys\n"
        "from click.testing import CliRunner\n"
        "from musclecontrib.cli import app\n"
        f"result = CliRunner().invoke(app, ['analyse', 'missing.mat', '--out', {str(tmp_path)!r}])\n"
        "print(result.exit_code, 'typer' in sys.modules, 'pydantic' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["2", "False", "False"]


_MAIN = """
import sys
from musclecontrib.cli import main
sys.argv = ["musclecontrib", *sys.argv[1:]]
try:
    main()
finally:
    loaded = [m for m, mod in sys.modules.items() if mod is not None and m.split(".")[0] in ("dask", "distributed")]
    print("DASK", len(loaded), file=sys.stderr)
"""


def test_the_console_script_runs_an_analysis_without_dask(tmp_path: Path, moissenet_gait: Path) -> None:
    """Outside ``batch`` the console script blocks dask, which xarray would otherwise
    import for its probes (~0.7 s): the analysis is written all the same."""
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-c", _MAIN, "analyse", str(moissenet_gait), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "DASK 0" in done.stderr.splitlines(), done.stderr
    with xr.open_dataset(out / "results.nc") as ds:
        assert ds.sizes["frame"] > 0
