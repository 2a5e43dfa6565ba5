"""The input checks that the dynamics modules share: the dynamic segments' geometries
and inertial parameters, and arrays of frames.

Private helpers of :mod:`musclecontrib.dynamics_mass`,
:mod:`musclecontrib.dynamics_wrenches`, :mod:`musclecontrib.dynamics_null_space` and
:mod:`musclecontrib.dynamics_energy` (they live below all four); a bad input raises
:class:`~musclecontrib.errors.ModelError` with a one-line message that starts with
``dynamics:``. :data:`SegmentSource` is the type of those modules' ``segments``
argument.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.constraints import as_frames
from musclecontrib.model.inertia import SegmentInertia
from musclecontrib.model.segments import DYNAMIC_SEGMENTS, SegmentGeometry

if TYPE_CHECKING:
    from musclecontrib.model.joints import LowerLimbModel

__all__ = ["SegmentSource"]

#: Number of natural coordinates of the dynamic segments.
_N_Q = 12 * len(DYNAMIC_SEGMENTS)

#: The ``segments`` argument of the dynamics functions: a
#: :class:`~musclecontrib.model.joints.LowerLimbModel` or a mapping
#: ``{segment: SegmentGeometry}`` with (at least) the dynamic segments.
SegmentSource = Union["LowerLimbModel", Mapping[str, SegmentGeometry]]


# --------------------------------------------------------------------- helpers
def _geometries(segments: SegmentSource) -> Mapping[str, SegmentGeometry]:
    """The segment geometries of a model or of a mapping, checked for the dynamic segments."""
    geoms = getattr(segments, "segments", segments)
    if not isinstance(geoms, Mapping):
        raise ModelError("dynamics: segments must be a LowerLimbModel or a mapping of SegmentGeometry")
    missing = [name for name in DYNAMIC_SEGMENTS if name not in geoms]
    if missing:
        raise ModelError(f"dynamics: missing segment geometry for {', '.join(missing)}")
    return geoms


def _inertias(inertia: Mapping[str, SegmentInertia]) -> Mapping[str, SegmentInertia]:
    missing = [name for name in DYNAMIC_SEGMENTS if name not in inertia]
    if missing:
        raise ModelError(f"dynamics: missing inertial parameters for {', '.join(missing)}")
    return inertia


def _frames(x: ArrayLike, width: int, what: str) -> tuple[NDArray[np.float64], bool]:
    """``(n_frames, width)`` view of ``x`` and whether the input was 1-D."""
    return as_frames(x, width, f"dynamics: {what}")
