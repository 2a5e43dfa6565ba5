"""Pooling, cycle statistics, peaks and EMG concordance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from musclecontrib.analysis import (
    CONCORDANCE_PHASES,
    cycle_mean_sd,
    emg_concordance,
    emg_muscle,
    load_emg_mapping,
    phase_activity,
    pool_lines,
    signed_extreme,
    stance_peaks,
)


def test_pooling_and_statistics() -> None:
    values = np.arange(12.0).reshape(4, 3)
    pooling = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(
        pool_lines(values, pooling), np.column_stack([values[:, 0] + values[:, 1], values[:, 2]])
    )
    mean, sd = cycle_mean_sd(np.stack([np.zeros(5), 2 * np.ones(5)]))
    np.testing.assert_allclose(mean, 1.0)
    np.testing.assert_allclose(sd, np.sqrt(2.0))
    assert signed_extreme(np.array([1.0, -3.0, 2.0, np.nan])) == -3.0


def test_stance_peaks_find_the_two_humps() -> None:
    pct = np.linspace(0, 100, 101)
    curve = np.exp(-0.5 * ((pct - 15) / 5) ** 2) + 1.5 * np.exp(-0.5 * ((pct - 48) / 5) ** 2)
    (p1, v1), (p2, v2) = stance_peaks(curve, 60.0)
    assert (p1, p2) == (15.0, 48.0)
    assert v2 == pytest.approx(1.5, abs=1e-3)


def test_phase_activity_and_concordance_known_answer() -> None:
    pct = np.linspace(0, 100, 101)
    burst_a = ((pct >= 10) & (pct < 30)).astype(float)  # phase 2 only
    burst_b = ((pct >= 60) & (pct < 73)).astype(float)  # phase 5 only
    activity = phase_activity(np.column_stack([burst_a, burst_b]))
    assert activity.shape == (len(CONCORDANCE_PHASES), 2)
    assert list(np.flatnonzero(activity[:, 0])) == [1]
    assert list(np.flatnonzero(activity[:, 1])) == [4]
    # Same activity: 100 %. Muscle 2 estimated active in phase 4 instead of 5: 2 of 7 cells disagree.
    overall, per = emg_concordance(np.column_stack([burst_a, burst_b]), np.column_stack([burst_a, burst_b]))
    assert overall == 100.0
    shifted = ((pct >= 50) & (pct < 60)).astype(float)
    overall, per = emg_concordance(np.column_stack([burst_a, shifted]), np.column_stack([burst_a, burst_b]))
    np.testing.assert_allclose(per, [100.0, 100.0 * 5 / 7])
    assert overall == pytest.approx(100.0 * 12 / 14)


def test_emg_mapping() -> None:
    mapping = load_emg_mapping()
    assert emg_muscle("R_tibialis_anterior", mapping) == "tibialis_anterior"
    assert emg_muscle("medgas", mapping) == "gastrocnemius_medialis"
    assert emg_muscle("L_Soleus", mapping) == "soleus"
    assert emg_muscle("R_unknown", mapping) is None


def test_concordance_on_the_papers_participant(tmp_path: Path, moissenet_gait: Path, moissenet_emg: Path) -> None:
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation
    from musclecontrib.results import concordance, static_dataset

    trial = read_trial(moissenet_gait, emg_path=moissenet_emg)
    kin = run_kinematics(trial)
    dyn = run_static_optimisation(kin)
    result = concordance(dyn, static_dataset(dyn, AnalysisSettings()))
    assert result is not None and len(result["per_muscle"]) == 8
    # Measured 66.1 % (paper: 68.6 ± 4.7 %); a value far from it would mean a broken
    # mapping or phase definition.
    assert 50.0 <= result["mean"] <= 90.0


def test_pooled_mean_sd_equals_the_sd_of_all_cycles() -> None:
    from musclecontrib.analysis import pooled_mean_sd

    rng = np.random.default_rng(3)
    trials = [rng.normal(size=(n, 5, 2)) + k for k, n in enumerate((1, 3, 4))]  # cycles × points × channels
    means = np.stack([t.mean(axis=0) for t in trials])
    sds = np.stack([t.std(axis=0, ddof=1) if len(t) > 1 else np.zeros((5, 2)) for t in trials])
    mean, sd = pooled_mean_sd(means, sds, [len(t) for t in trials])
    everything = np.concatenate(trials)
    np.testing.assert_allclose(mean, everything.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(sd, everything.std(axis=0, ddof=1), atol=1e-12)
    one_mean, one_sd = pooled_mean_sd(means[:1], sds[:1], [1])
    assert np.all(one_sd == 0.0) and np.array_equal(one_mean, means[0])
    with pytest.raises(ValueError):
        pooled_mean_sd(means, sds, [1, 0, 2])


def test_stance_peaks_of_a_window_whose_frames_all_failed_are_nan() -> None:
    """A second-peak window with no solved frame gives NaN (null in summary.json), not
    the value of a frame outside the window."""
    from musclecontrib.analysis import stance_peaks

    series = np.linspace(0.0, 1.0, 101)
    series[30:61] = np.nan
    (p1, v1), (p2, v2) = stance_peaks(series, 60.0)
    assert p1 == 29.0 and v1 == pytest.approx(0.29)
    assert np.isnan(p2) and np.isnan(v2)


def test_emg_channels_of_the_analysed_limb_only() -> None:
    from musclecontrib.analysis import emg_channel_side, limb_emg_channels, load_emg_mapping

    mapping = load_emg_mapping()
    muscles = ["soleus", "tibialis_anterior", "rectus_femoris"]
    assert [emg_channel_side(x) for x in ("R_soleus", "L.Quads", "RightSoleus", "soleus_l", "rf", "soleus")] == [
        "right",
        "left",
        "right",
        "left",
        None,
        None,
    ]
    pairs, why = limb_emg_channels(["R_soleus", "L_soleus", "L_tibant"], mapping, muscles)
    assert pairs == [("R_soleus", "soleus")] and why is None
    # a left limb, mirrored: the right leg's channels now read L_ and must not be used
    pairs, why = limb_emg_channels(["L_soleus", "L_tibant"], mapping, muscles, limb="left")
    assert pairs == [] and "no EMG channel of the left leg" in why
    # channels naming no side: a one-leg recording (the authors' emg.mat)
    pairs, why = limb_emg_channels(["soleus", "rf"], mapping, muscles)
    assert pairs == [("soleus", "soleus"), ("rf", "rectus_femoris")] and why is None
    assert limb_emg_channels([], mapping, muscles)[1] == "the trial has no EMG"


def test_schreiber_left_limb_has_no_concordance_from_right_leg_emg(schreiber_walk: Path) -> None:
    """The Schreiber trial's eight EMG channels are on the right leg: a left-limb
    analysis reports no concordance, and why (it reported 41.1 % from the right leg)."""
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings, KinematicsSettings, run_kinematics, run_static_optimisation
    from musclecontrib.results import concordance, concordance_note, static_dataset

    kin = run_kinematics(read_trial(schreiber_walk), settings=KinematicsSettings(side="left"))
    dyn = run_static_optimisation(kin)
    ds = static_dataset(dyn, AnalysisSettings(kinematics=KinematicsSettings(side="left")))
    assert all(label.startswith("L_") for label in kin.trial.emg_labels)  # mirrored labels
    assert concordance(dyn, ds, limb="left") is None
    note = concordance_note(dyn, ds, limb="left")
    assert note is not None and "left leg" in note
    right = run_static_optimisation(run_kinematics(read_trial(schreiber_walk)))
    result = concordance(right, static_dataset(right, AnalysisSettings()))
    assert result is not None and len(result["channels"]) == 8


def test_emg_labels_match_in_any_spelling() -> None:
    from musclecontrib.analysis import emg_muscle, load_emg_mapping

    mapping = load_emg_mapping()
    spelled = {
        "R Tibialis Anterior": "tibialis_anterior",
        "L.Vastus-Lateralis": "vastus_lateralis",
        "L_ST": "semitendinosus",
        "R_PE": "peroneus_longus",
        "TFL_r": "tensor_fasciae_latae",
        "R_GL": None,
        "GM": None,
    }  # ambiguous abbreviations are not guessed
    assert {label: emg_muscle(label, mapping) for label in spelled} == spelled


def test_a_user_mapping_is_read_in_the_same_spelling(tmp_path: Path) -> None:
    from musclecontrib.analysis import emg_muscle, load_emg_mapping

    path = tmp_path / "map.json"
    path.write_text('{"channels": {"Gastroc Lat": "gastrocnemius_lateralis"}}', encoding="utf-8")
    assert emg_muscle("L_GASTROC.LAT", load_emg_mapping(str(path))) == "gastrocnemius_lateralis"


def test_plates_are_numbered_as_inspect_numbers_them(schreiber_dyn) -> None:
    """Schreiber's right stance is on the file's first plate (inspect: plate1)."""
    from musclecontrib.analysis import kinematics_summary

    cycles = kinematics_summary(schreiber_dyn.kinematics)["cycles"]
    assert [c["plate"] for c in cycles] == [1]
    assert schreiber_dyn.cycles[0].plate_index == 0  # the API's index stays 0-based


# ------------------------------------------------------------------ stance peaks (issue 23)
_PCT = np.linspace(0.0, 100.0, 101)


def _hump(at: float, height: float, width: float = 5.0) -> np.ndarray:
    return height * np.exp(-0.5 * ((_PCT - at) / width) ** 2)


def test_curve_peaks_two_humps_in_stance_and_one_in_swing() -> None:
    from musclecontrib.analysis import curve_peaks

    found = curve_peaks(_hump(15, 1.0) + _hump(45, 0.8) + _hump(80, 0.3), 60.0)
    assert [p.percent for p in found.humps] == [15.0, 45.0]
    assert (found.first.percent, found.second.percent) == (15.0, 45.0)
    assert found.first.value == pytest.approx(1.0, abs=1e-3) and found.second.value == pytest.approx(0.8, abs=1e-2)
    assert found.first.edge is None and found.second.edge is None
    assert found.stance_extreme.percent == 15.0 and found.stance_end_index == 60
    assert found.swing_extreme.percent == 80.0 and found.swing_extreme.edge is None
    assert found.cycle_extreme.percent == 15.0


def test_curve_peaks_one_hump_has_no_second_peak() -> None:
    """A wiggle below the prominence criterion (10 % of the stance maximum) is no hump."""
    from musclecontrib.analysis import PEAK_PROMINENCE_FRACTION, curve_peaks

    curve = _hump(40, 2.0, width=12.0) + _hump(20, 0.05, width=2.0)
    found = curve_peaks(curve, 62.0)
    assert len(found.humps) == 1 and found.second is None
    assert found.first.percent == 40.0
    # The same wiggle made prominent enough is a hump.
    assert (
        len(
            curve_peaks(
                _hump(40, 2.0, width=12.0) + _hump(10, 2.0 * PEAK_PROMINENCE_FRACTION * 2, width=2.0), 62.0
            ).humps
        )
        == 2
    )


def test_curve_peaks_flags_peaks_at_the_edges() -> None:
    from musclecontrib.analysis import curve_peaks

    falling = np.exp(-_PCT / 10.0)  # largest at heel strike
    found = curve_peaks(falling, 60.0)
    assert found.stance_extreme.edge == "cycle_start" and found.first.edge == "cycle_start"
    rising = _PCT / 100.0  # still rising at foot-off and at the cycle's end
    found = curve_peaks(rising, 60.0)
    assert found.stance_extreme.index == 60 and found.stance_extreme.edge == "stance_end"
    assert found.swing_extreme.index == 100 and found.swing_extreme.edge == "cycle_end"
    assert found.cycle_extreme.edge == "cycle_end"
    found = curve_peaks(1.0 - _PCT / 100.0, 60.0)
    assert found.swing_extreme.index == 61 and found.swing_extreme.edge == "swing_start"


def test_curve_peaks_of_negative_and_sign_changing_forces() -> None:
    """Peaks are humps of |F|: a compression read as negative gives negative peaks, a
    braking then propulsive ground reaction one peak of each sign."""
    from musclecontrib.analysis import curve_peaks

    found = curve_peaks(-(_hump(12, 2.1) + _hump(55, 0.5)), 61.0)
    assert (found.first.value, found.second.value) == pytest.approx((-2.1, -0.5), abs=2e-2)
    grf = np.where(_PCT <= 61, -_hump(10, 0.2) + _hump(50, 0.19), 0.0)
    found = curve_peaks(grf, 61.0)
    assert found.first.percent == 10.0 and found.first.value < 0
    assert found.second.percent == 50.0 and found.second.value > 0
    assert found.swing_extreme is None  # zero in swing, as the ground reaction


def test_curve_peaks_rank_by_height_not_prominence() -> None:
    """Schreiber's tibiofemoral total: a heel-strike transient more prominent than the
    late hump, which stands on a falling slope; the two highest humps are kept."""
    from musclecontrib.analysis import curve_peaks

    curve = np.interp(
        _PCT,
        [0, 2, 4, 23, 40, 48, 56, 60, 66, 70, 100],
        [0.2, 0.68, 0.44, 1.68, 0.70, 0.84, 0.91, 0.84, 0.25, 0.02, 0.02],
    )
    found = curve_peaks(curve, 66.0)
    transient = next(p for p in found.humps if p.percent <= 3)
    late = next(p for p in found.humps if 50 <= p.percent <= 60)
    assert transient.prominence > late.prominence
    assert len(found.humps) == 3
    assert (found.first.percent, found.second.percent) == (23.0, 56.0) and found.second.index == late.index


def test_curve_peaks_ignore_failed_points() -> None:
    from musclecontrib.analysis import curve_peaks

    curve = _hump(15, 1.0) + _hump(45, 0.8)
    curve[40:50] = np.nan  # the second hump's frames failed
    found = curve_peaks(curve, 60.0)
    assert all(np.isfinite(p.value) for p in found.humps)
    assert found.first.percent == 15.0
    assert not any(40 <= p.index < 50 for p in found.humps)
    nothing = curve_peaks(np.full(101, np.nan), 60.0)
    assert nothing.first is None and nothing.stance_extreme is None and nothing.humps == ()
