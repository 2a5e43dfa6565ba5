"""Every file of ../shared/data/c3d_corpus (21 C3D files of many systems and eras).

Files that ezc3d or the pure-Python ``c3d`` package reads must be read and inspected
(``inspect`` and ``inspect --json`` exit 0); the others (an empty file, a bad parameter
offset) exit 2 with one line naming the file and the cause.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from musclecontrib.cli import app
from musclecontrib.errors import TrialReadError
from musclecontrib.io import read_trial
from musclecontrib.protocol import available_protocols

runner = CliRunner()

CORPUS = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "c3d_corpus"
FILES = sorted(p.name for p in CORPUS.glob("*") if p.suffix.lower() == ".c3d") if CORPUS.is_dir() else []
UNREADABLE = {  # file -> word of the cause
    "others__Empty.c3d": "not a C3D file",
    "others__badParameterOffset.c3d": "no C3D reader can read the file",
}

pytestmark = pytest.mark.skipif(not FILES, reason=f"the C3D corpus is not at {CORPUS}")


def test_the_corpus_is_the_documented_one() -> None:
    assert len(FILES) == 21


@pytest.mark.parametrize("name", FILES)
def test_inspect_every_file(name: str) -> None:
    path = CORPUS / name
    text = runner.invoke(app, ["inspect", str(path)])
    as_json = runner.invoke(app, ["inspect", str(path), "--json"])
    if name in UNREADABLE:
        for result in (text, as_json):
            assert result.exit_code == 2, result.output
            lines = result.stderr.strip().splitlines()
            assert len(lines) == 1 and name in lines[0] and UNREADABLE[name] in lines[0], lines
            assert "Traceback" not in result.output
        return
    assert text.exit_code == 0, (text.output, text.exception)
    assert as_json.exit_code == 0, (as_json.output, as_json.exception)
    report = json.loads(as_json.stdout)
    assert report["frames"] > 0 and report["point_rate_hz"] > 0
    assert report["reader"] in ("ezc3d", "c3d")
    assert [fit["name"] for fit in report["protocols"]] == sorted(
        available_protocols(), key=lambda n: (-next(f["fraction"] for f in report["protocols"] if f["name"] == n), n)
    )
    assert set(report["analysis_needs"]) == {"right", "left"}
    for plate in report["plates"]:
        assert plate["type"] in (1, 2, 3, 4)
        assert plate["peak_vertical_n"] is None or plate["peak_vertical_n"] < 5e4


def test_big_endian_file_equals_its_intel_twin() -> None:
    """sample01: the same trial stored Intel (read by ezc3d), DEC and SGI/MIPS (the c3d package)."""
    intel = read_trial(CORPUS / "c3d.org__sample01__Eb015pi.c3d")
    mips = read_trial(CORPUS / "c3d.org__sample01__Eb015si.c3d")
    dec = read_trial(CORPUS / "c3d.org__sample01__Eb015vr.c3d")
    assert (intel.reader, mips.reader, dec.reader) == ("ezc3d", "c3d", "ezc3d")
    for other in (mips, dec):
        assert other.marker_labels == intel.marker_labels
        np.testing.assert_allclose(other.markers_m, intel.markers_m, atol=2e-3, equal_nan=True)
        for a, b in zip(other.plates, intel.plates, strict=True):
            np.testing.assert_allclose(a.force_n, b.force_n, atol=2.0)
    assert intel.subject.mass_kg == pytest.approx(82.7, abs=1e-3) and intel.subject.sex == "female"
    assert mips.subject.mass_kg == pytest.approx(intel.subject.mass_kg)


def test_plate_wrench_equals_ezc3d_extraction() -> None:
    """Our TYPE 2 and 3 wrench equals ezc3d's own, at the analog rate, on every file both read."""
    import dataclasses

    import ezc3d

    from musclecontrib.io.c3d_backends import read_samples
    from musclecontrib.io.c3d_structure import check_structure
    from musclecontrib.io.forceplates import plate_types, raw_plates

    compared = 0
    for name in (
        "PiG__PiG_Motion-FlatFoot-Full.c3d",
        "c3d.org__sample02__DEC_INT.C3D",
        "c3d.org__sample10__type-2a.c3d",
        "others__ADemo1_rewrite_c3d_pc_float.c3d",
    ):
        path = CORPUS / name
        layout = check_structure(path, path.read_bytes())
        samples = read_samples(path, layout)
        types = plate_types(path, layout)
        mine = raw_plates(path, dataclasses.replace(layout, analog_ratio=1), samples.analog, samples.analog.shape[0])
        theirs = ezc3d.c3d(str(path), extract_forceplat_data=True)["data"]["platform"]
        for ours, ref, _plate_type in zip(mine, theirs, types, strict=True):
            assert ref["unit_force"] == "N" and ref["unit_moment"] == "Nmm"
            np.testing.assert_allclose(ours.force_n, ref["force"].T, atol=1e-9)
            np.testing.assert_allclose(ours.moment_centre_nm * 1000.0, ref["moment"].T, atol=1e-7)
            compared += 1
    assert compared == 7


