"""Analysis of results: pooling lines into muscles, time normalisation, cycle means,
peaks (METHOD.md §8), and the report of the kinematics stage.

Pure functions on NumPy arrays with time along axis 0; :mod:`musclecontrib.results`
labels them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.constants import CYCLE_POINTS
from musclecontrib.joint_angles import ANGLE_NAMES
from musclecontrib.preprocess import swap_side_label
from musclecontrib.protocol import load_protocol
from musclecontrib.signals import Cycle, cycle_events, time_normalise
from musclecontrib.signals.emg import emg_channel_key, emg_channel_side, swap_emg_channel_side
from musclecontrib.stage_data import KinematicsOutput

if TYPE_CHECKING:
    from musclecontrib.trial import Trial


def pool_lines(values: NDArray[np.float64], pooling: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sum the lines of action of each muscle.

    Parameters
    ----------
    values
        ``(..., n_lines)`` per-line quantities (forces or contributions).
    pooling
        ``(n_muscles, n_lines)`` 0/1 matrix (:meth:`MuscleGeometry.pooling_matrix`).

    Returns
    -------
    numpy.ndarray
        ``(..., n_muscles)``. NaN lines propagate to their muscle.
    """
    return values @ pooling.T


def normalise_cycles(
    values: NDArray[np.float64], cycles: Sequence[Cycle], *, first_frame: int = 0, n_points: int = CYCLE_POINTS
) -> NDArray[np.float64]:
    """Each cycle of a series resampled to 0–100 % of the cycle.

    Parameters
    ----------
    values
        ``(n_frames, ...)`` series; frame ``k`` of the array is trial frame
        ``first_frame + k``.
    cycles
        Cycles in trial frames.
    first_frame
        Trial frame of ``values[0]``.
    n_points
        Points per cycle (101: 0, 1, …, 100 %).

    Returns
    -------
    numpy.ndarray
        ``(n_cycles, n_points, ...)``.
    """
    return np.stack(
        [
            time_normalise(values, c.start_frame - first_frame, c.end_frame - first_frame, n_points=n_points)
            for c in cycles
        ]
    )


