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

Flexion-dependent rows (subject-specific tibiofemoral contact points,
:mod:`musclecontrib.model.knee_contact`) are the one exception: a row
``φ_j = Σ_k θ^k F_jk(Q)`` is a polynomial in the knee angle θ(Q) = c·atan2(a(Q), b(Q))
whose coefficients ``F_jk`` and the two arguments ``a``, ``b`` are quadratic forms
(:class:`FlexionTerms`). Its Jacobian, Hessian and ``K̇·Q̇`` carry the exact chain-rule
terms through ``∂θ/∂Q`` and ``∂²θ/∂Q²``, so :meth:`QuadraticConstraints.hessian_sum`,
:meth:`~QuadraticConstraints.jdot_qdot` and :meth:`~QuadraticConstraints.velocity_product`
then need ``q`` and ``p``.

Array conventions: ``q`` is ``(n_frames, n_q)`` (or ``(n_q,)``), ``p`` is
``(n_frames, n_p)`` (or ``(n_p,)``); outputs follow (a leading frame axis is dropped
when both inputs are 1-D).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError

if TYPE_CHECKING:
    import scipy.sparse as sparse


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
class FlexionTerms:
    """Rows that are polynomials in an angle θ(Q) (see the module docstring).

    Attributes
    ----------
    rows
        ``(J,)`` indices of the polynomial rows among the constraint rows; their
        constant coefficient ``F_j0`` is the row's own form.
    angle
        Two forms ``a``, ``b``: ``θ = scale·atan2(a, b)`` (rows 0 and 1).
    terms
        ``J·D`` forms ``F_jk`` (``k = 1..D``), row-major in ``j``.
    degree
        ``D``.
    scale
        Unit of θ per radian (180/π for degrees).
    """

    rows: NDArray[np.intp]
    angle: QuadraticConstraints
    terms: QuadraticConstraints
    degree: int
    scale: float

    def angle_and_gradient(
        self, q: NDArray[np.float64], p: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """θ ``(n,)``, ∂θ/∂Q ``(n, n_q)``, and ``(a, b)`` ``(n, 2)`` with their gradients
        ``(n, 2, n_q)``."""
        ab, kab = self.angle.phi_and_jacobian(q, p)
        a, b = ab[:, 0], ab[:, 1]
        rho = a * a + b * b
        theta = self.scale * np.arctan2(a, b)
        grad = self.scale * (b[:, None] * kab[:, 0] - a[:, None] * kab[:, 1]) / rho[:, None]
        return theta, grad, ab, kab

    def powers(self, theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """``θ^k``, ``k θ^(k−1)``, ``k(k−1) θ^(k−2)`` for ``k = 1..D``, each ``(n, D)``."""
        k = np.arange(1, self.degree + 1, dtype=float)
        t = theta[:, None]
        return (t**k, k * t ** (k - 1), k * (k - 1) * t ** np.maximum(k - 2, 0))

    def evaluate(self, q: NDArray[np.float64], p: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Everything the row values and derivatives need, per frame (internal)."""
        theta, grad, ab, kab = self.angle_and_gradient(q, p)
        f, kf = self.terms.phi_and_jacobian(q, p)
        n, j = len(q), len(self.rows)
        f = f.reshape(n, j, self.degree)
        kf = kf.reshape(n, j, self.degree, -1)
        pw, dpw, ddpw = self.powers(theta)
        return {
            "theta": theta,
            "grad": grad,
            "ab": ab,
            "kab": kab,
            "f": f,
            "kf": kf,
            "pw": pw,
            "dpw": dpw,
            "ddpw": ddpw,
            "g": np.einsum("njk,nk->nj", f, dpw),
            "gg": np.einsum("njk,nk->nj", f, ddpw),
        }

    def angle_hessian(self, e: dict[str, NDArray[np.float64]]) -> NDArray[np.float64]:
        """``∂²θ/∂Q²``, ``(n, n_q, n_q)``."""
        a, b = e["ab"][:, 0, None, None], e["ab"][:, 1, None, None]
        ga, gb = e["kab"][:, 0], e["kab"][:, 1]
        ha, hb = self.angle.H[0], self.angle.H[1]
        rho = a * a + b * b
        num = b[..., 0] * ga - a[..., 0] * gb  # (n, n_q)
        h = ((b * ha - a * hb) + ga[:, :, None] * gb[:, None, :] - gb[:, :, None] * ga[:, None, :]) / rho
        h = h - 2.0 * num[:, :, None] * (a[..., 0] * ga + b[..., 0] * gb)[:, None, :] / rho**2
        hessian: NDArray[np.float64] = self.scale * 0.5 * (h + np.swapaxes(h, 1, 2))
        return hessian

    def directional_second(self, e: dict[str, NDArray[np.float64]], qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """``Q̇ᵀ(∇²φ_j − ∇²F_j0)Q̇`` for the polynomial rows, ``(n, J)``."""
        a, b = e["ab"][:, 0], e["ab"][:, 1]
        da, db = np.einsum("nkq,nq->nk", e["kab"], qd).T
        qha = np.einsum("ni,ij,nj->n", qd, self.angle.H[0], qd)
        qhb = np.einsum("ni,ij,nj->n", qd, self.angle.H[1], qd)
        rho = a * a + b * b
        theta_dd = self.scale * ((b * qha - a * qhb) / rho - 2.0 * (b * da - a * db) * (a * da + b * db) / rho**2)
        theta_d = np.einsum("nq,nq->n", e["grad"], qd)
        n, j = len(qd), len(self.rows)
        fqq = self.terms.velocity_product(qd).reshape(n, j, self.degree)  # Q̇ᵀH_jkQ̇
        fd = np.einsum("njkq,nq->njk", e["kf"], qd)
        second: NDArray[np.float64] = (
            np.einsum("njk,nk->nj", fqq, e["pw"])
            + 2.0 * theta_d[:, None] * np.einsum("njk,nk->nj", fd, e["dpw"])
            + e["gg"] * theta_d[:, None] ** 2
            + e["g"] * theta_dd[:, None]
        )
        return second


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
    flexion
        Rows that are polynomials in the knee angle (:class:`FlexionTerms`), or None
        (every row quadratic; ``M`` then says everything).
    """

    rows: tuple[ConstraintRow, ...]
    M: NDArray[np.float64]
    n_q: int
    n_p: int
    flexion: FlexionTerms | None = None
    _index: dict[str, int] = field(init=False, repr=False)
    _M2: sparse.csr_matrix = field(init=False, repr=False)
    _H2T: sparse.csr_matrix = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n_z = self.n_q + self.n_p + 1
        if self.M.shape != (len(self.rows), n_z, n_z):
            raise ModelError(f"constraint forms have shape {self.M.shape}, expected ({len(self.rows)}, {n_z}, {n_z})")
        index = {row.name: k for k, row in enumerate(self.rows)}
        if len(index) != len(self.rows):
            names = [r.name for r in self.rows]
            dup = sorted({x for x in names if names.count(x) > 1})
            raise ModelError(f"duplicate constraint row names: {', '.join(dup)}")
        object.__setattr__(self, "_index", index)
        # The forms are very sparse (≈ 1.5 % non-zero): products go through sparse
        # matrices, multiplied from the right of the frame-major dense operand
        # (``z @ Mᵀ``) so that the result comes out frame-major without a transpose copy
        # (2.5× faster than ``(M @ zᵀ)ᵀ`` made contiguous, same values). scipy.sparse is
        # imported here, when a model is built: the command line's start-up does not need it.
        import scipy.sparse as sparse

        # ``z @ S`` for a sparse S is scipy's ``(Sᵀ @ zᵀ)ᵀ``, with ``Sᵀ`` made anew at each
        # call (a CSC transposed into a new CSR object, ~0.1 ms: 12-25 ms of a one-cycle
        # kinematics); the transposes are kept here and the products written that way:
        # the same kernel on the same arrays, the same numbers.
        object.__setattr__(self, "_M2", sparse.csc_matrix(self.M.reshape(-1, n_z).T).transpose())
        h = self.M[:, : self.n_q, : self.n_q].reshape(len(self.rows), -1)
        object.__setattr__(self, "_H2T", sparse.csc_matrix(h).transpose())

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
        """``(m, n_q, n_q)`` constant Hessians ``H_k = ∂²φ_k/∂Q²`` (for a flexion-dependent
        row: that of its constant coefficient ``F_j0`` only; see :meth:`hessian_sum`)."""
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
        return np.asarray(self._M2 @ z.T).T.reshape(len(z), self.n_rows, n_z)

    def _flexion_frames(self, z: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        assert self.flexion is not None
        return self.flexion.evaluate(z[:, : self.n_q], z[:, self.n_q : self.n_q + self.n_p])

    def phi(self, q: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
        """Constraint values ``φ(Q, P)``, ``(n_frames, m)``."""
        single = np.ndim(q) == 1 and np.ndim(p) == 1
        z = self.augmented(q, p)
        out: NDArray[np.float64] = 0.5 * np.einsum("nkj,nj->nk", self._mz(z), z)
        if self.flexion is not None:
            e = self._flexion_frames(z)
            out[:, self.flexion.rows] += np.einsum("njk,nk->nj", e["f"], e["pw"])
        return out[0] if single else out

    def phi_and_jacobian(self, q: ArrayLike, p: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(φ, K)`` in one pass: ``(n_frames, m)`` and ``(n_frames, m, n_q)``."""
        z = self.augmented(q, p)
        mz = self._mz(z)
        phi, k = 0.5 * np.einsum("nkj,nj->nk", mz, z), mz[:, :, : self.n_q]
        if self.flexion is not None:
            k = np.array(k)
            self._add_flexion(z, phi, k)
        return phi, k

    def _add_flexion(self, z: NDArray[np.float64], phi: NDArray[np.float64] | None, k: NDArray[np.float64]) -> None:
        """Add the polynomial rows' θ-terms to ``phi`` and ``k`` in place."""
        assert self.flexion is not None
        e = self._flexion_frames(z)
        rows = self.flexion.rows
        if phi is not None:
            phi[:, rows] += np.einsum("njk,nk->nj", e["f"], e["pw"])
        k[:, rows] += np.einsum("njkq,nk->njq", e["kf"], e["pw"]) + e["g"][:, :, None] * e["grad"][:, None, :]

    def jacobian(self, q: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
        """``K = ∂φ/∂Q``, ``(n_frames, m, n_q)``."""
        single = np.ndim(q) == 1 and np.ndim(p) == 1
        z = self.augmented(q, p)
        k = self._mz(z)[:, :, : self.n_q]
        if self.flexion is not None:
            k = np.array(k)
            self._add_flexion(z, None, k)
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
        out: NDArray[np.float64] = np.einsum("kij,nj->nki", self.M[:, : self.n_q, self.n_q :], tail)
        return out[0] if single else out

    def c(self, p: ArrayLike) -> NDArray[np.float64]:
        """Constant terms ``c_k(t)``, ``(n_frames, m)``."""
        p2, single = as_frames(p, self.n_p, "prescribed (pelvis) coordinates")
        tail = np.concatenate([p2, np.ones((len(p2), 1))], axis=1)
        out: NDArray[np.float64] = 0.5 * np.einsum("ni,kij,nj->nk", tail, self.M[:, self.n_q :, self.n_q :], tail)
        return out[0] if single else out

    def _need_q(self, what: str, q: ArrayLike | None, p: ArrayLike | None) -> NDArray[np.float64]:
        if q is None or p is None:
            raise ModelError(f"{what}: the flexion-dependent rows need q and p")
        return self.augmented(q, p)

    def hessian_sum(
        self, lam: ArrayLike, q: ArrayLike | None = None, p: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """``Σ_k λ_k ∇²φ_k``: ``(n_frames, m)`` → ``(n_frames, n_q, n_q)``.

        The Hessians are the constant ``H_k`` except for flexion-dependent rows, which
        need the configuration ``q``, ``p`` (ignored otherwise).
        """
        lam = np.asarray(lam, dtype=float)
        single = lam.ndim == 1
        lam2 = np.atleast_2d(lam)
        if lam2.shape[1] != self.n_rows:
            raise ModelError(f"multipliers must have {self.n_rows} columns, got {lam.shape}")
        out = np.asarray(self._H2T @ lam2.T).T.reshape(len(lam2), self.n_q, self.n_q)
        if self.flexion is not None:
            fx = self.flexion
            e = self._flexion_frames(self._need_q("hessian_sum", q, p))
            lj = lam2[:, fx.rows]  # (n, J)
            n = len(lj)
            weights = (lj[:, :, None] * e["pw"][:, None, :]).reshape(n, -1)
            out = out + fx.terms.hessian_sum(weights)
            grad = e["grad"]
            cross = np.einsum("nj,nk,njkq->nq", lj, e["dpw"], e["kf"])
            out = out + grad[:, :, None] * cross[:, None, :] + cross[:, :, None] * grad[:, None, :]
            out = out + np.einsum("nj,nj->n", lj, e["gg"])[:, None, None] * grad[:, :, None] * grad[:, None, :]
            out = out + np.einsum("nj,nj->n", lj, e["g"])[:, None, None] * fx.angle_hessian(e)
        return out[0] if single else out

    def _flexion_second(
        self, what: str, qd: NDArray[np.float64], q: ArrayLike | None, p: ArrayLike | None
    ) -> NDArray[np.float64]:
        assert self.flexion is not None
        z = self._need_q(what, q, p)
        if len(z) != len(qd):
            raise ModelError(f"{what}: q has {len(z)} frames but the velocities {len(qd)}")
        return self.flexion.directional_second(self._flexion_frames(z), qd)

    def jdot_qdot(
        self, qdot: ArrayLike, pdot: ArrayLike | None = None, q: ArrayLike | None = None, p: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """``K̇·Q̇`` per row, ``(n_frames, m)``: ``Q̇ᵀH_kQ̇ + ġ_k(t)ᵀQ̇``.

        Parameters
        ----------
        qdot
            ``(n_frames, n_q)`` velocities.
        pdot
            ``(n_frames, n_p)`` prescribed velocities (None: the pelvis is at rest, and the
            result is ``Q̇ᵀH_kQ̇``).
        q, p
            The configuration: needed by flexion-dependent rows only (``Q̇ᵀ∇²φ_kQ̇``).
        """
        qd, single = as_frames(qdot, self.n_q, "velocities")
        out: NDArray[np.float64] = np.einsum("ni,kij,nj->nk", qd, self.H, qd)
        if pdot is not None:
            pd, _ = as_frames(pdot, self.n_p, "prescribed velocities")
            mqp = self.M[:, : self.n_q, self.n_q : self.n_q + self.n_p]
            out = out + np.einsum("ni,kij,nj->nk", qd, mqp, pd)
        if self.flexion is not None:
            out[:, self.flexion.rows] += self._flexion_second("jdot_qdot", qd, q, p)
        return out[0] if single else out

    def velocity_product(
        self, qdot: ArrayLike, pdot: ArrayLike | None = None, q: ArrayLike | None = None, p: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """``żᵀ(∇²_z φ_k)ż`` with ``ż = [Q̇; Ṗ; 0]``, ``(n_frames, m)`` (``żᵀM_kż`` for a
        quadratic row; flexion-dependent rows need ``q``, ``p``).

        The acceleration constraint is ``K·Q̈ = −K_P·P̈ − żᵀ(∇²_z φ_k)ż``.
        """
        qd, single = as_frames(qdot, self.n_q, "velocities")
        if pdot is None:
            pd = np.zeros((len(qd), self.n_p))
        else:
            pd = as_frames(pdot, self.n_p, "prescribed velocities")[0]
        zd = np.concatenate([qd, pd, np.zeros((len(qd), 1))], axis=1)
        out: NDArray[np.float64] = np.einsum("nkj,nj->nk", self._mz(zd), zd)
        if self.flexion is not None:
            out[:, self.flexion.rows] += self._flexion_second("velocity_product", qd, q, p)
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
        self._poly: list[tuple[int, list[NDArray[np.float64]]]] = []
        self._angle: tuple[NDArray[np.float64], NDArray[np.float64], float] | None = None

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

    def add(self, row: ConstraintRow, form: NDArray[np.float64], constant: float = 0.0, scale: float = 1.0) -> None:
        """Add the row ``φ = scale·(½ zᵀ form z + constant)``."""
        m = np.array(form, dtype=float, copy=True)
        m[-1, -1] += 2.0 * float(constant)
        self._rows.append(row)
        self._forms.append(float(scale) * m)

    def add_polynomial(self, row: ConstraintRow, forms: Sequence[NDArray[np.float64]], constant: float = 0.0) -> None:
        """Add ``φ = ½zᵀF_0z + constant + Σ_{k≥1} θ^k ½zᵀF_kz`` with θ the angle of
        :meth:`set_angle`; ``forms = [F_0, F_1, …, F_D]`` (every polynomial row the same D).
        The forms F_k (k ≥ 1) must not involve the prescribed coordinates."""
        self.add(row, forms[0], constant)
        terms = [np.array(f, dtype=float) for f in forms[1:]]
        for f in terms:
            if np.any(f[self.n_q :, :]) or np.any(f[:, self.n_q :]):
                raise ModelError(f"row {row.name}: a flexion term involves prescribed coordinates")
        if self._poly and len(terms) != len(self._poly[0][1]):
            raise ModelError(f"row {row.name}: polynomial degree {len(terms)}, expected {len(self._poly[0][1])}")
        self._poly.append((len(self._rows) - 1, terms))

    def set_angle(self, a: NDArray[np.float64], b: NDArray[np.float64], scale: float) -> None:
        """The angle of the polynomial rows: ``θ = scale·atan2(½zᵀaz, ½zᵀbz)``."""
        self._angle = (np.array(a, dtype=float), np.array(b, dtype=float), float(scale))

    def _sub(self, name: str, forms: Sequence[NDArray[np.float64]]) -> QuadraticConstraints:
        rows = tuple(
            ConstraintRow(f"{name}.{i}", "knee", "flexion_term", (), "internal", "-") for i in range(len(forms))
        )
        m = np.stack(forms) if forms else np.zeros((0, self.n_z, self.n_z))
        return QuadraticConstraints(rows, 0.5 * (m + np.swapaxes(m, 1, 2)), self.n_q, self.n_p)

    def build(self) -> QuadraticConstraints:
        """The :class:`QuadraticConstraints` of all rows added so far."""
        forms = np.stack(self._forms) if self._forms else np.zeros((0, self.n_z, self.n_z))
        flexion = None
        if self._poly:
            if self._angle is None:
                raise ModelError("polynomial constraint rows without an angle (set_angle)")
            a, b, scale = self._angle
            flexion = FlexionTerms(
                np.array([r for r, _ in self._poly], dtype=np.intp),
                self._sub("angle", [a, b]),
                self._sub("term", [f for _, fs in self._poly for f in fs]),
                len(self._poly[0][1]),
                scale,
            )
        return QuadraticConstraints(
            tuple(self._rows), 0.5 * (forms + np.swapaxes(forms, 1, 2)), self.n_q, self.n_p, flexion
        )


def row_names_of_kind(rows: Sequence[ConstraintRow], kind: str) -> tuple[str, ...]:
    """Names of the rows of a given ``kind``."""
    return tuple(r.name for r in rows if r.kind == kind)
