"""kinematic_derivatives.py: the batched solve (derivatives are tested in test_kinematics.py)."""

from __future__ import annotations

import numpy as np

from musclecontrib.kinematic_derivatives import solve_batch


def test_solve_batch_isolates_singular_systems() -> None:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(4, 5, 5)) + 5 * np.eye(5)
    a[2] = 0.0  # exactly singular
    b = rng.normal(size=(4, 5))
    x, ok = solve_batch(a, b)
    assert ok.tolist() == [True, True, False, True]
    assert np.all(np.isnan(x[2]))
    for i in (0, 1, 3):
        np.testing.assert_allclose(a[i] @ x[i], b[i], atol=1e-12)
