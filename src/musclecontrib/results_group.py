"""The group means of ``musclecontrib batch``: the mean-cycle variables of several
trials' ``results.nc`` pooled over all their cycles (``group_results.nc``), what a
batch worker sends back of its trial for that pooling, and METHOD.md §8's ranking of
contributors on the group mean.

Every public name is also importable from :mod:`musclecontrib.results`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from musclecontrib.results_summary import _ranked

__all__ = ["GROUP_VARIABLES", "group_dataset", "group_means", "group_top_contributors"]

#: Mean-cycle variables pooled across trials by :func:`group_dataset`: mean → SD (None
#: when the trial files hold no SD: only the mean is pooled).
GROUP_VARIABLES: dict[str, str | None] = {
    "contribution_mean_bw": "contribution_sd_bw",
    "contribution_moment_mean": "contribution_moment_sd",
    "joint_force_mean_bw": "joint_force_sd_bw",
    "muscle_force_mean_bw": "muscle_force_sd_bw",
    "target_mean_bw": None,
    "target_moment_mean": None,
    "support_mean_bw": None,
    "support_moment_mean": None,
}


def group_means(ds: xr.Dataset) -> xr.Dataset:
    """What :func:`group_dataset` pools of one trial's results dataset: the
    :data:`GROUP_VARIABLES` present, their coordinates, the ``cycle`` coordinate (its
    size weights the pooling) and the ``geometry`` attribute. A batch worker returns it
    with its trial, so that the group step does not re-read every ``results.nc``."""
    names = [n for v, sd in GROUP_VARIABLES.items() for n in (v, sd) if n is not None and n in ds]
    out = ds[names]
    if "cycle" in ds.coords:
        out = out.assign_coords(cycle=ds["cycle"])
    out.attrs = {"geometry": ds.attrs.get("geometry", "")}
    return out


def group_dataset(
    paths: list[Path], datasets: dict[Path, xr.Dataset] | None = None
) -> tuple[xr.Dataset | None, dict[str, str]]:
    """Mean ± SD over **all the cycles of several trials** of the mean-cycle variables
    of their ``results.nc`` (:data:`GROUP_VARIABLES`), as the paper averages its
    participant's five cycles (METHOD.md §8).

    Each trial's mean and SD over its own cycles are pooled exactly
    (:func:`musclecontrib.analysis.pooled_mean_sd`, weighted by its number of cycles).
    Trials whose muscles, forces, contributors or targets differ from the first usable
    trial's (another geometry, other settings) are left out, with the reason.

    Parameters
    ----------
    paths
        ``results.nc`` files of ``musclecontrib analyse``.
    datasets
        ``{path: dataset}`` already in memory for some of ``paths`` (the dataset
        written there, or its :func:`group_means`): those files are not read.

    Returns
    -------
    dataset, skipped
        The pooled dataset (None when no trial is usable) with the same variable names,
        plus ``trial`` and ``trial_cycles``; and ``{path: reason}`` of the trials left out.
    """
    from musclecontrib.analysis import pooled_mean_sd

    skipped: dict[str, str] = {}
    loaded: list[tuple[Path, xr.Dataset]] = []
    reference: xr.Dataset | None = None
    for path in paths:
        if datasets is not None and path in datasets:
            ds = datasets[path]
        else:
            try:
                with xr.open_dataset(path, engine="h5netcdf") as opened:
                    ds = group_means(opened).load()
            except (OSError, ValueError) as error:
                skipped[str(path)] = f"unreadable ({error})"
                continue
        missing = [v for v, sd in GROUP_VARIABLES.items() for name in (v, sd) if name is not None and name not in ds]
        if missing:
            skipped[str(path)] = f"no {', '.join(sorted(set(missing)))} (written by an older version?)"
            continue
        if reference is None:
            reference = ds
        else:
            differ = [
                d
                for d in ("muscle", "force", "contributor", "target", "moment_target", "cycle_percent")
                if not np.array_equal(ds[d].values, reference[d].values)
            ]
            if differ:
                skipped[str(path)] = f"its {', '.join(differ)} differ from {loaded[0][0]}'s"
                continue
        loaded.append((path, ds))
    if reference is None:
        return None, skipped
    counts = [int(ds.sizes.get("cycle", 1)) for _, ds in loaded]
    data: dict[str, Any] = {}
    for variable, sd_variable in GROUP_VARIABLES.items():
        template = reference[variable]
        means = np.stack([ds[variable].transpose(*template.dims).values for _, ds in loaded])
        sds = (
            np.stack([ds[sd_variable].transpose(*template.dims).values for _, ds in loaded])
            if sd_variable is not None
            else np.zeros_like(means)
        )
        mean, sd = pooled_mean_sd(means, sds, counts)
        data[variable] = (template.dims, mean, dict(template.attrs))
        if sd_variable is not None:
            data[sd_variable] = (template.dims, sd, dict(reference[sd_variable].attrs))
    coords = {
        name: reference[name] for name in ("cycle_percent", "muscle", "force", "contributor", "target", "moment_target")
    }
    for name in ("contributor_kind", "target_title", "moment_target_title", "force_description", "force_row"):
        if name in reference.coords:
            coords[name] = reference[name]
    out = xr.Dataset(data, coords=coords)
    out["trial"] = ("trial", [str(p) for p, _ in loaded])
    out["trial_cycles"] = ("trial", counts, {"description": "cycles of each trial pooled"})
    out.attrs = {
        "title": "musclecontrib group: mean ± SD over all cycles of the trials",
        "geometry": str(reference.attrs.get("geometry", "")),
        "n_trials": len(loaded),
        "n_cycles": int(sum(counts)),
        "sd": "sample SD over all pooled cycles (0 for one cycle); target and support means only",
    }
    return out, skipped


def group_top_contributors(group: xr.Dataset, *, n_top: int = 6) -> dict[str, dict[str, Any]]:
    """METHOD.md §8's ranking on the **group** mean cycle: for each target, the muscles'
    and gravity's contributions of :func:`group_dataset`'s ``contribution_mean_bw`` and
    ``contribution_moment_mean`` ranked by
    :func:`~musclecontrib.contributions.top_contributors` against the maximum of the sum
    of all contributions (as :func:`musclecontrib.force_curves.force_curves`)."""
    from musclecontrib.contributions import ranking_scale, top_contributors

    kinds = list(group["contributor_kind"].values)
    names = [str(n) for n in group["contributor"].values]
    keep = [i for i, k in enumerate(kinds) if k in ("muscle", "gravity")]
    out: dict[str, dict[str, Any]] = {}
    for variable, dim in (("contribution_mean_bw", "target"), ("contribution_moment_mean", "moment_target")):
        values = group[variable].transpose("cycle_percent", "contributor", dim).values
        for k, target in enumerate(group[dim].values):
            curves = values[:, :, k]
            force_max = ranking_scale(float(np.nanmax(np.abs(np.nansum(curves, axis=1)))))
            out[str(target)] = _ranked(
                top_contributors(curves[:, keep], [names[i] for i in keep], force_max, n_top=n_top)
            )
    return out
