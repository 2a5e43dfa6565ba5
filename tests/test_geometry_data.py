"""Packaged muscle geometries (TLEM 2.0, Delp 1990): content, loader and converters."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from musclecontrib.errors import ModelError, MuscleContribError
from musclecontrib.model.geometry import (
    MODEL_SEGMENTS,
    MuscleGeometry,
    SimmSpline,
    available_geometries,
    format_geometry_document,
    load_geometry,
    load_geometry_file,
)

PROJECT_ROOT = Path(__file__).resolve().parents[1]
GEOMETRY_DIR = PROJECT_ROOT / "src" / "musclecontrib" / "data" / "geometry"
NAMES = ("tlem2", "delp1990")


def _tool(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, PROJECT_ROOT / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _coordinate_samples(geometry: MuscleGeometry, name: str) -> np.ndarray:
    low, high = geometry.coordinates[name].range
    return np.linspace(low, high, 41)


def _all_point_positions(geometry: MuscleGeometry):
    """(segment, positions (n, 3)) for every point of every line and ligament."""
    for path in (*geometry.lines, *geometry.ligaments):
        for point in path.points:
            if point.kind == "moving":
                values = {c: _coordinate_samples(geometry, c) for c in point.coordinates}
                yield path.name, point.segment, np.atleast_2d(point.location(values))
            else:
                yield path.name, point.segment, np.atleast_2d(point.location())


# --------------------------------------------------------------------------------------
# Loader
# --------------------------------------------------------------------------------------


def test_available_geometries() -> None:
    assert available_geometries() == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_loads_from_the_package_and_is_cached(name: str) -> None:
    geometry = load_geometry(name)
    assert isinstance(geometry, MuscleGeometry)
    assert geometry.name == name
    assert load_geometry(name.upper()) is geometry
    assert geometry.citation and geometry.licence
    assert geometry.header["units"]["length"] == "m"
    assert geometry.side == "right"


def test_unknown_geometry_lists_the_available_ones() -> None:
    with pytest.raises(MuscleContribError, match="available: tlem2, delp1990"):
        load_geometry("gait2354")


def test_bad_file_is_reported_with_its_name(tmp_path: Path) -> None:
    missing = tmp_path / "none.json"
    with pytest.raises(ModelError, match="none.json"):
        load_geometry_file(missing)
    broken = tmp_path / "broken.json"
    broken.write_text("{", encoding="utf-8")
    with pytest.raises(ModelError, match="broken.json.*not valid JSON"):
        load_geometry_file(broken)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": "something-else"}), encoding="utf-8")
    with pytest.raises(ModelError, match="other.json.*not a musclecontrib geometry"):
        load_geometry_file(other)


def test_unknown_segment_in_a_file_is_rejected(tmp_path: Path) -> None:
    doc = json.loads((GEOMETRY_DIR / "delp1990.json").read_text(encoding="utf-8"))
    doc["lines"][0]["points"][0]["segment"] = "humerus"
    path = tmp_path / "bad_segment.json"
    path.write_text(format_geometry_document(doc), encoding="utf-8")
    with pytest.raises(ModelError, match="bad_segment.json.*glut_med1.*unknown segment 'humerus'"):
        load_geometry_file(path)


def test_packaged_files_are_written_by_the_writer() -> None:
    for name in NAMES:
        text = (GEOMETRY_DIR / f"{name}.json").read_text(encoding="utf-8")
        assert format_geometry_document(json.loads(text)) == text
        assert len(text.encode("utf-8")) < 1_000_000


def test_arrays_are_read_only() -> None:
    geometry = load_geometry("tlem2")
    point = geometry.lines[0].points[0]
    assert point.xyz is not None
    with pytest.raises(ValueError):
        point.xyz[0] = 1.0
    with pytest.raises(ValueError):
        geometry.line_muscle_index[0] = 3
    with pytest.raises(TypeError):
        geometry.segments["femur"] = geometry.segments["tibia"]  # type: ignore[index]


# --------------------------------------------------------------------------------------
# Counts and grouping
# --------------------------------------------------------------------------------------


def test_tlem2_counts() -> None:
    geometry = load_geometry("tlem2")
    assert geometry.n_lines == 166
    assert len(geometry.unit_names) == 55
    assert len(geometry.muscle_names) == 38
    assert len(geometry.ligaments) == 19
    assert {lig.joint for lig in geometry.ligaments} == {"hip", "knee"}
    assert set(geometry.segments) == {"pelvis", "femur", "patella", "tibia", "talus", "foot"}
    assert len(geometry.lines_of_muscle("soleus")) == 6
    assert geometry.units_of_muscle("gemelli") == ("gemellus_inferior", "gemellus_superior")
    assert len(geometry.lines_of_unit("gluteus_medius_posterior")) == 6


def test_delp_counts() -> None:
    geometry = load_geometry("delp1990")
    assert geometry.n_lines == 43
    assert geometry.unit_names == geometry.line_names
    assert len(geometry.muscle_names) == 35
    assert [line.name for line in geometry.lines_of_muscle("gluteus_medius")] == [
        "glut_med1",
        "glut_med2",
        "glut_med3",
    ]
    assert set(geometry.segments) == {"pelvis", "femur_r", "tibia_r", "talus_r", "calcn_r",
                                      "toes_r"}  # fmt: skip
    assert all(line.source_name.endswith("_r") for line in geometry.lines)


@pytest.mark.parametrize("name", NAMES)
def test_pooling_indices_match_the_lines(name: str) -> None:
    geometry = load_geometry(name)
    muscles = geometry.pooling_matrix("muscle")
    units = geometry.pooling_matrix("unit")
    assert muscles.shape == (len(geometry.muscle_names), geometry.n_lines)
    assert units.shape == (len(geometry.unit_names), geometry.n_lines)
    np.testing.assert_array_equal(muscles.sum(axis=0), 1.0)
    np.testing.assert_array_equal(units.sum(axis=0), 1.0)
    for j, line in enumerate(geometry.lines):
        assert geometry.muscle_names[geometry.line_muscle_index[j]] == line.muscle
        assert geometry.unit_names[geometry.line_unit_index[j]] == line.unit
    per_line = np.arange(geometry.n_lines, dtype=float)
    pooled = muscles @ per_line
    for i, muscle in enumerate(geometry.muscle_names):
        members = geometry.lines_of_muscle(muscle)
        expected = sum(per_line[geometry.line_names.index(line.name)] for line in members)
        assert pooled[i] == expected
    with pytest.raises(ModelError, match="no muscle 'deltoid'"):
        geometry.lines_of_muscle("deltoid")


def test_the_two_geometries_share_the_emg_muscle_names() -> None:
    emg = ("tibialis_anterior", "soleus", "gastrocnemius_medialis", "vastus_medialis",
           "rectus_femoris", "semitendinosus", "gluteus_maximus", "gluteus_medius")  # fmt: skip
    for name in NAMES:
        assert set(emg) <= set(load_geometry(name).muscle_names)


# --------------------------------------------------------------------------------------
# Points, units, parameters
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_every_point_has_a_known_segment_within_0_6_m(name: str) -> None:
    geometry = load_geometry(name)
    count = 0
    for path, segment, positions in _all_point_positions(geometry):
        assert segment in geometry.segments, (path, segment)
        distance = np.linalg.norm(positions, axis=-1)
        assert np.all(np.isfinite(positions)), path
        assert np.all(distance < 0.6), (path, segment, distance.max())
        count += 1
    assert count > 2 * geometry.n_lines
    for segment in geometry.segments.values():
        assert segment.model_segment in MODEL_SEGMENTS
        for value in (*segment.landmarks.values(), *segment.joint_centres.values()):
            assert np.linalg.norm(value) < 0.6
        for axis in segment.joint_axes.values():
            assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-7)


@pytest.mark.parametrize("name", NAMES)
def test_lengths_are_in_metres(name: str) -> None:
    """Points spread over decimetres, not millimetres or kilometres."""
    geometry = load_geometry(name)
    origins_insertions = [
        (line.points[0].location(), line.points[-1].location())
        for line in geometry.lines
        if line.points[-1].kind != "moving"
    ]
    spans = [np.linalg.norm(np.subtract(a, b)) for a, b in origins_insertions]
    distances = [np.linalg.norm(p) for _, _, ps in _all_point_positions(geometry) for p in ps]
    assert 0.03 < np.median(distances) < 0.3  # mm would give ~80, km ~8e-5
    assert max(spans) < 1.0
    for line in geometry.lines:
        assert 0.01 < line.optimal_fibre_length_m < 0.6, line.name
        assert 0.001 < line.tendon_slack_length_m < 0.6, line.name
        assert 0.0 <= line.pennation_angle_rad < 0.8, line.name


def test_tlem2_pcsa_positive() -> None:
    for line in load_geometry("tlem2").lines:
        assert line.pcsa_m2 is not None and 1e-6 < line.pcsa_m2 < 1e-2, line.name
        assert line.max_isometric_force_n is None


def test_delp_max_force_positive() -> None:
    for line in load_geometry("delp1990").lines:
        assert line.max_isometric_force_n is not None and 50 < line.max_isometric_force_n < 5000
        assert line.pcsa_m2 is None
    assert load_geometry("delp1990").line("soleus").max_isometric_force_n == 3549.0


@pytest.mark.parametrize("name", NAMES)
def test_point_roles(name: str) -> None:
    geometry = load_geometry(name)
    for line in geometry.lines:
        roles = [p.role for p in line.points]
        assert roles[-1] == "insertion" and "insertion" not in roles[:-1], line.name
        assert "origin" not in roles[1:], line.name
        if roles[0] != "origin":  # TLEM psoas: origin on the spine, not in the dataset
            assert line.unit == "psoas_major" and any("Spine" in n for n in line.notes)
        assert len(set(line.segments)) >= 2, line.name  # crosses at least one joint


def test_tlem2_completed_insertion_is_documented() -> None:
    line = load_geometry("tlem2").line("tibialis_posterior_medialis_3")
    assert line.points[-1].note and "absent from A3" in line.points[-1].note
    other = load_geometry("tlem2").line("tibialis_posterior_medialis_1")
    np.testing.assert_allclose(line.points[-1].xyz, other.points[-1].xyz)


def test_tlem2_wrapping_surfaces() -> None:
    geometry = load_geometry("tlem2")
    assert set(geometry.wrapping_surfaces) == {"gluteus_maximus", "iliopsoas",
                                               "quadriceps_femoris", "gastrocnemius"}  # fmt: skip
    for surface in geometry.wrapping_surfaces.values():
        assert surface.shape == "cylinder" and 0.01 < surface.radius_m < 0.1
        assert np.linalg.norm(surface.axis) == pytest.approx(1.0)
        for unit in surface.units:
            assert all(surface.name in line.wrapping for line in geometry.lines_of_unit(unit))
    wrapped = {line.unit for line in geometry.lines if line.wrapping}
    assert wrapped == {u for s in geometry.wrapping_surfaces.values() for u in s.units}
    assert all(line.path_type == "WS" for line in geometry.lines if line.wrapping)


# --------------------------------------------------------------------------------------
# Frames and registration landmarks
# --------------------------------------------------------------------------------------

TLEM_REGISTRATION = {
    "pelvis": ("right_asis", "left_asis", "right_psis", "left_psis"),
    "femur": ("medial_epicondyle", "lateral_epicondyle", "greater_trochanter"),
    "tibia": (
        "medial_malleolus",
        "lateral_malleolus",
        "fibular_head",
        "tibial_tuberosity",
        "medial_condyle",
        "lateral_condyle",
    ),  # fmt: skip
    "foot": ("first_metatarsal_contact", "fifth_metatarsal_contact", "heel_contact"),
}


def test_tlem2_registration_landmarks_exist() -> None:
    geometry = load_geometry("tlem2")
    for segment, keys in TLEM_REGISTRATION.items():
        for key in keys:
            assert geometry.segments[segment].landmark(key).shape == (3,)
            assert geometry.segments[segment].landmark_sources[key]
    assert set(geometry.segments["pelvis"].joint_centres) == {"hip"}
    assert set(geometry.segments["femur"].joint_centres) == {"hip", "knee", "patellofemoral"}
    assert set(geometry.segments["tibia"].joint_centres) == {"knee", "talocrural"}
    assert set(geometry.segments["foot"].joint_centres) == {"subtalar"}
    with pytest.raises(ModelError, match="no landmark 'acromion'"):
        geometry.segments["femur"].landmark("acromion")


def test_tlem2_frame_conventions() -> None:
    seg = load_geometry("tlem2").segments
    pelvis, femur, tibia, foot = seg["pelvis"], seg["femur"], seg["tibia"], seg["foot"]
    np.testing.assert_allclose(pelvis.joint_centres["hip"], 0.0, atol=1e-9)
    assert pelvis.landmark("right_asis")[2] > pelvis.landmark("left_asis")[2]  # Z right
    assert pelvis.landmark("right_asis")[0] > pelvis.landmark("right_psis")[0]  # X anterior
    mid = (femur.landmark("medial_epicondyle") + femur.landmark("lateral_epicondyle")) / 2
    np.testing.assert_allclose(mid, 0.0, atol=1e-9)
    hip = femur.joint_centres["hip"]
    np.testing.assert_allclose(hip[[0, 2]], 0.0, atol=1e-9)
    assert 0.3 < hip[1] < 0.45  # Y proximal
    assert femur.landmark("lateral_epicondyle")[2] > 0  # Z lateral
    mid = (tibia.landmark("medial_malleolus") + tibia.landmark("lateral_malleolus")) / 2
    np.testing.assert_allclose(mid, 0.0, atol=1e-9)
    assert tibia.landmark("fibular_head")[2] > 0 and tibia.landmark("tibial_tuberosity")[0] > 0
    np.testing.assert_allclose(foot.joint_centres["subtalar"], 0.0, atol=1e-9)
    fifth = foot.landmark("fifth_metatarsal_contact")
    assert fifth[2] > foot.landmark("first_metatarsal_contact")[2]


def test_tlem2_reference_pose_chain() -> None:
    """Frames are parallel at the reference pose: the leg is hip to ankle ~0.72 m."""
    joints = load_geometry("tlem2").joints
    knee_in_pelvis = joints["hip"].reference_child_origin() + np.asarray(
        load_geometry("tlem2").segments["femur"].joint_centres["knee"]
    )
    ankle_in_pelvis = (
        joints["hip"].reference_child_origin()
        + joints["knee"].reference_child_origin()
        + load_geometry("tlem2").segments["tibia"].joint_centres["talocrural"]
    )
    assert -0.40 < knee_in_pelvis[1] < -0.32
    assert 0.65 < np.linalg.norm(ankle_in_pelvis) < 0.80
    for joint in joints.values():
        if joint.axis is not None:
            assert np.linalg.norm(joint.axis) == pytest.approx(1.0)


def test_delp_joint_centres_and_missing_landmarks() -> None:
    geometry = load_geometry("delp1990")
    seg = geometry.segments
    assert all(not s.landmarks for s in seg.values())  # none in the model file
    assert any("no bony landmarks" in note for note in geometry.notes)
    np.testing.assert_allclose(seg["pelvis"].joint_centres["hip"], [-0.0707, -0.0661, 0.0835])
    np.testing.assert_allclose(seg["pelvis"].joint_centres["hip_left"], [-0.0707, -0.0661, -0.0835])
    np.testing.assert_allclose(seg["femur_r"].joint_centres["hip"], 0.0)
    np.testing.assert_allclose(seg["tibia_r"].joint_centres["ankle"], [0.0, -0.43, 0.0])
    subtalar = seg["talus_r"].joint_centres["subtalar"]
    np.testing.assert_allclose(subtalar, [-0.04877, -0.04195, 0.00792])
    np.testing.assert_allclose(seg["calcn_r"].joint_centres["mtp"], [0.1788, -0.002, 0.00108])
    knee = seg["femur_r"].joint_centres["knee"]
    np.testing.assert_allclose(knee, geometry.joints["knee_r"].reference_child_origin(), atol=1e-7)
    assert knee[1] == pytest.approx(-0.396, abs=1e-3) and abs(knee[0]) < 0.006


def test_delp_knee_definition() -> None:
    geometry = load_geometry("delp1990")
    knee = geometry.joints["knee_r"]
    coordinate = geometry.coordinates["knee_angle_r"]
    assert coordinate.range == pytest.approx((-2.0943951, 0.17453293))
    assert coordinate.unit == "rad" and "flexion negative" in coordinate.description
    assert (knee.parent, knee.child, knee.coordinates) == ("femur_r", "tibia_r", ("knee_angle_r",))
    np.testing.assert_allclose(knee.axis, [0.0, 0.0, 1.0])
    tx, ty = (a.function for a in knee.transform if a.name in ("translation1", "translation2"))
    assert tx.kind == ty.kind == "spline" and tx.coordinate == "knee_angle_r"
    assert tx.spline is not None and ty.spline is not None
    np.testing.assert_allclose(tx(tx.spline.x), tx.spline.y, atol=1e-12)  # through the knots
    q = np.radians([-120.0, -90.0, -60.0, -30.0, 0.0, 10.0])
    translation = knee.translation({"knee_angle_r": q})
    assert translation.shape == (6, 3)
    np.testing.assert_allclose(translation[:, 2], 0.0)
    assert np.all((translation[:, 1] > -0.43) & (translation[:, 1] < -0.39))
    assert np.all(np.abs(translation[:, 0]) < 0.01)
    with pytest.raises(ModelError, match="knee_angle_r"):
        knee.translation({})


def test_delp_conditional_and_moving_points() -> None:
    geometry = load_geometry("delp1990")
    vas_med = geometry.line("vas_med")
    assert vas_med.coordinates == ("knee_angle_r",)
    first = vas_med.points[2]
    assert first.kind == "conditional" and first.active_range == pytest.approx((-2.61799, -1.21004))
    active = first.is_active({"knee_angle_r": np.array([0.0, -1.0, -1.3, -2.0])})
    np.testing.assert_array_equal(active, [False, False, True, True])
    assert vas_med.points[0].is_active().shape == ()
    insertion = geometry.line("rect_fem").points[-1]
    assert insertion.kind == "moving" and insertion.segment == "tibia_r" and insertion.xyz is None
    fx = insertion.functions[0]
    at_knots = insertion.location({"knee_angle_r": fx.spline.x})
    np.testing.assert_allclose(at_knots[:, 0], fx.spline.y, atol=1e-12)
    assert at_knots.shape == (fx.spline.x.size, 3)
    switched = {line.name for line in geometry.lines if line.coordinates}
    assert switched == {"semimem", "semiten", "grac", "iliacus", "psoas", "rect_fem", "vas_med",
                        "vas_int", "vas_lat", "med_gas", "lat_gas"}  # fmt: skip
    assert geometry.line("iliacus").coordinates == ("hip_flexion_r",)


# --------------------------------------------------------------------------------------
# Spline
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [4, 5, 7, 12])
def test_simm_spline_reproduces_a_cubic(n: int) -> None:
    rng = np.random.default_rng(n)
    x = np.sort(rng.uniform(-2.0, 2.0, n))
    coefficients = rng.normal(size=4)
    y = np.polyval(coefficients, x)
    spline = SimmSpline(x, y)
    q = np.linspace(x[0], x[-1], 201)
    np.testing.assert_allclose(spline(q), np.polyval(coefficients, q), atol=1e-9)
    slope = np.polyval(np.polyder(coefficients), q)
    np.testing.assert_allclose(spline.derivative(q), slope, atol=1e-8)


def test_simm_spline_small_and_outside() -> None:
    parabola = SimmSpline(np.array([0.0, 1.0, 3.0]), np.array([0.0, 1.0, 9.0]))
    np.testing.assert_allclose(parabola(np.array([0.5, 2.0])), [0.25, 4.0], atol=1e-12)
    line = SimmSpline(np.array([0.0, 2.0]), np.array([1.0, 5.0]))
    np.testing.assert_allclose(line(np.array([-1.0, 1.0, 3.0])), [-1.0, 3.0, 7.0])
    cubic = SimmSpline(np.arange(5.0), np.arange(5.0) ** 3)
    end_slope = cubic.derivative(4.0)
    assert cubic(5.0) == pytest.approx(64.0 + end_slope)  # linear beyond the last knot
    assert cubic.derivative(np.array([-3.0]))[0] == pytest.approx(cubic.derivative(0.0))
    with pytest.raises(ModelError, match="strictly increasing"):
        SimmSpline(np.array([0.0, 0.0, 1.0]), np.zeros(3))


# --------------------------------------------------------------------------------------
# The committed files are what the converters produce
# --------------------------------------------------------------------------------------


def test_tlem2_converter_reproduces_the_packaged_file(tlem2_dir: Path) -> None:
    pytest.importorskip("openpyxl")
    text = _tool("convert_tlem2").convert(tlem2_dir)
    assert text == (GEOMETRY_DIR / "tlem2.json").read_text(encoding="utf-8")


def test_delp_converter_reproduces_the_packaged_file(delp_osim: Path) -> None:
    text = _tool("convert_delp1990").convert(delp_osim)
    assert text == (GEOMETRY_DIR / "delp1990.json").read_text(encoding="utf-8")
