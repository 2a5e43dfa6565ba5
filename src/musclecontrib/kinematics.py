"""Multibody kinematics optimisation (MKO, METHOD.md §4) and generalised velocities.

Per frame, :func:`solve_kinematics` solves

    min_Q ½ Σ_M w_M ‖r_M − N_M·Q‖²   subject to   φ(Q, t) = 0

(markers of the dynamic segments; pelvis markers, if the model has them, are predicted
from the prescribed pelvis and only reported) by Newton's method on the KKT system

    [[N_MᵀWN_M + Σ_k λ_k H_k, Kᵀ], [K, 0]]·[ΔQ; Δλ] = −F,
    F = [N_MᵀW(N_M·Q − r_M) + Kᵀλ; φ],

until ‖F‖₂ < ``tol``. Because every constraint is quadratic (``H_k`` constant,
:mod:`musclecontrib.model.constraints`), the KKT matrix is exact. All frames are solved
together, by the null-space method on the QR factorisation of ``Kᵀ``
(:mod:`musclecontrib.kinematic_nullspace`, which computes it segment by segment; the full
``(48 + m)²`` LU solve where ``K`` or the reduced Hessian is nearly singular); a frame
stops iterating when it has converged, and the line search's accepted evaluation of ``F``
and ``K`` is the next iteration's. A missing marker (NaN) has weight 0 in its frame.
Safeguards: where the reduced Hessian (on the null space of ``K``) is not positive
definite, the Gauss–Newton Hessian ``N_MᵀWN_M`` replaces the exact one and a full step is
taken (so the iteration heads for a minimum rather than a saddle point); every step is
capped at 0.05 per coordinate (m or unit-vector component); otherwise a
backtracking line search on the merit ``‖F‖²`` (Armijo, step halved up to 30 times; the
Newton step is a descent direction of this merit). A frame that
does not reach ``tol`` within ``max_iter`` iterations, or whose KKT matrix is singular
(e.g. too few markers), or whose solution is not a strict minimum (reduced Hessian on
the constraint null space not positive definite: a saddle point, or a degree of freedom
that no marker determines), is reported in :attr:`KinematicsResult.converged`. Start:
``q0`` is first brought onto ``φ = 0`` by :func:`assemble` and the multipliers are
initialised by least squares.

:func:`derivatives` (from :mod:`musclecontrib.kinematic_derivatives`) gives ``Q̇`` and
``Q̈`` by central differences and a zero-lag Butterworth low-pass, optionally projected
on the velocity and acceleration constraints.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ConvergenceError, MissingMarkerError, ModelError
from musclecontrib.kinematic_derivatives import derivatives
from musclecontrib.kinematic_derivatives import solve_batch as _solve_batch
from musclecontrib.kinematic_nullspace import extreme_eigenvalues, factor, newton_step, reduced, row_blocks
from musclecontrib.model.joints import N_P, N_Q, LowerLimbModel
from musclecontrib.model.poses import initial_patella_q, reference_q
from musclecontrib.model.segments import DYNAMIC_SEGMENTS, segment_slice

#: Relative threshold on the reduced Hessian's smallest eigenvalue (see KinematicsResult).
_CURVATURE_RTOL: float = 1e-9
#: Largest change of any natural coordinate in one MKO iteration (m, or unit-vector
#: components).
_MAX_STEP: float = 0.05


# --------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class KinematicsResult:
    """Result of :func:`solve_kinematics`.

    Attributes
    ----------
    q
        ``(n_frames, 48)`` natural coordinates ``[foot, shank, patella, thigh]``, m.
        For a frame that did not converge this is the last iterate (the input itself when
        ``q0`` or ``pelvis_q`` was not finite there): check :attr:`converged`.
    converged
        ``(n_frames,)`` True where ``‖F‖ < tol``.
    iterations
        ``(n_frames,)`` Newton iterations done.
    constraint_residual
        ``(n_frames,)`` ``max_k |φ_k|`` at ``q`` (m or dimensionless per row).
    marker_residual_m
        ``(n_frames, n_markers)`` distance between measured and model markers, m (NaN
        where the marker is missing).
    kkt_norm
        ``(n_frames,)`` ``‖F‖₂`` at ``q``.
    marker_labels
        Labels of the columns of :attr:`marker_residual_m`.
    multipliers
        ``(n_frames, m)`` the MKO Lagrange multipliers (of the fit, not forces).
    min_curvature
        ``(n_frames,)`` smallest eigenvalue of the reduced Hessian at ``q`` (m²/unit²;
        NaN where not evaluated). A frame whose KKT point is not a strict minimum
        (``≤ 1e-9 ×`` the largest eigenvalue: a saddle, or a degree of freedom without
        markers) is not converged.
    """

    q: NDArray[np.float64]
    converged: NDArray[np.bool_]
    iterations: NDArray[np.int_]
    constraint_residual: NDArray[np.float64]
    marker_residual_m: NDArray[np.float64]
    kkt_norm: NDArray[np.float64]
    marker_labels: tuple[str, ...]
    multipliers: NDArray[np.float64]
    min_curvature: NDArray[np.float64]

    @property
    def failed_frames(self) -> NDArray[np.intp]:
        """0-based indices of the frames that did not converge."""
        return np.flatnonzero(~self.converged)

    @property
    def marker_rms_m(self) -> NDArray[np.float64]:
        """``(n_frames,)`` RMS of the marker residuals over the present markers, m."""
        r = self.marker_residual_m
        present = np.isfinite(r)
        count = present.sum(axis=1)
        total = np.where(present, r, 0.0) ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(count > 0, np.sqrt(total.sum(axis=1) / np.maximum(count, 1)), np.nan)

    def require_converged(self, source: str = "") -> None:
        """Raise :class:`ConvergenceError` naming the frames that did not converge."""
        bad = self.failed_frames
        if bad.size:
            where = f"{source}: " if source else ""
            shown = ", ".join(str(i) for i in bad[:20]) + (" ..." if bad.size > 20 else "")
            raise ConvergenceError(
                f"{where}kinematics optimisation did not converge on {bad.size} of "
                f"{len(self.converged)} frames (0-based: {shown}); check the markers there"
            )


# ------------------------------------------------------------------ marker handling
def _marker_array(
    model: LowerLimbModel, markers_m: Mapping[str, ArrayLike] | ArrayLike, n_frames: int
) -> NDArray[np.float64]:
    """Measured markers as ``(n_frames, n_markers, 3)`` in model order."""
    labels = model.marker_labels
    if isinstance(markers_m, Mapping):
        missing = [lab for lab in labels if lab not in markers_m]
        if missing:
            raise MissingMarkerError(f"kinematics: markers {', '.join(missing)} of the model are absent from the trial")
        arr = np.stack([np.asarray(markers_m[lab], dtype=float) for lab in labels], axis=1)
    else:
        arr = np.asarray(markers_m, dtype=float)
    if arr.shape != (n_frames, len(labels), 3):
        raise ModelError(
            f"kinematics: markers must have shape ({n_frames}, {len(labels)}, 3) "
            f"in the model's order {labels}, got {arr.shape}"
        )
    return arr


def initial_q(model: LowerLimbModel, foot_q: ArrayLike, shank_q: ArrayLike, thigh_q: ArrayLike) -> NDArray[np.float64]:
    """The 48-vector start of MKO from marker-built segments, patella placed by
    :func:`initial_patella_q`: ``(n_frames, 48)``."""
    foot, shank, thigh = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (foot_q, shank_q, thigh_q))
    patella = initial_patella_q(model, thigh, shank)
    return np.concatenate([foot, shank, patella, thigh], axis=1)


def project_to_constraints(
    model: LowerLimbModel,
    q: ArrayLike,
    pelvis_q: ArrayLike,
    *,
    tol: float = 1e-12,
    max_iter: int = 50,
    rows: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Nearby assembled configuration: Gauss–Newton ``ΔQ = −Kᵀ(KKᵀ)⁻¹φ`` (minimal-norm
    steps, backtracking on ``‖φ‖²``) until ``max|φ| < tol``.

    Parameters
    ----------
    model
        The lower-limb model.
    q
        ``(n_frames, 48)`` starting configuration.
    pelvis_q
        ``(n_frames, 12)`` prescribed pelvis.
    tol
        Tolerance on ``max_k |φ_k|``.
    max_iter
        Iteration bound.
    rows
        Indices of the rows to satisfy (default: all).

    Returns
    -------
    q, converged
        ``(n_frames, 48)`` and ``(n_frames,)`` bool.
    """
    subset = np.arange(model.n_rows) if rows is None else np.asarray(rows, dtype=np.intp)
    q = np.array(np.atleast_2d(q), dtype=float)
    p = np.broadcast_to(np.atleast_2d(np.asarray(pelvis_q, dtype=float)), (len(q), N_P))
    active = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(p), axis=1)
    done = np.zeros(len(q), dtype=bool)
    cons = model.constraints
    # φ and K at each frame's current q where ``fresh`` (the line search's accepted
    # evaluation is the next iteration's)
    phi_now = np.zeros((len(q), subset.size))
    k_now = np.zeros((len(q), subset.size, N_Q))
    fresh = np.zeros(len(q), dtype=bool)
    for _ in range(max_iter + 1):
        idx = np.flatnonzero(active & ~done)
        if idx.size == 0:
            break
        stale = idx[~fresh[idx]]
        if stale.size:
            phi, k = cons.phi_and_jacobian(q[stale], p[stale])
            phi_now[stale], k_now[stale], fresh[stale] = phi[:, subset], k[:, subset], True
        phi, k = phi_now[idx], k_now[idx]
        small = np.max(np.abs(phi), axis=1) < tol
        done[idx[small]] = True
        idx, phi, k = idx[~small], phi[~small], k[~small]
        if idx.size == 0:
            break
        y, ok = _solve_batch(k @ np.swapaxes(k, 1, 2), phi)
        step = -np.einsum("nki,nk->ni", k, np.where(ok[:, None], y, 0.0))
        active[idx[~ok]] = False
        idx, step, phi = idx[ok], step[ok], phi[ok]
        # backtracking on ||φ||² (the Gauss-Newton step is a descent direction)
        merit = np.sum(phi**2, axis=1)
        alpha = np.ones(idx.size)
        pending = np.ones(idx.size, dtype=bool)
        for trial in range(31):
            sel = np.flatnonzero(pending)
            if sel.size == 0:
                break
            qt = q[idx[sel]] + alpha[sel, None] * step[sel]
            phi_t, k_t = cons.phi_and_jacobian(qt, p[idx[sel]])
            phi_t = phi_t[:, subset]
            mt = np.sum(phi_t**2, axis=1)
            accept = (mt <= (1.0 - 1e-4 * alpha[sel]) * merit[sel]) | (trial == 30)
            acc = idx[sel[accept]]
            q[acc], phi_now[acc], k_now[acc] = qt[accept], phi_t[accept], k_t[accept][:, subset]
            pending[sel[accept]] = False
            alpha[sel[~accept]] *= 0.5
    return q, done


