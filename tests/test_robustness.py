"""Robustness to bad input: corrupt files, missing samples, mislabelled markers, bad
subject data, missing plate contact; and invariants under small perturbations.

Every bad input must end in a :class:`~musclecontrib.errors.MuscleContribError` whose
one-line message names the file and what is wrong (the CLI: exit status 2, no
traceback), and must leave nothing behind in the ``--out`` folder (no ``results.nc``,
``summary.json`` or ``.*.part`` file).
"""

from __future__ import annotations

import dataclasses
import json
import struct
from pathlib import Path

import hypothesis
import hypothesis.strategies as st
import numpy as np
import pytest
from click.testing import CliRunner

from musclecontrib.cli import app
from musclecontrib.contributions import closure_errors, compute_contributions
from musclecontrib.errors import (
    GapTooLongError,
    MissingSubjectDataError,
    MuscleContribError,
    NoContactError,
    TrialReadError,
)
from musclecontrib.io import read_trial
from musclecontrib.pipeline import (
    AnalysisSettings,
    KinematicsSettings,
    analyse,
    kinematics_summary,
    run_kinematics,
    run_static_optimisation,
)
from musclecontrib.protocol import load_protocol, rename_markers
from musclecontrib.signals import plate_contacts
from musclecontrib.trial import Subject, Trial

runner = CliRunner()

# Layout of the Schreiber walking trial (checked in `_layout`).
_N_MARKERS = 52
_N_FRAMES = 387


# ------------------------------------------------------------------------- helpers
def _assert_no_outputs(out: Path) -> None:
    """Nothing was written to ``out`` (it may exist, but holds no file at all)."""
    if out.exists():
        left = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
        assert left == [], f"partial outputs left in {out}: {left}"


def _assert_clean_cli_error(result, file_name: str, *words: str) -> None:
    """Exit status 2, one line on stderr naming the file (and ``words``), no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert isinstance(result.exception, SystemExit)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("musclecontrib: error: ")
    assert "Traceback" not in result.output
    assert file_name in lines[0], lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


def _assert_clean_error(error: BaseException, trial: Trial, *words: str) -> None:
    """A one-line MuscleContribError naming the trial's file and ``words``."""
    assert isinstance(error, MuscleContribError)
    message = str(error)
    assert "\n" not in message.strip(), message
    assert trial.source.name in message, message
    for word in words:
        assert word in message, (word, message)


def _run_analyse(path: Path, out: Path, *extra: str):
    return runner.invoke(app, ["analyse", str(path), "--out", str(out), "--json", *extra])


def _layout(data: bytes) -> tuple[int, int, int]:
    """Parameter-section start byte, data-section start byte, bytes per frame."""
    param_start = 512 * (data[0] - 1)
    data_start = 512 * (struct.unpack("<H", data[16:18])[0] - 1)
    frame_bytes = (len(data) - data_start) // _N_FRAMES
    assert (len(data) - data_start) % _N_FRAMES == 0
    return param_start, data_start, frame_bytes


def _flipped(data: bytes, index: int, mask: int = 0xFF) -> bytes:
    out = bytearray(data)
    out[index] ^= mask
    return bytes(out)


@pytest.fixture(scope="module")
def walk_bytes(schreiber_walk: Path) -> bytes:
    return schreiber_walk.read_bytes()


@pytest.fixture(scope="module")
def walk_trial(schreiber_walk: Path) -> Trial:
    return read_trial(schreiber_walk)


@pytest.fixture(scope="module")
def walk_baseline(walk_trial: Trial) -> dict:
    return kinematics_summary(run_kinematics(walk_trial))


def _with_nan(trial: Trial, label: str, frames: slice) -> Trial:
    markers = trial.markers_m.copy()
    markers[frames, trial.marker_labels.index(label)] = np.nan
    return trial.with_markers(markers)


