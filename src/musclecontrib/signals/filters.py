"""Zero-lag Butterworth filters (low- and high-pass) with the cut-off corrected for
the two passes, so that the gain is −3 dB at the requested cut-off (Winter 2009).

Part of :mod:`musclecontrib.signals` (see its docstring for the conventions).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from musclecontrib.signals.common import SignalError, _true_runs

FilterKind = Literal["lowpass", "highpass"]
NanPolicy = Literal["raise", "segments"]
#: How scipy.signal.sosfiltfilt extends the signal at both ends before filtering.
PadType = Literal["odd", "even", "constant"]


def _check_order(order: int) -> int:
    if int(order) != order or order < 2 or order % 2:
        raise SignalError(
            f"filter order must be an even integer >= 2 (the order of the zero-lag "
            f"filter: a Butterworth filter of order/2 run forward and backward), got {order}"
        )
    return int(order)


def _check_cutoff(rate_hz: float, cutoff_hz: float, what: str) -> None:
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise SignalError(f"sampling rate must be positive, got {rate_hz} Hz")
    nyquist = rate_hz / 2.0
    if not (np.isfinite(cutoff_hz) and 0 < cutoff_hz < nyquist):
        raise SignalError(
            f"{what} cut-off {cutoff_hz} Hz must be between 0 and the Nyquist frequency "
            f"{nyquist:g} Hz (half the {rate_hz:g} Hz sampling rate)"
        )


def zero_lag_design_cutoff_hz(
    rate_hz: float, cutoff_hz: float, *, order: int = 4, kind: FilterKind = "lowpass"
) -> float:
    """Cut-off of each pass so that the zero-lag filter is at −3 dB at ``cutoff_hz``.

    Running a Butterworth filter of order ``N = order / 2`` forward and backward squares
    its magnitude, which moves the −3 dB point. With the bilinear transform the digital
    Butterworth magnitude is ``|H|² = 1 / (1 + (tan(πf/fs) / tan(πfc/fs))^(2N))`` (low
    pass; the ratio inverted for high pass), so the two-pass magnitude is −3 dB at
    ``cutoff_hz`` when ``tan(πfc/fs) = tan(π·cutoff/fs) / C`` (low pass) or
    ``· C`` (high pass), with ``C = (√2 − 1)^(1/(2N))`` — Winter's correction factor
    (0.802 for two passes of a 2nd-order filter), applied on the pre-warped frequency.

    Parameters
    ----------
    rate_hz
        Sampling rate, Hz.
    cutoff_hz
        Wanted −3 dB frequency of the whole zero-lag filter, Hz.
    order
        Order of the zero-lag filter (even); each pass has order ``order // 2``.
    kind
        ``"lowpass"`` or ``"highpass"``.

    Returns
    -------
    float
        Cut-off of each pass, Hz (above ``cutoff_hz`` for a low pass, below for a
        high pass; always below the Nyquist frequency).
    """
    n = _check_order(order) // 2
    _check_cutoff(rate_hz, cutoff_hz, kind)
    correction = (math.sqrt(2.0) - 1.0) ** (1.0 / (2 * n))
    warped = math.tan(math.pi * cutoff_hz / rate_hz)
    warped = warped / correction if kind == "lowpass" else warped * correction
    return math.atan(warped) * rate_hz / math.pi


def _zero_lag_sos(rate_hz: float, cutoff_hz: float, order: int, kind: FilterKind) -> np.ndarray:
    from scipy.signal import butter  # here: scipy.signal costs ~0.3 s to import (it loads scipy.stats)

    design_hz = zero_lag_design_cutoff_hz(rate_hz, cutoff_hz, order=order, kind=kind)
    btype: FilterKind = "lowpass" if kind == "lowpass" else "highpass"
    return np.asarray(butter(order // 2, design_hz, btype=btype, fs=rate_hz, output="sos"))


def _pad_length(n_samples: int, rate_hz: float, cutoff_hz: float, sos: np.ndarray) -> int:
    """Samples of padding at each end: three periods of the cut-off (at least scipy's)."""
    default = 3 * (2 * len(sos) + 1)
    wanted = max(default, math.ceil(3.0 * rate_hz / cutoff_hz))
    return max(0, min(wanted, n_samples - 1))


def _filtfilt_columns(
    sos: np.ndarray,
    x2d: np.ndarray,
    rate_hz: float,
    cutoff_hz: float,
    padtype: PadType,
) -> np.ndarray:
    """sosfiltfilt along axis 0 of a finite ``(n, k)`` array."""
    from scipy.signal import sosfiltfilt

    padlen = _pad_length(x2d.shape[0], rate_hz, cutoff_hz, sos)
    if padlen == 0:
        return x2d.copy()
    return np.asarray(sosfiltfilt(sos, x2d, axis=0, padtype=padtype, padlen=padlen))


def _zero_lag(
    x: ArrayLike,
    rate_hz: float,
    cutoff_hz: float,
    *,
    order: int,
    axis: int,
    kind: FilterKind,
    nan_policy: NanPolicy,
    padtype: PadType = "odd",
) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0 or a.shape[axis] == 0:
        raise SignalError(f"cannot filter an empty signal (shape {a.shape})")
    sos = _zero_lag_sos(rate_hz, cutoff_hz, order, kind)
    moved = np.moveaxis(a, axis, 0)
    shape = moved.shape
    flat = moved.reshape(shape[0], -1)
    finite = np.isfinite(flat)
    out = np.full(flat.shape, np.nan)
    if finite.all():
        out = _filtfilt_columns(sos, flat, rate_hz, cutoff_hz, padtype)
    else:
        if nan_policy == "raise":
            bad_frames = np.flatnonzero(~finite.all(axis=1))
            raise SignalError(
                f"cannot {kind} filter a signal with missing samples: "
                f"{bad_frames.size} sample(s) along axis {axis} are NaN or infinite "
                f"(first at index {bad_frames[0]}); fill the gaps first or use "
                "nan_policy='segments'"
            )
        if nan_policy != "segments":
            raise SignalError(f"nan_policy must be 'raise' or 'segments', got {nan_policy!r}")
        whole = finite.all(axis=0)
        if whole.any():
            out[:, whole] = _filtfilt_columns(sos, flat[:, whole], rate_hz, cutoff_hz, padtype)
        for k in np.flatnonzero(~whole):
            for start, stop in _true_runs(finite[:, k]):
                out[start:stop, k] = _filtfilt_columns(sos, flat[start:stop, k : k + 1], rate_hz, cutoff_hz, padtype)[
                    :, 0
                ]
    return np.moveaxis(out.reshape(shape), 0, axis)


def lowpass(
    x: ArrayLike,
    rate_hz: float,
    cutoff_hz: float,
    *,
    order: int = 4,
    axis: int = 0,
    nan_policy: NanPolicy = "raise",
) -> np.ndarray:
    """Zero-lag Butterworth low-pass filter.

    ``order`` is the order of the **whole zero-lag filter**: a Butterworth filter of
    order ``order // 2`` is run forward and backward (:func:`scipy.signal.sosfiltfilt`),
    so the default ``order=4`` is the usual "4th-order zero-lag Butterworth" of gait
    analysis (two passes of a 2nd-order filter). The cut-off of each pass is corrected
    (:func:`zero_lag_design_cutoff_hz`, Winter's correction) so that the magnitude of
    the whole filter is −3 dB at ``cutoff_hz``; the phase is zero at all frequencies.

    The signal is extended at each end by an odd (point) reflection about its end
    sample over three periods of the cut-off (``ceil(3·rate/cutoff)`` samples, at most
    the signal length − 1), which keeps the end values and slopes and limits the start-up
    transients.

    Parameters
    ----------
    x
        Signal, any shape; filtered along ``axis`` (time). Not modified.
    rate_hz
        Sampling rate, Hz.
    cutoff_hz
        −3 dB frequency of the zero-lag filter, Hz; must be below the Nyquist frequency.
    order
        Even order of the zero-lag filter.
    axis
        Time axis.
    nan_policy
        ``"raise"`` (default): NaN or infinite samples raise :class:`SignalError`.
        ``"segments"``: each contiguous run of finite samples of each channel is
        filtered on its own (with its own padding); missing samples stay NaN.

    Returns
    -------
    numpy.ndarray
        Filtered signal, same shape as ``x``, float.

    Raises
    ------
    SignalError
        When the cut-off is not in (0, Nyquist), the order is not even, or the signal
        has missing samples under ``nan_policy="raise"``.

    Examples
    --------
    >>> t = np.arange(500) / 100.0
    >>> y = lowpass(np.sin(2 * np.pi * 1.0 * t), 100.0, 6.0)
    >>> bool(np.allclose(y[100:-100], np.sin(2 * np.pi * t[100:-100]), atol=1e-3))
    True
    """
    return _zero_lag(x, rate_hz, cutoff_hz, order=order, axis=axis, kind="lowpass", nan_policy=nan_policy)


def highpass(
    x: ArrayLike,
    rate_hz: float,
    cutoff_hz: float,
    *,
    order: int = 4,
    axis: int = 0,
    nan_policy: NanPolicy = "raise",
) -> np.ndarray:
    """Zero-lag Butterworth high-pass filter.

    Same conventions as :func:`lowpass` (``order`` is that of the zero-lag filter,
    −3 dB at ``cutoff_hz``, odd padding over three periods of the cut-off).

    Parameters
    ----------
    x
        Signal, any shape; filtered along ``axis``. Not modified.
    rate_hz
        Sampling rate, Hz.
    cutoff_hz
        −3 dB frequency of the zero-lag filter, Hz; below the Nyquist frequency.
    order
        Even order of the zero-lag filter.
    axis
        Time axis.
    nan_policy
        ``"raise"`` or ``"segments"``, as in :func:`lowpass`.

    Returns
    -------
    numpy.ndarray
        Filtered signal, same shape as ``x``.

    Raises
    ------
    SignalError
        As :func:`lowpass`.
    """
    return _zero_lag(x, rate_hz, cutoff_hz, order=order, axis=axis, kind="highpass", nan_policy=nan_policy)
