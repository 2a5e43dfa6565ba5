"""Functions of a joint coordinate: SIMM natural cubic splines and the coordinate
functions that move Delp's path points and joints with the knee angle.

Part of :mod:`musclecontrib.model.geometry` (see its docstring for frames and vocabulary).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError


@dataclass(frozen=True, eq=False)
class SimmSpline:
    """Interpolating cubic spline as OpenSim's ``SimmSpline`` (from SIMM) defines it.

    The spline passes through the knots ``(x[i], y[i])``. End conditions are those of
    Forsythe, Malcolm & Moler (1977, routine SPLINE): the third derivative at each end
    equals that of the cubic through the four end knots, so a cubic is reproduced
    exactly (with three knots, the third derivative is zero at the ends, which
    reproduces a parabola; with two knots the spline is the straight line). Outside
    ``[x[0], x[-1]]`` it is extended linearly with the end slopes, as OpenSim does.

    Parameters
    ----------
    x : array_like, shape (n,)
        Knot abscissae, strictly increasing (n >= 2); for the Delp knee, the
        ``knee_angle_r`` coordinate in rad.
    y : array_like, shape (n,)
        Knot ordinates (for path points and joint translations: m).
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    _b: NDArray[np.float64] = field(init=False, repr=False)
    _c: NDArray[np.float64] = field(init=False, repr=False)
    _d: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        x = np.array(self.x, dtype=float)
        y = np.array(self.y, dtype=float)
        if x.ndim != 1 or x.shape != y.shape or x.size < 2:
            raise ModelError(
                f"spline knots: x and y must be two 1-D arrays of the same length >= 2, "
                f"got shapes {x.shape} and {y.shape}"
            )
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ModelError("spline knots: all knots must be finite")
        if np.any(np.diff(x) <= 0.0):
            raise ModelError(f"spline knots: x must be strictly increasing, got {x.tolist()}")
        b, c, d = _fmm_coefficients(x, y)
        for name, value in (("x", x), ("y", y), ("_b", b), ("_c", c), ("_d", d)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def _locate(self, q: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        k = np.clip(np.searchsorted(self.x, q, side="right") - 1, 0, self.x.size - 2)
        return k, q - self.x[k]

    def __call__(self, q: ArrayLike) -> NDArray[np.float64]:
        """Value of the spline at ``q`` (any shape; same shape returned)."""
        q = np.asarray(q, dtype=float)
        k, dx = self._locate(q)
        value = self.y[k] + dx * (self._b[k] + dx * (self._c[k] + dx * self._d[k]))
        below, above = q < self.x[0], q > self.x[-1]
        value = np.where(below, self.y[0] + (q - self.x[0]) * self._b[0], value)
        value = np.where(above, self.y[-1] + (q - self.x[-1]) * self._b[-1], value)
        return value

    def derivative(self, q: ArrayLike) -> NDArray[np.float64]:
        """First derivative dy/dq at ``q`` (any shape; end slopes outside the knots)."""
        q = np.asarray(q, dtype=float)
        k, dx = self._locate(q)
        slope = self._b[k] + dx * (2.0 * self._c[k] + 3.0 * dx * self._d[k])
        slope = np.where(q < self.x[0], self._b[0], slope)
        return np.where(q > self.x[-1], self._b[-1], slope)


def _fmm_coefficients(
    x: NDArray[np.float64], y: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Coefficients b, c, d of s(x) = y_k + b_k t + c_k t^2 + d_k t^3, t = x - x_k."""
    n = x.size
    h = np.diff(x)
    delta = np.diff(y) / h
    if n == 2:
        slope = np.full(2, delta[0])
        return slope, np.zeros(2), np.zeros(2)
    # Unknowns sigma_i (one sixth of the second derivative at x_i). Interior rows:
    # h_{i-1} s_{i-1} + 2 (h_{i-1} + h_i) s_i + h_i s_{i+1} = delta_i - delta_{i-1}.
    matrix = np.zeros((n, n))
    rhs = np.zeros(n)
    for i in range(1, n - 1):
        matrix[i, i - 1] = h[i - 1]
        matrix[i, i] = 2.0 * (h[i - 1] + h[i])
        matrix[i, i + 1] = h[i]
        rhs[i] = delta[i] - delta[i - 1]
    # End rows: third derivative from the cubic through the four end knots
    # (zero when there are only three knots).
    matrix[0, 0], matrix[0, 1] = -h[0], h[0]
    matrix[-1, -2], matrix[-1, -1] = h[-1], -h[-1]
    if n > 3:
        start = (delta[2] - delta[1]) / (x[3] - x[1]) - (delta[1] - delta[0]) / (x[2] - x[0])
        end = (delta[-1] - delta[-2]) / (x[-1] - x[-3]) - (delta[-2] - delta[-3]) / (x[-2] - x[-4])
        rhs[0] = start * h[0] ** 2 / (x[3] - x[0])
        rhs[-1] = -end * h[-1] ** 2 / (x[-1] - x[-4])
    sigma = np.asarray(np.linalg.solve(matrix, rhs), dtype=float)  # float64 already (the stubs say floating[Any])
    b = np.empty(n)
    d = np.empty(n)
    b[:-1] = delta - h * (sigma[1:] + 2.0 * sigma[:-1])
    b[-1] = delta[-1] + h[-1] * (sigma[-2] + 2.0 * sigma[-1])
    d[:-1] = (sigma[1:] - sigma[:-1]) / h
    d[-1] = d[-2]
    return b, 3.0 * sigma, d


@dataclass(frozen=True, eq=False)
class CoordinateFunction:
    """A scalar function of one joint coordinate (OpenSim function types).

    Parameters
    ----------
    kind : {'constant', 'linear', 'spline'}
        ``constant``: ``value``; ``linear``: ``slope * q + intercept``;
        ``spline``: :class:`SimmSpline` through the knots.
    coordinate : str or None
        Name of the coordinate ``q`` (None for a constant).
    value : float
        The constant value (``kind == 'constant'``).
    slope, intercept : float
        Coefficients of a linear function.
    spline : SimmSpline or None
        The spline (``kind == 'spline'``).
    """

    kind: Literal["constant", "linear", "spline"]
    coordinate: str | None = None
    value: float = 0.0
    slope: float = 1.0
    intercept: float = 0.0
    spline: SimmSpline | None = None

    def __call__(self, q: ArrayLike) -> NDArray[np.float64]:
        """Value at coordinate value(s) ``q`` (any shape; same shape returned)."""
        q = np.asarray(q, dtype=float)
        if self.kind == "constant":
            return np.full(q.shape, self.value)
        if self.kind == "linear":
            return self.slope * q + self.intercept
        assert self.spline is not None
        return self.spline(q)

    def derivative(self, q: ArrayLike) -> NDArray[np.float64]:
        """Derivative with respect to the coordinate at ``q`` (same shape as ``q``)."""
        q = np.asarray(q, dtype=float)
        if self.kind == "constant":
            return np.zeros(q.shape)
        if self.kind == "linear":
            return np.full(q.shape, self.slope)
        assert self.spline is not None
        return self.spline.derivative(q)


def _coordinate_values(values: Mapping[str, ArrayLike] | None, name: str, what: str) -> NDArray[np.float64]:
    if values is None or name not in values:
        given = sorted(values) if values else []
        raise ModelError(f"{what} depends on coordinate {name!r}; values given for {given}")
    return np.asarray(values[name], dtype=float)
