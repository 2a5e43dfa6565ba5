"""Compare every array of two ``results.nc`` (e.g. main's and a branch's, same trial).

Run on demand (not a test)::

    python tools/compare_results.py A/results.nc B/results.nc [--rtol 1e-9] [--atol 1e-12] [--scale 1e-10]

Every variable and coordinate must exist in both files with the same dims; non-float
arrays must be equal; NaNs must be at the same places; the wall-clock ``qp_solve_time``
is skipped, and the QP's equality residual (itself rounding, ~1e-12 N) is scaled by the
forces it balances (RESIDUALS). A float value passes the **strict** test when
``|a − b| ≤ rtol·max(|a|, |b|)`` or ``|a − b| ≤ atol`` (N, for values that are about 0). It passes the **scale** test
when ``|a − b| ≤ scale·max|a|`` over its array: the batched QP's answer is determined
only to its stopping tolerance (about 1e-9 N), so a change of one unit in the last
place of the lever arms already moves small muscle forces by ~2e-9 N (see
docs/performance.md, 2026-12-18), which fails the strict test on forces below ~2 N.
Prints one line per variable that fails either test and a summary; exit 1 when a
variable fails the scale test (or differs in shape, NaNs or non-float values).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import xarray as xr

#: Variables that are wall-clock measurements, different between any two runs.
TIMINGS = {"qp_solve_time"}
#: Variables that are rounding residuals of an equation of forces (N), with the array of
#: the forces it balances: their scale test is against that array's max|a| (a residual of
#: 1e-12 N that becomes 1.5e-12 N is not a change of the result, but it is 50 % of its own
#: maximum).
RESIDUALS = {"qp_equality_residual": "line_force"}


def compare(a: str, b: str, rtol: float, atol: float, scale: float) -> int:
    """Print the differences of two results.nc; return the number of variables failing."""
    da, db = xr.open_dataset(a, engine="h5netcdf"), xr.open_dataset(b, engine="h5netcdf")
    failed = strict_failed = 0
    worst = 0.0
    names = sorted(set(da.variables) | set(db.variables))
    for name in names:
        if name in TIMINGS:
            continue
        if name not in da.variables or name not in db.variables:
            print(f"{name}: only in {'B' if name in db.variables else 'A'}")
            failed += 1
            continue
        x, y = da[name].values, db[name].values
        if x.shape != y.shape or da[name].dims != db[name].dims:
            print(f"{name}: dims {da[name].dims}{x.shape} vs {db[name].dims}{y.shape}")
            failed += 1
            continue
        if x.dtype.kind not in "fc":
            if not np.array_equal(x, y):
                print(f"{name}: non-float values differ")
                failed += 1
            continue
        nan_x, nan_y = np.isnan(x), np.isnan(y)
        if not np.array_equal(nan_x, nan_y):
            print(f"{name}: NaNs at different places ({int((nan_x != nan_y).sum())} values)")
            failed += 1
            continue
        x, y = np.where(nan_x, 0.0, x), np.where(nan_y, 0.0, y)
        if not x.size:
            continue
        d = np.abs(x - y)
        top = float(np.abs(x).max())
        reference = RESIDUALS.get(name)
        if reference is not None and reference in da.variables:
            top = max(top, float(np.nanmax(np.abs(da[reference].values))))
        strict = (d <= rtol * np.maximum(np.abs(x), np.abs(y))) | (d <= atol)
        by_scale = d <= max(scale * top, atol)
        if top > 0 and d.max() > atol:
            worst = max(worst, float(d.max()) / top)
        if not strict.all():
            strict_failed += 1
            i = int(np.argmax(np.where(strict, 0.0, d)))
            print(
                f"{name}: {int((~strict).sum())}/{x.size} values over the strict test; max |d| "
                f"{d.max():.2e} = {d.max() / top:.1e} of max|a| {top:.3g}; worst {x.flat[i]!r} vs {y.flat[i]!r}"
                + ("" if by_scale.all() else "  ** FAILS the scale test **")
            )
        if not by_scale.all():
            failed += 1
    print(
        f"{a} vs {b}: {len(names)} arrays; {strict_failed} over the strict test (rtol {rtol:g}, "
        f"atol {atol:g}), {failed} failing (scale {scale:g} of each array's max|a|); "
        f"largest |d|/max|a| {worst:.1e}"
    )
    return failed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--rtol", type=float, default=1e-9)
    parser.add_argument("--atol", type=float, default=1e-12)
    parser.add_argument("--scale", type=float, default=1e-10)
    args = parser.parse_args(argv)
    return 1 if compare(args.a, args.b, args.rtol, args.atol, args.scale) else 0


if __name__ == "__main__":
    sys.exit(main())
