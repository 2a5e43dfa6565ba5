"""results_dataset.py's write path: the netCDF-4 writer engines give the same file content."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from musclecontrib.results_dataset import netcdf_engine, write_dataset


def _dataset() -> xr.Dataset:
    """A dataset with every kind of variable results.nc holds: floats with NaN and units,
    int8 and int64, strings (data and coordinates), a 3-D array and JSON attributes."""
    rng = np.random.default_rng(0)
    frames = np.arange(5, 12)
    forces = rng.normal(size=(frames.size, 3))
    forces[2, 1] = np.nan
    return xr.Dataset(
        {
            "joint_force": (("frame", "force"), forces, {"units": "N", "description": "λ1"}),
            "stance": (("frame",), (frames % 2).astype(np.int8)),
            "qp_iterations": (("frame",), frames * 3),
            "qp_status": (("frame",), np.array(["solved", "failed: infeasible"] * 3 + ["solved"])),
            "contribution": (("frame", "contributor", "force"), rng.normal(size=(frames.size, 2, 3)), {"units": "N"}),
        },
        coords={
            "frame": ("frame", frames, {"description": "trial frame index (0-based)"}),
            "force": ("force", ["hip_contact_x", "knee_acl", "patellar_tendon"]),
            "contributor": ("contributor", ["soleus", "gravity"]),
            "time_s": ("frame", frames / 100.0, {"units": "s"}),
        },
        attrs={"settings": json.dumps({"solver": "daqp", "weight": 1e-2}), "synthetic": 1, "body_weight_n": 700.5},
    )


@pytest.mark.parametrize("engine", ["h5netcdf", "netcdf4"])
def test_written_file_reads_back_identical(tmp_path: Path, engine: str) -> None:
    ds = _dataset()
    path = write_dataset(ds, tmp_path / "results.nc", engine=engine)
    for reader in ("h5netcdf", "netcdf4"):
        with xr.open_dataset(path, engine=reader) as back:
            xr.testing.assert_identical(back.load(), ds)
            assert back["joint_force"].attrs["units"] == "N"
            assert back["stance"].dtype == np.int8
    assert not list(tmp_path.glob(".*.part"))  # written atomically


def test_default_engine_is_the_faster_netcdf4(tmp_path: Path) -> None:
    pytest.importorskip("netCDF4")
    assert netcdf_engine() == "netcdf4"
    path = write_dataset(_dataset(), tmp_path / "r.nc")
    with open(path, "rb") as handle:
        assert handle.read(8) == b"\x89HDF\r\n\x1a\n"  # netCDF-4 = HDF5 container


def test_written_with_a_process_lock_under_a_distributed_client(tmp_path: Path, monkeypatch) -> None:
    """With a dask.distributed client active (as inside a batch worker), xarray would
    lock results.nc with a distributed lock, one round trip to the scheduler per
    acquire; write_dataset makes it take a lock of this process."""
    distributed = pytest.importorskip("distributed")
    import xarray.backends.locks as locks

    chosen: list[str | None] = []
    original = locks.get_dask_scheduler

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        chosen.append(original(*args, **kwargs))
        return chosen[-1]

    monkeypatch.setattr(locks, "get_dask_scheduler", spy)
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=":0"):
        assert original() == "distributed"  # what xarray would pick by itself
        path = write_dataset(_dataset(), tmp_path / "results.nc", engine="netcdf4")
    assert chosen and all(s != "distributed" for s in chosen), chosen
    with xr.open_dataset(path, engine="netcdf4") as back:
        xr.testing.assert_identical(back.load(), _dataset())