def cycle_mean_sd(normalised: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean and standard deviation over cycles (axis 0); SD is 0 for a single cycle."""
    mean = np.mean(normalised, axis=0)
    sd = np.std(normalised, axis=0, ddof=1) if normalised.shape[0] > 1 else np.zeros_like(mean)
    return mean, sd


def pooled_mean_sd(
    means: NDArray[np.float64], sds: NDArray[np.float64], counts: Sequence[int]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean and sample SD over all the cycles of several trials, from each trial's
    mean, sample SD and number of cycles (axis 0: trials).

    Exact: with ``N = Σ n_i`` and ``m = Σ n_i·m_i / N``, the variance of the pooled
    cycles is ``(Σ (n_i − 1)·s_i² + Σ n_i·(m_i − m)²) / (N − 1)``; SD 0 for one cycle.

    Parameters
    ----------
    means, sds
        ``(n_trials, ...)`` per-trial means and sample SDs over their cycles (SD 0 for a
        trial of one cycle).
    counts
        ``(n_trials,)`` cycles per trial (≥ 1).
    """
    m_i = np.asarray(means, dtype=float)
    s_i = np.asarray(sds, dtype=float)
    n_i = np.asarray(counts, dtype=float).reshape((-1,) + (1,) * (m_i.ndim - 1))
    if m_i.shape != s_i.shape or n_i.shape[0] != m_i.shape[0] or np.any(n_i < 1):
        raise ValueError(
            f"pooled_mean_sd: means {m_i.shape}, sds {s_i.shape} and counts {n_i.ravel().tolist()} do not fit"
        )
    total = float(np.sum(n_i))
    mean = np.sum(n_i * m_i, axis=0) / total
    if total <= 1:
        return mean, np.zeros_like(mean)
    var = (np.sum((n_i - 1) * s_i**2, axis=0) + np.sum(n_i * (m_i - mean) ** 2, axis=0)) / (total - 1)
    return mean, np.sqrt(np.maximum(var, 0.0))


def signed_extreme(series: NDArray[np.float64], axis: int = 0) -> NDArray[np.float64]:
    """The value of largest magnitude along ``axis``, with its sign (NaN ignored)."""
    filled = np.where(np.isfinite(series), series, 0.0)
    index = np.argmax(np.abs(filled), axis=axis)
    return np.take_along_axis(series, np.expand_dims(index, axis), axis=axis).squeeze(axis)


def extreme_timing(series: NDArray[np.float64], axis: int = 0) -> NDArray[np.intp]:
    """Index of the value of largest magnitude along ``axis`` (NaN ignored)."""
    index: NDArray[np.intp] = np.argmax(np.abs(np.where(np.isfinite(series), series, 0.0)), axis=axis)
    return index


def stance_peaks(
    series: NDArray[np.float64], stance_end_percent: float, split_percent: float = 30.0
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The two stance peaks of a mean-cycle curve (0–100 %) split at a fixed %: the
    largest magnitude before ``split_percent`` and between it and the end of stance.

    Used by the in-vivo comparison (:mod:`musclecontrib.validation`) only; a window's
    edge can hold its "peak" (a falling slope at ``split_percent``). ``summary.json``'s
    peaks come from :func:`curve_peaks`, which finds the force's own humps.

    Returns
    -------
    ((percent, value), (percent, value))
        A window without a finite value (every frame of it failed) gives
        ``(nan, nan)``.
    """
    pct = np.linspace(0.0, 100.0, series.shape[0])
    out = []
    for lo, hi in ((0.0, split_percent), (split_percent, stance_end_percent)):
        inside = (pct >= lo) & (pct <= hi) & np.isfinite(series)
        if not inside.any():
            out.append((float("nan"), float("nan")))
            continue
        k = int(np.argmax(np.abs(np.where(inside, series, 0.0))))
        out.append((float(pct[k]), float(series[k])))
    return out[0], out[1]


#: A hump of |F| counts as a stance peak when its prominence is at least this fraction
#: of the force's largest magnitude in stance. Our choice (METHOD.md prescribes no peak
#: finder): it keeps the loading-response and push-off humps of walking and drops the
#: shoulders and wiggles of a slowly falling curve. Recorded in ``summary.json``.
PEAK_PROMINENCE_FRACTION: float = 0.1

#: Magnitudes at or below this (BW, or BW·LL for moments) hold no peak: a force that
#: is zero throughout a window (the ground reaction in swing, a slack ligament).
PEAK_FLOOR: float = 1e-6


@dataclass(frozen=True)
class Peak:
    """A peak of a mean-cycle curve (0–100 %).

    Attributes
    ----------
    index
        Point of the mean cycle (``percent = 100·index/(n_points − 1)``).
    percent
        % of the cycle.
    value
        The curve's value there, with its sign (same unit as the curve).
    prominence
        Prominence of ``|curve|`` there within its window
        (:func:`scipy.signal.peak_prominences`, the window read as 0 outside), same unit.
    edge
        ``"cycle_start"`` (0 %, heel strike), ``"cycle_end"`` (100 %), ``"stance_end"``
        (the last point of stance: the curve still rises at foot-off),
        ``"swing_start"`` (the first point of swing), or None inside its window.
    """

    index: int
    percent: float
    value: float
    prominence: float
    edge: str | None


@dataclass(frozen=True)
class CurvePeaks:
    """Peaks of one mean-cycle curve, by :func:`curve_peaks`.

    Attributes
    ----------
    humps
        Every hump of ``|curve|`` in stance whose prominence passes the criterion, in
        time order (the stance extreme is always one: its prominence is its height).
    first, second
        The two highest humps (largest ``|F|``) in time order; ``second`` is None for a
        curve of one hump in stance; both None for a curve that is zero (or NaN) in
        stance.
    stance_extreme, swing_extreme, cycle_extreme
        The value of largest magnitude in stance, in swing and over the whole cycle.
    stance_end_index
        The last point of stance (the window is points ``0 … stance_end_index``).
    """

    humps: tuple[Peak, ...]
    first: Peak | None
    second: Peak | None
    stance_extreme: Peak | None
    swing_extreme: Peak | None
    cycle_extreme: Peak | None
    stance_end_index: int


def stance_end_index(n_points: int, stance_end_percent: float) -> int:
    """The last point of a mean cycle of ``n_points`` (0–100 %) at or before
    ``stance_end_percent`` (foot-off), at least 1 and at most ``n_points − 2`` so that
    stance and swing each hold a point."""
    step = 100.0 / (n_points - 1)
    k = int(np.floor(stance_end_percent / step + 1e-9))
    return int(min(max(k, 1), n_points - 2))


def _edge(index: int, start: int, stop: int, n_points: int, stance_end: int) -> str | None:
    """The edge label of a peak at ``index`` of the window ``start … stop − 1``."""
    if index == 0:
        return "cycle_start"
    if index == n_points - 1:
        return "cycle_end"
    if index == stance_end and stop - 1 == stance_end:
        return "stance_end"
    if index == stance_end + 1 and start == stance_end + 1:
        return "swing_start"
    return None


def _magnitude(series: NDArray[np.float64]) -> NDArray[np.float64]:
    """|series| with non-finite points (failed frames) read as 0."""
    return np.where(np.isfinite(series), np.abs(series), 0.0)


def _window_extreme(series: NDArray[np.float64], start: int, stop: int, stance_end: int) -> Peak | None:
    """The value of largest magnitude in points ``start … stop − 1``; None when every
    magnitude there is at most :data:`PEAK_FLOOR` (or NaN)."""
    mag = _magnitude(series[start:stop])
    if mag.size == 0 or float(np.max(mag)) <= PEAK_FLOOR:
        return None
    k = start + int(np.argmax(mag))
    n = series.shape[0]
    return Peak(k, 100.0 * k / (n - 1), float(series[k]), float(mag[k - start]), _edge(k, start, stop, n, stance_end))


def window_humps(
    series: NDArray[np.float64], start: int, stop: int, *, stance_end: int, min_prominence: float
) -> tuple[Peak, ...]:
    """Humps of ``|series|`` in points ``start … stop − 1`` whose prominence is at least
    ``min_prominence`` (and whose height exceeds :data:`PEAK_FLOOR`), in time order.

    :func:`scipy.signal.find_peaks` on the magnitude, the window padded with 0 on both
    sides so that a maximum at the window's first or last point is a hump (flagged by
    its ``edge``). NaN points read as 0: they hold no peak and split a hump.
    """
    from scipy.signal import find_peaks

    mag = _magnitude(series[start:stop])
    padded = np.concatenate([[0.0], mag, [0.0]])
    found, props = find_peaks(padded, prominence=max(float(min_prominence), 0.0), height=PEAK_FLOOR)
    n = series.shape[0]
    out = []
    for position, prominence in zip(found, props["prominences"], strict=True):
        k = start + int(position) - 1
        out.append(
            Peak(k, 100.0 * k / (n - 1), float(series[k]), float(prominence), _edge(k, start, stop, n, stance_end))
        )
    return tuple(out)


def curve_peaks(
    series: NDArray[np.float64], stance_end_percent: float, *, prominence_fraction: float = PEAK_PROMINENCE_FRACTION
) -> CurvePeaks:
    """The stance peaks of a mean-cycle curve (0–100 %, ``n_points`` ≥ 3), its stance,
    swing and whole-cycle extremes.

    Stance is the points from 0 % to ``stance_end_percent`` (the mean foot-off), swing
    the rest. A peak is a hump of the force's **magnitude** ``|F|`` (so a compression
    read as negative, a traction, a braking ground reaction are peaks like a positive
    compression), reported with its signed value. A hump counts when its prominence is
    at least ``prominence_fraction`` × the largest ``|F|`` in stance
    (:func:`window_humps`); the first and second peaks are the two highest of them, in
    time order (the stance extreme is always one). Height, not prominence, ranks them:
    a heel-strike transient can be more prominent than a late-stance hump that stands
    on a falling slope (Schreiber's tibiofemoral total: 0.68 BW at 2 %, prominence
    0.24, against 0.91 BW at 56 %, prominence 0.18); it is still listed in ``humps``.
    """
    values = np.asarray(series, dtype=float)
    n = values.shape[0]
    end = stance_end_index(n, stance_end_percent)
    stance_extreme = _window_extreme(values, 0, end + 1, end)
    humps: tuple[Peak, ...] = ()
    if stance_extreme is not None:
        humps = window_humps(
            values, 0, end + 1, stance_end=end, min_prominence=prominence_fraction * abs(stance_extreme.value)
        )
    chosen = sorted(sorted(humps, key=lambda p: -abs(p.value))[:2], key=lambda p: p.index)
    return CurvePeaks(
        humps=humps,
        first=chosen[0] if chosen else None,
        second=chosen[1] if len(chosen) > 1 else None,
        stance_extreme=stance_extreme,
        swing_extreme=_window_extreme(values, end + 1, n, end),
        cycle_extreme=_window_extreme(values, 0, n, end),
        stance_end_index=end,
    )


#: The seven gait phases of the EMG concordance (METHOD.md §8), % of the cycle.
CONCORDANCE_PHASES: tuple[tuple[float, float], ...] = (
    (0.0, 10.0),
    (10.0, 30.0),
    (30.0, 50.0),
    (50.0, 60.0),
    (60.0, 73.0),
    (73.0, 87.0),
    (87.0, 100.0),
)


def load_emg_mapping(path: str | None = None) -> dict[str, str]:
    """EMG channel → model muscle table: the packaged ``data/emg/channels.json`` or a
    JSON file of the same form (``{"channels": {label: muscle}}``)."""
    import json
    from importlib import resources
    from pathlib import Path

    from musclecontrib.errors import MuscleContribError

    if path is None:
        text = (resources.files("musclecontrib") / "data" / "emg" / "channels.json").read_text(encoding="utf-8")
    else:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as error:
            raise MuscleContribError(f"{path}: cannot read the EMG mapping ({error.strerror})") from None
    try:
        return {emg_channel_key(str(k)): str(v) for k, v in json.loads(text)["channels"].items()}
    except (ValueError, KeyError, AttributeError) as error:
        raise MuscleContribError(f"{path or 'channels.json'}: not an EMG mapping ({error})") from None


def emg_muscle(label: str, mapping: dict[str, str]) -> str | None:
    """The model muscle of an EMG channel label, or None.

    The side (prefix, word or suffix) is removed, then the label is compared with the
    mapping's keys in lower case with spaces, dots and hyphens read as ``_``
    (``"R Tibialis Anterior"`` → ``tibialis_anterior``).
    """
    return mapping.get(emg_channel_key(label))


def limb_emg_channels(
    labels: Sequence[str], mapping: dict[str, str], muscles: Sequence[str], *, limb: str = "right"
) -> tuple[list[tuple[str, str]], str | None]:
    """The EMG channels of the analysed limb, paired with model muscles.

    ``labels`` are those of the trial *as analysed* (a left limb is mirrored into a
    right one, and its channel labels swap sides with it), so the analysed limb's
    channels are those labelled for the right side. Channels of the other leg are never
    used. Channels whose label names no side are used only when no channel names one
    (a one-leg recording such as the authors' ``emg.mat``, which belongs to the limb of
    its cycle).

    Parameters
    ----------
    limb
        The analysed limb in the lab (``"right"``/``"left"``), for the messages only.

    Returns
    -------
    pairs, reason
        ``[(label, muscle), ...]`` and None, or ``[]`` and why there is no concordance.
    """
    if not labels:
        return [], "the trial has no EMG"
    sides = {label: emg_channel_side(label) for label in labels}
    any_sided = any(side is not None for side in sides.values())
    own = [label for label in labels if sides[label] == "right" or (sides[label] is None and not any_sided)]
    other = "left" if limb == "right" else "right"
    if not own:
        return [], (
            f"no EMG channel of the {limb} leg (the {len(labels)} channels are of the {other} leg"
            + (" or name no side" if not all(sides.values()) else "")
            + ")"
        )
    pairs = [(label, emg_muscle(label, mapping)) for label in own]
    kept = [(label, m) for label, m in pairs if m is not None and m in muscles]
    if not kept:
        shown = [swap_emg_channel_side(label) if limb == "left" else label for label in own]
        return [], f"none of the {limb} leg's EMG channels ({', '.join(shown)}) maps to a model muscle"
    return kept, None


def phase_activity(curves: NDArray[np.float64], threshold: float = 0.2) -> NDArray[np.bool_]:
    """Activity per phase of curves over a normalised cycle (METHOD.md §8).

    Parameters
    ----------
    curves
        ``(n_points, n_muscles)`` over 0–100 % (any units; EMG envelopes or forces).
    threshold
        A muscle is active in a phase when its mean over the phase exceeds this
        fraction of its maximum over the cycle.

    Returns
    -------
    numpy.ndarray
        ``(7, n_muscles)`` booleans, phases of :data:`CONCORDANCE_PHASES`.
    """
    pct = np.linspace(0.0, 100.0, curves.shape[0])
    peak = np.nanmax(curves, axis=0)
    out = np.zeros((len(CONCORDANCE_PHASES), curves.shape[1]), dtype=bool)
    for k, (lo, hi) in enumerate(CONCORDANCE_PHASES):
        inside = (pct >= lo) & (pct < hi) if hi < 100.0 else (pct >= lo) & (pct <= hi)
        out[k] = np.nanmean(curves[inside], axis=0) > threshold * peak
    return out


def emg_concordance(
    forces: NDArray[np.float64], emg: NDArray[np.float64], *, threshold: float = 0.2
) -> tuple[float, NDArray[np.float64]]:
    """Concordance between estimated forces and EMG envelopes (Dickerson 2007; Giroux 2013).

    Parameters
    ----------
    forces, emg
        ``(n_points, n_muscles)`` on the same normalised cycle, columns paired.

    Returns
    -------
    overall_percent, per_muscle_percent
        % of the muscle × phase cells where both agree (active or inactive), overall
        and per muscle ``(n_muscles,)``.
    """
    agree = phase_activity(forces, threshold) == phase_activity(emg, threshold)
    return float(100.0 * agree.mean()), 100.0 * agree.mean(axis=0)


def emg_cycle_envelopes(
    trial: "Trial", cycles: Sequence[Cycle], *, n_points: int = CYCLE_POINTS
) -> dict[str, NDArray[np.float64]]:
    """EMG envelopes of a trial on each cycle: ``{label: (n_cycles, n_points)}``.

    Raw EMG (C3D) is enveloped with :func:`musclecontrib.signals.emg_envelope`
    (METHOD.md §8) at the analog rate and cut at the cycles' strike times; envelopes
    already given over a normalised cycle (the authors' ``emg.mat``) are used as they
    are (one cycle, resampled to ``n_points``).
    """
    from musclecontrib.signals import emg_envelope

    if trial.emg_v is not None and trial.emg_labels and trial.analog_rate_hz:
        envelope = emg_envelope(trial.emg_v, trial.analog_rate_hz)
        ratio = trial.analog_rate_hz / trial.point_rate_hz
        out = {}
        for k, label in enumerate(trial.emg_labels):
            rows = []
            for c in cycles:
                a, b = int(round(c.start_frame * ratio)), int(round(c.end_frame * ratio))
                b = min(b, envelope.shape[0] - 1)
                rows.append(time_normalise(envelope[:, k], a, b, n_points=n_points))
            out[label] = np.stack(rows)
        return out
    return {
        label: time_normalise(np.asarray(curve, dtype=float), 0, len(curve) - 1, n_points=n_points)[None]
        for label, curve in trial.emg_envelopes.items()
    }


def emg_frame_envelopes(
    trial: "Trial", frames: NDArray[np.intp], labels: Sequence[str], *, delay_s: float = 0.0
) -> NDArray[np.float64]:
    """Envelopes of the channels ``labels`` at the trial's ``frames``, delayed:
    ``(n_frames, n_labels)``, the envelope at each frame's time minus ``delay_s``.

    Raw EMG (C3D) is enveloped at the analog rate (:func:`musclecontrib.signals.emg_envelope`,
    METHOD.md §8) and read at ``frame/point_rate − delay`` by linear interpolation (held
    at the first sample before the recording starts). Envelopes given over the file's
    one cycle (the toolbox format: ``emg.mat``'s 101 points, the Grand Challenge files'
    one value per frame) span the file's frames from the first to the last; a time before
    the first frame wraps to the cycle's end (a gait cycle's end is its start). Units: the envelope's.
    """
    from musclecontrib.signals import emg_envelope

    times = np.asarray(frames, dtype=float) / trial.point_rate_hz - delay_s
    if trial.emg_v is not None and trial.emg_labels and trial.analog_rate_hz:
        index = [trial.emg_labels.index(label) for label in labels]
        envelope = emg_envelope(trial.emg_v[:, index], trial.analog_rate_hz)
        sample_times = np.arange(envelope.shape[0]) / trial.analog_rate_hz
        return np.column_stack([np.interp(times, sample_times, envelope[:, k]) for k in range(len(index))])
    duration = (trial.n_frames - 1) / trial.point_rate_hz
    out = []
    for label in labels:
        curve = np.asarray(trial.emg_envelopes[label], dtype=float)
        phase = np.linspace(0.0, duration, curve.size)
        out.append(np.interp(np.where(times < 0.0, times + duration, times), phase, curve))
    return np.column_stack(out) if out else np.zeros((len(frames), 0))


def emg_tracking(
    trial: "Trial",
    frames: NDArray[np.intp],
    muscle_names: Sequence[str],
    pooling: NDArray[np.float64],
    *,
    mapping_path: str | None = None,
    delay_s: float = 0.05,
    limb: str = "right",
) -> tuple[Any, str | None]:
    """The measured envelopes that enter the EMG-informed optimisation
    (:class:`musclecontrib.optimisation_emg.EmgTracking`), or None and why.

    The analysed limb's channels only (:func:`limb_emg_channels`: the other leg's are
    never used), mapped to model muscles by the EMG map (``mapping_path`` or the packaged
    ``data/emg/channels.json``); delayed by ``delay_s`` (:func:`emg_frame_envelopes`);
    normalised by the channel's MVC where the file gives it (``Trial.emg_mvc``), else by
    the channel's maximum over the analysed frames; negative values (filter undershoot)
    set to 0. Two channels of one muscle are averaged after normalisation. A muscle's
    lines share its envelope (the tracking is on the muscle's force, the sum of its
    lines: the ``pooling`` row).
    """
    from musclecontrib.optimisation_emg import EmgTracking

    labels = sorted(trial.emg_labels if trial.emg_v is not None else trial.emg_envelopes)
    pairs, reason = limb_emg_channels(labels, load_emg_mapping(mapping_path), list(muscle_names), limb=limb)
    if not pairs:
        return None, reason
    envelopes = emg_frame_envelopes(trial, frames, [label for label, _ in pairs], delay_s=delay_s)
    methods = []
    for k, (label, _) in enumerate(pairs):
        mvc = trial.emg_mvc.get(label)
        if mvc is not None:
            envelopes[:, k] /= mvc
            methods.append("MVC")
        else:
            top = np.nanmax(envelopes[:, k]) if np.isfinite(envelopes[:, k]).any() else np.nan
            envelopes[:, k] = envelopes[:, k] / top if np.isfinite(top) and top > 0 else envelopes[:, k]
            methods.append("trial maximum")
    envelopes = np.maximum(envelopes, 0.0)
    muscles = list(dict.fromkeys(m for _, m in pairs))
    columns, channels, normalisation = [], [], []
    for muscle in muscles:
        ks = [k for k, (_, m) in enumerate(pairs) if m == muscle]
        columns.append(envelopes[:, ks].mean(axis=1))
        channels.append("+".join(pairs[k][0] for k in ks))
        normalisation.append("/".join(dict.fromkeys(methods[k] for k in ks)))
    rows = np.array([pooling[list(muscle_names).index(m)] for m in muscles])
    notes = []
    if any(m == "MVC" for m in methods):
        over = [pairs[k][0] for k in range(len(pairs)) if methods[k] == "MVC" and np.nanmax(envelopes[:, k]) > 1.0]
        if over:
            notes.append(
                f"envelope above its MVC value for {', '.join(over)} (MVC normalisation kept; "
                "the free gain absorbs the scale)"
            )
    return EmgTracking(
        tuple(muscles), tuple(channels), np.column_stack(columns), rows, tuple(normalisation), tuple(notes)
    ), None


# ------------------------------------------------------------------ kinematics report
def _nan_range(values: NDArray[np.float64]) -> float:
    """max − min over the finite values (NaN when none)."""
    finite = values[np.isfinite(values)]
    return float(np.ptp(finite)) if finite.size else float("nan")


def _nan_max(values: NDArray[np.float64]) -> float | None:
    """Largest finite value; None (JSON null) when there is none."""
    finite = values[np.isfinite(values)]
    return float(np.max(finite)) if finite.size else None


def _finite_round(value: float, digits: int) -> float | None:
    return round(value, digits) if np.isfinite(value) else None


def _landmark_summary(output: KinematicsOutput) -> dict[str, Any] | None:
    """The landmark report with each reconstructed segment's fit residual per frame (mm)."""
    if output.landmarks is None:
        return None
    data = output.landmarks.summary()
    for entry, fit in zip(data["reconstructed_from_static"], output.landmarks.reconstructed, strict=True):
        entry["residual_mm_per_frame"] = [
            None if not np.isfinite(v) else round(1000.0 * float(v), 3) for v in fit.residual_m
        ]
    return data


