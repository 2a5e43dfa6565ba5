"""Reading the packaged geometry files (JSON) into a :class:`MuscleGeometry`, with
errors that name the file and the element.

Part of :mod:`musclecontrib.model.geometry` (see its docstring for frames and vocabulary).
"""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry.common import (
    _PACKAGED,
    FORMAT,
    FORMAT_VERSION,
    MODEL_SEGMENTS,
    _frozen_mapping,
    _frozen_vector,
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
from musclecontrib.model.geometry.functions import CoordinateFunction, SimmSpline


class _Reader:
    """Builds the dataclasses from a parsed document; errors name the file and item."""

    def __init__(self, origin: str) -> None:
        self.origin = origin

    def fail(self, message: str) -> ModelError:
        return ModelError(f"{self.origin}: {message}")

    def get(self, mapping: Any, key: str, what: str) -> Any:
        if not isinstance(mapping, Mapping) or key not in mapping:
            raise self.fail(f"{what}: missing key {key!r}")
        return mapping[key]

    def vector(self, values: Any, what: str) -> NDArray[np.float64]:
        try:
            return _frozen_vector(values, what)
        except ModelError as exc:
            raise self.fail(str(exc)) from None

    def optional_float(self, record: Mapping[str, Any], key: str, what: str) -> float | None:
        value = record.get(key)
        if value is None:
            return None
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(f"{what}: {key} must be a finite number or null, got {value!r}")
        return float(value)

    def function(self, record: Any, what: str) -> CoordinateFunction:
        kind = self.get(record, "type", what)
        coordinate = record.get("coordinate")
        if kind == "constant":
            return CoordinateFunction(kind="constant", value=float(self.get(record, "value", what)))
        if kind == "linear":
            slope, intercept = self.get(record, "coefficients", what)
            return CoordinateFunction(
                kind="linear", coordinate=coordinate, slope=float(slope), intercept=float(intercept)
            )
        if kind == "spline":
            try:
                spline = SimmSpline(
                    np.asarray(self.get(record, "x", what), dtype=float),
                    np.asarray(self.get(record, "y", what), dtype=float),
                )
            except ModelError as exc:
                raise self.fail(f"{what}: {exc}") from None
            return CoordinateFunction(kind="spline", coordinate=coordinate, spline=spline)
        raise self.fail(f"{what}: unknown function type {kind!r}")

    def point(self, record: Any, what: str, segments: Mapping[str, Any]) -> PathPoint:
        segment = self.get(record, "segment", what)
        if segment not in segments:
            raise self.fail(f"{what}: unknown segment {segment!r} (segments: {sorted(segments)})")
        role = self.get(record, "role", what)
        if role not in ("origin", "via", "insertion"):
            raise self.fail(f"{what}: role must be origin, via or insertion, got {role!r}")
        kind = record.get("kind", "fixed")
        note = record.get("note")
        if kind == "fixed":
            return PathPoint(
                segment=segment,
                role=role,
                xyz=self.vector(self.get(record, "xyz", what), what),
                note=note,
            )
        if kind == "conditional":
            low, high = self.get(record, "range", what)
            if not low <= high:
                raise self.fail(f"{what}: conditional range {low}..{high} is empty")
            return PathPoint(
                segment=segment,
                role=role,
                kind="conditional",
                xyz=self.vector(self.get(record, "xyz", what), what),
                coordinate=self.get(record, "coordinate", what),
                active_range=(float(low), float(high)),
                note=note,
            )
        if kind == "moving":
            functions = self.get(record, "functions", what)
            fx, fy, fz = (self.function(self.get(functions, c, what), f"{what} {c}") for c in "xyz")
            return PathPoint(segment=segment, role=role, kind="moving", functions=(fx, fy, fz), note=note)
        raise self.fail(f"{what}: unknown point kind {kind!r}")

    def segment(self, name: str, record: Any) -> SourceSegment:
        what = f"segment {name!r}"
        model_segment = self.get(record, "model_segment", what)
        if model_segment not in MODEL_SEGMENTS:
            raise self.fail(f"{what}: model_segment must be one of {MODEL_SEGMENTS}")
        landmarks: dict[str, NDArray[np.float64]] = {}
        sources: dict[str, str] = {}
        for key, entry in self.get(record, "landmarks", what).items():
            landmarks[key] = self.vector(self.get(entry, "xyz", f"{what} {key}"), f"{what} {key}")
            sources[key] = str(entry.get("source", ""))
        centres = {
            key: self.vector(value, f"{what} joint centre {key}")
            for key, value in record.get("joint_centres", {}).items()
        }
        axes = {
            key: self.vector(value, f"{what} joint axis {key}") for key, value in record.get("joint_axes", {}).items()
        }
        return SourceSegment(
            name=name,
            description=str(record.get("description", "")),
            model_segment=model_segment,
            origin=str(self.get(record, "origin", what)),
            landmarks=_frozen_mapping(landmarks),
            landmark_sources=_frozen_mapping(sources),
            joint_centres=_frozen_mapping(centres),
            joint_axes=_frozen_mapping(axes),
        )

    def joint(self, name: str, record: Any, segments: Mapping[str, Any]) -> SourceJoint:
        what = f"joint {name!r}"
        parent = self.get(record, "parent", what)
        child = self.get(record, "child", what)
        for seg in (parent, child):
            if seg not in segments:
                raise self.fail(f"{what}: unknown segment {seg!r}")
        axis = record.get("axis")
        transform = []
        for entry in record.get("transform", []):
            axis_name = self.get(entry, "name", what)
            kind = self.get(entry, "kind", f"{what} {axis_name}")
            if kind not in ("rotation", "translation"):
                raise self.fail(f"{what} {axis_name}: kind must be rotation or translation")
            transform.append(
                TransformAxis(
                    name=axis_name,
                    kind=kind,
                    axis=self.vector(self.get(entry, "axis", what), f"{what} {axis_name} axis"),
                    function=self.function(self.get(entry, "function", what), f"{what} {axis_name}"),
                )
            )
        return SourceJoint(
            name=name,
            parent=parent,
            child=child,
            location_in_parent=self.vector(self.get(record, "location_in_parent", what), f"{what} location_in_parent"),
            location_in_child=self.vector(self.get(record, "location_in_child", what), f"{what} location_in_child"),
            axis=None if axis is None else self.vector(axis, f"{what} axis"),
            coordinates=tuple(record.get("coordinates", [])),
            transform=tuple(transform),
            description=str(record.get("description", "")),
        )

    def line(self, record: Any, index: int, segments: Mapping[str, Any]) -> LineOfAction:
        name = self.get(record, "name", f"line {index}")
        what = f"line {name!r}"
        points = tuple(
            self.point(p, f"{what} point {k}", segments) for k, p in enumerate(self.get(record, "points", what))
        )
        if len(points) < 2:
            raise self.fail(f"{what}: a line of action needs at least 2 points")
        values = {
            key: self.optional_float(record, key, what)
            for key in (
                "max_isometric_force_n",
                "pcsa_m2",
                "optimal_fibre_length_m",
                "tendon_slack_length_m",
                "pennation_angle_rad",
            )
        }
        return LineOfAction(
            name=name,
            unit=self.get(record, "unit", what),
            muscle=self.get(record, "muscle", what),
            source_name=str(record.get("source_name", name)),
            points=points,
            path_type=record.get("path_type"),
            wrapping=tuple(record.get("wrapping", [])),
            notes=tuple(record.get("notes", [])),
            **values,
        )

    def ligament(self, record: Any, index: int, segments: Mapping[str, Any]) -> Ligament:
        name = self.get(record, "name", f"ligament {index}")
        what = f"ligament {name!r}"
        points = tuple(
            self.point(p, f"{what} point {k}", segments) for k, p in enumerate(self.get(record, "points", what))
        )
        return Ligament(
            name=name,
            ligament=self.get(record, "ligament", what),
            joint=self.get(record, "joint", what),
            source_name=str(record.get("source_name", name)),
            points=points,
            notes=tuple(record.get("notes", [])),
        )

    def wrapping(self, name: str, record: Any, segments: Mapping[str, Any]) -> WrappingSurface:
        what = f"wrapping surface {name!r}"
        segment = self.get(record, "segment", what)
        if segment not in segments:
            raise self.fail(f"{what}: unknown segment {segment!r}")
        return WrappingSurface(
            name=name,
            source_name=str(record.get("source_name", name)),
            shape=self.get(record, "shape", what),
            segment=segment,
            centre=self.vector(self.get(record, "centre", what), f"{what} centre"),
            axis=self.vector(self.get(record, "axis", what), f"{what} axis"),
            radius_m=float(self.get(record, "radius_m", what)),
            units=tuple(record.get("units", [])),
            note=str(record.get("note", "")),
        )

    def coordinate(self, name: str, record: Any) -> SourceCoordinate:
        what = f"coordinate {name!r}"
        low, high = self.get(record, "range", what)
        return SourceCoordinate(
            name=name,
            joint=self.get(record, "joint", what),
            range=(float(low), float(high)),
            default_value=float(record.get("default_value", 0.0)),
            unit=str(self.get(record, "unit", what)),
            description=str(record.get("description", "")),
        )

    def geometry(self, doc: Any) -> MuscleGeometry:
        if not isinstance(doc, Mapping):
            raise self.fail("a geometry file must hold a JSON object")
        if doc.get("format") != FORMAT:
            raise self.fail(f"not a musclecontrib geometry file (format {doc.get('format')!r})")
        if doc.get("format_version") != FORMAT_VERSION:
            raise self.fail(
                f"format_version {doc.get('format_version')!r} is not supported (this version reads {FORMAT_VERSION})"
            )
        header = self.get(doc, "header", "file")
        segments = {name: self.segment(name, record) for name, record in self.get(doc, "segments", "file").items()}
        joints = {name: self.joint(name, record, segments) for name, record in doc.get("joints", {}).items()}
        coordinates = {name: self.coordinate(name, record) for name, record in doc.get("coordinates", {}).items()}
        surfaces = {
            name: self.wrapping(name, record, segments) for name, record in doc.get("wrapping_surfaces", {}).items()
        }
        lines = tuple(self.line(record, i, segments) for i, record in enumerate(self.get(doc, "lines", "file")))
        ligaments = tuple(self.ligament(record, i, segments) for i, record in enumerate(doc.get("ligaments", [])))
        muscle_labels: dict[str, str] = {}
        declared_units: dict[str, str] = {}
        for entry in self.get(doc, "muscles", "file"):
            muscle = self.get(entry, "name", "muscles")
            muscle_labels[muscle] = str(entry.get("label", muscle))
            for unit in self.get(entry, "units", f"muscle {muscle!r}"):
                declared_units[unit] = muscle
        self._check_lines(lines, muscle_labels, declared_units, surfaces, coordinates)
        for ligament in ligaments:
            if len(ligament.points) < 2:
                raise self.fail(f"ligament {ligament.name!r}: needs at least 2 points")
        return MuscleGeometry(
            name=str(self.get(header, "name", "header")),
            title=str(header.get("title", "")),
            citation=str(self.get(header, "citation", "header")),
            licence=str(self.get(header, "licence", "header")),
            segments=_frozen_mapping(segments),
            lines=lines,
            muscle_labels=_frozen_mapping(muscle_labels),
            ligaments=ligaments,
            joints=_frozen_mapping(joints),
            coordinates=_frozen_mapping(coordinates),
            wrapping_surfaces=_frozen_mapping(surfaces),
            side=str(header.get("side", "right")),
            frames=str(header.get("frames", "")),
            header=_frozen_mapping(header),
            notes=tuple(header.get("notes", [])),
        )

    def _check_lines(
        self,
        lines: Sequence[LineOfAction],
        muscle_labels: Mapping[str, str],
        declared_units: Mapping[str, str],
        surfaces: Mapping[str, WrappingSurface],
        coordinates: Mapping[str, SourceCoordinate],
    ) -> None:
        names = [line.name for line in lines]
        if len(set(names)) != len(names):
            duplicated = sorted({n for n in names if names.count(n) > 1})
            raise self.fail(f"duplicated line names {duplicated}")
        for line in lines:
            what = f"line {line.name!r}"
            if declared_units.get(line.unit) != line.muscle:
                raise self.fail(f"{what}: unit {line.unit!r} / muscle {line.muscle!r} not declared in 'muscles'")
            for surface in line.wrapping:
                if surface not in surfaces:
                    raise self.fail(f"{what}: unknown wrapping surface {surface!r}")
            for coordinate in line.coordinates:
                if coordinate not in coordinates:
                    raise self.fail(f"{what}: unknown coordinate {coordinate!r}")
        used_units = {line.unit for line in lines}
        unused = sorted(set(declared_units) - used_units)
        if unused:
            raise self.fail(f"units declared in 'muscles' without lines: {unused}")
        if set(muscle_labels) - {line.muscle for line in lines}:
            raise self.fail("some muscles declared in 'muscles' have no line of action")


def geometry_from_document(doc: Mapping[str, Any], origin: str = "<document>") -> MuscleGeometry:
    """Build a :class:`MuscleGeometry` from a parsed geometry document.

    Parameters
    ----------
    doc : Mapping
        The parsed JSON object (layout of :data:`FORMAT` version :data:`FORMAT_VERSION`).
    origin : str
        Name used in error messages (file path).

    Returns
    -------
    MuscleGeometry

    Raises
    ------
    ModelError
        If the document is not a valid geometry (names the item at fault).
    """
    return _Reader(origin).geometry(doc)


def load_geometry_file(path: str | os.PathLike[str]) -> MuscleGeometry:
    """Read a geometry JSON file (packaged or custom).

    Parameters
    ----------
    path : str or path-like
        The ``.json`` file.

    Returns
    -------
    MuscleGeometry

    Raises
    ------
    ModelError
        If the file is missing, not JSON, or not a valid geometry file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelError(f"{path}: cannot read the geometry file ({exc.strerror or exc})") from exc
    return _geometry_from_text(text, str(path))


def _geometry_from_text(text: str, origin: str) -> MuscleGeometry:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"{origin}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    return geometry_from_document(doc, origin)


def available_geometries() -> tuple[str, ...]:
    """Names of the packaged geometries: ``('tlem2', 'delp1990')``."""
    return _PACKAGED


def load_geometry(name: str) -> MuscleGeometry:
    """Load a packaged muscle geometry (cached: later calls return the same object).

    Parameters
    ----------
    name : str
        ``'tlem2'`` or ``'delp1990'`` (case-insensitive).

    Returns
    -------
    MuscleGeometry
        Immutable; shared between callers.

    Raises
    ------
    ModelError
        If ``name`` is not a packaged geometry (the message lists them).

    Examples
    --------
    >>> geometry = load_geometry("delp1990")
    >>> geometry.n_lines, geometry.coordinates["knee_angle_r"].unit
    (43, 'rad')
    """
    key = str(name).strip().lower()
    if key not in _PACKAGED:
        raise ModelError(f"unknown muscle geometry {name!r}; available: {', '.join(_PACKAGED)}")
    return _load_packaged(key)


@functools.lru_cache(maxsize=None)
def _load_packaged(name: str) -> MuscleGeometry:
    resource = resources.files("musclecontrib").joinpath("data", "geometry", f"{name}.json")
    try:
        text = resource.read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelError(
            f"packaged geometry file {resource} is missing ({exc.strerror or exc}); reinstall musclecontrib"
        ) from exc
    return _geometry_from_text(text, f"musclecontrib/data/geometry/{name}.json")
