"""Benchmark: writing results.nc with each xarray netCDF engine, against the number of
variables.

Run on demand (not a test):

    python benchmarks/bench_writers.py [--data ../shared/data] [--repeats 5]

It analyses gait2.mat (TLEM 2.0, default settings) into the ``results.nc`` dataset,
then writes its first 8, 16 and all data variables (with their coordinates) with the
h5netcdf, netCDF4 and scipy engines, fastest of ``--repeats`` per cell, all in this
process; and checks that the h5netcdf and netCDF4 files read back identical.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    gait2 = args.data / "moissenet_example" / "gait2.mat"
    if not gait2.exists():
        print(f"reference data absent ({gait2})")
        return 0
    import xarray as xr

    from musclecontrib.contributions import compute_contributions
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation
    from musclecontrib.results import contribution_curves, static_dataset, with_contributions

    settings = AnalysisSettings()
    dyn = run_static_optimisation(run_kinematics(read_trial(gait2)), settings)
    contrib = compute_contributions(dyn, settings.contributions)
    ds = with_contributions(static_dataset(dyn, settings), dyn, contrib, contribution_curves(dyn, contrib))
    names = list(ds.data_vars)
    print(
        f"results.nc of gait2.mat: {len(names)} data variables, {len(ds.coords)} coordinates; "
        f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    engines = ("h5netcdf", "netcdf4", "scipy")
    print(f"  {'variables':>9} " + " ".join(f"{e + ' ms':>12}" for e in engines))
    with tempfile.TemporaryDirectory() as tmp:
        for count in sorted({8, 16, len(names)}):
            subset, cells = ds[names[:count]], []
            for engine in engines:
                path = Path(tmp) / f"{engine}.nc"
                best = float("inf")
                for _ in range(max(args.repeats, 1)):
                    tic = time.perf_counter()
                    subset.to_netcdf(path, engine=engine)
                    best = min(best, time.perf_counter() - tic)
                cells.append(f"{1e3 * best:12.1f}")
            print(f"  {count:>9} " + " ".join(cells))
        ds.to_netcdf(Path(tmp) / "a.nc", engine="h5netcdf")
        ds.to_netcdf(Path(tmp) / "b.nc", engine="netcdf4")
        with (
            xr.open_dataset(Path(tmp) / "a.nc", engine="h5netcdf") as a,
            xr.open_dataset(Path(tmp) / "b.nc", engine="h5netcdf") as b,
        ):
            xr.testing.assert_identical(a.load(), b.load())
    print("  h5netcdf and netCDF4 files read back identical (xarray.testing.assert_identical)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
