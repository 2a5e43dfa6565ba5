"""What an output folder holds (musclecontrib.folders) and its exports."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from musclecontrib.errors import MuscleContribError
from musclecontrib.folders import describe_folder, export_folder


@pytest.fixture(scope="module")
def trial_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real ``analyse`` output folder of the synthetic trial."""
    from musclecontrib.pipeline import AnalysisSettings, analyse
    from musclecontrib.synthetic import make_walking_trial

    out = tmp_path_factory.mktemp("trial")
    analyse(make_walking_trial(), None, AnalysisSettings(), out, synthetic=True)
    return out


def _copy(source: Path, target: Path) -> Path:
    target.mkdir(parents=True)
    for name in ("results.nc", "summary.json"):
        shutil.copy2(source / name, target / name)
    return target


def test_a_trial_folder(trial_dir: Path) -> None:
    folder = describe_folder(trial_dir)
    assert folder.kind == "trial" and folder.members == {} and folder.path == trial_dir


def test_a_both_limbs_folder_and_its_export(trial_dir: Path, tmp_path: Path) -> None:
    _copy(trial_dir, tmp_path / "both" / "right")
    _copy(trial_dir, tmp_path / "both" / "left")
    folder = describe_folder(tmp_path / "both")
    assert folder.kind == "limbs" and list(folder.members) == ["right", "left"]
    written = export_folder(tmp_path / "both", sto=False, quantities="joint_forces,cycle_means")
    assert sorted(p.relative_to(tmp_path / "both").as_posix() for p in written) == [
        "left/cycle_means.csv",
        "left/joint_forces.csv",
        "right/cycle_means.csv",
        "right/joint_forces.csv",
    ]
    assert (tmp_path / "both" / "left" / "joint_forces.csv").read_text().startswith("frame,time_s [s],")
    # One limb only (the other could not be analysed): still a both-limbs folder.
    shutil.rmtree(tmp_path / "both" / "right")
    assert list(describe_folder(tmp_path / "both").members) == ["left"]


def test_a_batch_folder_lists_its_trials_from_batch_json(trial_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "moved_batch"  # batch.json's paths name another folder: the names count
    _copy(trial_dir, out / "walk1")
    _copy(trial_dir, out / "walk2")
    (out / "bad").mkdir()
    trials = [
        {"output": "/elsewhere/walk2", "status": "done"},
        {"output": "/elsewhere/walk1", "status": "skipped"},
        {"output": "/elsewhere/bad", "status": "failed", "error": "bad.c3d: truncated"},
    ]
    (out / "batch.json").write_text(json.dumps({"trials": trials}))
    folder = describe_folder(out)
    assert folder.kind == "batch" and list(folder.members) == ["walk2", "walk1"]
    assert folder.failed == {"bad": "bad.c3d: truncated"}
    written = export_folder(out, quantities="joint_forces,cycle_means")
    assert {p.parent.name for p in written} == {"walk1", "walk2"}
    assert {p.name for p in written if p.parent.name == "walk1"} == {
        "joint_forces.csv",
        "cycle_means.csv",
        "muscle_forces.sto",
        "joint_forces.sto",
    }
    # Without batch.json, group_summary.json's trials.
    (out / "batch.json").unlink()
    (out / "group_summary.json").write_text(json.dumps({"trials": ["walk1"]}))
    assert list(describe_folder(out).members) == ["walk1"]


def test_a_batch_with_no_analysed_trial(tmp_path: Path) -> None:
    (tmp_path / "batch.json").write_text(json.dumps({"trials": [{"output": "x", "status": "failed", "error": "e"}]}))
    with pytest.raises(MuscleContribError, match=r"no analysed trial to export \(all 1 failed; see .*batch\.json"):
        export_folder(tmp_path)


def test_what_is_not_an_output_folder(tmp_path: Path) -> None:
    with pytest.raises(MuscleContribError, match=r"nowhere: no such folder .*results\.nc"):
        describe_folder(tmp_path / "nowhere")
    (tmp_path / "right").mkdir()  # an empty limb folder is not an analysis
    with pytest.raises(MuscleContribError) as info:
        describe_folder(tmp_path)
    message = str(info.value)
    assert "\n" not in message
    for looked_for in ("results.nc", "summary.json", "right", "left", "batch.json", "group_summary.json"):
        assert looked_for in message
    (tmp_path / "batch.json").write_text("{not json")
    with pytest.raises(MuscleContribError, match=r"batch\.json: not a readable JSON file"):
        describe_folder(tmp_path)
    (tmp_path / "summary.json").write_text("{}")  # a summary without results: reportable, not exportable
    with pytest.raises(MuscleContribError, match=r"results\.nc: no such file \(run musclecontrib analyse"):
        export_folder(tmp_path)
