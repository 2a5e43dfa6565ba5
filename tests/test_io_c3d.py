"""Tests of the C3D reader: the Schreiber & Moissenet (2019) trial and synthetic files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from data_builders import PlateSpec, plate_channels, plate_frame, walking_markers, write_c3d
from scipy.spatial import ConvexHull

from musclecontrib.constants import STANDARD_GRAVITY_M_S2
from musclecontrib.errors import (
    MissingSubjectDataError,
    TrialReadError,
    UnitsError,
    UnknownPlateTypeError,
)
from musclecontrib.io import read_trial
from musclecontrib.io.c3d import _finish_plate, _RawPlate, _to_marker_rate, read_c3d

PROTOCOL_MARKERS = ("IAS", "IPS", "FTC", "FLE", "FME", "FAX", "TTC", "FAL", "TAM", "FCC", "FM1", "FM2", "FM5")
FOOT_MARKERS = ("FCC", "FM1", "FM2", "FM5")
SCHREIBER_MASS_KG = 67.0


@pytest.fixture(scope="module")
def walk(schreiber_walk: Path):
    return read_c3d(schreiber_walk)


# --------------------------------------------------------------------------------------
# The real walking trial
# --------------------------------------------------------------------------------------


def test_walk_markers_in_metres_with_protocol_labels(walk) -> None:
    assert walk.markers_m.shape == (387, 52, 3)
    assert walk.point_rate_hz == 100.0 and walk.first_frame == 1
    for side in ("R", "L"):
        assert not walk.missing_markers([f"{side}_{m}" for m in PROTOCOL_MARKERS])
    np.testing.assert_array_equal(walk.vertical, [0.0, 0.0, 1.0])
    asis_height = np.nanmean(walk.marker("R_IAS")[:, 2])
    assert 0.8 < asis_height < 1.1  # metres, not millimetres
    inter_asis = np.nanmedian(np.linalg.norm(walk.marker("R_IAS") - walk.marker("L_IAS"), axis=1))
    assert 0.18 < inter_asis < 0.32


def _stance_foot(trial, plate) -> str:
    """Side whose foot markers are nearest the plate's CoP during its stance."""
    loaded = plate.loaded(trial.vertical)
    distances = {}
    for side in ("R", "L"):
        centroid = np.nanmean(np.stack([trial.marker(f"{side}_{m}") for m in FOOT_MARKERS], axis=1), axis=1)
        distances[side] = np.nanmean(np.linalg.norm((centroid - plate.cop_m)[loaded, :2], axis=1))
    return min(distances, key=distances.get)


def _distance_outside_footprint(trial, plate, side: str) -> np.ndarray:
    """Signed horizontal distance of the CoP outside the foot-marker hull, per loaded frame."""
    foot = np.stack([trial.marker(f"{side}_{m}") for m in FOOT_MARKERS], axis=1)[..., :2]
    frames = np.flatnonzero(plate.loaded(trial.vertical))
    out = np.empty(frames.size)
    for k, frame in enumerate(frames):
        hull = ConvexHull(foot[frame])
        out[k] = np.max(hull.equations[:, :2] @ plate.cop_m[frame, :2] + hull.equations[:, 2])
    return out


def test_walk_cop_lies_inside_stance_foot_footprint(walk) -> None:
    """Right foot on plate1, left foot on plate2; CoP within the footprint + 3 cm.

    Near push-off the CoP moves under the toes, beyond the metatarsal-head markers:
    the 3 cm margin holds while the vertical force exceeds 10 % BW (on the last frame
    of plate 2, 52 N, it is 3.01 cm out), 4 cm over the whole stance.
    """
    sides = [_stance_foot(walk, plate) for plate in walk.plates]
    assert sides == ["R", "L"]
    body_weight = SCHREIBER_MASS_KG * STANDARD_GRAVITY_M_S2
    for plate, side in zip(walk.plates, sides, strict=True):
        outside = _distance_outside_footprint(walk, plate, side)
        fz = (plate.force_n @ walk.vertical)[plate.loaded(walk.vertical)]
        assert outside.size > 100
        assert np.all(outside[fz > 0.10 * body_weight] < 0.03)
        assert np.all(outside < 0.04)
        other = "L" if side == "R" else "R"
        assert np.median(_distance_outside_footprint(walk, plate, other)) > 0.1


def test_walk_peak_vertical_grf_near_body_weight(walk) -> None:
    body_weight = SCHREIBER_MASS_KG * STANDARD_GRAVITY_M_S2
    assert len(walk.plates) == 2
    for plate in walk.plates:
        peak = np.max(plate.force_n @ walk.vertical) / body_weight
        assert 0.95 < peak < 1.25
        assert plate.force_n.shape == (387, 3)
        assert plate.threshold_n == 20.0