def test_type1_plate_cop_is_its_cop_channels() -> None:
    """sample28: TYPE 1 (Fx, Fy, Fz, CoPx, CoPy, Tz); the CoP from the wrench is the stored CoP."""
    from musclecontrib.io.c3d_backends import read_samples
    from musclecontrib.io.c3d_structure import check_structure
    from musclecontrib.io.forceplates import plate_channel_indices

    path = CORPUS / "c3d.org__sample28__standing.C3D"
    trial = read_trial(path)
    assert trial.reader == "c3d" and trial.plates[0].plate_type == 1
    layout = check_structure(path, path.read_bytes())
    channels = read_samples(path, layout).analog[:, plate_channel_indices(layout, (1,))[0]]
    plate = trial.plates[0]
    loaded = plate.loaded(trial.vertical)
    assert loaded.mean() > 0.9  # a standing trial
    corners = plate.corners_m
    x = corners[0] - corners[1]
    y = corners[0] - corners[3]
    x, y = x / np.linalg.norm(x), np.cross(np.cross(x, y), x)
    y /= np.linalg.norm(y)
    relative = plate.cop_m[loaded] - corners.mean(axis=0)
    # 10 µm: the plate's corners are 0.1° off the lab's horizontal, and the CoP is found
    # in the horizontal plane through the centre (finish_plate), not the plate's surface
    np.testing.assert_allclose(relative @ x, channels[loaded, 3] / 1000.0, atol=1e-5)
    np.testing.assert_allclose(relative @ y, channels[loaded, 4] / 1000.0, atol=1e-5)


def test_pig_subject_metadata() -> None:
    trial = read_trial(CORPUS / "PiG__PiG_Motion-FlatFoot-Full.c3d")
    s = trial.subject
    assert s.mass_kg == pytest.approx(47.5) and s.height_m == pytest.approx(1.505)
    assert s.leg_length_m == pytest.approx({"right": 0.8, "left": 0.8})
    assert s.knee_width_m == pytest.approx({"right": 0.105, "left": 0.105})
    assert s.ankle_width_m == pytest.approx({"right": 0.055, "left": 0.055})
    right = [e.time_s for e in trial.events if e.side == "right" and e.kind == "foot_strike"]
    assert right and min(right) >= 0.0  # TIMES stored as flat (minutes, seconds) pairs


def test_pig_processing_defined_twice_is_not_used_silently() -> None:
    trial = read_trial(CORPUS / "PiG__PiG_Calibration-FlatFoot-One.c3d")
    assert trial.subject.mass_kg is None
    assert "PROCESSING:Bodymass" in trial.subject.implausible["mass_kg"]
    assert any("PROCESSING:Bodymass" in note for note in trial.notes)


def test_unreadable_files_raise_trial_read_errors() -> None:
    for name, cause in UNREADABLE.items():
        with pytest.raises(TrialReadError, match=cause):
            read_trial(CORPUS / name)


# ------------------------------------------------------------------------------------
# Defects that files of other labs and vendors carry, written into corpus files
# (issue 20): each is read as ezc3d reads it, with a note, never refused.
# ------------------------------------------------------------------------------------
import c3d_defects  # noqa: E402  (tests/ is on the path: a helper module beside the tests)

