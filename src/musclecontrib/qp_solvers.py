"""The frame-by-frame QP solvers of the static optimisation behind one interface.

Each wraps one library (DAQP, quadprog, ProxSuite, Clarabel, SciPy's SLSQP) for the
QP of one frame of a :class:`~musclecontrib.optimisation_problem.StaticProblem`:
``min ½xᵀWx`` subject to ``a·x = b`` and the problem's bounds, warm-started from a
given solution where the library can be. Each returns the solution (N), a status word
(``"solved"`` or the library's reason) and its iterations; the library is imported
when its solver is made. :func:`musclecontrib.optimisation.solve_qp` chooses among
them (by name, :func:`available_solvers`), chains the fall-backs and hands them the
frames that the batched solver (:mod:`musclecontrib.qp_batched`) does not verify.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.optimisation_problem import StaticProblem

__all__ = ["available_solvers"]


class _Solver(ABC):
    """One QP solver: ``solve(a, b, x_start) -> (x, status, iterations)``."""

    def __init__(self, problem: StaticProblem) -> None:
        self.weights = problem.weights
        self.lower = problem.lower
        self.upper = problem.upper
        self.n_x = problem.weights.size

    @abstractmethod
    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        """Solve one frame: ``min ½xᵀWx, a·x = b, bounds``; warm start ``start``."""


class _Daqp(_Solver):
    def __init__(self, problem: StaticProblem) -> None:
        super().__init__(problem)
        import daqp

        self._daqp = daqp
        self.hessian = np.diag(self.weights)
        self.f = np.zeros(self.n_x)
        self.n_eq = problem.a_eq.shape[1]
        self.sense = np.concatenate([np.zeros(self.n_x), np.full(self.n_eq, 5)]).astype(np.int32)
        self.box_upper = np.where(np.isfinite(self.upper), self.upper, 1e30)
        self.box_lower = np.where(np.isfinite(self.lower), self.lower, -1e30)

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        # Equality rows scaled to unit norm: the same solution, better conditioned.
        norm = np.linalg.norm(a, axis=1)
        norm[norm == 0] = 1.0
        a, b = a / norm[:, None], b / norm
        upper = np.concatenate([self.box_upper, b])
        lower = np.concatenate([self.box_lower, b])
        options: dict[str, Any] = {"iter_limit": 5000}
        if start is not None:
            options["primal_start"] = start
        # DAQP writes the active set back into ``sense``: give it a fresh copy each frame
        # (the warm start is the previous frame's primal solution).
        x, _, flag, info = self._daqp.solve(self.hessian, self.f, a, upper, lower, self.sense.copy(), **options)
        return np.asarray(x, dtype=float), "solved" if flag == 1 else f"daqp exit flag {flag}", int(info["iterations"])


class _Quadprog(_Solver):
    def __init__(self, problem: StaticProblem) -> None:
        super().__init__(problem)
        import quadprog

        self._quadprog = quadprog
        self.hessian = np.diag(self.weights)
        self.a_vec = np.zeros(self.n_x)
        self.bounded = np.flatnonzero(np.isfinite(self.lower))
        self.bound_rows = np.eye(self.n_x)[self.bounded]

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        c = np.vstack([a, self.bound_rows]).T
        rhs = np.concatenate([b, self.lower[self.bounded]])
        try:
            x, _, _, iterations, _, _ = self._quadprog.solve_qp(self.hessian, self.a_vec, c, rhs, a.shape[0])
        except ValueError as error:
            return np.full(self.n_x, np.nan), f"quadprog: {error}", 0
        return np.asarray(x), "solved", int(iterations[0])


class _Proxsuite(_Solver):
    def __init__(self, problem: StaticProblem) -> None:
        super().__init__(problem)
        import proxsuite

        self.qp = proxsuite.proxqp.dense.QP(self.n_x, problem.a_eq.shape[1], 0, True)
        self.qp.settings.eps_abs = 1e-10
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.verbose = False
        self.hessian = np.diag(self.weights)
        self.l_box = np.where(np.isfinite(self.lower), self.lower, -1e20)
        self.u_box = np.where(np.isfinite(self.upper), self.upper, 1e20)
        self.started = False
        self._solved = proxsuite.proxqp.PROXQP_SOLVED

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        if not self.started:
            self.qp.init(self.hessian, np.zeros(self.n_x), a, b, None, None, None, self.l_box, self.u_box)
            self.started = True
        else:
            self.qp.update(A=a, b=b)
        if start is not None:
            self.qp.solve(start, None, None)
        else:
            self.qp.solve()
        info = self.qp.results.info
        status = "solved" if info.status == self._solved else f"proxsuite {info.status}"
        return np.array(self.qp.results.x), status, int(info.iter)


class _Clarabel(_Solver):
    def __init__(self, problem: StaticProblem) -> None:
        super().__init__(problem)
        import clarabel
        import scipy.sparse as sparse

        self._clarabel = clarabel
        self._sparse = sparse
        self.p = sparse.diags(self.weights).tocsc()
        self.bounded = np.flatnonzero(np.isfinite(self.lower))
        self.bound_rows = -sparse.eye(self.n_x, format="csr")[self.bounded]
        self.settings = clarabel.DefaultSettings()
        self.settings.verbose = False
        self.settings.tol_gap_abs = 1e-10
        self.settings.tol_gap_rel = 1e-10
        self.settings.tol_feas = 1e-10

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        sparse, clarabel = self._sparse, self._clarabel
        constraint = sparse.vstack([sparse.csr_matrix(a), self.bound_rows]).tocsc()
        rhs = np.concatenate([b, -self.lower[self.bounded]])
        cones = [clarabel.ZeroConeT(a.shape[0]), clarabel.NonnegativeConeT(self.bounded.size)]
        solution = clarabel.DefaultSolver(self.p, np.zeros(self.n_x), constraint, rhs, cones, self.settings).solve()
        status = str(solution.status)
        ok = status.endswith("Solved")
        return np.asarray(solution.x), "solved" if ok else f"clarabel {status}", int(solution.iterations)


class _Slsqp(_Solver):
    """SciPy's SLSQP: a general SQP method, the baseline that resembles the authors'
    MATLAB fmincon SQP (run here to a tight tolerance, not their TolFun 0.1)."""

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        from scipy.optimize import minimize

        # SLSQP's stopping test is on the objective's value: scale it to order one.
        scale = 1.0 / max(1.0, float(b @ b))
        w = self.weights * scale
        x0 = start if start is not None else np.clip(np.zeros(self.n_x), self.lower, self.upper)
        bounds = [
            (lo if np.isfinite(lo) else None, up if np.isfinite(up) else None)
            for lo, up in zip(self.lower, self.upper, strict=True)
        ]

        def objective(x: NDArray[np.float64]) -> float:
            return 0.5 * float(np.dot(w * x, x))

        def gradient(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return w * x

        def equality(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return a @ x - b

        def equality_jacobian(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return a

        # scipy-stubs type a constraint dict's ``fun`` as scalar-valued; SLSQP takes vector-valued
        # equality constraints (all rows of a·x = b at once), as documented.
        result = minimize(  # type: ignore[call-overload]
            objective,
            x0,
            jac=gradient,
            method="SLSQP",
            bounds=bounds,
            constraints=[{"type": "eq", "fun": equality, "jac": equality_jacobian}],
            options={"ftol": 1e-12, "maxiter": 1000},
        )
        return np.asarray(result.x), "solved" if result.success else f"slsqp: {result.message}", int(result.nit)


_SOLVERS: dict[str, type[_Solver]] = {
    "daqp": _Daqp,
    "quadprog": _Quadprog,
    "proxsuite": _Proxsuite,
    "clarabel": _Clarabel,
    "slsqp": _Slsqp,
}


def available_solvers() -> tuple[str, ...]:
    """Names of the QP solvers that can be chosen."""
    return ("batched", *_SOLVERS)
