"""The static optimisation's QPs and their cost (musclecontrib.optimisation_problem):
the reduced equations assembled over frames, the paper's weights and bounds, the muscle
cost terms."""

from __future__ import annotations

import numpy as np
import pytest

from musclecontrib.optimisation_problem import build_problem, muscle_cost_terms
from musclecontrib.optimisation_settings import PAPER_FORCE_WEIGHTS, OptimisationSettings


def test_build_problem_assembles_the_reduced_equations() -> None:
    rng = np.random.default_rng(3)
    n, n_lines, names = 3, 5, ("knee.acl", "knee.pcl")
    lever = rng.normal(size=(n, 48, n_lines))
    k1 = rng.normal(size=(n, 2, 48))
    z = np.linalg.qr(rng.normal(size=(n, 48, 7)))[0]
    g = np.diag(rng.uniform(1, 2, 48))
    qddot, p, r = rng.normal(size=(n, 48)), rng.normal(size=48), rng.normal(size=(n, 48))
    # The default muscle cost ('muscle') weighs each line by its muscle's strength.
    strength = {"max_force_n": rng.uniform(100, 1000, n_lines), "line_muscle_index": np.array([0, 0, 1, 2, 2])}
    problem = build_problem(lever, k1, z, g, qddot, p, r, names, **strength)
    f, lam = rng.normal(size=n_lines), rng.normal(size=2)
    x = np.concatenate([f, lam])
    expected = z[1].T @ (lever[1] @ f + k1[1].T @ lam)
    np.testing.assert_allclose(problem.a_eq[1] @ x, expected, atol=1e-12)
    # Written block by block: the same products as Zᵀ·[L, K1ᵀ] of the concatenation.
    np.testing.assert_array_equal(
        problem.a_eq, np.swapaxes(z, 1, 2) @ np.concatenate([lever, np.swapaxes(k1, 1, 2)], axis=2)
    )
    np.testing.assert_allclose(problem.b_eq[1], z[1].T @ (g @ qddot[1] - p - r[1]), atol=1e-12)
    assert problem.weights[-1] == PAPER_FORCE_WEIGHTS["knee.pcl"]
    assert problem.lower[-1] == 0.0 and problem.lower[0] == 0.0
    with pytest.raises(Exception, match="no weight"):
        build_problem(lever, k1, z, g, qddot, p, r, ("knee.acl", "unknown.force"), **strength)


def test_cost_weights_and_default() -> None:
    from musclecontrib.settings import preset_settings

    fmax, muscle = np.array([100.0, 300.0, 50.0]), np.array([0, 0, 1])
    np.testing.assert_allclose(muscle_cost_terms("muscle", fmax, muscle)[0], [4.0, 4.0 / 3.0, 1.0])
    w2, none = muscle_cost_terms("activation2", fmax, muscle)
    assert none is None
    # A uniform activation costs what 'muscle' charges for the same forces: Σ_m (a·Fmax_m)².
    assert np.sum(w2 * fmax**2) == pytest.approx(400.0**2 + 50.0**2)
    w3, cubic = muscle_cost_terms("activation3", fmax, muscle)
    np.testing.assert_allclose(w3, w2)
    np.testing.assert_allclose(cubic * fmax**3, 0.5 * w2 * fmax**2)  # = activation2's term at a = 1
    # The default is line-count neutral (docs/default_choice.md; before the defaults
    # changed: "lines"); the paper's Σ f² stays its preset's.
    assert OptimisationSettings().muscle_cost == "muscle"
    assert preset_settings("moissenet2017").optimisation.muscle_cost == "lines"
    with pytest.raises(Exception, match="unknown muscle cost"):
        OptimisationSettings(muscle_cost="volume")  # type: ignore[arg-type]
    with pytest.raises(Exception, match="needs"):
        muscle_cost_terms("muscle", None, None)


def test_build_problem_paper_cost_weights_are_the_papers() -> None:
    """The paper's cost ('lines', pinned: the default is now 'muscle') gives METHOD.md
    §6's weights; 'muscle', the default, needs the lines' strengths and muscles."""
    rng = np.random.default_rng(1)
    nf, n_lines, names = 2, 4, ("knee.medial_contact", "knee.lateral_contact")
    args = (
        rng.normal(size=(nf, 48, n_lines)),
        rng.normal(size=(nf, 2, 48)),
        np.linalg.qr(rng.normal(size=(nf, 48, 10)))[0],
        np.eye(48),
        rng.normal(size=(nf, 48)),
        np.zeros(48),
        np.zeros((nf, 48)),
        names,
    )
    paper = build_problem(*args, OptimisationSettings(muscle_cost="lines"))
    np.testing.assert_array_equal(paper.weights, [1, 1, 1, 1, 2, 4])
    assert paper.cubic is None
    with pytest.raises(Exception, match="needs max_force_n"):
        build_problem(*args)  # the default cost
    with pytest.raises(Exception, match="needs max_force_n"):
        build_problem(*args, OptimisationSettings(muscle_cost="muscle"))
    cost = build_problem(
        *args,
        OptimisationSettings(muscle_cost="muscle"),
        max_force_n=np.array([1.0, 3.0, 2.0, 2.0]),
        line_muscle_index=np.array([0, 0, 1, 1]),
    )
    np.testing.assert_allclose(cost.weights, [4, 4 / 3, 2, 2, 2, 4])