_EB015 = "c3d.org__sample01__Eb015pi.c3d"
_PIG = "PiG__PiG_Motion-FlatFoot-Full.c3d"


def _derived(tmp_path: Path, name: str, defect, *args) -> Path:
    path = tmp_path / f"derived_{name}"
    path.write_bytes(defect((CORPUS / name).read_bytes(), *args))
    return path


def _inspects(path: Path) -> dict:
    result = runner.invoke(app, ["inspect", str(path), "--json"])
    assert result.exit_code == 0, (result.output, result.exception)
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def eb015() -> object:
    return read_trial(CORPUS / _EB015)


def test_text_padded_with_nul_bytes_is_read(tmp_path: Path, eb015) -> None:
    """POINT:UNITS 'mm\\0\\0' (four files of other labs): 'mm', as ezc3d trims it."""
    path = _derived(tmp_path, _EB015, c3d_defects.pad_text_with_nul, "POINT", "UNITS")
    assert b"mm\x00\x00" in path.read_bytes()
    trial = read_trial(path)
    np.testing.assert_array_equal(trial.markers_m, eb015.markers_m)
    assert trial.marker_labels == eb015.marker_labels
    _inspects(path)


def test_labels_padded_with_nul_bytes_keep_their_names(tmp_path: Path, eb015) -> None:
    path = _derived(tmp_path, _EB015, c3d_defects.pad_text_with_nul, "POINT", "LABELS")
    assert read_trial(path).marker_labels == eb015.marker_labels


def test_header_and_parameters_disagreeing_on_the_marker_count(tmp_path: Path, eb015) -> None:
    """Header 25 markers, POINT:USED 26 (the frames hold 26): POINT:USED, as ezc3d."""
    path = _derived(tmp_path, _EB015, c3d_defects.set_header_word, 2, 25)
    trial = read_trial(path)
    np.testing.assert_array_equal(trial.markers_m, eb015.markers_m)
    assert any("header gives 25 markers, POINT:USED 26" in note for note in trial.notes)
    assert any("POINT:USED 26" in note for note in _inspects(path)["notes"])


def test_a_plate_naming_channels_the_file_lacks_is_skipped(tmp_path: Path, eb015) -> None:
    """FORCE_PLATFORM:CHANNEL naming analog channel 20 of 16: that plate is skipped with a
    note; the markers and the other plate are read as they are."""
    path = _derived(tmp_path, _EB015, c3d_defects.set_int16, "FORCE_PLATFORM", "CHANNEL", 20, 6)
    trial = read_trial(path)
    np.testing.assert_array_equal(trial.markers_m, eb015.markers_m)
    assert [p.name for p in trial.plates] == ["plate1"]
    np.testing.assert_array_equal(trial.plates[0].force_n, eb015.plates[0].force_n)
    assert any("force platform 2 uses analog channel(s) [20]" in note and "skipped" in note for note in trial.notes)
    _inspects(path)


def test_analog_samples_per_channel_disagreeing_with_the_channel_count(tmp_path: Path, eb015) -> None:
    """Header word 10 says 5 samples per channel, but 64 samples per frame over
    ANALOG:USED 16 channels is 4: read with 4, as ezc3d."""
    path = _derived(tmp_path, _EB015, c3d_defects.set_header_word, 10, 5)
    trial = read_trial(path)
    np.testing.assert_array_equal(trial.plates[0].force_n, eb015.plates[0].force_n)
    assert trial.analog_rate_hz == eb015.analog_rate_hz
    assert any("read as 4 samples per channel" in note for note in trial.notes)
    _inspects(path)


def test_inspect_notes_plates_and_markers_disagreeing_on_the_vertical(tmp_path: Path) -> None:
    """Every analog scale negated (a plate storing the action on it): the plates give
    −Z, the markers +Z. inspect reads it, with the markers' vertical and a note; the
    analysis refuses it in one line that names no option the CLI lacks."""
    path = _derived(tmp_path, _PIG, c3d_defects.scale_floats, "ANALOG", "SCALE", -1.0)
    report = _inspects(path)
    assert any("lab vertical ambiguous" in note for note in report["notes"])
    with pytest.raises(TrialReadError, match=r"derived_PiG.*the markers \(pelvis above feet\) give") as error:
        read_trial(path)
    assert "explicitly" not in str(error.value)


