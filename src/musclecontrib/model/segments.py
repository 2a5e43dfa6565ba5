"""Segments in natural coordinates (METHOD.md §2).

A segment *i* is described by 12 natural coordinates ``Q_i = [u; rP; rD; w]`` in the lab
frame: two points (proximal ``rP`` and distal ``rD`` endpoints, m) and two unit vectors
(``u``, roughly anterior, and ``w``, lateral on the right side). ``v = rP − rD``.
The shape is carried by four constants, :class:`SegmentGeometry`: ``L = |v|``,
``α = ∠(v, w)``, ``β = ∠(w, u)``, ``γ = ∠(u, v)``.

The segment coordinate system (SCS: X anterior, Y proximal, Z lateral) is related to the
non-orthogonal basis ``(u, v, w)`` by ``[u v w] = [X Y Z]·B`` (``B`` upper triangular,
:attr:`SegmentGeometry.B`). A point with SCS coordinates ``s`` relative to ``rP`` has the
*n-coordinates* ``n = B⁻¹ s`` and its position is ``r = rP + n1 u + n2 v + n3 w =
N(n)·Q_i`` with the 3×12 interpolation matrix
``N(n) = [n1·E3, (1 + n2)·E3, −n2·E3, n3·E3]``. A direction fixed in the segment uses
``N_dir(n) = [n1·E3, n2·E3, −n2·E3, n3·E3]``.

Array conventions: a single segment's natural coordinates are ``(12,)`` or
``(n_frames, 12)``; positions are in metres; angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError

#: The dynamic segments, in the order of their blocks in the 48-vector Q.
DYNAMIC_SEGMENTS: tuple[str, ...] = ("foot", "shank", "patella", "thigh")

#: All segments of the model (the pelvis is prescribed, not part of Q).
ALL_SEGMENTS: tuple[str, ...] = (*DYNAMIC_SEGMENTS, "pelvis")

#: Offsets of u, rP, rD, w inside a segment's 12 natural coordinates.
U, RP, RD, W = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)

#: Names of the six rigid-body constraints, in the order of :func:`rigid_body_phi`.
RIGID_ROW_SUFFIXES: tuple[str, ...] = ("uu", "uv", "uw", "vv", "vw", "ww")

Origin = Literal["proximal", "distal"]


def segment_slice(name: str) -> slice:
    """The slice of segment ``name``'s 12 coordinates in the 48-vector Q.

    Parameters
    ----------
    name
        One of :data:`DYNAMIC_SEGMENTS`.

    Returns
    -------
    slice
        E.g. ``slice(36, 48)`` for the thigh.
    """
    try:
        k = DYNAMIC_SEGMENTS.index(name)
    except ValueError:
        raise ModelError(f"unknown dynamic segment {name!r}; expected one of {', '.join(DYNAMIC_SEGMENTS)}") from None
    return slice(12 * k, 12 * k + 12)


def _angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle between the rows of ``a`` and ``b`` (radians, ``(n,)``)."""
    cosine = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    angle: NDArray[np.float64] = np.arccos(np.clip(cosine, -1.0, 1.0))
    return angle