def test_walk_cop_and_free_moment_conventions(walk, schreiber_walk: Path) -> None:
    """CoP on the plate surface (z = -2 mm), free moment along the vertical, and the
    marker-rate CoP agrees with ezc3d's analog-rate CoP at the synchronous samples."""
    import ezc3d

    c3d = ezc3d.c3d(str(schreiber_walk), extract_forceplat_data=True)
    for plate, raw in zip(walk.plates, c3d["data"]["platform"], strict=True):
        loaded = plate.loaded(walk.vertical)
        np.testing.assert_allclose(plate.cop_m[loaded, 2], -0.002, atol=1e-9)
        assert np.all(np.isnan(plate.cop_m[~loaded])) and np.all(np.isnan(plate.free_moment_nm[~loaded]))
        np.testing.assert_allclose(plate.free_moment_nm[loaded, :2], 0.0, atol=1e-12)
        assert 0.5 < np.nanmax(np.abs(plate.free_moment_nm[:, 2])) < 5.0  # N·m, not N·mm
        np.testing.assert_allclose(plate.corners_m, raw["corners"].T / 1000.0)
        # mid-stance frames: the averaged wrench's CoP matches ezc3d's sample CoP
        frames = np.flatnonzero(loaded)[20:-20]
        ezc3d_cop = raw["center_of_pressure"][:, frames * 15].T / 1000.0
        assert np.max(np.linalg.norm(plate.cop_m[frames] - ezc3d_cop, axis=1)) < 0.005
        ezc3d_force = raw["force"][:, frames * 15].T
        assert np.max(np.abs(plate.force_n[frames] - ezc3d_force)) < 15.0


def test_cop_formula_reproduces_ezc3d_at_the_analog_rate(schreiber_walk: Path) -> None:
    """ezc3d's 'moment' is about the mean of the corners: with it, p = c + (v × M)/(v · F)
    and the free moment give ezc3d's center_of_pressure and Tz sample by sample."""
    import ezc3d

    c3d = ezc3d.c3d(str(schreiber_walk), extract_forceplat_data=True)
    vertical = np.array([0.0, 0.0, 1.0])
    for raw in c3d["data"]["platform"]:
        corners = raw["corners"].T / 1000.0
        plate = _finish_plate(
            _RawPlate("p", raw["force"].T, raw["moment"].T / 1000.0, corners.mean(axis=0), corners, vertical),
            vertical,
            20.0,
        )
        loaded = plate.loaded(vertical)
        np.testing.assert_allclose(plate.cop_m[loaded], raw["center_of_pressure"].T[loaded] / 1000.0, atol=1e-12)
        np.testing.assert_allclose(plate.free_moment_nm[loaded], raw["Tz"].T[loaded] / 1000.0, atol=1e-12)


def test_walk_events_give_one_full_right_cycle(walk) -> None:
    strikes = walk.events_of("right", "foot_strike")
    offs = walk.events_of("right", "foot_off")
    assert strikes.size == 2
    between = offs[(offs > strikes[0]) & (offs < strikes[1])]
    assert between.size == 1
    np.testing.assert_allclose(strikes, [1.33, 3.81], atol=1e-4)
    assert all(0.0 <= e.time_s <= walk.times_s[-1] for e in walk.events)
    assert [e.time_s for e in walk.events] == sorted(e.time_s for e in walk.events)


def test_walk_plate_contacts_match_foot_strike_events(walk) -> None:
    """First loaded frame of each plate within 2 frames of the stance foot's strike.

    With first frame 1 the event times need no offset (t = (frame - 1) / rate): the
    plates load 2 frames after the right (1.33 s) and left (0.05 s) strikes; reading
    the times as t = frame / rate would put them 3 frames apart.
    """
    sides = {"R": "right", "L": "left"}
    for plate in walk.plates:
        side = sides[_stance_foot(walk, plate)]
        onset = int(np.argmax(plate.loaded(walk.vertical)))
        strikes = np.round(walk.events_of(side, "foot_strike") * walk.point_rate_hz)  # float32 times
        assert np.min(np.abs(strikes - onset)) <= 2


def test_walk_subject_metadata(walk) -> None:
    subject = walk.subject
    assert subject.mass_kg == pytest.approx(67.0)
    assert subject.height_m == pytest.approx(1.655, abs=1e-6)
    assert subject.sex == "male"
    assert subject.age_years == pytest.approx(30.0)
    assert subject.leg_length_m["right"] == pytest.approx(0.7312, abs=1e-4)
    assert subject.leg_length_m["left"] == pytest.approx(0.7349, abs=1e-4)
    assert subject.require_mass() == pytest.approx(67.0)


def test_walk_emg_channels(walk) -> None:
    assert len(walk.emg_labels) == 8
    assert all(label.startswith("R_") for label in walk.emg_labels)
    assert "R_tibialis_anterior" in walk.emg_labels and "R_gluteus_medius" in walk.emg_labels
    assert walk.analog_rate_hz == 1500.0
    assert walk.emg_v.shape == (387 * 15, 8)
    assert 0 < np.max(np.abs(walk.emg_v)) < 0.01  # volts


def test_walk_selected_emg_channels_and_missing_channel(schreiber_walk: Path) -> None:
    trial = read_c3d(schreiber_walk, emg_channels=["R_soleus", "R_tibialis_anterior"])
    assert trial.emg_labels == ("R_soleus", "R_tibialis_anterior")
    with pytest.raises(TrialReadError, match=r"2014001_C1_01\.c3d.*'R_biceps'"):
        read_c3d(schreiber_walk, emg_channels=["R_biceps"])
    with pytest.raises(TrialReadError, match="force-platform channel"):
        read_c3d(schreiber_walk, emg_channels=["Fz1"])


