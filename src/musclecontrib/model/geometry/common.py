"""Constants, literal types and small helpers shared by the geometry modules.

Part of :mod:`musclecontrib.model.geometry` (see its docstring for frames and vocabulary).
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError

#: Value of the ``format`` key of every geometry file.
FORMAT: str = "musclecontrib-geometry"

#: Version of the file layout this module reads and writes.
FORMAT_VERSION: int = 1

#: Names of the packaged geometries (file ``<name>.json`` in ``data/geometry``).
_PACKAGED: tuple[str, ...] = ("tlem2", "delp1990")

#: Segments of the project's model that a source bone can be attached to.
MODEL_SEGMENTS: tuple[str, ...] = ("pelvis", "thigh", "patella", "shank", "foot")

PointRole = Literal["origin", "via", "insertion"]
PointKind = Literal["fixed", "conditional", "moving"]


def _frozen_vector(values: Any, what: str, size: int = 3) -> NDArray[np.float64]:
    """A read-only float vector of ``size`` finite values (raises ModelError)."""
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what}: expected {size} numbers, got {values!r}") from exc
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise ModelError(f"{what}: expected {size} finite numbers, got {values!r}")
    array.setflags(write=False)
    return array


def _frozen_mapping(mapping: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping))
