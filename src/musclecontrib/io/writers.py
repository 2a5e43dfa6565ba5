"""Writers of results. Every file is written atomically: to a temporary file in the
same folder, then renamed, so that a failure never leaves a partial output behind."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: Key under which :func:`write_json` lists the values it wrote as ``null``.
NULL_VALUES_KEY = "null_values"


def write_atomic(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp_path)`` (its return value ignored) then rename the temporary file onto ``path``.

    The temporary file is removed if ``write`` raises.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(handle)
    tmp = Path(name)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _non_finite_reason(value: float) -> str:
    if math.isnan(value):
        return "NaN: no value (e.g. every frame it is taken from failed, or there is nothing to take it from)"
    return f"{'+' if value > 0 else '-'}inf: not a finite number (e.g. the residual of a frame whose QP failed)"


def json_ready(data: Any, path: str = "") -> tuple[Any, dict[str, str]]:
    """``data`` with every non-finite float (NaN, ±inf; NumPy scalars and arrays too)
    replaced by None, and ``{dotted path: reason}`` of each value replaced.

    JSON has no NaN or infinity: a file holding them is not JSON, and Python's ``json``
    refuses to write them. NumPy scalars become Python numbers, arrays lists.
    """
    nulls: dict[str, str] = {}

    def clean(value: Any, where: str) -> Any:
        if isinstance(value, Mapping):
            return {k: clean(v, f"{where}.{k}" if where else str(k)) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, np.ndarray):
            return clean(value.tolist(), where)
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, float) and not math.isfinite(value):
            nulls[where] = _non_finite_reason(value)
            return None
        return value

    return clean(data, path), nulls


def json_document(data: Any) -> Any:
    """:func:`json_ready`'s data, with a dict's :data:`NULL_VALUES_KEY` entry listing
    the values written as ``null`` and why (none when every value is finite)."""
    clean, nulls = json_ready(data)
    if nulls and isinstance(clean, dict):
        clean[NULL_VALUES_KEY] = dict(clean.get(NULL_VALUES_KEY) or {}) | nulls
    return clean


def write_json(path: str | Path, data: Any) -> Path:
    """Write JSON atomically (indented).

    A value that JSON cannot hold (NaN, ±inf) is written as ``null``, and a dict's
    :data:`NULL_VALUES_KEY` entry lists where and why (``{"qp.max_equality_residual":
    "+inf: ..."}``): the file is always valid JSON and nothing is dropped silently.
    """
    clean = json_document(data)

    def _write(tmp: Path) -> None:
        tmp.write_text(json.dumps(clean, indent=2, allow_nan=False) + "\n", encoding="utf-8")

    return write_atomic(path, _write)