def test_static_trial(schreiber_static: Path) -> None:
    trial = read_trial(schreiber_static)
    assert trial.markers_m.shape == (1, 52, 3)
    assert trial.plates == () and trial.events == () and trial.emg_v is None
    np.testing.assert_array_equal(trial.vertical, [0.0, 0.0, 1.0])  # from the markers
    assert trial.subject.mass_kg is None
    with pytest.raises(MissingSubjectDataError, match="2014001_ST"):
        trial.subject.require_mass(trial.source)
    assert read_c3d(schreiber_static, mass_kg=67.0, sex="male").subject.mass_kg == 67.0


# --------------------------------------------------------------------------------------
# Bad files
# --------------------------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TrialReadError, match="nowhere.c3d.*not found"):
        read_c3d(tmp_path / "nowhere.c3d")


def test_not_a_c3d_file(tmp_path: Path) -> None:
    path = tmp_path / "notes.c3d"
    path.write_text("this is not a C3D file\n" * 40)
    with pytest.raises(TrialReadError, match="notes.c3d: not a C3D file"):
        read_c3d(path)


@pytest.mark.parametrize("size", [0, 100, 511, 600, 3000, 5120, 400_000, -1])
def test_truncated_file(schreiber_walk: Path, tmp_path: Path, size: int) -> None:
    """Truncation anywhere gives TrialReadError (ezc3d alone returns fewer frames)."""
    data = schreiber_walk.read_bytes()
    path = tmp_path / "cut.c3d"
    path.write_bytes(data[:size])
    with pytest.raises(TrialReadError, match=r"cut\.c3d"):
        read_c3d(path)


_FLIP_SCRIPT = """
import json, sys
from pathlib import Path
from musclecontrib.io.c3d import read_c3d
from musclecontrib.errors import TrialReadError
results = {}
for name in sys.argv[1:]:
    try:
        read_c3d(name)
        results[name] = "read"
    except TrialReadError as exc:
        results[name] = "TrialReadError: " + str(exc)
    except Exception as exc:
        results[name] = type(exc).__name__ + ": " + str(exc)
print(json.dumps(results))
"""


#: Byte changes of 2014001_C1_01.c3d: (position, original, new, what it breaks). Each
#: one crashes (SIGSEGV) or hangs ezc3d 1.7.2 when the file is given to it directly.
_CRASHING_CHANGES = [
    (1, 0x50, 0xAF, "header key"),
    (539, 0, 255, "dimension count of COPYRIGHT:USED (segfault)"),
    (543, 6, 249, "name length of COPYRIGHT:LABELS (endless loop)"),
    (603, 1, 254, "group id of COPYRIGHT:VALUES (segfault)"),
    (1542, 1, 0, "FORCE_PLATFORM:USED left without a value (segfault)"),
    (2386, 5, 150, "ANALOG:LABELS read as a group with a 255-character description (segfault)"),
    (4213, ord("E"), ord("R"), "ANALOG:SCALE renamed, so missing (segfault)"),
]


