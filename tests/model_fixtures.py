"""A lower-limb model shaped like the authors' gait2.mat subject, shared by the model
and kinematics tests (segment parameters and marker coordinates from the data README)."""

from __future__ import annotations

import numpy as np

from musclecontrib.model.segments import SegmentGeometry

D = np.radians
SEGMENTS = {
    "foot": SegmentGeometry("foot", 0.122, D(82.9), D(102.3), D(153.6)),
    "shank": SegmentGeometry("shank", 0.372, D(100.7), D(90.0), D(90.0)),
    "thigh": SegmentGeometry("thigh", 0.360, D(81.9), D(90.0), D(90.0)),
    "pelvis": SegmentGeometry("pelvis", 0.106, D(90.0), D(90.0), D(126.7)),
}
HIP_N = np.array([0.0, -1.0, 0.092])
MARKERS = {
    "foot": [("CAL", (-0.172, -1.0, 0.0)), ("MH1", (0.0, -1.0, -0.053)), ("MH5", (0.0, -1.0, 0.053))],
    "shank": [
        ("FH", (0.011, -0.123, 0.064)),
        ("TT", (0.032, -0.638, 0.004)),
        ("LM", (0.0, -1.0, 0.043)),
        ("MM", (0.0, -1.0, -0.043)),
    ],
    "thigh": [
        ("GT", (-0.027, -0.015, 0.084)),
        ("TH", (0.001, -0.542, 0.081)),
        ("LE", (0.0, -1.0, 0.055)),
        ("ME", (0.0, -1.0, -0.055)),
    ],
    "pelvis": [("SACR", (-0.079, 0.093, 0.0)), ("RASI", (0.094, 0.093, 0.121))],
}
