"""Wall-clock time of the pipeline's stages (``musclecontrib analyse --timings``).

A :class:`StageTimer` is handed to the stage functions (``timer=`` of
:func:`musclecontrib.pipeline.run_kinematics` and
:func:`~musclecontrib.pipeline.run_static_optimisation`); each stage adds its seconds
under its name. Stage names, in pipeline order, are :data:`STAGES`.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

#: The stages of ``analyse``, in pipeline order (a run records those it went through).
STAGES: tuple[str, ...] = (
    "read",  # reading the trial files
    "preprocess",  # gap filling, filtering, the subject model, gait cycles
    "kinematics",  # multibody kinematics optimisation, Q̇ and Q̈, joint angles
    "lever_arms",  # muscle paths (registration, wrapping) and lever arms L
    "dynamics",  # mass matrix, gravity, ground reaction, constraint split, null spaces, QP build
    "qp",  # the static optimisation solves
    "contributions",  # individual muscle contributions (METHOD.md §7)
    "results",  # datasets, mean cycles, peaks, rankings, summary
    "write",  # results.nc (and the other files)
    "figures",  # paper-style figures (--figures)
)


class StageTimer:
    """Accumulates wall-clock seconds (``time.perf_counter``) per stage name."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the ``with`` block and add it to ``name``'s seconds."""
        tic = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - tic

    @property
    def total_s(self) -> float:
        """Sum over the stages, s."""
        return sum(self.seconds.values())

    def to_dict(self, frames: int | None = None) -> dict[str, Any]:
        """JSON-ready split: seconds per stage (pipeline order), total, and ms per
        analysed frame when ``frames`` is given."""
        order = [s for s in STAGES if s in self.seconds] + [s for s in self.seconds if s not in STAGES]
        out: dict[str, Any] = {
            "seconds": {s: round(self.seconds[s], 6) for s in order},
            "total_s": round(self.total_s, 6),
        }
        if frames:
            out["frames"] = int(frames)
            out["ms_per_frame"] = {s: round(1e3 * self.seconds[s] / frames, 4) for s in order}
        return out


def null_timer() -> StageTimer:
    """A timer whose records nobody reads (the stage functions' default)."""
    return StageTimer()


def format_timings(split: dict[str, Any]) -> str:
    """Text table of :meth:`StageTimer.to_dict`'s output (``analyse --timings``)."""
    per_frame = split.get("ms_per_frame", {})
    total = split["total_s"]
    lines = [f"timings    {total:.3f} s" + (f" for {split['frames']} analysed frames" if "frames" in split else "")]
    for name, seconds in split["seconds"].items():
        share = 100.0 * seconds / total if total > 0 else 0.0
        frame = f"  {per_frame[name]:8.3f} ms/frame" if name in per_frame else ""
        lines.append(f"  {name:<14} {seconds:8.3f} s  {share:5.1f} %{frame}")
    return "\n".join(lines)
