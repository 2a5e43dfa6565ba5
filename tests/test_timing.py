"""timing.py: the stage timer of ``analyse --timings``."""

from __future__ import annotations

import time

import pytest

from musclecontrib.timing import STAGES, StageTimer, format_timings


def test_stage_timer_accumulates_in_pipeline_order() -> None:
    timer = StageTimer()
    with timer.stage("qp"):
        time.sleep(0.01)
    with timer.stage("kinematics"):
        time.sleep(0.005)
    with timer.stage("qp"):  # a stage entered twice adds up
        time.sleep(0.01)
    with pytest.raises(ValueError), timer.stage("write"):  # timed even when it raises
        raise ValueError("boom")
    assert timer.seconds["qp"] >= 0.02 and timer.seconds["kinematics"] >= 0.005 and "write" in timer.seconds
    split = timer.to_dict(frames=10)
    assert list(split["seconds"]) == ["kinematics", "qp", "write"]  # STAGES order
    assert split["ms_per_frame"]["qp"] == pytest.approx(1e3 * split["seconds"]["qp"] / 10, rel=1e-3)
    assert split["total_s"] == pytest.approx(sum(timer.seconds.values()), abs=1e-5)
    text = format_timings(split)
    assert "kinematics" in text and "ms/frame" in text and "10 analysed frames" in text
    assert "frames" not in StageTimer().to_dict() and set(split["seconds"]) <= set(STAGES)
