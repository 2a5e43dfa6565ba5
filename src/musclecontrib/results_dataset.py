"""The ``results.nc`` of ``musclecontrib analyse``: the static optimisation and the
contributions as a labelled :class:`xarray.Dataset`, and its atomic netCDF-4 writer.

Dimensions: ``frame`` (analysed trial frames, with ``time_s``), ``line`` (lines of
action), ``muscle``, ``force`` (the forces of interest, by readable name), ``cycle``,
``cycle_percent`` (0, 1, …, 100). Every variable carries ``units`` and a
``description`` (CF-style attributes); joint forces also say in which segment frame
they are expressed and on which segment they act.

Every public name is also importable from :mod:`musclecontrib.results`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Literal

import numpy as np
import xarray as xr

from musclecontrib.analysis import cycle_mean_sd, pool_lines
from musclecontrib.io.writers import write_atomic
from musclecontrib.optimisation import FORCE_LABELS
from musclecontrib.peaks import stance_end_percent
from musclecontrib.settings import AnalysisSettings
from musclecontrib.signals import time_normalise
from musclecontrib.stage_data import DynamicsOutput

__all__ = [
    "FORCE_DESCRIPTIONS",
    "MEASURED_NAMES",
    "NetcdfEngine",
    "contribution_curves",
    "contribution_dataset",
    "netcdf_engine",
    "static_dataset",
    "with_contributions",
    "write_dataset",
]

#: What each force of interest is, for the attributes and the docs.
FORCE_DESCRIPTIONS: dict[str, str] = {
    "ankle.contact.x": "ankle contact force, foot SCS X (anterior): force of the foot on the tibia",
    "ankle.contact.y": "ankle contact force, foot SCS Y (superior, normal): force of the foot on the tibia; "
    "compression > 0",
    "ankle.contact.z": "ankle contact force, foot SCS Z (lateral): force of the foot on the tibia",
    "ankle.tical": "tibio-calcaneal ligament tension",
    "ankle.cafil": "calcaneo-fibular ligament tension",
    "knee.medial_contact": "medial tibiofemoral contact force (compression > 0)",
    "knee.lateral_contact": "lateral tibiofemoral contact force (compression > 0)",
    "knee.acl": "anterior cruciate ligament tension",
    "knee.pcl": "posterior cruciate ligament tension",
    "patellofemoral.hinge.x": "patellofemoral contact force, patella SCS X: force of the patella on the femur "
    "(compression < 0)",
    "patellofemoral.hinge.y": "patellofemoral contact force, patella SCS Y: force of the patella on the femur",
    "patellofemoral.hinge.z": "patellofemoral contact force, patella SCS Z: force of the patella on the femur",
    "patellar_tendon": "patellar tendon tension",
    "hip.contact.x": "hip contact force, thigh SCS X (anterior): force of the femur on the pelvis",
    "hip.contact.y": "hip contact force, thigh SCS Y (superior): force of the femur on the pelvis; compression > 0",
    "hip.contact.z": "hip contact force, thigh SCS Z (lateral): force of the femur on the pelvis",
    "thigh.rigid.vv": "femur bone force along rP − rD (compression > 0, traction < 0)",
    "patella.rigid.vv": "patella bone force along rP − rD (compression > 0, traction < 0)",
    "shank.rigid.vv": "tibia bone force along rP − rD (compression > 0, traction < 0)",
}


def _json_attr(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def static_dataset(out: DynamicsOutput, settings: AnalysisSettings, *, synthetic: bool = False) -> xr.Dataset:
    """The static optimisation results as a labelled dataset.

    Parameters
    ----------
    out
        :func:`musclecontrib.pipeline.run_static_optimisation`'s output.
    settings
        The settings used (recorded as a JSON attribute).
    synthetic
        Mark the dataset as made from synthetic data.
    """
    kin, result = out.kinematics, out.result
    trial = kin.trial
    geometry = out.paths.geometry
    pooling = geometry.pooling_matrix("muscle")
    bw = out.body_weight_n
    rate = trial.point_rate_hz
    force_keys = list(result.force_names)
    force_names = [FORCE_LABELS.get(k, k) for k in force_keys]
    muscles = pool_lines(result.muscle_forces_n, pooling)
    first = int(out.frames[0])
    # Cycles' frames relative to the analysed block (it is contiguous per cycle).
    positions = {int(f): i for i, f in enumerate(out.frames)}

    def cycles_of(values: np.ndarray) -> np.ndarray:
        return np.stack([time_normalise(values, positions[c.start_frame], positions[c.end_frame]) for c in out.cycles])

    force_cycles = cycles_of(result.forces_n / bw)
    muscle_cycles = cycles_of(muscles / bw)
    f_mean, f_sd = cycle_mean_sd(force_cycles)
    m_mean, m_sd = cycle_mean_sd(muscle_cycles)

    # Frames cut before a marker gap too long to fill (KinematicsOutput.window): frame
    # indices count from the analysed window, times from the file's first frame.
    t_offset = out.kinematics.frame_offset
    coords = {
        "frame": (
            "frame",
            out.frames.astype(int),
            {"description": "frame index of the analysed trial (0-based; plus the attribute frame_offset: the file's)"},
        ),
        "time_s": (
            "frame",
            (out.frames + t_offset) / rate,
            {"units": "s", "description": "time from the file's first frame"},
        ),
        "line": ("line", list(geometry.line_names), {"description": "line of action"}),
        "line_muscle": (
            "line",
            [geometry.muscle_names[i] for i in geometry.line_muscle_index],
            {"description": "muscle of each line"},
        ),
        "muscle": ("muscle", list(geometry.muscle_names)),
        "force": ("force", force_names, {"description": "force of interest (METHOD.md §6)"}),
        "force_row": ("force", force_keys, {"description": "constraint row of the force"}),
        "force_description": ("force", [FORCE_DESCRIPTIONS.get(k, k) for k in force_keys]),
        "cycle": ("cycle", np.arange(len(out.cycles))),
        "cycle_start_s": ("cycle", [(c.start_frame + t_offset) / rate for c in out.cycles], {"units": "s"}),
        "cycle_end_s": ("cycle", [(c.end_frame + t_offset) / rate for c in out.cycles], {"units": "s"}),
        "cycle_percent": ("cycle_percent", np.linspace(0.0, 100.0, f_mean.shape[0]), {"units": "%"}),
    }
    data = {
        "line_force": (
            ("frame", "line"),
            result.muscle_forces_n,
            {"units": "N", "description": "musculo-tendon force per line of action"},
        ),
        "muscle_force": (
            ("frame", "muscle"),
            muscles,
            {"units": "N", "description": "musculo-tendon force per muscle (sum of its lines)"},
        ),
        "joint_force": (
            ("frame", "force"),
            result.forces_n,
            {"units": "N", "description": "joint contact, ligament and bone forces (λ1)"},
        ),
        "joint_force_bw": (
            ("frame", "force"),
            result.forces_n / bw,
            {"units": "BW", "description": "joint forces in body weights"},
        ),
        "joint_force_cycles_bw": (("cycle", "cycle_percent", "force"), force_cycles, {"units": "BW"}),
        "joint_force_mean_bw": (("cycle_percent", "force"), f_mean, {"units": "BW", "description": "mean over cycles"}),
        "joint_force_sd_bw": (
            ("cycle_percent", "force"),
            f_sd,
            {"units": "BW", "description": "SD over cycles (0 for one cycle)"},
        ),
        "muscle_force_cycles_bw": (("cycle", "cycle_percent", "muscle"), muscle_cycles, {"units": "BW"}),
        "muscle_force_mean_bw": (("cycle_percent", "muscle"), m_mean, {"units": "BW"}),
        "muscle_force_sd_bw": (("cycle_percent", "muscle"), m_sd, {"units": "BW"}),
        "ground_reaction_force": (
            ("frame", "component"),
            out.wrench[:, :3],
            {"units": "N", "description": "ground-on-foot force, lab frame"},
        ),
        "ground_reaction_moment": (
            ("frame", "component"),
            out.wrench[:, 3:],
            {"units": "N m", "description": "ground-on-foot moment at the CoP (free moment), lab frame"},
        ),
        "centre_of_pressure": (
            ("frame", "component"),
            out.cop_m,
            {"units": "m", "description": "CoP, lab frame (NaN in swing)"},
        ),
        "stance": (("frame",), out.stance.astype(np.int8), {"description": "1 where the foot loads a plate"}),
        "qp_status": (("frame",), result.status.astype(str)),
        "qp_iterations": (("frame",), result.iterations),
        "qp_equality_residual": (("frame",), result.equality_residual_n, {"units": "N"}),
        "qp_solve_time": (("frame",), result.solve_time_s, {"units": "s"}),
    }
    data.update(_measured_variables(out, cycles_of, bw))
    ds = xr.Dataset(data_vars=data, coords=coords | {"component": ("component", ["x", "y", "z"])})
    ds.attrs = {
        "title": "musclecontrib static optimisation",
        "source": str(trial.source),
        "synthetic": int(synthetic),
        "side": kin.subject.side,
        "geometry": geometry.name,
        "geometry_citation": geometry.citation,
        "body_weight_n": bw,
        "body_mass_kg": kin.subject.body_mass_kg,
        "first_frame": first,
        "frame_offset": int(t_offset),
        # The stance of the mean cycle, for its peaks (musclecontrib.peaks).
        "stance_end_percent": stance_end_percent(out.cycles)[0],
        "stance_end_from": stance_end_percent(out.cycles)[1],
        "settings": _json_attr(settings.to_dict()),
        "method": "Moissenet, Cheze & Dumas (2017) Multibody Syst Dyn 40:193-211; see METHOD.md",
        "conventions": "lab frame of the file; joint forces in the named segment SCS (X anterior, Y proximal, "
        "Z lateral), right limb (a left limb is mirrored)",
    }
    return ds


#: Readable names of measured forces in ``results.nc`` (dimension ``measured``).
MEASURED_NAMES: dict[str, str] = {
    "knee.medial_contact": "tibiofemoral_medial",
    "knee.lateral_contact": "tibiofemoral_lateral",
}


def _measured_variables(out: DynamicsOutput, cycles_of: Any, bw: float) -> dict[str, Any]:
    """``measured_force`` (frame × measured, N) and its mean cycle in BW, when the trial
    carries forces measured in vivo (:attr:`musclecontrib.trial.Trial.measured_forces_n`)."""
    measured = out.kinematics.trial.measured_forces_n
    keys = [k for k in measured if k in MEASURED_NAMES]
    if not keys:
        return {}
    values = np.stack([np.asarray(measured[k], dtype=float)[out.frames] for k in keys], axis=1)
    cycles = cycles_of(values / bw)
    mean, sd = cycle_mean_sd(cycles)
    dims_note = {
        "description": "force measured in vivo (instrumented prosthesis), compression > 0; never used by the model"
    }
    return {
        "measured_force": (("frame", "measured"), values, {"units": "N", **dims_note}),
        "measured_force_mean_bw": (("cycle_percent", "measured"), mean, {"units": "BW", **dims_note}),
        "measured_force_sd_bw": (("cycle_percent", "measured"), sd, {"units": "BW"}),
        "measured_row": (
            ("measured",),
            keys,
            {"description": "the model force (constraint row) each measurement is compared with"},
        ),
        "measured": (("measured",), [MEASURED_NAMES[k] for k in keys]),
    }


def contribution_curves(out: DynamicsOutput, contrib: Any) -> dict[str, Any]:
    """``{force: ForceCurves}`` of every force the figures draw
    (:func:`musclecontrib.force_curves.available_forces`), per muscle: what
    :func:`~musclecontrib.results_summary.contribution_summary` ranks and
    :func:`contribution_dataset` stores (compute it once and pass it to both)."""
    from musclecontrib.force_curves import all_force_curves

    return all_force_curves(contrib, out)


def contribution_dataset(out: DynamicsOutput, contrib: Any, curves: dict[str, Any] | None = None) -> xr.Dataset:
    """The per-muscle contributions as variables for ``results.nc`` (METHOD.md §§7–8).

    ``contrib`` is :func:`musclecontrib.contributions.compute_contributions`'s output
    (lines; pooled here into muscles) or its muscle pooling. Contributors are the muscles, then ``gravity``,
    then ``motion``.

    Per frame (SI units, lab frame): ``contribution_ground_wrench`` (frame,
    contributor, wrench_component: force at the CoP, N, and moment about it, N·m),
    ``contribution_free_moment`` (N·m), ``contribution_force`` (frame, contributor,
    force: the λ1 shares, N), ``contribution_computed``, and the motion's support part
    ``support_ground_wrench`` and ``support_force``.

    Over the mean cycle, for every force the figures draw
    (:func:`musclecontrib.force_curves.available_forces`), split by unit:
    ``contribution_mean_bw`` (cycle_percent, contributor, target: forces, BW) and
    ``contribution_moment_mean`` (cycle_percent, contributor, moment_target: the
    ground-reaction moments about the CoP and the free moment, BW·LL, or BW·m without a
    leg length), their SD over the cycles (``contribution_sd_bw``,
    ``contribution_moment_sd``), with the force itself (``target_mean_bw``, ``target_moment_mean``) and
    the support part (``support_mean_bw``, ``support_moment_mean``). ``curves``:
    :func:`contribution_curves`'s output, computed here when not given.
    """
    from musclecontrib.force_curves import muscle_level

    pooled = muscle_level(contrib, out)
    per_frame = pooled.to_dataset().drop_vars(
        ["stance", "force_row", "inertial_wrench", "equation_residual"], errors="ignore"
    )
    per_frame = per_frame.drop_dims("inertial_component").rename(
        {
            "ground_wrench": "contribution_ground_wrench",
            "free_moment": "contribution_free_moment",
            "forces": "contribution_force",
            "computed": "contribution_computed",
            "support_forces": "support_force",
        }
    )
    per_frame.attrs = {}
    all_curves = list((curves if curves is not None else contribution_curves(out, pooled)).values())
    forces = [fc for fc in all_curves if fc.unit == "BW"]
    moments = [fc for fc in all_curves if fc.unit != "BW"]
    moment_unit = moments[0].unit if moments else "BW·LL"
    contributors = list(pooled.contributor_names)

    def block(group: list[Any], dim: str, suffix: str, unit: str) -> dict[str, Any]:
        what = "moment" if dim == "moment_target" else "force"
        return {
            f"contribution_{suffix}": (
                ("cycle_percent", "contributor", dim),
                np.stack([fc.curves for fc in group], axis=2),
                {
                    "units": unit,
                    "description": f"mean-cycle contribution of each muscle, gravity and the motion to the {what}",
                },
            ),
            f"contribution_{suffix.replace('mean', 'sd')}": (
                ("cycle_percent", "contributor", dim),
                np.stack([fc.curves_sd for fc in group], axis=2),
                {
                    "units": unit,
                    "description": f"SD over the cycles of each contribution to the {what} (0 for one cycle)",
                },
            ),
            f"support_{suffix}": (
                ("cycle_percent", dim),
                np.stack([fc.support for fc in group], axis=1),
                {"units": unit, "description": "mean-cycle support part of the motion"},
            ),
            f"target_{suffix}": (
                ("cycle_percent", dim),
                np.stack([fc.total for fc in group], axis=1),
                {"units": unit, "description": f"mean-cycle {what} (ground reaction measured, joint forces estimated)"},
            ),
        }

    mean = xr.Dataset(
        {**block(forces, "target", "mean_bw", "BW"), **block(moments, "moment_target", "moment_mean", moment_unit)},
        coords={
            "target": ("target", [fc.name for fc in forces]),
            "target_title": ("target", [fc.title for fc in forces]),
            "moment_target": ("moment_target", [fc.name for fc in moments]),
            "moment_target_title": ("moment_target", [fc.title for fc in moments]),
            "cycle_percent": ("cycle_percent", all_curves[0].percent),
            "contributor": ("contributor", contributors),
        },
    )
    merged = xr.merge([per_frame, mean], join="exact", combine_attrs="override")
    merged.attrs = {}
    merged.attrs["contribution_settings"] = json.dumps(pooled.settings.to_dict(), sort_keys=True)
    merged.attrs["contribution_metric"] = pooled.settings.metric  # METHOD.md §7: the metric is recorded
    return merged


def with_contributions(
    ds: xr.Dataset, out: DynamicsOutput, contrib: Any, curves: dict[str, Any] | None = None
) -> xr.Dataset:
    """``ds`` (:func:`static_dataset`) with :func:`contribution_dataset`'s variables
    added: the ``results.nc`` of ``musclecontrib analyse``."""
    contributions = contribution_dataset(out, contrib, curves)
    merged = ds.merge(contributions, join="exact", combine_attrs="override")  # ds's attributes …
    merged.attrs.update(contributions.attrs)  # … and the contributions' (settings, metric)
    return merged


#: The xarray engines that write netCDF-4 files.
NetcdfEngine = Literal["netcdf4", "h5netcdf"]


def netcdf_engine() -> NetcdfEngine:
    """The xarray engine that writes netCDF-4 files: ``"netcdf4"`` (the Unidata library,
    about 6× faster than h5netcdf on ``results.nc``, whose cost is per variable; see
    docs/performance.md) when installed, else ``"h5netcdf"``. Both write the same
    netCDF-4/HDF5 format: the files read back identical with either engine (tested)."""
    try:
        import netCDF4  # noqa: F401
    except ImportError:  # pragma: no cover - netCDF4 is a dependency; h5netcdf as the fallback
        return "h5netcdf"
    return "netcdf4"


def write_dataset(ds: xr.Dataset, path: str | Path, *, engine: NetcdfEngine | None = None) -> Path:
    """Write a dataset to netCDF-4 atomically (``engine``: :func:`netcdf_engine` by
    default; ``"h5netcdf"`` or ``"netcdf4"``)."""
    chosen = engine or netcdf_engine()

    def write(tmp: Path) -> None:
        ds.to_netcdf(tmp, engine=chosen)

    if sys.modules.get("dask") is None:
        # dask not imported (or blocked, musclecontrib.process.without_dask): no dask
        # scheduler can be active, and importing dask here would cost ~0.5 s for nothing.
        return write_atomic(path, write)
    import dask.config

    # The dataset holds NumPy arrays only: nothing for dask to schedule. But xarray picks
    # the file's lock from the active dask scheduler, and inside a Dask worker (the batch)
    # that is a distributed lock, one round trip to the scheduler per acquire (2,400 for
    # one results.nc: 0.46 s of a 1.4 s one-cycle batch task). The file is this process's
    # own (write_atomic's temporary), so a lock local to the process is the right one.
    with dask.config.set(scheduler="synchronous"):
        return write_atomic(path, write)
