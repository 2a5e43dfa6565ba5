"""Marker spikes (tracking glitches): a marker off its own smooth trajectory by at
least 1 cm for at most 30 ms, found and removed before gap filling.

Part of :mod:`musclecontrib.signals` (see its docstring for the conventions).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from musclecontrib.signals.common import SignalError, _frames_text, _where

#: Default smallest deviation of a marker from its own smooth trajectory that can count
#: as a spike, m. A gait-lab marker is tracked to well under a millimetre and soft-tissue
#: artefact is smooth, so a centimetre that appears and vanishes within a few frames is a
#: tracking glitch (label swap, ghost marker); clean markers never come near it.
DEFAULT_SPIKE_THRESHOLD_M: float = 0.01

#: Default factor on the marker's robust noise SD (from the median absolute deviation)
#: above which a deviation may count as a spike (the larger of this and the floor wins).
DEFAULT_SPIKE_NOISE_FACTOR: float = 8.0

#: Default longest spike, s (3 frames at 100 Hz); longer deviations are movement.
DEFAULT_MAX_SPIKE_S: float = 0.03

# sd of the fourth difference / 6 of white noise of unit sd: sqrt(70) / 6
_D4_NOISE_GAIN = math.sqrt(70.0) / 6.0
# MAD -> sd of a normal distribution
_MAD_TO_SD = 1.482602218505602
# safety factor on the limit of a run judged from one side only (extrapolated)
_ONE_SIDED_FACTOR = 2.0


@dataclass(frozen=True)
class Spike:
    """A short run of frames in which one marker jumps off its own smooth trajectory.

    Attributes
    ----------
    marker
        Marker label.
    start_frame, stop_frame
        Half-open run of flagged frames ``[start_frame, stop_frame)``.
    deviation_m
        Largest distance, over the run, between the measured marker and its trajectory
        predicted from the valid frames around the run, m.
    """

    marker: str
    start_frame: int
    stop_frame: int
    deviation_m: float

    @property
    def n_frames(self) -> int:
        """Number of flagged frames."""
        return self.stop_frame - self.start_frame

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: marker, first and last flagged frame (inclusive), deviation in mm."""
        return {
            "marker": self.marker,
            "first_frame": self.start_frame,
            "last_frame": self.stop_frame - 1,
            "deviation_mm": round(1000.0 * self.deviation_m, 1),
        }


@dataclass(frozen=True)
class SpikeReport:
    """What :func:`remove_spikes` found.

    Attributes
    ----------
    source
        File the markers came from (for messages).
    n_frames
        Number of frames.
    rate_hz
        Sampling rate, Hz.
    threshold_m
        The absolute floor used, m.
    noise_factor
        The factor on each marker's robust noise SD used.
    max_spike_frames
        Longest run that could count as a spike, frames.
    spikes
        Every spike, by marker then time.
    """

    source: str
    n_frames: int
    rate_hz: float
    threshold_m: float
    noise_factor: float
    max_spike_frames: int
    spikes: tuple[Spike, ...]

    @property
    def n_samples(self) -> int:
        """Number of flagged samples (marker-frames)."""
        return sum(s.n_frames for s in self.spikes)

    def summary(self) -> str:
        """One line: the spikes removed, per marker and frames."""
        if not self.spikes:
            return f"{_where(self.source)}no marker spikes"
        shown = "; ".join(
            f"{s.marker} {_frames_text(s.start_frame, s.stop_frame, None)} ({1000.0 * s.deviation_m:.0f} mm)"
            for s in self.spikes[:10]
        )
        more = f"; and {len(self.spikes) - 10} more" if len(self.spikes) > 10 else ""
        return (
            f"{_where(self.source)}{len(self.spikes)} marker spike(s) removed and treated as gaps "
            f"({self.n_samples} sample(s)): {shown}{more}"
        )


def _max_spike_frames(rate_hz: float, max_spike_s: float) -> int:
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise SignalError(f"sampling rate must be positive, got {rate_hz} Hz")
    if not (np.isfinite(max_spike_s) and max_spike_s > 0):
        raise SignalError(f"max_spike_s must be positive, got {max_spike_s} s")
    return max(1, int(math.floor(max_spike_s * rate_hz + 1e-9)))


