"""Generalised velocities and accelerations of the kinematics (METHOD.md §4), and the
batched linear solve the kinematics stage shares.

:func:`derivatives` gives ``Q̇`` and ``Q̈`` by central differences and a zero-lag
Butterworth low-pass (the authors: 5 Hz on ``Q̇`` and ``Q̈``), optionally projected on
the velocity and acceleration constraints. Re-exported by
:mod:`musclecontrib.kinematics`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.joints import N_P, LowerLimbModel
from musclecontrib.signals import lowpass


def solve_batch(a: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Batched ``a x = b``; singular systems get NaN and ``ok = False``."""
    try:
        # float64 already: asarray only restores the dtype the stubs widen to floating[Any]
        x = np.asarray(np.linalg.solve(a, b[..., None])[..., 0], dtype=float)
        ok: NDArray[np.bool_] = np.all(np.isfinite(x), axis=1)
        return x, ok
    except np.linalg.LinAlgError:
        x = np.full(b.shape, np.nan)
        ok = np.zeros(len(a), dtype=bool)
        for i in range(len(a)):  # rare path: isolate the singular frames
            try:
                x[i] = np.linalg.solve(a[i], b[i])
                ok[i] = bool(np.all(np.isfinite(x[i])))
            except np.linalg.LinAlgError:
                pass
        return x, ok


def _differentiate(
    x: NDArray[np.float64], rate_hz: float, cutoff_hz: float | None, order: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    dt = 1.0 / rate_hz
    xd = np.gradient(x, dt, axis=0)
    if cutoff_hz is not None:
        xd = lowpass(xd, rate_hz, cutoff_hz, order=order)
    xdd = np.gradient(xd, dt, axis=0)
    if cutoff_hz is not None:
        xdd = lowpass(xdd, rate_hz, cutoff_hz, order=order)
    return xd, xdd


def derivatives(
    q: ArrayLike,
    rate_hz: float,
    *,
    cutoff_hz: float | None = 5.0,
    filter_order: int = 4,
    project: bool = False,
    model: LowerLimbModel | None = None,
    pelvis_q: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Generalised velocities and accelerations.

    ``Q̇`` = central differences of ``Q`` (second-order one-sided at the ends), low-pass
    filtered; ``Q̈`` = central differences of the filtered ``Q̇``, low-pass filtered. The
    filter is :func:`musclecontrib.signals.lowpass`: a zero-lag Butterworth whose whole
    (forward + backward) order is ``filter_order`` and whose −3 dB point is at
    ``cutoff_hz`` (the project's one convention for "4th-order zero-lag").

    With ``project=True``, each frame's ``Q̇`` and ``Q̈`` receive the minimal-norm
    correction that satisfies the velocity and acceleration constraints
    ``K·Q̇ = −K_P·Ṗ`` and ``K·Q̈ = −K_P·P̈ − żᵀM_kż`` (``ż = [Q̇; Ṗ; 0]``); the pelvis
    terms vanish for a pelvis at rest (then ``K·Q̇ = 0``, ``K·Q̈ = −K̇·Q̇``). The pelvis
    velocity and acceleration are differentiated and filtered like ``Q``.

    Parameters
    ----------
    q
        ``(n_frames, 48)`` natural coordinates (converged MKO output), m. Frames that are
        not finite (markers missing at the trial's start or end) are skipped: each
        finite run of frames is differentiated and filtered on its own, and the others
        are NaN in the outputs.
    rate_hz
        Sampling rate, Hz.
    cutoff_hz
        Low-pass cut-off, Hz (None: no filtering).
    filter_order
        Order of the whole zero-lag filter (even).
    project
        Project onto the constraint manifold's tangent conditions (needs ``model`` and
        ``pelvis_q``).
    model
        The lower-limb model.
    pelvis_q
        ``(n_frames, 12)`` prescribed pelvis.

    Returns
    -------
    qdot, qddot
        ``(n_frames, 48)`` in m/s and m/s².
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if rate_hz <= 0:
        raise ModelError(f"derivatives: sampling rate must be positive, got {rate_hz}")
    finite = np.all(np.isfinite(q), axis=1)
    if not finite.any():
        raise ModelError("derivatives: natural coordinates are not finite at any frame")
    qd, qdd = _differentiate_runs(q, finite, rate_hz, cutoff_hz, filter_order)
    if not project:
        return qd, qdd
    if model is None or pelvis_q is None:
        raise ModelError("derivatives: project=True needs the model and pelvis_q")
    p = np.atleast_2d(np.asarray(pelvis_q, dtype=float))
    if p.shape != (len(q), N_P):
        raise ModelError(f"derivatives: pelvis_q must have shape ({len(q)}, {N_P}), got {p.shape}")
    finite &= np.all(np.isfinite(qd), axis=1) & np.all(np.isfinite(p), axis=1)
    pd, pdd = _differentiate_runs(p, finite, rate_hz, cutoff_hz, filter_order)
    cons = model.constraints
    rows = np.flatnonzero(finite)
    k = cons.jacobian(q[rows], p[rows])
    kp = cons.jacobian_prescribed(q[rows], p[rows])
    kkt = k @ np.swapaxes(k, 1, 2)

    def correct(x: NDArray[np.float64], rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        err = np.einsum("nki,ni->nk", k, x) - rhs
        y, ok = solve_batch(kkt, err)
        if not ok.all():
            bad = rows[np.flatnonzero(~ok)][:10].tolist()
            raise ModelError(f"derivatives: singular constraint Jacobian at frames {bad}")
        corrected: NDArray[np.float64] = x - np.einsum("nki,nk->ni", k, y)
        return corrected

    qd_rows = correct(qd[rows], -np.einsum("nkj,nj->nk", kp, pd[rows]))
    qdd_rows = correct(
        qdd[rows], -np.einsum("nkj,nj->nk", kp, pdd[rows]) - cons.velocity_product(qd_rows, pd[rows], q[rows], p[rows])
    )
    qd_out, qdd_out = np.full(q.shape, np.nan), np.full(q.shape, np.nan)
    qd_out[rows], qdd_out[rows] = qd_rows, qdd_rows
    return qd_out, qdd_out


def _differentiate_runs(
    x: NDArray[np.float64], finite: NDArray[np.bool_], rate_hz: float, cutoff_hz: float | None, order: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_differentiate` on each run of ``finite`` frames of at least 3 samples;
    NaN elsewhere (a frame whose markers are missing, at a trial's start or end)."""
    xd, xdd = np.full(x.shape, np.nan), np.full(x.shape, np.nan)
    edges = np.diff(np.concatenate([[0], finite.astype(np.int8), [0]]))
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if stop - start >= 3:
            xd[start:stop], xdd[start:stop] = _differentiate(x[start:stop], rate_hz, cutoff_hz, order)
    return xd, xdd