@dataclass(frozen=True)
class SegmentGeometry:
    """The four constant shape parameters of a segment in natural coordinates.

    Attributes
    ----------
    name
        Segment name (``"foot"``, ``"shank"``, ``"patella"``, ``"thigh"``, ``"pelvis"``).
    length_m
        ``L = |rP − rD|``, m.
    alpha_rad
        ``α = ∠(v, w)``, rad.
    beta_rad
        ``β = ∠(w, u)``, rad.
    gamma_rad
        ``γ = ∠(u, v)``, rad.
    """

    name: str
    length_m: float
    alpha_rad: float
    beta_rad: float
    gamma_rad: float

    def __post_init__(self) -> None:
        values = (self.length_m, self.alpha_rad, self.beta_rad, self.gamma_rad)
        if not all(np.isfinite(values)):
            raise ModelError(f"segment {self.name}: non-finite geometry {values!r}")
        if self.length_m <= 0:
            raise ModelError(f"segment {self.name}: length must be positive, got {self.length_m!r} m")
        for label, angle in (("alpha", self.alpha_rad), ("beta", self.beta_rad), ("gamma", self.gamma_rad)):
            if not 0.0 < angle < np.pi:
                raise ModelError(f"segment {self.name}: {label} must lie in (0, pi) rad, got {angle!r}")
        b33_sq = self._b33_squared()
        if b33_sq <= 1e-12:
            raise ModelError(
                f"segment {self.name}: u, v, w are coplanar for alpha, beta, gamma = "
                f"{self.alpha_rad:.4f}, {self.beta_rad:.4f}, {self.gamma_rad:.4f} rad"
            )

    def _b33_squared(self) -> float:
        ca, cb, cg, sg = (np.cos(self.alpha_rad), np.cos(self.beta_rad), np.cos(self.gamma_rad), np.sin(self.gamma_rad))
        b23 = (ca - cb * cg) / sg
        return float(1.0 - cb**2 - b23**2)

    @classmethod
    def orthonormal(cls, name: str, length_m: float) -> SegmentGeometry:
        """A segment with α = β = γ = 90° (u, v, w orthogonal), e.g. the patella (L = 0.021 m)."""
        right = float(np.pi / 2)
        return cls(name, float(length_m), right, right, right)

    @classmethod
    def from_q(cls, q: ArrayLike, *, name: str) -> SegmentGeometry:
        """The geometry as the mean over frames of a segment's natural coordinates.

        Parameters
        ----------
        q
            ``(n_frames, 12)`` or ``(12,)`` natural coordinates ``[u; rP; rD; w]``, m.
            Frames with a NaN are ignored.
        name
            Segment name.

        Returns
        -------
        SegmentGeometry
            ``L`` = mean ``|v|``; ``α, β, γ`` = mean angles (rad).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.shape[-1] != 12:
            raise ModelError(f"segment {name}: natural coordinates must have 12 columns, got {q.shape}")
        good = np.all(np.isfinite(q), axis=1)
        if not good.any():
            raise ModelError(f"segment {name}: no frame with finite natural coordinates")
        q = q[good]
        u, v, w = q[:, U], q[:, RP] - q[:, RD], q[:, W]
        return cls(
            name,
            float(np.mean(np.linalg.norm(v, axis=1))),
            float(np.mean(_angle(v, w))),
            float(np.mean(_angle(w, u))),
            float(np.mean(_angle(u, v))),
        )

    @property
    def B(self) -> NDArray[np.float64]:
        """The 3×3 matrix with ``[u v w] = [X Y Z]·B`` (METHOD.md §2)."""
        L = self.length_m
        ca, cb, cg, sg = (np.cos(self.alpha_rad), np.cos(self.beta_rad), np.cos(self.gamma_rad), np.sin(self.gamma_rad))
        b23 = (ca - cb * cg) / sg
        return np.array([[1.0, L * cg, cb], [0.0, L * sg, b23], [0.0, 0.0, np.sqrt(self._b33_squared())]])

    @property
    def B_inv(self) -> NDArray[np.float64]:
        """``B⁻¹``: SCS coordinates → n-coordinates in ``(u, v, w)``."""
        return np.asarray(np.linalg.inv(self.B), dtype=float)  # the stubs type inv's result as floating[Any]

    def n_from_scs(self, s: ArrayLike, origin: Origin = "proximal") -> NDArray[np.float64]:
        """See :func:`n_from_scs`."""
        return n_from_scs(self, s, origin)


def n_from_scs(geometry: SegmentGeometry, s: ArrayLike, origin: Origin = "proximal") -> NDArray[np.float64]:
    """n-coordinates of points given in a segment's SCS.

    Parameters
    ----------
    geometry
        The segment.
    s
        ``(3,)`` or ``(k, 3)`` SCS coordinates, m, relative to ``rP`` (``origin="proximal"``)
        or to ``rD`` (``origin="distal"``).
    origin
        The endpoint that ``s`` is measured from.

    Returns
    -------
    ndarray
        Same shape as ``s``: ``n = B⁻¹ s`` (from rP); from rD, ``n = B⁻¹ s + (0, −1, 0)``.
    """
    s = np.asarray(s, dtype=float)
    n = s @ geometry.B_inv.T
    if origin == "distal":
        n = n + np.array([0.0, -1.0, 0.0])
    elif origin != "proximal":
        raise ModelError(f"origin must be 'proximal' or 'distal', got {origin!r}")
    return n


def direction_n_from_scs(geometry: SegmentGeometry, d: ArrayLike) -> NDArray[np.float64]:
    """n-coordinates ``B⁻¹ d`` of a direction ``d`` (``(3,)`` or ``(k, 3)``) given in the SCS."""
    return np.asarray(d, dtype=float) @ geometry.B_inv.T


def interpolation_matrix(n: ArrayLike) -> NDArray[np.float64]:
    """``N(n) = [n1·E3, (1 + n2)·E3, −n2·E3, n3·E3]`` (3×12), so that ``r = N(n)·Q_i``."""
    n = np.asarray(n, dtype=float)
    if n.shape != (3,):
        raise ModelError(f"n-coordinates must have shape (3,), got {n.shape}")
    matrix: NDArray[np.float64] = interpolation_matrices(n[None])[0]
    return matrix


def direction_matrix(n: ArrayLike) -> NDArray[np.float64]:
    """``N_dir(n) = [n1·E3, n2·E3, −n2·E3, n3·E3]`` (3×12): a segment-fixed direction."""
    n = np.asarray(n, dtype=float)
    if n.shape != (3,):
        raise ModelError(f"n-coordinates must have shape (3,), got {n.shape}")
    matrix: NDArray[np.float64] = direction_matrices(n[None])[0]
    return matrix


def _coefficient_matrices(c: NDArray[np.float64]) -> NDArray[np.float64]:
    """(k, 4) coefficients of u, rP, rD, w → (k, 3, 12) matrices ``[c1 E3, c2 E3, c3 E3, c4 E3]``."""
    matrices: NDArray[np.float64] = np.einsum("ka,ij->kiaj", c, np.eye(3)).reshape(len(c), 3, 12)
    return matrices


def interpolation_matrices(n: ArrayLike) -> NDArray[np.float64]:
    """Vectorised :func:`interpolation_matrix`: ``(k, 3)`` n-coordinates → ``(k, 3, 12)``."""
    n = np.asarray(n, dtype=float).reshape(-1, 3)
    c = np.column_stack([n[:, 0], 1.0 + n[:, 1], -n[:, 1], n[:, 2]])
    return _coefficient_matrices(c)


def direction_matrices(n: ArrayLike) -> NDArray[np.float64]:
    """Vectorised :func:`direction_matrix`: ``(k, 3)`` → ``(k, 3, 12)``."""
    n = np.asarray(n, dtype=float).reshape(-1, 3)
    c = np.column_stack([n[:, 0], n[:, 1], -n[:, 1], n[:, 2]])
    return _coefficient_matrices(c)


def point_positions(q: ArrayLike, n: ArrayLike) -> NDArray[np.float64]:
    """Lab positions of segment-fixed points.

    Parameters
    ----------
    q
        ``(n_frames, 12)`` natural coordinates.
    n
        ``(k, 3)`` n-coordinates (or ``(3,)``).

    Returns
    -------
    ndarray
        ``(n_frames, k, 3)`` positions, m (``(n_frames, 3)`` for a single ``(3,)`` point).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n_arr = np.asarray(n, dtype=float)
    single = n_arr.ndim == 1
    n2 = n_arr.reshape(-1, 3)
    u, rp, rd, w = q[:, U], q[:, RP], q[:, RD], q[:, W]
    v = rp - rd
    r = (
        rp[:, None, :]
        + n2[None, :, 0:1] * u[:, None, :]
        + n2[None, :, 1:2] * v[:, None, :]
        + n2[None, :, 2:3] * w[:, None, :]
    )
    positions: NDArray[np.float64] = r[:, 0, :] if single else r
    return positions


