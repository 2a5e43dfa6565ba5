"""Settings for a process that exits when its one command is done (the command line).

The library's stages never call these; :func:`musclecontrib.cli.main` calls both, and
the batch's own local Dask workers call :func:`keep_freed_memory` (a worker plugin,
:mod:`musclecontrib.batch`). Both remove a cost that a fresh ``musclecontrib`` process
pays and a warm one (the benchmark's warm runs, a notebook) does not; neither changes a
result. A Dask worker is long-lived but its nanny sets ``MALLOC_TRIM_THRESHOLD_=65536``,
which hands freed memory back at once (one warm one-cycle trial in a worker, single
runs: 0.68 and 0.88 s without it, 0.39–0.67 s with it; docs/performance.md, session 7).

**Freed memory** (:func:`keep_freed_memory`). By default glibc's ``malloc`` serves every
block above its mmap threshold (128 KiB, raised by itself up to 32 MiB as blocks are
freed) with a fresh ``mmap`` and hands the free top of its heap back to the kernel as
soon as more than the trim threshold is free. The stages build and drop arrays of a few
hundred KiB to tens of MiB per call (the kinematics' Newton iterations, the lever arms,
the contributions): in a fresh process each of them is then a new mapping, and every
page of it costs a page fault and the kernel's zeroing on first touch, again at the next
call. A long-lived process reaches a state where freed memory is reused; a command-line
run never does. :func:`keep_freed_memory` raises both thresholds so that freed memory
stays in the process for the next arrays; the memory a run peaked at is kept until exit
(the peak itself is unchanged). Measured (docs/performance.md, 2026-12-24): on gait2.mat's
cycle tiled 5× the command line's system time 0.68 → 0.43 s.

**The interpreter's teardown** (:func:`skip_exit_collection`). At exit CPython clears
every module and runs its cycle collector over everything still alive: after an
``analyse`` (NumPy, SciPy, pandas, xarray, dask and h5py loaded, ~170 000 tracked
objects) that took 0.41 s of the process' life, against 0.06 s with the objects frozen
first (:func:`gc.freeze`). Frozen objects are not collected at exit: the kernel takes
the memory back, and every file a command writes is closed (atomically renamed) before
it returns, so nothing is lost.

**Dask, which one trial does not use** (:func:`without_dask`). xarray probes for dask
whenever dask is installed (it is, for the batch): building a Dataset imports ``dask``
and ``dask.array`` to know dask's array type, and writing netCDF imports
``dask.distributed`` to ask for the active scheduler. Neither is needed when no dask
array exists: xarray then takes the same paths as without dask installed. In
``musclecontrib analyse`` those probes loaded dask, distributed, yaml, jinja2, tornado,
psutil and toolz, about 0.7 s of a one-cycle run's 3.6 s of imports (``python -X
importtime``, 2026-12-24). :func:`without_dask` makes ``import dask`` fail for the rest
of the process, which xarray reads as "not installed".
"""

from __future__ import annotations

import gc
import sys

#: ``mallopt`` parameters (glibc's malloc.h).
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3

#: Blocks above this are still mapped on their own (bytes).
MMAP_THRESHOLD_BYTES = 256 << 20
#: Free heap top kept before it is handed back to the kernel (bytes).
TRIM_THRESHOLD_BYTES = 512 << 20
#: Extra heap asked for at each growth (address space; pages are touched only when used).
TOP_PAD_BYTES = 64 << 20


def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (see the module docstring) for this process.

    Returns True when the C library took every setting, False elsewhere (not Linux, a
    C library without ``mallopt``, e.g. musl; nothing is changed there).
    """
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    settings = (
        (_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
        (_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES),
        (_M_TOP_PAD, TOP_PAD_BYTES),
    )
    taken = [mallopt(parameter, value) for parameter, value in settings]  # each, even after a refusal
    return all(result == 1 for result in taken)


def skip_exit_collection() -> None:
    """Freeze every object alive now (:func:`gc.freeze`) so that the interpreter's
    teardown does not run the cycle collector over them (see the module docstring).
    Call it last, when the command is done: cycles made after it are collected as usual."""
    gc.freeze()


def without_dask() -> bool:
    """Make every later ``import dask`` (and its submodules) raise ImportError in this
    process, so that xarray's probes find no dask (see the module docstring). For a
    process that runs no dask work: :func:`musclecontrib.cli.main` for every command
    but ``batch``.

    Returns False, changing nothing, when dask is already imported (a notebook, a Dask
    worker: dask is in use there) or xarray is (it caches whether dask is installed, and
    would then import it anyway); True otherwise. ``None`` in :data:`sys.modules` is
    Python's documented way to stop an import (``importlib.util.find_spec`` then says
    "not found").
    """
    if "dask" in sys.modules or "xarray" in sys.modules:
        return False
    sys.modules["dask"] = None  # type: ignore[assignment]
    return True
