"""Why a QP frame has no solution: the Farkas certificate and its reading."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from musclecontrib.optimisation import PAPER_NONNEGATIVE_FORCES, OptimisationSettings, StaticProblem
from musclecontrib.qp_infeasibility import _angular_velocity, _phase_one, describe, diagnose, summary


def _problem(a: np.ndarray, b: np.ndarray, lower: np.ndarray, n_lines: int) -> StaticProblem:
    n_x = a.shape[1]
    names = tuple(f"force{k}" for k in range(n_x - n_lines))
    return StaticProblem(a[None], b[None], np.ones(n_x), lower, np.full(n_x, np.inf), n_lines, names)


def test_phase_one_gives_a_farkas_certificate() -> None:
    """Three "muscles" and one tension-only force, all with a positive first row: no
    admissible X makes the first equation negative. The certificate y must satisfy
    yᵀb = the violation > 0 and Aᵀy ≤ 0 on every lower-bounded column."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 5))
    a[0, :4] = np.abs(a[0, :4]) + 0.1
    a[0, 4] = 0.0  # a free force that cannot reach the first equation
    b = np.array([-2.0, 0.3, 0.1])
    lower = np.array([0.0, 0.0, 0.0, 0.0, -np.inf])
    problem = _problem(a, b, lower, n_lines=3)
    violation, y = _phase_one(problem, 0)
    assert violation > 0.0
    assert y @ b == pytest.approx(violation, rel=1e-9)
    aty = a.T @ y
    assert np.all(aty[:4] <= 1e-12)
    assert abs(aty[4]) <= 1e-12


def test_a_feasible_frame_is_reported_consistent() -> None:
    rng = np.random.default_rng(1)
    a = np.abs(rng.normal(size=(2, 4)))
    b = a @ np.array([1.0, 2.0, 0.5, 0.0])
    problem = _problem(a, b, np.zeros(4), n_lines=4)
    (item,) = diagnose(problem, np.array([0]), None, np.zeros((1, 48)), np.zeros((1, 12)), np.zeros((1, 48, 2)))  # type: ignore[arg-type]
    assert item.consistent and item.joint is None
    assert describe(item).startswith("the constraints are consistent")


def test_angular_velocity_of_natural_coordinates() -> None:
    """u, rP − rD and w of a segment turning at ω: Ḃ = [ω]× B recovers ω."""
    base = Rotation.from_euler("xyz", [10, -20, 35], degrees=True).as_matrix()
    u, v, w = base @ np.array([1.0, 0, 0]), base @ np.array([0.1, 0.4, 0]), base @ np.array([0, 0.05, 1.0])
    rp = np.array([0.2, 0.1, 0.9])
    q = np.concatenate([u, rp, rp - v, w])
    omega = np.array([0.3, -1.2, 0.7])
    rate = np.concatenate([np.cross(omega, u), np.zeros(3), -np.cross(omega, v), np.cross(omega, w)])
    assert np.allclose(_angular_velocity(q, rate), omega, atol=1e-12)


def test_summary_groups_consecutive_frames() -> None:
    from musclecontrib.qp_infeasibility import Infeasibility

    items = (
        Infeasibility(0, False, 0.2, "ankle", (0.1, -0.9, 0.3), ("ankle.tical",)),
        Infeasibility(1, False, 0.4, "ankle", (0.1, -0.9, 0.3), ("ankle.tical",)),
        Infeasibility(3, False, 0.1, "ankle", (0.1, -0.9, 0.3), ("ankle.tical",)),
        Infeasibility(4, True, 0.0),
    )
    runs = summary(items, np.arange(100, 110))
    assert [(r["frames"], r["count"]) for r in runs] == [([100, 101], 2), ([103, 103], 1), ([104, 104], 1)]
    assert runs[0]["violation_n"] == [0.2, 0.4]
    assert "ankle" in runs[0]["why"] and "ankle.tical" in runs[0]["why"]


def test_rebuilt_schreiber_frames_fail_at_the_ankle_ligaments(schreiber_walk: Path, schreiber_static: Path) -> None:
    """Issue 12's reconstruction run (R_IAS, R_FTC, L_FTC rebuilt from the static trial):
    the frames that fail (late swing) are infeasible, and the certificate is a rotation
    of the foot about the shank's long axis that only TiCaL and CaFiL could oppose, with
    the wrong sign. Freeing those two signs makes every frame solvable (measured:
    docs/protocols.md).

    The frames fail with METHOD.md's ankle points (``ankle_points="method"``, pinned: 20
    frames, 330–349, with either muscle cost); with the default ``auto`` (the mechanism on
    TLEM 2.0's talocrural centre, docs/default_choice.md) none fails, so the diagnosis is
    tested on the former."""
    from test_reconstruction import _drop

    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation
    from musclecontrib.stage_data import KinematicsSettings

    walk, static = _drop(read_trial(schreiber_walk), ("R_IAS", "R_FTC", "L_FTC")), read_trial(schreiber_static)
    assert run_static_optimisation(run_kinematics(walk, static=static)).result.failed_frames.size == 0  # default
    kin = run_kinematics(walk, static=static, settings=KinematicsSettings(ankle_points="method"))
    dyn = run_static_optimisation(kin)
    failed = dyn.result.failed_frames
    assert failed.size > 0
    assert [item.frame for item in dyn.infeasibility] == list(failed)
    for item in dyn.infeasibility:
        assert not item.consistent and item.violation_n > 0.0
        assert item.joint == "ankle"
        assert set(item.blocking_forces) <= {"ankle.tical", "ankle.cafil"} and item.blocking_forces
        assert item.axis_proximal is not None and abs(item.axis_proximal[1]) > 0.8  # the shank's Y
    free = tuple(n for n in PAPER_NONNEGATIVE_FORCES if n not in ("ankle.tical", "ankle.cafil"))
    settings = AnalysisSettings(kinematics=kin.settings, optimisation=OptimisationSettings(nonnegative_forces=free))
    assert run_static_optimisation(kin, settings).result.failed_frames.size == 0
