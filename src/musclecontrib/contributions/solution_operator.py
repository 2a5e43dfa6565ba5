"""The linear solution operator of the contributions on the computed frames (METHOD.md
§7 steps 1–2), and the ground wrench that no contributor can take.

:func:`contribution_operator` builds, from the static optimisation's output, the
operator that gives any generalised forces ``b`` their ground wrench ``W``, inertial
wrench ``Y`` and forces of interest ``λ1`` (:class:`ContributionOperator`):
``x = [W; Y] = N·(A·N)⁺·Z_Kᵀb`` (the weighted pseudo-inverse of
:mod:`musclecontrib.contributions.metric`, ``Z_K = Z·null(K1·Z)``), then
``λ1 = (ZᵀK1ᵀ)⁺Zᵀ(G·Q̈ − b − H·W)``, with the signs and formulas written out in
:mod:`musclecontrib.contributions.core`. The pseudo-inverses are those of
:mod:`musclecontrib.contributions.pseudo_inverse` (rank-certified, per frame).
:func:`support_direction` and :func:`support_wrench` give the ground wrench direction
``w0`` with ``Z_KᵀH·w0 = 0`` and the measured reaction's part along it, which the
motion remainder holds.

Units: N, N·m, lab frame; arrays over the ``m`` computed frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.contributions.metric import ContributionSettings, metric_factors
from musclecontrib.contributions.pseudo_inverse import _batched_pinv, _reduced_factors
from musclecontrib.dynamics import com_wrench_matrix, cop_wrench_matrix
from musclecontrib.errors import ModelError, MuscleContribError

if TYPE_CHECKING:
    from musclecontrib.stage_data import DynamicsOutput

__all__ = [
    "ContributionOperator",
    "contribution_operator",
    "support_direction",
    "support_wrench",
]

#: Ground wrench components: force at the CoP, then moment about it.
_N_WRENCH = 6
#: Inertial wrench components: force at the CoM and moment of foot, shank, patella, thigh.
_N_INERTIAL = 24


@dataclass(frozen=True, eq=False)
class ContributionOperator:
    """The linear solution operator of METHOD.md §7 on the computed frames.

    For any generalised forces ``b`` it gives the contributor's ground wrench, inertial
    wrench and forces of interest (:meth:`apply`). Arrays are over the ``m`` computed
    frames (``index`` into the analysed frames).

    Attributes
    ----------
    index
        ``(m,)`` positions of the computed frames among the analysed frames.
    stance
        ``(m,)`` foot on the plate.
    zt
        ``(m, d, 48)`` ``Zᵀ`` (``Z = null(K2)``).
    null_k1z
        ``(m, d, dof)`` ``N = null(K1·Z)``; ``Z_K = Z·N``.
    solve_w_y
        ``(m, 30, dof)`` ``N·(A·N)⁺``: ``x = [W; Y]`` from ``Z_Kᵀ b``.
    zt_h
        ``(m, d, 6)`` ``Zᵀ·H`` (zero in swing).
    zt_lg
        ``(m, d, 24)`` ``Zᵀ·LG``.
    zt_k1t
        ``(m, d, n_forces)`` ``Zᵀ·K1ᵀ``.
    zt_k1t_pinv
        ``(m, n_forces, d)`` ``(ZᵀK1ᵀ)⁺``.
    h, lg
        ``(m, 48, 6)`` ``H`` (zero in swing) and ``(m, 48, 24)`` ``LG``.
    reaction_metric
        ``(m, 6, 6)`` ``Q_r``: the reaction block of the metric ``Q = (N·Nᵀ)⁻¹``
        (:class:`~musclecontrib.contributions.metric.MetricFactors`).
    """

    index: NDArray[np.intp]
    stance: NDArray[np.bool_]
    zt: NDArray[np.float64]
    null_k1z: NDArray[np.float64]
    solve_w_y: NDArray[np.float64]
    zt_h: NDArray[np.float64]
    zt_lg: NDArray[np.float64]
    zt_k1t: NDArray[np.float64]
    zt_k1t_pinv: NDArray[np.float64]
    h: NDArray[np.float64]
    lg: NDArray[np.float64]
    reaction_metric: NDArray[np.float64]

    def _rows(self, rows: slice) -> ContributionOperator:
        """The operator on the computed frames ``rows`` (views)."""
        return ContributionOperator(
            **{name: getattr(self, name)[rows] for name in self.__dataclass_fields__}  # every field is per frame
        )

    @property
    def z_k(self) -> NDArray[np.float64]:
        """``(m, 48, dof)`` orthonormal basis of null(K)."""
        return np.swapaxes(self.zt, 1, 2) @ self.null_k1z

    def apply_reduced(
        self, zt_b: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Steps 1–2 for generalised forces given through ``Zᵀ·b``.

        Parameters
        ----------
        zt_b
            ``(m, d, k)`` ``Zᵀ·b`` of ``k`` contributors, N.

        Returns
        -------
        W, Y, λ1, residual
            ``(m, k, 6)``, ``(m, k, 24)``, ``(m, k, n_forces)`` and ``(m, k)`` (max |·| of
            the step-2 equation's residual, N).
        """
        x, lam, residual = self._apply_rows(np.swapaxes(zt_b, 1, 2))
        return x[:, :, :_N_WRENCH], x[:, :, _N_WRENCH:], lam, residual

    def _apply_rows(
        self, zt_b_rows: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`apply_reduced` of ``(Zᵀ·b)ᵀ`` ``(m, k, d)``, one row per contributor, so that
        every product is one matrix product per frame on contiguous rows (in the order
        of the equations: ``x = N·(A·N)⁺·(Z_Kᵀb)``, then step 2): ``x = [W Y]``
        ``(m, k, 30)``, λ1 and the residual."""
        u = zt_b_rows @ self.null_k1z  # (Z_Kᵀb)ᵀ, (m, k, dof)
        x = u @ np.swapaxes(self.solve_w_y, 1, 2)  # (m, k, 30) = [W Y]
        # Zᵀ(G·Q̈_c − b_c − H·W_c) = [−ZᵀH, ZᵀLG]·x_c − Zᵀb_c = ([−ZᵀH, ZᵀLG]·N(A·N)⁺)·Z_Kᵀb_c − Zᵀb_c:
        # the (d × dof) product first, so that each contributor costs d·dof, not d·30
        e_solve = np.concatenate([-self.zt_h, self.zt_lg], axis=2) @ self.solve_w_y  # (m, d, dof)
        v = u @ np.swapaxes(e_solve, 1, 2)
        v -= zt_b_rows
        lam, residual = self._step2_rows(v)
        return x, lam, residual

    def _step2_rows(self, v: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``λ1 = (ZᵀK1ᵀ)⁺·v`` and max |ZᵀK1ᵀλ1 − v| of ``(m, k, d)`` rows ``vᵀ``."""
        lam = v @ np.swapaxes(self.zt_k1t_pinv, 1, 2)  # (m, k, n_forces)
        # ZᵀK1ᵀλ1 − v as (m, d, k): NumPy's max over the middle axis is the fast one
        left = self.zt_k1t @ np.swapaxes(lam, 1, 2)
        np.subtract(left, np.swapaxes(v, 1, 2), out=left)
        residual: NDArray[np.float64] = np.max(np.abs(left, out=left), axis=1)
        return lam, residual

    def forces_of_interest(
        self, zt_inertia_minus_b: NDArray[np.float64], w: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Step 2: ``λ1 = (ZᵀK1ᵀ)⁺ Zᵀ(G·Q̈_c − b_c − H·W_c)``.

        Parameters
        ----------
        zt_inertia_minus_b
            ``(m, d, k)`` ``Zᵀ(G·Q̈_c − b_c)``, N.
        w
            ``(m, 6, k)`` ground wrenches ``W_c``.

        Returns
        -------
        λ1, residual
            ``(m, k, n_forces)`` N, and ``(m, k)`` max |ZᵀK1ᵀλ1 − Zᵀ(…)|, N.
        """
        v = zt_inertia_minus_b - self.zt_h @ w
        return self._step2_rows(np.swapaxes(v, 1, 2))

    def apply(
        self, b: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Steps 1–2 for generalised forces ``b``.

        Parameters
        ----------
        b
            ``(m, 48, k)`` (or ``(m, 48)`` for one) generalised forces, N.

        Returns
        -------
        W, Y, λ1, residual
            As :meth:`apply_reduced` (without the ``k`` axis for 2-D ``b``).
        """
        arr = np.asarray(b, dtype=float)
        single = arr.ndim == 2
        if single:
            arr = arr[:, :, None]
        out = self.apply_reduced(self.zt @ arr)
        if single:
            w, y, lam1, residual = out
            return w[:, 0], y[:, 0], lam1[:, 0], residual[:, 0]
        return out


def _inputs(dyn: DynamicsOutput) -> dict[str, Any]:
    if dyn.lever_arms is None or dyn.k1 is None or dyn.z is None:
        raise MuscleContribError(
            "contributions: this static optimisation ran in chunks and kept no lever arms, K1 or Z; "
            "compute the contributions chunk by chunk (pipeline.run_static_optimisation_and_contributions)"
        )
    kin = dyn.kinematics
    frames = np.asarray(dyn.frames, dtype=np.intp)
    n = frames.size
    q = np.asarray(kin.result.q, dtype=float)[frames]
    qddot = np.asarray(kin.qddot, dtype=float)[frames]
    f = np.asarray(dyn.result.muscle_forces_n, dtype=float)
    lam = np.asarray(dyn.result.forces_n, dtype=float)
    wrench = np.asarray(dyn.wrench, dtype=float)
    cop = np.asarray(dyn.cop_m, dtype=float)
    stance = np.asarray(dyn.stance, dtype=bool)
    gravity = np.broadcast_to(np.asarray(dyn.gravity, dtype=float), (n, 48))
    lever = np.asarray(dyn.lever_arms, dtype=float)
    if lever.shape[:2] != (n, 48) or f.shape != (n, lever.shape[2]):
        raise MuscleContribError(
            f"contributions: lever arms {lever.shape} and muscle forces {f.shape} do not match {n} analysed frames"
        )

    def finite(a: NDArray[np.float64]) -> NDArray[np.bool_]:
        ok: NDArray[np.bool_] = np.all(np.isfinite(a.reshape(n, -1)), axis=1)
        return ok

    solved = np.asarray(dyn.result.status) == "solved"
    ok = solved & finite(q) & finite(qddot) & finite(f) & finite(lam) & finite(lever)
    ok &= finite(np.asarray(dyn.z)) & finite(np.asarray(dyn.k1)) & finite(gravity)
    ok &= ~stance | (finite(wrench) & finite(cop))
    return {
        "frames": frames,
        "q": q,
        "qddot": qddot,
        "f": f,
        "lam": lam,
        "wrench": wrench,
        "cop": cop,
        "stance": stance,
        "gravity": gravity,
        "lever": lever,
        "ok": ok,
    }


def contribution_operator(
    dyn: DynamicsOutput, settings: ContributionSettings | None = None, *, frames_mask: NDArray[np.bool_] | None = None
) -> ContributionOperator:
    """Build the solution operator of METHOD.md §7 (vectorised over frames).

    Parameters
    ----------
    dyn
        :func:`musclecontrib.pipeline.run_static_optimisation`'s output.
    settings
        Weights of the pseudo-inverse.
    frames_mask
        ``(n,)`` analysed frames to build it on; default: every frame whose
        optimisation succeeded and whose inputs are finite.

    Returns
    -------
    ContributionOperator

    Raises
    ------
    ModelError
        A rank check fails (``ZᵀK1ᵀ`` not of full column rank — equivalently ``K1·Z``
        not of rank ``n_forces`` — or ``A·N`` not of full row rank), naming the trial
        frames.
    """
    settings = settings or ContributionSettings()
    data = _inputs(dyn)
    mask = data["ok"] if frames_mask is None else np.asarray(frames_mask, dtype=bool) & data["ok"]
    index = np.flatnonzero(mask).astype(np.intp)
    return _operator(dyn, data, index, settings)


def _operator(
    dyn: DynamicsOutput, data: dict[str, Any], index: NDArray[np.intp], settings: ContributionSettings
) -> ContributionOperator:
    source = str(dyn.kinematics.trial.source)
    trial_frames = data["frames"][index]
    subject = dyn.kinematics.subject
    z = np.asarray(dyn.z, dtype=float)[index]
    k1 = np.asarray(dyn.k1, dtype=float)[index]
    m, _, d = z.shape
    n_forces = k1.shape[1]
    dof = d - n_forces
    if dof <= 0:
        raise ModelError(f"{source}: null(K2) has dimension {d}, not more than the {n_forces} forces of interest")
    zt = np.swapaxes(z, 1, 2)
    zt_k1t = zt @ np.swapaxes(k1, 1, 2)  # (m, d, n_forces)
    # One complete QR of ZᵀK1ᵀ = [Q1 Q2]·[R; 0] gives both its pseudo-inverse R⁻¹·Q1ᵀ and
    # null(K1·Z) = range(Q2) (the orthogonal complement of range(ZᵀK1ᵀ)).
    if m:
        n_k1z, c_pinv = _reduced_factors(zt_k1t, settings.rank_rtol, trial_frames, source)
    else:
        n_k1z = np.zeros((0, d, dof))
        c_pinv = np.zeros((0, n_forces, d))
    stance = data["stance"][index]
    q = data["q"][index]
    h = np.zeros((m, 48, _N_WRENCH))
    if stance.any():
        h[stance] = cop_wrench_matrix(q[stance], data["cop"][index][stance])
    lg = com_wrench_matrix(q, subject.model, subject.inertia) if m else np.zeros((0, 48, _N_INERTIAL))
    z_k = z @ n_k1z
    z_kt = np.swapaxes(z_k, 1, 2)
    a = np.concatenate([-(z_kt @ h), z_kt @ lg], axis=2)  # (m, dof, 30)
    metric = metric_factors(settings, q, subject.model, subject.inertia, dyn.kinematics.trial.vertical)
    if m:
        solve = metric.n @ _batched_pinv(
            a @ metric.n, settings.rank_rtol, "A·N (METHOD.md §7 step 1)", trial_frames, source
        )
        solve[~stance, :_N_WRENCH] = 0.0  # swing: no reaction, exactly
    else:
        solve = np.zeros((0, _N_WRENCH + _N_INERTIAL, dof))
    return ContributionOperator(
        index=index,
        stance=stance,
        zt=zt,
        null_k1z=n_k1z,
        solve_w_y=solve,
        zt_h=zt @ h,
        zt_lg=zt @ lg,
        zt_k1t=zt_k1t,
        zt_k1t_pinv=c_pinv,
        h=h,
        lg=lg,
        reaction_metric=metric.reaction_metric,
    )


def support_direction(op: ContributionOperator) -> NDArray[np.float64]:
    """``(m, 6)`` unit ground wrench ``w0`` with ``Z_KᵀH·w0 = 0`` on each computed frame
    (force then moment about the CoP, lab frame; the sign is arbitrary); zero in swing.

    ``Z_KᵀH`` is ``dof × 6``; with the paper's 5 DoF its null space is one direction
    (:class:`~musclecontrib.contributions.core.Contributions` ``support_wrench``). With more degrees of freedom (the
    universal ankle: 6) there is none and ``w0`` is the weakest direction instead.
    """
    zk_h = np.swapaxes(op.z_k, 1, 2) @ op.h  # (m, dof, 6)
    out = np.zeros((zk_h.shape[0], _N_WRENCH))
    if op.stance.any():
        _, _, vt = np.linalg.svd(zk_h[op.stance], full_matrices=True)
        out[op.stance] = vt[:, -1]
    return out


def support_wrench(op: ContributionOperator, measured: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(m, 6)`` the part of the measured ground wrench that no contributor takes
    (:class:`~musclecontrib.contributions.core.Contributions` ``support_wrench``), on the operator's frames.

    ``α·w0`` with ``α = w0ᵀQ_r·W / w0ᵀQ_r·w0`` (``Q_r`` :attr:`ContributionOperator.reaction_metric`):
    every share is ``Q``-orthogonal to the null direction ``[w0; 0]`` of ``A``, so its
    reaction part is ``Q_r``-orthogonal to ``w0``. Only meaningful when ``Z_KᵀH`` has a
    null direction (``dof < 6``); with the universal ankle (6 DoF) every direction is
    assignable and the result is zero.
    """
    m = measured.shape[0]
    out = np.zeros((m, _N_WRENCH))
    dof = op.null_k1z.shape[2]
    if dof >= _N_WRENCH or m == 0:
        return out
    w0 = support_direction(op)
    qw0 = np.einsum("mij,mj->mi", op.reaction_metric, w0)  # Q_r·w0 (Q_r symmetric)
    denom = np.sum(qw0 * w0, axis=1)
    alpha = np.where(op.stance, np.sum(qw0 * measured, axis=1) / np.where(op.stance, denom, 1.0), 0.0)
    return alpha[:, None] * w0
