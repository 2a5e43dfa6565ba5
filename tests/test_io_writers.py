"""JSON written by musclecontrib is always valid JSON: NaN and infinities become null,
listed with their reason (io/writers.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from musclecontrib.io.writers import NULL_VALUES_KEY, json_document, json_ready, write_json


def _strict_load(path: Path):
    """json.load refusing NaN/Infinity (Python's json accepts them by default)."""

    def refuse(token: str):
        raise ValueError(f"not JSON: {token}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def test_non_finite_values_become_null_with_their_path_and_reason() -> None:
    data = {
        "qp": {"max_equality_residual": float("inf"), "failed": [3, 4]},
        "peaks": [1.5, np.float64("nan"), -np.inf],
        "n": np.int64(7),
        "ok": np.float32(0.5),
    }
    clean, nulls = json_ready(data)
    assert clean == {
        "qp": {"max_equality_residual": None, "failed": [3, 4]},
        "peaks": [1.5, None, None],
        "n": 7,
        "ok": 0.5,
    }
    assert set(nulls) == {"qp.max_equality_residual", "peaks[1]", "peaks[2]"}
    assert nulls["qp.max_equality_residual"].startswith("+inf")
    assert nulls["peaks[1]"].startswith("NaN")
    assert nulls["peaks[2]"].startswith("-inf")
    assert type(clean["n"]) is int


def test_arrays_are_written_as_lists() -> None:
    clean, nulls = json_ready({"a": np.array([[1.0, np.nan], [2.0, 3.0]])})
    assert clean == {"a": [[1.0, None], [2.0, 3.0]]}
    assert list(nulls) == ["a[0][1]"]


def test_finite_data_is_unchanged_and_gets_no_null_list() -> None:
    data = {"a": 1.0, "b": [1, 2, {"c": "text"}], "d": None}
    assert json_document(data) == data
    assert NULL_VALUES_KEY not in json_document(data)


def test_write_json_never_fails_on_non_finite_values(tmp_path: Path) -> None:
    path = write_json(tmp_path / "summary.json", {"x": float("nan"), "y": {"z": float("-inf")}})
    loaded = _strict_load(path)
    assert loaded["x"] is None and loaded["y"]["z"] is None
    assert set(loaded[NULL_VALUES_KEY]) == {"x", "y.z"}
    assert not list(tmp_path.glob("*.part"))


def test_an_existing_null_list_is_kept_and_extended(tmp_path: Path) -> None:
    path = write_json(tmp_path / "s.json", {NULL_VALUES_KEY: {"old": "given"}, "v": float("inf")})
    nulls = _strict_load(path)[NULL_VALUES_KEY]
    assert nulls["old"] == "given" and nulls["v"].startswith("+inf") and set(nulls) == {"old", "v"}
