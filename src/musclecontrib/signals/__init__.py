"""Signal processing: gap filling, zero-lag filters, EMG envelopes, gait events and cycles.

Pure functions on NumPy arrays (time along axis 0 unless an ``axis`` says otherwise),
plus a few that read a :class:`~musclecontrib.trial.Trial`. Nothing is modified in place.
METHOD.md §8: kinematics low-passed at 6 Hz, kinetics at 10 Hz (4th-order Butterworth),
EMG high-passed at 30 Hz, rectified and low-passed at 6 Hz forward and backward, gaps
filled by cubic splines, results time-normalised to 0–100 % of the gait cycle.

Modules, by topic (everything public is importable from ``musclecontrib.signals``)
--------------------------------------------------------------------------------
- :mod:`~musclecontrib.signals.gaps`: gaps found, reported and filled by cubic splines;
- :mod:`~musclecontrib.signals.spikes`: marker-tracking glitches found and removed;
- :mod:`~musclecontrib.signals.filters`: zero-lag Butterworth low- and high-pass;
- :mod:`~musclecontrib.signals.emg`: the EMG envelope and the leg a channel's label names;
- :mod:`~musclecontrib.signals.contacts`: force-plate contacts and their foot;
- :mod:`~musclecontrib.signals.plates`: a plate's ground reaction low-passed as a wrench;
- :mod:`~musclecontrib.signals.events`: foot strikes and foot offs (plates, markers);
- :mod:`~musclecontrib.signals.cycles`: gait cycles and time normalisation;
- :mod:`~musclecontrib.signals.common`: the error type and helpers they share.

Conventions used throughout
---------------------------
- Frames are 0-based indices of the arrays (frame 0 is the trial's first frame, t = 0).
- Intervals of frames are half-open ``(start, stop)``: ``x[start:stop]``.
- A gait event frame is the first frame of the new state: a foot strike is the first
  loaded (or first contact) frame, a foot off the first frame without contact.
- A gait cycle runs from a foot strike to the next foot strike of the same side, both
  included: ``x[cycle.start_frame : cycle.end_frame + 1]`` maps to 0–100 %.

References
----------
- Winter DA (2009) Biomechanics and Motor Control of Human Movement, 4th ed. Wiley
  (cut-off correction of a Butterworth filter applied in several passes);
  Robertson DGE, Dowling JJ (2003) J Electromyogr Kinesiol 13:569–573.
- Zeni JA, Richards JG, Higginson JS (2008) Two simple methods for determining gait
  events during treadmill and overground walking using kinematic data. Gait Posture
  27:710–714.
- Bonci T et al. (2022) An algorithm for accurate marker-based gait event detection in
  healthy and pathological populations during complex motor tasks. Front Bioeng
  Biotechnol 10:868928.
"""

from __future__ import annotations

from musclecontrib.signals.common import (
    DEFAULT_FOOT_MARKERS,
    DEFAULT_PELVIS_MARKERS,
    SignalError,
)
from musclecontrib.signals.contacts import (
    PlateContact,
    contact_intervals,
    plate_contacts,
)
from musclecontrib.signals.cycles import (
    EVENT_SOURCE_DESCRIPTIONS,
    MARKER_STRIKES,
    Cycle,
    MarkerStrikes,
    cycle_events,
    cycles_from_events,
    event_source_descriptions,
    gait_cycles,
    require_plate_cycles,
    stance_plate,
    time_normalise,
)
from musclecontrib.signals.emg import (
    emg_channel_key,
    emg_channel_side,
    emg_envelope,
    swap_emg_channel_side,
)
from musclecontrib.signals.events import (
    PLATE_STRIKES,
    MarkerEvents,
    PlateEvents,
    PlateStrike,
    detect_events_from_markers,
    detect_foot_strikes_from_plates,
)
from musclecontrib.signals.filters import (
    highpass,
    lowpass,
    zero_lag_design_cutoff_hz,
)
from musclecontrib.signals.gaps import (
    Gap,
    GapReport,
    fill_gaps,
    fill_trial_gaps,
    find_gaps,
)
from musclecontrib.signals.plates import filter_plate_wrench
from musclecontrib.signals.spikes import (
    DEFAULT_MAX_SPIKE_S,
    DEFAULT_SPIKE_NOISE_FACTOR,
    DEFAULT_SPIKE_THRESHOLD_M,
    Spike,
    SpikeReport,
    detect_spikes,
    remove_spikes,
)

__all__ = [
    "DEFAULT_FOOT_MARKERS",
    "DEFAULT_PELVIS_MARKERS",
    "DEFAULT_MAX_SPIKE_S",
    "DEFAULT_SPIKE_NOISE_FACTOR",
    "DEFAULT_SPIKE_THRESHOLD_M",
    "Cycle",
    "EVENT_SOURCE_DESCRIPTIONS",
    "MARKER_STRIKES",
    "MarkerStrikes",
    "PLATE_STRIKES",
    "PlateStrike",
    "cycle_events",
    "event_source_descriptions",
    "Gap",
    "GapReport",
    "MarkerEvents",
    "PlateContact",
    "PlateEvents",
    "SignalError",
    "Spike",
    "SpikeReport",
    "contact_intervals",
    "cycles_from_events",
    "detect_events_from_markers",
    "detect_foot_strikes_from_plates",
    "detect_spikes",
    "emg_channel_key",
    "emg_channel_side",
    "emg_envelope",
    "swap_emg_channel_side",
    "fill_gaps",
    "fill_trial_gaps",
    "filter_plate_wrench",
    "find_gaps",
    "gait_cycles",
    "highpass",
    "lowpass",
    "plate_contacts",
    "remove_spikes",
    "require_plate_cycles",
    "stance_plate",
    "time_normalise",
    "zero_lag_design_cutoff_hz",
]