_PATELLA_ROWS = ("patella.", "patellofemoral.", "patellar_tendon")


def assemble(model: LowerLimbModel, q0: ArrayLike, pelvis_q: ArrayLike) -> NDArray[np.float64]:
    """A start on (or near) the constraint manifold from a marker-built configuration.

    1. Project foot, shank and thigh on the rows that do not involve the patella (the
       patella is untouched); 2. place the patella from the assembled femur and tibia
       (:func:`initial_patella_q`); 3. project on all rows. The patella's placement is
    very sensitive to the femur–tibia relative position, hence this order. Frames where
    a projection does not converge keep the best iterate (MKO continues from there).

    Parameters
    ----------
    model
        The lower-limb model.
    q0
        ``(n_frames, 48)`` configuration (the patella block may be anything finite).
    pelvis_q
        ``(n_frames, 12)`` prescribed pelvis.

    Returns
    -------
    ndarray
        ``(n_frames, 48)``.
    """
    q = np.array(np.atleast_2d(q0), dtype=float)
    p = np.atleast_2d(np.asarray(pelvis_q, dtype=float))
    rows = np.array([i for i, name in enumerate(model.row_names) if not name.startswith(_PATELLA_ROWS)])
    q, _ = project_to_constraints(model, q, p, tol=1e-10, max_iter=30, rows=rows)
    fallback = ~np.all(np.isfinite(q), axis=1)
    q[fallback] = np.array(np.atleast_2d(q0), dtype=float)[fallback]
    q[:, segment_slice("patella")] = initial_patella_q(
        model, q[:, segment_slice("thigh")], q[:, segment_slice("shank")]
    )
    q1, _ = project_to_constraints(model, q, p, tol=1e-10, max_iter=30)
    good = np.all(np.isfinite(q1), axis=1)
    q[good] = q1[good]
    return q