# ------------------------------------------------------------------------------------
# SGI/MIPS big-endian integer files (issue 20.6): Eb015pi.c3d (Intel, int16 samples,
# POINT:SCALE > 0) turned into its SGI twin by c3d_defects.to_sgi, with the layouts
# that SGI writers leave written in. ezc3d 1.7 reads no SGI file; the reference is
# ezc3d's reading of the Intel source, and the c3d package's of the SGI file.
# ------------------------------------------------------------------------------------
_FLOAT32 = 2.0**-23  # float32's machine epsilon (twice its largest rounding error)


def _sgi_derived(tmp_path: Path, *defects) -> Path:
    data = c3d_defects.to_sgi((CORPUS / _EB015).read_bytes())
    for defect in defects:
        data = defect(data)
    path = tmp_path / "derived_sgi.c3d"
    path.write_bytes(data)
    return path


def test_to_sgi_gives_c3d_orgs_own_sgi_file() -> None:
    """The derivation byte-swaps what an SGI writer swaps: Eb015pi.c3d becomes
    Eb015si.c3d (c3d.org's SGI twin) in its parameters and samples, and in its header
    but for the reserved word 152; after the last frame each holds its own padding."""
    intel = (CORPUS / _EB015).read_bytes()
    sgi = (CORPUS / "c3d.org__sample01__Eb015si.c3d").read_bytes()
    derived = c3d_defects.to_sgi(intel)
    assert derived[:302] == sgi[:302] and derived[304:512] == sgi[304:512]
    data_end = 10 * 512 + 450 * (4 * 26 + 64) * 2
    assert derived[512:data_end] == sgi[512:data_end]
    assert derived[512:data_end] != intel[512:data_end]


def test_sgi_integer_file_reads_as_its_intel_source(tmp_path: Path, eb015) -> None:
    from musclecontrib.io.c3d_structure import MIPS, check_structure

    path = _sgi_derived(tmp_path)
    layout = check_structure(path, path.read_bytes())
    source = check_structure(CORPUS / _EB015, (CORPUS / _EB015).read_bytes())
    assert layout.processor == MIPS and layout.point_scale > 0 and not layout.is_float
    assert layout.point_scale == source.point_scale and layout.doubts == ()
    assert layout.params.keys() == source.params.keys()
    for key, param in source.params.items():  # every parameter decoded big-endian as the Intel one
        mine, theirs = layout.params[key].value(), param.value()
        if isinstance(theirs, list):
            assert mine == theirs, key
        else:
            np.testing.assert_array_equal(mine, theirs, err_msg=str(key))
    trial = read_trial(path)
    assert (trial.reader, eb015.reader) == ("c3d", "ezc3d")
    assert trial.marker_labels == eb015.marker_labels
    # the c3d package stores the scaled samples in float32: equal to float32 rounding
    np.testing.assert_allclose(trial.markers_m, eb015.markers_m, rtol=_FLOAT32, atol=0, equal_nan=True)
    assert np.isnan(trial.markers_m).sum() == np.isnan(eb015.markers_m).sum() > 0  # invalid samples too
    for ours, ref in zip(trial.plates, eb015.plates, strict=True):
        np.testing.assert_allclose(ours.force_n, ref.force_n, rtol=0, atol=1e-6)
    _inspects(path)


_SGI_LAYOUTS = {  # layouts SGI writers leave; each read with the Intel source's markers
    "locked names": (c3d_defects.lock_names,),
    "last offset 0": (c3d_defects.end_at_last_parameter,),
    "locked, last offset 0": (c3d_defects.lock_names, c3d_defects.end_at_last_parameter),
    "last offset at the data start": (c3d_defects.last_offset_past_section,),
    "last offset into the samples": (lambda data: c3d_defects.last_offset_past_section(data, 100),),
    "last offset 32767": (
        lambda data: c3d_defects.last_offset_past_section(
            data, 32767 - 5120 + c3d_defects.walk_records(data)[-1]["offset_at"]
        ),
    ),
    "one block fewer declared": (lambda data: c3d_defects.set_parameter_blocks(data, 8),),
    "one block more declared": (lambda data: c3d_defects.set_parameter_blocks(data, 10),),
}