# ----------------------------------------------------------- 1. truncated C3D files
TRUNCATIONS = {
    "empty": 0,
    "inside_header": 100,
    "header_only": 512,
    "inside_parameters": 1000,
    "end_of_parameters_minus_1": "data_start-1",
    "parameters_only": "data_start",
    "inside_first_frame": "data_start+700",
    "half": "half",
    "one_byte_short": "size-1",
}


def _truncation(data: bytes, where: int | str) -> int:
    _, data_start, _ = _layout(data)
    if isinstance(where, int):
        return where
    return {
        "data_start-1": data_start - 1,
        "data_start": data_start,
        "data_start+700": data_start + 700,
        "half": len(data) // 2,
        "size-1": len(data) - 1,
    }[where]


@pytest.mark.parametrize("where", TRUNCATIONS.values(), ids=TRUNCATIONS.keys())
def test_truncated_c3d_fails_cleanly_in_inspect(tmp_path: Path, walk_bytes: bytes, where: int | str) -> None:
    broken = tmp_path / "truncated.c3d"
    broken.write_bytes(walk_bytes[: _truncation(walk_bytes, where)])
    _assert_clean_cli_error(runner.invoke(app, ["inspect", str(broken)]), "truncated.c3d")
    with pytest.raises(TrialReadError, match="truncated.c3d"):
        read_trial(broken)


@pytest.mark.parametrize("where", ["inside_parameters", "parameters_only", "half", "one_byte_short"])
def test_truncated_c3d_fails_cleanly_in_analyse(tmp_path: Path, walk_bytes: bytes, where: str) -> None:
    broken = tmp_path / "truncated.c3d"
    broken.write_bytes(walk_bytes[: _truncation(walk_bytes, TRUNCATIONS[where])])
    out = tmp_path / "out"
    _assert_clean_cli_error(_run_analyse(broken, out), "truncated.c3d")
    _assert_no_outputs(out)


def test_truncation_message_says_how_many_frames_are_complete(tmp_path: Path, walk_bytes: bytes) -> None:
    _, data_start, frame_bytes = _layout(walk_bytes)
    broken = tmp_path / "short.c3d"
    broken.write_bytes(walk_bytes[: data_start + 100 * frame_bytes + 7])
    with pytest.raises(TrialReadError, match=r"short\.c3d.*387 frames.*only 100 complete frames"):
        read_trial(broken)


# ------------------------------------------------------------- 1. byte-flipped C3D
# Structural bytes: each flip makes the file inconsistent, so reading must fail.
HEADER_FLIPS = {
    "parameter_block": 0,
    "c3d_key": 1,
    "analog_samples_low": 4,
    "analog_samples_high": 5,
    "last_frame": 8,
    "data_start_low": 16,
    "data_start_high": 17,
}
PARAMETER_FLIPS = {  # offsets from the start of the parameter section
    "processor_type": 3,
    "first_name_length": 4,
    "first_group_id": 5,
    "first_name_char": 6,
    "first_name_middle": 8,
}


@pytest.mark.parametrize("index", HEADER_FLIPS.values(), ids=HEADER_FLIPS.keys())
def test_header_flip_fails_cleanly(tmp_path: Path, walk_bytes: bytes, index: int) -> None:
    broken = tmp_path / "flipped_header.c3d"
    broken.write_bytes(_flipped(walk_bytes, index))
    _assert_clean_cli_error(runner.invoke(app, ["inspect", str(broken)]), "flipped_header.c3d")


@pytest.mark.parametrize("offset", PARAMETER_FLIPS.values(), ids=PARAMETER_FLIPS.keys())
def test_parameter_flip_fails_cleanly(tmp_path: Path, walk_bytes: bytes, offset: int) -> None:
    param_start, _, _ = _layout(walk_bytes)
    broken = tmp_path / "flipped_parameters.c3d"
    broken.write_bytes(_flipped(walk_bytes, param_start + offset))
    _assert_clean_cli_error(runner.invoke(app, ["inspect", str(broken)]), "flipped_parameters.c3d")