def _moving_nanmedian(x: np.ndarray, half: int) -> np.ndarray:
    """Centred moving median over ``2·half + 1`` frames along axis 0, ignoring NaN.

    Windows are truncated at the ends of the array and at gaps (NaN samples do not
    count); a window without a valid sample gives NaN.
    """
    return _nanmedian_last_axis(_windows(x, half))


def _nanmedian_last_axis(w: np.ndarray) -> np.ndarray:
    """``numpy.nanmedian(w, axis=-1)`` for many short windows, by one sort (NaN sort
    last) and the middle valid element(s); NaN for a window without a valid sample.
    (NumPy's nanmedian goes through masked arrays for short axes, ~10× slower here.)"""
    ordered = np.sort(w, axis=-1)
    valid = np.sum(~np.isnan(w), axis=-1)
    lo = np.take_along_axis(ordered, np.maximum((valid - 1) // 2, 0)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(ordered, np.maximum(valid // 2, 0)[..., None], axis=-1)[..., 0]
    return np.where(valid > 0, 0.5 * (lo + hi), np.nan)


def _windows(x: np.ndarray, half: int) -> np.ndarray:
    """``(n, ..., 2·half + 1)`` centred windows along axis 0, NaN beyond the ends."""
    pad = np.full((half,) + x.shape[1:], np.nan)
    padded = np.concatenate([pad, x, pad], axis=0)
    return np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1, axis=0)


def _detrended_median_residual(x: np.ndarray, half: int) -> np.ndarray:
    """Distance of each sample from the robust local quadratic trend of its marker, m.

    Around each frame ``t``, the robust velocity and acceleration (moving medians of the
    central first and second differences over ``2·(2·half + 1) + 1`` frames) remove the
    local quadratic trend from the ``2·half + 1`` samples of the window; the residual is
    the sample minus the median of the detrended window. Returns ``(n_frames,
    n_markers)``, NaN where the sample is missing.
    """
    nan = np.full((1,) + x.shape[1:], np.nan)
    before, after = np.concatenate([nan, x[:-1]]), np.concatenate([x[1:], nan])
    reach = 2 * half + 1
    velocity = np.nan_to_num(_moving_nanmedian((after - before) / 2.0, reach), nan=0.0)
    acceleration = np.nan_to_num(_moving_nanmedian(after - 2.0 * x + before, reach), nan=0.0)
    k = np.arange(-half, half + 1, dtype=float)
    trend = velocity[..., None] * k + 0.5 * acceleration[..., None] * k**2
    centre = _nanmedian_last_axis(_windows(x, half) - trend)
    return np.asarray(np.linalg.norm(x - centre, axis=2))


def _robust_noise_sd(x: np.ndarray) -> np.ndarray:
    """Per marker, the 3-D noise SD, m, from the MAD of the fourth differences.

    ``Δ⁴x / 6`` is the residual of each sample from the cubic through its two neighbours
    on each side: it removes any cubic trend of time (the movement) and leaves white
    noise of SD σ·√70/6; its median absolute deviation is insensitive to the spikes.
    """
    d4 = np.diff(x, n=4, axis=0) / 6.0
    if d4.shape[0] == 0:
        return np.full(x.shape[1], np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        centre = np.nanmedian(d4, axis=0)
        mad = np.nanmedian(np.abs(d4 - centre), axis=0)  # (n_markers, 3)
    sd = _MAD_TO_SD * mad / _D4_NOISE_GAIN
    return np.asarray(np.sqrt(np.sum(sd**2, axis=-1)))


def _nearest_valid(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each (frame, marker): the last valid frame ≤ it (−1 if none) and the first
    valid frame ≥ it (``n_frames`` if none)."""
    n = valid.shape[0]
    index = np.arange(n)[:, None]
    previous = np.maximum.accumulate(np.where(valid, index, -1), axis=0)
    following = np.minimum.accumulate(np.where(valid, index, n)[::-1], axis=0)[::-1]
    return previous, following


def _spike_runs(
    x: np.ndarray, threshold_m: float, noise_factor: float, max_frames: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Confirmed spike runs: ``(marker, start, stop, deviation_m)`` arrays."""
    n, m = x.shape[:2]
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    if n < 3 or m == 0:
        return empty
    finite = np.isfinite(x).all(axis=2)
    x = np.where(finite[:, :, None], x, np.nan)
    limit = np.fmax(threshold_m, noise_factor * _robust_noise_sd(x))  # (m,), NaN sd -> floor

    # Stage 1: candidates, far from the centred moving median of the detrended window
    # (which follows the movement and steps over runs of up to max_frames outliers).
    residual = _detrended_median_residual(x, max_frames)
    candidate = finite & (np.nan_to_num(residual, nan=0.0) > limit)
    padded = np.concatenate([np.zeros((1, m), bool), candidate, np.zeros((1, m), bool)])
    steps = np.diff(padded.T.astype(np.int8), axis=1)  # (m, n + 1), by marker then frame
    marker, start = np.nonzero(steps == 1)
    _, stop = np.nonzero(steps == -1)
    short = stop - start <= max_frames
    marker, start, stop = marker[short], start[short], stop[short]
    if marker.size == 0:
        return empty

    # Stage 2: confirm each short run against the trajectory predicted from the valid,
    # non-candidate frames around it: the cubic through two frames on each side, or,
    # with one side only (an end of the trial or of a marker's data), the quadratic
    # through three frames of that side. Smooth movement (a heel at heel strike, the
    # turning points the median clips) is predicted to well under the floor.
    valid = finite & ~candidate
    previous, following = _nearest_valid(valid)

    def step_back(frame: np.ndarray) -> np.ndarray:
        return np.where(frame > 0, previous[np.clip(frame - 1, 0, n - 1), marker], -1)

    def step_forward(frame: np.ndarray) -> np.ndarray:
        return np.asarray(np.where(frame < n - 1, following[np.clip(frame + 1, 0, n - 1), marker], n))

    left1 = step_back(start)
    left2 = step_back(np.maximum(left1, 0))
    left2 = np.where(left1 >= 0, left2, -1)
    left3 = np.where(left2 >= 0, step_back(np.maximum(left2, 0)), -1)
    right1 = step_forward(stop - 1)
    right2 = np.where(right1 < n, step_forward(np.minimum(right1, n - 1)), n)
    right3 = np.where(right2 < n, step_forward(np.minimum(right2, n - 1)), n)
    nodes = np.stack([left3, left2, left1, right1, right2, right3], axis=1)  # (r, 6)
    exists = (nodes >= 0) & (nodes < n)
    has_left, has_right = exists[:, 2], exists[:, 3]
    two_sided = has_left & has_right
    use = np.where(
        two_sided[:, None],
        exists & np.array([False, True, True, True, True, False]),
        exists,  # one side only: its three frames (the other side's do not exist)
    )
    judged = use.sum(axis=1) >= np.where(two_sided, 2, 3)

    # Lagrange weights of the used nodes at each frame of the run (padded to max_frames).
    targets = start[:, None] + np.arange(max_frames)[None, :]  # (r, k)
    in_run = targets < stop[:, None]
    tau = targets.astype(float)[:, :, None, None]
    nu = np.where(use, nodes, -1e6 * (1 + np.arange(6))).astype(float)  # distinct dummies
    nu_i, nu_j = nu[:, None, :, None], nu[:, None, None, :]
    same = np.eye(6, dtype=bool)[None, None]
    factors = np.where(same | ~use[:, None, None, :], 1.0, (tau - nu_j) / np.where(same, 1.0, nu_i - nu_j))
    weights = np.prod(factors, axis=-1) * use[:, None, :]  # (r, k, 6)
    node_x = x[np.clip(nodes, 0, n - 1), marker[:, None], :]  # (r, 6, 3)
    node_x = np.where(use[:, :, None], node_x, 0.0)
    predicted = np.einsum("rki,ric->rkc", weights, node_x)
    measured = x[np.clip(targets, 0, n - 1), marker[:, None], :]
    distance = np.where(in_run, np.linalg.norm(measured - predicted, axis=2), 0.0)
    distance = np.nan_to_num(distance, nan=0.0)
    # An extrapolation is less certain than an interpolation: one-sided, a frame must be
    # off by twice the limit and twice the largest error the same extrapolation makes on
    # the marker's own valid frames (at the same distance from its nearest node).
    reach = 2 * max_frames
    allowance = _extrapolation_allowance(np.where(valid[:, :, None], x, np.nan), reach)
    gap = np.min(np.where(use[:, None, :], np.abs(targets[:, :, None] - nodes[:, None, :]), n), axis=2)
    edge_allowance = allowance[marker[:, None], np.clip(gap, 1, reach) - 1]  # (r, k)
    one_sided = ~two_sided[:, None]
    required = np.where(
        one_sided, _ONE_SIDED_FACTOR * np.maximum(limit[marker][:, None], edge_allowance), limit[marker][:, None]
    )
    # The spike: the frames of the run off by more than the limit, from the first to the
    # last (a candidate next to a gap or an end, where the median window is one-sided,
    # may be a clean frame).
    off = (distance > required) & in_run & judged[:, None]
    confirmed = off.any(axis=1)
    first = np.argmax(off, axis=1)
    last = max_frames - 1 - np.argmax(off[:, ::-1], axis=1)
    deviation = np.where(off, distance, 0.0).max(axis=1)
    return (
        marker[confirmed],
        (start + first)[confirmed],
        (start + last + 1)[confirmed],
        deviation[confirmed],
    )


def _extrapolation_allowance(x: np.ndarray, reach: int) -> np.ndarray:
    """Largest error of one-sided quadratic extrapolation over the valid frames, m.

    For each marker and distance ``d`` = 1 … ``reach`` frames: the largest 3-D distance
    between a sample and the quadratic through the samples ``d``, ``d + 1`` and ``d + 2``
    frames after it (or before it), over all frames where the four are valid (NaN in
    ``x`` elsewhere). Returns ``(n_markers, reach)``, 0 where never evaluated.
    """
    n, m = x.shape[:2]
    out = np.zeros((m, reach))
    for d in range(1, reach + 1):  # a few distances; each on the whole array
        if n < d + 3:
            break
        w0, w1, w2 = (d + 1) * (d + 2) / 2.0, -d * (d + 2.0), d * (d + 1) / 2.0
        span = n - d - 2
        forward = x[:span] - (w0 * x[d : d + span] + w1 * x[d + 1 : d + 1 + span] + w2 * x[d + 2 :])
        backward = x[d + 2 :] - (w0 * x[2 : 2 + span] + w1 * x[1 : 1 + span] + w2 * x[:span])
        errors = np.linalg.norm(np.concatenate([forward, backward]), axis=2)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            out[:, d - 1] = np.nan_to_num(np.nanmax(errors, axis=0), nan=0.0)
    return out


def _check_spike_inputs(
    markers_m: ArrayLike, labels: Sequence[str] | None, threshold_m: float, noise_factor: float
) -> np.ndarray:
    x = np.array(markers_m, dtype=float)
    if x.ndim != 3 or x.shape[2] != 3 or (labels is not None and x.shape[1] != len(labels)):
        expected = "n_markers" if labels is None else f"n_markers={len(labels)}"
        raise SignalError(f"markers must be (n_frames, {expected}, 3), got shape {x.shape}")
    if not (np.isfinite(threshold_m) and threshold_m > 0):
        raise SignalError(f"spike threshold must be a positive distance in m, got {threshold_m}")
    if not (np.isfinite(noise_factor) and noise_factor >= 0):
        raise SignalError(f"spike noise factor must be >= 0, got {noise_factor}")
    return x


def detect_spikes(
    markers_m: ArrayLike,
    rate_hz: float,
    *,
    threshold_m: float = DEFAULT_SPIKE_THRESHOLD_M,
    noise_factor: float = DEFAULT_SPIKE_NOISE_FACTOR,
    max_spike_s: float = DEFAULT_MAX_SPIKE_S,
) -> np.ndarray:
    """Flag the samples where a marker jumps off its own smooth trajectory for a few frames.

    A tracking glitch (a label swap, a ghost marker) moves a marker by centimetres for one
    or a few frames and then it is back; the low-pass filter only smears it over the
    neighbouring frames. The samples are flagged in two stages, on whole arrays:

    1. *Candidates*: the 3-D distance of each sample from the centred moving median of its
       marker's coordinates over ``2·k + 1`` frames (``k`` = longest spike in frames;
       truncated at the ends and at gaps) exceeds the marker's limit. The moving median
       follows monotone movement exactly and edges of lasting displacements, but steps
       over any run of up to ``k`` outlying frames.
    2. *Confirmation*: each run of at most ``k`` candidate frames is predicted from the
       valid frames around it — the cubic through the two nearest valid frames on each
       side, or the quadratic through the three nearest on the one side there is (at an
       end of the trial or next to a leading or trailing gap) — and is a spike when a
       frame of it is farther than the limit from that prediction. This removes the
       candidates of stage 1 at turning points of fast movement (the median clips
       extrema), which the cubic predicts. Runs longer than ``k`` frames are movement,
       not spikes.

    The limit of a marker is the larger of ``threshold_m`` and ``noise_factor`` times its
    robust 3-D noise SD (the median absolute deviation of its fourth differences, which
    cancel any cubic movement of time). Missing samples (NaN) are never flagged.

    Parameters
    ----------
    markers_m
        Marker positions, ``(n_frames, n_markers, 3)``, m; NaN where missing. Not modified.
    rate_hz
        Sampling rate, Hz.
    threshold_m
        Smallest deviation that can be a spike, m (default 0.01 m).
    noise_factor
        Factor on each marker's robust noise SD (default 8); raises the limit above
        ``threshold_m`` for a noisy marker only.
    max_spike_s
        Longest spike, s (default 0.03 s: 3 frames at 100 Hz; at least one frame).

    Returns
    -------
    numpy.ndarray
        Boolean ``(n_frames, n_markers)``: True where the sample is a spike.

    Raises
    ------
    SignalError
        On a wrong shape or a non-positive rate, threshold or duration.

    Examples
    --------
    >>> t = np.arange(200) / 100.0
    >>> x = np.stack([np.sin(t), np.cos(t), t], axis=1)[:, None, :]
    >>> x[50, 0, 2] += 0.03
    >>> np.flatnonzero(detect_spikes(x, 100.0)[:, 0]).tolist()
    [50]
    """
    x = _check_spike_inputs(markers_m, None, threshold_m, noise_factor)
    max_frames = _max_spike_frames(rate_hz, max_spike_s)
    marker, start, stop, _ = _spike_runs(x, threshold_m, noise_factor, max_frames)
    return _runs_mask(x.shape[:2], marker, start, stop, max_frames)


def _runs_mask(
    shape: tuple[int, ...], marker: np.ndarray, start: np.ndarray, stop: np.ndarray, max_frames: int
) -> np.ndarray:
    """Boolean ``(n_frames, n_markers)``, True on the runs ``[start, stop)`` of ``marker``."""
    flagged = np.zeros(shape, dtype=bool)
    frames = start[:, None] + np.arange(max_frames)[None, :]
    inside = frames < stop[:, None]
    flagged[frames[inside], np.broadcast_to(marker[:, None], frames.shape)[inside]] = True
    return flagged


def remove_spikes(
    markers_m: ArrayLike,
    labels: Sequence[str],
    rate_hz: float,
    *,
    threshold_m: float = DEFAULT_SPIKE_THRESHOLD_M,
    noise_factor: float = DEFAULT_SPIKE_NOISE_FACTOR,
    max_spike_s: float = DEFAULT_MAX_SPIKE_S,
    source: str = "",
) -> tuple[np.ndarray, SpikeReport]:
    """Set the spikes found by :func:`detect_spikes` to NaN (gaps) and report them.

    The spikes then become gaps for :func:`fill_gaps`, which repairs them by cubic
    splines (a spike at the first or last frame becomes a leading or trailing gap and
    stays NaN).

    Parameters
    ----------
    markers_m
        Marker positions, ``(n_frames, n_markers, 3)``, m; NaN where missing. Not modified.
    labels
        Marker labels, ``n_markers`` of them.
    rate_hz
        Sampling rate, Hz.
    threshold_m, noise_factor, max_spike_s
        As in :func:`detect_spikes` (m, dimensionless, s).
    source
        File the markers came from (for the report).

    Returns
    -------
    cleaned_m : numpy.ndarray
        A new array, ``(n_frames, n_markers, 3)``, m, NaN at the spikes.
    report : SpikeReport
        The spikes, by marker then time.
    """
    x = _check_spike_inputs(markers_m, labels, threshold_m, noise_factor)
    max_frames = _max_spike_frames(rate_hz, max_spike_s)
    marker, start, stop, deviation = _spike_runs(x, threshold_m, noise_factor, max_frames)
    spikes = tuple(
        Spike(str(labels[j]), int(a), int(b), float(d))
        for j, a, b, d in zip(marker, start, stop, deviation, strict=True)
    )
    x[_runs_mask(x.shape[:2], marker, start, stop, max_frames)] = np.nan
    report = SpikeReport(
        source=str(source),
        n_frames=int(x.shape[0]),
        rate_hz=float(rate_hz),
        threshold_m=float(threshold_m),
        noise_factor=float(noise_factor),
        max_spike_frames=max_frames,
        spikes=spikes,
    )
    return x, report
