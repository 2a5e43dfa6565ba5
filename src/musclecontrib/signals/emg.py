"""EMG envelope (METHOD.md §8): 30 Hz high-pass, full-wave rectification, 6 Hz
low-pass forward and backward; and the leg an EMG channel's label names.

Part of :mod:`musclecontrib.signals` (see its docstring for the conventions).
"""

from __future__ import annotations

import re

import numpy as np
from numpy.typing import ArrayLike

from musclecontrib.signals.filters import _zero_lag, highpass


def emg_envelope(
    emg_v: ArrayLike,
    rate_hz: float,
    *,
    highpass_hz: float = 30.0,
    lowpass_hz: float = 6.0,
    order: int = 4,
) -> np.ndarray:
    """Linear envelope of raw EMG (METHOD.md §8).

    Zero-lag high-pass at ``highpass_hz`` (removes offset, drift and motion
    artefacts), full-wave rectification, zero-lag low-pass at ``lowpass_hz``; both
    filters are Butterworth filters of zero-lag order ``order`` run forward and
    backward, −3 dB at their cut-off (see :func:`lowpass`). The rectified signal is
    padded by even (mirror) reflection, which, unlike odd reflection about a noisy end
    sample, does not bias the envelope at the ends.

    METHOD.md §8's "4th-order low-pass 6 Hz applied forward and backward" is read, like
    the kinematic filters, as a 4th-order **zero-lag** filter (two passes of a
    2nd-order filter); ``order=8`` gives two passes of a 4th-order filter.

    For a steady burst the envelope equals the burst's mean rectified value (for a
    sinusoidal carrier of amplitude A, 2A/π). Zero-lag low-passing a non-negative signal
    may undershoot slightly below zero next to sharp burst edges; values are not clipped.

    Parameters
    ----------
    emg_v
        Raw EMG, ``(n_samples,)`` or ``(n_samples, n_channels)``, V; no NaN.
    rate_hz
        Analog sampling rate, Hz.
    highpass_hz
        High-pass cut-off, Hz.
    lowpass_hz
        Low-pass cut-off of the envelope, Hz.
    order
        Even order of each zero-lag filter.

    Returns
    -------
    numpy.ndarray
        Envelope, same shape as ``emg_v``, V.

    Raises
    ------
    SignalError
        On missing samples or invalid cut-offs.
    """
    high = highpass(emg_v, rate_hz, highpass_hz, order=order, axis=0)
    return _zero_lag(
        np.abs(high),
        rate_hz,
        lowpass_hz,
        order=order,
        axis=0,
        kind="lowpass",
        nan_policy="raise",
        padtype="even",
    )


# The side of an EMG channel in its label: a prefix (``R_``, ``L.``, ``Right ``), a word
# glued to a capitalised name (``RightSoleus``), or a suffix (``soleus_l``).
_SIDE_PREFIX = re.compile(r"^(right|left|r|l)[_\s.\-]+", re.IGNORECASE)
_SIDE_WORD = re.compile(r"^((?i:right|left))(?=[A-Z])")
_SIDE_SUFFIX = re.compile(r"[_\s.\-]+(right|left|r|l)$", re.IGNORECASE)
_SIDE_PATTERNS = (_SIDE_PREFIX, _SIDE_WORD, _SIDE_SUFFIX)
_OTHER_SIDE = {"r": "l", "l": "r", "right": "left", "left": "right"}


def emg_channel_side(label: str) -> str | None:
    """The leg of an EMG channel from its label (``R_``, ``L.``, ``Right``, ``_L``...), or None."""
    for pattern in _SIDE_PATTERNS:
        match = pattern.search(label)
        if match:
            return "right" if match.group(1).lower().startswith("r") else "left"
    return None


def swap_emg_channel_side(label: str) -> str:
    """The label of the same channel on the other leg (``Right TA`` → ``Left TA``,
    ``soleus_l`` → ``soleus_r``), in the label's own case; unchanged when it names no side."""
    for pattern in _SIDE_PATTERNS:
        match = pattern.search(label)
        if match:
            word = match.group(1)
            other = _OTHER_SIDE[word.lower()]
            if word.isupper():
                other = other.upper()
            elif word[0].isupper():
                other = other.capitalize()
            return label[: match.start(1)] + other + label[match.end(1) :]
    return label


def emg_channel_key(label: str) -> str:
    """An EMG channel's label without its side, in lower case, with spaces, dots and
    hyphens as ``_`` (the key of a channel → muscle table)."""
    key = label
    for pattern in _SIDE_PATTERNS:
        if pattern.search(key):
            key = pattern.sub("", key, count=1)
            break
    return re.sub(r"[_\s.\-]+", "_", key.strip()).strip("_").lower()
