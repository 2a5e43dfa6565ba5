"""Quadratic kinematic constraints, exact and vectorised over frames.

Every constraint of the lower-limb model (rigid body, joints, ligaments) is a quadratic
function of the natural coordinates ``Q`` (``n_q`` values) plus a part that depends on
prescribed coordinates ``P(t)`` (the pelvis, ``n_p`` values). Stacking
``z = [Q; P; 1]`` (``n_z = n_q + n_p + 1``), each row *k* is a quadratic form

    φ_k(Q, t) = ½ zᵀ M_k z = ½ QᵀH_kQ + g_k(t)ᵀQ + c_k(t)

with a constant symmetric ``M_k`` (``H_k = M_k[Q, Q]``, ``g_k(t) = M_k[Q, (P, 1)]·[P; 1]``,
``c_k(t) = ½ [P; 1]ᵀ M_k[(P, 1), (P, 1)] [P; 1]``). Hence, exactly:

- the Jacobian ``K = ∂φ/∂Q = (M z)[:, Q]``;
- the Hessian of row *k* is the constant ``H_k``, and ``Σ_k λ_k ∇²φ_k = Σ_k λ_k H_k``;
- ``K̇·Q̇ = Q̇ᵀH_kQ̇ + ġ_k(t)ᵀQ̇`` (the second term only when the pelvis moves);
- the velocity and acceleration constraints are ``K·Q̇ = −K_P·Ṗ`` and
  ``K·Q̈ = −K_P·P̈ − żᵀM_k ż`` with ``ż = [Q̇; Ṗ; 0]``.

Rows are built from affine expressions of ``z`` (:class:`LinearExpr`: a 3-vector
``A·z``) combined by :func:`dot_form`, so that each row is quadratic by construction.
Each row carries a :class:`ConstraintRow` that says what its Lagrange multiplier means.

Array conventions: ``q`` is ``(n_frames, n_q)`` (or ``(n_q,)``), ``p`` is
``(n_frames, n_p)`` (or ``(n_p,)``); outputs follow (a leading frame axis is dropped
when both inputs are 1-D).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sparse
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError


@dataclass(frozen=True)
class ConstraintRow:
    """Metadata of one constraint row and of its Lagrange multiplier.

    Attributes
    ----------
    name
        Unique name, e.g. ``"hip.contact.y"``, ``"knee.acl"``, ``"thigh.rigid.vv"``.
    joint
        ``"hip"``, ``"knee"``, ``"patellofemoral"``, ``"ankle"`` or ``"rigid_body"``.
    kind
        ``"rigid"``, ``"bone"``, ``"spherical"`` (point coincidence projected on an SCS),
        ``"contact"`` (sphere on plane), ``"ligament"``, ``"tendon"``, ``"hinge_point"``,
        ``"hinge_axis"`` or ``"angle"``.
    segments
        The segments whose coordinates the row involves (``"pelvis"`` when prescribed).
    meaning
        The physical meaning and sign of the multiplier.
    unit
        Unit of the multiplier (``"N"``, ``"N·m"``, or ``"-"`` for a row without a
        physical scale).
    frame
        For force components: the segment whose SCS the component is expressed in.
    component
        ``"x"``, ``"y"``, ``"z"`` for force components, else None.
    """

    name: str
    joint: str
    kind: str
    segments: tuple[str, ...]
    meaning: str
    unit: str = "N"
    frame: str | None = None
    component: str | None = None


@dataclass(frozen=True, eq=False)
class LinearExpr:
    """An affine 3-vector expression ``A·z`` of ``z = [Q; P; 1]``.

    Attributes
    ----------
    A
        ``(3, n_z)`` coefficients (the last column multiplies the constant 1).
    """

    A: NDArray[np.float64]

    def __add__(self, other: LinearExpr) -> LinearExpr:
        return LinearExpr(self.A + other.A)

    def __sub__(self, other: LinearExpr) -> LinearExpr:
        return LinearExpr(self.A - other.A)

    def __neg__(self) -> LinearExpr:
        return LinearExpr(-self.A)

    def __mul__(self, scale: float) -> LinearExpr:
        return LinearExpr(float(scale) * self.A)

    __rmul__ = __mul__


def dot_form(a: LinearExpr, b: LinearExpr) -> NDArray[np.float64]:
    """The symmetric ``M`` with ``½ zᵀMz = (A_a z)·(A_b z)``: ``M = A_aᵀA_b + A_bᵀA_a``."""
    m = a.A.T @ b.A
    return m + m.T


def as_frames(x: ArrayLike, width: int, what: str) -> tuple[NDArray[np.float64], bool]:
    """``(n_frames, width)`` array of ``x`` and whether the input was 1-D; a clear
    :class:`ModelError` naming ``what`` for any other shape."""
    arr = np.asarray(x, dtype=float)
    single = arr.ndim == 1
    arr = np.atleast_2d(arr)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ModelError(f"{what} must have shape (n_frames, {width}), got {np.shape(x)}")
    return arr, single


@dataclass(frozen=True, eq=False)
class QuadraticConstraints:
    """A set of quadratic constraint rows ``φ_k = ½ zᵀ M_k z`` (see the module docstring).

    Attributes
    ----------
    rows
        One :class:`ConstraintRow` per row (names unique).
    M
        ``(m, n_z, n_z)`` symmetric forms, ``n_z = n_q + n_p + 1``.
    n_q, n_p
        Numbers of free and prescribed coordinates.
    """

    rows: tuple[ConstraintRow, ...]
    M: NDArray[np.float64]
    n_q: int
    n_p: int
    _index: dict[str, int] = field(init=False, repr=False)
    _M2T: sparse.csc_matrix = field(init=False, repr=False)
    _H2: sparse.csc_matrix = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n_z = self.n_q + self.n_p + 1
        if self.M.shape != (len(self.rows), n_z, n_z):
            raise ModelError(f"constraint forms have shape {self.M.shape}, expected "
                             f"({len(self.rows)}, {n_z}, {n_z})")
        index = {row.name: k for k, row in enumerate(self.rows)}
        if len(index) != len(self.rows):
            names = [r.name for r in self.rows]
            dup = sorted({x for x in names if names.count(x) > 1})
            raise ModelError(f"duplicate constraint row names: {', '.join(dup)}")
        object.__setattr__(self, "_index", index)
        # The forms are very sparse (≈ 1.5 % non-zero): products go through sparse
        # matrices, multiplied from the right of the frame-major dense operand
        # (``z @ Mᵀ``) so that the result comes out frame-major without a transpose copy
        # (2.5× faster than ``(M @ zᵀ)ᵀ`` made contiguous, same values).
        object.__setattr__(self, "_M2T", sparse.csc_matrix(self.M.reshape(-1, n_z).T))
        h = self.M[:, : self.n_q, : self.n_q].reshape(len(self.rows), -1)
        object.__setattr__(self, "_H2", sparse.csc_matrix(h))

    # ----------------------------------------------------------------- metadata
    @property
    def n_rows(self) -> int:
        """Number of rows *m*."""
        return len(self.rows)

    @property
    def row_names(self) -> tuple[str, ...]:
        """Row names, in row order."""
        return tuple(r.name for r in self.rows)

    def select(self, names: str | Iterable[str]) -> NDArray[np.intp]:
        """Row indices of ``names`` (in the order given).

        Raises
        ------
        ModelError
            Naming every unknown row.
        """
        if isinstance(names, str):
            names = [names]
        names = list(names)
        missing = [n for n in names if n not in self._index]
        if missing:
            raise ModelError(f"unknown constraint rows: {', '.join(missing)}")
        return np.array([self._index[n] for n in names], dtype=np.intp)

    def row(self, name: str) -> ConstraintRow:
        """The metadata of row ``name``."""
        return self.rows[int(self.select(name)[0])]

    @property
    def H(self) -> NDArray[np.float64]:
        """``(m, n_q, n_q)`` constant Hessians ``H_k = ∂²φ_k/∂Q²``."""
        return self.M[:, : self.n_q, : self.n_q]

    # ------------------------------------------------------------- evaluation
    def augmented(self, q: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
        """``z = [Q; P; 1]``, ``(n_frames, n_z)`` (a single ``p`` row is broadcast)."""
        q2, _ = as_frames(q, self.n_q, "natural coordinates Q")
        p2, _ = as_frames(p, self.n_p, "prescribed (pelvis) coordinates")
        if len(p2) == 1 and len(q2) > 1:
            p2 = np.broadcast_to(p2, (len(q2), self.n_p))
        if len(p2) != len(q2):
            raise ModelError(f"Q has {len(q2)} frames but the pelvis coordinates {len(p2)}")
        return np.concatenate([q2, p2, np.ones((len(q2), 1))], axis=1)

    def _mz(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """``M_k z`` for every frame and row: ``(n_frames, m, n_z)``."""
        n_z = z.shape[1]
        return np.asarray(z @ self._M2T).reshape(len(z), self.n_rows, n_z)

    def phi(self, q: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
        """Constraint values ``φ(Q, P)``, ``(n_frames, m)``."""
        single = np.ndim(q) == 1 and np.ndim(p) == 1
        z = self.augmented(q, p)
        out = 0.5 * np.einsum("nkj,nj->nk", self._mz(z), z)
        return out[0] if single else out

    def phi_and_jacobian(
        self, q: ArrayLike, p: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(φ, K)`` in one pass: ``(n_frames, m)`` and ``(n_frames, m, n_q)``."""
        z = self.augmented(q, p)
        mz = self._mz(z)
        return 0.5 * np.einsum("nkj,nj->nk", mz, z), mz[:, :, : self.n_q]

    def jacobian(self, q: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
        """``K = ∂φ/∂Q``, ``(n_frames, m, n_q)``."""
        single = np.ndim(q) == 1 and np.ndim(p) == 1
        k = self._mz(self.augmented(q, p))[:, :, : self.n_q]
        return k[0] if single else k

    def jacobian_prescribed(self, q: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
        """``K_P = ∂φ/∂P``, ``(n_frames, m, n_p)``."""
        single = np.ndim(q) == 1 and np.ndim(p) == 1
        k = self._mz(self.augmented(q, p))[:, :, self.n_q : self.n_q + self.n_p]
        return k[0] if single else k

    def g(self, p: ArrayLike) -> NDArray[np.float64]:
        """Linear coefficients ``g_k(t)``, ``(n_frames, m, n_q)``."""
        p2, single = as_frames(p, self.n_p, "prescribed (pelvis) coordinates")
        tail = np.concatenate([p2, np.ones((len(p2), 1))], axis=1)
        out = np.einsum("kij,nj->nki", self.M[:, : self.n_q, self.n_q :], tail)
        return out[0] if single else out

    def c(self, p: ArrayLike) -> NDArray[np.float64]:
        """Constant terms ``c_k(t)``, ``(n_frames, m)``."""
        p2, single = as_frames(p, self.n_p, "prescribed (pelvis) coordinates")
        tail = np.concatenate([p2, np.ones((len(p2), 1))], axis=1)
        out = 0.5 * np.einsum("ni,kij,nj->nk", tail, self.M[:, self.n_q :, self.n_q :], tail)
        return out[0] if single else out

    def hessian_sum(self, lam: ArrayLike) -> NDArray[np.float64]:
        """``Σ_k λ_k H_k``: ``(n_frames, m)`` → ``(n_frames, n_q, n_q)``."""
        lam = np.asarray(lam, dtype=float)
        single = lam.ndim == 1
        lam2 = np.atleast_2d(lam)
        if lam2.shape[1] != self.n_rows:
            raise ModelError(f"multipliers must have {self.n_rows} columns, got {lam.shape}")
        out = np.asarray(lam2 @ self._H2).reshape(len(lam2), self.n_q, self.n_q)
        return out[0] if single else out

    def jdot_qdot(self, qdot: ArrayLike, pdot: ArrayLike | None = None) -> NDArray[np.float64]:
        """``K̇·Q̇`` per row, ``(n_frames, m)``: ``Q̇ᵀH_kQ̇ + ġ_k(t)ᵀQ̇``.

        Parameters
        ----------
        qdot
            ``(n_frames, n_q)`` velocities.
        pdot
            ``(n_frames, n_p)`` prescribed velocities (None: the pelvis is at rest, and the
            result is ``Q̇ᵀH_kQ̇``).
        """
        qd, single = as_frames(qdot, self.n_q, "velocities")
        out = np.einsum("ni,kij,nj->nk", qd, self.H, qd)
        if pdot is not None:
            pd, _ = as_frames(pdot, self.n_p, "prescribed velocities")
            mqp = self.M[:, : self.n_q, self.n_q : self.n_q + self.n_p]
            out = out + np.einsum("ni,kij,nj->nk", qd, mqp, pd)
        return out[0] if single else out

    def velocity_product(self, qdot: ArrayLike, pdot: ArrayLike | None = None) -> NDArray[np.float64]:
        """``żᵀM_kż`` with ``ż = [Q̇; Ṗ; 0]``, ``(n_frames, m)``.

        The acceleration constraint is ``K·Q̈ = −K_P·P̈ − żᵀM_kż``.
        """
        qd, single = as_frames(qdot, self.n_q, "velocities")
        if pdot is None:
            pd = np.zeros((len(qd), self.n_p))
        else:
            pd = as_frames(pdot, self.n_p, "prescribed velocities")[0]
        zd = np.concatenate([qd, pd, np.zeros((len(qd), 1))], axis=1)
        out = np.einsum("nkj,nj->nk", self._mz(zd), zd)
        return out[0] if single else out


class ConstraintBuilder:
    """Accumulates rows ``φ_k = ½ zᵀM_k z + c_k`` for :class:`QuadraticConstraints`.

    Parameters
    ----------
    n_q, n_p
        Numbers of free and prescribed coordinates.
    """

    def __init__(self, n_q: int, n_p: int) -> None:
        self.n_q, self.n_p = int(n_q), int(n_p)
        self.n_z = self.n_q + self.n_p + 1
        self._rows: list[ConstraintRow] = []
        self._forms: list[NDArray[np.float64]] = []

    def zero(self) -> LinearExpr:
        """The zero 3-vector."""
        return LinearExpr(np.zeros((3, self.n_z)))

    def constant(self, value: ArrayLike) -> LinearExpr:
        """A constant 3-vector."""
        a = np.zeros((3, self.n_z))
        a[:, -1] = np.asarray(value, dtype=float)
        return LinearExpr(a)

    def free(self, start: int, coefficients: NDArray[np.float64]) -> LinearExpr:
        """``coefficients (3, w) · Q[start:start+w]``."""
        a = np.zeros((3, self.n_z))
        a[:, start : start + coefficients.shape[1]] = coefficients
        return LinearExpr(a)

    def prescribed(self, start: int, coefficients: NDArray[np.float64]) -> LinearExpr:
        """``coefficients (3, w) · P[start:start+w]``."""
        a = np.zeros((3, self.n_z))
        a[:, self.n_q + start : self.n_q + start + coefficients.shape[1]] = coefficients
        return LinearExpr(a)

    def add(self, row: ConstraintRow, form: NDArray[np.float64], constant: float = 0.0,
            scale: float = 1.0) -> None:
        """Add the row ``φ = scale·(½ zᵀ form z + constant)``."""
        m = np.array(form, dtype=float, copy=True)
        m[-1, -1] += 2.0 * float(constant)
        self._rows.append(row)
        self._forms.append(float(scale) * m)

    def build(self) -> QuadraticConstraints:
        """The :class:`QuadraticConstraints` of all rows added so far."""
        forms = np.stack(self._forms) if self._forms else np.zeros((0, self.n_z, self.n_z))
        return QuadraticConstraints(tuple(self._rows), 0.5 * (forms + np.swapaxes(forms, 1, 2)),
                                    self.n_q, self.n_p)


def row_names_of_kind(rows: Sequence[ConstraintRow], kind: str) -> tuple[str, ...]:
    """Names of the rows of a given ``kind``."""
    return tuple(r.name for r in rows if r.kind == kind)
