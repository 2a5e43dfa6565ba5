"""Plug-in-Gait / CGM joint-centre rules and the packaged protocol."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from musclecontrib.errors import MissingSubjectDataError
from musclecontrib.io import read_trial
from musclecontrib.model.plug_in_gait import (
    asis_trochanter_distance_m,
    chord_joint_centre,
    davis_hip_offsets_m,
    pig_landmarks,
    virtual_pair,
)
from musclecontrib.protocol import (
    SubjectMeasurements,
    load_protocol,
    subject_measurements,
)

PIG = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "c3d_corpus"
WALK = PIG / "PiG__PiG_Motion-FlatFoot-Full.c3d"
STATIC = PIG / "PiG__PiG_Calibration-FlatFoot-Full.c3d"
needs_pig = pytest.mark.skipif(not WALK.is_file(), reason="Plug-in-Gait pair of ../shared/data/c3d_corpus absent")


def test_chord_function_geometry() -> None:
    rng = np.random.default_rng(1)
    wand, hip, knee_marker = rng.normal(size=(3, 20, 3))
    delta = 0.06
    hip = knee_marker + 0.4 * (hip - knee_marker) / np.linalg.norm(hip - knee_marker, axis=1, keepdims=True)
    centre = chord_joint_centre(wand, hip, knee_marker, delta)
    assert np.allclose(np.linalg.norm(centre - knee_marker, axis=1), delta)
    assert np.allclose(np.sum((hip - centre) * (knee_marker - centre), axis=1), 0.0, atol=1e-12)  # right angle
    normal = np.cross(wand - knee_marker, hip - knee_marker)
    assert np.allclose(np.sum((centre - knee_marker) * normal, axis=1), 0.0, atol=1e-12)  # in the plane
    # on the side of the line hip–marker away from the wand
    e1 = (hip - knee_marker) / np.linalg.norm(hip - knee_marker, axis=1, keepdims=True)

    def off(p: np.ndarray) -> np.ndarray:
        return (p - knee_marker) - np.sum((p - knee_marker) * e1, axis=1, keepdims=True) * e1

    assert (np.sum(off(centre) * off(wand), axis=1) < 0).all()


def test_virtual_pair_is_centred_on_the_joint() -> None:
    centre = np.zeros((1, 3))
    lateral, medial = virtual_pair(centre, np.array([[0.0, 0.0, 0.06]]), 0.1)
    assert np.allclose(lateral, [[0, 0, 0.05]]) and np.allclose(medial, [[0, 0, -0.05]])


def test_davis_offsets_by_hand() -> None:
    # LL 800 mm, ASIS 200 mm, AT by the regression, radius 7 mm (numbers of the PiG file)
    at = asis_trochanter_distance_m(0.8)
    assert at == pytest.approx((0.1288 * 800 - 48.56) / 1000)
    c = 0.115 * 800 - 15.3
    x = c * np.cos(0.5) * np.sin(0.314) - (1000 * at + 7) * np.cos(0.314)
    up = -(1000 * at + 7) * np.sin(0.314) - c * np.cos(0.5) * np.cos(0.314)
    lateral = 100 - c * np.sin(0.5)
    assert davis_hip_offsets_m(0.8, 0.2, at, 0.007, "right") * 1000 == pytest.approx([x, up, lateral])
    assert davis_hip_offsets_m(0.8, 0.2, at, 0.007, "left")[2] == pytest.approx(-lateral / 1000)


def test_missing_widths_are_named(schreiber_static: Path) -> None:
    with pytest.raises(MissingSubjectDataError, match=r"RKNEEWIDTH \(--knee-width\).*LANKLEWIDTH \(--ankle-width\)"):
        subject_measurements(read_trial(schreiber_static))
    given = subject_measurements(read_trial(schreiber_static), leg_length_m=0.85, knee_width_m=0.1, ankle_width_m=0.07)
    assert given.knee_width_m == {"right": 0.1, "left": 0.1} and given.source == "options"
    with pytest.raises(MissingSubjectDataError, match="unit"):
        subject_measurements(read_trial(schreiber_static), leg_length_m=850, knee_width_m=0.1, ankle_width_m=0.07)


def test_packaged_protocol() -> None:
    protocol = load_protocol("plug-in-gait")
    assert protocol.kind == "plug-in-gait"
    assert protocol.required_labels("left") == (
        "RASI",
        "LASI",
        "RPSI",
        "LPSI",
        "LTHI",
        "LKNE",
        "LTIB",
        "LANK",
        "LHEE",
        "LTOE",
    )
    assert protocol.alternative_label("pelvis", "psis_left", "right") == "SACR"


@needs_pig
def test_joint_centres_match_the_files_own_plug_in_gait_outputs() -> None:
    """Our CGM rules against the file's Plug-in-Gait outputs: RFEP (hip), RFEO (knee),
    RTIO (ankle). Measured 1.0, 1.0 and 1.0 mm (mean over frames)."""
    trial = read_trial(WALK)
    measurements = subject_measurements(trial)
    assert measurements.knee_width_m["right"] == pytest.approx(0.105)
    assert measurements.inter_asis_m == pytest.approx(0.1999, abs=1e-4)
    m = trial.marker
    marks = pig_landmarks(
        (m("RASI"), m("LASI"), m("RPSI"), m("LPSI")),
        m("RTHI"),
        m("RKNE"),
        m("RTIB"),
        m("RANK"),
        measurements,
        measurements.inter_asis_m,
    )
    for ours, theirs in ((marks.hip_right, "RFEP"), (marks.knee, "RFEO"), (marks.ankle, "RTIO")):
        assert np.nanmean(np.linalg.norm(ours - m(theirs), axis=1)) < 0.002, theirs


@needs_pig
def test_static_measurements_and_sacrum_alternative() -> None:
    static = read_trial(STATIC)  # PROCESSING is defined twice in this file
    assert subject_measurements(static).ankle_width_m["left"] == pytest.approx(0.055)
    assert SubjectMeasurements(
        leg_length_m={"right": 1.0}, knee_width_m={}, ankle_width_m={}
    ).mirrored().leg_length_m == {"left": 1.0}


@pytest.fixture(scope="module")
def pig_kinematics():
    from musclecontrib.pipeline import run_kinematics
    from musclecontrib.stage_data import KinematicsSettings

    walk = read_trial(WALK, sex="female")  # the file has no sex: an assumption
    settings = KinematicsSettings(side="left", protocol="plug-in-gait", ankle="universal", hip_centre="harrington")
    return run_kinematics(walk, static=read_trial(STATIC), settings=settings)


@needs_pig
def test_plug_in_gait_pair_kinematics_with_and_without_static(pig_kinematics) -> None:
    from musclecontrib.pipeline import run_kinematics
    from musclecontrib.stage_data import KinematicsSettings

    assert pig_kinematics.result.converged.all()
    assert np.nanmean(pig_kinematics.result.marker_rms_m) < 0.015  # measured 10.0 mm
    assert set(pig_kinematics.subject.virtual_landmarks_n["thigh"]) == {"lateral_epicondyle", "medial_epicondyle"}
    assert "RKNE" in pig_kinematics.result.marker_labels  # the left limb, mirrored
    from musclecontrib.analysis import kinematics_summary

    report = kinematics_summary(pig_kinematics)  # ... but reported under the file's labels
    assert {"LKNE", "LTHI", "LTIB"} <= set(report["marker_rms_mm"]["per_marker"]) and "RKNE" not in report[
        "marker_rms_mm"
    ]["per_marker"]
    assert all(c["marker_rms_mm"]["worst_marker"].startswith(("L", "R")) for c in report["cycles"])
    assert not any(
        c["marker_rms_mm"]["worst_marker"] in ("RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE") for c in report["cycles"]
    )
    assert pig_kinematics.landmarks.measurements["knee_width_mm"]["right"] == 105.0
    alone = run_kinematics(
        read_trial(WALK, sex="female"), settings=KinematicsSettings(side="left", protocol="plug-in-gait")
    )
    assert alone.result.converged.all()


@needs_pig
def test_plug_in_gait_pair_analysis(pig_kinematics) -> None:
    """The PiG pair's left stance (the right heel is off plate 1). With the universal
    ankle and the Harrington hip: 0 failed QP frames, tibiofemoral peak 4.40 BW
    (docs/protocols.md has the other variants, including the defaults' 59 failures)."""
    from musclecontrib.pipeline import run_static_optimisation
    from musclecontrib.results import peaks_bw, static_dataset
    from musclecontrib.settings import AnalysisSettings

    settings = AnalysisSettings(kinematics=pig_kinematics.settings)
    dyn = run_static_optimisation(pig_kinematics, settings)
    assert dyn.result.failed_frames.size == 0
    peak = peaks_bw(static_dataset(dyn, settings))["tibiofemoral_total"]["value"]
    assert 1.5 <= peak <= 5.0


def test_cli_names_the_missing_measurements(schreiber_walk: Path) -> None:
    from click.testing import CliRunner

    from musclecontrib.cli import app

    result = CliRunner().invoke(app, ["kinematics", str(schreiber_walk), "--protocol", "plug-in-gait"])
    assert result.exit_code == 2
    assert "RKNEEWIDTH (--knee-width)" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(
        app,
        [
            "kinematics",
            str(schreiber_walk),
            "--protocol",
            "plug-in-gait",
            "--knee-width",
            "0.1",
            "--ankle-width",
            "0.07",
            "--hip-centre",
            "davis",
        ],
    )
    assert result.exit_code == 2 and "--hip-centre" in result.output
    result = CliRunner().invoke(
        app,
        [
            "kinematics",
            str(schreiber_walk),
            "--protocol",
            "plug-in-gait",
            "--knee-width",
            "0.1",
            "--ankle-width",
            "0.07",
        ],
    )
    assert result.exit_code == 2 and "RASI" in result.output  # now the markers are what is missing


@needs_pig
def test_plug_in_gait_asis_from_the_static_trial(pig_kinematics) -> None:
    from dataclasses import replace

    from musclecontrib.pipeline import run_kinematics

    walk = read_trial(WALK, sex="female")
    # LASI is removed, and with it the Vicon model's pelvis points (PELO/PELA/PELL/PELP:
    # the pelvis axes Plug-in-Gait computed from the real LASI). Since the markers the
    # protocol does not name are given to segments (issue 20.2, commit 2481d1b), PELA and
    # PELP would join the pelvis fit and leak the hidden marker (3.9 mm mean error with
    # them); the test is about rebuilding LASI from the markers actually worn.
    hidden = ("LASI", "PELO", "PELA", "PELL", "PELP")
    keep = [k for k, label in enumerate(walk.marker_labels) if label not in hidden]
    reduced = walk.replace(marker_labels=tuple(walk.marker_labels[k] for k in keep), markers_m=walk.markers_m[:, keep])
    kin = run_kinematics(reduced, static=read_trial(STATIC), settings=replace(pig_kinematics.settings))
    [fit] = kin.landmarks.reconstructed
    # T10 (worn; rigid with the pelvis within RIGID_TOLERANCE_M on this trial) is given to
    # the pelvis by the cluster assignment; before it: {"RASI", "RPSI", "LPSI"}
    assert fit.labels == ("LASI",) and set(fit.points) == {"RASI", "RPSI", "LPSI", "T10"}
    # mirrored left limb: the file's LASI is RASI in the analysed trial
    error = np.linalg.norm(kin.trial.marker("RASI") - pig_kinematics.trial.marker("RASI"), axis=1)
    # measured: 7.3 mm mean (max 17.4) (before the cluster assignment: 7.1 mm, max 17.9)
    assert np.nanmean(error) < 0.015
    # measured: one frame of 315 (frame 60, in swing of the first left cycle, not the
    # analysed stance) does not converge
    assert kin.result.failed_frames.size <= 1


@needs_pig
def test_right_limb_without_a_plate_cycle_points_to_the_left() -> None:
    """The pair's right stance is off its plate's edge: the error says the left foot has
    a full cycle on a plate and how to analyse it."""
    from musclecontrib.errors import NoContactError
    from musclecontrib.pipeline import run_kinematics, run_static_optimisation
    from musclecontrib.stage_data import KinematicsSettings

    settings = KinematicsSettings(side="right", protocol="plug-in-gait")
    kin = run_kinematics(read_trial(WALK, sex="female"), static=read_trial(STATIC), settings=settings)
    with pytest.raises(
        NoContactError,
        match=r"no full right cycle.*the left foot has 1 full cycle\(s\) on a plate: "
        r"analyse it with --side left",
    ):
        run_static_optimisation(kin)
