"""The muscle-geometry report: summary of the lines and moment arms, and the figure."""

from __future__ import annotations

import io
import json

import pytest

# the shared fixtures (subject, paths, cycle) and helpers of the muscle-geometry tests
from muscle_fixtures import DELP, TLEM, cycle, paths, subject  # noqa: F401

from musclecontrib.errors import ModelError
from musclecontrib.model.muscles import moment_arms
from musclecontrib.model.subject import SubjectModel
from musclecontrib.report import geometry_summary, plot_moment_arms


# subject, paths and cycle are the fixtures imported from muscle_fixtures (pytest injects them by name)
def test_geometry_summary_and_figure(subject: SubjectModel, paths, cycle) -> None:  # noqa: F811
    from matplotlib._pylab_helpers import Gcf
    from matplotlib.figure import Figure

    q, pelvis_q = cycle[0][::4], cycle[1][::4]
    for name, geometry in (("tlem2", TLEM), ("delp1990", DELP)):
        report = geometry_summary(subject, geometry, q, pelvis_q, slice(0, len(q)), paths=paths[name])
        text = json.dumps(report)
        assert report["counts"]["lines"] == geometry.n_lines
        assert report["counts"]["muscles"] == len(geometry.muscle_names)
        assert {c["check"] for c in report["checks"]} >= {"gluteus_medius_abduction", "soleus_plantarflexion"}
        assert set(report["cycle"]["moment_arm_ranges_mm"]) == set(geometry.muscle_names)
        low, high = report["cycle"]["moment_arm_ranges_mm"]["gluteus_medius"]["hip_adduction"]
        assert low <= report["neutral_pose"]["moment_arms_mm"]["gluteus_medius"]["hip_adduction"] + 20 and low < high
        assert "NaN" not in text
    before = len(Gcf.get_all_fig_managers())
    arms = moment_arms(q, pelvis_q, paths["tlem2"])
    fig = plot_moment_arms(arms, angles=["hip_flexion", "knee_flexion"], title="TLEM 2.0")
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    assert len(fig.axes[1].lines) >= 5
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    assert buffer.getvalue()[:4] == b"\x89PNG"
    assert len(Gcf.get_all_fig_managers()) == before  # no pyplot figure was created
    with pytest.raises(ModelError, match="unknown muscles"):
        plot_moment_arms(arms, muscles=["nope"])