def test_parameter_block_count_flip_is_read_as_the_original(
    tmp_path: Path, walk_bytes: bytes, walk_trial: Trial
) -> None:
    """A wrong block count (the section then overlaps the data, as some writers leave
    it) is a doubt, not a refusal: the records are linked, so both readers read it."""
    param_start, _, _ = _layout(walk_bytes)
    broken = tmp_path / "flipped_blocks.c3d"
    broken.write_bytes(_flipped(walk_bytes, param_start + 2))
    trial = read_trial(broken)
    np.testing.assert_array_equal(trial.markers_m, walk_trial.markers_m)
    assert any("inside the declared parameter section" in note for note in trial.notes)


@pytest.mark.parametrize("index", [2, 3], ids=["marker_count_low", "marker_count_high"])
def test_header_marker_count_flip_is_read_as_the_original(
    tmp_path: Path, walk_bytes: bytes, walk_trial: Trial, index: int
) -> None:
    """The header's marker count disagreeing with POINT:USED: POINT:USED wins, as ezc3d
    resolves it (the frames are laid out with it), and the trial's notes say so."""
    broken = tmp_path / "flipped_count.c3d"
    broken.write_bytes(_flipped(walk_bytes, index))
    trial = read_trial(broken)
    np.testing.assert_array_equal(trial.markers_m, walk_trial.markers_m)
    assert any("POINT:USED used (as ezc3d)" in note for note in trial.notes)


def test_parameter_value_flip_fails_cleanly(tmp_path: Path, walk_bytes: bytes) -> None:
    """POINT:USED changed from 52: the header and the parameters disagree."""
    param_start, data_start, _ = _layout(walk_bytes)
    section = walk_bytes[param_start:data_start]
    # Record layout: name length, group id, name, 2-byte offset, type, n dims, dims, data.
    at = section.find(b"USED")
    while at >= 0:
        type_at = at + 4 + 2
        if section[type_at] == 2 and section[type_at + 1] == 0:  # an int16 scalar
            value = struct.unpack("<h", section[type_at + 2 : type_at + 4])[0]
            if value == _N_MARKERS:
                break
        at = section.find(b"USED", at + 1)
    assert at >= 0, "POINT:USED not found"
    broken = tmp_path / "flipped_used.c3d"
    broken.write_bytes(_flipped(walk_bytes, param_start + at + 8, 0x01))
    _assert_clean_cli_error(runner.invoke(app, ["inspect", str(broken)]), "flipped_used.c3d", "POINT:USED")
    out = tmp_path / "out"
    _assert_clean_cli_error(_run_analyse(broken, out), "flipped_used.c3d")
    _assert_no_outputs(out)


@pytest.mark.parametrize("case", ["header", "parameters"])
def test_structural_flip_fails_cleanly_in_analyse(tmp_path: Path, walk_bytes: bytes, case: str) -> None:
    param_start, _, _ = _layout(walk_bytes)
    index = HEADER_FLIPS["data_start_low"] if case == "header" else param_start + PARAMETER_FLIPS["first_group_id"]
    broken = tmp_path / f"flipped_{case}.c3d"
    broken.write_bytes(_flipped(walk_bytes, index))
    out = tmp_path / "out"
    _assert_clean_cli_error(_run_analyse(broken, out), broken.name)
    _assert_no_outputs(out)


def _data_flip_index(data: bytes, marker: int, frame: int, coordinate: int = 0) -> int:
    """Byte holding the sign and exponent of a float32 marker coordinate."""
    _, data_start, frame_bytes = _layout(data)
    return data_start + frame * frame_bytes + marker * 16 + coordinate * 4 + 3


