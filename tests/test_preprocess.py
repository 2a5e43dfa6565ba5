"""Mirroring a left limb into a right limb."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from musclecontrib.preprocess import as_right_limb, mediolateral_axis, mirror_trial
from musclecontrib.trial import Event, ForcePlate, Subject, Trial


def _trial() -> Trial:
    rng = np.random.default_rng(0)
    labels = ("R_IAS", "L_IAS", "L_FLE", "CV7")
    markers = rng.normal(size=(5, 4, 3))
    markers[:, 0, 1] = -0.12  # R_IAS on -Y: the lab's Y is mediolateral
    markers[:, 1, 1] = 0.12
    plate = ForcePlate(
        name="plate1",
        force_n=rng.normal(size=(5, 3)),
        cop_m=rng.normal(size=(5, 3)),
        free_moment_nm=np.column_stack([np.zeros(5), np.zeros(5), rng.normal(size=5)]),
        corners_m=rng.normal(size=(4, 3)),
        threshold_n=20.0,
    )
    return Trial(
        source=Path("t.c3d"),
        point_rate_hz=100.0,
        marker_labels=labels,
        markers_m=markers,
        vertical=np.array([0.0, 0.0, 1.0]),
        plates=(plate,),
        events=(Event(0.1, "left", "foot_strike"),),
        subject=Subject(mass_kg=70.0, leg_length_m={"left": 0.8, "right": 0.9}),
    )


def test_mirror_reflects_the_mediolateral_axis_and_swaps_sides() -> None:
    trial = _trial()
    np.testing.assert_allclose(mediolateral_axis(trial), [0, 1, 0])
    mirrored = mirror_trial(trial)
    assert mirrored.marker_labels == ("L_IAS", "R_IAS", "R_FLE", "CV7")
    np.testing.assert_allclose(mirrored.markers_m[..., 1], -trial.markers_m[..., 1])
    np.testing.assert_allclose(mirrored.markers_m[..., [0, 2]], trial.markers_m[..., [0, 2]])
    plate, original = mirrored.plates[0], trial.plates[0]
    np.testing.assert_allclose(plate.force_n[:, 1], -original.force_n[:, 1])
    # The free moment about the vertical changes sense under a reflection.
    np.testing.assert_allclose(plate.free_moment_nm[:, 2], -original.free_moment_nm[:, 2])
    assert mirrored.events[0].side == "right"
    assert mirrored.subject.leg_length_m == {"right": 0.8, "left": 0.9}
    # Mirroring twice gives the trial back.
    twice = mirror_trial(mirrored)
    np.testing.assert_allclose(twice.markers_m, trial.markers_m)
    assert twice.marker_labels == trial.marker_labels
    assert as_right_limb(trial, "right") is trial


def test_mirror_swaps_every_way_an_emg_label_names_its_leg() -> None:
    """Only ``R_``/``L_`` swapped before: a left-limb analysis of ``Right TA``/``Left TA``
    channels then read the right leg's ``Right TA`` as its own."""
    from musclecontrib.analysis import limb_emg_channels, load_emg_mapping

    labels = ("Right TA", "Left TA", "soleus_l", "RightSoleus", "L.RF", "Pin 1")
    trial = _trial().replace(emg_labels=labels, emg_v=np.zeros((10, len(labels))))
    mirrored = mirror_trial(trial)
    assert mirrored.emg_labels == ("Left TA", "Right TA", "soleus_r", "LeftSoleus", "R.RF", "Pin 1")
    assert mirror_trial(mirrored).emg_labels == labels
    pairs, _ = limb_emg_channels(
        list(mirrored.emg_labels), load_emg_mapping(), ["tibialis_anterior", "soleus", "rectus_femoris"], limb="left"
    )
    # The lab's left-leg channels, under their mirrored names.
    assert pairs == [("Right TA", "tibialis_anterior"), ("soleus_r", "soleus"), ("R.RF", "rectus_femoris")]
