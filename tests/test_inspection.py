"""inspection: what any trial holds, without requiring a marker protocol."""

from __future__ import annotations

import dataclasses

import numpy as np

from musclecontrib.inspection import _gaps, format_inspection, inspect_trial, protocol_fit
from musclecontrib.protocol import load_protocol
from musclecontrib.synthetic import make_walking_trial


def test_complete_trial_fits_its_protocol() -> None:
    trial = make_walking_trial()
    report = inspect_trial(trial)
    assert report["best_protocol"] == "ior" and report["protocol_used"] == "ior"
    assert report["markers_missing"] == [] and report["analysis_needs"] == {"right": [], "left": []}
    assert len(report["cycles"]["right"]) == 3 and len(report["cycles"]["left"]) == 2
    assert report["plates"][0]["peak_vertical_bw"] > 0.9
    assert "protocol   ior (best)" in format_inspection(report)


def test_missing_foot_is_reported_not_raised() -> None:
    trial = make_walking_trial()
    left_foot = set(load_protocol("ior").segment_labels("foot", "left").values())
    keep = [i for i, label in enumerate(trial.marker_labels) if label not in left_foot]
    dropped = [label for i, label in enumerate(trial.marker_labels) if i not in keep]
    assert set(dropped) == left_foot
    trial = dataclasses.replace(
        trial, marker_labels=tuple(trial.marker_labels[i] for i in keep), markers_m=trial.markers_m[:, keep]
    )
    required = set(dropped) & set(load_protocol("ior").required_labels("left"))
    assert required  # the heel at least
    fit = protocol_fit(trial, load_protocol("ior"))
    assert fit["limbs"]["right"]["complete"] and not fit["limbs"]["left"]["complete"]
    assert set(fit["limbs"]["left"]["missing"]) == required and fit["fraction"] < 1.0
    assert fit["segments_missing"]["left"] == ["foot"] and fit["segments_missing"]["right"] == []
    report = inspect_trial(trial)
    assert set(report["markers_missing"]) == required
    assert report["analysis_needs"]["right"] == []
    assert any("foot markers" in need for need in report["analysis_needs"]["left"])
    assert len(report["cycles"]["right"]) == 3  # from the events, the left foot being unknown


def test_a_foot_missing_one_landmark_still_finds_its_contacts() -> None:
    trial = make_walking_trial()
    protocol = load_protocol("ior")
    foot = [
        label for label in protocol.segment_labels("foot", "left").values() if label in protocol.required_labels("left")
    ]
    gone = foot[-1]  # a required foot landmark other than the first (the heel)
    assert len(foot) > 1
    keep = [i for i, label in enumerate(trial.marker_labels) if label != gone]
    assert len(keep) == len(trial.marker_labels) - 1
    partial = dataclasses.replace(
        trial, marker_labels=tuple(trial.marker_labels[i] for i in keep), markers_m=trial.markers_m[:, keep]
    )
    report = inspect_trial(partial)
    assert report["markers_missing"] == [gone]
    assert report["plates"] == inspect_trial(trial)["plates"]  # the stance and its side
    assert report["plates"][0]["stance_side"] == ["right"]


def test_gaps_count_frames_and_longest_run_per_marker() -> None:
    trial = make_walking_trial()
    markers = trial.markers_m.copy()
    markers[10:15, 0] = np.nan  # 5 frames
    markers[40:42, 0] = np.nan  # 2 more: longest stays 5
    markers[:, 3] = np.nan  # never seen
    markers[-1, 5, 2] = np.nan  # one coordinate at the last frame
    gaps = _gaps(dataclasses.replace(trial, markers_m=markers))
    by_label = {row["label"]: row for row in gaps["worst"]}
    assert gaps["markers_with_gaps"] == 3
    assert by_label[trial.marker_labels[0]] == {
        "label": trial.marker_labels[0],
        "missing_frames": 7,
        "longest_gap_frames": 5,
    }
    assert by_label[trial.marker_labels[3]]["longest_gap_frames"] == trial.n_frames
    assert by_label[trial.marker_labels[5]]["missing_frames"] == 1
    assert gaps["markers_never_seen"] == [trial.marker_labels[3]]


def test_trial_without_markers_or_mass() -> None:
    trial = make_walking_trial()
    trial = dataclasses.replace(
        trial,
        marker_labels=(),
        markers_m=np.zeros((trial.n_frames, 0, 3)),
        subject=dataclasses.replace(trial.subject, mass_kg=None),
    )
    report = inspect_trial(trial)
    assert report["best_protocol"] is None and report["markers"]["count"] == 0
    assert report["plates"][0]["peak_vertical_bw"] is None and report["plates"][0]["stance"]
    for side in ("right", "left"):
        assert "no packaged protocol's landmark is in the file" in report["analysis_needs"][side]
        assert "the body mass (--mass)" in report["analysis_needs"][side]
    assert report["cycles"]["right"]  # from the events
    format_inspection(report)


def test_a_labs_own_protocol_file_is_inspected_and_its_missing_labels_named(tmp_path, schreiber_walk) -> None:
    """docs/protocols.md's step 4: a lab's file whose medial epicondyle label the trial
    lacks is shown first, and the needs line names the label of each side."""
    import json as _json
    from importlib import resources

    from musclecontrib.inspection import format_inspection, inspect_trial, read_for_inspection
    from musclecontrib.protocol import load_protocol

    data = _json.loads(resources.files("musclecontrib").joinpath("data/protocols/ior.json").read_text())
    data["name"] = "mylab"
    data["landmarks"]["thigh"]["medial_epicondyle"] = "{side}KNM"
    path = tmp_path / "mylab.json"
    path.write_text(_json.dumps(data))
    report = inspect_trial(read_for_inspection(schreiber_walk), load_protocol(str(path)))
    assert report["protocols"][0]["name"] == "mylab" and report["protocols"][0]["found"] == 22
    text = format_inspection(report)
    assert "right needs 1 landmark(s) of mylab: R_KNM" in text and "left needs 1 landmark(s) of mylab: L_KNM" in text
