"""Marker protocol data and label mapping."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from musclecontrib.errors import MissingMarkerError, MuscleContribError
from musclecontrib.protocol import (
    available_protocols,
    load_protocol,
    read_label_mapping,
    rename_markers,
)
from musclecontrib.trial import Trial


def _trial(labels: tuple[str, ...]) -> Trial:
    return Trial(
        source=Path("lab.c3d"),
        point_rate_hz=100.0,
        marker_labels=labels,
        markers_m=np.zeros((3, len(labels), 3)),
        vertical=np.array([0.0, 0.0, 1.0]),
    )


def test_default_protocol_has_the_ior_labels() -> None:
    protocol = load_protocol()
    assert "ior" in available_protocols()
    right = protocol.required_labels("right")
    assert right[:4] == ("R_IAS", "L_IAS", "R_IPS", "L_IPS")
    for label in ("R_FTC", "R_FLE", "R_FME", "R_FAX", "R_TTC", "R_FAL", "R_TAM", "R_FCC", "R_FM1", "R_FM5"):
        assert label in right
    assert "R_FM2" not in right  # optional: the forefoot is built from FM1 and FM5
    assert "R_FM2" in protocol.segment_markers("foot", "right")
    assert "first and fifth" in protocol.substitute("foot", "second_metatarsal_head")
    left = protocol.required_labels("left")
    assert "L_FLE" in left and "R_FLE" not in left
    assert protocol.label("foot", "calcaneus", "left") == "L_FCC"


def test_check_lists_every_missing_marker() -> None:
    protocol = load_protocol()
    labels = tuple(label for label in protocol.required_labels("right") if label not in ("R_FLE", "R_FCC"))
    with pytest.raises(MissingMarkerError, match=r"lab\.c3d.*R_FLE, R_FCC"):
        protocol.check(_trial(labels), "right")
    protocol.check(_trial(protocol.required_labels("right")), "right")


def test_mapping_files_rename_labels(tmp_path: Path) -> None:
    csv_file = tmp_path / "map.csv"
    csv_file.write_text("file_label,protocol_label\nRKNE,R_FLE\n# comment\nRHEE,R_FCC\n")
    json_file = tmp_path / "map.json"
    json_file.write_text('{"RKNE": "R_FLE"}')
    assert read_label_mapping(csv_file) == {"RKNE": "R_FLE", "RHEE": "R_FCC"}
    assert read_label_mapping(json_file) == {"RKNE": "R_FLE"}
    renamed = rename_markers(_trial(("RKNE", "RHEE", "X")), read_label_mapping(csv_file))
    assert renamed.marker_labels == ("R_FLE", "R_FCC", "X")


def test_mapping_errors_are_clear(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b,c\n")
    with pytest.raises(MuscleContribError, match="bad.csv: line 1"):
        read_label_mapping(bad)
    with pytest.raises(MuscleContribError, match="two markers the label 'R_FLE'"):
        rename_markers(_trial(("RKNE", "R_FLE")), {"RKNE": "R_FLE"})
    with pytest.raises(MuscleContribError, match="unknown marker protocol"):
        load_protocol("no-such-protocol")


def test_labels_differing_only_in_case_are_matched() -> None:
    protocol = load_protocol()
    trial = _trial(("r_ias", "L_IAS", "l_ias", "R_fle", "c7"))
    matched = protocol.match_case(trial)
    # l_ias is not renamed: L_IAS is already there; c7 is no protocol label.
    assert matched.marker_labels == ("R_IAS", "L_IAS", "l_ias", "R_FLE", "c7")
    assert any(
        "2 marker label(s) matched to the ior protocol without case: r_ias → R_IAS, R_fle → R_FLE" in n
        for n in matched.notes
    )
    assert protocol.select(trial).marker_labels == ("R_IAS", "L_IAS", "R_FLE")
    exact = _trial(("R_IAS", "L_IAS"))
    assert protocol.match_case(exact) is exact


def test_lower_case_schreiber_trial_analyses_as_the_original(schreiber_walk: Path, schreiber_static: Path) -> None:
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import run_kinematics

    def lower(trial: Trial) -> Trial:
        return trial.replace(marker_labels=tuple(label.lower() for label in trial.marker_labels))

    original = run_kinematics(read_trial(schreiber_walk), static=read_trial(schreiber_static))
    renamed = run_kinematics(lower(read_trial(schreiber_walk)), static=lower(read_trial(schreiber_static)))
    np.testing.assert_array_equal(renamed.result.q, original.result.q)


def test_a_file_of_another_protocol_is_pointed_to_it(pig_walk: Path) -> None:
    """A Plug-in-Gait file analysed with the default (IOR) protocol: the error names the
    packaged protocol whose every landmark it has."""
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import run_kinematics

    with pytest.raises(
        MissingMarkerError,
        match=r"the ior protocol needs markers.*the file has every landmark of the "
        r"plug-in-gait protocol for the right limb: add --protocol plug-in-gait",
    ):
        run_kinematics(read_trial(pig_walk, sex="female"))


# ------------------------------------------------------------------ opensim-gait2392
def test_opensim_gait2392_protocol_fits_the_static_trc(opensim_folder) -> None:
    from musclecontrib.io import read_trial

    protocol = load_protocol("opensim-gait2392")
    assert protocol.side_prefix == {"right": "R.", "left": "L."}
    assert protocol.static_only_labels("right") == ("R.Knee.Lat", "R.Knee.Med", "R.Ankle.Lat", "R.Ankle.Med")
    static = read_trial(opensim_folder / "subject01_static.trc")
    walk = read_trial(opensim_folder / "subject01_walk1.trc")
    for side in ("right", "left"):
        assert protocol.missing_required(static, side) == []
        # the walking trial lacks exactly the static-only landmarks (V.Sacral stands for the PSIS)
        assert protocol.missing_required(walk, side) == list(protocol.static_only_labels(side))
    with pytest.raises(
        MissingMarkerError,
        match=r"takes R\.Knee\.Lat, .*R\.Ankle\.Med from the static trial only: give the static trial with --static",
    ):
        protocol.check(walk, "right")


def test_static_only_must_name_a_landmark(tmp_path) -> None:
    import json

    data = json.loads(
        (Path(load_protocol.__code__.co_filename).parent / "data" / "protocols" / "opensim-gait2392.json").read_text()
    )
    data["static_only"] = {"thigh": ["knee_centre"]}
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    with pytest.raises(
        MuscleContribError, match=r"p\.json: static-only landmark 'knee_centre' is not a thigh landmark"
    ):
        load_protocol(path)