DATA_FLIPS = {
    # marker index (file order: 16 is R_FLE, 26 CV7), frame, xor mask on the float's top
    # byte, and whether to run the (slower) analyse too
    "knee_marker_mid_stance_exponent": (16, 200, 0x7F, True),
    "knee_marker_mid_stance_sign": (16, 200, 0x80, False),
    "thorax_marker_first_frame": (26, 0, 0xFF, False),
    "knee_marker_last_frame": (16, _N_FRAMES - 1, 0xFF, False),
}


@pytest.mark.parametrize("case", DATA_FLIPS.values(), ids=DATA_FLIPS.keys())
def test_data_flip_never_gives_a_traceback(tmp_path: Path, walk_bytes: bytes, case: tuple[int, int, int, bool]) -> None:
    """A flip in the data leaves a readable file: success or a clear error, both fine."""
    marker, frame, mask, analyse = case
    broken = tmp_path / "flipped_data.c3d"
    broken.write_bytes(_flipped(walk_bytes, _data_flip_index(walk_bytes, marker, frame), mask))
    inspected = runner.invoke(app, ["inspect", str(broken)])
    assert inspected.exit_code in (0, 2), inspected.exception
    if inspected.exit_code == 2:
        _assert_clean_cli_error(inspected, "flipped_data.c3d")
    if not analyse:
        return
    out = tmp_path / "out"
    result = _run_analyse(broken, out)
    if result.exit_code == 0:
        assert (out / "results.nc").is_file() and (out / "summary.json").is_file()
        assert not list(out.glob(".*.part"))
    else:
        _assert_clean_cli_error(result, "flipped_data.c3d")
        _assert_no_outputs(out)


def test_analog_data_flip_never_gives_a_traceback(tmp_path: Path, walk_bytes: bytes) -> None:
    """A flip in a force channel at mid-stance of plate 1."""
    _, data_start, frame_bytes = _layout(walk_bytes)
    index = data_start + 200 * frame_bytes + _N_MARKERS * 16 + 2 * 4 + 3  # channel 3 (Fz1), 1st sample
    broken = tmp_path / "flipped_analog.c3d"
    broken.write_bytes(_flipped(walk_bytes, index, 0x40))
    out = tmp_path / "out"
    result = _run_analyse(broken, out)
    if result.exit_code == 0:
        assert (out / "results.nc").is_file() and (out / "summary.json").is_file()
    else:
        _assert_clean_cli_error(result, "flipped_analog.c3d")
        _assert_no_outputs(out)


def test_pelvis_marker_flip_is_removed_as_a_spike_and_reported(tmp_path: Path, walk_bytes: bytes) -> None:
    """Flip of the x exponent of marker 0 (L_IAS) at frame 0: a one-sample glitch of
    about a metre. It is removed as a spike (frame 0 has no pelvis, so no kinematics;
    it lies outside the analysed cycle) and reported; nothing else is lost."""
    broken = tmp_path / "flipped_pelvis.c3d"
    broken.write_bytes(_flipped(walk_bytes, _data_flip_index(walk_bytes, 0, 0), 0xFF))
    out = tmp_path / "out"
    result = _run_analyse(broken, out)
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    spikes = summary["kinematics"]["marker_spikes"]
    assert [(s["marker"], s["first_frame"], s["last_frame"]) for s in spikes] == [("L_IAS", 0, 0)]
    assert spikes[0]["deviation_mm"] > 500.0
    assert summary["kinematics"]["failed_frames"] == [0]
    assert summary["qp"]["failed"] == []


def test_pelvis_marker_flip_without_despiking_names_file_and_markers(tmp_path: Path, walk_bytes: bytes) -> None:
    """The same glitch with spike removal off: the ASIS distance explodes and the error
    names the file and the marker."""
    broken = tmp_path / "flipped_pelvis.c3d"
    broken.write_bytes(_flipped(walk_bytes, _data_flip_index(walk_bytes, 0, 0), 0xFF))
    out = tmp_path / "out"
    trial = read_trial(broken)
    with pytest.raises(MuscleContribError) as caught:
        analyse(trial, None, AnalysisSettings(kinematics=KinematicsSettings(despike=False)), out)
    assert "flipped_pelvis.c3d" in str(caught.value) and "L_IAS" in str(caught.value)
    _assert_no_outputs(out)


