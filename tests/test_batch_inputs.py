"""What a batch analyses: the subjects CSV, static trials found by pattern, output names."""

from __future__ import annotations

from pathlib import Path

import pytest

from musclecontrib.batch_inputs import find_static, output_names, read_subjects, static_for
from musclecontrib.errors import MuscleContribError


def test_output_names_are_unique_and_stable() -> None:
    paths = [Path("a/walk.c3d"), Path("b/walk.c3d"), Path("c/run.c3d"), Path("a/walk.mat")]
    names = output_names(paths)
    assert names == ["a_walk", "b_walk", "run", "a_walk-2"]
    assert output_names(paths) == names
    assert len(set(output_names([Path("x.c3d"), Path("x.mat"), Path("x-2.c3d")]))) == 3


def test_read_subjects(tmp_path: Path) -> None:
    good = tmp_path / "subjects.csv"
    good.write_text("file,mass_kg,height_m,sex\ngait2.mat,70,1.75,F\nwalk.c3d,,1.6,\n", encoding="utf-8")
    assert read_subjects(good) == {
        "gait2.mat": {"mass_kg": 70.0, "height_m": 1.75, "sex": "F"},
        "walk.c3d": {"height_m": 1.6},
    }
    bad = tmp_path / "bad.csv"
    bad.write_text("file,mass_kg\nwalk.c3d,heavy\n", encoding="utf-8")
    with pytest.raises(MuscleContribError, match=r"bad\.csv: row 2, column mass_kg"):
        read_subjects(bad)
    (tmp_path / "nofile.csv").write_text("name,mass_kg\n", encoding="utf-8")
    with pytest.raises(MuscleContribError, match="'file' column"):
        read_subjects(tmp_path / "nofile.csv")
    with pytest.raises(MuscleContribError, match="cannot read"):
        read_subjects(tmp_path / "absent.csv")


def test_read_subjects_static_column(tmp_path: Path) -> None:
    (tmp_path / "meta").mkdir()
    csv_file = tmp_path / "meta" / "subjects.csv"
    elsewhere = tmp_path / "lab" / "s2_ST.c3d"
    csv_file.write_text(
        f"file,mass_kg,static\nwalk1.c3d,70,../data/s1_ST.c3d\nwalk2.c3d,,{elsewhere}\nwalk3.c3d,65,\n",
        encoding="utf-8",
    )
    subjects = read_subjects(csv_file)
    # Relative to the CSV's folder (not the working directory), normalised; absolute kept.
    assert subjects["walk1.c3d"] == {"mass_kg": 70.0, "static": (tmp_path / "data" / "s1_ST.c3d").absolute()}
    assert subjects["walk2.c3d"] == {"static": elsewhere}
    assert subjects["walk3.c3d"] == {"mass_kg": 65.0}
    # The CSV's cell wins over the pattern; no cell and no pattern: no static trial.
    assert static_for(tmp_path / "walk1.c3d", subjects["walk1.c3d"], "*_ST.c3d") == subjects["walk1.c3d"]["static"]
    assert static_for(tmp_path / "walk3.c3d", subjects["walk3.c3d"]) is None
    with pytest.raises(MuscleContribError, match="own static trial"):
        static_for(tmp_path / "data" / "s1_ST.c3d", subjects["walk1.c3d"])


def test_find_static_by_pattern(tmp_path: Path) -> None:
    one = tmp_path / "one"
    one.mkdir()
    for name in ("walk01.c3d", "walk02.c3d", "S1_ST.c3d"):
        (one / name).write_bytes(b"")
    assert find_static(one / "walk01.c3d", "*_ST.c3d") == one / "S1_ST.c3d"
    # The trial itself never counts as a match.
    two = tmp_path / "two"
    two.mkdir()
    (two / "walk.c3d").write_bytes(b"")
    (two / "calib.c3d").write_bytes(b"")
    assert find_static(two / "walk.c3d", "*.c3d") == two / "calib.c3d"
    with pytest.raises(
        MuscleContribError, match=r"walk01\.c3d: 2 files match the static pattern '\*\.c3d'.*S1_ST\.c3d, walk02\.c3d"
    ):
        find_static(one / "walk01.c3d", "*.c3d")
    with pytest.raises(MuscleContribError, match=r"walk01\.c3d: no static trial matches '\*_static\.c3d' in .*one"):
        find_static(one / "walk01.c3d", "*_static.c3d")


def test_read_subjects_side_column(tmp_path: Path) -> None:
    csv_file = tmp_path / "subjects.csv"
    csv_file.write_text("file,side\nwalk1.c3d,Left\nwalk2.c3d,both\nwalk3.c3d,\n", encoding="utf-8")
    assert read_subjects(csv_file) == {"walk1.c3d": {"side": "left"}, "walk2.c3d": {"side": "both"}, "walk3.c3d": {}}
    csv_file.write_text("file,side\nwalk1.c3d,up\n", encoding="utf-8")
    with pytest.raises(MuscleContribError, match=r"row 2, column side: 'up' is not one of right, left, both"):
        read_subjects(csv_file)