@pytest.mark.parametrize("sgi", [True, False], ids=["sgi", "intel"])
@pytest.mark.parametrize("layout_name", list(_SGI_LAYOUTS))
def test_sgi_writer_layouts_are_read(tmp_path: Path, eb015, layout_name: str, sgi: bool) -> None:
    """Each layout in the SGI file and in its Intel source. A last offset pointing past
    the section was refused as corrupt ("invalid characters in the name", the walk
    reading samples as a record): the c3d package reads it, ezc3d refuses its Intel form
    (not standard), so the Intel file is read by the c3d package too. A block count one
    short left the SGI file unread (the c3d package stops at the declared count and
    misses ANALOG:USED); ezc3d reads the Intel one, following the records."""
    data = (CORPUS / _EB015).read_bytes()
    if sgi:
        data = c3d_defects.to_sgi(data)
    for defect in _SGI_LAYOUTS[layout_name]:
        data = defect(data)
    path = tmp_path / "derived_layout.c3d"
    path.write_bytes(data)
    trial = read_trial(path)
    past = layout_name in ("last offset at the data start", "last offset into the samples", "last offset 32767")
    assert trial.reader == ("c3d" if sgi or past else "ezc3d")
    assert trial.marker_labels == eb015.marker_labels
    np.testing.assert_allclose(trial.markers_m, eb015.markers_m, rtol=_FLOAT32, atol=0, equal_nan=True)
    np.testing.assert_allclose(trial.plates[1].force_n, eb015.plates[1].force_n, rtol=0, atol=1e-6)
    if past:
        from musclecontrib.io.c3d_structure import check_structure

        doubts = check_structure(path, data).doubts
        assert any("the last record RATE points to byte" in d and "the section ends after it" in d for d in doubts)
    _inspects(path)


def test_an_offset_into_the_samples_before_the_last_record_is_refused(tmp_path: Path) -> None:
    """Only a last record may point past the section: the first one pointing at the
    data start, with records after it, is corrupt (refused in one line)."""
    data = bytearray(c3d_defects.to_sgi((CORPUS / _EB015).read_bytes()))
    first = c3d_defects.walk_records(bytes(data))[0]
    data[first["offset_at"] : first["offset_at"] + 2] = (10 * 512 - first["offset_at"]).to_bytes(2, "big")
    path = tmp_path / "derived_sgi.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(TrialReadError, match=r"derived_sgi\.c3d: corrupt parameter section at byte 5120"):
        read_trial(path)


def test_sgi_file_with_unsigned_analog_samples(tmp_path: Path, eb015) -> None:
    """ANALOG:FORMAT UNSIGNED, samples about 32768 (half past 32767, so read signed they
    are 65536 off): the SGI file gives the Intel source's plate forces (the c3d package
    reads samples and ANALOG:OFFSET unsigned)."""
    intel = c3d_defects.unsigned_analog((CORPUS / _EB015).read_bytes())
    samples = np.frombuffer(intel[10 * 512 : 10 * 512 + 450 * 168 * 2], dtype="<u2").reshape(450, 168)[:, 104:]
    assert 0.2 < (samples > 32767).mean() < 0.8  # signed, these would be 65536 off
    path = tmp_path / "derived_sgi.c3d"
    path.write_bytes(c3d_defects.to_sgi(intel))
    from musclecontrib.io.c3d_structure import check_structure

    layout = check_structure(path, path.read_bytes())
    assert layout.value("ANALOG", "FORMAT") == ["UNSIGNED"]
    assert layout.param("ANALOG", "OFFSET").first_int(unsigned=True) == 32768
    trial = read_trial(path)
    assert trial.reader == "c3d"
    np.testing.assert_allclose(trial.markers_m, eb015.markers_m, rtol=_FLOAT32, atol=0, equal_nan=True)
    for ours, ref in zip(trial.plates, eb015.plates, strict=True):
        np.testing.assert_allclose(ours.force_n, ref.force_n, rtol=0, atol=1e-6)