# ---------------------------------------------------------------- 2. NaN markers
def test_required_marker_entirely_nan(tmp_path: Path, walk_trial: Trial) -> None:
    trial = _with_nan(walk_trial, "R_FLE", slice(None))
    out = tmp_path / "out"
    with pytest.raises(MuscleContribError) as caught:
        analyse(trial, None, AnalysisSettings(), out)
    _assert_clean_error(caught.value, trial)
    _assert_no_outputs(out)


def test_required_marker_entirely_nan_names_the_marker(walk_trial: Trial) -> None:
    trial = _with_nan(walk_trial, "R_FLE", slice(None))
    with pytest.raises(MuscleContribError) as caught:
        run_kinematics(trial)
    _assert_clean_error(caught.value, trial, "R_FLE")


def test_gap_longer_than_ten_frames_names_marker_and_frames(tmp_path: Path, walk_trial: Trial) -> None:
    trial = _with_nan(walk_trial, "R_FAL", slice(150, 166))  # 16 frames
    out = tmp_path / "out"
    with pytest.raises(GapTooLongError) as caught:
        analyse(trial, None, AnalysisSettings(), out)
    _assert_clean_error(caught.value, trial, "R_FAL", "150")
    _assert_no_outputs(out)


def test_a_longer_gap_is_filled_when_the_maximum_is_raised(walk_trial: Trial) -> None:
    """The message's remedy works: the same 16-frame gap with max_gap_frames=20 is filled
    (``--max-gap 20`` on the command line) and the kinematics converge."""
    trial = _with_nan(walk_trial, "R_FAL", slice(150, 166))
    kin = run_kinematics(trial, settings=KinematicsSettings(max_gap_frames=20))
    assert kin.result.converged.all()
    with pytest.raises(GapTooLongError, match=r"--max-gap FRAMES"):
        run_kinematics(trial)


