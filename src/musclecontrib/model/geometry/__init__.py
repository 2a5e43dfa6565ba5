"""Muscle-tendon geometry of the source models, as packaged JSON.

Two source geometries are shipped in ``musclecontrib/data/geometry/``:

- ``tlem2``: TLEM 2.0 (Carbone et al. 2015), 166 muscle-tendon elements (lines of
  action) in 55 muscle parts (units) of 38 muscles, plus ligaments, wrapping cylinders,
  bony landmarks and joint centres/axes;
- ``delp1990``: the Delp et al. (1990) geometry as in OpenSim's gait2392 model, right
  leg: 43 lines of action (one per OpenSim muscle) pooled into 35 muscles, with the
  knee-angle-dependent path points and the joint definitions needed to evaluate them.

Each file is produced by a converter in ``tools/`` from the original tables; the
package only reads the JSON (no openpyxl or XML at run time).

Frames. Every point is given in the local frame of the source bone (``segment``) it
is fixed to, in metres. All source frames follow X anterior, Y proximal (superior),
Z lateral for the right leg; origins differ per source and segment and are described
in each :class:`SourceSegment` (``origin``). Registration of these frames onto the
subject's segments is not done here.

Vocabulary. A *line* is one line of action (TLEM muscle-tendon element, OpenSim
muscle); a *unit* is the muscle part it belongs to (TLEM Table 1 part; for Delp the
line itself); a *muscle* pools units for reporting (METHOD.md §8).

Examples
--------
>>> from musclecontrib.model.geometry import load_geometry
>>> tlem = load_geometry("tlem2")
>>> len(tlem.lines), len(tlem.unit_names), len(tlem.muscle_names)
(166, 55, 38)
>>> tlem.segments["femur"].landmarks["lateral_epicondyle"].round(4).tolist()
[0.0, -0.0043, 0.0408]
"""

from __future__ import annotations

from musclecontrib.model.geometry.common import (
    FORMAT,
    FORMAT_VERSION,
    MODEL_SEGMENTS,
)
from musclecontrib.model.geometry.elements import (
    Ligament,
    LineOfAction,
    MuscleGeometry,
    PathPoint,
    SourceCoordinate,
    SourceJoint,
    SourceSegment,
    TransformAxis,
    WrappingSurface,
)
from musclecontrib.model.geometry.functions import (
    CoordinateFunction,
    SimmSpline,
)
from musclecontrib.model.geometry.reading import (
    available_geometries,
    geometry_from_document,
    load_geometry,
    load_geometry_file,
)
from musclecontrib.model.geometry.writing import (
    format_geometry_document,
    run_converter,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "CoordinateFunction",
    "Ligament",
    "LineOfAction",
    "MuscleGeometry",
    "PathPoint",
    "SimmSpline",
    "SourceCoordinate",
    "SourceJoint",
    "SourceSegment",
    "TransformAxis",
    "WrappingSurface",
    "MODEL_SEGMENTS",
    "available_geometries",
    "format_geometry_document",
    "geometry_from_document",
    "load_geometry",
    "load_geometry_file",
    "run_converter",
]
