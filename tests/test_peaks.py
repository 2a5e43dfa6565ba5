"""summary.json's peaks (musclecontrib.peaks): stance peaks of every force with the
shares at them, equal to results.nc at that point of the mean cycle (issue 23)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from musclecontrib.peaks import PEAK_KEYS, force_peaks, peak_tables, stance_end_percent
from musclecontrib.signals import Cycle

_PCT = np.linspace(0.0, 100.0, 101)


def _hump(at: float, height: float, width: float = 5.0) -> np.ndarray:
    return height * np.exp(-0.5 * ((_PCT - at) / width) ** 2)


def _dataset() -> xr.Dataset:
    """A results dataset of one force (the medial contact) with three muscles, gravity
    and the motion whose shares add up to it."""
    force = _hump(15, 2.0) + _hump(45, 0.8)
    a, b = 1.5 * _hump(15, 1.0) - 0.2, -0.4 * _hump(45, 1.0)
    g = np.full(101, 0.1)
    c = 0.3 * _hump(45, 1.0)
    motion = force - (a + b + c + g)
    contributions = np.stack([a, b, c, g, motion], axis=1)[:, :, None]
    return xr.Dataset(
        {
            "joint_force_mean_bw": (("cycle_percent", "force"), force[:, None].copy()),
            "contribution_mean_bw": (("cycle_percent", "contributor", "target"), contributions, {"units": "BW"}),
            "target_mean_bw": (("cycle_percent", "target"), force[:, None]),
            "support_mean_bw": (("cycle_percent", "target"), 0.5 * motion[:, None]),
        },
        coords={
            "cycle_percent": _PCT,
            "force": ["tibiofemoral_medial"],
            "force_row": ("force", ["knee.medial_contact"]),
            "target": ["tibiofemoral_medial"],
            "contributor": ["soleus", "sartorius", "gastrocnemius_medialis", "gravity", "motion"],
            "contributor_kind": ("contributor", ["muscle", "muscle", "muscle", "gravity", "motion"]),
            "cycle": [0, 1],
            "cycle_start_s": ("cycle", [0.0, 1.0]),
            "cycle_end_s": ("cycle", [1.0, 2.2]),
        },
    )


def test_stance_end_is_the_mean_foot_off_of_the_cycles() -> None:
    def cycle(start: int, end: int, off: int | None) -> Cycle:
        return Cycle("right", start, end, off, None, "file")

    cycles = [cycle(0, 100, 60), cycle(100, 200, 162), cycle(200, 300, None)]
    percent, source = stance_end_percent(cycles)
    assert percent == pytest.approx(61.0) and "2 of 3" in source
    percent, source = stance_end_percent([cycle(0, 100, None)])
    assert percent == 60.0 and "assumed" in source


def test_shares_at_the_peaks_of_a_synthetic_dataset() -> None:
    ds = _dataset()
    entry = force_peaks(ds, 60.0)["tibiofemoral_medial"]
    assert entry["humps"] == 2 and entry["note"] is None and entry["unit"] == "BW"
    second = entry["second_peak"]
    assert second["percent"] == 45.0 and second["at_edge"] is None
    k = 45
    contributions = ds["contribution_mean_bw"].isel(target=0).values[k]
    assert second["shares"] == pytest.approx(
        dict(zip(["soleus", "sartorius", "gastrocnemius_medialis"], contributions[:3], strict=True)), abs=5e-5
    )
    assert list(second["shares"]) == ["sartorius", "gastrocnemius_medialis", "soleus"]  # largest |share| first
    assert second["gravity"] == pytest.approx(0.1) and second["motion"] == pytest.approx(contributions[4], abs=5e-5)
    assert second["motion_support"] == pytest.approx(0.5 * contributions[4], abs=5e-5)
    total = sum(second["shares"].values()) + second["gravity"] + second["motion"]
    assert total == pytest.approx(second["value"], abs=5 * 5e-5)  # closure (each share rounded to 1e-4)
    ratio = np.sum(np.abs(contributions)) / abs(np.sum(contributions))
    assert second["cancellation_ratio"] == pytest.approx(ratio, abs=1e-3)
    assert second["time_s"] == pytest.approx([0.45, 1.0 + 0.45 * 1.2])
    assert entry["swing_peak"]["percent"] == 61.0 and entry["swing_peak"]["at_edge"] == "swing_start"


def test_one_hump_says_so_and_a_dataset_without_contributions_has_no_shares() -> None:
    ds = _dataset()
    ds["target_mean_bw"][:] = _hump(30, 1.0, width=10.0)[:, None]
    entry = force_peaks(ds, 60.0)["tibiofemoral_medial"]
    assert entry["humps"] == 1 and entry["second_peak"] is None and "one hump" in entry["note"]
    plain = force_peaks(ds.drop_vars(["contribution_mean_bw", "target_mean_bw", "support_mean_bw"]), 60.0)
    assert "shares" not in plain["tibiofemoral_medial"]["first_peak"]
    assert plain["tibiofemoral_medial"]["second_peak"]["percent"] == 45.0


def test_peak_tables_stance_swing_and_cycle() -> None:
    ds = _dataset()
    ds["joint_force_mean_bw"][:] = (_hump(15, 1.0) + _hump(90, 1.5))[:, None]
    tables = peak_tables(ds, 60.0)
    assert tables["peaks_bw"]["tibiofemoral_medial"] == {"value": 1.0, "percent": 15.0, "at_edge": None}
    assert tables["swing_peaks_bw"]["tibiofemoral_medial"]["percent"] == 90.0
    assert tables["cycle_extremes_bw"]["tibiofemoral_medial"]["value"] == pytest.approx(1.5)
    ds["joint_force_mean_bw"][:] = 0.0
    assert peak_tables(ds, 60.0)["peaks_bw"]["tibiofemoral_medial"] == {"value": 0.0, "percent": None, "at_edge": None}
    ds["joint_force_mean_bw"][:] = np.nan
    assert peak_tables(ds, 60.0)["peaks_bw"]["tibiofemoral_medial"]["value"] is None


# ------------------------------------------------------------- real trials (issue 23)
@pytest.fixture(scope="module", params=["gait2", "schreiber"])
def analysed(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict, xr.Dataset]:
    """``analyse`` of gait2.mat and of the Schreiber trial: summary.json and results.nc."""
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import analyse
    from musclecontrib.settings import AnalysisSettings

    data = Path(__file__).resolve().parents[2] / "shared" / "data"
    if request.param == "gait2":
        walk, static = data / "moissenet_example" / "gait2.mat", None
    else:
        walk, static = data / "schreiber2019" / "2014001_C1_01.c3d", data / "schreiber2019" / "2014001_ST.c3d"
    if not walk.is_file() or (static is not None and not static.is_file()):
        pytest.skip(f"{walk} (or its static trial) is not in ../shared/data")
    out = tmp_path_factory.mktemp(request.param)
    analyse(read_trial(walk), read_trial(static) if static else None, AnalysisSettings(), out)
    summary = json.loads((out / "summary.json").read_text())
    with xr.open_dataset(out / "results.nc") as ds:
        return request.param, summary, ds.load()


def _peaks_of(entry: dict) -> list[tuple[str, dict]]:
    return [(key, entry[key]) for key in ("first_peak", "second_peak", "swing_peak") if entry.get(key)]


def test_shares_at_every_peak_equal_results_nc(analysed: tuple[str, dict, xr.Dataset]) -> None:
    """The acceptance of issue 23: summary.json gives every contributor's share at the
    peaks of the medial contact (and of every force), equal to results.nc's mean-cycle
    contributions at that point; they close on the force there."""
    name, summary, ds = analysed
    muscles = {
        str(c)
        for c, kind in zip(ds["contributor"].values, ds["contributor_kind"].values, strict=True)
        if kind == "muscle"
    }
    targets = [str(t) for t in ds["target"].values] + [str(t) for t in ds["moment_target"].values]
    assert set(summary["stance_peaks"]) == set(targets)
    for force, entry in summary["stance_peaks"].items():
        moment = force in ds["moment_target"].values
        contributions = (
            ds["contribution_moment_mean"].sel(moment_target=force)
            if moment
            else ds["contribution_mean_bw"].sel(target=force)
        )
        target = ds["target_moment_mean"].sel(moment_target=force) if moment else ds["target_mean_bw"].sel(target=force)
        support = (
            ds["support_moment_mean"].sel(moment_target=force) if moment else ds["support_mean_bw"].sel(target=force)
        )
        for key, peak in _peaks_of(entry):
            at = contributions.sel(cycle_percent=peak["percent"])
            assert set(peak["shares"]) == muscles, (force, key)
            for muscle, share in peak["shares"].items():
                assert share == pytest.approx(float(at.sel(contributor=muscle)), abs=5e-5), (name, force, key, muscle)
            assert peak["gravity"] == pytest.approx(float(at.sel(contributor="gravity")), abs=5e-5)
            assert peak["motion"] == pytest.approx(float(at.sel(contributor="motion")), abs=5e-5)
            assert peak["motion_support"] == pytest.approx(float(support.sel(cycle_percent=peak["percent"])), abs=5e-5)
            value = float(target.sel(cycle_percent=peak["percent"]))
            assert peak["value"] == pytest.approx(value, abs=5e-5)
            # Closure at the peak: Σ shares + gravity + motion = the force there.
            assert float(at.sum()) == pytest.approx(value, abs=1e-9)
            closed = sum(peak["shares"].values()) + peak["gravity"] + peak["motion"]
            assert closed == pytest.approx(peak["value"], abs=(len(muscles) + 3) * 5e-5)
    medial = summary["stance_peaks"]["tibiofemoral_medial"]
    # peaks_bw is the stance maximum: the higher of the two humps (on Schreiber the
    # second, with the defaults of docs/default_choice.md; the first, before them)
    humps = [medial[k]["value"] for k in ("first_peak", "second_peak") if medial[k] is not None]
    assert max(humps) == pytest.approx(summary["peaks_bw"]["tibiofemoral_medial"]["value"], abs=1e-3)
    # the double hump of walking: the second peak is in late stance. Measured on Schreiber
    # (0.4 m/s) with the defaults: 0.96 BW at 13 %, 1.31 BW at 50 %. Before the defaults
    # changed (METHOD.md's ankle points, Σ f² over lines): one hump (0.96 BW at 13 %, the
    # late-stance shoulder below the prominence criterion)
    assert medial["humps"] >= 2 and medial["second_peak"]["percent"] > 30.0


def test_mean_cycle_share_is_results_nc_per_frame_at_the_instant(analysed: tuple[str, dict, xr.Dataset]) -> None:
    """One cycle: the share at a peak is the per-frame contribution (results.nc →
    contribution_force, N) interpolated at the peak's instant, over the body weight."""
    name, summary, ds = analysed
    if ds.sizes["cycle"] != 1:
        pytest.skip("the per-frame check is for a trial of one cycle")
    # Schreiber: the total contact (two rows summed per frame) at its peak; with the
    # defaults of docs/default_choice.md it has one hump (2.47 BW at 50 %), so its first
    # peak. Before the defaults changed: its second peak (0.92 BW at 56 %; first 1.65 at 23 %).
    if name == "schreiber":
        peak = summary["stance_peaks"]["tibiofemoral_total"]["first_peak"]
    else:
        peak = summary["stance_peaks"]["tibiofemoral_medial"]["second_peak"]
    start, end = float(ds["cycle_start_s"][0]), float(ds["cycle_end_s"][0])
    instant = start + peak["percent"] / 100.0 * (end - start)
    assert peak["time_s"] == [pytest.approx(instant, abs=1e-4)]
    bw = float(ds.attrs["body_weight_n"])
    rows = ["knee.medial_contact", "knee.lateral_contact"] if name == "schreiber" else ["knee.medial_contact"]
    forces = [str(f) for f, r in zip(ds["force"].values, ds["force_row"].values, strict=True) if r in rows]
    per_frame = (
        ds["contribution_force"].sel(contributor="gastrocnemius_medialis", force=forces).sum("force").values / bw
    )
    assert np.interp(instant, ds["time_s"].values, per_frame) == pytest.approx(
        peak["shares"]["gastrocnemius_medialis"], abs=5e-5
    )


def test_peaks_bw_are_stance_peaks_with_their_edges(analysed: tuple[str, dict, xr.Dataset]) -> None:
    _, summary, ds = analysed
    stance = summary["peak_method"]["stance_end_percent"]
    assert stance == pytest.approx(summary["cycles"][0]["foot_off_percent"], abs=0.01)
    assert set(summary["peaks_bw"]) == set(PEAK_KEYS)
    for key, peak in summary["peaks_bw"].items():
        if peak["percent"] is None:
            continue
        assert peak["percent"] <= stance
        assert (peak["at_edge"] == "cycle_start") == (peak["percent"] == 0.0), key
        swing = summary["swing_peaks_bw"][key]
        if swing["percent"] is not None:
            assert swing["percent"] > stance
        whole = summary["cycle_extremes_bw"][key]
        assert abs(whole["value"]) >= abs(peak["value"]) - 1e-9
    for entry in summary["stance_peaks"].values():
        for _, p in _peaks_of(entry):
            assert p["at_edge"] in (None, "cycle_start", "cycle_end", "stance_end", "swing_start")
