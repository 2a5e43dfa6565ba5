"""Labelled results: the static optimisation and the contributions as an
:class:`xarray.Dataset` (``results.nc``), the ``summary.json`` of ``musclecontrib
analyse``, and the group means of ``musclecontrib batch``.

They live, by topic, in:

- :mod:`musclecontrib.results_dataset`: the dataset of ``results.nc`` (dimensions,
  units, the contributions' variables) and its atomic netCDF-4 writer
  (``static_dataset``, ``contribution_dataset``, ``with_contributions``,
  ``write_dataset``);
- :mod:`musclecontrib.results_summary`: the ``summary.json`` document and its parts
  (``summary``, ``contribution_summary``, ``concordance``, ``measured_peaks_bw``,
  ``fallback_summary``, ``write_summary``);
- :mod:`musclecontrib.results_group`: the mean cycles pooled over several trials for the
  batch (``group_means``, ``group_dataset``, ``group_top_contributors``).

Every public name of those modules is importable from ``musclecontrib.results``, and so
is :data:`musclecontrib.peaks.PEAK_KEYS`.
"""

from __future__ import annotations

from musclecontrib.peaks import PEAK_KEYS
from musclecontrib.results_dataset import (
    FORCE_DESCRIPTIONS,
    MEASURED_NAMES,
    NetcdfEngine,
    contribution_curves,
    contribution_dataset,
    netcdf_engine,
    static_dataset,
    with_contributions,
    write_dataset,
)
from musclecontrib.results_group import GROUP_VARIABLES, group_dataset, group_means, group_top_contributors
from musclecontrib.results_summary import (
    concordance,
    concordance_note,
    contribution_summary,
    emg_informed_summary,
    fallback_summary,
    measured_peaks_bw,
    peaks_bw,
    summary,
    write_summary,
)

__all__ = [
    "FORCE_DESCRIPTIONS",
    "GROUP_VARIABLES",
    "MEASURED_NAMES",
    "PEAK_KEYS",
    "NetcdfEngine",
    "concordance",
    "concordance_note",
    "contribution_curves",
    "contribution_dataset",
    "contribution_summary",
    "emg_informed_summary",
    "fallback_summary",
    "group_dataset",
    "group_means",
    "group_top_contributors",
    "measured_peaks_bw",
    "netcdf_engine",
    "peaks_bw",
    "static_dataset",
    "summary",
    "with_contributions",
    "write_dataset",
    "write_summary",
]
