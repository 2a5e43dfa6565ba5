"""Tests of musclecontrib.process (the command line's process settings)."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

from musclecontrib.process import keep_freed_memory

_GLIBC = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"

_PROBE = """
import resource, sys
import numpy as np
if sys.argv[1] == "keep":
    from musclecontrib.process import keep_freed_memory
    assert keep_freed_memory()
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
start = faults()
block = np.ones((64 << 20) // 8)  # 64 MiB, above glibc's largest default mmap threshold
del block
first = faults() - start
for _ in range(9):
    block = np.ones((64 << 20) // 8)
    del block
print(first, faults() - start - first)
"""


def _faults(mode: str) -> tuple[int, int]:
    """Page faults of the first 64 MiB block, and of the nine allocated after it was freed."""
    done = subprocess.run([sys.executable, "-c", _PROBE, mode], capture_output=True, text=True, check=True)
    first, rest = (int(v) for v in done.stdout.split()[-2:])
    return first, rest


@pytest.mark.skipif(not _GLIBC, reason="glibc's mallopt only")
def test_freed_blocks_are_reused_not_faulted_in_again() -> None:
    # Without the setting every 64 MiB block is a new mapping whose pages fault on first
    # touch; with it the block freed is the next one's memory: the nine blocks after the
    # first fault far less than it did. Compared within each process (first block
    # against the next nine), so transparent huge pages, which divide every count alike,
    # do not decide the outcome.
    (default_first, default_rest), (kept_first, kept_rest) = _faults("default"), _faults("keep")
    assert default_rest > 3 * default_first  # each new mapping faults again (about 9 × the first)
    assert kept_rest < kept_first / 3  # reused: the pages are already there


def test_keep_freed_memory_says_whether_it_applied() -> None:
    assert keep_freed_memory() is _GLIBC


_TEARDOWN = """
import gc, sys
from musclecontrib.process import skip_exit_collection

class Noted:
    def __del__(self):
        sys.stdout.write("collected\\n")

def cycle():
    a = Noted()
    a.self = a  # freed only by the cycle collector

cycle()
if sys.argv[1] == "skip":
    skip_exit_collection()
cycle()  # made after the freeze: collected as usual
gc.collect()
"""


def test_skip_exit_collection_leaves_earlier_objects_to_the_kernel() -> None:
    def collected(mode: str) -> int:
        done = subprocess.run([sys.executable, "-c", _TEARDOWN, mode], capture_output=True, text=True, check=True)
        return done.stdout.count("collected")

    assert collected("collect") == 2
    assert collected("skip") == 1


_XARRAY_WITHOUT_DASK = """
import sys
from pathlib import Path
from musclecontrib.process import without_dask
blocked = without_dask()
import numpy as np
import xarray as xr
from musclecontrib.results import write_dataset
ds = xr.Dataset({"f": (("frame", "k"), np.arange(12.0).reshape(4, 3))}, attrs={"unit": "N"})
path = write_dataset(ds, Path(sys.argv[1]))
with xr.open_dataset(path) as back:
    xr.testing.assert_identical(back.load(), ds)
loaded = sorted(m for m, mod in sys.modules.items() if mod is not None and m.split(".")[0] in ("dask", "distributed"))
print(blocked, loaded)
"""


def test_without_dask_keeps_xarray_from_loading_dask(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """xarray builds and writes a dataset as without dask installed: neither dask nor
    distributed is loaded, and the file reads back identical."""
    pytest.importorskip("dask")
    done = subprocess.run(
        [sys.executable, "-c", _XARRAY_WITHOUT_DASK, str(tmp_path / "r.nc")],
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stdout.split() == ["True", "[]"], done.stdout + done.stderr


@pytest.mark.parametrize("first", ["dask", "xarray"])
def test_without_dask_changes_nothing_once_dask_or_xarray_is_imported(first: str) -> None:
    """Once dask is in use, or xarray has looked for it, dask stays importable."""
    pytest.importorskip("dask")
    code = f"import {first}, sys; from musclecontrib.process import without_dask; print(without_dask()); import dask"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["False"], done.stdout + done.stderr