def _lab_marker_labels(output: KinematicsOutput) -> list[str]:
    """The kinematics' marker labels as the file names them: a left limb is solved
    mirrored, its markers under the right side's labels, swapped back here."""
    labels = list(output.result.marker_labels)
    if output.subject.side != "left" or output.trial.segment_q:
        return labels
    protocol = load_protocol(output.settings.protocol)
    prefixes = (protocol.side_prefix["right"], protocol.side_prefix["left"])
    return [swap_side_label(label, prefixes) for label in labels]


def kinematics_summary(output: KinematicsOutput) -> dict[str, Any]:
    """JSON-ready report of the kinematics stage (``musclecontrib kinematics``).

    Per cycle: the range (max − min) of each joint angle and of the knee's
    anterior–posterior translation, the largest constraint residual, and the marker
    RMS residual (mean over frames and the worst marker's mean), with the segment
    lengths and the frames that did not converge. Markers are named as in the file (a
    left limb's too, though it is solved mirrored). ``marker_spikes`` lists the spikes
    removed before gap filling (marker, first and last frame of the trial as read,
    largest deviation in mm; frames of the arrays, 0-based); None when not searched.
    """
    result = output.result
    offset = output.frame_offset  # frames cut before a long gap
    labels = _lab_marker_labels(output)
    per_marker_mm = 1000.0 * np.nanmean(result.marker_residual_m, axis=0)
    cycles = []
    for cycle in output.cycles:
        sl = cycle.frames
        ranges = {
            f"{joint}_{name}": _finite_round(_nan_range(output.angles_deg[joint][sl, k]), 2)
            for joint in ("hip", "knee", "ankle")
            for k, name in enumerate(ANGLE_NAMES[joint])
        }
        residual = result.marker_residual_m[sl]
        worst = int(np.nanargmax(np.nanmean(residual, axis=0)))
        cycles.append(
            {
                "start_s": round((cycle.start_frame + offset) / output.trial.point_rate_hz, 4),  # the file's time
                "end_s": round((cycle.end_frame + offset) / output.trial.point_rate_hz, 4),
                "foot_off_s": None
                if cycle.foot_off_frame is None
                else round((cycle.foot_off_frame + offset) / output.trial.point_rate_hz, 4),
                "plate": None if cycle.plate_index is None else cycle.plate_index + 1,  # 1-based, as inspect and C3D
                "events_from": cycle.events_from,
                "events": cycle_events(cycle),
                "angle_ranges_deg": ranges,
                "knee_anterior_translation_range_mm": _finite_round(
                    1000.0 * _nan_range(output.knee_translation_m[sl, 1]), 2
                ),
                "max_constraint_residual": _nan_max(result.constraint_residual[sl]),
                "marker_rms_mm": {
                    "mean": round(float(1000.0 * np.nanmean(result.marker_rms_m[sl])), 3),
                    "worst_marker": labels[worst],
                    "worst_marker_mean": round(float(1000.0 * np.nanmean(residual[:, worst])), 3),
                },
                "converged_frames": int(np.sum(result.converged[sl])),
                "frames": int(sl.stop - sl.start),
            }
        )
    return {
        "source": str(output.trial.source),
        "side": output.subject.side,
        "model": {
            "ankle": output.settings.ankle,
            "ankle_points": output.settings.ankle_points,
            "patellofemoral": output.settings.patellofemoral,
            "dof": int(output.subject.model.dof),
            "built_from": output.subject.source,
        },
        "frames": int(result.q.shape[0]),
        "failed_frames": [int(i) for i in result.failed_frames],
        "max_constraint_residual": _nan_max(result.constraint_residual),
        "marker_rms_mm": {
            "mean": round(float(1000.0 * np.nanmean(result.marker_rms_m)), 3),
            "per_marker": {label: round(float(v), 3) for label, v in zip(labels, per_marker_mm, strict=True)},
        },
        "segment_lengths_m": {k: round(v, 5) for k, v in output.subject.segment_lengths_m.items()},
        "marker_spikes": None if output.spikes is None else [s.to_dict() for s in output.spikes.spikes],
        "landmarks": _landmark_summary(output),
        "window": output.window.summary() if output.window is not None else None,
        "cycles": cycles,
        "settings": output.settings.to_dict(),
    }


def normalised_angles(output: KinematicsOutput, cycle: Cycle, n_points: int = 101) -> dict[str, NDArray[np.float64]]:
    """Joint angles of one cycle on 0–100 % (``n_points``), degrees."""
    return {
        joint: time_normalise(values, cycle.start_frame, cycle.end_frame, n_points=n_points)
        for joint, values in output.angles_deg.items()
    }
