"""Tests of the reader of the authors' MATLAB toolbox format (gait2.mat, emg.mat)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from musclecontrib.constants import STANDARD_GRAVITY_M_S2
from musclecontrib.errors import TrialReadError
from musclecontrib.io import read_trial
from musclecontrib.io.toolbox import TOOLBOX_EMG_FIELDS, read_toolbox, read_toolbox_emg


@pytest.fixture(scope="module")
def gait(moissenet_gait: Path, moissenet_emg: Path):
    return read_toolbox(moissenet_gait, emg_path=moissenet_emg)


def test_gait2_trial_and_subject(gait) -> None:
    assert gait.n_frames == 103 and gait.point_rate_hz == 100.0
    assert gait.subject.mass_kg == 65.0
    assert gait.subject.height_m == pytest.approx(1.65)
    assert gait.subject.sex == "male"
    np.testing.assert_array_equal(gait.vertical, [0.0, 1.0, 0.0])
    assert gait.markers_m.shape == (103, 0, 3) and gait.marker_labels == ()
    assert {k: v.shape for k, v in gait.segment_q.items()} == {
        s: (103, 12) for s in ("foot", "shank", "thigh", "pelvis")
    }
    shapes = {k: v.shape for k, v in gait.segment_markers_m.items()}
    assert shapes == {"foot": (103, 3, 3), "shank": (103, 4, 3), "thigh": (103, 4, 3), "pelvis": (103, 3, 3)}


def test_gait2_segment_lengths_match_the_data_readme(gait) -> None:
    """|rP - rD| of the foot, shank and thigh: 0.122, 0.372, 0.360 m (data README)."""
    for name, length in (("foot", 0.122), ("shank", 0.372), ("thigh", 0.360)):
        q = gait.segment_q[name]
        assert np.mean(np.linalg.norm(q[:, 3:6] - q[:, 6:9], axis=1)) == pytest.approx(length, abs=2e-3)
        np.testing.assert_allclose(np.linalg.norm(q[:, 9:12], axis=1), 1.0, atol=1e-6)  # w is unit


def test_gait2_ground_reaction_is_upward(gait, moissenet_gait: Path) -> None:
    plate = gait.plates[0]
    assert plate.name == "plate1" and plate.threshold_n == 5.0
    raw = scipy.io.loadmat(str(moissenet_gait))["Joint"][0, 0]["F"][:, 0, :].T
    np.testing.assert_array_equal(plate.force_n, -raw)  # ground on foot = - foot on ground
    peak = np.max(plate.force_n[:, 1]) / (65.0 * STANDARD_GRAVITY_M_S2)
    assert peak == pytest.approx(1.26, abs=0.01)
    assert np.min(plate.force_n[:, 1]) >= 0.0
    assert np.all(np.isnan(plate.corners_m))


def test_gait2_cop_on_the_ground_and_free_moment(gait, moissenet_gait: Path) -> None:
    plate = gait.plates[0]
    loaded = plate.loaded(gait.vertical)
    assert loaded.sum() == 61
    np.testing.assert_allclose(plate.cop_m[loaded, 1], 0.0, atol=1e-9)
    assert np.all(np.isnan(plate.cop_m[~loaded])) and np.all(np.isnan(plate.free_moment_nm[~loaded]))
    moment = scipy.io.loadmat(str(moissenet_gait))["Joint"][0, 0]["M"][:, 0, :].T
    np.testing.assert_array_equal(moment[:, [0, 2]], 0.0)  # purely vertical in this file
    np.testing.assert_allclose(plate.free_moment_nm[loaded], -moment[loaded])
    # the CoP progresses forward (+X) under the foot during stance
    x = plate.cop_m[loaded, 0]
    assert x[-1] - x[0] > 0.15


def test_gait2_events(gait) -> None:
    strikes = gait.events_of("right", "foot_strike")
    offs = gait.events_of("right", "foot_off")
    np.testing.assert_allclose(strikes, [0.0, 1.02])
    assert offs.size == 1 and 0.61 < offs[0] < 0.62  # 61 % of the cycle
    assert gait.events_of("left", "foot_strike").size == 0


def test_emg_envelopes(gait) -> None:
    assert tuple(gait.emg_envelopes) == TOOLBOX_EMG_FIELDS
    assert all(v.shape == (101,) for v in gait.emg_envelopes.values())
    assert all(np.all(np.isfinite(v)) for v in gait.emg_envelopes.values())


def test_no_automatic_emg_pickup_and_overrides(moissenet_gait: Path) -> None:
    trial = read_trial(moissenet_gait, mass_kg=70.0, height_m=1.7, sex="female")
    assert trial.emg_envelopes == {}
    assert (trial.subject.mass_kg, trial.subject.height_m, trial.subject.sex) == (70.0, 1.7, "female")
    with pytest.raises(ValueError, match="sex"):
        read_toolbox(moissenet_gait, sex="x")


def test_threshold_changes_stance(moissenet_gait: Path) -> None:
    plate = read_toolbox(moissenet_gait, force_threshold_n=200.0).plates[0]
    assert 30 < plate.loaded(np.array([0, 1.0, 0])).sum() < 61


# --------------------------------------------------------------------------------------
# Bad files and synthetic toolbox files
# --------------------------------------------------------------------------------------


def _synthetic(path: Path, *, n: int = 20, moment_xz: float = 0.0, drop: str | None = None) -> Path:
    """A toolbox-like file: plate CoP moving along X, 700 N over the first 12 frames."""
    seg = np.zeros((1, 5), dtype=[("Q", "O"), ("rM", "O")])
    for i in range(5):
        q = np.zeros((12, 1, n))
        q[0], q[9 + 2] = 1.0, 1.0
        q[3, 0, :] = np.linspace(0.1, 0.3, n)
        seg[0, i]["Q"] = q
        seg[0, i]["rM"] = np.zeros((1, 0)) if i == 0 else np.ones((3, 2, n))
    force = np.zeros((3, 1, n))
    force[1, 0, :12] = -700.0
    moment = np.zeros((3, 1, n))
    moment[1, 0, :12] = -2.0
    moment[0, 0, :12] = moment_xz
    joint = np.zeros((1, 1), dtype=[("F", "O"), ("M", "O")])
    joint[0, 0]["F"], joint[0, 0]["M"] = force, moment
    content = {"gender": "Femme", "height": 1.60, "weight": 58, "freq": 50, "frames": n, "Segment": seg, "Joint": joint}
    if drop:
        content.pop(drop)
    scipy.io.savemat(str(path), content)
    return path


def test_synthetic_toolbox_file(tmp_path: Path) -> None:
    trial = read_toolbox(_synthetic(tmp_path / "syn.mat"))
    assert trial.subject.sex == "female" and trial.subject.height_m == pytest.approx(1.6)
    assert trial.point_rate_hz == 50.0 and trial.n_frames == 20
    assert [e.kind for e in trial.events] == ["foot_strike", "foot_off", "foot_strike"]
    # unloading between frames 11 (700 N) and 12 (0 N), 5 N threshold
    np.testing.assert_allclose([e.time_s for e in trial.events], [0.0, (11 + 695 / 700) / 50, 0.38])
    np.testing.assert_allclose(trial.plates[0].free_moment_nm[:12], [[0.0, 2.0, 0.0]] * 12)


def test_horizontal_moment_moves_the_cop_and_keeps_the_wrench(tmp_path: Path) -> None:
    """A moment with a horizontal part: the CoP shifts so that the same wrench is
    represented by the force at the new CoP and a vertical free moment."""
    trial = read_toolbox(_synthetic(tmp_path / "tilted.mat", moment_xz=7.0))
    plate = trial.plates[0]
    k = 5
    given_cop = np.array([np.linspace(0.1, 0.3, 20)[k], 0.0, 0.0])
    given_moment = np.array([-7.0, 2.0, 0.0])  # ground on foot
    assert np.linalg.norm(plate.free_moment_nm[k, [0, 2]]) == 0.0
    np.testing.assert_allclose(plate.cop_m[k, 1], 0.0, atol=1e-12)
    point = np.array([1.0, 2.0, 3.0])
    wrench_given = given_moment + np.cross(given_cop - point, plate.force_n[k])
    wrench_stored = plate.free_moment_nm[k] + np.cross(plate.cop_m[k] - point, plate.force_n[k])
    np.testing.assert_allclose(wrench_stored, wrench_given, atol=1e-9)
    assert abs(plate.cop_m[k, 2] - given_cop[2]) == pytest.approx(7.0 / 700.0)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TrialReadError, match=r"absent\.mat: file not found"):
        read_toolbox(tmp_path / "absent.mat")


def test_not_a_mat_file(tmp_path: Path) -> None:
    path = tmp_path / "junk.mat"
    path.write_bytes(b"\x00\x01 definitely not MATLAB" * 20)
    with pytest.raises(TrialReadError, match=r"junk\.mat"):
        read_toolbox(path)


@pytest.mark.parametrize("variable", ["Segment", "Joint", "freq"])
def test_missing_variable_is_named(tmp_path: Path, variable: str) -> None:
    path = _synthetic(tmp_path / "partial.mat", drop=variable)
    with pytest.raises(TrialReadError, match=rf"partial\.mat.*'{variable}'"):
        read_toolbox(path)


def test_wrong_shape_is_named(tmp_path: Path) -> None:
    path = _synthetic(tmp_path / "shape.mat")
    content = scipy.io.loadmat(str(path))
    content["Segment"][0, 2]["Q"] = np.zeros((12, 1, 5))
    scipy.io.savemat(str(path), {k: v for k, v in content.items() if not k.startswith("__")})
    with pytest.raises(TrialReadError, match=r"shape\.mat: Segment\(3\)\.Q has shape \(12, 5\)"):
        read_toolbox(path)


def test_emg_file_errors(tmp_path: Path, moissenet_gait: Path, moissenet_emg: Path) -> None:
    with pytest.raises(TrialReadError, match=r"gait2\.mat.*'Emg' is missing"):
        read_toolbox_emg(moissenet_gait)
    with pytest.raises(TrialReadError, match=r"emg\.mat.*'Segment' is missing"):
        read_toolbox(moissenet_emg)
    emg = scipy.io.loadmat(str(moissenet_emg))["Emg"]
    fields = [f for f in emg.dtype.names if f != "rf"]
    partial = np.zeros((1, 1), dtype=[(f, "O") for f in fields])
    for f in fields:
        partial[0, 0][f] = emg[0, 0][f]
    scipy.io.savemat(str(tmp_path / "emg_partial.mat"), {"Emg": partial})
    with pytest.raises(TrialReadError, match=r"emg_partial\.mat: field Emg\.rf is missing"):
        read_toolbox_emg(tmp_path / "emg_partial.mat")
    short = emg.copy()
    short[0, 0]["gmax"] = np.zeros((50, 1))
    scipy.io.savemat(str(tmp_path / "emg_short.mat"), {"Emg": short})
    with pytest.raises(TrialReadError, match=r"emg_short\.mat: Emg\.gmax has 50 points"):
        read_toolbox(moissenet_gait, emg_path=tmp_path / "emg_short.mat")


# --------------------------------------------------------------------------------------
# Variants of the format: the Knee Grand Challenge files (f/n, mass, Force)
# --------------------------------------------------------------------------------------


def _grand_challenge(name: str) -> Path:
    from conftest import shared_data_dir

    path = shared_data_dir() / "grand_challenge" / name
    if not path.exists():
        pytest.skip(f"reference data {path} is absent (set MUSCLECONTRIB_SHARED_DATA)")
    return path


@pytest.mark.parametrize(
    ("name", "mass", "height", "frames"),
    [("JW_GC1_ngait2.mat", 64.6, 1.66, 243), ("DM_GC2_dm_ngait4.mat", 67.0, 1.72, 238)],
)
def test_grand_challenge_files_read_as_they_are(name: str, mass: float, height: float, frames: int) -> None:
    """`f`/`n` for freq/frames, `weight` (GC1) or `mass` (GC2), height in cm, 4/5/5/3 markers,
    and the in-vivo contact forces per frame (data README: peaks 1.1–2.1 BW medial,
    0.9–1.4 BW lateral)."""
    trial = read_toolbox(_grand_challenge(name))
    assert trial.point_rate_hz == 200.0 and trial.n_frames == frames
    assert trial.subject.mass_kg == pytest.approx(mass) and trial.subject.height_m == pytest.approx(height)
    assert {k: v.shape[1] for k, v in trial.segment_markers_m.items()} == {
        "foot": 4,
        "shank": 5,
        "thigh": 5,
        "pelvis": 3,
    }
    measured = trial.measured_forces_n
    assert set(measured) == {"knee.medial_contact", "knee.lateral_contact"}
    bw = mass * STANDARD_GRAVITY_M_S2
    assert all(v.shape == (frames,) and np.all(np.isfinite(v)) for v in measured.values())
    assert 1.1 <= measured["knee.medial_contact"].max() / bw <= 2.1
    assert 0.9 <= measured["knee.lateral_contact"].max() / bw <= 1.4
    # one right cycle from foot strike; foot off at about 62 % of it
    strikes, offs = trial.events_of("right", "foot_strike"), trial.events_of("right", "foot_off")
    assert strikes[0] == 0.0 and strikes[-1] == pytest.approx((frames - 1) / 200.0)
    assert 0.58 < offs[0] / strikes[-1] < 0.66


def _variant(path: Path, *, n: int = 20, force_frames: int | None = None) -> Path:
    """The synthetic file saved the Grand Challenge way: f, n, mass and a Force struct."""
    _synthetic(path, n=n)
    content = {k: v for k, v in scipy.io.loadmat(str(path)).items() if not k.startswith("__")}
    content["f"], content["n"], content["mass"] = content.pop("freq"), content.pop("frames"), content.pop("weight")
    force = np.zeros((1, 1), dtype=[("KneeMedial", "O"), ("KneeLateral", "O")])
    m = force_frames or n
    force[0, 0]["KneeMedial"] = np.linspace(0.0, 900.0, m).reshape(1, 1, m)
    force[0, 0]["KneeLateral"] = np.full((1, 1, m), 300.0)
    content["Force"] = force
    scipy.io.savemat(str(path), content)
    return path


def test_variant_names_and_measured_forces(tmp_path: Path) -> None:
    trial = read_toolbox(_variant(tmp_path / "variant.mat"))
    assert trial.point_rate_hz == 50.0 and trial.n_frames == 20 and trial.subject.mass_kg == 58.0
    np.testing.assert_allclose(trial.measured_forces_n["knee.medial_contact"], np.linspace(0.0, 900.0, 20))
    np.testing.assert_allclose(trial.measured_forces_n["knee.lateral_contact"], 300.0)
    assert read_toolbox(_synthetic(tmp_path / "plain.mat")).measured_forces_n == {}


def test_measured_force_of_the_wrong_length_is_named(tmp_path: Path) -> None:
    with pytest.raises(
        TrialReadError, match=r"bad\.mat: Force\.KneeMedial has 7 values, expected one per frame \(20\)"
    ):
        read_toolbox(_variant(tmp_path / "bad.mat", force_frames=7))


def test_grand_challenge_emg_and_mvc_read_from_the_trial_file() -> None:
    """The files' own ``Emg`` struct: the envelope of every ``<name>``/``<name>_raw`` pair,
    one value per frame, with its ``Mvc``; an explicit emg_path takes precedence."""
    path = _grand_challenge("JW_GC1_ngait2.mat")
    trial = read_toolbox(path)
    assert len(trial.emg_envelopes) == 14 and "soleus" in trial.emg_envelopes
    assert all(v.shape == (243,) for v in trial.emg_envelopes.values())
    assert trial.emg_mvc["soleus"] == pytest.approx(1.6279928242857795)
    raw = scipy.io.loadmat(str(path), squeeze_me=True, struct_as_record=False)["Emg"]
    np.testing.assert_array_equal(trial.emg_envelopes["gmed"], raw.gmed)
