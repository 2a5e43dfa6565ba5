"""OpenSim's files in: TRC markers, MOT/STO ground reactions, ExternalLoads XML, .osim mass."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from musclecontrib.errors import TrialReadError
from musclecontrib.io import read_trial
from musclecontrib.io.opensim_loads import foot_of_body, load_plates, osim_body_mass, read_storage
from musclecontrib.io.trc import read_trc_markers

TRC = """PathFileType\t4\t(X/Y/Z)\tx.trc
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames
100.00\t100.00\t3\t2\t{unit}\t100.00\t1\t3
Frame#\tTime\tA\t\t\tB\t\t\t
\t\tX1\tY1\tZ1\tX2\tY2\tZ2

1\t0.000\t10\t20\t30\t1\t2\t3
2\t0.010\t11\t21\t31\t\t\t
3\t0.020\t12\t22\t32
"""

MOT = """grf.mot
version=1
nRows={rows}
nColumns=10
inDegrees=yes
endheader
time\tf_vx\tf_vy\tf_vz\tf_px\tf_py\tf_pz\tt_x\tt_y\tt_z
"""


def _write_mot(path: Path, time: np.ndarray, force: np.ndarray, point: np.ndarray, torque: np.ndarray) -> Path:
    rows = "\n".join("\t".join(f"{v:.9g}" for v in row) for row in np.column_stack([time, force, point, torque]))
    path.write_text(MOT.format(rows=len(time)) + rows + "\n")
    return path


XML = """<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="20302"><ExternalLoads name="x"><objects>
<ExternalForce name="right"><isDisabled> false </isDisabled>
<applied_to_body> {body} </applied_to_body>
<force_expressed_in_body> ground </force_expressed_in_body>
<point_expressed_in_body> ground </point_expressed_in_body>
<force_identifier> f_v </force_identifier><point_identifier> f_p </point_identifier>
<torque_identifier> {torque} </torque_identifier></ExternalForce>
</objects><datafile>grf.mot</datafile></ExternalLoads></OpenSimDocument>
"""


@pytest.mark.parametrize(("unit", "factor"), [("mm", 1e-3), ("m", 1.0), ("cm", 1e-2)])
def test_trc_units_and_missing_cells(tmp_path: Path, unit: str, factor: float) -> None:
    path = tmp_path / "x.trc"
    path.write_text(TRC.format(unit=unit))
    labels, markers, rate, first = read_trc_markers(path)
    assert labels == ("A", "B") and rate == 100.0 and first == 0.0
    assert markers.shape == (3, 2, 3)
    assert np.allclose(markers[2, 0], np.array([12, 22, 32]) * factor)
    assert np.isnan(markers[1:, 1]).all() and np.allclose(markers[0, 1], np.array([1, 2, 3]) * factor)


def test_trc_bad_unit_and_bad_cell_are_named(tmp_path: Path) -> None:
    path = tmp_path / "x.trc"
    path.write_text(TRC.format(unit="in"))
    with pytest.raises(TrialReadError, match=r"x\.trc: line 3: Units 'in'"):
        read_trc_markers(path)
    path.write_text(TRC.format(unit="mm").replace("\t12\t", "\tabc\t"))
    with pytest.raises(TrialReadError, match=r"x\.trc: line 9: a cell is not a number"):
        read_trc_markers(path)


def test_trc_trial_is_opensim_y_up(opensim_folder: Path) -> None:
    trial = read_trial(opensim_folder / "subject01_walk1.trc")
    assert trial.n_frames == 151 and trial.point_rate_hz == 60.0 and len(trial.marker_labels) == 41
    assert np.allclose(trial.vertical, (0, 1, 0))
    # mm → m; the ASIS about 1 m above the floor
    assert 0.9 < np.nanmean(trial.marker("R.ASIS")[:, 1]) < 1.2
    assert trial.plates == ()


def test_grf_columns_go_to_the_feet_the_xml_names(opensim_folder: Path) -> None:
    trial = read_trial(
        opensim_folder / "subject01_walk1.trc",
        external_loads=opensim_folder / "subject01_walk1_grf.xml",
        osim=opensim_folder / "subject01.osim",
    )
    assert [(p.name, p.foot) for p in trial.plates] == [("right", "right"), ("left", "left")]
    right = trial.plates[0]
    storage = read_storage(opensim_folder / "subject01_walk1_grf.mot")
    # marker frame 60 (t = 1 s) is storage row 600 (600 Hz); one-frame box average
    window = (storage.time_s > 1 - 1 / 120) & (storage.time_s < 1 + 1 / 120)
    assert right.force_n[60, 1] == pytest.approx(storage.columns["ground_force_vy"][window].mean(), rel=2e-3)
    # point on the plane of the given points, vertical torque: CoP and free moment are the file's
    assert right.cop_m[60] == pytest.approx([storage.columns[f"ground_force_p{a}"][600] for a in "xyz"], abs=3e-3)
    assert right.free_moment_nm[60, 1] == pytest.approx(storage.columns["ground_torque_y"][600], abs=0.5)
    assert np.allclose(right.free_moment_nm[60, [0, 2]], 0.0)
    # the right foot's load: on at t = 0.63 s, off at 1.40 s
    loaded = right.loaded(trial.vertical)
    assert not loaded[30] and loaded[40] and loaded[80] and not loaded[90]
    assert trial.subject.mass_kg == pytest.approx(72.6, abs=0.05)
    assert any("sum of the 12 bodies" in note for note in trial.notes)
    # --mass overrides the model's
    assert (
        read_trial(
            opensim_folder / "subject01_walk1.trc", osim=opensim_folder / "subject01.osim", mass_kg=70.0
        ).subject.mass_kg
        == 70.0
    )


def test_grf_without_xml_found_by_column_names(opensim_folder: Path) -> None:
    trial = read_trial(opensim_folder / "subject01_walk1.trc", grf=opensim_folder / "subject01_walk1_grf.mot")
    assert len(trial.plates) == 2 and all(p.foot is None for p in trial.plates)
    from musclecontrib.signals import plate_contacts

    feet = {"right": ["R.Heel", "R.Toe.Tip"], "left": ["L.Heel", "L.Toe.Tip"]}
    sides = {(c.plate_index, c.side) for c in plate_contacts(trial, foot_marker_labels=feet)}
    assert sides == {(0, "right"), (1, "left")}  # the CoP finds the feet the XML names


def test_wrench_with_horizontal_torque_is_kept_exactly(tmp_path: Path) -> None:
    """A torque with horizontal parts moves the CoP so that CoP × F + free moment is the
    same moment about the origin."""
    time = np.arange(0, 1.0001, 0.001)
    force = np.column_stack([50 + 0 * time, 700 + 100 * np.sin(time), 20 + 0 * time])
    point = np.column_stack([0.3 + 0.2 * time, 0.01 + 0 * time, 0.1 + 0 * time])
    torque = np.column_stack([3 + 0 * time, 5 + 0 * time, -2 + 0 * time])
    grf = _write_mot(tmp_path / "grf.mot", time, force, point, torque)
    (tmp_path / "loads.xml").write_text(XML.format(body="calcn_r", torque="t_"))
    times = np.arange(0, 1.0001, 0.01)
    plates, _, up = load_plates(grf, tmp_path / "loads.xml", times)
    plate = plates[0]
    assert plate.foot == "right" and np.allclose(up, (0, 1, 0))
    k = 50
    row = int(round(times[k] / 0.001))
    m0 = np.cross(point[row], force[row]) + torque[row]
    rebuilt = np.cross(plate.cop_m[k], plate.force_n[k]) + plate.free_moment_nm[k]
    assert np.allclose(rebuilt, m0, atol=5e-3)
    assert plate.cop_m[k, 1] == pytest.approx(0.01)


def test_bad_external_loads_are_one_line_errors(tmp_path: Path) -> None:
    time = np.arange(0, 0.1, 0.01)
    z = np.zeros((time.size, 3))
    grf = _write_mot(tmp_path / "grf.mot", time, z + [0, 700, 0], z, z)
    (tmp_path / "bad.xml").write_text(XML.format(body="calcn_r", torque="nothere_"))
    with pytest.raises(TrialReadError, match=r"grf\.mot: no column 'nothere_x' \(torque of 'right'\)"):
        load_plates(grf, tmp_path / "bad.xml", time)
    (tmp_path / "pelvis.xml").write_text(XML.format(body="pelvis", torque="t_"))
    with pytest.raises(TrialReadError, match=r"pelvis\.xml: ExternalForce 'right' is applied to 'pelvis', not a foot"):
        load_plates(grf, tmp_path / "pelvis.xml", time)
    (tmp_path / "broken.xml").write_text("<OpenSimDocument><ExternalLoads>")
    with pytest.raises(TrialReadError, match=r"broken\.xml: not a valid XML file"):
        load_plates(grf, tmp_path / "broken.xml", time)
    # the XML's datafile names the storage when --grf is not given
    (tmp_path / "loads.xml").write_text(XML.format(body="calcn_l", torque="t_"))
    plates, _, _ = load_plates(None, tmp_path / "loads.xml", time)
    assert plates[0].foot == "left"
    (tmp_path / "short.mot").write_text(MOT.format(rows=1) + "0\t1\t2\n")
    with pytest.raises(TrialReadError, match=r"short\.mot: line 8: 3 values for 10 columns"):
        read_storage(tmp_path / "short.mot")


def test_foot_bodies() -> None:
    assert foot_of_body("calcn_r") == "right" and foot_of_body("toes_l") == "left"
    assert foot_of_body("talus_r") == "right" and foot_of_body("r_foot") == "right"
    assert foot_of_body("pelvis") is None and foot_of_body("tibia_r") is None


def test_osim_mass(opensim_folder: Path, tmp_path: Path) -> None:
    mass, count = osim_body_mass(opensim_folder / "subject01.osim")
    assert count == 12 and mass == pytest.approx(72.6, abs=0.05)
    (tmp_path / "m.osim").write_text(
        "<OpenSimDocument><Model><BodySet><objects><Body name='a'><mass>x</mass></Body>"
        "</objects></BodySet></Model></OpenSimDocument>"
    )
    with pytest.raises(TrialReadError, match=r"m\.osim: body 'a': mass 'x' is not a number"):
        osim_body_mass(tmp_path / "m.osim")


def test_opensim_options_refused_for_a_c3d(schreiber_walk: Path) -> None:
    from click.testing import CliRunner

    from musclecontrib.cli import app

    result = CliRunner().invoke(app, ["inspect", str(schreiber_walk), "--grf", "x.mot"])
    assert result.exit_code == 2 and "--grf apply to OpenSim .trc trials only" in result.output


def test_inspect_a_trc_with_its_grf(opensim_folder: Path) -> None:
    from click.testing import CliRunner

    from musclecontrib.cli import app

    result = CliRunner().invoke(
        app,
        [
            "inspect",
            str(opensim_folder / "subject01_walk1.trc"),
            "--external-loads",
            str(opensim_folder / "subject01_walk1_grf.xml"),
            "--osim",
            str(opensim_folder / "subject01.osim"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "load on the right foot (the file says)" in result.output
    assert "opensim-gait2392 (best): 10/18 landmarks; 8 from the static trial only" in result.output
    assert "mass 72.6 kg" in result.output