def n_from_positions(q: ArrayLike, r: ArrayLike) -> NDArray[np.float64]:
    """Per-frame n-coordinates of points: solve ``r − rP = n1 u + n2 v + n3 w``.

    Parameters
    ----------
    q
        ``(n_frames, 12)`` natural coordinates of the segment.
    r
        ``(n_frames, 3)`` or ``(n_frames, k, 3)`` lab positions, m (NaN allowed).

    Returns
    -------
    ndarray
        Same shape as ``r``; NaN where ``r`` or ``q`` is NaN or the basis is degenerate.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    r = np.asarray(r, dtype=float)
    single = r.ndim == 2
    r3 = r[:, None, :] if single else r
    if r3.shape[0] != q.shape[0]:
        raise ModelError(f"positions have {r3.shape[0]} frames, natural coordinates {q.shape[0]}")
    basis = np.stack([q[:, U], q[:, RP] - q[:, RD], q[:, W]], axis=-1)  # (n, 3, 3) columns u v w
    rhs = r3 - q[:, None, RP]  # (n, k, 3)
    ok = np.all(np.isfinite(basis.reshape(len(q), -1)), axis=1)
    ok &= np.abs(np.linalg.det(np.where(np.isfinite(basis), basis, 0.0))) > 1e-12
    out = np.full(r3.shape, np.nan)
    if ok.any():
        sol = np.linalg.solve(basis[ok], np.swapaxes(np.nan_to_num(rhs[ok]), 1, 2))
        out[ok] = np.swapaxes(sol, 1, 2)
    out[~np.isfinite(rhs)] = np.nan
    return out[:, 0, :] if single else out


def mean_n_from_positions(q: ArrayLike, r: ArrayLike, *, label: str = "point") -> NDArray[np.float64]:
    """Trial-mean n-coordinates (METHOD.md §2: markers), ignoring NaN frames.

    Parameters
    ----------
    q
        ``(n_frames, 12)`` natural coordinates.
    r
        ``(n_frames, 3)`` positions of one point, m.
    label
        Name used in the error message.

    Returns
    -------
    ndarray
        ``(3,)`` n-coordinates.
    """
    n = n_from_positions(q, r)
    good = np.all(np.isfinite(n), axis=1)
    if not good.any():
        raise ModelError(f"{label}: no frame where both the point and its segment are defined")
    mean: NDArray[np.float64] = n[good].mean(axis=0)
    return mean


def scs_axes(q: ArrayLike, geometry: SegmentGeometry) -> NDArray[np.float64]:
    """Rotation from the SCS to the lab: ``[X Y Z] = [u v w]·B⁻¹``.

    Parameters
    ----------
    q
        ``(n_frames, 12)`` natural coordinates.
    geometry
        The segment's constant parameters.

    Returns
    -------
    ndarray
        ``(n_frames, 3, 3)``; columns are the lab components of X, Y, Z (orthonormal
        when ``q`` satisfies the rigid-body constraints of ``geometry``).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    basis = np.stack([q[:, U], q[:, RP] - q[:, RD], q[:, W]], axis=-1)
    return basis @ geometry.B_inv