def solve_kinematics(
    model: LowerLimbModel,
    markers_m: Mapping[str, ArrayLike] | ArrayLike,
    pelvis_q: ArrayLike,
    q0: ArrayLike,
    *,
    tol: float = 1e-10,
    max_iter: int = 50,
    lam0: ArrayLike | None = None,
) -> KinematicsResult:
    """Multibody kinematics optimisation, all frames at once (see the module docstring).

    Parameters
    ----------
    model
        The lower-limb model (its markers define the objective).
    markers_m
        Measured marker positions, m: ``{label: (n_frames, 3)}`` (every model marker
        required; NaN samples allowed) or an array ``(n_frames, n_markers, 3)`` in the
        order of ``model.marker_labels``.
    pelvis_q
        ``(n_frames, 12)`` prescribed pelvis natural coordinates.
    q0
        ``(n_frames, 48)`` starting configuration (e.g. :func:`initial_q`).
    tol
        Convergence threshold on ``‖F‖₂``.
    max_iter
        Maximum Newton iterations per frame.
    lam0
        ``(n_frames, m)`` starting multipliers with ``q0`` as it is (a warm start from
        solved neighbouring frames, :func:`solve_kinematics_continuation`); None: ``q0``
        is assembled first and the multipliers fitted by least squares.

    Returns
    -------
    KinematicsResult
    """
    q = np.array(np.atleast_2d(q0), dtype=float)
    n = len(q)
    if q.shape[1] != N_Q:
        raise ModelError(f"kinematics: q0 must have shape (n_frames, {N_Q}), got {q.shape}")
    pelvis = np.array(np.atleast_2d(np.asarray(pelvis_q, dtype=float)))
    if pelvis.shape != (n, N_P):
        raise ModelError(f"kinematics: pelvis_q must have shape ({n}, {N_P}), got {pelvis.shape}")
    measured = _marker_array(model, markers_m, n)
    # Each frame is solved about its own origin, the pelvis's proximal point: the fit and
    # the constraints are invariant under a translation of every point, but an absolute
    # tolerance on the KKT residual is not reachable in coordinates far from the lab's
    # origin (a treadmill-length trial tiled along the walkway failed from 150 m on).
    origin = np.where(np.isfinite(pelvis[:, 3:6]), pelvis[:, 3:6], 0.0)
    points = _position_columns(N_Q)
    q[:, points] -= np.tile(origin, points.size // 3)
    pelvis[:, 3:9] -= np.tile(origin, 2)
    measured = measured - origin[:, None, :]
    lam_all = (
        None
        if lam0 is None
        else np.broadcast_to(np.atleast_2d(np.asarray(lam0, dtype=float)), (n, model.constraints.n_rows))
    )
    # Frame blocks: each frame's Newton iterations depend on that frame alone, so the
    # blocks give the one-piece result (to rounding: BLAS rounds the stacked constraint
    # products by block) while the Jacobians and Hessians (≈ 80 kB a frame) live one
    # block at a time.
    parts = [
        _solve_kinematics_block(
            model,
            measured[b : b + KINEMATICS_BLOCK_FRAMES],
            pelvis[b : b + KINEMATICS_BLOCK_FRAMES],
            q[b : b + KINEMATICS_BLOCK_FRAMES],
            tol=tol,
            max_iter=max_iter,
            lam0=None if lam_all is None else lam_all[b : b + KINEMATICS_BLOCK_FRAMES],
        )
        for b in range(0, n, KINEMATICS_BLOCK_FRAMES)
    ]
    result = parts[0]
    if len(parts) > 1:
        # the per-frame array fields only; typed Any as mypy checks a ** dict against every field
        stacked: dict[str, Any] = {
            name: np.concatenate([getattr(part, name) for part in parts], axis=0) for name in _RESULT_FIELDS
        }
        result = replace(result, **stacked)
    result.q[:, points] += np.tile(origin, points.size // 3)
    return result


def _rows(values: NDArray[np.float64], idx: NDArray[np.intp]) -> NDArray[np.float64]:
    """``values[idx]`` for sorted distinct ``idx``: ``values`` itself (no copy) when
    ``idx`` is every row."""
    return values if idx.size == len(values) else values[idx]


def _position_columns(size: int) -> NDArray[np.intp]:
    """Columns of the points ``rP``, ``rD`` in natural coordinates of ``size`` columns
    (12 per segment: ``u``, ``rP``, ``rD``, ``w``)."""
    return np.concatenate([np.arange(k + 3, k + 9) for k in range(0, size, 12)]).astype(np.intp)


#: Frames per block of :func:`solve_kinematics` (bounds its memory; results do not depend on it).
KINEMATICS_BLOCK_FRAMES = 1024


def _solve_kinematics_block(
    model: LowerLimbModel,
    measured: NDArray[np.float64],
    p: NDArray[np.float64],
    q0: NDArray[np.float64],
    *,
    tol: float,
    max_iter: int,
    lam0: ArrayLike | None,
) -> KinematicsResult:
    """:func:`solve_kinematics` on one block of frames, its arrays checked there:
    ``measured`` ``(n, k, 3)``, ``p`` ``(n, 12)``, ``q0`` ``(n, 48)``, about the frames'
    origins."""
    q = np.array(q0, dtype=float)
    n = len(q)
    cons = model.constraints
    m = cons.n_rows
    size = N_Q + m
    # the rows of one segment (rigid body; the hip's) factor by blocks (kinematic_nullspace)
    blocks = row_blocks(cons, [np.arange(N_Q)[segment_slice(name)] for name in DYNAMIC_SEGMENTS])

    a_all = model.marker_matrices  # (k, 3, n_z)
    a_q = a_all[:, :, :N_Q]
    tail = np.concatenate([p, np.ones((n, 1))], axis=1)
    fixed = np.einsum("kij,nj->nki", a_all[:, :, N_Q:], tail)  # pelvis / constant part
    weight = np.all(np.isfinite(measured), axis=2).astype(float)  # (n, k)
    target = np.where(weight[..., None] > 0, measured - fixed, 0.0)
    ata = np.einsum("kdi,kdj->kij", a_q, a_q).reshape(len(a_q), -1)
    # one row product per frame (a stacked matmul), not one (n × k) gemm, whose rows BLAS
    # rounds differently with the row count: the normal matrices of a frame do not depend
    # on the frames solved with it (solve_kinematics' blocks; the constraint products
    # still do, at rounding level)
    # (once per pattern of present markers: most frames share one)
    patterns, which = np.unique(weight, axis=0, return_inverse=True)
    ntn = (patterns[:, None, :] @ ata[None])[:, 0].reshape(-1, N_Q, N_Q)[which.reshape(-1)]
    nty = np.einsum("kdi,nkd->ni", a_q, weight[..., None] * target)

    lam = np.zeros((n, m))
    iterations = np.zeros(n, dtype=int)
    usable = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(p), axis=1)
    converged = np.zeros(n, dtype=bool)
    failed = ~usable

    def residual(
        idx: NDArray[np.intp], qq: NDArray[np.float64], ll: NDArray[np.float64], nt: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``F`` and ``K`` of the frames ``idx`` at ``qq``, ``ll`` (``nt``: their ``ntn``)."""
        phi, k = cons.phi_and_jacobian(qq, p[idx])
        nt = ntn[idx] if nt is None else nt
        out = np.empty((len(idx), size))
        # Kᵀλ contracted with the frames innermost: phi_and_jacobian's K is a view whose
        # frame axis is the fastest (the sparse product's layout), on which a stacked
        # matmul is 3× slower
        klam = np.einsum("kin,kn->in", k.transpose(1, 2, 0), ll.T).T
        out[:, :N_Q] = (nt @ qq[..., None])[..., 0] - nty[idx] + klam
        out[:, N_Q:] = phi
        return out, k

    # F and K at each frame's current (q, λ) where ``fresh``: the line search's accepted
    # evaluation is the next iteration's residual (the same numbers, not computed twice)
    f_now = np.zeros((n, size))
    k_now = np.zeros((n, m, N_Q))
    fresh = np.zeros(n, dtype=bool)

    # feasible start (see assemble), then least-squares multipliers; or the warm start
    idx = np.flatnonzero(usable)
    if lam0 is not None:
        lam = np.array(np.broadcast_to(np.atleast_2d(np.asarray(lam0, dtype=float)), (n, m)))
        usable &= np.all(np.isfinite(lam), axis=1)
        failed = ~usable
        lam[failed] = 0.0
    elif idx.size:
        q[idx] = assemble(model, q[idx], p[idx])
        _phi, k = cons.phi_and_jacobian(q[idx], p[idx])
        grad = np.einsum("nij,nj->ni", ntn[idx], q[idx]) - nty[idx]
        y, ok = _solve_batch(k @ np.swapaxes(k, 1, 2), -np.einsum("nki,ni->nk", k, grad))
        lam[idx[ok]] = y[ok]

    for _ in range(max_iter + 1):
        idx = np.flatnonzero(~converged & ~failed)
        if idx.size == 0:
            break
        stale = idx[~fresh[idx]]
        if stale.size:
            f_now[stale], k_now[stale] = residual(stale, q[stale], lam[stale])
            fresh[stale] = True
        f = _rows(f_now, idx)
        fnorm = np.linalg.norm(f, axis=1)
        ok_now = fnorm < tol
        converged[idx[ok_now]] = True
        keep = ~ok_now & (iterations[idx] < max_iter)
        if not keep.all():
            idx, f, fnorm = idx[keep], f[keep], fnorm[keep]
        if idx.size == 0:
            break
        k, nt = _rows(k_now, idx), _rows(ntn, idx)
        hess = nt + cons.hessian_sum(lam[idx], q[idx], p[idx])
        # away from a minimum (reduced Hessian not positive definite) use the Gauss-Newton
        # Hessian NᵀWN and a full step, which heads for a minimum rather than a saddle
        fac = factor(k, blocks)
        red = reduced(fac.z, hess)
        eig_min, eig_scale = extreme_eigenvalues(red)
        gauss_newton = eig_min <= _CURVATURE_RTOL * eig_scale
        if gauss_newton.any():
            hess[gauss_newton] = ntn[idx[gauss_newton]]
            red[gauss_newton] = reduced(fac.z[gauss_newton], hess[gauss_newton])
        step, ok = newton_step(fac, hess, red, f)
        if not ok.all():  # K or ZᵀHZ (nearly) singular: the full KKT system, LU
            full = np.flatnonzero(~ok)
            kkt = np.zeros((full.size, size, size))
            kkt[:, :N_Q, :N_Q] = hess[full]
            kkt[:, :N_Q, N_Q:] = np.swapaxes(k[full], 1, 2)
            kkt[:, N_Q:, :N_Q] = k[full]
            step[full], ok[full] = _solve_batch(kkt, -f[full])
        failed[idx[~ok]] = True
        if not ok.all():
            idx, step, f, fnorm, nt = idx[ok], step[ok], f[ok], fnorm[ok], nt[ok]
            gauss_newton = gauss_newton[ok]
        fresh[idx[gauss_newton]] = False
        iterations[idx] += 1
        # cap the step (trust region of _MAX_STEP in every coordinate)
        big = np.abs(step[:, :N_Q]).max(axis=1)
        step *= np.minimum(1.0, _MAX_STEP / np.maximum(big, 1e-300))[:, None]
        # backtracking line search on ||F||^2 (Newton frames); full Gauss-Newton steps
        alpha = np.ones(idx.size)
        q_new, lam_new = q[idx].copy(), lam[idx].copy()
        q_new[gauss_newton] += step[gauss_newton, :N_Q]
        lam_new[gauss_newton] += step[gauss_newton, N_Q:]
        pending = ~gauss_newton
        for _ls in range(31):
            sel = np.flatnonzero(pending)
            if sel.size == 0:
                break
            qt = q[idx[sel]] + alpha[sel, None] * step[sel, :N_Q]
            lt = lam[idx[sel]] + alpha[sel, None] * step[sel, N_Q:]
            ft, kt = residual(idx[sel], qt, lt, nt if sel.size == idx.size else nt[sel])
            accept = np.linalg.norm(ft, axis=1) ** 2 <= (1.0 - 2e-4 * alpha[sel]) * fnorm[sel] ** 2
            accept |= _ls == 30  # last resort: take the tiny step
            if not accept.all():
                qt, lt, ft, kt = qt[accept], lt[accept], ft[accept], kt[accept]
            acc = sel[accept]
            q_new[acc], lam_new[acc] = qt, lt
            f_now[idx[acc]], k_now[idx[acc]] = ft, kt
            pending[acc] = False
            alpha[sel[~accept]] *= 0.5
        q[idx], lam[idx] = q_new, lam_new
        bad = ~np.all(np.isfinite(q[idx]), axis=1)
        failed[idx[bad]] = True

    # final diagnostics
    z_ok = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(p), axis=1)
    constraint_residual = np.full(n, np.nan)
    kkt_norm = np.full(n, np.nan)
    if z_ok.any():
        stale = np.flatnonzero(z_ok & ~fresh)
        if stale.size:  # frames never iterated (a warm start without finite multipliers)
            f_now[stale], k_now[stale] = residual(stale, q[stale], lam[stale])
            fresh[stale] = True
        idx = np.flatnonzero(z_ok)
        kkt_norm[idx] = np.linalg.norm(f_now[idx], axis=1)
        constraint_residual[idx] = np.max(np.abs(f_now[idx, N_Q:]), axis=1)
    converged &= z_ok & (kkt_norm < tol)
    # second-order check: the reduced Hessian Zᵀ(NᵀWN + Σλ_k H_k)Z on the null space Z of
    # K must be positive definite (a strict minimum, every degree of freedom determined)
    min_curvature = np.full(n, np.nan)
    idx = np.flatnonzero(converged)
    if idx.size:
        hess = ntn[idx] + cons.hessian_sum(lam[idx], q[idx], p[idx])
        eig_min, eig_scale = extreme_eigenvalues(reduced(factor(k_now[idx], blocks, range_space=False).z, hess))
        min_curvature[idx] = eig_min
        converged[idx[eig_min <= _CURVATURE_RTOL * eig_scale]] = False
    model_markers = model.marker_positions(np.nan_to_num(q), p)
    marker_residual = np.linalg.norm(measured - model_markers, axis=2)
    marker_residual[~z_ok] = np.nan
    return KinematicsResult(
        q,
        converged,
        iterations,
        constraint_residual,
        marker_residual,
        kkt_norm,
        model.marker_labels,
        lam,
        min_curvature,
    )


_RESULT_FIELDS = (
    "q",
    "converged",
    "iterations",
    "constraint_residual",
    "marker_residual_m",
    "kkt_norm",
    "multipliers",
    "min_curvature",
)


def _merged(
    base: KinematicsResult,
    rows: NDArray[np.intp],
    other: KinematicsResult,
    other_rows: NDArray[np.intp] | slice = slice(None),
) -> KinematicsResult:
    """``base`` with its ``rows`` replaced by ``other``'s ``other_rows``."""
    merged: dict[str, Any] = {}  # per-frame array fields; Any as mypy checks a ** dict against every field
    for name in _RESULT_FIELDS:
        values = np.array(getattr(base, name), copy=True)
        values[rows] = np.asarray(getattr(other, name))[other_rows]
        merged[name] = values
    return replace(base, **merged)


def solve_kinematics_continuation(
    model: LowerLimbModel,
    markers_m: Mapping[str, ArrayLike] | ArrayLike,
    pelvis_q: ArrayLike,
    q0: ArrayLike,
    *,
    tol: float = 1e-10,
    max_iter: int = 50,
    stride: int = 16,
) -> KinematicsResult:
    """:func:`solve_kinematics` on every frame, most of them warm-started from solved
    neighbours (continuation along time, coarse to fine).

    Every ``stride``-th frame (and the last) is solved from ``q0`` as
    :func:`solve_kinematics` does (assembled marker-built start). Then, halving the
    stride down to 1, each frame half-way between two solved frames starts from the
    linear interpolation of their converged ``Q`` and multipliers, which is a few
    millimetres from its solution: Newton converges in about 3 iterations instead of
    about 8.5 from the marker-built start (gait2.mat tiled 5×: 1625 iterations instead
    of 4338 for 511 frames, 2.8× less CPU time; docs/performance.md).
    The solution is the same KKT point to the tolerance (a strict local minimum of the
    fit; tested against :func:`solve_kinematics`); a warm-started frame that does not
    converge is solved again from ``q0``. Frames whose ``q0`` is not finite, or without
    two converged neighbours, take ``q0`` as :func:`solve_kinematics` does; the
    ``iterations`` of a frame count the solve whose result it keeps.

    Parameters
    ----------
    model, markers_m, pelvis_q, q0, tol, max_iter
        As :func:`solve_kinematics`.
    stride
        Spacing of the frames solved from ``q0`` (a power of two; 1: all of them).
    """
    q0 = np.array(np.atleast_2d(q0), dtype=float)
    n = q0.shape[0]
    if stride < 1 or stride & (stride - 1):
        raise ModelError(f"kinematics: the continuation stride must be a power of two, got {stride}")
    measured = _marker_array(model, markers_m, n)
    pelvis = np.atleast_2d(np.asarray(pelvis_q, dtype=float))
    if n <= 2 or stride == 1:
        return solve_kinematics(model, measured, pelvis, q0, tol=tol, max_iter=max_iter)
    coarse = np.unique(np.concatenate([np.arange(0, n, stride), [n - 1]]))
    start_ok = np.all(np.isfinite(q0), axis=1)
    cold = np.zeros(n, dtype=bool)
    cold[coarse] = True
    cold |= ~start_ok
    first = np.flatnonzero(cold)
    solved = solve_kinematics(model, measured[first], pelvis[first], q0[first], tol=tol, max_iter=max_iter)
    # a full-size result, filled wave by wave
    m = model.constraints.n_rows
    empty = KinematicsResult(
        np.full((n, N_Q), np.nan),
        np.zeros(n, dtype=bool),
        np.zeros(n, dtype=int),
        np.full(n, np.nan),
        np.full((n, measured.shape[1]), np.nan),
        np.full(n, np.nan),
        model.marker_labels,
        np.full((n, m), np.nan),
        np.full(n, np.nan),
    )
    result = _merged(empty, first, solved)
    done = cold.copy()
    step = stride // 2
    while step >= 1:
        wave = np.flatnonzero(~done & (np.arange(n) % step == 0))
        if wave.size:
            conv = np.flatnonzero(result.converged)
            # the nearest converged frame on each side
            right = np.searchsorted(conv, wave)
            has = (right > 0) & (right < conv.size)
            warm, left_f, right_f = (
                wave[has],
                conv[np.maximum(right - 1, 0)][has],
                conv[np.minimum(right, conv.size - 1)][has],
            )
            if warm.size:
                w = ((warm - left_f) / (right_f - left_f))[:, None]
                q_start = (1.0 - w) * result.q[left_f] + w * result.q[right_f]
                lam_start = (1.0 - w) * result.multipliers[left_f] + w * result.multipliers[right_f]
                hot = solve_kinematics(
                    model, measured[warm], pelvis[warm], q_start, tol=tol, max_iter=max_iter, lam0=lam_start
                )
                result = _merged(result, warm, hot)
            retry = np.setdiff1d(wave, warm[result.converged[warm]] if warm.size else warm)
            if retry.size:  # no two converged neighbours, or the warm start failed: from q0
                again = solve_kinematics(model, measured[retry], pelvis[retry], q0[retry], tol=tol, max_iter=max_iter)
                keep = again.converged | ~result.converged[retry]
                result = _merged(result, retry[keep], again, np.flatnonzero(keep))
            done[wave] = True
        step //= 2
    return result


def solve_kinematics_with_restarts(
    model: LowerLimbModel,
    markers_m: Mapping[str, ArrayLike] | ArrayLike,
    pelvis_q: ArrayLike,
    q0: ArrayLike,
    *,
    tol: float = 1e-10,
    max_iter: int = 50,
    continuation: bool = False,
) -> KinematicsResult:
    """:func:`solve_kinematics` (:func:`solve_kinematics_continuation` with
    ``continuation=True``), then a second try for the frames that did not converge,
    started from the solution of the nearest frame that did (continuation along time).

    A marker-built start can sit in the basin of a saddle point of the fit in an odd
    frame (seen once in 387 on the Schreiber trial); its neighbour's solution is a
    start a few millimetres away. Frames that still fail stay reported as failed.
    """
    if continuation:
        first = solve_kinematics_continuation(model, markers_m, pelvis_q, q0, tol=tol, max_iter=max_iter)
    else:
        first = solve_kinematics(model, markers_m, pelvis_q, q0, tol=tol, max_iter=max_iter)
    failed = first.failed_frames
    good = np.flatnonzero(first.converged)
    if failed.size == 0 or good.size == 0:
        return first
    nearest = good[np.argmin(np.abs(good[None, :] - failed[:, None]), axis=1)]
    measured = _marker_array(model, markers_m, first.q.shape[0])
    pelvis = np.atleast_2d(np.asarray(pelvis_q, dtype=float))
    second = solve_kinematics(model, measured[failed], pelvis[failed], first.q[nearest], tol=tol, max_iter=max_iter)
    better = second.converged
    rows = failed[better]
    if rows.size == 0:
        return first
    merged = _merged(first, rows, second, np.flatnonzero(better))
    # the iterations of a frame count both tries (_merged gives a copy of the array)
    merged.iterations[rows] += np.asarray(first.iterations)[rows]
    return merged


__all__ = [
    "KinematicsResult",
    "assemble",
    "derivatives",
    "initial_patella_q",
    "initial_q",
    "project_to_constraints",
    "reference_q",
    "solve_kinematics",
    "solve_kinematics_continuation",
    "solve_kinematics_with_restarts",
]
