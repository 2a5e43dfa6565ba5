"""The ``summary.json`` of ``musclecontrib analyse`` and its parts: the trial, model,
cycles, kinematics and QP sections, the peaks (estimated and measured in vivo), the EMG
concordance, the EMG-informed optimisation's report, the contributions' closure and
top contributors, and the fallback summary written when the summary itself fails.

Every public name is also importable from :mod:`musclecontrib.results`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from musclecontrib.analysis import curve_peaks, kinematics_summary
from musclecontrib.io.writers import write_json
from musclecontrib.peaks import force_peaks, peak_method, peak_tables, stance_end_percent
from musclecontrib.qp_infeasibility import summary as infeasibility_summary
from musclecontrib.results_dataset import contribution_curves
from musclecontrib.settings import AnalysisSettings
from musclecontrib.signals import cycle_events, event_source_descriptions, swap_emg_channel_side, time_normalise
from musclecontrib.stage_data import DynamicsOutput

__all__ = [
    "concordance",
    "concordance_note",
    "contribution_summary",
    "emg_informed_summary",
    "fallback_summary",
    "measured_peaks_bw",
    "peaks_bw",
    "summary",
    "write_summary",
]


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


def peaks_bw(ds: xr.Dataset) -> dict[str, dict[str, Any]]:
    """``peaks_bw``: per key of :data:`~musclecontrib.peaks.PEAK_KEYS`, the value of largest
    magnitude of the mean cycle **in stance** (BW, signed), its timing (% of the cycle) and ``at_edge``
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
