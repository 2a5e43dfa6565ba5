"""Batch analysis on Dask: outputs per trial, failures recorded, resumable runs, group
summary, subject overrides, static trials (subjects CSV, pattern) and marker maps."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from musclecontrib.batch import (
    analyse_one,
    analysis_jobs,
    error_message,
    group_summary,
    run_batch,
    settings_from_dict,
    with_side,
)
from musclecontrib.cli import app
from musclecontrib.errors import MuscleContribError, TrialReadError
from musclecontrib.pipeline import AnalysisSettings, KinematicsSettings

runner = CliRunner()


def _batch_json(out: Path) -> dict:
    return json.loads((out / "batch.json").read_text(encoding="utf-8"))


def _renamed_copy(source: Path, target: Path, prefix: str = "LAB_") -> dict[str, str]:
    """Write ``source`` to ``target`` with every right-side marker label prefixed, as
    another lab's labels; return the mapping back to the protocol's labels."""
    import ezc3d

    c3d = ezc3d.c3d(str(source))
    labels = list(c3d["parameters"]["POINT"]["LABELS"]["value"])
    renamed = [prefix + label if label.startswith("R_") else label for label in labels]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = renamed
    c3d.write(str(target))
    return {new: old for new, old in zip(renamed, labels, strict=True) if new != old}


@pytest.fixture(scope="module")
def schreiber_marker_rms(schreiber_walk: Path, schreiber_static: Path) -> dict[str, float]:
    """Mean marker RMS residual (mm) of the Schreiber walk with and without its static
    trial, from the library directly (the value summary.json reports)."""
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import kinematics_summary, run_kinematics

    walk = read_trial(schreiber_walk)
    with_static = kinematics_summary(run_kinematics(walk, static=read_trial(schreiber_static)))
    without = kinematics_summary(run_kinematics(walk))
    return {"static": with_static["marker_rms_mm"]["mean"], "none": without["marker_rms_mm"]["mean"]}


def test_error_message() -> None:
    assert error_message(TrialReadError("f.c3d: truncated")) == "f.c3d: truncated"
    assert error_message(ValueError("bad\nvalue")) == "ValueError: bad value"


def test_settings_round_trip() -> None:
    settings = AnalysisSettings(kinematics=KinematicsSettings(ankle="universal"), geometry="delp1990")
    rebuilt = settings_from_dict(json.loads(json.dumps(settings.to_dict())))
    assert rebuilt.to_dict() == settings.to_dict()
    assert rebuilt.optimisation.nonnegative_forces == settings.optimisation.nonnegative_forces


def test_group_summary_statistics() -> None:
    summaries = {
        "t1": {
            "peaks_bw": {"acl": {"value": 1.0, "percent": 10.0}},
            "top_contributors": {"acl": {"positive": ["soleus", "vastus"], "negative": ["gravity"]}},
        },
        "t2": {
            "peaks_bw": {"acl": {"value": 3.0, "percent": 14.0}, "pcl": {"value": 0.5, "percent": 40.0}},
            "top_contributors": {"acl": {"positive": ["soleus"], "negative": []}},
        },
    }
    group = group_summary(summaries)
    assert group["n_trials"] == 2 and group["trials"] == ["t1", "t2"]
    assert group["peaks_bw"]["acl"]["value"] == {"mean": 2.0, "sd": pytest.approx(1.4142, abs=1e-4), "n": 2}
    assert group["peaks_bw"]["acl"]["percent"]["mean"] == 12.0
    assert group["peaks_bw"]["pcl"]["value"] == {"mean": 0.5, "sd": 0.0, "n": 1}
    assert group["top_contributors"]["acl"]["positive"] == {"soleus": 2, "vastus": 1}
    assert list(group["top_contributors"]["acl"]["positive"]) == ["soleus", "vastus"]
    assert group["top_contributors"]["acl"]["negative"] == {"gravity": 1}


def test_group_summary_pools_the_measured_peaks() -> None:
    """Trials with forces measured in vivo: the pooled measured peaks and estimated −
    measured, also per limb (the issue's mean medial peak was computed by hand)."""

    def one(side: str, measured: float, estimated: float) -> dict:
        return {
            "subject": {"side": side},
            "peaks_bw": {"tibiofemoral_medial": {"value": estimated, "percent": 14.0}},
            "measured_peaks_bw": {"tibiofemoral_medial": {"value": measured, "percent": 20.0}},
        }

    group = group_summary({"a": one("right", 1.5, 2.3), "b": one("right", 1.7, 2.4), "c": one("left", 2.0, 2.0)})
    assert group["measured_trials"] == ["a", "b", "c"]
    assert group["measured_peaks_bw"]["tibiofemoral_medial"]["value"]["mean"] == pytest.approx(1.7333, abs=1e-4)
    diff = group["measured_vs_estimated"]["tibiofemoral_medial"]["value"]["estimated_minus_measured"]
    assert diff["mean"] == pytest.approx((0.8 + 0.7 + 0.0) / 3, abs=1e-4) and diff["n"] == 3
    right = group["by_side"]["right"]["measured_vs_estimated"]["tibiofemoral_medial"]["value"]
    assert right["estimated_minus_measured"]["mean"] == pytest.approx(0.75) and right["measured"]["n"] == 2
    assert "measured_vs_estimated" not in group_summary({"x": {"peaks_bw": {}}})


def test_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(MuscleContribError, match="no trial"):
        run_batch([], tmp_path, progress=False)
    with pytest.raises(MuscleContribError, match="workers"):
        run_batch([tmp_path / "a.c3d"], tmp_path, workers=0, progress=False)
    with pytest.raises(MuscleContribError, match="listed twice"):
        run_batch([tmp_path / "a.c3d", tmp_path / "a.c3d"], tmp_path, progress=False)


def test_failed_task_removes_stale_results(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.nc").write_bytes(b"old")
    (out / "summary.json").write_text("{}", encoding="utf-8")
    (out / "inputs.json").write_text("{}", encoding="utf-8")
    result = analyse_one(tmp_path / "missing.c3d", out, AnalysisSettings().to_dict(), {})
    assert result["status"] == "failed" and "missing.c3d" in result["error"]
    assert sorted(p.name for p in out.iterdir()) == ["error.txt"]
    assert (out / "error.txt").read_text(encoding="utf-8").splitlines()[0] == result["error"]


def test_batch_on_real_trials(
    tmp_path: Path, moissenet_gait: Path, schreiber_walk: Path, schreiber_static: Path
) -> None:
    inputs = tmp_path / "trials"
    inputs.mkdir()
    gait = Path(shutil.copy(moissenet_gait, inputs / "gait2.mat"))
    walk = Path(shutil.copy(schreiber_walk, inputs / "walk.c3d"))
    static = Path(shutil.copy(schreiber_static, inputs / "walk_ST.c3d"))
    corrupt = inputs / "corrupt.c3d"
    corrupt.write_bytes(schreiber_walk.read_bytes()[:3000])
    subjects = tmp_path / "subjects.csv"
    subjects.write_text(
        "file,mass_kg,height_m,sex,static\ngait2.mat,70.5,,,\nwalk.c3d,,,,trials/walk_ST.c3d\n", encoding="utf-8"
    )
    out = tmp_path / "out"

    # A real local cluster (the default), one worker; the static trial goes through Dask.
    report = run_batch([gait, walk, corrupt], out, workers=1, subjects_csv=subjects, progress=False)
    assert [t.status for t in report.trials] == ["done", "done", "failed"]
    assert [t.static for t in report.trials] == [None, static.absolute(), None]
    for name in ("gait2", "walk"):
        assert (out / name / "results.nc").is_file() and (out / name / "summary.json").is_file()
        assert not (out / name / "error.txt").exists()
    assert sorted(p.name for p in (out / "corrupt").iterdir()) == ["error.txt"]
    batch = json.loads((out / "batch.json").read_text(encoding="utf-8"))
    assert batch["counts"] == {"done": 2, "skipped": 0, "failed": 1}
    assert len(batch["failed"]) == 1 and batch["failed"][0]["file"] == str(corrupt)
    assert "corrupt.c3d" in batch["failed"][0]["error"]
    assert (out / "corrupt" / "error.txt").read_text(encoding="utf-8").startswith(batch["failed"][0]["error"])
    # The subjects CSV overrides the file's mass.
    assert json.loads((out / "gait2" / "summary.json").read_text(encoding="utf-8"))["subject"]["mass_kg"] == 70.5
    group = json.loads((out / "group_summary.json").read_text(encoding="utf-8"))
    assert group["n_trials"] == 2 and group["trials"] == ["gait2", "walk"]
    hip = group["peaks_bw"]["hip_contact_superior_inferior"]["value"]
    assert hip["n"] == 2 and hip["sd"] >= 0.0 and 1.0 < hip["mean"] < 10.0
    assert sum(group["top_contributors"]["grf_vertical"]["positive"].values()) >= 2

    # Second run: the good trials are skipped (outputs untouched), the bad one retried.
    stamps = {n: (out / n / "summary.json").stat().st_mtime_ns for n in ("gait2", "walk")}
    again = run_batch([gait, walk, corrupt], out, workers=1, progress=False)
    assert [t.status for t in again.trials] == ["skipped", "skipped", "failed"]
    # A skipped trial reports the static trial it was analysed with (its inputs.json).
    assert [t["static"] for t in _batch_json(out)["trials"]] == [None, str(static.absolute()), None]
    assert {n: (out / n / "summary.json").stat().st_mtime_ns for n in ("gait2", "walk")} == stamps
    assert json.loads((out / "batch.json").read_text(encoding="utf-8"))["counts"] == {
        "done": 0,
        "skipped": 2,
        "failed": 1,
    }
    assert json.loads((out / "group_summary.json").read_text(encoding="utf-8"))["n_trials"] == 2

    # force=True reruns (in-process scheduler to keep the test short).
    forced = run_batch([gait], out, force=True, scheduler="synchronous", progress=False)
    assert [t.status for t in forced.trials] == ["done"]
    assert (out / "gait2" / "summary.json").stat().st_mtime_ns != stamps["gait2"]
    assert (out / "walk" / "summary.json").stat().st_mtime_ns == stamps["walk"]


def test_batch_static_trial_from_the_subjects_csv(
    tmp_path: Path, schreiber_walk: Path, schreiber_static: Path, schreiber_marker_rms: dict[str, float]
) -> None:
    data = tmp_path / "data"
    data.mkdir()
    walk = Path(shutil.copy(schreiber_walk, data / "2014001_C1_01.c3d"))
    static = Path(shutil.copy(schreiber_static, data / "2014001_ST.c3d"))
    (tmp_path / "meta").mkdir()
    subjects = tmp_path / "meta" / "subjects.csv"
    subjects.write_text("file,static\n2014001_C1_01.c3d,../data/2014001_ST.c3d\n", encoding="utf-8")
    out = tmp_path / "out"
    report = run_batch([walk], out, scheduler="synchronous", subjects_csv=subjects, progress=False)
    assert [t.status for t in report.trials] == ["done"], report.trials[0].error
    batch = _batch_json(out)
    assert batch["trials"][0]["static"] == str(static.absolute())
    assert batch["marker_map"] is None and batch["static_trials_not_analysed"] == []
    folder = out / "2014001_C1_01"
    assert json.loads((folder / "inputs.json").read_text(encoding="utf-8"))["static"] == str(static.absolute())
    # The model was built from the static trial: the kinematics are those of
    # run_kinematics(walk, static=...), not those of the walk alone.
    assert schreiber_marker_rms["static"] != pytest.approx(schreiber_marker_rms["none"], abs=0.1)
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert summary["kinematics"]["marker_rms_mm"] == pytest.approx(schreiber_marker_rms["static"], abs=1e-3)


def test_batch_missing_static_fails_only_its_trial(tmp_path: Path, moissenet_gait: Path, schreiber_walk: Path) -> None:
    walk = Path(shutil.copy(schreiber_walk, tmp_path / "walk.c3d"))
    gait = Path(shutil.copy(moissenet_gait, tmp_path / "gait2.mat"))
    missing = tmp_path / "statics" / "walk_ST.c3d"
    subjects = tmp_path / "subjects.csv"
    subjects.write_text(f"file,static\nwalk,{missing}\n", encoding="utf-8")
    out = tmp_path / "out"
    report = run_batch([walk, gait], out, scheduler="synchronous", subjects_csv=subjects, progress=False)
    assert [t.status for t in report.trials] == ["failed", "done"]
    batch = _batch_json(out)
    assert batch["counts"] == {"done": 1, "skipped": 0, "failed": 1}
    failed = batch["trials"][0]
    assert failed["static"] == str(missing)
    assert failed["error"].startswith(f"static trial {missing}") and "not found" in failed["error"]
    assert batch["failed"] == [{"file": str(walk), "error": failed["error"]}]
    assert sorted(p.name for p in (out / "walk").iterdir()) == ["error.txt"]
    assert (out / "walk" / "error.txt").read_text(encoding="utf-8").splitlines()[0] == failed["error"]
    assert batch["trials"][1]["static"] is None and (out / "gait2" / "summary.json").is_file()


def test_static_pattern_failures_name_the_trial_and_pattern(tmp_path: Path) -> None:
    # Neither trial is analysed: finding their static trial fails first, in the client.
    alone, crowded = tmp_path / "alone", tmp_path / "crowded"
    for folder, names in ((alone, ["walk.c3d"]), (crowded, ["walk.c3d", "a_ST.c3d", "b_ST.c3d"])):
        folder.mkdir()
        for name in names:
            (folder / name).write_bytes(b"not read")
    out = tmp_path / "out"
    report = run_batch(
        [alone / "walk.c3d", crowded / "walk.c3d"],
        out,
        scheduler="synchronous",
        static_pattern="*_ST.c3d",
        progress=False,
    )
    assert [t.status for t in report.trials] == ["failed", "failed"]
    none, several = (t.error or "" for t in report.trials)
    assert str(alone / "walk.c3d") in none and "no static trial matches '*_ST.c3d'" in none
    assert str(crowded / "walk.c3d") in several and "2 files match the static pattern '*_ST.c3d'" in several
    assert "a_ST.c3d, b_ST.c3d" in several
    for outcome in report.trials:
        assert outcome.static is None and outcome.seconds is None
        assert (outcome.output / "error.txt").read_text(encoding="utf-8").startswith(outcome.error or "?")
    with pytest.raises(MuscleContribError, match="relative to each trial's folder"):
        run_batch([alone / "walk.c3d"], out, static_pattern=str(tmp_path / "*_ST.c3d"), progress=False)


def test_batch_marker_map_errors(tmp_path: Path) -> None:
    trial = tmp_path / "walk.c3d"
    trial.write_bytes(b"not read")
    out = tmp_path / "out"
    # A marker map that does not exist: refused before any work.
    result = runner.invoke(app, ["batch", str(trial), "--out", str(out), "--marker-map", str(tmp_path / "nomap.csv")])
    assert result.exit_code == 2 and "nomap.csv: no such file" in result.output
    assert not out.exists()
    with pytest.raises(MuscleContribError, match="nomap.csv: no such file"):
        run_batch([trial], out, marker_map=tmp_path / "nomap.csv", progress=False)
    assert not out.exists()
    # One that cannot be read fails the trial (named), not the batch.
    bad = tmp_path / "map.json"
    bad.write_text("{not json", encoding="utf-8")
    report = run_batch([trial], out, scheduler="synchronous", marker_map=bad, progress=False)
    assert report.trials[0].status == "failed"
    assert str(bad) in (report.trials[0].error or "") and "invalid JSON marker mapping" in (
        report.trials[0].error or ""
    )
    assert _batch_json(out)["marker_map"] == str(bad)


def test_batch_command_marker_map_and_static_pattern(
    tmp_path: Path, schreiber_walk: Path, schreiber_static: Path, schreiber_marker_rms: dict[str, float]
) -> None:
    # Another lab's labels on both the walk and the static trial; the map renames both.
    lab = tmp_path / "lab"
    lab.mkdir()
    mapping = _renamed_copy(schreiber_walk, lab / "s01_walk.c3d")
    assert _renamed_copy(schreiber_static, lab / "s01_ST.c3d") == mapping
    map_file = tmp_path / "map.csv"
    map_file.write_text(
        "file_label,protocol_label\n" + "".join(f"{k},{v}\n" for k, v in mapping.items()), encoding="utf-8"
    )
    common = [str(lab / "*.c3d"), "--static-pattern", "*_ST.c3d", "--scheduler", "synchronous", "--json"]

    # Without the map, the protocol's markers are missing: the trial fails, naming them.
    plain = runner.invoke(app, ["batch", *common, "--out", str(tmp_path / "plain")])
    assert plain.exit_code == 1, plain.output
    error = json.loads(plain.stdout)["failed"][0]["error"]
    assert "markers missing" in error and "R_FLE" in error and "--marker-map" in error

    out = tmp_path / "out"
    result = runner.invoke(app, ["batch", *common, "--out", str(out), "--marker-map", str(map_file)])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report == _batch_json(out)
    # The static trial matched by the pattern is not analysed as a walking trial.
    assert report["static_trials_not_analysed"] == [str(lab / "s01_ST.c3d")]
    assert [(Path(t["file"]).name, t["status"]) for t in report["trials"]] == [("s01_walk.c3d", "done")]
    assert report["trials"][0]["static"] == str(lab / "s01_ST.c3d")
    assert report["marker_map"] == str(map_file)
    summary = json.loads((out / "s01_walk" / "summary.json").read_text(encoding="utf-8"))
    assert summary["kinematics"]["marker_rms_mm"] == pytest.approx(schreiber_marker_rms["static"], abs=1e-3)


def test_group_results_pool_all_cycles(tmp_path: Path, moissenet_gait: Path, schreiber_walk: Path) -> None:
    """Two trials (one cycle each): group_results.nc is their cycle-weighted mean and
    sample SD; the group ranking uses the pooled mean; a trial of another geometry is
    left out with its reason."""
    import xarray as xr

    from musclecontrib.pipeline import AnalysisSettings
    from musclecontrib.results import group_dataset

    gait = Path(shutil.copy(moissenet_gait, tmp_path / "gait2.mat"))
    walk = Path(shutil.copy(schreiber_walk, tmp_path / "walk.c3d"))
    out = tmp_path / "out"
    report = run_batch([gait, walk], out, scheduler="synchronous", progress=False)
    assert [t.status for t in report.trials] == ["done", "done"]
    group = json.loads((out / "group_summary.json").read_text(encoding="utf-8"))
    assert group["group_results"] == {"file": "group_results.nc", "n_trials": 2, "n_cycles": 2}
    with (
        xr.open_dataset(out / "group_results.nc") as pooled,
        xr.open_dataset(out / "gait2" / "results.nc") as a,
        xr.open_dataset(out / "walk" / "results.nc") as b,
    ):
        both = np.stack([a["contribution_mean_bw"].values, b["contribution_mean_bw"].values])
        np.testing.assert_allclose(pooled["contribution_mean_bw"].values, both.mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(pooled["contribution_sd_bw"].values, both.std(axis=0, ddof=1), atol=1e-12)
        assert list(pooled["trial_cycles"].values) == [1, 1]
        # The group ranking is top_contributors on the pooled mean.
        top = group["top_contributors_of_group_mean"]["patellar_tendon"]
        assert set(top["positive"]) <= {"vastus_medialis", "vastus_intermedius", "vastus_lateralis", "rectus_femoris"}
        assert top["positive"] and top["negative"] == []
    # Another geometry: its contributors differ, so it is left out with the reason.
    other = tmp_path / "delp"
    run_batch([gait], other, settings=AnalysisSettings(geometry="delp1990"), scheduler="synchronous", progress=False)
    dataset, skipped = group_dataset(
        [out / "gait2" / "results.nc", other / "gait2" / "results.nc", tmp_path / "nowhere.nc"]
    )
    assert dataset is not None and int(dataset.attrs["n_trials"]) == 1
    assert "differ" in skipped[str(other / "gait2" / "results.nc")]
    assert "unreadable" in skipped[str(tmp_path / "nowhere.nc")]


def test_group_step_uses_the_workers_mean_cycles(tmp_path: Path, moissenet_gait: Path, monkeypatch) -> None:
    """The trials analysed now are pooled from what their task returned (no results.nc
    or summary.json read back); the result equals pooling the files, and a resumed
    batch (trials skipped) reads the files instead."""
    import xarray as xr

    from musclecontrib import results, results_group
    from musclecontrib.results import group_dataset

    trials = [Path(shutil.copy(moissenet_gait, tmp_path / name)) for name in ("a.mat", "b.mat")]
    out = tmp_path / "out"
    opened: list[str] = []
    real_open = xr.open_dataset

    def spy(path, *args, **kwargs):  # type: ignore[no-untyped-def]
        opened.append(str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(results_group.xr, "open_dataset", spy)  # where group_dataset reads the files
    report = run_batch(trials, out, scheduler="synchronous", progress=False)
    assert [t.status for t in report.trials] == ["done", "done"]
    assert not [p for p in opened if p.endswith("results.nc")]
    with real_open(out / "group_results.nc") as pooled:
        pooled = pooled.load()
    from_files, skipped = group_dataset([out / "a" / "results.nc", out / "b" / "results.nc"])
    assert skipped == {} and from_files is not None
    for name in results.GROUP_VARIABLES:
        np.testing.assert_allclose(pooled[name].values, from_files[name].values, atol=1e-12, equal_nan=True)
    first = json.loads((out / "group_summary.json").read_text(encoding="utf-8"))
    # Resumed: both skipped, pooled from their files, the same group summary.
    opened.clear()
    report = run_batch(trials, out, scheduler="synchronous", progress=False)
    assert [t.status for t in report.trials] == ["skipped", "skipped"]
    assert len([p for p in opened if p.endswith("results.nc")]) == 2
    again = json.loads((out / "group_summary.json").read_text(encoding="utf-8"))
    assert again["top_contributors_of_group_mean"] == first["top_contributors_of_group_mean"]
    assert again["peaks_bw"] == first["peaks_bw"]


def test_analysis_jobs_split_a_trial_on_both_sides() -> None:
    jobs = analysis_jobs(["walk1", "walk2", "walk1_left"], ["right", "both", "left"])
    assert jobs == [
        (0, "right", "walk1"),
        (1, "right", "walk2_right"),
        (1, "left", "walk2_left"),
        (2, "left", "walk1_left"),
    ]
    # A folder name already taken is numbered.
    assert analysis_jobs(["a", "a_right"], ["both", "right"])[2] == (1, "right", "a_right-2")
    settings = AnalysisSettings().to_dict()
    assert with_side(settings, "left")["kinematics"]["side"] == "left"
    assert settings["kinematics"]["side"] == "right"  # not modified


def test_batch_on_both_sides(tmp_path: Path, schreiber_walk: Path, schreiber_static: Path) -> None:
    """--side both: one folder and one outcome per limb, each analysed on its side."""
    out = tmp_path / "out"
    result = runner.invoke(
        app, ["batch", str(schreiber_walk), "--out", str(out), "--side", "both", "--scheduler", "synchronous", "--json"]
    )
    assert result.exit_code == 0, result.output
    trials = _batch_json(out)["trials"]
    assert [(Path(t["output"]).name, t["side"], t["status"]) for t in trials] == [
        ("2014001_C1_01_right", "right", "done"),
        ("2014001_C1_01_left", "left", "done"),
    ]
    for limb in ("right", "left"):
        summary = json.loads((out / f"2014001_C1_01_{limb}" / "summary.json").read_text(encoding="utf-8"))
        assert summary["subject"]["side"] == limb
    with pytest.raises(MuscleContribError, match="side must be one of right, left, both"):
        run_batch([schreiber_walk], out, side="up", progress=False)


def test_group_summary_by_side() -> None:
    def one(side: str, value: float) -> dict:
        return {"subject": {"side": side}, "peaks_bw": {"tibiofemoral_total": {"value": value, "percent": 10.0}}}

    group = group_summary({"a_right": one("right", 3.0), "a_left": one("left", 2.0), "b_right": one("right", 4.0)})
    assert group["peaks_bw"]["tibiofemoral_total"]["value"]["n"] == 3
    assert list(group["by_side"]) == ["right", "left"]
    assert group["by_side"]["right"]["peaks_bw"]["tibiofemoral_total"]["value"]["mean"] == pytest.approx(3.5)
    assert group["by_side"]["left"]["trials"] == ["a_left"]
    assert "by_side" not in group_summary({"a": one("right", 3.0)})


def test_a_done_trial_with_failed_qp_frames_records_how_many_and_why() -> None:
    from musclecontrib.batch import TrialOutcome, _qp_failures

    qp = {
        "failed": [329, 330, 331],
        "infeasibility": [{"frames": [329, 331], "why": "infeasible at the ankle by 3.1 N"}],
    }
    record = _qp_failures({"qp": qp})
    assert record == {"qp_failed_frames": 3, "qp_failure": "frames 329–331: infeasible at the ankle by 3.1 N"}
    assert _qp_failures({"qp": {"failed": []}}) == {"qp_failed_frames": 0, "qp_failure": None}
    outcome = TrialOutcome(Path("t.c3d"), Path("out/t"), "done", **record)
    assert outcome.to_dict()["qp_failed_frames"] == 3 and "ankle" in outcome.to_dict()["qp_failure"]


def test_a_batch_of_opensim_trials_takes_each_ones_ground_reactions_by_opensims_naming(
    tmp_path: Path, opensim_folder: Path
) -> None:
    """`batch 'DIR/*.trc'`: each walking TRC takes <stem>_grf.mot and <stem>_grf.xml from
    beside it, its static trial from --static-pattern; a TRC without them fails alone,
    with a line naming the files looked for."""
    from click.testing import CliRunner

    from musclecontrib.cli import app

    data = tmp_path / "data"
    data.mkdir()
    for name in ("subject01_walk1.trc", "subject01_walk1_grf.mot", "subject01_walk1_grf.xml", "subject01_static.trc"):
        shutil.copy(opensim_folder / name, data / name)
    shutil.copy(opensim_folder / "subject01_walk1.trc", data / "subject01_walk2.trc")  # no ground reactions beside it
    subjects = tmp_path / "subjects.csv"
    subjects.write_text("file,mass_kg,sex\nsubject01_walk1,72.6,male\nsubject01_walk2,72.6,male\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app,
        [
            "batch",
            str(data / "*.trc"),
            "--out",
            str(out),
            "--static-pattern",
            "*_static.trc",
            "--protocol",
            "opensim-gait2392",
            "--subjects",
            str(subjects),
            "--scheduler",
            "synchronous",
        ],
    )
    assert result.exit_code == 1, result.output  # one trial failed, the other carried on
    report = json.loads((out / "batch.json").read_text())
    status = {Path(t["file"]).stem: t for t in report["trials"]}
    assert set(status) == {"subject01_walk1", "subject01_walk2"}  # the static trial is not a walking trial
    assert status["subject01_walk1"]["status"] == "done" and status["subject01_walk1"]["qp_failed_frames"] == 0
    assert status["subject01_walk2"]["status"] == "failed"
    assert "subject01_walk2_grf.mot" in status["subject01_walk2"]["error"]
    summary = json.loads((out / "subject01_walk1" / "summary.json").read_text())
    assert 1.5 <= summary["peaks_bw"]["tibiofemoral_total"]["value"] <= 5.0


def test_local_workers_keep_freed_memory(monkeypatch) -> None:
    """The batch's own local workers get the plugin that keeps freed memory (a worker the
    nanny restarts too: it is registered, not run once); its setup calls
    musclecontrib.process.keep_freed_memory."""
    from musclecontrib import batch, process

    client, cluster = batch._client(1, None)
    try:
        names = client.run(lambda dask_worker: sorted(dask_worker.plugins))
        assert all("musclecontrib-keep-freed-memory" in found for found in names.values()), names
    finally:
        client.close()
        cluster.close()
    calls: list[bool] = []
    monkeypatch.setattr(process, "keep_freed_memory", lambda: calls.append(True) or True)
    batch._keep_freed_memory_plugin().setup(worker=None)
    assert calls == [True]