def q_from_frame(origin_p: ArrayLike, axes: ArrayLike, geometry: SegmentGeometry) -> NDArray[np.float64]:
    """Natural coordinates of a segment placed with a given proximal endpoint and SCS.

    Parameters
    ----------
    origin_p
        ``(n_frames, 3)`` lab position of ``rP``, m.
    axes
        ``(n_frames, 3, 3)`` rotations SCS → lab (columns X, Y, Z, orthonormal).
    geometry
        The segment's constant parameters.

    Returns
    -------
    ndarray
        ``(n_frames, 12)`` ``[u; rP; rD; w]`` with ``[u v w] = [X Y Z]·B``; satisfies the
        rigid-body constraints exactly.
    """
    rp = np.atleast_2d(np.asarray(origin_p, dtype=float))
    rot = np.asarray(axes, dtype=float)
    if rot.ndim == 2:
        rot = rot[None]
    uvw = rot @ geometry.B
    u, v, w = uvw[..., 0], uvw[..., 1], uvw[..., 2]
    return np.concatenate([u, rp, rp - v, w], axis=1)


def rigid_body_phi(q: ArrayLike, geometry: SegmentGeometry) -> NDArray[np.float64]:
    """Rigid-body constraints ``φr`` (METHOD.md §2), ``(n_frames, 6)``.

    ``[u·u − 1, u·v − L cosγ, u·w − cosβ, v·v − L², v·w − L cosα, w·w − 1]`` (unscaled).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    u, v, w = q[:, U], q[:, RP] - q[:, RD], q[:, W]
    g = geometry
    L = g.length_m

    def dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        products: NDArray[np.float64] = np.sum(a * b, axis=1)
        return products

    return np.column_stack(
        [
            dot(u, u) - 1.0,
            dot(u, v) - L * np.cos(g.gamma_rad),
            dot(u, w) - np.cos(g.beta_rad),
            dot(v, v) - L**2,
            dot(v, w) - L * np.cos(g.alpha_rad),
            dot(w, w) - 1.0,
        ]
    )


def rigid_body_jacobian(q: ArrayLike) -> NDArray[np.float64]:
    """Jacobian of :func:`rigid_body_phi` with respect to ``[u, rP, rD, w]``: ``(n_frames, 6, 12)``.

    Rows: ``[2uᵀ,0,0,0]; [vᵀ,uᵀ,−uᵀ,0]; [wᵀ,0,0,uᵀ]; [0,2vᵀ,−2vᵀ,0]; [0,wᵀ,−wᵀ,vᵀ];
    [0,0,0,2wᵀ]``.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = len(q)
    u, v, w = q[:, U], q[:, RP] - q[:, RD], q[:, W]
    jac = np.zeros((n, 6, 12))
    jac[:, 0, U] = 2 * u
    jac[:, 1, U], jac[:, 1, RP], jac[:, 1, RD] = v, u, -u
    jac[:, 2, U], jac[:, 2, W] = w, u
    jac[:, 3, RP], jac[:, 3, RD] = 2 * v, -2 * v
    jac[:, 4, RP], jac[:, 4, RD], jac[:, 4, W] = w, -w, v
    jac[:, 5, W] = 2 * w
    return jac
