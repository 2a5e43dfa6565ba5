"""CSV and OpenSim .sto exports of a results dataset: round trips on a small labelled
dataset shaped like results.nc (with NaN frames and contribution variables), the real
results of gait2.mat, and OpenSim 4.6 reading the .sto files (skipped without it)."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from musclecontrib.errors import MuscleContribError
from musclecontrib.io.exports import (
    DEFAULT_QUANTITIES,
    QUANTITIES,
    export_csv,
    export_results,
    export_sto,
    parse_quantities,
    read_sto,
)

BW = 700.0
RTOL = 5e-7  # 7 significant digits


def _dataset() -> xr.Dataset:
    rng = np.random.default_rng(3)
    n, n_cycles, n_p = 7, 2, 5
    frames = np.arange(10, 10 + n)
    forces = ["hip_contact_superior_inferior", "acl", "femur_bone"]
    muscles = ["soleus", "gluteus_medius"]
    lines = ["soleus_1", "soleus_2", "gluteus_medius_1"]
    contributors = ["soleus", "gluteus_medius", "gravity", "motion"]
    kinds = ["muscle", "muscle", "gravity", "motion"]
    targets = ["grf_vertical", "acl"]
    moments = ["grm_x", "free_moment"]
    wrench = ["force.x", "force.y", "force.z", "moment.x", "moment.y", "moment.z"]
    percent = np.linspace(0.0, 100.0, n_p)
    joint = rng.normal(size=(n, 3)) * 1000.0
    joint[3] = np.nan  # a failed frame
    lf = rng.uniform(0, 500, size=(n, 3))
    mf = np.column_stack([lf[:, 0] + lf[:, 1], lf[:, 2]])
    cycles_f = rng.normal(size=(n_cycles, n_p, 3))
    cycles_m = rng.uniform(size=(n_cycles, n_p, 2))
    cop = rng.normal(size=(n, 3))
    cop[-2:] = np.nan  # swing
    c = len(contributors)
    return xr.Dataset(
        data_vars={
            "line_force": (("frame", "line"), lf, {"units": "N"}),
            "muscle_force": (("frame", "muscle"), mf, {"units": "N"}),
            "joint_force": (("frame", "force"), joint, {"units": "N"}),
            "joint_force_bw": (("frame", "force"), joint / BW, {"units": "BW"}),
            "joint_force_mean_bw": (("cycle_percent", "force"), cycles_f.mean(0), {"units": "BW"}),
            "joint_force_sd_bw": (("cycle_percent", "force"), cycles_f.std(0, ddof=1), {"units": "BW"}),
            "muscle_force_mean_bw": (("cycle_percent", "muscle"), cycles_m.mean(0), {"units": "BW"}),
            "muscle_force_sd_bw": (("cycle_percent", "muscle"), cycles_m.std(0, ddof=1), {"units": "BW"}),
            "ground_reaction_force": (("frame", "component"), rng.normal(size=(n, 3)) * 300, {"units": "N"}),
            "ground_reaction_moment": (("frame", "component"), rng.normal(size=(n, 3)), {"units": "N m"}),
            "centre_of_pressure": (("frame", "component"), cop, {"units": "m"}),
            "stance": (("frame",), (np.arange(n) < 5).astype(np.int8)),
            "contribution_ground_wrench": (
                ("frame", "contributor", "wrench_component"),
                rng.normal(size=(n, c, 6)),
                {"units": "N (force), N m (moment)"},
            ),
            "contribution_free_moment": (("frame", "contributor"), rng.normal(size=(n, c)), {"units": "N m"}),
            "contribution_force": (("frame", "contributor", "force"), rng.normal(size=(n, c, 3)), {"units": "N"}),
            "support_ground_wrench": (
                ("frame", "wrench_component"),
                rng.normal(size=(n, 6)),
                {"units": "N (force), N m (moment)"},
            ),
            "support_force": (("frame", "force"), rng.normal(size=(n, 3)), {"units": "N"}),
            "contribution_mean_bw": (
                ("cycle_percent", "contributor", "target"),
                rng.normal(size=(n_p, c, 2)),
                {"units": "BW"},
            ),
            "contribution_sd_bw": (
                ("cycle_percent", "contributor", "target"),
                rng.uniform(size=(n_p, c, 2)),
                {"units": "BW"},
            ),
            "support_mean_bw": (("cycle_percent", "target"), rng.normal(size=(n_p, 2)), {"units": "BW"}),
            "target_mean_bw": (("cycle_percent", "target"), rng.normal(size=(n_p, 2)), {"units": "BW"}),
            "contribution_moment_mean": (
                ("cycle_percent", "contributor", "moment_target"),
                rng.normal(size=(n_p, c, 2)),
                {"units": "BW·LL"},
            ),
            "contribution_moment_sd": (
                ("cycle_percent", "contributor", "moment_target"),
                rng.uniform(size=(n_p, c, 2)),
                {"units": "BW·LL"},
            ),
            "support_moment_mean": (("cycle_percent", "moment_target"), rng.normal(size=(n_p, 2)), {"units": "BW·LL"}),
            "target_moment_mean": (("cycle_percent", "moment_target"), rng.normal(size=(n_p, 2)), {"units": "BW·LL"}),
        },
        coords={
            "frame": frames,
            "time_s": ("frame", frames / 100.0, {"units": "s"}),
            "line": lines,
            "muscle": muscles,
            "force": forces,
            "cycle": np.arange(n_cycles),
            "cycle_percent": percent,
            "component": ["x", "y", "z"],
            "contributor": contributors,
            "contributor_kind": ("contributor", kinds),
            "wrench_component": wrench,
            "target": targets,
            "moment_target": moments,
        },
        attrs={"source": "/data/trial.c3d", "body_weight_n": BW},
    )


def _read(path: Path) -> tuple[list[str], dict[str, list[str]]]:
    """Header and columns (header → cells) of a CSV file."""
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    assert all(len(r) == len(header) for r in body)
    return header, {h: [r[k] for r in body] for k, h in enumerate(header)}


def _values(cells: list[str]) -> np.ndarray:
    return np.array([float(c) if c else np.nan for c in cells])


def _close(cells: list[str], expected, rtol: float = RTOL) -> None:
    np.testing.assert_allclose(_values(cells), np.asarray(expected, dtype=float), rtol=rtol, atol=1e-300)


#: Columns without a unit: labels and counts.
_UNITLESS = {"frame", "contributor", "contributor_kind", "stance", "n_cycles"}


def _one_unit_per_column(header: list[str]) -> None:
    for h in header:
        if h in _UNITLESS:
            continue
        match = re.fullmatch(r"[a-z0-9_]+( mean| sd)? \[([A-Za-z% ]+)\]", h)
        assert match, f"column {h!r} does not carry exactly one unit"
        assert "(" not in match.group(2) and "," not in match.group(2)


# ------------------------------------------------------------------- per-frame tables
def test_muscle_forces_one_column_per_muscle(tmp_path: Path) -> None:
    ds = _dataset()
    written = export_csv(ds, tmp_path, quantities="muscle_forces")
    assert list(written) == ["muscle_forces"]
    header, cols = _read(written["muscle_forces"])
    assert header == ["frame", "time_s [s]", "soleus [N]", "gluteus_medius [N]"]
    assert [int(f) for f in cols["frame"]] == list(ds["frame"].values)
    _close(cols["time_s [s]"], ds["time_s"].values, rtol=1e-10)
    for name in ds["muscle"].values:
        _close(cols[f"{name} [N]"], ds["muscle_force"].sel(muscle=name).values)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["muscle_forces.csv"]


def test_per_line_adds_the_lines(tmp_path: Path) -> None:
    ds = _dataset()
    written = export_csv(ds, tmp_path, quantities=["muscle_forces"], per_line=True)
    header, cols = _read(written["line_forces"])
    assert header[2:] == ["soleus_1 [N]", "soleus_2 [N]", "gluteus_medius_1 [N]"]
    _close(cols["soleus_2 [N]"], ds["line_force"].sel(line="soleus_2").values)
    assert written["muscle_forces"].is_file()


def test_joint_forces_and_ground_reaction(tmp_path: Path) -> None:
    ds = _dataset()
    written = export_csv(ds, tmp_path, quantities="joint_forces,ground_reaction")
    header, cols = _read(written["joint_forces"])
    forces = list(ds["force"].values)
    assert header[2:] == [f"{f} [N]" for f in forces] + [f"{f} [BW]" for f in forces]
    for f in forces:
        _close(cols[f"{f} [N]"], ds["joint_force"].sel(force=f).values)
        _close(cols[f"{f} [BW]"], ds["joint_force_bw"].sel(force=f).values)
    assert all(cols[f"{f} [N]"][3] == "" for f in forces)  # the failed frame: empty, not a made-up number
    header, cols = _read(written["ground_reaction"])
    assert header == [
        "frame",
        "time_s [s]",
        "stance",
        "grf_x [N]",
        "grf_y [N]",
        "grf_z [N]",
        "grm_x [N m]",
        "grm_y [N m]",
        "grm_z [N m]",
        "cop_x [m]",
        "cop_y [m]",
        "cop_z [m]",
    ]
    assert cols["stance"] == ["1"] * 5 + ["0"] * 2
    _close(cols["grm_y [N m]"], ds["ground_reaction_moment"].sel(component="y").values)
    assert cols["cop_z [m]"][-2:] == ["", ""]
    _close(cols["cop_z [m]"][:5], ds["centre_of_pressure"].sel(component="z").values[:5])


# ---------------------------------------------------------------------- mean cycle
def test_cycle_means_sd_in_its_own_column(tmp_path: Path) -> None:
    ds = _dataset()
    header, cols = _read(export_csv(ds, tmp_path, quantities="cycle_means")["cycle_means"])
    assert header[:2] == ["cycle_percent [%]", "n_cycles"]
    assert len(header) == 2 + 2 * (3 + 2)
    _close(cols["cycle_percent [%]"], ds["cycle_percent"].values)
    assert set(cols["n_cycles"]) == {"2"}
    for mean, sd, dim in (
        ("joint_force_mean_bw", "joint_force_sd_bw", "force"),
        ("muscle_force_mean_bw", "muscle_force_sd_bw", "muscle"),
    ):
        for name in ds[dim].values:
            _close(cols[f"{name} mean [BW]"], ds[mean].sel({dim: name}).values)
            _close(cols[f"{name} sd [BW]"], ds[sd].sel({dim: name}).values)
    _one_unit_per_column(header)


def test_contributions_mean_and_sd_columns(tmp_path: Path) -> None:
    ds = _dataset()
    header, cols = _read(export_csv(ds, tmp_path, quantities="contributions")["contributions"])
    _one_unit_per_column(header)
    assert header[:4] == ["contributor", "contributor_kind", "cycle_percent [%]", "n_cycles"]
    assert header[4:] == [
        "grf_vertical mean [BW]",
        "grf_vertical sd [BW]",
        "acl mean [BW]",
        "acl sd [BW]",
        "grm_x mean [BW LL]",
        "grm_x sd [BW LL]",
        "free_moment mean [BW LL]",
        "free_moment sd [BW LL]",
    ]
    n_p = ds.sizes["cycle_percent"]
    names = list(ds["contributor"].values) + ["force", "support"]
    assert cols["contributor"] == [n for n in names for _ in range(n_p)]  # a block of rows per contributor
    assert cols["contributor_kind"] == [
        k for k in ["muscle", "muscle", "gravity", "motion", "total", "support"] for _ in range(n_p)
    ]
    contributor = np.array(cols["contributor"])
    for name in ds["contributor"].values:
        rows = np.flatnonzero(contributor == name)
        _close(np.array(cols["cycle_percent [%]"])[rows], ds["cycle_percent"].values)
        for target in ds["target"].values:
            pick = {"contributor": name, "target": target}
            _close(np.array(cols[f"{target} mean [BW]"])[rows], ds["contribution_mean_bw"].sel(pick))
            _close(np.array(cols[f"{target} sd [BW]"])[rows], ds["contribution_sd_bw"].sel(pick))
        _close(
            np.array(cols["free_moment sd [BW LL]"])[rows],
            ds["contribution_moment_sd"].sel(contributor=name, moment_target="free_moment"),
        )
    force, support = np.flatnonzero(contributor == "force"), np.flatnonzero(contributor == "support")
    _close(np.array(cols["acl mean [BW]"])[force], ds["target_mean_bw"].sel(target="acl"))
    _close(np.array(cols["grm_x mean [BW LL]"])[support], ds["support_moment_mean"].sel(moment_target="grm_x"))
    assert set(np.array(cols["acl sd [BW]"])[np.r_[force, support]]) == {""}  # no SD held for those


def test_frame_contributions(tmp_path: Path) -> None:
    ds = _dataset()
    header, cols = _read(export_csv(ds, tmp_path, quantities="frame_contributions")["frame_contributions"])
    _one_unit_per_column(header)
    assert header[:4] == ["contributor", "contributor_kind", "frame", "time_s [s]"]
    assert header[4:] == [f"{f} [N]" for f in ds["force"].values] + [
        "grf_x [N]",
        "grf_y [N]",
        "grf_z [N]",
        "grm_x [N m]",
        "grm_y [N m]",
        "grm_z [N m]",
        "free_moment [N m]",
    ]
    contributor = np.array(cols["contributor"])
    gravity = np.flatnonzero(contributor == "gravity")
    assert [int(f) for f in np.array(cols["frame"])[gravity]] == list(ds["frame"].values)
    _close(np.array(cols["acl [N]"])[gravity], ds["contribution_force"].sel(contributor="gravity", force="acl"))
    _close(
        np.array(cols["grm_z [N m]"])[gravity],
        ds["contribution_ground_wrench"].sel(contributor="gravity", wrench_component="moment.z"),
    )
    _close(np.array(cols["free_moment [N m]"])[gravity], ds["contribution_free_moment"].sel(contributor="gravity"))
    support = np.flatnonzero(contributor == "support")
    _close(np.array(cols["grf_y [N]"])[support], ds["support_ground_wrench"].sel(wrench_component="force.y"))
    _close(np.array(cols["femur_bone [N]"])[support], ds["support_force"].sel(force="femur_bone"))
    assert set(np.array(cols["free_moment [N m]"])[support]) == {""}


# ------------------------------------------------------------------------ choices
def test_quantities_and_digits(tmp_path: Path) -> None:
    ds = _dataset()
    assert parse_quantities(None) == DEFAULT_QUANTITIES
    assert "frame_contributions" not in DEFAULT_QUANTITIES
    assert parse_quantities("all") == tuple(QUANTITIES)
    assert parse_quantities(" cycle_means , muscle_forces") == ("muscle_forces", "cycle_means")  # QUANTITIES order
    with pytest.raises(MuscleContribError, match=r"unknown quantity 'forces'; choose among muscle_forces"):
        parse_quantities("muscle_forces,forces")
    with pytest.raises(MuscleContribError, match="none given"):
        parse_quantities(",")
    written = export_csv(ds, tmp_path / "default")
    assert sorted(written) == sorted(DEFAULT_QUANTITIES)
    assert sorted(p.name for p in (tmp_path / "default").iterdir()) == sorted(QUANTITIES[q] for q in DEFAULT_QUANTITIES)
    # 17 digits: exact round trip; 3 digits: rounded to 3.
    _, cols = _read(export_csv(ds, tmp_path / "exact", quantities="joint_forces", digits=17)["joint_forces"])
    np.testing.assert_array_equal(_values(cols["acl [N]"]), ds["joint_force"].sel(force="acl").values)
    _, cols = _read(export_csv(ds, tmp_path / "short", quantities="joint_forces", digits=3)["joint_forces"])
    assert all(len(c.lstrip("-").replace(".", "").split("e")[0].lstrip("0")) <= 3 for c in cols["acl [N]"] if c)
    _close(cols["acl [N]"], ds["joint_force"].sel(force="acl").values, rtol=5e-3)
    with pytest.raises(MuscleContribError, match="digits"):
        export_csv(ds, tmp_path, digits=0)


def test_missing_variable_is_a_clear_error(tmp_path: Path) -> None:
    ds = _dataset().drop_vars("contribution_sd_bw")
    with pytest.raises(MuscleContribError, match=r"/data/trial\.c3d: .*contribution_sd_bw \(needed by contributions\)"):
        export_csv(ds, tmp_path)
    assert not any(tmp_path.iterdir())  # checked before anything is written
    export_csv(ds, tmp_path, quantities="muscle_forces,joint_forces")  # the rest still exports


def test_failed_write_leaves_no_partial_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ds = _dataset()
    import musclecontrib.io.exports as exports

    def failing(ds: xr.Dataset, digits: int):
        raise RuntimeError("disk full")

    monkeypatch.setattr(exports, "_cycle_means", failing)
    with pytest.raises(RuntimeError):
        export_csv(ds, tmp_path, quantities="muscle_forces,cycle_means")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["muscle_forces.csv"]

    def failing_rows(path: Path, header, columns):  # fails while writing: the temporary file goes
        def write(tmp: Path) -> None:
            tmp.write_text("frame\n1\n")
            raise RuntimeError("disk full")

        return exports.write_atomic(path, write)

    monkeypatch.setattr(exports, "_write_table", failing_rows)
    with pytest.raises(RuntimeError):
        export_csv(ds, tmp_path, quantities="joint_forces")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["muscle_forces.csv"]


# --------------------------------------------------------------------------- .sto
def test_sto_header_and_table(tmp_path: Path) -> None:
    ds = _dataset()
    written = export_sto(ds, tmp_path, prefix="t1_")
    assert sorted(written) == ["joint_forces", "muscle_forces"]
    assert written["muscle_forces"].name == "t1_muscle_forces.sto"
    lines = written["muscle_forces"].read_text(encoding="utf-8").splitlines()
    assert lines[:5] == ["Static Optimization", "version=1", "nRows=7", "nColumns=3", "inDegrees=no"]
    header, columns, table = read_sto(written["muscle_forces"])
    assert columns == ["time", "soleus", "gluteus_medius"]  # per muscle by default
    np.testing.assert_array_equal(table[:, 0], ds["time_s"].values)
    np.testing.assert_array_equal(table[:, 1:], ds["muscle_force"].values)
    # The failed frame (index 3, frame 13) is left out and named: OpenSim's Storage stops at a NaN.
    header, columns, table = read_sto(written["joint_forces"])
    assert header["nColumns"] == "4" and header["nRows"] == "6" and header["inDegrees"] == "no"
    assert "Frames without a value left out (1): 13" in written["joint_forces"].read_text(encoding="utf-8")
    assert columns[1:] == list(ds["force"].values)
    keep = np.arange(7) != 3
    np.testing.assert_array_equal(table[:, 0], ds["time_s"].values[keep])
    np.testing.assert_array_equal(table[:, 1:], ds["joint_force"].values[keep])
    body = written["joint_forces"].read_text(encoding="utf-8").split("endheader\n", 1)[1].splitlines()
    assert body[0].split("\t")[0] == "time" and len(body) == 1 + 6
    # Or kept as NaN.
    kept = export_sto(ds, tmp_path / "nan", failed_frames="nan")["joint_forces"]
    _, _, table = read_sto(kept)
    assert table.shape == (7, 4) and np.isnan(table[3, 1:]).all()
    assert "NaN" in kept.read_text(encoding="utf-8").split("endheader\n", 1)[1].splitlines()[4].split("\t")
    with pytest.raises(MuscleContribError, match="failed_frames"):
        export_sto(ds, tmp_path, failed_frames="zero")  # type: ignore[arg-type]


def test_sto_per_line(tmp_path: Path) -> None:
    ds = _dataset()
    lines_only = export_sto(ds, tmp_path / "a", muscle_level="line")
    assert sorted(lines_only) == ["joint_forces", "line_forces"]
    _, columns, table = read_sto(lines_only["line_forces"])
    assert columns == ["time", "soleus_1", "soleus_2", "gluteus_medius_1"]
    np.testing.assert_array_equal(table[:, 1:], ds["line_force"].values)
    both = export_sto(ds, tmp_path / "b", per_line=True)
    assert sorted(both) == ["joint_forces", "line_forces", "muscle_forces"]
    _, _, muscles = read_sto(both["muscle_forces"])
    np.testing.assert_allclose(muscles[:, 1], ds["line_force"].values[:, :2].sum(axis=1))
    with pytest.raises(MuscleContribError, match="muscle_level"):
        export_sto(ds, tmp_path, muscle_level="unit")  # type: ignore[arg-type]


def test_sto_reads_in_opensim(tmp_path: Path) -> None:
    """OpenSim 4.6 reads the per-muscle .sto (``pip install opensim``)."""
    osim = pytest.importorskip("opensim")
    ds = _dataset()
    written = export_sto(ds, tmp_path, per_line=True)
    for key, variable, dim in (
        ("muscle_forces", "muscle_force", "muscle"),
        ("line_forces", "line_force", "line"),
        ("joint_forces", "joint_force", "force"),
    ):
        expected = ds[variable].transpose("frame", dim).values
        keep = np.isfinite(expected).all(axis=1)  # failed frames are left out
        table = osim.TimeSeriesTable(str(written[key]))
        assert list(table.getColumnLabels()) == list(ds[dim].values)
        assert table.getNumRows() == keep.sum()
        np.testing.assert_allclose(np.asarray(table.getIndependentColumn()), ds["time_s"].values[keep])
        values = np.array(
            [
                [table.getDependentColumnAtIndex(j)[i] for j in range(table.getNumColumns())]
                for i in range(table.getNumRows())
            ]
        )
        np.testing.assert_array_equal(values, expected[keep])
        storage = osim.Storage(str(written[key]))
        assert storage.getSize() == keep.sum()
        assert storage.getColumnLabels().getSize() == 1 + ds.sizes[dim]
        last = storage.getStateVector(storage.getSize() - 1)
        assert last.getTime() == pytest.approx(ds["time_s"].values[-1])
        np.testing.assert_allclose([last.getData().get(j) for j in range(last.getSize())], expected[-1])


# -------------------------------------------------------------------- entry point
def test_export_results_sources(tmp_path: Path) -> None:
    ds = _dataset()
    with pytest.raises(MuscleContribError, match="output folder"):
        export_results(ds)
    written = export_results(ds, tmp_path / "from_ds", quantities="muscle_forces", per_line=True)
    assert sorted(written) == [
        "joint_forces_sto",
        "line_forces",
        "line_forces_sto",
        "muscle_forces",
        "muscle_forces_sto",
    ]
    run = tmp_path / "run"
    run.mkdir()
    ds.to_netcdf(run / "results.nc", engine="h5netcdf")
    from_dir = export_results(run, quantities="cycle_means", sto=False)  # written beside results.nc
    assert from_dir == {"cycle_means": run / "cycle_means.csv"}
    from_file = export_results(run / "results.nc", tmp_path / "elsewhere", quantities="cycle_means", sto=False)
    assert from_file["cycle_means"].read_text() == from_dir["cycle_means"].read_text()
    with pytest.raises(MuscleContribError, match=r"nowhere/results\.nc: no such file"):
        export_results(tmp_path / "nowhere")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "results.nc").write_text("not netcdf")
    with pytest.raises(MuscleContribError, match="cannot read it as netCDF"):
        export_results(tmp_path / "bad")


def test_on_a_real_results_file(tmp_path: Path, moissenet_gait: Path) -> None:
    """Export of a real analysis' results.nc read back from disk: every table's header
    carries one unit per column, values round-trip, and the default export is small."""
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings, analyse

    analyse(read_trial(moissenet_gait), None, AnalysisSettings(), tmp_path / "run")
    with xr.open_dataset(tmp_path / "run" / "results.nc", engine="h5netcdf") as ds:
        ds.load()
    default = export_results(tmp_path / "run", tmp_path / "default")
    csv_bytes = sum(p.stat().st_size for k, p in default.items() if p.suffix == ".csv")
    assert csv_bytes <= 5e6, f"default CSV export {csv_bytes / 1e6:.1f} MB"
    written = export_results(tmp_path / "run", tmp_path / "all", quantities="all", per_line=True)
    for path in written.values():
        if path.suffix == ".csv":
            _one_unit_per_column(_read(path)[0])
    header, cols = _read(written["muscle_forces"])
    assert len(header) == 2 + 38 == 2 + ds.sizes["muscle"]
    _close(cols["soleus [N]"], ds["muscle_force"].sel(muscle="soleus").values)
    assert len(_read(written["line_forces"])[0]) == 2 + 166
    header, cols = _read(written["contributions"])
    soleus = np.array(cols["contributor"]) == "soleus"
    _close(
        np.array(cols["hip_contact_superior_inferior mean [BW]"])[soleus],
        ds["contribution_mean_bw"].sel(contributor="soleus", target="hip_contact_superior_inferior").values,
    )
    # Closure (METHOD.md §7) survives the export: muscles + gravity + motion = the force.
    contributor, kind = np.array(cols["contributor"]), np.array(cols["contributor_kind"])
    column = _values(cols["grf_vertical mean [BW]"])
    n_p = ds.sizes["cycle_percent"]
    parts = column[np.isin(kind, ["muscle", "gravity", "motion"])].reshape(-1, n_p).sum(axis=0)
    np.testing.assert_allclose(parts, column[contributor == "force"], atol=1e-5)
    header, columns, table = read_sto(written["muscle_forces_sto"])
    assert int(header["nRows"]) == ds.sizes["frame"] and columns[1:] == list(ds["muscle"].values)
    np.testing.assert_allclose(table[:, 1:], ds["muscle_force"].values)