def test_byte_flipped_files(schreiber_walk: Path, tmp_path: Path) -> None:
    """Changes that crash or hang ezc3d never reach ezc3d in-process: each is refused
    (a clean TrialReadError naming the file) or read in isolation (a child process,
    then the pure-Python c3d package), never a crash of the reading process.

    Run in a subprocess so that a regression shows as a failed test, not as a dead
    test session.
    """
    data = schreiber_walk.read_bytes()
    paths = []
    for position, original, new, _ in _CRASHING_CHANGES:
        assert data[position] == original
        flipped = bytearray(data)
        flipped[position] = new
        path = tmp_path / f"flip{position}.c3d"
        path.write_bytes(bytes(flipped))
        paths.append(str(path))
    run = subprocess.run([sys.executable, "-c", _FLIP_SCRIPT, *paths], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr[-2000:]
    results = json.loads(run.stdout)
    for path, change in zip(paths, _CRASHING_CHANGES, strict=True):
        assert results[path] == "read" or results[path].startswith("TrialReadError: "), (change, results[path])
        if results[path] != "read":
            assert Path(path).name in results[path]


def test_flip_inside_a_value_is_read(schreiber_walk: Path, tmp_path: Path) -> None:
    """A flip inside a stored value cannot be detected (C3D has no checksum)."""
    data = bytearray(schreiber_walk.read_bytes())
    data[700] ^= 0x01  # a character of the COPYRIGHT text
    path = tmp_path / "text_flip.c3d"
    path.write_bytes(bytes(data))
    assert read_c3d(path).markers_m.shape == (387, 52, 3)


# --------------------------------------------------------------------------------------
# Synthetic files
# --------------------------------------------------------------------------------------

N_FRAMES, RATIO = 12, 10


def _standing_wrench(n_samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A time-varying ground reaction (N), CoP (mm, on the plate) and free moment (N·mm)."""
    t = np.linspace(0.0, 1.0, n_samples)
    force = np.column_stack([40 * np.sin(3 * t), -25 + 10 * t, 650 + 80 * np.cos(2 * t)])
    cop = np.column_stack([150 + 200 * t, 120 + 60 * t**2, np.zeros_like(t)])
    free = 3000 * np.sin(5 * t)
    return force, cop, free


def _expected_at_frames(values: np.ndarray) -> np.ndarray:
    return _to_marker_rate(values, RATIO, N_FRAMES)


@pytest.mark.parametrize("plate_type", [2, 3, 4])
def test_plate_types_give_expected_force_cop_and_free_moment(tmp_path: Path, plate_type: int) -> None:
    force, cop_mm, free_nmm = _standing_wrench(N_FRAMES * RATIO)
    cal = None
    if plate_type == 4:  # a non-identity, non-symmetric calibration matrix
        rng = np.random.default_rng(4)
        cal = np.diag([500.0, 500.0, 1000.0, 4e5, 4e5, 2e5]) + rng.normal(0, 20, (6, 6))
    origin = np.array([180.0, 120.0, -45.0]) if plate_type == 3 else np.array([1.5, -2.0, -38.0])
    channels = plate_channels(plate_type, force, cop_mm, free_nmm, origin=origin, cal_matrix=cal)
    labels, markers = walking_markers(N_FRAMES)
    path = write_c3d(
        tmp_path / f"type{plate_type}.c3d",
        markers=markers,
        labels=labels,
        analog_ratio=RATIO,
        plates=[PlateSpec(plate_type, channels, origin=origin, cal_matrix=cal)],
    )
    trial = read_c3d(path)
    plate = trial.plates[0]
    np.testing.assert_array_equal(trial.vertical, [0.0, 0.0, 1.0])
    # the moment is linear in force and CoP: compare at the plate centre, then the CoP
    expected_force = _expected_at_frames(force)
    np.testing.assert_allclose(plate.force_n, expected_force, rtol=1e-5, atol=1e-3)
    centre = np.mean(np.asarray(PlateSpec(plate_type, channels).corners), axis=0) / 1000.0
    moment_c = np.cross(cop_mm / 1000.0 - centre, force) + np.outer(free_nmm / 1000.0, [0, 0, 1])
    expected_moment = _expected_at_frames(moment_c)
    got_moment = np.cross(plate.cop_m - centre, plate.force_n) + plate.free_moment_nm
    np.testing.assert_allclose(got_moment, expected_moment, rtol=1e-4, atol=2e-3)
    assert np.all(plate.loaded(trial.vertical))
    np.testing.assert_allclose(plate.cop_m[:, 2], 0.0, atol=1e-9)
    # the CoP of a slowly varying wrench stays close to the per-sample CoP
    np.testing.assert_allclose(plate.cop_m[3:-3, :2], cop_mm[::RATIO][3:-3, :2] / 1000.0, atol=2e-3)


def test_type4_calibration_matrix_applied_as_c_times_v(tmp_path: Path) -> None:
    """W = C·V (C3D manual): with C doubling Fz and adding 0.5·V2 to Fx."""
    cal = np.eye(6)
    cal[2, 2] = 2.0
    cal[0, 1] = 0.5
    volts = np.tile([10.0, 4.0, -300.0, -20_000.0, 30_000.0, 500.0], (N_FRAMES * RATIO, 1))
    labels, markers = walking_markers(N_FRAMES)
    path = write_c3d(
        tmp_path / "cal.c3d",
        markers=markers,
        labels=labels,
        analog_ratio=RATIO,
        plates=[PlateSpec(4, volts, origin=np.zeros(3), cal_matrix=cal)],
    )
    plate = read_c3d(path).plates[0]
    rot = plate_frame(PlateSpec(4, volts).corners)
    wrench = cal @ volts[0]  # Fx = 10 + 0.5*4 = 12, Fz = -600 (plate z down)
    np.testing.assert_allclose(plate.force_n[0], rot @ wrench[:3], rtol=1e-6)
    assert plate.force_n[0, 2] == pytest.approx(600.0)
    moment_c = rot @ wrench[3:] / 1000.0
    centre = np.mean(PlateSpec(4, volts).corners, axis=0) / 1000.0
    fz = plate.force_n[0, 2]
    expected_cop = centre + np.array([-moment_c[1], moment_c[0], 0.0]) / fz
    np.testing.assert_allclose(plate.cop_m[0], expected_cop, atol=1e-7)


def test_type3_equal_sensor_loads_put_the_cop_at_the_centre(tmp_path: Path) -> None:
    channels = np.tile([0.0, 0.0, 0.0, 0.0, 150.0, 150.0, 150.0, 150.0], (N_FRAMES * RATIO, 1))
    labels, markers = walking_markers(N_FRAMES)
    spec = PlateSpec(3, -channels, origin=np.array([200.0, 150.0, -40.0]))
    path = write_c3d(tmp_path / "k.c3d", markers=markers, labels=labels, analog_ratio=RATIO, plates=[spec])
    plate = read_c3d(path).plates[0]
    np.testing.assert_allclose(plate.force_n[0], [0.0, 0.0, 600.0], atol=1e-6)
    np.testing.assert_allclose(plate.cop_m[0], np.mean(spec.corners, axis=0) / 1000.0, atol=1e-9)
    np.testing.assert_allclose(plate.free_moment_nm[0], 0.0, atol=1e-9)


def _plate_trial(tmp_path: Path, name: str, *, units: str = "mm", **kwargs) -> Path:
    scale = 1000.0 if units == "mm" else 1.0
    force, cop_mm, free_nmm = _standing_wrench(N_FRAMES * RATIO)
    corners = PlateSpec(2, np.zeros((1, 6))).corners * scale / 1000.0
    origin = np.array([0.0, 0.0, -40.0]) * scale / 1000.0
    channels = plate_channels(
        2, force, cop_mm * scale / 1000.0, free_nmm * scale / 1000.0, corners=corners, origin=origin
    )
    labels, markers = walking_markers(N_FRAMES, units_per_m=scale)
    return write_c3d(
        tmp_path / name,
        markers=markers,
        labels=labels,
        units=units,
        analog_ratio=RATIO,
        plates=[PlateSpec(2, channels, corners=corners, origin=origin)],
        **kwargs,
    )


def test_mm_and_m_files_give_the_same_metres(tmp_path: Path) -> None:
    in_mm = read_c3d(_plate_trial(tmp_path, "mm.c3d", units="mm"))
    in_m = read_c3d(_plate_trial(tmp_path, "m.c3d", units="m"))
    np.testing.assert_allclose(in_mm.markers_m, in_m.markers_m, rtol=1e-6)
    assert 0.9 < np.mean(in_mm.marker("R_IAS")[:, 2]) < 1.0
    for a, b in zip(in_mm.plates, in_m.plates, strict=True):
        np.testing.assert_allclose(a.force_n, b.force_n, rtol=1e-5)
        np.testing.assert_allclose(a.cop_m, b.cop_m, atol=1e-6)
        np.testing.assert_allclose(a.free_moment_nm, b.free_moment_nm, atol=1e-4)
        np.testing.assert_allclose(a.corners_m, b.corners_m, atol=1e-9)


def test_unknown_point_units(tmp_path: Path) -> None:
    labels, markers = walking_markers(N_FRAMES)
    path = write_c3d(tmp_path / "inches.c3d", markers=markers / 25.4, labels=labels, units="in")
    with pytest.raises(UnitsError, match=r"inches\.c3d.*'in'"):
        read_c3d(path)
    path = write_c3d(tmp_path / "nounit.c3d", markers=markers, labels=labels, units=None)
    trial = read_c3d(path)  # no POINT:UNITS: read as mm, and said
    np.testing.assert_allclose(trial.markers_m, markers / 1000.0, rtol=1e-6)
    assert any("POINT:UNITS" in note and "mm" in note for note in trial.notes)


def test_plate_channel_units_must_agree(tmp_path: Path) -> None:
    force, cop_mm, free_nmm = _standing_wrench(N_FRAMES * RATIO)
    channels = plate_channels(2, force, cop_mm, free_nmm)
    labels, markers = walking_markers(N_FRAMES)
    spec = PlateSpec(2, channels, channel_units=("N", "N", "N", "Nm", "Nm", "Nm"))
    path = write_c3d(tmp_path / "units.c3d", markers=markers, labels=labels, analog_ratio=RATIO, plates=[spec])
    with pytest.raises(UnitsError, match=r"units\.c3d: force platform 1: analog channel 4 is in 'Nm'"):
        read_c3d(path)


@pytest.mark.parametrize("plate_type", [5, 7])
def test_unknown_plate_type(tmp_path: Path, plate_type: int) -> None:
    force, cop_mm, free_nmm = _standing_wrench(N_FRAMES * RATIO)
    good = PlateSpec(2, plate_channels(2, force, cop_mm, free_nmm))
    odd = PlateSpec(plate_type, np.zeros((N_FRAMES * RATIO, 6)))
    labels, markers = walking_markers(N_FRAMES)
    path = write_c3d(tmp_path / "odd.c3d", markers=markers, labels=labels, analog_ratio=RATIO, plates=[good, odd])
    with pytest.raises(UnknownPlateTypeError, match=rf"odd\.c3d: force platform 2 has TYPE {plate_type}"):
        read_c3d(path)


def test_missing_subject_mass_is_none(tmp_path: Path) -> None:
    path = _plate_trial(tmp_path, "anon.c3d", subject={"height": (1.72, "m")})
    trial = read_c3d(path)
    assert trial.subject.mass_kg is None and trial.subject.height_m == pytest.approx(1.72)
    with pytest.raises(MissingSubjectDataError, match=r"anon\.c3d"):
        trial.subject.require_mass(trial.source)
    assert read_c3d(path, mass_kg=71.5).subject.require_mass() == 71.5


def test_subject_in_vicon_processing_group(tmp_path: Path) -> None:
    groups = {"PROCESSING": {"Bodymass": 72.5, "Height": 1780.0, "LeftLegLength": 905.0, "RightLegLength": 910.0}}
    trial = read_c3d(_plate_trial(tmp_path, "vicon.c3d", groups=groups))
    assert trial.subject.mass_kg == pytest.approx(72.5)
    assert trial.subject.height_m == pytest.approx(1.78)
    assert trial.subject.leg_length_m == pytest.approx({"left": 0.905, "right": 0.910})
    overridden = read_c3d(
        _plate_trial(tmp_path, "vicon2.c3d", groups=groups), height_m=1.8, sex="female", leg_length_m=0.9
    )
    assert overridden.subject.height_m == 1.8 and overridden.subject.sex == "female"
    assert overridden.subject.leg_length_m == {"right": 0.9, "left": 0.9}


def test_subject_table_units_converted(tmp_path: Path) -> None:
    subject = {"weight": (64000.0, "g"), "height": (168.0, "cm"), "gender": (0.0, ""), "R_legLength": (860.0, "mm")}
    trial = read_c3d(_plate_trial(tmp_path, "table.c3d", subject=subject))
    assert trial.subject.mass_kg == pytest.approx(64.0)
    assert trial.subject.height_m == pytest.approx(1.68)
    assert trial.subject.sex == "female"
    assert trial.subject.leg_length_m == pytest.approx({"right": 0.86})


def test_events_are_relative_to_the_first_stored_frame(tmp_path: Path) -> None:
    """Header first frame 21 at 100 Hz: an event at 0.35 s (capture frame 36) is 0.15 s
    after the first stored frame; unknown labels and contexts are skipped."""
    events = [
        ("Right", "Foot Strike", 0.35),
        ("Left", "Foot Off", 0.27),
        ("Left", "Foot_Strike2", 0.31),
        ("General", "Foot Strike", 0.30),
        ("Right", "Max knee flexion", 0.29),
    ]
    trial = read_c3d(_plate_trial(tmp_path, "events.c3d", events=events, first_frame=21))
    assert trial.first_frame == 21
    got = [(e.side, e.kind, round(e.time_s, 6)) for e in trial.events]
    assert got == [("left", "foot_off", 0.07), ("left", "foot_strike", 0.11), ("right", "foot_strike", 0.15)]


def test_trial_actual_start_field_takes_precedence(tmp_path: Path) -> None:
    groups = {"TRIAL": {"ACTUAL_START_FIELD": np.array([4465, 1]), "ACTUAL_END_FIELD": np.array([4476, 1])}}
    trial = read_c3d(_plate_trial(tmp_path, "long.c3d", events=[("Right", "Foot Off", 700.0)], groups=groups))
    assert trial.first_frame == 65536 + 4465
    assert trial.events[0].time_s == pytest.approx(700.0 - (70001 - 1) / 100.0)


def test_emg_channel_units_and_selection(tmp_path: Path) -> None:
    n = N_FRAMES * RATIO
    emg = np.column_stack([np.full(n, 2.0), np.full(n, 300.0), np.full(n, 1.5)])
    path = _plate_trial(
        tmp_path,
        "emg.c3d",
        analog=emg,
        analog_labels=["R_TA", "R_SOL", "Knee_angle"],
        analog_units=["mV", "uV", "deg"],
    )
    trial = read_c3d(path)
    assert trial.emg_labels == ("R_TA", "R_SOL")
    np.testing.assert_allclose(trial.emg_v[0], [2e-3, 3e-4])
    assert trial.analog_rate_hz == 100.0 * RATIO and trial.emg_v.shape == (n, 2)
    assert read_c3d(path, emg_channels=["R_SOL"]).emg_labels == ("R_SOL",)
    with pytest.raises(UnitsError, match="Knee_angle"):
        read_c3d(path, emg_channels=["Knee_angle"])
    with pytest.raises(TrialReadError, match=r"emg\.c3d: EMG channel 'R_VM' is not in the file"):
        read_c3d(path, emg_channels=["R_VM"])


def test_missing_marker_samples_are_nan(tmp_path: Path) -> None:
    labels, markers = walking_markers(N_FRAMES)
    markers[3, 0] = np.nan  # written with residual -1
    markers[5, 1] = 0.0  # the legacy "missing" value
    trial = read_c3d(write_c3d(tmp_path / "gaps.c3d", markers=markers, labels=labels))
    assert np.all(np.isnan(trial.markers_m[3, 0])) and np.all(np.isnan(trial.markers_m[5, 1]))
    assert np.isfinite(trial.markers_m).sum() == trial.markers_m.size - 6


def test_vertical_from_markers_in_a_y_up_lab(tmp_path: Path) -> None:
    labels, markers = walking_markers(N_FRAMES)
    y_up = markers[..., [0, 2, 1]] * np.array([1.0, 1.0, -1.0])  # lab Y up, right-handed
    trial = read_c3d(write_c3d(tmp_path / "yup.c3d", markers=y_up, labels=labels))
    np.testing.assert_array_equal(trial.vertical, [0.0, 1.0, 0.0])
    forced = read_c3d(tmp_path / "yup.c3d", vertical=[0, 2.0, 0])
    np.testing.assert_array_equal(forced.vertical, [0.0, 1.0, 0.0])


def test_plate_storing_the_force_on_the_plate(tmp_path: Path) -> None:
    """A plate giving the action on the plate: refused unless the vertical is given,
    then negated into the ground reaction."""
    force, cop_mm, free_nmm = _standing_wrench(N_FRAMES * RATIO)
    channels = -plate_channels(2, force, cop_mm, free_nmm)
    labels, markers = walking_markers(N_FRAMES)
    spec = PlateSpec(2, channels)
    path = write_c3d(tmp_path / "action.c3d", markers=markers, labels=labels, analog_ratio=RATIO, plates=[spec])
    with pytest.raises(TrialReadError, match=r"action\.c3d.*read_c3d\(path, vertical=\.\.\.\)"):
        read_c3d(path)
    # inspect reads it, with the markers' vertical and the ambiguity noted
    inspected = read_c3d(path, require_vertical=False)
    np.testing.assert_array_equal(inspected.vertical, [0.0, 0.0, 1.0])
    assert any("lab vertical ambiguous" in note for note in inspected.notes)
    np.testing.assert_allclose(inspected.plates[0].force_n, _expected_at_frames(force), rtol=1e-5, atol=1e-3)
    trial = read_c3d(path, vertical=[0, 0, 1])
    np.testing.assert_allclose(trial.plates[0].force_n, _expected_at_frames(force), rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(trial.plates[0].cop_m[3:-3, :2], cop_mm[::RATIO][3:-3, :2] / 1000.0, atol=2e-3)


def test_threshold_blanks_cop_and_free_moment(tmp_path: Path) -> None:
    force, cop_mm, free_nmm = _standing_wrench(N_FRAMES * RATIO)
    force[: 5 * RATIO] *= 0.01  # about 7 N during the first frames
    path = write_c3d(
        tmp_path / "light.c3d",
        markers=walking_markers(N_FRAMES)[1],
        labels=walking_markers(N_FRAMES)[0],
        analog_ratio=RATIO,
        plates=[PlateSpec(2, plate_channels(2, force, cop_mm, free_nmm))],
    )
    plate = read_c3d(path, force_threshold_n=20.0).plates[0]
    assert np.all(np.isnan(plate.cop_m[:4])) and np.all(np.isnan(plate.free_moment_nm[:4]))
    assert np.all(np.isfinite(plate.cop_m[6:])) and np.all(np.isfinite(plate.force_n))


def test_centred_average_to_marker_rate() -> None:
    ramp = np.arange(60, dtype=float)[:, None] * np.array([[1.0, -2.0]])
    for ratio in (5, 6):
        frames = 60 // ratio
        got = _to_marker_rate(ramp, ratio, frames)
        # centred on the sample that coincides with each frame (exact for a ramp)
        np.testing.assert_allclose(got[1:-1], ramp[::ratio][1:-1])
        assert got[0, 0] > 0  # truncated window at the start
    constant = np.full((40, 3), 7.0)
    np.testing.assert_allclose(_to_marker_rate(constant, 4, 10), 7.0)


def test_subject_table_shifted_by_one_is_not_used(tmp_path: Path) -> None:
    """Values shifted against their labels (31 kg next to a 67 m height): none is used."""
    subject = {"age": (1.0, "years"), "weight": (31.0, "kg"), "height": (67.0, "m")}
    trial = read_c3d(_plate_trial(tmp_path, "shifted.c3d", subject=subject))
    assert trial.subject.mass_kg is None and trial.subject.height_m is None
    assert "SUBJECT:VALUES (height)" in trial.subject.implausible["height_m"]
    assert "SUBJECT:VALUES" in trial.subject.implausible["mass_kg"]
    assert any("67" in note and "height" in note for note in trial.notes)
    with pytest.raises(MissingSubjectDataError, match=r"shifted\.c3d: body mass is not used: SUBJECT:VALUES"):
        trial.subject.require_mass(trial.source)
    assert read_c3d(trial.source, mass_kg=70.0).subject.require_mass() == 70.0


def test_cli_warns_of_a_value_set_aside(tmp_path: Path) -> None:
    """An implausible height is named on stderr by the commands that read the trial
    (the set-aside mass is named by the error of the step that needs it)."""
    from click.testing import CliRunner

    from musclecontrib.cli import app

    path = _plate_trial(tmp_path, "tall.c3d", subject={"weight": (70.0, "kg"), "height": (67.0, "m")})
    assert read_c3d(path).subject.mass_kg is None  # the table is distrusted as a whole
    result = CliRunner().invoke(app, ["kinematics", str(path), "--mass", "70"])
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 1, result.stderr
    assert "tall.c3d" in warnings[0] and "SUBJECT:VALUES (height)" in warnings[0] and "not used" in warnings[0]
    assert "= 67 gives 67 m" in warnings[0]  # the stored value as written, not a numpy repr
    result = CliRunner().invoke(app, ["analyse", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2  # whatever step fails first (the mass: see the test above)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 2 and "warning" in lines[0] and lines[1].startswith("musclecontrib: error: "), lines


def test_processing_values_as_text_and_widths(tmp_path: Path) -> None:
    groups = {
        "PROCESSING": {
            "Bodymass": "0",
            "Height": "1650",
            "RLegLength": 880.0,
            "LLegLength": "875",
            "RKneeWidth": 104.0,
            "LKneeWidth": 106.0,
            "RAnkleWidth": "71",
            "LAnkleWidth": 70.0,
        }
    }
    trial = read_c3d(_plate_trial(tmp_path, "text.c3d", groups=groups))
    s = trial.subject
    assert s.mass_kg is None and "PROCESSING:Bodymass" in s.implausible["mass_kg"]
    assert s.height_m == pytest.approx(1.65)
    assert s.leg_length_m == pytest.approx({"right": 0.88, "left": 0.875})
    assert s.knee_width_m == pytest.approx({"right": 0.104, "left": 0.106})
    assert s.ankle_width_m == pytest.approx({"right": 0.071, "left": 0.070})


@pytest.mark.parametrize(
    ("height", "expected_m", "unit"), [(1.65, 1.65, "m"), (165.0, 1.65, "cm"), (1650.0, 1.65, None)]
)
def test_processing_height_is_read_in_its_plausible_unit_with_a_note(
    tmp_path: Path, height: float, expected_m: float, unit: str | None
) -> None:
    """PROCESSING lengths are mm by convention, not by statement: ``Height = 1.65`` is
    1.65 m (0.00165 m as mm is implausible), read so and said; 1650 stays mm, silently."""
    groups = {"PROCESSING": {"Bodymass": 60.0, "Height": height, "RLegLength": 0.88, "LLegLength": 880.0}}
    trial = read_c3d(_plate_trial(tmp_path, "units.c3d", groups=groups))
    assert trial.subject.height_m == pytest.approx(expected_m)
    assert trial.subject.leg_length_m == pytest.approx({"right": 0.88, "left": 0.88})
    height_notes = [n for n in trial.notes if "PROCESSING:Height" in n]
    if unit is None:
        assert height_notes == []
    else:
        assert len(height_notes) == 1 and f"read as {unit}" in height_notes[0] and "mm" in height_notes[0]
    assert any("PROCESSING:RLegLength" in n and "read as m" in n for n in trial.notes)
    assert not trial.subject.implausible


def test_a_stated_unit_is_never_second_guessed(tmp_path: Path) -> None:
    """A height of 67 with the unit m stated stays implausible (not read as 67 cm)."""
    trial = read_c3d(_plate_trial(tmp_path, "stated.c3d", subject={"weight": (70.0, "kg"), "height": (67.0, "m")}))
    assert trial.subject.height_m is None and "height_m" in trial.subject.implausible


def test_type1_plate_gives_its_force_and_cop(tmp_path: Path) -> None:
    """TYPE 1: channels Fx, Fy, Fz, CoPx, CoPy (from the surface centre), Tz, plate frame."""
    from data_builders import DEFAULT_CORNERS_MM

    n = N_FRAMES * RATIO
    rot = plate_frame(DEFAULT_CORNERS_MM)
    force_lab = np.tile([10.0, -20.0, 700.0], (n, 1))
    cop_plate = np.column_stack([np.full(n, 50.0), np.full(n, -30.0), np.zeros(n)])  # mm from the centre
    f_plate = force_lab @ rot  # R^T F
    channels = np.column_stack([f_plate, cop_plate[:, :2], np.full(n, 1500.0)])  # Tz N·mm about plate z
    labels, markers = walking_markers(N_FRAMES)
    path = write_c3d(
        tmp_path / "type1.c3d",
        markers=markers,
        labels=labels,
        analog_ratio=RATIO,
        plates=[PlateSpec(1, channels, channel_units=("N", "N", "N", "mm", "mm", "N.mm"))],
    )
    trial = read_c3d(path)
    plate = trial.plates[0]
    assert plate.plate_type == 1
    np.testing.assert_allclose(plate.force_n, force_lab[:N_FRAMES], atol=1e-9)
    centre = DEFAULT_CORNERS_MM.mean(axis=0) / 1000.0
    np.testing.assert_allclose(plate.cop_m[5], centre + rot @ cop_plate[0] / 1000.0, atol=1e-9)
    np.testing.assert_allclose(plate.free_moment_nm[5] @ trial.vertical, -1.5, atol=1e-9)  # plate z is down


def test_subject_prefix_is_removed_from_marker_labels(tmp_path: Path) -> None:
    """Vicon Nexus writes ``Jane:LASI``: one subject's prefix goes, and the note says so."""
    labels, markers = walking_markers(N_FRAMES)
    prefixed = [f"Jane:{label}" for label in labels]
    path = write_c3d(
        tmp_path / "nexus.c3d",
        markers=markers,
        labels=prefixed,
        groups={"SUBJECTS": {"LABEL_PREFIXES": "Jane:", "USES_PREFIXES": 1}},
    )
    trial = read_c3d(path)
    assert trial.marker_labels == tuple(labels)
    assert any(f"subject prefix 'Jane:' removed from {len(labels)} marker label(s)" in n for n in trial.notes)
    # Without the SUBJECTS group, the shared prefix is still found.
    path = write_c3d(tmp_path / "bare.c3d", markers=markers, labels=prefixed)
    assert read_c3d(path).marker_labels == tuple(labels)


def test_subject_prefix_keeps_colliding_labels_and_several_subjects(tmp_path: Path) -> None:
    labels, markers = walking_markers(N_FRAMES)
    mixed = [f"Jane:{labels[0]}", labels[0], *(f"Jane:{label}" for label in labels[2:])]
    trial = read_c3d(write_c3d(tmp_path / "mixed.c3d", markers=markers, labels=mixed))
    assert trial.marker_labels[:2] == (f"Jane:{labels[0]}", labels[0])  # the plain name is taken
    assert trial.marker_labels[2:] == tuple(labels[2:])
    assert any("1 kept it" in n for n in trial.notes)
    two = [f"Jane:{label}" if k % 2 else f"John:{label}" for k, label in enumerate(labels)]
    trial = read_c3d(write_c3d(tmp_path / "two.c3d", markers=markers, labels=two))
    assert trial.marker_labels == tuple(two)
    assert any("several subjects' prefixes (Jane:, John:)" in n for n in trial.notes)
