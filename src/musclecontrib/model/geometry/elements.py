"""The elements of a source geometry: segments, joints, coordinates, path points,
lines of action, ligaments, wrapping surfaces, and the whole :class:`MuscleGeometry`.
Every point is in the local frame of its source bone, m.

Part of :mod:`musclecontrib.model.geometry` (see its docstring for frames and vocabulary).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry.common import PointKind, PointRole
from musclecontrib.model.geometry.functions import (
    CoordinateFunction,
    _coordinate_values,
)


@dataclass(frozen=True, eq=False, kw_only=True)
class SourceSegment:
    """One bone of a source model, with its reference points in its own frame.

    Attributes
    ----------
    name : str
        Segment name as the lines of action use it (e.g. ``'femur'``, ``'tibia_r'``).
    description : str
        What the segment is (bones included).
    model_segment : str
        Segment of the project's model it moves with (one of :data:`MODEL_SEGMENTS`).
    origin : str
        How the source defines the frame origin and axes (X anterior, Y proximal,
        Z lateral).
    landmarks : Mapping[str, ndarray of shape (3,)]
        Bony landmarks in this frame, m (read-only arrays). Keys are snake_case
        (e.g. ``'medial_epicondyle'``); may be empty (Delp has no landmark table).
    landmark_sources : Mapping[str, str]
        Where each landmark comes from (table and source label).
    joint_centres : Mapping[str, ndarray of shape (3,)]
        Joint centres in this frame, m, keyed by joint name (``'hip'``, ``'knee'``...).
    joint_axes : Mapping[str, ndarray of shape (3,)]
        Unit joint axes in this frame, keyed by joint name.
    """

    name: str
    description: str
    model_segment: str
    origin: str
    landmarks: Mapping[str, NDArray[np.float64]]
    landmark_sources: Mapping[str, str]
    joint_centres: Mapping[str, NDArray[np.float64]]
    joint_axes: Mapping[str, NDArray[np.float64]]

    def landmark(self, key: str) -> NDArray[np.float64]:
        """Position (3,) in m of landmark ``key``; ModelError listing the known ones."""
        try:
            return self.landmarks[key]
        except KeyError:
            raise ModelError(
                f"segment {self.name!r} has no landmark {key!r}; it has {sorted(self.landmarks) or 'none'}"
            ) from None


@dataclass(frozen=True, eq=False, kw_only=True)
class SourceCoordinate:
    """A generalised coordinate of the source model (Delp/OpenSim).

    Attributes
    ----------
    name : str
        Coordinate name, e.g. ``'knee_angle_r'``.
    joint : str
        Joint it belongs to.
    range : tuple of float
        (min, max) of its range of motion, in ``unit``.
    default_value : float
        Value at the model's reference pose.
    unit : str
        ``'rad'`` for rotations, ``'m'`` for translations.
    description : str
        Sign convention (e.g. knee flexion is negative).
    """

    name: str
    joint: str
    range: tuple[float, float]
    default_value: float
    unit: str
    description: str


@dataclass(frozen=True, eq=False, kw_only=True)
class TransformAxis:
    """One of the six axes of an OpenSim CustomJoint spatial transform.

    Attributes
    ----------
    name : str
        ``'rotation1'`` ... ``'rotation3'``, ``'translation1'`` ... ``'translation3'``.
    kind : {'rotation', 'translation'}
        Rotation about ``axis`` by f(q) rad, or translation along it by f(q) m.
    axis : ndarray of shape (3,)
        Unit axis in the parent (offset) frame of the joint.
    function : CoordinateFunction
        The angle or displacement as a function of the coordinate.
    """

    name: str
    kind: Literal["rotation", "translation"]
    axis: NDArray[np.float64]
    function: CoordinateFunction


@dataclass(frozen=True, eq=False, kw_only=True)
class SourceJoint:
    """A joint of the source model between two of its segments.

    Attributes
    ----------
    name : str
        Joint name (``'knee'``, ``'knee_r'``...).
    parent, child : str
        Segment names.
    location_in_parent, location_in_child : ndarray of shape (3,)
        Joint centre (TLEM A6) or joint frame origin (OpenSim offset frames), in the
        parent's and the child's frame, m.
    axis : ndarray of shape (3,) or None
        Unit axis of rotation (TLEM A6; the same in both frames, which are parallel at
        the dataset's reference pose); None for a spherical joint or where the
        transform gives the axes.
    coordinates : tuple of str
        Coordinates of the joint (Delp), in transform order.
    transform : tuple of TransformAxis
        Spatial transform (Delp), empty for TLEM.
    description : str
        Notes on the joint definition.
    """

    name: str
    parent: str
    child: str
    location_in_parent: NDArray[np.float64]
    location_in_child: NDArray[np.float64]
    axis: NDArray[np.float64] | None
    coordinates: tuple[str, ...]
    transform: tuple[TransformAxis, ...]
    description: str

    def translation(self, values: Mapping[str, ArrayLike] | None = None) -> NDArray[np.float64]:
        """Translation of the spatial transform, in the parent offset frame, m.

        Parameters
        ----------
        values : Mapping[str, array_like], optional
            Coordinate values (rad or m), all of the same shape ``S``; needed when a
            translation depends on a coordinate (the Delp knee: ``knee_angle_r``).

        Returns
        -------
        ndarray of shape S + (3,)
            Sum over the translation axes of ``axis * f(q)`` (zero for TLEM joints).
        """
        shape: tuple[int, ...] = ()
        terms = []
        for axis in self.transform:
            if axis.kind != "translation":
                continue
            fn = axis.function
            if fn.coordinate is None:
                amount = np.asarray(fn.value, dtype=float)
            else:
                amount = fn(_coordinate_values(values, fn.coordinate, f"joint {self.name!r}"))
                shape = np.broadcast_shapes(shape, amount.shape)
            terms.append((axis.axis, amount))
        total = np.zeros(shape + (3,))
        for direction, amount in terms:
            total = total + np.asarray(amount)[..., None] * direction
        return total

    def reference_child_origin(self) -> NDArray[np.float64]:
        """Child frame origin in the parent frame at the reference pose, m, shape (3,).

        At the reference pose (TLEM: the dataset's pose; Delp: all coordinates at their
        default values, zero) the two frames are parallel, so the child origin is
        ``location_in_parent + translation(defaults) - location_in_child``.
        """
        defaults = {name: 0.0 for name in self.coordinates}
        return self.location_in_parent + self.translation(defaults) - self.location_in_child


@dataclass(frozen=True, eq=False, kw_only=True)
class PathPoint:
    """One point of a line of action (or ligament), fixed in a source segment.

    Attributes
    ----------
    segment : str
        Segment whose frame the point is given in.
    role : {'origin', 'via', 'insertion'}
        Position along the path.
    kind : {'fixed', 'conditional', 'moving'}
        ``fixed``: always part of the path at ``xyz``; ``conditional`` (OpenSim
        ConditionalPathPoint): part of the path only while ``coordinate`` is within
        ``active_range``; ``moving`` (OpenSim MovingPathPoint): its coordinates in the
        segment frame are the functions ``functions`` of joint coordinates.
    xyz : ndarray of shape (3,) or None
        Position in the segment frame, m (None for a moving point).
    coordinate : str or None
        Coordinate that switches a conditional point.
    active_range : tuple of float or None
        (min, max) of ``coordinate`` in which a conditional point is active, rad.
    functions : tuple of 3 CoordinateFunction or None
        x, y, z of a moving point in the segment frame (m) as functions of coordinates.
    note : str or None
        Remark on the point (e.g. completed from another element).
    """

    segment: str
    role: PointRole
    kind: PointKind = "fixed"
    xyz: NDArray[np.float64] | None = None
    coordinate: str | None = None
    active_range: tuple[float, float] | None = None
    functions: tuple[CoordinateFunction, CoordinateFunction, CoordinateFunction] | None = None
    note: str | None = None

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Coordinates this point depends on (empty for a fixed point)."""
        if self.kind == "conditional":
            return (self.coordinate,) if self.coordinate else ()
        if self.kind == "moving" and self.functions is not None:
            names = [f.coordinate for f in self.functions if f.coordinate is not None]
            return tuple(dict.fromkeys(names))
        return ()

    def is_active(self, values: Mapping[str, ArrayLike] | None = None) -> NDArray[np.bool_]:
        """Whether the point is part of the path for the given coordinate values.

        Parameters
        ----------
        values : Mapping[str, array_like], optional
            Coordinate values (rad), each of shape ``S``; required for a conditional
            point (its ``coordinate``).

        Returns
        -------
        ndarray of bool, shape S (``()`` when the point is not conditional and no
        values are given)
        """
        if self.kind != "conditional":
            shape = np.broadcast_shapes(*(np.shape(v) for v in values.values())) if values else ()
            return np.ones(shape, dtype=bool)
        assert self.coordinate is not None and self.active_range is not None
        q = _coordinate_values(values, self.coordinate, f"conditional point on {self.segment}")
        low, high = self.active_range
        return (q >= low) & (q <= high)

    def location(self, values: Mapping[str, ArrayLike] | None = None) -> NDArray[np.float64]:
        """Position of the point in its segment frame, m.

        Parameters
        ----------
        values : Mapping[str, array_like], optional
            Coordinate values (rad), each of shape ``S``; required for a moving point.

        Returns
        -------
        ndarray of shape (3,) for a fixed or conditional point, S + (3,) for a moving one.
        """
        if self.kind != "moving":
            assert self.xyz is not None
            return self.xyz
        assert self.functions is not None
        parts = []
        for fn in self.functions:
            if fn.coordinate is None:
                parts.append(np.asarray(fn.value, dtype=float))
            else:
                q = _coordinate_values(values, fn.coordinate, f"moving point on {self.segment}")
                parts.append(fn(q))
        return np.stack(np.broadcast_arrays(*parts), axis=-1)


@dataclass(frozen=True, eq=False, kw_only=True)
class LineOfAction:
    """One muscle-tendon line of action: ordered points from origin to insertion.

    Attributes
    ----------
    name : str
        Unique line name (snake_case), e.g. ``'adductor_brevis_distal_1'``.
    unit : str
        Muscle part (unit) it belongs to.
    muscle : str
        Muscle it is pooled into (METHOD.md §8).
    source_name : str
        Label in the source (TLEM element name, OpenSim muscle name).
    points : tuple of PathPoint
        Origin, via points and insertion, in order.
    max_isometric_force_n : float or None
        Maximal isometric force, N (Delp).
    pcsa_m2 : float or None
        Physiological cross-sectional area, m^2 (TLEM A7).
    optimal_fibre_length_m, tendon_slack_length_m : float or None
        Optimal (nominal) fibre length and tendon slack length, m.
    pennation_angle_rad : float or None
        Pennation angle at optimal fibre length, rad.
    path_type : str or None
        TLEM Table 1 'Type line': ``'S'`` straight, ``'VP'`` via points, ``'WS'``
        wrapping surface.
    wrapping : tuple of str
        Names of the wrapping surfaces of :attr:`MuscleGeometry.wrapping_surfaces`
        that the source applies to this line.
    notes : tuple of str
        Remarks on how the line was converted.
    """

    name: str
    unit: str
    muscle: str
    source_name: str
    points: tuple[PathPoint, ...]
    max_isometric_force_n: float | None = None
    pcsa_m2: float | None = None
    optimal_fibre_length_m: float | None = None
    tendon_slack_length_m: float | None = None
    pennation_angle_rad: float | None = None
    path_type: str | None = None
    wrapping: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def segments(self) -> tuple[str, ...]:
        """Segment of each point, in path order."""
        return tuple(p.segment for p in self.points)

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Coordinates that some point of the path depends on."""
        names = [name for p in self.points for name in p.coordinates]
        return tuple(dict.fromkeys(names))


@dataclass(frozen=True, eq=False, kw_only=True)
class Ligament:
    """One ligament element (TLEM A4): ordered points from origin to insertion.

    Attributes
    ----------
    name : str
        Unique element name (snake_case).
    ligament : str
        Ligament it belongs to (snake_case).
    joint : str
        Joint it crosses (``'hip'``, ``'knee'``).
    source_name : str
        Element label in the source.
    points : tuple of PathPoint
        Origin, via points, insertion.
    notes : tuple of str
        Remarks on the conversion.
    """

    name: str
    ligament: str
    joint: str
    source_name: str
    points: tuple[PathPoint, ...]
    notes: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False, kw_only=True)
class WrappingSurface:
    """A wrapping surface of the source (TLEM A5 cylinders).

    Attributes
    ----------
    name : str
        Surface name (snake_case), referenced by :attr:`LineOfAction.wrapping`.
    source_name : str
        Label in the source.
    shape : str
        ``'cylinder'``.
    segment : str
        Segment it is fixed to.
    centre : ndarray of shape (3,)
        A point of the cylinder axis, segment frame, m.
    axis : ndarray of shape (3,)
        Unit direction of the cylinder axis, segment frame.
    radius_m : float
        Radius, m.
    units : tuple of str
        Units (muscle parts) whose lines wrap over it.
    note : str
        How the units were assigned.
    """

    name: str
    source_name: str
    shape: str
    segment: str
    centre: NDArray[np.float64]
    axis: NDArray[np.float64]
    radius_m: float
    units: tuple[str, ...]
    note: str


@dataclass(frozen=True, eq=False, kw_only=True)
class MuscleGeometry:
    """A source muscle-tendon geometry: segments, lines of action and their grouping.

    Attributes
    ----------
    name : str
        ``'tlem2'`` or ``'delp1990'`` (or the name in a custom file).
    title : str
        One-line description.
    citation : str
        Reference to cite for the data.
    licence : str
        Terms of the source data.
    segments : Mapping[str, SourceSegment]
        Source bones by name.
    lines : tuple of LineOfAction
        All lines of action, in source order.
    muscle_labels : Mapping[str, str]
        Display label of each muscle, in reporting order.
    ligaments : tuple of Ligament
        Ligament elements (TLEM A4; empty for Delp).
    joints : Mapping[str, SourceJoint]
        Joints between the source segments.
    coordinates : Mapping[str, SourceCoordinate]
        Generalised coordinates the joints and moving/conditional points use (Delp).
    wrapping_surfaces : Mapping[str, WrappingSurface]
        Wrapping surfaces by name.
    side : str
        Body side of the source geometry (``'right'``).
    frames : str
        Frame conventions of the source.
    header : Mapping[str, Any]
        The file's header block (source files and checksums, converter, units).
    notes : tuple of str
        Remarks on the source and the conversion.
    """

    name: str
    title: str
    citation: str
    licence: str
    segments: Mapping[str, SourceSegment]
    lines: tuple[LineOfAction, ...]
    muscle_labels: Mapping[str, str]
    ligaments: tuple[Ligament, ...] = ()
    joints: Mapping[str, SourceJoint] = field(default_factory=lambda: MappingProxyType({}))
    coordinates: Mapping[str, SourceCoordinate] = field(default_factory=lambda: MappingProxyType({}))
    wrapping_surfaces: Mapping[str, WrappingSurface] = field(default_factory=lambda: MappingProxyType({}))
    side: str = "right"
    frames: str = ""
    header: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    notes: tuple[str, ...] = ()

    # ---- names and grouping ------------------------------------------------------

    @property
    def n_lines(self) -> int:
        """Number of lines of action."""
        return len(self.lines)

    @functools.cached_property
    def line_names(self) -> tuple[str, ...]:
        """Names of the lines of action, in order."""
        return tuple(line.name for line in self.lines)

    @functools.cached_property
    def unit_names(self) -> tuple[str, ...]:
        """Names of the units (muscle parts), in order of first appearance."""
        return tuple(dict.fromkeys(line.unit for line in self.lines))

    @functools.cached_property
    def muscle_names(self) -> tuple[str, ...]:
        """Names of the muscles, in reporting order (that of ``muscle_labels``)."""
        return tuple(self.muscle_labels)

    @functools.cached_property
    def line_muscle_index(self) -> NDArray[np.intp]:
        """Index into :attr:`muscle_names` of each line, shape (n_lines,), read-only."""
        lookup = {name: i for i, name in enumerate(self.muscle_names)}
        index = np.array([lookup[line.muscle] for line in self.lines], dtype=np.intp)
        index.setflags(write=False)
        return index

    @functools.cached_property
    def line_unit_index(self) -> NDArray[np.intp]:
        """Index into :attr:`unit_names` of each line, shape (n_lines,), read-only."""
        lookup = {name: i for i, name in enumerate(self.unit_names)}
        index = np.array([lookup[line.unit] for line in self.lines], dtype=np.intp)
        index.setflags(write=False)
        return index

    def pooling_matrix(self, level: Literal["muscle", "unit"] = "muscle") -> NDArray[np.float64]:
        """0/1 matrix that sums per-line quantities into muscles (or units).

        Parameters
        ----------
        level : {'muscle', 'unit'}
            Group lines by muscle or by unit.

        Returns
        -------
        ndarray of shape (n_groups, n_lines)
            ``P[g, j] = 1`` when line ``j`` belongs to group ``g``, so that
            ``P @ per_line`` (per_line of shape (n_lines, ...)) gives per-group sums.
        """
        if level == "muscle":
            index, n_groups = self.line_muscle_index, len(self.muscle_names)
        elif level == "unit":
            index, n_groups = self.line_unit_index, len(self.unit_names)
        else:
            raise ModelError(f"pooling level must be 'muscle' or 'unit', got {level!r}")
        matrix = np.zeros((n_groups, self.n_lines))
        matrix[index, np.arange(self.n_lines)] = 1.0
        return matrix

    def line(self, name: str) -> LineOfAction:
        """The line of action called ``name``."""
        for line in self.lines:
            if line.name == name:
                return line
        raise ModelError(f"geometry {self.name!r} has no line of action {name!r}")

    def lines_of_muscle(self, muscle: str) -> tuple[LineOfAction, ...]:
        """Lines of action of ``muscle``, in order; ModelError listing the muscles."""
        if muscle not in self.muscle_labels:
            raise ModelError(
                f"geometry {self.name!r} has no muscle {muscle!r}; muscles: {', '.join(self.muscle_names)}"
            )
        return tuple(line for line in self.lines if line.muscle == muscle)

    def lines_of_unit(self, unit: str) -> tuple[LineOfAction, ...]:
        """Lines of action of unit (muscle part) ``unit``, in order."""
        lines = tuple(line for line in self.lines if line.unit == unit)
        if not lines:
            raise ModelError(f"geometry {self.name!r} has no unit {unit!r}; units: {', '.join(self.unit_names)}")
        return lines

    def units_of_muscle(self, muscle: str) -> tuple[str, ...]:
        """Units (muscle parts) of ``muscle``, in order."""
        return tuple(dict.fromkeys(line.unit for line in self.lines_of_muscle(muscle)))
