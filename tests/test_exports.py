"""CSV and OpenSim .sto exports of a results dataset: round trips on a small labelled
dataset shaped like results.nc (with NaN frames and contribution variables)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from musclecontrib.errors import MuscleContribError
from musclecontrib.io.exports import CYCLE_COLUMNS, FORCES_COLUMNS, export_csv, export_sto, read_sto

BW = 700.0


def _dataset(with_contributions: bool = False) -> xr.Dataset:
    rng = np.random.default_rng(3)
    n, n_cycles = 7, 2
    frames = np.arange(10, 10 + n)
    forces = ["hip_contact_superior_inferior", "acl", "femur_bone"]
    muscles = ["soleus", "gluteus_medius"]
    lines = ["soleus_1", "soleus_2", "gluteus_medius_1"]
    percent = np.linspace(0.0, 100.0, 5)
    joint = rng.normal(size=(n, 3)) * 1000.0
    joint[3] = np.nan  # a failed frame
    lf = rng.uniform(0, 500, size=(n, 3))
    mf = np.column_stack([lf[:, 0] + lf[:, 1], lf[:, 2]])
    cycles_f = rng.normal(size=(n_cycles, 5, 3))
    cycles_m = rng.uniform(size=(n_cycles, 5, 2))
    ds = xr.Dataset(
        data_vars={
            "line_force": (("frame", "line"), lf, {"units": "N"}),
            "muscle_force": (("frame", "muscle"), mf, {"units": "N"}),
            "joint_force": (("frame", "force"), joint, {"units": "N"}),
            "joint_force_bw": (("frame", "force"), joint / BW, {"units": "BW"}),
            "joint_force_mean_bw": (("cycle_percent", "force"), cycles_f.mean(0), {"units": "BW"}),
            "joint_force_sd_bw": (("cycle_percent", "force"), cycles_f.std(0, ddof=1), {"units": "BW"}),
            "muscle_force_mean_bw": (("cycle_percent", "muscle"), cycles_m.mean(0), {"units": "BW"}),
            "muscle_force_sd_bw": (("cycle_percent", "muscle"), cycles_m.std(0, ddof=1), {"units": "BW"}),
        },
        coords={
            "frame": frames,
            "time_s": ("frame", frames / 100.0),
            "line": lines,
            "muscle": muscles,
            "force": forces,
            "cycle": np.arange(n_cycles),
            "cycle_percent": percent,
        },
        attrs={"source": "/data/trial.c3d", "body_weight_n": BW},
    )
    if with_contributions:
        ds = ds.assign_coords(contributor=["soleus", "gravity"])
        ds["force_contribution_bw"] = (("frame", "contributor", "force"), rng.normal(size=(n, 2, 3)), {"units": "BW"})
        ds["force_contribution_mean_bw"] = (("cycle_percent", "contributor", "force"), rng.normal(size=(5, 2, 3)), {"units": "BW"})
    return ds


def _read(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        return list(reader.fieldnames or []), list(reader)


def _value(text: str) -> float:
    return float(text) if text else np.nan


def test_forces_csv_round_trip(tmp_path: Path) -> None:
    ds = _dataset()
    written = export_csv(ds, tmp_path / "csv")
    header, rows = _read(written["forces"])
    assert tuple(header) == FORCES_COLUMNS
    # 3 forces × 2 (N and BW) + 2 muscles, × 7 frames.
    assert len(rows) == (3 * 2 + 2) * 7
    for variable, dim in (("joint_force", "force"), ("joint_force_bw", "force"), ("muscle_force", "muscle")):
        for name in ds[dim].values:
            sel = [r for r in rows if r["quantity"] == variable and r["name"] == name]
            np.testing.assert_array_equal([int(r["frame"]) for r in sel], ds["frame"].values)
            np.testing.assert_array_equal([float(r["time_s"]) for r in sel], ds["time_s"].values)
            np.testing.assert_array_equal([_value(r["value"]) for r in sel], ds[variable].sel({dim: name}).values)
            assert {r["unit"] for r in sel} == {ds[variable].attrs["units"]}
            assert {r["contributor"] for r in sel} == {""}
    # The failed frame is an empty cell, not a made-up number.
    nan_rows = [r for r in rows if r["quantity"] == "joint_force" and r["frame"] == "13"]
    assert nan_rows and all(r["value"] == "" for r in nan_rows)


def test_cycle_means_csv_round_trip(tmp_path: Path) -> None:
    ds = _dataset()
    header, rows = _read(export_csv(ds, tmp_path)["cycle_means"])
    assert tuple(header) == CYCLE_COLUMNS
    assert len(rows) == (3 + 2) * 5
    for quantity, mean, sd, dim in (
        ("joint_force_bw", "joint_force_mean_bw", "joint_force_sd_bw", "force"),
        ("muscle_force_bw", "muscle_force_mean_bw", "muscle_force_sd_bw", "muscle"),
    ):
        for name in ds[dim].values:
            sel = [r for r in rows if r["quantity"] == quantity and r["name"] == name]
            np.testing.assert_array_equal([float(r["cycle_percent"]) for r in sel], ds["cycle_percent"].values)
            np.testing.assert_array_equal([float(r["mean"]) for r in sel], ds[mean].sel({dim: name}).values)
            np.testing.assert_array_equal([float(r["sd"]) for r in sel], ds[sd].sel({dim: name}).values)
            assert {r["n_cycles"] for r in sel} == {"2"}
            assert {r["unit"] for r in sel} == {"BW"}


def test_contribution_variables_are_exported_with_their_contributor(tmp_path: Path) -> None:
    ds = _dataset(with_contributions=True)
    written = export_csv(ds, tmp_path)
    _, rows = _read(written["forces"])
    sel = [r for r in rows if r["quantity"] == "force_contribution_bw" and r["name"] == "acl" and r["contributor"] == "gravity"]
    np.testing.assert_array_equal(
        [float(r["value"]) for r in sel], ds["force_contribution_bw"].sel(force="acl", contributor="gravity").values
    )
    _, rows = _read(written["cycle_means"])
    sel = [r for r in rows if r["quantity"] == "force_contribution_bw" and r["name"] == "femur_bone" and r["contributor"] == "soleus"]
    np.testing.assert_array_equal(
        [float(r["mean"]) for r in sel], ds["force_contribution_mean_bw"].sel(force="femur_bone", contributor="soleus").values
    )
    assert {r["sd"] for r in sel} == {""}  # no SD variable: left empty


def test_sto_header_and_table(tmp_path: Path) -> None:
    ds = _dataset()
    written = export_sto(ds, tmp_path, prefix="t1_")
    assert written["muscle_forces"].name == "t1_muscle_forces.sto"
    lines = written["muscle_forces"].read_text(encoding="utf-8").splitlines()
    assert lines[:5] == ["Static Optimization", "version=1", "nRows=7", "nColumns=4", "inDegrees=no"]
    header, columns, table = read_sto(written["muscle_forces"])
    assert columns == ["time", "soleus_1", "soleus_2", "gluteus_medius_1"]
    np.testing.assert_array_equal(table[:, 0], ds["time_s"].values)
    np.testing.assert_array_equal(table[:, 1:], ds["line_force"].values)
    header, columns, table = read_sto(written["joint_forces"])
    assert header["nColumns"] == "4" and header["inDegrees"] == "no"
    assert columns[1:] == list(ds["force"].values)
    np.testing.assert_array_equal(table[:, 1:], ds["joint_force"].values)  # NaN row survives as NaN
    assert np.isnan(table[3, 1:]).all()
    # Tab-separated, time first, as OpenSim's Storage expects.
    body = written["joint_forces"].read_text(encoding="utf-8").split("endheader\n", 1)[1].splitlines()
    assert body[0].split("\t")[0] == "time" and len(body) == 1 + 7
    assert "NaN" in body[4].split("\t")


def test_sto_muscle_level(tmp_path: Path) -> None:
    ds = _dataset()
    _, columns, table = read_sto(export_sto(ds, tmp_path, muscle_level="muscle")["muscle_forces"])
    assert columns == ["time", "soleus", "gluteus_medius"]
    np.testing.assert_allclose(table[:, 1], ds["line_force"].values[:, :2].sum(axis=1))
    with pytest.raises(MuscleContribError, match="muscle_level"):
        export_sto(ds, tmp_path, muscle_level="unit")  # type: ignore[arg-type]


def test_missing_variable_is_a_clear_error(tmp_path: Path) -> None:
    ds = _dataset().drop_vars("muscle_force")
    with pytest.raises(MuscleContribError, match=r"/data/trial\.c3d: .*muscle_force"):
        export_csv(ds, tmp_path)
    assert not any(tmp_path.iterdir())  # nothing written


def test_failed_write_leaves_no_partial_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ds = _dataset()
    import musclecontrib.io.exports as exports

    def failing_rows(ds: xr.Dataset):  # fails after the first row is written
        yield ["1"]
        raise RuntimeError("disk full")

    monkeypatch.setattr(exports, "_cycle_rows", failing_rows)
    with pytest.raises(RuntimeError):
        export_csv(ds, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["forces.csv"]


def test_on_a_real_results_file(tmp_path: Path, moissenet_gait: Path) -> None:
    """Export of a real analysis' results.nc read back from disk."""
    from musclecontrib.pipeline import analyse
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings

    analyse(read_trial(moissenet_gait), None, AnalysisSettings(), tmp_path / "run")
    with xr.open_dataset(tmp_path / "run" / "results.nc", engine="h5netcdf") as ds:
        ds.load()
    csvs = export_csv(ds, tmp_path / "exp")
    stos = export_sto(ds, tmp_path / "exp")
    _, rows = _read(csvs["forces"])
    hip = [r for r in rows if r["quantity"] == "joint_force_bw" and r["name"] == "hip_contact_superior_inferior"]
    np.testing.assert_allclose(
        [_value(r["value"]) for r in hip], ds["joint_force_bw"].sel(force="hip_contact_superior_inferior").values
    )
    header, columns, table = read_sto(stos["muscle_forces"])
    assert int(header["nRows"]) == ds.sizes["frame"] and columns[1:] == list(ds["line"].values)
    np.testing.assert_allclose(table[:, 1:], ds["line_force"].values)
