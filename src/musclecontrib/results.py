"""Labelled results: the static optimisation as an :class:`xarray.Dataset` and the
``summary.json`` of ``musclecontrib analyse``.

Dimensions: ``frame`` (analysed trial frames, with ``time_s``), ``line`` (lines of
action), ``muscle``, ``force`` (the forces of interest, by readable name), ``cycle``,
``cycle_percent`` (0, 1, …, 100). Every variable carries ``units`` and a
``description`` (CF-style attributes); joint forces also say in which segment frame
they are expressed and on which segment they act.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Literal

import numpy as np
import xarray as xr

from musclecontrib.analysis import curve_peaks, cycle_mean_sd, kinematics_summary, pool_lines
from musclecontrib.io.writers import write_atomic, write_json
from musclecontrib.optimisation import FORCE_LABELS
from musclecontrib.peaks import PEAK_KEYS, force_peaks, peak_method, peak_tables, stance_end_percent  # noqa: F401 (PEAK_KEYS re-exported)
from musclecontrib.qp_infeasibility import summary as infeasibility_summary
from musclecontrib.settings import AnalysisSettings
from musclecontrib.signals import cycle_events, event_source_descriptions, swap_emg_channel_side, time_normalise
from musclecontrib.stage_data import DynamicsOutput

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


def measured_peaks_bw(ds: xr.Dataset, stance_percent: float) -> dict[str, Any] | None:
    """Peaks of the measured forces' mean cycle (BW, % of the cycle), with the total
    (medial + lateral) when both are measured; None without measured forces.

    ``value``/``percent``: the largest value in stance (0 % to ``stance_percent``);
    ``first_peak``/``second_peak``: the stance humps found as for the estimates
    (:func:`musclecontrib.analysis.curve_peaks`; ``second_peak`` null for one hump)."""
    if "measured_force_mean_bw" not in ds:
        return None
    names = [str(v) for v in ds["measured"].values]
    mean = ds["measured_force_mean_bw"].values
    series = {name: mean[:, i] for i, name in enumerate(names)}
    if {"tibiofemoral_medial", "tibiofemoral_lateral"} <= set(series):
        series["tibiofemoral_total"] = series["tibiofemoral_medial"] + series["tibiofemoral_lateral"]
    out: dict[str, Any] = {}
    for name, values in series.items():
        found = curve_peaks(values, stance_percent)
        extreme = found.stance_extreme
        out[name] = {
            "value": None if extreme is None else _rounded(extreme.value, 3),
            "percent": None if extreme is None else float(extreme.percent),
            "at_edge": None if extreme is None else extreme.edge,
            "humps": len(found.humps),
            "first_peak": _peak(found.first),
            "second_peak": _peak(found.second),
        }
    return out


def _rounded(value: float, digits: int) -> float | None:
    """``value`` rounded, or None (JSON null) where it is not finite (failed frames)."""
    return round(value, digits) if np.isfinite(value) else None


def _peak(peak: Any) -> dict[str, Any]:
    """A measured stance peak for summary.json; nulls where there is none."""
    if peak is None:
        return {"percent": None, "value_bw": None, "at_edge": None}
    return {"percent": float(peak.percent), "value_bw": _rounded(peak.value, 3), "at_edge": peak.edge}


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


def peaks_bw(ds: xr.Dataset) -> dict[str, dict[str, Any]]:
    """``peaks_bw``: per key of :data:`PEAK_KEYS`, the value of largest magnitude of the
    mean cycle **in stance** (BW, signed), its timing (% of the cycle) and ``at_edge``
    (:func:`musclecontrib.peaks.peak_tables`; stance ends at ``ds``'s
    ``stance_end_percent`` attribute, else :data:`musclecontrib.peaks.ASSUMED_STANCE_END_PERCENT`)."""
    from musclecontrib.peaks import ASSUMED_STANCE_END_PERCENT

    stance = float(ds.attrs.get("stance_end_percent", ASSUMED_STANCE_END_PERCENT))
    return peak_tables(ds, stance)["peaks_bw"]


def summary(
    out: DynamicsOutput, ds: xr.Dataset, settings: AnalysisSettings, *, synthetic: bool = False
) -> dict[str, Any]:
    """The ``summary.json`` of ``musclecontrib analyse``."""
    kin, result = out.kinematics, out.result
    subject = kin.subject
    rate = kin.trial.point_rate_hz
    offset = kin.frame_offset  # frames cut before a long marker gap
    failed = result.failed_frames
    stance_pct, stance_from = stance_end_percent(out.cycles)
    tables = peak_tables(ds, stance_pct)
    kin_summary = kinematics_summary(kin)
    return {
        "synthetic": synthetic,
        "source": str(kin.trial.source),
        "subject": {
            "mass_kg": subject.body_mass_kg,
            "height_m": kin.trial.subject.height_m,
            "sex": subject.sex,
            "side": subject.side,
            "leg_length_m": subject.leg_length_m,
        },
        "model": {
            "geometry": out.paths.geometry.name,
            "lines": int(out.result.muscle_forces_n.shape[1]),
            "muscles": len(out.paths.geometry.muscle_names),
            "ankle": kin.settings.ankle,
            "dof": int(subject.model.dof),
            "joint_alignment": kin.settings.joint_alignment,
            "ankle_points": kin.settings.ankle_points,
            "patellofemoral": kin.settings.patellofemoral,
        },
        "cycles": [
            {
                "start_s": round((c.start_frame + offset) / rate, 4),  # the file's time
                "end_s": round((c.end_frame + offset) / rate, 4),
                "foot_off_percent": None
                if c.foot_off_frame is None
                else round(100.0 * (c.foot_off_frame - c.start_frame) / (c.end_frame - c.start_frame), 2),
                "plate": None if c.plate_index is None else c.plate_index + 1,  # 1-based, as inspect and C3D
                "events": cycle_events(c),
            }
            for c in out.cycles
        ],
        "event_sources": {
            source: event_source_descriptions(kin.settings.plate_strike, kin.settings.marker_strikes)[source]
            for source in sorted({s for c in out.cycles for s in (c.event_sources or ()) if s is not None})
        },
        "kinematics": {
            "failed_frames": kin_summary["failed_frames"],
            "max_constraint_residual": kin_summary["max_constraint_residual"],
            "marker_rms_mm": kin_summary["marker_rms_mm"]["mean"],
            "marker_spikes": kin_summary.get("marker_spikes"),
            "landmarks": kin.landmarks.summary() if kin.landmarks is not None else None,
            "window": kin.window.summary() if kin.window is not None else None,
        },
        "qp": {
            "solver": result.settings.solver,
            "frames": int(result.status.size),
            "failed": [int(out.frames[i]) for i in failed],
            "fallback": [int(out.frames[i]) for i in result.fallback_frames],
            "failed_status": {str(int(out.frames[i])): str(result.status[i]) for i in failed[:50]},
            "infeasibility": infeasibility_summary(out.infeasibility, out.frames),
            "max_equality_residual": _max_finite(result.equality_residual_n),
            "median_solve_ms": round(1000.0 * float(np.median(result.solve_time_s)), 4),
        },
        **tables,
        "emg_concordance_percent": concordance(out, ds, settings.emg_mapping, limb=subject.side),
        "emg_concordance_note": concordance_note(out, ds, settings.emg_mapping, limb=subject.side),
        **(
            {"emg_informed": emg_informed_summary(out, ds, settings.emg_mapping, limb=subject.side)}
            if out.emg_informed is not None
            else {}
        ),
        "peak_method": peak_method(stance_pct, stance_from),
        "stance_peaks": force_peaks(ds, stance_pct),
        **({"measured_peaks_bw": measured} if (measured := measured_peaks_bw(ds, stance_pct)) is not None else {}),
        "settings": settings.to_dict(),
    }


def fallback_summary(
    out: DynamicsOutput, settings: AnalysisSettings, error: BaseException, *, synthetic: bool = False
) -> dict[str, Any]:
    """The ``summary.json`` written when :func:`summary` itself failed after the
    analysis ran and ``results.nc`` was written: what is known without it (the trial,
    the frames, the failed QP frames, the settings) and the error, so that no analysis
    that wrote ``results.nc`` is left without a summary."""
    result = out.result
    failed = [int(out.frames[i]) for i in result.failed_frames]
    return {
        "synthetic": synthetic,
        "source": str(out.kinematics.trial.source),
        "summary_error": f"{type(error).__name__}: {error}",
        "note": "the summary could not be computed; results.nc holds every force per frame",
        "qp": {
            "frames": int(result.status.size),
            "failed": failed,
            "max_equality_residual": _max_finite(result.equality_residual_n),
        },
        "settings": settings.to_dict(),
    }


def _max_finite(values: Any) -> float | None:
    """The largest finite value, None if there is none. A frame whose QP failed has an
    infinite equality residual; it is listed in ``qp.failed`` with its cause, and the
    maximum residual is the one of the frames that have a solution."""
    values = np.asarray(values, dtype=float)
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else None


def concordance_note(
    out: DynamicsOutput, ds: xr.Dataset, mapping_path: str | None = None, *, limb: str = "right"
) -> str | None:
    """Why the analysed limb has no EMG concordance (None when it has one)."""
    from musclecontrib.analysis import limb_emg_channels, load_emg_mapping

    trial = out.kinematics.trial
    labels = sorted(trial.emg_labels if trial.emg_v is not None else trial.emg_envelopes)
    return limb_emg_channels(labels, load_emg_mapping(mapping_path), list(ds["muscle"].values), limb=limb)[1]


def concordance(
    out: DynamicsOutput, ds: xr.Dataset, mapping_path: str | None = None, *, limb: str = "right"
) -> dict[str, Any] | None:
    """EMG concordance (METHOD.md §8) of each analysed cycle: mean and SD over cycles,
    and per muscle; None when the analysed limb has no EMG that maps to model muscles
    (only that leg's channels are used: :func:`musclecontrib.analysis.limb_emg_channels`;
    :func:`concordance_note` says why). ``mapping_path``: the channel → muscle table
    (default: the packaged one)."""
    from musclecontrib.analysis import emg_concordance, emg_cycle_envelopes, limb_emg_channels, load_emg_mapping

    trial = out.kinematics.trial
    mapping = load_emg_mapping(mapping_path)
    muscles = list(ds["muscle"].values)
    labels = sorted(trial.emg_labels if trial.emg_v is not None else trial.emg_envelopes)
    pairs, _ = limb_emg_channels(labels, mapping, muscles, limb=limb)
    if not pairs:
        return None
    envelopes = emg_cycle_envelopes(trial, out.cycles)
    forces = ds["muscle_force_cycles_bw"]
    per_cycle, per_muscle = [], []
    for k in range(len(out.cycles)):
        f = np.column_stack([forces.isel(cycle=k).sel(muscle=m).values for _, m in pairs])
        e = np.column_stack([envelopes[label][min(k, envelopes[label].shape[0] - 1)] for label, _ in pairs])
        overall, muscle_values = emg_concordance(f, e)
        per_cycle.append(overall)
        per_muscle.append(muscle_values)
    return {
        "mean": round(float(np.mean(per_cycle)), 2),
        "sd": round(float(np.std(per_cycle, ddof=1)), 2) if len(per_cycle) > 1 else 0.0,
        "cycles": len(per_cycle),
        "per_muscle": {m: round(float(v), 1) for (_, m), v in zip(pairs, np.mean(per_muscle, axis=0), strict=True)},
        # The channels as the file labels them (a left limb is analysed mirrored).
        "channels": {(swap_emg_channel_side(label) if limb == "left" else label): m for label, m in pairs},
        "paper": "68.6 ± 4.7 % over 5 cycles (Moissenet et al. 2017)",
    }


def emg_informed_summary(
    out: DynamicsOutput, ds: xr.Dataset, mapping_path: str | None = None, *, limb: str = "right"
) -> dict[str, Any]:
    """``summary.json`` → ``emg_informed``: whether the EMG entered the optimisation, the
    muscles tracked and their gains, the times, the notes, the EMG concordance of the
    solution (flagged: no longer an independent check, the EMG is in the problem) and the
    leave-one-out concordance (each tracked muscle left out of the tracking in turn, its
    concordance with its own EMG on that solution: the independent check)."""
    from musclecontrib.analysis import emg_concordance, emg_cycle_envelopes

    info = out.emg_informed
    data: dict[str, Any] = {
        "applied": bool(info.applied),
        "weight": info.weight,
        "delay_s": info.delay_s,
        "notes": list(info.notes),
    }
    if not info.applied:
        return data
    bw = out.body_weight_n
    tracking = info.tracking
    data |= {
        "muscles": {
            m: {"channel": c, "normalisation": norm, "gain_n": round(float(g), 3), "gain_bw": round(float(g) / bw, 5)}
            for m, c, norm, g in zip(
                tracking.muscles, tracking.channels, tracking.normalisation, info.gains_n, strict=True
            )
        },
        "polished": bool(info.polished),
        "coupled_qp_s": round(info.coupled_time_s, 4),
        "per_frame_qp_s": round(info.per_frame_time_s, 4),
        "time_ratio": round(info.coupled_time_s / info.per_frame_time_s, 2) if info.per_frame_time_s > 0 else None,
    }
    solution = concordance(out, ds, mapping_path, limb=limb)
    data["concordance_percent"] = (
        None
        if solution is None
        else {
            "mean": solution["mean"],
            "per_muscle": solution["per_muscle"],
            "flag": "not independent: the EMG entered the optimisation (see leave_one_out_concordance_percent)",
        }
    )
    if info.leave_one_out_n:
        positions = {int(f): i for i, f in enumerate(out.frames)}
        envelopes = emg_cycle_envelopes(out.kinematics.trial, out.cycles)
        per_muscle = {}
        for muscle, force in info.leave_one_out_n.items():
            channels = tracking.channels[tracking.muscles.index(muscle)].split("+")
            values = []
            for k, c in enumerate(out.cycles):
                f = time_normalise(force / bw, positions[c.start_frame], positions[c.end_frame])
                e = np.mean([envelopes[ch][min(k, envelopes[ch].shape[0] - 1)] for ch in channels], axis=0)
                values.append(emg_concordance(f[:, None], e[:, None])[0])
            per_muscle[muscle] = round(float(np.mean(values)), 1)
        data["leave_one_out_concordance_percent"] = {
            "mean": round(float(np.mean(list(per_muscle.values()))), 2),
            "per_muscle": per_muscle,
        }
    return data


def write_summary(data: dict[str, Any], path: str | Path) -> Path:
    """Write ``summary.json`` atomically."""
    return write_json(path, data)


def contribution_curves(out: DynamicsOutput, contrib: Any) -> dict[str, Any]:
    """``{force: ForceCurves}`` of every force the figures draw
    (:func:`musclecontrib.force_curves.available_forces`), per muscle: what
    :func:`contribution_summary` ranks and :func:`contribution_dataset` stores (compute
    it once and pass it to both)."""
    from musclecontrib.force_curves import all_force_curves

    return all_force_curves(contrib, out)


def _ranked(top: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """``top_contributors`` entry of one force: the names on each side, then the peaks."""
    return {side: [entry["name"] for entry in top[side]] for side in ("positive", "negative")} | {"peaks": top}


def contribution_summary(out: DynamicsOutput, contrib: Any, curves: dict[str, Any] | None = None) -> dict[str, Any]:
    """``closure`` and ``top_contributors`` of ``summary.json`` (METHOD.md §§7–8).

    ``contrib`` is :func:`musclecontrib.contributions.compute_contributions`'s output
    (lines, pooled here into muscles) or its muscle pooling. Lines are pooled into
    muscles; each force's mean cycle (over the analysed cycles) of every muscle and of
    gravity is ranked by :func:`~musclecontrib.contributions.top_contributors` against
    the maximum of the sum of its contributions over the mean cycle, by
    :func:`musclecontrib.force_curves.force_curves` (the figures use the same). Each
    entry is the contributor's **own** extreme anywhere over the mean cycle and where it
    occurs, not its share at the force's peak: the shares at the peaks are
    ``summary.json`` → ``stance_peaks`` (:func:`musclecontrib.peaks.force_peaks`). The
    motion remainder is not ranked: ``closure`` reports its size, split into its support
    and inertial parts (:func:`~musclecontrib.contributions.closure_errors`), and how
    much the muscles' shares cancel
    (:func:`~musclecontrib.contributions.cancellation_ratios`, per muscle). Names and
    units as in :mod:`musclecontrib.force_curves`. ``curves``:
    :func:`contribution_curves`'s output, computed here when not given.
    """
    from musclecontrib.contributions import cancellation_ratios, closure_errors
    from musclecontrib.force_curves import muscle_level

    closure = closure_errors(contrib, out)
    pooled = muscle_level(contrib, out)
    curves = curves if curves is not None else contribution_curves(out, pooled)
    top = {name: _ranked(fc.top) for name, fc in curves.items()}
    return {
        "closure": {
            "grf_max_abs_error_bw": closure["grf_max_abs_error_bw"],
            "grf_moment_max_abs_error_bw_m": closure["grf_moment_max_abs_error_bw_m"],
            "lambda1_max_abs_error_bw": closure["lambda1_max_abs_error_bw"],
            "remainder_peak_bw": closure["remainder_peak_bw"],
            "remainder_support_peak_bw": closure["remainder_support_peak_bw"],
            "remainder_inertial_peak_bw": closure["remainder_inertial_peak_bw"],
            # JSON has no NaN: a force that is zero throughout has no ratio (null).
            "cancellation_ratio": {
                k: (v if np.isfinite(v) else None) for k, v in cancellation_ratios(pooled, out).items()
            },
        },
        "top_contributors": top,
        "contribution_settings": contrib.settings.to_dict(),
        "contribution_metric": contrib.settings.metric,
    }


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