def test_max_gap_option(schreiber_walk: Path) -> None:
    from click.testing import CliRunner

    from musclecontrib.cli import app

    result = CliRunner().invoke(app, ["kinematics", str(schreiber_walk), "--max-gap", "20", "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["settings"]["max_gap_frames"] == 20
    bad = CliRunner().invoke(app, ["kinematics", str(schreiber_walk), "--max-gap", "-1"])
    assert bad.exit_code == 2 and "--max-gap must be 0 or more frames" in bad.output


def test_gap_in_every_marker_longer_than_ten_frames(tmp_path: Path, walk_trial: Trial) -> None:
    markers = walk_trial.markers_m.copy()
    markers[180:192] = np.nan  # 12 frames, every marker
    trial = walk_trial.with_markers(markers)
    out = tmp_path / "out"
    with pytest.raises(GapTooLongError) as caught:
        analyse(trial, None, AnalysisSettings(), out)
    _assert_clean_error(caught.value, trial, "180")
    _assert_no_outputs(out)


def test_short_gap_in_every_marker_is_filled(walk_trial: Trial, walk_baseline: dict) -> None:
    """Five frames missing in every marker mid-trial: filled, every frame converges."""
    markers = walk_trial.markers_m.copy()
    markers[200:205] = np.nan
    kin = run_kinematics(walk_trial.with_markers(markers))
    assert np.all(np.isfinite(kin.result.q))
    assert kin.result.converged.all()
    assert np.max(kin.result.constraint_residual) < 1e-8
    summary = kinematics_summary(kin)
    assert summary["marker_rms_mm"]["mean"] < 1.2 * walk_baseline["marker_rms_mm"]["mean"]


# --------------------------------------------------------------- 3. swapped labels
@pytest.mark.parametrize("pair", [("R_FLE", "R_FAL"), ("R_FCC", "R_FM1")], ids=["knee_ankle", "heel_toe"])
def test_swapped_labels_are_not_silent(walk_trial: Trial, walk_baseline: dict, pair: tuple[str, str]) -> None:
    """Two swapped labels: an error, failed frames, or clearly larger residuals."""
    a, b = pair
    swapped = rename_markers(walk_trial, {a: b, b: a})
    try:
        summary = kinematics_summary(run_kinematics(swapped))
    except MuscleContribError as error:
        _assert_clean_error(error, swapped)
        return
    baseline = walk_baseline["marker_rms_mm"]
    worse = summary["marker_rms_mm"]["mean"] > 1.5 * baseline["mean"]
    assert summary["failed_frames"] or worse, (summary["marker_rms_mm"]["mean"], baseline["mean"])
    # The swapped markers are the ones that do not fit.
    per_marker = summary["marker_rms_mm"]["per_marker"]
    for label in (a, b):
        assert per_marker[label] > 3.0 * baseline["per_marker"][label], (label, per_marker[label])


# ----------------------------------------------------------------- 4. body mass
@pytest.mark.parametrize("mass", ["0", "-70", "nan"])
def test_bad_mass_on_the_command_line(tmp_path: Path, schreiber_walk: Path, mass: str) -> None:
    out = tmp_path / "out"
    result = _run_analyse(schreiber_walk, out, "--mass", mass)
    _assert_clean_cli_error(result, schreiber_walk.name, "mass")
    _assert_no_outputs(out)


def test_bad_mass_in_inspect(schreiber_walk: Path) -> None:
    result = runner.invoke(app, ["inspect", str(schreiber_walk), "--mass", "0"])
    _assert_clean_cli_error(result, schreiber_walk.name, "mass")


@pytest.mark.parametrize("mass", [None, 0.0, -65.0])
def test_missing_or_bad_mass_in_the_trial(tmp_path: Path, walk_trial: Trial, mass: float | None) -> None:
    trial = walk_trial.replace(subject=dataclasses.replace(walk_trial.subject, mass_kg=mass))
    out = tmp_path / "out"
    with pytest.raises(MissingSubjectDataError) as caught:
        analyse(trial, None, AnalysisSettings(), out)
    _assert_clean_error(caught.value, trial, "mass")
    _assert_no_outputs(out)


def test_missing_mass_in_a_toolbox_trial(tmp_path: Path, moissenet_gait: Path) -> None:
    trial = read_trial(moissenet_gait)
    trial = trial.replace(subject=Subject(height_m=trial.subject.height_m, sex=trial.subject.sex))
    out = tmp_path / "out"
    with pytest.raises(MissingSubjectDataError) as caught:
        analyse(trial, None, AnalysisSettings(), out)
    _assert_clean_error(caught.value, trial, "mass")
    _assert_no_outputs(out)


# -------------------------------------------------------------- 5. no plate contact
def _zeroed(plate):
    n = plate.force_n.shape[0]
    return dataclasses.replace(
        plate,
        force_n=np.zeros_like(plate.force_n),
        cop_m=np.full((n, 3), np.nan),
        free_moment_nm=np.full((n, 3), np.nan),
    )


def test_all_plates_zeroed(tmp_path: Path, walk_trial: Trial) -> None:
    trial = walk_trial.replace(plates=tuple(_zeroed(p) for p in walk_trial.plates))
    out = tmp_path / "out"
    with pytest.raises(NoContactError) as caught:
        analyse(trial, None, AnalysisSettings(), out)
    _assert_clean_error(caught.value, trial)
    _assert_no_outputs(out)


def test_right_foot_plate_zeroed_then_right_side_requested(tmp_path: Path, walk_trial: Trial) -> None:
    protocol = load_protocol()
    foot = {
        side: [protocol.label("foot", role, side) for role in protocol.landmarks["foot"]] for side in ("right", "left")
    }
    right = {c.plate_index for c in plate_contacts(walk_trial, foot_marker_labels=foot) if c.side == "right"}
    assert len(right) == 1
    plates = tuple(_zeroed(p) if k in right else p for k, p in enumerate(walk_trial.plates))
    trial = walk_trial.replace(plates=plates)
    contacts = plate_contacts(trial, foot_marker_labels=foot)
    assert contacts and all(c.side == "left" for c in contacts)  # a left-only trial now
    out = tmp_path / "out"
    with pytest.raises(NoContactError) as caught:
        analyse(trial, None, AnalysisSettings(), out)
    _assert_clean_error(caught.value, trial, "right")
    _assert_no_outputs(out)


def test_toolbox_trial_asked_for_the_left_side(tmp_path: Path, moissenet_gait: Path) -> None:
    out = tmp_path / "out"
    result = _run_analyse(moissenet_gait, out, "--side", "left")
    _assert_clean_cli_error(result, moissenet_gait.name, "right")
    _assert_no_outputs(out)


def test_toolbox_trial_with_zeroed_plate(tmp_path: Path, moissenet_gait: Path) -> None:
    trial = read_trial(moissenet_gait)
    trial = trial.replace(plates=tuple(_zeroed(p) for p in trial.plates))
    out = tmp_path / "out"
    try:
        data = analyse(trial, None, AnalysisSettings(), out)
    except MuscleContribError as error:
        _assert_clean_error(error, trial)
        _assert_no_outputs(out)
        return
    # If it runs, the foot must be in swing everywhere: no ground reaction analysed.
    pytest.fail(f"a trial without any plate load was analysed: {sorted(data)}")


# ------------------------------------------------------- 6. property-based invariants
class _Held:
    """A trial with a short repr (Hypothesis prints the test's arguments on failure)."""

    def __init__(self, trial: Trial) -> None:
        self.trial = trial

    def __repr__(self) -> str:
        return f"<trial {self.trial.source.name}>"


@pytest.fixture(scope="module")
def gait2(moissenet_gait: Path) -> _Held:
    return _Held(read_trial(moissenet_gait))


@hypothesis.settings(
    max_examples=5,
    deadline=None,
    suppress_health_check=[hypothesis.HealthCheck.too_slow, hypothesis.HealthCheck.function_scoped_fixture],
    derandomize=True,
    phases=[hypothesis.Phase.explicit, hypothesis.Phase.generate],  # no shrinking: ~1 s per example
)
@hypothesis.given(
    noise_m=st.floats(min_value=0.0, max_value=0.003),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
    grf_scale=st.floats(min_value=0.9, max_value=1.1),
)
def test_small_perturbations_keep_convergence_and_closure(
    gait2: _Held, noise_m: float, seed: int, grf_scale: float
) -> None:
    """Marker noise up to 3 mm and a ground reaction scaled by 0.9-1.1 (gait2.mat)."""
    trial = gait2.trial
    rng = np.random.default_rng(seed)
    segment_markers = {
        name: group + rng.uniform(-noise_m, noise_m, size=group.shape)
        for name, group in trial.segment_markers_m.items()
    }
    plates = tuple(
        dataclasses.replace(p, force_n=grf_scale * p.force_n, free_moment_nm=grf_scale * p.free_moment_nm)
        for p in trial.plates
    )
    trial = trial.replace(segment_markers_m=segment_markers, plates=plates)
    kin = run_kinematics(trial)
    assert kin.result.converged.all(), kin.result.failed_frames
    assert np.max(kin.result.constraint_residual) < 1e-8
    dyn = run_static_optimisation(kin)
    assert dyn.result.failed_frames.size == 0, dyn.result.failed_frames
    errors = closure_errors(compute_contributions(dyn), dyn)
    assert errors["frames_computed"] == dyn.frames.size
    assert len(errors["frames_not_computed"]) == 0
    assert errors["grf_max_abs_error_bw"] < 1e-6
    assert errors["lambda1_max_abs_error_bw"] < 1e-6


# ------------------------------------------- a summary that is never lost (issue 23)
def _strict_json(path: Path) -> dict:
    def refuse(token: str):
        raise ValueError(f"{path}: not JSON ({token})")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def test_failed_qp_frames_still_write_a_valid_summary(
    tmp_path: Path, walk_trial: Trial, schreiber_static: Path
) -> None:
    """R_FCC renamed in the walking trial only, with METHOD.md's ankle points (pinned:
    with the default ``auto`` no frame of this run fails, docs/default_choice.md): 14
    late-swing QP frames fail (329–342, infeasible at the ankle; their residual is inf).
    summary.json is written, valid JSON, lists them with their cause, and its maximum
    residual is the solved frames' one."""
    walk = rename_markers(walk_trial, {"R_FCC": "R_FCC_renamed"})
    settings = AnalysisSettings(kinematics=KinematicsSettings(side="right", ankle_points="method"))
    data = analyse(walk, read_trial(schreiber_static), settings, tmp_path)
    written = _strict_json(tmp_path / "summary.json")
    assert (tmp_path / "results.nc").is_file()
    failed = written["qp"]["failed"]
    assert failed == data["qp"]["failed"] and len(failed) > 0
    assert written["qp"]["infeasibility"] and all(run["why"] for run in written["qp"]["infeasibility"])
    residual = written["qp"]["max_equality_residual"]
    assert residual is not None and 0.0 <= residual <= settings.optimisation.equality_tolerance_n


def test_a_failing_summary_leaves_a_fallback_summary_beside_results(tmp_path: Path, monkeypatch) -> None:
    """Whatever goes wrong while the summary is computed, results.nc has its summary.json:
    the error, the frames and the settings."""
    import musclecontrib.results as results

    def broken(*args, **kwargs):
        raise RuntimeError("a summary bug")

    from musclecontrib.synthetic import make_walking_trial

    monkeypatch.setattr(results, "summary", broken)
    with pytest.raises(RuntimeError, match="a summary bug"):
        analyse(make_walking_trial(), None, AnalysisSettings(), tmp_path)
    written = _strict_json(tmp_path / "summary.json")
    assert (tmp_path / "results.nc").is_file()
    assert written["summary_error"] == "RuntimeError: a summary bug"
    assert written["qp"]["frames"] > 0 and written["settings"] == AnalysisSettings().to_dict()


def test_a_long_gap_outside_the_cycle_cuts_the_trial_instead_of_stopping_it(
    tmp_path: Path, walk_trial: Trial, walk_baseline: dict
) -> None:
    """R_FAL missing for 30 frames before the right cycle (1.33–3.81 s): the cycle is
    analysed on the stretch after the gap; the summary names the gap and the window, and
    keeps the file's times."""
    trial = _with_nan(walk_trial, "R_FAL", slice(40, 70))
    data = analyse(trial, None, AnalysisSettings(), tmp_path)
    window = data["kinematics"]["window"]
    assert window["frames"] == [70, trial.n_frames - 1] and window["frame_offset"] == 70
    assert "R_FAL missing for 30 frames (40–69" in window["note"] and window["cycles_left_out_s"] == []
    (cycle,) = data["cycles"]
    assert (cycle["start_s"], cycle["end_s"]) == (1.33, 3.81)
    assert len(data["qp"]["failed"]) == 0
    kin = run_kinematics(trial)
    assert kin.window is not None and kin.trial.n_frames == trial.n_frames - 70
    assert [c["start_s"] for c in kinematics_summary(kin)["cycles"]] == [c["start_s"] for c in walk_baseline["cycles"]]


def test_long_gaps_refuse_keeps_the_old_behaviour(walk_trial: Trial) -> None:
    trial = _with_nan(walk_trial, "R_FAL", slice(40, 70))
    with pytest.raises(GapTooLongError, match=r"R_FAL.*30 frames"):
        run_kinematics(trial, settings=KinematicsSettings(long_gaps="refuse"))
