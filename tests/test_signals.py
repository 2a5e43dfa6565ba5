"""Signal processing: gaps, zero-lag filters, EMG envelopes, gait events and cycles."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from musclecontrib.errors import GapTooLongError, MissingMarkerError, NoContactError
from musclecontrib.signals import (
    SignalError,
    contact_intervals,
    detect_events_from_markers,
    detect_foot_strikes_from_plates,
    detect_spikes,
    emg_envelope,
    fill_gaps,
    fill_trial_gaps,
    filter_plate_wrench,
    find_gaps,
    gait_cycles,
    highpass,
    lowpass,
    plate_contacts,
    remove_spikes,
    require_plate_cycles,
    stance_plate,
    time_normalise,
    zero_lag_design_cutoff_hz,
)
from musclecontrib.trial import Event, ForcePlate, Trial

# --------------------------------------------------------------------------------------
# Gaps
# --------------------------------------------------------------------------------------


def test_find_gaps_gives_half_open_runs_of_missing_frames() -> None:
    x = np.zeros((10, 3))
    x[0, 1] = np.nan  # leading, one coordinate is enough
    x[3:5] = np.nan
    x[7, 2] = np.inf
    x[9] = np.nan
    assert find_gaps(x) == [(0, 1), (3, 5), (7, 8), (9, 10)]
    assert find_gaps(np.arange(4.0)) == []
    assert find_gaps(np.full(3, np.nan)) == [(0, 3)]


def _cubic_markers(n_frames: int = 120) -> np.ndarray:
    """Three markers whose coordinates are random cubic polynomials of time, m."""
    rng = np.random.default_rng(42)
    t = np.arange(n_frames) / 100.0
    coefficients = rng.normal(size=(4, 3, 3))  # power, marker, axis
    return sum(coefficients[p] * t[:, None, None] ** p for p in range(4))


def test_spline_filling_is_exact_on_a_cubic_trajectory() -> None:
    truth = _cubic_markers()
    markers = truth.copy()
    markers[10:20, 0] = np.nan  # 10 frames: the default maximum
    markers[1:3, 1] = np.nan  # next to the first frame
    markers[50, 1, 2] = np.nan  # one coordinate only
    markers[100:108, 2] = np.nan
    markers[117:119, 2] = np.nan  # next to the last frame
    before = markers.copy()
    filled, report = fill_gaps(markers, ["A", "B", "C"], source="t.c3d")
    np.testing.assert_allclose(filled, truth, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(markers, before)  # input untouched (NaN in place)
    assert [(g.marker, g.start_frame, g.stop_frame) for g in report.filled] == [
        ("A", 10, 20),
        ("B", 1, 3),
        ("B", 50, 51),
        ("C", 100, 108),
        ("C", 117, 119),
    ]
    assert report.unfilled == () and report.missing_markers == ()


def test_spline_filling_of_a_real_heel_trajectory(walk: Trial) -> None:
    heel = walk.marker_labels.index("R_FCC")
    for start in (20, 120, 200, 330):  # swing and stance, 10-frame gaps
        gap = slice(start, start + 10)
        markers = walk.markers_m.copy()
        markers[gap, heel] = np.nan
        filled, _ = fill_gaps(markers, walk.marker_labels)
        error = np.linalg.norm(filled[gap, heel] - walk.markers_m[gap, heel], axis=1)
        assert error.max() < 2e-3  # measured at most 1.1 mm


def test_leading_trailing_and_absent_markers_are_left_nan_and_reported() -> None:
    truth = _cubic_markers(60)
    markers = truth.copy()
    markers[:4, 0] = np.nan  # leading: cannot be interpolated
    markers[55:, 1] = np.nan  # trailing
    markers[:, 2] = np.nan  # absent
    markers[30:32, 0] = np.nan  # interior
    filled, report = fill_gaps(markers, ["A", "B", "C"], max_gap_frames=3)
    assert np.isnan(filled[:4, 0]).all() and np.isnan(filled[55:, 1]).all()
    assert np.isnan(filled[:, 2]).all()
    np.testing.assert_allclose(filled[30:32, 0], truth[30:32, 0], atol=1e-12)
    assert report.missing_markers == ("C",)
    assert [(g.marker, g.position) for g in report.unfilled] == [
        ("A", "leading"),
        ("B", "trailing"),
    ]
    assert report.valid_range() == (4, 55)
    assert report.valid_range(["A"]) == (4, 60)
    with pytest.raises(MissingMarkerError, match="'C'"):
        report.valid_range(["A", "C"])
    assert "1 gap(s) filled" in report.summary()


def test_a_long_gap_names_the_file_marker_frames_and_times() -> None:
    markers = _cubic_markers()
    markers[20:36, 1] = np.nan  # 16 frames
    markers[60:72, 2] = np.nan  # 12 frames
    with pytest.raises(GapTooLongError) as caught:
        fill_gaps(markers, ["A", "R_FCC", "L_FCC"], max_gap_frames=10, source="walk.c3d", rate_hz=100.0)
    message = str(caught.value)
    assert message.startswith("walk.c3d: ")
    assert "'R_FCC' has a gap of 16 frames at frames 20–35 (t = 0.200–0.350 s)" in message
    assert "'L_FCC' has a gap of 12 frames at frames 60–71" in message
    assert "10 frames" in message and "\n" not in message
    # The same gap is filled when allowed.
    filled, _ = fill_gaps(markers, ["A", "R_FCC", "L_FCC"], max_gap_frames=16)
    assert np.isfinite(filled).all()


def test_fill_gaps_checks_shapes() -> None:
    with pytest.raises(SignalError, match="n_markers=2"):
        fill_gaps(np.zeros((5, 3, 3)), ["A", "B"])


# --------------------------------------------------------------------------------------
# Filters
# --------------------------------------------------------------------------------------


def _gain_db(filtered: np.ndarray, t_s: np.ndarray, frequency_hz: float, keep: slice) -> tuple[float, float]:
    """Gain (dB) and phase (rad) of a filtered unit sine, by least squares on ``keep``."""
    angle = 2 * np.pi * frequency_hz * t_s
    basis = np.column_stack([np.sin(angle), np.cos(angle)])
    (a, b), *_ = np.linalg.lstsq(basis[keep], filtered[keep], rcond=None)
    return 20 * np.log10(np.hypot(a, b)), float(np.arctan2(b, a))


@pytest.mark.parametrize(
    ("kind", "rate_hz", "cutoff_hz", "order"),
    [
        ("lowpass", 100.0, 6.0, 4),  # kinematics
        ("lowpass", 100.0, 10.0, 4),  # kinetics
        ("lowpass", 1500.0, 6.0, 4),  # EMG envelope
        ("lowpass", 100.0, 6.0, 2),
        ("lowpass", 100.0, 6.0, 8),
        ("lowpass", 100.0, 40.0, 4),  # near Nyquist: the pre-warping matters
        ("highpass", 1500.0, 30.0, 4),  # EMG
        ("highpass", 100.0, 2.0, 6),
    ],
)
def test_zero_lag_filter_is_minus_3_db_at_the_cutoff(kind: str, rate_hz: float, cutoff_hz: float, order: int) -> None:
    duration_s = max(20.0, 200.0 / cutoff_hz)
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    keep = slice(len(t) // 4, 3 * len(t) // 4)  # away from the ends
    apply = lowpass if kind == "lowpass" else highpass
    for factor, check in [(1.0, "cutoff"), (0.25, "low"), (4.0, "high")]:
        frequency = cutoff_hz * factor
        if frequency >= rate_hz / 2:
            continue
        filtered = apply(np.sin(2 * np.pi * frequency * t), rate_hz, cutoff_hz, order=order)
        gain, phase = _gain_db(filtered, t, frequency, keep)
        assert abs(phase) < 1e-3  # zero lag
        if check == "cutoff":
            assert gain == pytest.approx(-3.01, abs=0.3)
        elif (check == "low") == (kind == "lowpass"):
            assert gain > (-0.3 if order == 2 else -0.1)  # passband, two octaves away
        else:
            assert gain < (-10.0 if order == 2 else -20.0)  # stopband, two octaves away
        # And the Butterworth magnitude of two passes of order/2 (bilinear transform).
        design = zero_lag_design_cutoff_hz(
            rate_hz,
            cutoff_hz,
            order=order,
            kind=kind,  # type: ignore[arg-type]
        )
        ratio = np.tan(np.pi * frequency / rate_hz) / np.tan(np.pi * design / rate_hz)
        ratio = ratio if kind == "lowpass" else 1 / ratio
        assert gain == pytest.approx(-20 * np.log10(1 + ratio**order), abs=0.02)


def test_design_cutoff_is_winters_correction_for_two_passes_of_a_second_order_filter() -> None:
    # Far below Nyquist the pre-warping vanishes and the factor is 1/0.802.
    assert zero_lag_design_cutoff_hz(10000.0, 6.0) == pytest.approx(6.0 / 0.8022, rel=1e-3)
    high = zero_lag_design_cutoff_hz(10000.0, 6.0, kind="highpass")
    assert high == pytest.approx(6.0 * 0.8022, rel=1e-3)


def test_filters_reject_bad_settings_with_clear_errors() -> None:
    x = np.zeros(100)
    with pytest.raises(SignalError, match="Nyquist frequency 50 Hz"):
        lowpass(x, 100.0, 60.0)
    with pytest.raises(SignalError, match="Nyquist"):
        highpass(x, 100.0, 50.0)
    with pytest.raises(SignalError, match="even"):
        lowpass(x, 100.0, 6.0, order=3)
    with pytest.raises(SignalError, match="positive"):
        lowpass(x, 0.0, 6.0)


def test_nan_input_raises_or_filters_each_valid_segment() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(300, 2))
    x[100:110, 0] = np.nan
    with pytest.raises(SignalError, match="10 sample"):
        lowpass(x, 100.0, 6.0)
    y = lowpass(x, 100.0, 6.0, nan_policy="segments")
    assert np.isnan(y[100:110, 0]).all() and np.isfinite(np.delete(y, np.s_[100:110], axis=0)).all()
    np.testing.assert_allclose(y[:100, 0], lowpass(x[:100, 0], 100.0, 6.0))
    np.testing.assert_allclose(y[110:, 0], lowpass(x[110:, 0], 100.0, 6.0))
    np.testing.assert_allclose(y[:, 1], lowpass(x[:, 1], 100.0, 6.0))


def test_filters_work_along_any_axis_and_leave_the_input_alone() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=(3, 200, 2))
    before = x.copy()
    y = lowpass(x, 100.0, 6.0, axis=1)
    np.testing.assert_array_equal(x, before)
    np.testing.assert_allclose(y[1, :, 0], lowpass(x[1, :, 0], 100.0, 6.0))
    # A constant and a straight line pass unchanged (odd padding keeps end slopes).
    line = 0.3 + 0.01 * np.arange(200.0)
    np.testing.assert_allclose(lowpass(line, 100.0, 6.0), line, atol=1e-9)


# --------------------------------------------------------------------------------------
# EMG envelope
# --------------------------------------------------------------------------------------

EMG_RATE_HZ = 1500.0


def test_envelope_of_a_gaussian_modulated_burst() -> None:
    t = np.arange(int(6 * EMG_RATE_HZ)) / EMG_RATE_HZ
    amplitude_v, centre_s, width_s = 2e-3, 3.0, 0.2
    modulation = np.exp(-0.5 * ((t - centre_s) / width_s) ** 2)
    burst = amplitude_v * modulation * np.sin(2 * np.pi * 120.0 * t)
    drift = 0.5 + 0.05 * np.sin(2 * np.pi * 0.3 * t)  # electrode offset and drift
    envelope = emg_envelope(burst + drift, EMG_RATE_HZ)
    mean_rectified = 2 * amplitude_v / np.pi  # of a sine of that amplitude
    assert abs(t[np.argmax(envelope)] - centre_s) < 2e-3  # zero lag
    assert envelope.max() == pytest.approx(mean_rectified, rel=0.01)
    away = np.abs(t - centre_s) > 4 * width_s
    assert np.abs(envelope[away]).max() < 2e-3 * mean_rectified  # offset and drift removed


def test_envelope_of_a_rectangular_noise_burst_is_its_mean_rectified_value() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(int(6 * EMG_RATE_HZ)) / EMG_RATE_HZ
    inside = (t >= 2.0) & (t < 4.0)
    sigma_v = 1e-3
    emg = np.where(inside, rng.normal(0.0, sigma_v, t.size), 0.0) + 0.3 + 0.02 * t
    envelope = emg_envelope(emg[:, None], EMG_RATE_HZ)[:, 0]
    core = (t >= 2.5) & (t < 3.5)
    measured_mrv = np.abs(highpass(emg, EMG_RATE_HZ, 30.0)[core]).mean()
    assert envelope[core].mean() == pytest.approx(measured_mrv, rel=0.02)
    assert envelope[core].mean() == pytest.approx(sigma_v * np.sqrt(2 / np.pi), rel=0.05)
    assert 2.0 <= t[np.argmax(envelope)] < 4.0
    assert np.abs(envelope[(t < 1.5) | (t > 4.5)]).max() < 1e-3 * measured_mrv


# --------------------------------------------------------------------------------------
# Time normalisation
# --------------------------------------------------------------------------------------


def test_time_normalise_keeps_the_endpoints_and_is_exact_on_a_linear_signal() -> None:
    frames = np.arange(50.0)
    x = 2.0 + 0.5 * frames[:, None, None] * np.array([[1.0, -1.0, 3.0]])  # (50, 1, 3)
    y = time_normalise(x, 7, 40)
    assert y.shape == (101, 1, 3)
    np.testing.assert_array_equal(y[0], x[7])
    np.testing.assert_array_equal(y[-1], x[40])
    expected = 2.0 + 0.5 * np.linspace(7, 40, 101)[:, None, None] * np.array([[1.0, -1.0, 3.0]])
    np.testing.assert_allclose(y, expected, atol=1e-12)
    along_last = time_normalise(np.moveaxis(x, 0, 2), 7, 40, axis=2)
    np.testing.assert_allclose(along_last, np.moveaxis(y, 0, 2))


def test_time_normalise_cubic_is_exact_on_a_cubic_and_nan_stays_local() -> None:
    frames = np.arange(30.0)
    x = 0.01 * frames**3 - frames
    y = time_normalise(x, 3, 27, n_points=51, kind="cubic")
    positions = np.linspace(3, 27, 51)
    np.testing.assert_allclose(y, 0.01 * positions**3 - positions, atol=1e-9)
    x_nan = x.copy()
    x_nan[10] = np.nan
    z = time_normalise(x_nan, 0, 29, n_points=30)  # points on the frames
    assert np.isnan(z[10]) and np.isfinite(np.delete(z, 10)).all()


def test_time_normalise_rejects_bad_intervals() -> None:
    with pytest.raises(SignalError, match="start < end"):
        time_normalise(np.zeros(10), 5, 5)
    with pytest.raises(SignalError, match="10 frames"):
        time_normalise(np.zeros(10), 0, 10)


# --------------------------------------------------------------------------------------
# Contacts and cycles, synthetic
# --------------------------------------------------------------------------------------


def test_contact_intervals_are_half_open_and_drop_spikes() -> None:
    loaded = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1, 0], dtype=bool)
    assert contact_intervals(loaded) == [(0, 2), (4, 5), (6, 9)]
    assert contact_intervals(loaded, min_frames=2) == [(0, 2), (6, 9)]
    with pytest.raises(SignalError, match="boolean"):
        contact_intervals(np.array([0.0, 1.0]))


def _standing_trial(cop_y_m: np.ndarray, left_x_offset_m: float = 0.0) -> Trial:
    """100 frames, both feet standing still, one plate (x 0–0.5 m, y 0–0.4 m) loaded.

    Right foot along y = 0.3 m, left foot along y = 0.1 m (shifted by
    ``left_x_offset_m`` along x); the CoP follows ``cop_y_m`` at x = 0.2 m.
    """
    n = cop_y_m.size
    labels = ("R_FCC", "R_FM1", "R_FM2", "R_FM5", "L_FCC", "L_FM1", "L_FM2", "L_FM5")
    foot_x = np.array([0.35, 0.15, 0.12, 0.15])
    right = np.column_stack([foot_x, [0.29, 0.27, 0.3, 0.33], np.full(4, 0.03)])
    left = np.column_stack([foot_x + left_x_offset_m, [0.11, 0.13, 0.1, 0.07], np.full(4, 0.03)])
    markers = np.broadcast_to(np.concatenate([right, left]), (n, 8, 3)).copy()
    force = np.zeros((n, 3))
    force[10:90, 2] = 600.0
    cop = np.full((n, 3), np.nan)
    cop[10:90] = np.column_stack([np.full(80, 0.2), cop_y_m[10:90], np.zeros(80)])
    corners = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.4, 0.0], [0.0, 0.4, 0.0]])
    plate = ForcePlate("plate1", force, cop, np.zeros((n, 3)), corners, FORCE_THRESHOLD_N)
    return Trial(Path("standing.c3d"), 100.0, labels, markers, np.array([0.0, 0.0, 1.0]), (plate,))


def test_plate_contact_side_both_feet_and_foot_outside_the_plate() -> None:
    (contact,) = plate_contacts(_standing_trial(np.full(100, 0.31)))
    assert (contact.side, contact.start_frame, contact.end_frame) == ("right", 10, 90)
    assert contact.clean
    assert contact.right_distance_m == pytest.approx(np.hypot(0.05, 0.02))  # to R_FM5
    # The CoP moves from the right foot to the left: both feet on the plate.
    (both,) = plate_contacts(_standing_trial(np.linspace(0.31, 0.09, 100)))
    assert both.mixed and not both.clean
    events = detect_foot_strikes_from_plates(_standing_trial(np.linspace(0.31, 0.09, 100)), "right")
    assert events.foot_strike_frames.size == 0
    # Left foot half off the plate (its heel beyond x = 0.5 m).
    (off,) = plate_contacts(_standing_trial(np.full(100, 0.1), left_x_offset_m=0.2))
    assert off.side == "left" and not off.foot_on_plate and not off.clean


# --------------------------------------------------------------------------------------
# The Schreiber trial
# --------------------------------------------------------------------------------------

FORCE_THRESHOLD_N = 20.0


def _read_schreiber(path: Path) -> Trial:
    """The C3D trial as a :class:`Trial`, read here with ezc3d (independent of io.c3d).

    Plates are sampled at the marker frames (every analog sample at a frame's time).
    """
    c3d = ezc3d.c3d(str(path), extract_forceplat_data=True)
    parameters = c3d["parameters"]
    rate_hz = float(parameters["POINT"]["RATE"]["value"][0])
    ratio = int(round(float(parameters["ANALOG"]["RATE"]["value"][0]) / rate_hz))
    markers_m = c3d["data"]["points"][:3].transpose(2, 1, 0) / 1000.0
    n_frames = markers_m.shape[0]
    plates = []
    for index, platform in enumerate(c3d["data"]["platform"]):
        # (3, n_analog) -> (n_frames, 3), the analog sample at each frame's time.
        force, cop_mm, tz_nmm = (
            platform[key][:, ::ratio][:, :n_frames].T for key in ("force", "center_of_pressure", "Tz")
        )
        loaded = (force[:, 2] > FORCE_THRESHOLD_N)[:, None]
        cop = np.where(loaded, cop_mm / 1000.0, np.nan)
        moment = np.where(loaded, tz_nmm / 1000.0, np.nan)
        corners = platform["corners"].T / 1000.0
        plates.append(ForcePlate(f"plate{index + 1}", force, cop, moment, corners, FORCE_THRESHOLD_N))
    event = parameters["EVENT"]
    columns = zip(
        event["CONTEXTS"]["value"],
        event["LABELS"]["value"],
        event["TIMES"]["value"][1],
        strict=True,
    )
    events = sorted(
        (
            Event(float(time), context.lower(), "foot_strike" if "Strike" in label else "foot_off")
            for context, label, time in columns
        ),
        key=lambda e: e.time_s,
    )
    return Trial(
        source=path,
        point_rate_hz=rate_hz,
        marker_labels=tuple(parameters["POINT"]["LABELS"]["value"]),
        markers_m=markers_m,
        vertical=np.array([0.0, 0.0, 1.0]),
        plates=tuple(plates),
        events=tuple(events),
    )


@pytest.fixture(scope="module")
def walk(schreiber_walk: Path) -> Trial:
    return _read_schreiber(schreiber_walk)


def _file_frames(trial: Trial, side: str, kind: str) -> np.ndarray:
    times_s = trial.events_of(side, kind)  # type: ignore[arg-type]
    return np.rint(times_s * trial.point_rate_hz).astype(int)


def test_the_trial_events_are_as_documented(walk: Trial) -> None:
    np.testing.assert_array_equal(_file_frames(walk, "right", "foot_strike"), [133, 381])
    np.testing.assert_array_equal(_file_frames(walk, "right", "foot_off"), [39, 298])
    np.testing.assert_array_equal(_file_frames(walk, "left", "foot_strike"), [5, 260])
    np.testing.assert_array_equal(_file_frames(walk, "left", "foot_off"), [170])


def test_plate_contacts_are_given_to_the_right_foot(walk: Trial) -> None:
    contacts = plate_contacts(walk)
    assert [(c.plate_index, c.side, c.clean) for c in contacts] == [
        (0, "right", True),
        (1, "left", True),
    ]
    for contact in contacts:
        near, far = sorted([contact.right_distance_m, contact.left_distance_m])
        assert near < 0.06 and far > 0.25  # measured 0.046–0.047 m and 0.30–0.32 m


@pytest.mark.parametrize("side", ["right", "left"])
def test_foot_strikes_from_the_plates_agree_with_the_file_within_2_frames(walk: Trial, side: str) -> None:
    found = detect_foot_strikes_from_plates(walk, side)  # type: ignore[arg-type]
    assert found.foot_strike_frames.size == 1  # one plate per foot in this trial
    file_strikes = _file_frames(walk, side, "foot_strike")
    for frame in found.foot_strike_frames:
        assert np.min(np.abs(file_strikes - frame)) <= 1  # measured: 1 and 1 frame late
    assert found.foot_off_frames.size == 1
    # The former rule (the first loaded frame) is one frame later: 2 and 2 frames late.
    first = detect_foot_strikes_from_plates(walk, side, strike="first_loaded")  # type: ignore[arg-type]
    assert np.array_equal(first.foot_strike_frames, found.foot_strike_frames + 1)
    assert np.array_equal(first.foot_off_frames, found.foot_off_frames)
    with pytest.raises(SignalError, match="plate_strike must be one of last_unloaded, first_loaded"):
        detect_foot_strikes_from_plates(walk, side, strike="first")  # type: ignore[arg-type]


# Marker-based events against the file's: strikes measured 3, 4 (right) and 1 (left) frames
# early; the left strike at frame 5 is not found (Zeni's maximum precedes the recording).
MARKER_STRIKE_TOLERANCE_FRAMES = 4


@pytest.mark.parametrize("side", ["right", "left"])
def test_marker_based_strikes_agree_with_the_file_within_4_frames(walk: Trial, side: str) -> None:
    found = detect_events_from_markers(walk, side)  # type: ignore[arg-type]
    file_strikes = _file_frames(walk, side, "foot_strike")
    for frame in found.foot_strike_frames:  # no spurious strike
        assert np.min(np.abs(file_strikes - frame)) <= MARKER_STRIKE_TOLERANCE_FRAMES
    for frame in file_strikes[file_strikes >= 10]:  # every strike after the first 0.1 s
        assert np.min(np.abs(found.foot_strike_frames - frame)) <= MARKER_STRIKE_TOLERANCE_FRAMES
    assert found.walking_speed_m_s == pytest.approx(0.39, abs=0.01)  # the 0.4 m/s condition
    assert found.walking_direction[0] < -0.99  # walking towards -X


@pytest.mark.parametrize("side", ["right", "left"])
def test_marker_based_foot_offs_agree_with_the_plates_within_2_frames(walk: Trial, side: str) -> None:
    markers = detect_events_from_markers(walk, side)  # type: ignore[arg-type]
    plates = detect_foot_strikes_from_plates(walk, side)  # type: ignore[arg-type]
    for frame in plates.foot_off_frames:  # measured 2 (right) and 0 (left) frames
        assert np.min(np.abs(markers.foot_off_frames - frame)) <= 2


def test_gait_cycles_from_the_file_events(walk: Trial) -> None:
    (right,) = gait_cycles(walk, "right")
    assert (right.start_frame, right.end_frame, right.foot_off_frame) == (133, 381, 298)
    assert right.plate_index == 0 and right.events_from == "file"
    assert stance_plate(walk, "right", right) == 0
    assert right.stance_fraction == pytest.approx(165 / 248)
    (left,) = gait_cycles(walk, "left")
    assert (left.start_frame, left.end_frame, left.foot_off_frame) == (5, 260, 170)
    assert left.plate_index == 1
    assert require_plate_cycles(walk, "right", [right]) == [right]


def test_detected_gait_cycles_match_the_file_cycle(walk: Trial) -> None:
    (cycle,) = gait_cycles(walk, "right", events="detect")
    assert cycle.events_from == "detected" and cycle.plate_index == 0
    assert cycle.event_sources == ("plate", "plate", "markers")
    # The plate's strike is its last unloaded frame (134: one after the file's 133, whose
    # plate force is stored zeroed below 50 N); the next strike, off the plates, is the
    # markers' (377) shifted by this foot's plate-to-marker offset (134 - 130 = 4).
    assert (cycle.start_frame, cycle.end_frame) == (134, 381)
    # Without any event in the file, "auto" detects.
    assert gait_cycles(walk.replace(events=()), "right") == [cycle]
    # The former rules, kept as named options: 2 frames late, 4 early.
    (old,) = gait_cycles(walk, "right", events="detect", plate_strike="first_loaded", marker_strikes="as_detected")
    assert (old.start_frame, old.end_frame) == (135, 377)
    with pytest.raises(SignalError, match="marker_strikes must be one of plate_offset, as_detected"):
        gait_cycles(walk, "right", events="detect", marker_strikes="shifted")  # type: ignore[arg-type]


def test_plate_offset_frames_pairs_each_plate_strike_with_the_nearest_marker_strike() -> None:
    from musclecontrib.signals.cycles import plate_offset_frames

    assert plate_offset_frames(np.array([134]), np.array([130, 377]), 20) == 4
    assert (
        plate_offset_frames(np.array([108, 208]), np.array([105, 206, 308]), 20) == 2
    )  # median of 3 and 2, rounded (to even)
    assert plate_offset_frames(np.array([6]), np.array([259]), 20) is None  # no marker strike near it
    assert plate_offset_frames(np.array([], dtype=int), np.array([130]), 20) is None


def test_detected_strikes_of_the_plug_in_gait_trial_lie_within_a_frame_of_its_events(pig_walk: Path) -> None:
    """The Plug-in-Gait trial (Vicon Nexus events, 2 plates, 4 right and 3 left strikes):
    every strike detected with the events removed lies within 1 frame of the file's
    (docs/gait_events.md); with the former rules the marker strikes were up to 4 early."""
    from musclecontrib.io import read_trial
    from musclecontrib.protocol import load_protocol

    trial = read_trial(pig_walk)
    protocol = load_protocol("plug-in-gait")
    labels = {
        "foot_marker_labels": {s: protocol.foot_labels(trial, s) for s in ("right", "left")},  # type: ignore[arg-type]
        "pelvis_marker_labels": protocol.pelvis_labels(trial),
    }
    worst = {}
    for rules in ({}, {"plate_strike": "first_loaded", "marker_strikes": "as_detected"}):
        differences = []
        for side in ("right", "left"):
            cycles = gait_cycles(trial.replace(events=()), side, **labels, **rules)  # type: ignore[arg-type]
            found = np.array(sorted({c.start_frame for c in cycles} | {c.end_frame for c in cycles}))
            for frame in _file_frames(trial, side, "foot_strike"):
                differences.append(int(found[np.argmin(np.abs(found - frame))] - frame))
        worst[bool(rules)] = max(abs(d) for d in differences)
        assert len(differences) == 7
    assert worst == {False: 1, True: 4}


def test_no_full_cycle_raises_no_contact_error(walk: Trial) -> None:
    one_strike = tuple(e for e in walk.events if not (e.side == "right" and e.time_s > 3.0))
    expected = r"2014001_C1_01\.c3d: no full right gait cycle.*found 1"
    with pytest.raises(NoContactError, match=expected):
        gait_cycles(walk.replace(events=one_strike), "right")
    # Detection on the first 3 s only finds one right strike too.
    first = slice(0, 300)
    plates = tuple(
        replace(
            p,
            force_n=p.force_n[first],
            cop_m=p.cop_m[first],
            free_moment_nm=p.free_moment_nm[first],
        )
        for p in walk.plates
    )
    cropped = walk.replace(markers_m=walk.markers_m[first], plates=plates, events=())
    with pytest.raises(NoContactError, match="no full right gait cycle"):
        gait_cycles(cropped, "right")


def test_a_foot_that_never_lands_on_a_plate_raises_no_contact_error(walk: Trial) -> None:
    without_plates = walk.replace(plates=())
    cycles = gait_cycles(without_plates, "right")
    assert cycles[0].plate_index is None
    expected = "right foot never lands on a force plate.*no force plates"
    with pytest.raises(NoContactError, match=expected):
        require_plate_cycles(without_plates, "right", cycles)
    # Only the left foot's plate: the right stance is not on a plate, the left one is.
    left_plate_only = walk.replace(plates=(walk.plates[1],))
    right_cycles = gait_cycles(left_plate_only, "right")
    assert stance_plate(left_plate_only, "right", right_cycles[0]) is None
    with pytest.raises(NoContactError, match=r"2014001_C1_01\.c3d: the right foot never lands"):
        require_plate_cycles(left_plate_only, "right", right_cycles)
    (left,) = require_plate_cycles(left_plate_only, "left", gait_cycles(left_plate_only, "left"))
    assert left.plate_index == 0


def test_fill_trial_gaps_uses_the_trial_source_and_rate(walk: Trial) -> None:
    markers = walk.markers_m.copy()
    markers[100:120, walk.marker_labels.index("L_FM2")] = np.nan
    expected = r"2014001_C1_01\.c3d: marker 'L_FM2' .* \(t = 1\.000–1\.190 s\)"
    with pytest.raises(GapTooLongError, match=expected):
        fill_trial_gaps(walk.with_markers(markers))
    filled, report = fill_trial_gaps(walk.with_markers(markers), max_gap_frames=20)
    assert report.filled[0].marker == "L_FM2" and np.isfinite(filled.markers_m).all()


def test_cycles_of_the_trial_read_by_the_package_reader(schreiber_walk: Path) -> None:
    pytest.importorskip("musclecontrib.io.c3d")
    from musclecontrib.io import read_trial

    trial = read_trial(schreiber_walk)
    (right,) = gait_cycles(trial, "right")
    assert (right.start_frame, right.end_frame, right.foot_off_frame) == (133, 381, 298)
    assert right.plate_index == 0
    (detected,) = gait_cycles(trial, "right", events="detect")
    assert detected.plate_index == 0 and abs(detected.start_frame - 133) <= 1
    assert abs(detected.end_frame - 381) <= 1


# --------------------------------------------------------------------------------------
# Spikes
# --------------------------------------------------------------------------------------


def _smooth_markers(n_frames: int = 300, noise_m: float = 3e-4, seed: int = 3) -> np.ndarray:
    """Four gait-like markers at 100 Hz, m: walking at 1.2 m/s, swinging at 1 Hz with
    up to 0.25 m amplitude, plus white noise of SD ``noise_m``."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None] / 100.0
    markers = np.empty((n_frames, 4, 3))
    for j in range(4):
        amplitude = rng.uniform(0.05, 0.25, 3)
        phase = rng.uniform(0, 2 * np.pi, 3)
        markers[:, j] = amplitude * np.sin(2 * np.pi * (1.0 + 0.3 * j) * t + phase)
        markers[:, j, 0] += 1.2 * t[:, 0]
    return markers + rng.normal(0.0, noise_m, markers.shape)


def test_injected_spikes_of_one_two_and_three_frames_are_flagged_exactly_and_repaired() -> None:
    clean = _smooth_markers()
    markers = clean.copy()
    truth = np.zeros(clean.shape[:2], dtype=bool)
    # (marker, first frame, length, displacement in m): 1-, 2- and 3-frame spikes, 2-5 cm
    for j, start, length, jump in (
        (0, 40, 1, (0.03, 0.0, 0.0)),
        (1, 100, 2, (0.0, -0.02, 0.0)),
        (2, 150, 3, (0.0, 0.03, 0.04)),  # 5 cm
        (3, 200, 1, (-0.02, 0.0, 0.0)),
        (0, 250, 3, (0.0, 0.0, 0.02)),
    ):
        markers[start : start + length, j] += jump
        truth[start : start + length, j] = True
    flagged = detect_spikes(markers, 100.0)
    assert flagged.shape == truth.shape
    assert np.array_equal(np.argwhere(flagged), np.argwhere(truth))
    cleaned, report = remove_spikes(markers, ["A", "B", "C", "D"], 100.0, source="trial.c3d")
    assert [(s.marker, s.start_frame, s.stop_frame) for s in report.spikes] == [
        ("A", 40, 41),
        ("A", 250, 253),
        ("B", 100, 102),
        ("C", 150, 153),
        ("D", 200, 201),
    ]
    assert report.n_samples == 10
    assert abs(report.spikes[3].deviation_m - 0.05) < 3e-3
    assert "C frames 150–152" in report.summary()
    assert np.isnan(cleaned[truth]).all() and np.array_equal(cleaned[~truth], markers[~truth])
    filled, gaps = fill_gaps(cleaned, ["A", "B", "C", "D"])
    assert len(gaps.filled) == 5
    error = np.linalg.norm(filled - clean, axis=2)
    assert error[truth].max() < 2e-3  # the splines restore the clean trajectory


def test_a_clean_marker_with_noise_is_never_flagged() -> None:
    assert not detect_spikes(_smooth_markers(noise_m=5e-4), 100.0).any()


def test_the_noise_of_a_marker_raises_its_limit() -> None:
    noisy = _smooth_markers(noise_m=4e-3, seed=5)  # a very noisy marker set, 4 mm SD
    assert detect_spikes(noisy, 100.0, noise_factor=0.0).any()  # the 1 cm floor alone
    assert not detect_spikes(noisy, 100.0).any()  # 8 x its robust SD


def test_a_deviation_longer_than_the_longest_spike_is_movement() -> None:
    markers = _smooth_markers()
    markers[100:106, 1, 2] += 0.03  # 6 frames: 60 ms
    assert not detect_spikes(markers, 100.0).any()
    flagged = detect_spikes(markers, 100.0, max_spike_s=0.06)
    assert np.array_equal(np.flatnonzero(flagged[:, 1]), np.arange(100, 106))


def test_a_spike_next_to_a_gap_is_flagged_and_the_gap_is_not() -> None:
    clean = _smooth_markers()
    markers = clean.copy()
    markers[100:105, 2] = np.nan  # a 5-frame gap
    markers[105, 2] += (0.0, 0.0, 0.03)  # a spike on its last side
    markers[97:99, 2] += (0.02, 0.0, 0.0)  # and a 2-frame one just before it
    flagged = detect_spikes(markers, 100.0)
    assert np.flatnonzero(flagged[:, 2]).tolist() == [97, 98, 105]
    assert not flagged[:, [0, 1, 3]].any()
    cleaned, _ = remove_spikes(markers, ["A", "B", "C", "D"], 100.0)
    filled, report = fill_gaps(cleaned, ["A", "B", "C", "D"])
    assert [(g.start_frame, g.stop_frame) for g in report.gaps] == [(97, 99), (100, 106)]
    assert np.linalg.norm(filled[95:108, 2] - clean[95:108, 2], axis=1).max() < 2e-3


def test_all_nan_and_nearly_empty_markers_are_left_alone() -> None:
    markers = _smooth_markers(n_frames=120)
    markers[:, 0] = np.nan
    markers[:-2, 3] = np.nan  # only two valid frames
    markers[60, 1] += (0.03, 0.0, 0.0)
    flagged = detect_spikes(markers, 100.0)
    assert np.argwhere(flagged).tolist() == [[60, 1]]
    assert not detect_spikes(np.full((50, 2, 3), np.nan), 100.0).any()
    assert not detect_spikes(np.zeros((2, 1, 3)), 100.0).any()  # too short to judge


def test_spikes_at_the_first_and_last_frames_become_leading_and_trailing_gaps() -> None:
    clean = _smooth_markers()
    markers = clean.copy()
    markers[0, 0] += (0.0, 0.03, 0.0)
    markers[-2:, 1] += (0.0, 0.0, -0.04)
    flagged = detect_spikes(markers, 100.0)
    assert np.argwhere(flagged).tolist() == [[0, 0], [298, 1], [299, 1]]
    cleaned, _ = remove_spikes(markers, ["A", "B", "C", "D"], 100.0)
    _, report = fill_gaps(cleaned, ["A", "B", "C", "D"])
    assert [(g.marker, g.position) for g in report.unfilled] == [("A", "leading"), ("B", "trailing")]
    # without a spike, the ends of fast movement are left alone
    assert not detect_spikes(clean, 100.0).any()


def test_spike_detection_checks_its_inputs() -> None:
    with pytest.raises(SignalError, match="n_markers"):
        detect_spikes(np.zeros((10, 3)), 100.0)
    with pytest.raises(SignalError, match="n_markers=2"):
        remove_spikes(np.zeros((10, 3, 3)), ["A", "B"], 100.0)
    with pytest.raises(SignalError, match="threshold"):
        detect_spikes(np.zeros((10, 1, 3)), 100.0, threshold_m=0.0)
    with pytest.raises(SignalError, match="sampling rate"):
        detect_spikes(np.zeros((10, 1, 3)), 0.0)


def test_no_spike_in_the_real_trial_and_its_heel_strikes_are_not_flagged(walk: Trial) -> None:
    assert not detect_spikes(walk.markers_m, walk.point_rate_hz).any()
    heel = walk.marker_labels.index("R_FCC")
    strikes = _file_frames(walk, "right", "foot_strike")
    assert strikes.size >= 2
    markers = walk.markers_m.copy()
    # the heel decelerates fastest at heel strike: not a spike; a 2 cm glitch there is
    markers[strikes[0], heel] += (0.0, 0.0, 0.02)
    flagged = detect_spikes(markers, walk.point_rate_hz)
    assert np.argwhere(flagged).tolist() == [[strikes[0], heel]]
    # every crop of the trial (its ends at any phase of the gait) stays clean
    for start in range(0, 60, 7):
        assert not detect_spikes(walk.markers_m[start : start + 150], 100.0).any()


def test_no_spike_in_the_toolbox_example_cycle(moissenet_gait: Path) -> None:
    from musclecontrib.io import read_trial

    trial = read_trial(moissenet_gait)
    markers = np.concatenate([trial.segment_markers_m[k] for k in ("foot", "shank", "thigh", "pelvis")], axis=1)
    assert markers.shape == (103, 14, 3)
    assert not detect_spikes(markers, trial.point_rate_hz).any()
    assert not detect_spikes(markers, trial.point_rate_hz, threshold_m=0.003).any()


def test_windowed_nanmedian_matches_numpy() -> None:
    """The sort-based median of the spike search equals numpy.nanmedian, NaN included."""
    import warnings

    from musclecontrib.signals.spikes import _nanmedian_last_axis

    rng = np.random.default_rng(0)
    w = rng.normal(size=(200, 10, 3, 7))
    w[rng.random(w.shape) < 0.3] = np.nan
    w[0, 0, 0, :] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        expected = np.nanmedian(w, axis=-1)
    np.testing.assert_array_equal(_nanmedian_last_axis(w), expected)


# --------------------------------------------------------------------------------------
# Force plates filtered as a wrench
# --------------------------------------------------------------------------------------

_UP = np.array([0.0, 1.0, 0.0])


def _stance_plate(rate_hz: float = 200.0, impact: bool = True) -> tuple[ForcePlate, np.ndarray]:
    """A plate loaded over frames 20-139 of 180 (Y up, ground plane Y = 0.02 m): a smooth
    force, a CoP moving forward, a free moment, and optionally a 25 Hz heel-strike
    transient in the shear and the vertical force over the first 30 ms."""
    n, start, stop = 180, 20, 140
    t = np.arange(n) / rate_hz
    s = np.clip((np.arange(n) - start) / (stop - 1 - start), 0.0, 1.0)
    on = (np.arange(n) >= start) & (np.arange(n) < stop)
    force = np.zeros((n, 3))
    force[on, 1] = 700.0 * np.sin(np.pi * s[on]) ** 0.6 + 30.0
    force[on, 0] = -120.0 * np.sin(2 * np.pi * s[on])
    force[on, 2] = 20.0 * np.sin(np.pi * s[on])
    if impact:
        burst = on & (t - start / rate_hz < 0.03)
        wave = np.sin(2 * np.pi * 25.0 * (t - start / rate_hz))
        force[burst, 0] += 60.0 * wave[burst]
        force[burst, 1] += 80.0 * wave[burst]
    cop = np.full((n, 3), np.nan)
    cop[on] = np.column_stack([0.1 + 0.25 * s[on], np.full(on.sum(), 0.02), -0.3 + 0.02 * s[on]])
    moment = np.full((n, 3), np.nan)
    moment[on] = np.outer(3.0 * np.sin(2 * np.pi * s[on]), _UP)
    corners = np.array([[0, 0.02, 0], [0.6, 0.02, 0], [0.6, 0.02, -0.4], [0, 0.02, -0.4]], float)
    return ForcePlate("plate1", force, cop, moment, corners, 5.0), on


def _moment_about(plate: ForcePlate, point: np.ndarray) -> np.ndarray:
    lever = np.nan_to_num(plate.cop_m - point)
    return np.nan_to_num(plate.free_moment_nm) + np.cross(lever, plate.force_n)


def test_plate_wrench_filter_is_the_low_pass_of_force_and_moment_and_keeps_swing_unloaded() -> None:
    plate, on = _stance_plate()
    out = filter_plate_wrench(plate, 200.0, (5.0, 5.0), _UP, edges="odd")
    loaded = out.loaded(_UP)
    assert not loaded[~on].any() and (out.force_n[~on] == 0).all() and np.isnan(out.cop_m[~on]).all()
    # Inside the contact: the force and the moment about any fixed point are the two
    # low-passes of the raw ones (the wrench is filtered, not the CoP).
    origin = np.array([0.3, 0.02, -0.2])
    window = slice(20, 140)
    expected_f = lowpass(lowpass(plate.force_n[window], 200.0, 5.0), 200.0, 5.0)
    expected_m = lowpass(lowpass(_moment_about(plate, origin)[window], 200.0, 5.0), 200.0, 5.0)
    kept = loaded[window]
    assert kept.sum() >= 118
    np.testing.assert_allclose(out.force_n[window][kept], expected_f[kept], atol=1e-9)
    np.testing.assert_allclose(_moment_about(out, origin)[window][kept], expected_m[kept], atol=1e-9)
    # The CoP lies on the contact's plane and the moment there is the free moment.
    np.testing.assert_allclose(out.cop_m[loaded, 1], 0.02, atol=1e-12)
    assert np.allclose(out.free_moment_nm[loaded][:, [0, 2]], 0.0)


def test_plate_wrench_filter_removes_the_heel_strike_transient() -> None:
    plate, on = _stance_plate(impact=True)
    smooth, _ = _stance_plate(impact=False)
    out = filter_plate_wrench(plate, 200.0, (5.0, 5.0), _UP)
    reference = filter_plate_wrench(smooth, 200.0, (5.0, 5.0), _UP)
    strike = slice(20, 32)
    transient = np.abs(plate.force_n[strike, 0] - smooth.force_n[strike, 0]).max()  # 60 N
    left = np.abs(out.force_n[strike, 0] - reference.force_n[strike, 0]).max()
    assert left < 0.1 * transient


def test_plate_wrench_filter_edges_zero_smooths_the_strike_odd_keeps_its_first_sample() -> None:
    plate, on = _stance_plate()
    odd = filter_plate_wrench(plate, 200.0, (5.0,), _UP, edges="odd")
    zero = filter_plate_wrench(plate, 200.0, (5.0,), _UP, edges="zero")
    first = 20
    assert odd.force_n[first, 1] == pytest.approx(plate.force_n[first, 1], rel=1e-3)  # odd: the end sample stays
    assert abs(zero.force_n[first, 1] - plate.force_n[first, 1]) > 5.0  # zero: the step is smoothed
    assert (zero.force_n[~on] == 0).all()  # ... and its spill into swing is dropped


def test_plate_wrench_filter_without_cut_offs_or_with_bad_arguments() -> None:
    plate, _ = _stance_plate()
    assert filter_plate_wrench(plate, 200.0, (), _UP) is plate
    with pytest.raises(SignalError, match="edges"):
        filter_plate_wrench(plate, 200.0, (5.0,), _UP, edges="even")  # type: ignore[arg-type]
    with pytest.raises(SignalError, match="Nyquist"):
        filter_plate_wrench(plate, 200.0, (150.0,), _UP)
    with pytest.raises(SignalError, match="vertical"):
        filter_plate_wrench(plate, 200.0, (5.0,), np.zeros(3))


def test_plate_wrench_filter_keeps_a_dropout_as_read_inside_its_contact() -> None:
    plate, on = _stance_plate()
    force = plate.force_n.copy()
    force[60:64] = np.nan  # a dropout in mid-stance
    out = filter_plate_wrench(replace(plate, force_n=force), 200.0, (5.0, 5.0), _UP)
    assert np.isnan(out.force_n[60:64]).all()
    np.testing.assert_array_equal(out.cop_m[60:64], plate.cop_m[60:64])  # still a corrupt loaded frame, not swing
    assert out.loaded(_UP)[30:60].all() and out.loaded(_UP)[64:130].all()
