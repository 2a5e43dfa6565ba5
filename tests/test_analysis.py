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
    np.testing.assert_allclose(pool_lines(values, pooling), np.column_stack([values[:, 0] + values[:, 1], values[:, 2]]))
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
        "right", "left", "right", "left", None, None,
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
    spelled = {"R Tibialis Anterior": "tibialis_anterior", "L.Vastus-Lateralis": "vastus_lateralis",
               "L_ST": "semitendinosus", "R_PE": "peroneus_longus", "TFL_r": "tensor_fasciae_latae",
               "R_GL": None, "GM": None}  # ambiguous abbreviations are not guessed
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
