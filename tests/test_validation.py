"""Tests of the in-vivo comparison metrics, and the regression of the in-vivo benchmark
(benchmarks/bench_in_vivo.py) on one trial per Grand Challenge participant."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from musclecontrib.io import read_trial
from musclecontrib.pipeline import AnalysisSettings, KinematicsSettings, run_kinematics, run_static_optimisation
from musclecontrib.results import static_dataset, summary
from musclecontrib.validation import compare_dataset, curve_metrics


def test_curve_metrics_by_hand() -> None:
    measured = np.array([1.0, 2.0, 3.0, 4.0])
    exact = curve_metrics(measured, measured)
    assert exact["rmse"] == 0.0 and exact["r"] == pytest.approx(1.0) and exact["r2"] == pytest.approx(1.0)
    shifted = curve_metrics(measured + 0.5, measured)
    assert shifted["rmse"] == pytest.approx(0.5) and shifted["r"] == pytest.approx(1.0)
    assert shifted["r2"] == pytest.approx(1.0 - 4 * 0.25 / 5.0)  # SS_res = 1, SS_tot = 5
    doubled = curve_metrics(2.0 * measured, measured)
    assert doubled["r"] == pytest.approx(1.0) and doubled["r2"] < 0.0  # correlated but far off
    with_gap = curve_metrics(np.array([1.0, np.nan, 3.0, 4.0]), measured)
    assert with_gap["n"] == 3 and with_gap["rmse"] == 0.0
    assert np.isnan(curve_metrics(np.array([1.0, np.nan]), np.array([1.0, 2.0]))["rmse"])
    with pytest.raises(ValueError, match="differ"):
        curve_metrics(np.zeros(3), np.zeros(4))


def _grand_challenge(name: str) -> Path:
    from conftest import shared_data_dir

    path = shared_data_dir() / "grand_challenge" / name
    if not path.exists():
        pytest.skip(f"reference data {path} is absent (set MUSCLECONTRIB_SHARED_DATA)")
    return path


#: The default variant's metrics of docs/in_vivo.md for these two trials (BW; r), measured
#: with ``python benchmarks/bench_in_vivo.py`` (medial, lateral: RMSE over the cycle, over
#: stance, Pearson r over the cycle, first and second stance peak errors est − meas).
#: Since ``grf_filter="consistent"`` became the default (docs/impact_artefact.md) the
#: values are those of that default; with the plate as read they were JW_GC1_ngait2
#: medial (0.468, 0.554, 0.775, 0.526, -0.884), lateral (0.430, 0.512, 0.304, 0.856,
#: -0.196); DM_GC2_dm_ngait4 medial (0.544, 0.677, 0.515, 1.063, -0.264), lateral
#: (0.439, 0.521, 0.576, -0.340, -0.582).
#: Since the defaults of docs/default_choice.md (ankle points auto → tlem_talocrural,
#: muscle cost "muscle") the values are theirs, re-measured with this module's fixture
#: (AnalysisSettings() on each trial; 0 failed frames). Before the defaults changed
#: (METHOD.md's ankle points, cost "lines", grf filter consistent) they were
#: JW_GC1_ngait2 medial (0.470, 0.557, 0.762, 0.470, -0.888), lateral (0.461, 0.554,
#: 0.255, 0.951, -0.111); DM_GC2_dm_ngait4 medial (0.517, 0.642, 0.559, 1.086, -0.253),
#: lateral (0.415, 0.489, 0.626, -0.416, -0.377).
REPORTED = {
    "JW_GC1_ngait2.mat": {
        "medial": (0.429, 0.499, 0.801, 0.442, -0.841),
        "lateral": (0.424, 0.504, 0.498, 0.985, 0.002),
    },
    "DM_GC2_dm_ngait4.mat": {
        "medial": (0.594, 0.743, 0.776, 1.088, 0.569),
        "lateral": (0.367, 0.423, 0.670, -0.421, 0.434),
    },
}


@pytest.fixture(scope="module", params=sorted(REPORTED))
def analysed(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    settings = AnalysisSettings(kinematics=KinematicsSettings())
    kin = run_kinematics(read_trial(_grand_challenge(request.param)), settings=settings.kinematics)
    dyn = run_static_optimisation(kin, settings)
    ds = static_dataset(dyn, settings)
    return request.param, dyn, ds, settings


def test_in_vivo_metrics_stay_as_reported(analysed) -> None:  # type: ignore[no-untyped-def]
    name, _, ds, _ = analysed
    metrics = compare_dataset(ds)
    assert metrics["failed_frames"] == 0
    for contact, (rmse_cycle, rmse_stance, r, first, second) in REPORTED[name].items():
        entry = metrics["contacts"][contact]
        got = (
            entry["cycle"]["rmse_bw"],
            entry["stance"]["rmse_bw"],
            entry["cycle"]["r"],
            entry["first_peak"]["error_bw"],
            entry["second_peak"]["error_bw"],
        )
        np.testing.assert_allclose(
            got,
            (rmse_cycle, rmse_stance, r, first, second),
            rtol=0.05,
            atol=0.03,
            err_msg=f"{name} {contact}: update docs/in_vivo.md if this change is intended",
        )


def test_measured_forces_in_results_and_summary(analysed) -> None:  # type: ignore[no-untyped-def]
    name, dyn, ds, settings = analysed
    measured = dyn.kinematics.trial.measured_forces_n
    np.testing.assert_array_equal(
        ds["measured_force"].sel(measured="tibiofemoral_medial").values, measured["knee.medial_contact"][dyn.frames]
    )
    assert ds["measured_force"].attrs["units"] == "N"
    peaks = summary(dyn, ds, settings)["measured_peaks_bw"]
    bw = dyn.body_weight_n
    assert peaks["tibiofemoral_medial"]["value"] == pytest.approx(
        float(ds["measured_force_mean_bw"].sel(measured="tibiofemoral_medial").max()), abs=1e-3
    )
    assert 2.2 <= peaks["tibiofemoral_total"]["value"] <= 2.7  # data README: total peaks 2.2–2.7 BW
    assert peaks["tibiofemoral_lateral"]["value"] * bw == pytest.approx(
        measured["knee.lateral_contact"].max(), rel=0.02
    )


def test_paper_statements_by_hand() -> None:
    from musclecontrib.validation import paper_statements

    table = {
        "groups": {"vastii": ["vastus"], "soleus": ["soleus"], "peroneii": ["peroneus"]},
        "statements": [
            {"force": "grf_vertical", "sign": "positive", "window_percent": [0, 30], "groups": ["vastii", "soleus"]},
            {"force": "ankle_x", "sign": "any", "window_percent": [0, 100], "groups": ["peroneii"]},
            {"force": "ankle_x", "sign": "positive", "window_percent": [0, 100], "groups": ["peroneii"]},
            {"force": "absent", "sign": "positive", "window_percent": [0, 100], "groups": ["soleus"]},
        ],
    }

    def entry(name: str, peak: float, at: float) -> dict:
        return {"name": name, "peak": peak, "cycle_percent": at}

    top = {
        # vastus peaks at 30 % (window end included); soleus is listed but peaks outside.
        "grf_vertical": {
            "peaks": {
                "positive": [entry("soleus", 2.0, 47.0), entry("vastus_medialis", 0.5, 30.0)],
                "negative": [entry("soleus_x", -1.0, 10.0)],
            }
        },
        # peroneus only among the negative contributors: 'any' is met, 'positive' is not.
        "ankle_x": {
            "peaks": {
                "positive": [entry("tibialis_anterior", 1.0, 5.0)],
                "negative": [entry("peroneus_longus", -1.0, 50.0)],
            }
        },
    }
    got = paper_statements(top, table)
    assert [(e["force"], e["group"], e["met"]) for e in got] == [
        ("grf_vertical", "vastii", True),
        ("grf_vertical", "soleus", False),
        ("ankle_x", "peroneii", True),
        ("ankle_x", "peroneii", False),
        ("absent", "soleus", False),
    ]
    assert got[0]["by"] == [{"name": "vastus_medialis", "side": "positive", "peak": 0.5, "cycle_percent": 30.0}]
    assert got[2]["by"][0]["side"] == "negative" and got[4]["missing"]
    # A muscle matches a group by the start of its name only.
    assert not paper_statements(
        {"grf_vertical": {"peaks": {"positive": [entry("not_vastus", 1.0, 5.0)], "negative": []}}},
        {"groups": table["groups"], "statements": table["statements"][:1]},
    )[0]["met"]
    with pytest.raises(ValueError, match="unknown group"):
        paper_statements(top, {"groups": {}, "statements": table["statements"][:1]})
    with pytest.raises(ValueError, match="sign"):
        paper_statements(top, {"groups": table["groups"], "statements": [dict(table["statements"][0], sign="up")]})


def _measured_summary(measured: float, estimated: float, first: float | None = None) -> dict:
    """A summary.json with one measured and one estimated medial peak (BW, % cycle)."""
    entry = {"value": measured, "percent": 20.0}
    if first is not None:
        entry["first_peak"] = {"value_bw": first, "percent": 15.0}
    return {
        "peaks_bw": {"tibiofemoral_medial": {"value": estimated, "percent": 14.0}},
        "stance_peaks": {"tibiofemoral_medial": {"first_peak": {"value_bw": estimated - 0.1, "percent": 13.0}}},
        "measured_peaks_bw": {"tibiofemoral_medial": entry},
    }


def test_pool_measured_peaks_pairs_each_trial_by_key_path() -> None:
    from musclecontrib.validation import estimated_peak_values, pool_measured_peaks

    summaries = {
        "a": _measured_summary(1.0, 2.0, first=0.9),
        "b": _measured_summary(2.0, 2.5),
        "c": {"peaks_bw": {"tibiofemoral_medial": {"value": 9.0, "percent": 1.0}}},
    }  # no measurement
    pooled = pool_measured_peaks(summaries)
    assert pooled["measured_trials"] == ["a", "b"]
    medial = pooled["measured_peaks_bw"]["tibiofemoral_medial"]
    assert medial["value"] == {"mean": 1.5, "sd": pytest.approx(0.7071, abs=1e-4), "n": 2}
    assert medial["first_peak"]["value_bw"] == {"mean": 0.9, "sd": 0.0, "n": 1}
    pair = pooled["measured_vs_estimated"]["tibiofemoral_medial"]
    # c (not measured) is left out of the estimates too: like-for-like statistics.
    assert pair["value"]["estimated"]["mean"] == 2.25 and pair["value"]["estimated"]["n"] == 2
    assert pair["value"]["estimated_minus_measured"] == {"mean": 0.75, "sd": pytest.approx(0.3536, abs=1e-4), "n": 2}
    assert pair["percent"]["estimated_minus_measured"]["mean"] == -6.0
    # The stance peak pairs with stance_peaks' at the same path (only trial a has it).
    assert pair["first_peak"]["value_bw"]["estimated_minus_measured"] == {"mean": pytest.approx(1.0), "sd": 0.0, "n": 1}
    assert estimated_peak_values(summaries["a"], "tibiofemoral_medial")[("first_peak", "percent")] == 13.0
    assert pool_measured_peaks({"c": summaries["c"]}) == {}
