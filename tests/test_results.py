"""results.py: the re-exporting module keeps every public name it had before the split
into results_dataset / results_summary / results_group, each the object of its home."""

from __future__ import annotations

import pytest

from musclecontrib import peaks, results, results_dataset, results_group, results_summary

#: The public names of musclecontrib.results before the split, by their new home.
HOMES = {
    results_dataset: [
        "FORCE_DESCRIPTIONS",
        "MEASURED_NAMES",
        "NetcdfEngine",
        "contribution_curves",
        "contribution_dataset",
        "netcdf_engine",
        "static_dataset",
        "with_contributions",
        "write_dataset",
    ],
    results_summary: [
        "concordance",
        "concordance_note",
        "contribution_summary",
        "emg_informed_summary",
        "fallback_summary",
        "measured_peaks_bw",
        "peaks_bw",
        "summary",
        "write_summary",
    ],
    results_group: ["GROUP_VARIABLES", "group_dataset", "group_means", "group_top_contributors"],
    peaks: ["PEAK_KEYS"],
}


@pytest.mark.parametrize("home, name", [(home, name) for home, names in HOMES.items() for name in names])
def test_every_public_name_is_reexported_from_its_home(home, name) -> None:
    assert getattr(results, name) is getattr(home, name)


def test_all_lists_exactly_the_public_names() -> None:
    assert sorted(results.__all__) == sorted(name for names in HOMES.values() for name in names)
    for home, names in HOMES.items():
        if home is not peaks:
            assert sorted(home.__all__) == sorted(names), home.__name__
