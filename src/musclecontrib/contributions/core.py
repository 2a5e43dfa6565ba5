"""Individual contributions to the ground reaction and to the joint contact, ligament and
bone forces (METHOD.md §7, Moissenet et al. 2017 after Lin et al. 2011).

Each *contributor* c — every line of action j alone (with its optimised force f_j), the
weight of the limb alone, and the remainder called *motion* — gets its share of the
ground-on-foot wrench ``W_c`` (force at the CoP and moment about it, lab frame) and of
the 19 forces of interest ``λ1_c``, frame by frame. Muscles are the sums of their lines
(:func:`pool_contributions`), and :func:`top_contributors` ranks them per METHOD.md §8.

This module computes the shares, frame by frame (:func:`compute_contributions`, the
:class:`Contributions` it returns, :func:`contribution_accelerations`); the solution
operator they apply is :mod:`musclecontrib.contributions.solution_operator` (its
pseudo-inverses: :mod:`musclecontrib.contributions.pseudo_inverse`), the metric
:mod:`musclecontrib.contributions.metric`. The method, as implemented, is written out
here.

Sign convention and the formulas as implemented
-----------------------------------------------
The dynamics are written ``G·Q̈ = R + P + L·f + Kᵀλ`` (:mod:`musclecontrib.model.joints`:
every multiplier is a physical force acting on the four dynamic segments), so the
static optimisation's reduced equation is ``Zᵀ(L·f + K1ᵀλ1) = Zᵀ(G·Q̈ − P − R)``
(:mod:`musclecontrib.optimisation`); METHOD.md writes ``−K1ᵀλ1`` (the same equations
with λ → −λ). With our signs, for a contributor with generalised force ``b_c``
(``L_j·f_j``, ``P``, or 0 for the motion), unknown ground wrench ``W_c`` (``R_c = H·W_c``)
and inertial forces ``G·Q̈_c``:

1. ``Z_K = null(K)`` (48×5) removes every multiplier: ``Z_Kᵀ(G·Q̈_c − H·W_c) = Z_Kᵀ b_c``.
   With ``G·Q̈_c = LG·Y_c`` (``Y_c``: force at each segment's CoM and moment, 24 values)
   this is ``A·x_c = Z_Kᵀ b_c``, ``x_c = [W_c; Y_c]``, ``A = [−Z_KᵀH, Z_KᵀLG]`` in stance
   and ``[0, Z_KᵀLG]`` in swing — as METHOD.md (step 1 has no multiplier, hence no
   sign change). Solved as ``x_c = S⁻¹(A·S⁻¹)⁺ Z_Kᵀ b_c``.
2. Premultiplying the full equation by ``Zᵀ`` (``Z = null(K2)``, ``ZᵀK2ᵀ = 0``):
   ``Zᵀ(G·Q̈_c) = Zᵀ(b_c + H·W_c + K1ᵀλ1_c)``, hence

       λ1_c = (ZᵀK1ᵀ)⁺ Zᵀ(G·Q̈_c − b_c − H·W_c),   G·Q̈_c = LG·Y_c,

   which is METHOD.md's ``(ZᵀK1ᵀ)⁺Zᵀ(b_c + H·W_c − G·Q̈_c)`` with λ → −λ. The equation
   is consistent (``ZᵀK1ᵀ`` has full column rank and its range's orthogonal complement
   in ``range(Z)`` is ``range(Z_K)``, where step 1 holds), so the pseudo-inverse solves
   it exactly; :attr:`Contributions.equation_residual_n` reports what is left.
3. Motion. The measured ``W`` and ``Q̈`` solve step 1 for ``b = L·f + P`` too (the
   optimisation enforces it up to its equality tolerance), so
   ``W_motion = W − Σ_c W_c`` and ``G·Q̈_motion = G·Q̈ − Σ_c LG·Y_c`` solve it for
   ``b = 0``; ``λ1_motion = (ZᵀK1ᵀ)⁺Zᵀ(G·Q̈_motion − H·W_motion)``. Summing step 2 over
   all contributors gives ``(ZᵀK1ᵀ)⁺Zᵀ(G·Q̈ − L·f − P − R)``, the optimisation's λ1:
   **closure** (:func:`closure_errors`). ``G·Q̈_motion`` need not lie in the range of
   ``LG`` (a distributed inertial force field in natural coordinates has non-rigid
   components), so the motion has no ``Y``: its entry is NaN and
   :attr:`Contributions.motion_inertial_forces_n` holds ``G·Q̈_motion``. In swing
   ``W_motion = 0``.

``Z_K`` is computed as ``Z·null(K1·Z)``: ``K·x = 0`` ⇔ ``x = Z·y`` with ``K1·Z·y = 0``, and
it is orthonormal because ``Z`` and ``null(K1·Z)`` are. One complete QR of ``ZᵀK1ᵀ``
gives both ``(ZᵀK1ᵀ)⁺ = R⁻¹Q1ᵀ`` and ``null(K1·Z) = range(Q2)``
(:func:`~musclecontrib.contributions.pseudo_inverse._reduced_factors`).

What the motion holds. The pelvis is prescribed, so ``Z_K`` spans the limb's motions
relative to a fixed pelvis (hip 3, knee 1, ankle 1 DoF) and the hip contact force,
which carries the upper body, is eliminated with the other multipliers. In stance
``Z_KᵀH`` is 5×6: one ground wrench direction produces no generalised force on the 5
DoF (it is balanced by the joint constraint forces). The min-``‖S·x‖`` shares never
contain it, so the part of the measured reaction along it — most of the body-weight
support — is left to the motion, together with the inertial effects the shares do
not reproduce. :func:`closure_errors` reports it per force (``remainder_peak_bw``), and
splits it: :attr:`Contributions.support_wrench` is the measured reaction's component
along that direction ``w0`` (a pure force through the hip centre, tested), whose
``λ1`` is :attr:`Contributions.support_forces_n`; the rest of the motion is inertial.
This split is a report on the remainder, not a change to METHOD.md §7: every other
contributor's share is as the method defines it. :func:`cancellation_ratios` says how
much the shares of each force cancel.

The weighted pseudo-inverse (the metric)
----------------------------------------
``A·x = c`` (``dof`` equations, 30 unknowns) has many solutions; each share is the
smallest in a norm, the *metric* (:mod:`musclecontrib.contributions.metric`, setting
:attr:`ContributionSettings.metric`). With ``x = N·y`` (``N = T·S⁻¹``: coordinates ``T``,
weights ``S``, block-diagonal), the solution of least ``‖y‖`` is
``x_c = N·(A·N)⁺·c`` (exact: ``A`` has full row rank), the minimiser of ``xᵀQx``,
``Q = (N·Nᵀ)⁻¹``. The paper's ``S⁻¹(A·S⁻¹)⁺`` is ``T = I`` (``"newton_metre"``):

    ‖S·x‖² = s_r²(|F_c|² + |M_c,horizontal|²) + s_v²·(M_c·e)² + |Y_c|²,

with ``s_r`` :attr:`ContributionSettings.reaction_weight` and ``e`` the lab's upward
vertical. It adds N and N·m as equals, so it changes with the unit of length (METHOD.md
§7); the consistent metrics divide every moment by a length of the subject (or weight
the inertial wrenches by the segments' inertia, ``"gauss"``). A small ``s_r`` makes the
ground reaction cheap: the ground takes up what the limb does not accelerate (as
``s_r → 0`` in stance, ``Y_c → 0`` like ``s_r²`` because ``Z_KᵀH`` alone spans the 5 DoF);
a large one pushes the load into accelerations (``s_r → ∞`` behaves as swing). Only
ratios matter (``N → k·N`` leaves ``x_c`` unchanged).

Choice of the sixth column. The default weights all six reaction coordinates by ``s_r =
1e-2`` (``reaction_columns="all"``), as the paper states its method (METHOD.md §7: the
paper is the reference; the "five and a sixth" variant appears only in the authors'
later code, where the six coordinates are the force and the moment's ``B*``
coordinates, so their sixth is an oblique moment direction, not a physical choice; it
is ``reaction_columns="all_but_sixth"``). ``reaction_columns="all_but_free_moment"``
keeps weight 1 (like ``Y``) on the moment about the vertical through the CoP — the
**free moment** — and ``s_r`` on the force and the two horizontal moment components.
Physics: at the CoP the measured horizontal moment is zero by definition, and a
contributor's horizontal moment about the measured CoP expresses how it shifts the CoP;
the vertical force carries body weight; but the free moment is a friction torque of the
small contact patch, a few N·m in gait, so a muscle should not be free to push its share
into it.

Stance and swing
----------------
Stance is :attr:`~musclecontrib.stage_data.DynamicsOutput.stance` (the foot loaded on a
force plate). The authors use a 5 N threshold on the vertical force; here the
threshold is the reader's (the toolbox reader's 5 N, the C3D reader's
``force_threshold_n``, 20 N by default) and is applied upstream. In swing ``W_c = 0``
exactly for every contributor.

Frames whose optimisation failed (or whose inputs are not finite) are NaN in every
output and listed by :attr:`Contributions.computed`.

Units: N, N·m, lab frame; force arrays over ``(frame, contributor, …)``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from musclecontrib.contributions.metric import ContributionSettings, _unit
from musclecontrib.contributions.solution_operator import (
    _N_INERTIAL,
    _N_WRENCH,
    ContributionOperator,
    _inputs,
    _operator,
    contribution_operator,
    support_direction,
    support_wrench,
)
from musclecontrib.dynamics import COM_WRENCH_COLUMNS, COP_WRENCH_COLUMNS, com_wrench_matrix
from musclecontrib.errors import MuscleContribError

if TYPE_CHECKING:
    import xarray as xr

    from musclecontrib.stage_data import DynamicsOutput

# ContributionOperator, contribution_operator, support_direction and support_wrench live
# in musclecontrib.contributions.solution_operator; they stay importable from here.
__all__ = [
    "GRAVITY",
    "MOTION",
    "ContributionOperator",
    "Contributions",
    "compute_contributions",
    "contribution_accelerations",
    "contribution_operator",
    "support_direction",
    "support_wrench",
]

#: Name of the gravity contributor.
GRAVITY = "gravity"
#: Name of the remainder contributor.
MOTION = "motion"

ContributorKind = Literal["line", "muscle", "gravity", "motion"]

#: Frames per block of :func:`compute_contributions`' per-contributor products: 16–32
#: frames keep the (frames × contributors × 24) temporaries in the cache (measured on
#: gait2.mat tiled 5×, 511 frames, 168 contributors: 40 ms in blocks of 16 or 32 frames,
#: 55 in blocks of 64, 51–73 in one block).
_BLOCK_FRAMES = 32


@dataclass(frozen=True, eq=False)
class Contributions:
    """Contributions of every contributor to the ground reaction and the forces of
    interest, on the analysed frames (METHOD.md §7).

    Contributors are, in order, the lines of action (or muscles after
    :func:`pool_contributions`), then :data:`GRAVITY`, then :data:`MOTION`. Frames not
    computed (failed optimisation, non-finite input) are NaN.

    Attributes
    ----------
    contributor_names
        ``(n_c,)`` names.
    contributor_kinds
        ``(n_c,)`` ``"line"`` or ``"muscle"``, ``"gravity"``, ``"motion"``.
    force_names
        Constraint row names of the forces of interest (``StaticResult.force_names``).
    frames
        ``(n,)`` trial frame indices (``DynamicsOutput.frames``).
    stance
        ``(n,)`` foot on the plate.
    computed
        ``(n,)`` frames where the contributions were computed.
    wrench
        ``(n, n_c, 6)`` ``W_c``: ground-on-foot force at the CoP (N) and moment about the
        CoP (N·m), lab frame (:data:`~musclecontrib.dynamics.COP_WRENCH_COLUMNS`);
        zero in swing.
    free_moment_nm
        ``(n, n_c)`` vertical component ``M_c·e`` of the moment (``e`` upward), N·m.
    inertial_wrench
        ``(n, n_c, 24)`` ``Y_c``: force at each dynamic segment's CoM (N) and moment
        (N·m), lab frame (:data:`~musclecontrib.dynamics.COM_WRENCH_COLUMNS`); NaN for
        the motion (module docstring); the patella's moments are zero. None where it
        was not kept: :func:`musclecontrib.pipeline.run_static_optimisation_and_contributions`
        of a trial in more than one chunk (nothing after the pipeline uses the muscles'
        inertial shares, 7.7 kB a frame).
    motion_inertial_forces_n
        ``(n, 48)`` ``G·Q̈_motion = G·Q̈ − Σ_c LG·Y_c``, N.
    forces_n
        ``(n, n_c, n_forces)`` ``λ1_c``, N, signs of :class:`StaticResult.forces_n`.
    equation_residual_n
        ``(n, n_c)`` max |ZᵀK1ᵀλ1_c − Zᵀ(G·Q̈_c − b_c − H·W_c)|, N (after pooling: the
        sum over the pooled lines, a bound).
    support_wrench
        ``(n, 6)`` the part of the motion's ground wrench that no contributor can take:
        the measured wrench's component along the direction ``w0`` with
        ``Z_KᵀH·w0 = 0`` (a ground wrench that produces no generalised force on the
        limb's degrees of freedom, so that the joints carry it to the prescribed
        pelvis: mostly the upper body's weight). It is ``α·w0`` with
        ``α = w0ᵀQ_r·W / w0ᵀQ_r·w0`` (``W`` measured, ``Q_r`` the reaction block of
        the metric, :func:`support_wrench`); every share ``W_c`` is ``Q_r``-orthogonal
        to ``w0``, so
        ``α`` is the same for the motion as for the measured wrench and does not depend
        on the muscle forces. Zero in swing. Lab frame, N and N·m (module docstring).
    support_forces_n
        ``(n, n_forces)`` ``λ1`` of that wrench alone (step 2 with ``b = 0``,
        ``Q̈ = 0``): how much of each force of interest the support puts in the motion.
        The motion's other part, ``motion − support``, is the inertial remainder.
    vertical
        ``(3,)`` upward vertical of the lab.
    body_weight_n
        Body weight, N.
    settings
        The settings used.
    """

    contributor_names: tuple[str, ...]
    contributor_kinds: tuple[ContributorKind, ...]
    force_names: tuple[str, ...]
    frames: NDArray[np.intp]
    stance: NDArray[np.bool_]
    computed: NDArray[np.bool_]
    wrench: NDArray[np.float64]
    free_moment_nm: NDArray[np.float64]
    inertial_wrench: NDArray[np.float64] | None
    motion_inertial_forces_n: NDArray[np.float64]
    forces_n: NDArray[np.float64]
    equation_residual_n: NDArray[np.float64]
    support_wrench: NDArray[np.float64]
    support_forces_n: NDArray[np.float64]
    vertical: NDArray[np.float64]
    body_weight_n: float
    settings: ContributionSettings

    @property
    def n_contributors(self) -> int:
        """Number of contributors."""
        return len(self.contributor_names)

    def index(self, name: str) -> int:
        """Position of contributor ``name``; MuscleContribError listing a few names."""
        try:
            return self.contributor_names.index(name)
        except ValueError:
            raise MuscleContribError(
                f"contributions: no contributor {name!r} (e.g. {', '.join(self.contributor_names[:5])}, "
                f"..., {GRAVITY}, {MOTION})"
            ) from None

    @property
    def muscular(self) -> NDArray[np.bool_]:
        """``(n_c,)`` the contributor is a line or a muscle."""
        return np.array([k in ("line", "muscle") for k in self.contributor_kinds])

    def total_wrench(self, *, include_motion: bool = True) -> NDArray[np.float64]:
        """``(n, 6)`` Σ_c W_c (the measured wrench when the motion is included)."""
        total: NDArray[np.float64]
        if include_motion:
            total = np.sum(self.wrench, axis=1)
            return total
        keep = np.array([k != "motion" for k in self.contributor_kinds])
        total = np.sum(self.wrench, axis=1, where=keep[None, :, None])  # no copy of the contributors
        return total

    def total_forces(self, *, include_motion: bool = True) -> NDArray[np.float64]:
        """``(n, n_forces)`` Σ_c λ1_c (the optimisation's λ1 when the motion is included)."""
        total: NDArray[np.float64]
        if include_motion:
            total = np.sum(self.forces_n, axis=1)
            return total
        keep = np.array([k != "motion" for k in self.contributor_kinds])
        total = np.sum(self.forces_n, axis=1, where=keep[None, :, None])  # no copy of the contributors
        return total

    def to_dataset(self) -> xr.Dataset:
        """The contributions as a labelled :class:`xarray.Dataset` (dims ``frame``,
        ``contributor``, ``wrench_component``, ``inertial_component``, ``force``), SI units."""
        import xarray as xr

        from musclecontrib.optimisation import FORCE_LABELS

        coords = {
            "frame": ("frame", self.frames.astype(int), {"description": "trial frame index (0-based)"}),
            "contributor": ("contributor", list(self.contributor_names)),
            "contributor_kind": ("contributor", list(self.contributor_kinds)),
            "wrench_component": ("wrench_component", list(COP_WRENCH_COLUMNS)),
            "inertial_component": ("inertial_component", list(COM_WRENCH_COLUMNS)),
            "force": ("force", [FORCE_LABELS.get(k, k) for k in self.force_names]),
            "force_row": ("force", list(self.force_names)),
        }
        data = {
            "stance": (("frame",), self.stance, {"description": "foot loaded on a force plate"}),
            "computed": (("frame",), self.computed, {"description": "contributions computed"}),
            "ground_wrench": (
                ("frame", "contributor", "wrench_component"),
                self.wrench,
                {
                    "units": "N (force), N m (moment)",
                    "description": "contribution to the ground-on-foot force at the CoP and moment about the CoP, "
                    "lab frame",
                },
            ),
            "free_moment": (
                ("frame", "contributor"),
                self.free_moment_nm,
                {"units": "N m", "description": "vertical component of the contribution's moment about the CoP"},
            ),
            "forces": (
                ("frame", "contributor", "force"),
                self.forces_n,
                {
                    "units": "N",
                    "description": "contribution to the forces of interest (signs of the static optimisation)",
                },
            ),
            "equation_residual": (("frame", "contributor"), self.equation_residual_n, {"units": "N"}),
            "support_ground_wrench": (
                ("frame", "wrench_component"),
                self.support_wrench,
                {
                    "units": "N (force), N m (moment)",
                    "description": "part of the motion's ground wrench that produces no generalised force on the "
                    "limb (carried to the prescribed pelvis); lab frame",
                },
            ),
            "support_forces": (
                ("frame", "force"),
                self.support_forces_n,
                {
                    "units": "N",
                    "description": "forces of interest of the support ground wrench alone (part of the motion's)",
                },
            ),
        }
        if self.inertial_wrench is not None:
            data["inertial_wrench"] = (
                ("frame", "contributor", "inertial_component"),
                self.inertial_wrench,
                {
                    "units": "N (force), N m (moment)",
                    "description": "contribution to each segment's inertial wrench at its CoM, lab frame "
                    "(NaN for motion)",
                },
            )
        return xr.Dataset(
            data,
            coords=coords,
            attrs={
                "body_weight_n": self.body_weight_n,
                "vertical": self.vertical.tolist(),
                "settings": json.dumps(self.settings.to_dict(), sort_keys=True),
                "contribution_metric": self.settings.metric,
            },
        )


def compute_contributions(dyn: DynamicsOutput, settings: ContributionSettings | None = None) -> Contributions:
    """Contributions of every line of action, of gravity and of the motion remainder
    (METHOD.md §7), vectorised over frames and contributors.

    Parameters
    ----------
    dyn
        :func:`musclecontrib.pipeline.run_static_optimisation`'s output.
    settings
        Weights of the pseudo-inverse (default: the paper's).

    Returns
    -------
    Contributions
        Contributors: ``dyn.paths.line_names``, then ``"gravity"``, then ``"motion"``.

    Raises
    ------
    ModelError
        A rank check fails at some frames (named).
    """
    settings = settings or ContributionSettings()
    data = _inputs(dyn)
    index = np.flatnonzero(data["ok"]).astype(np.intp)
    op = _operator(dyn, data, index, settings)
    n = data["frames"].size
    n_lines = data["lever"].shape[2]
    n_forces = op.zt_k1t.shape[2]
    n_c = n_lines + 2

    m = index.size
    every = m == n  # every frame computed: the operator's rows are the output's
    wrench = np.empty((n, n_c, _N_WRENCH)) if every else np.full((n, n_c, _N_WRENCH), np.nan)
    inertial = np.empty((n, n_c, _N_INERTIAL)) if every else np.full((n, n_c, _N_INERTIAL), np.nan)
    inertial[:, -1] = np.nan  # the motion has no Y (module docstring)
    forces = np.empty((n, n_c, n_forces)) if every else np.full((n, n_c, n_forces), np.nan)
    residual = np.empty((n, n_c)) if every else np.full((n, n_c), np.nan)
    motion_inertia = np.empty((n, 48)) if every else np.full((n, 48), np.nan)
    measured_w = np.where(op.stance[:, None], data["wrench"][index], 0.0)
    mass_t = np.asarray(dyn.mass_matrix, dtype=float).T
    # _BLOCK_FRAMES frames at a time: every product is per frame, and a block's
    # (frames × contributors × d) temporaries stay in the cache
    for begin in range(0, m, _BLOCK_FRAMES):
        rows = slice(begin, min(begin + _BLOCK_FRAMES, m))
        at = rows if every else index[rows]
        sub = op._rows(rows)
        z = np.swapaxes(sub.zt, 1, 2)
        # (Zᵀ·b)ᵀ for every line (b_j = L_j·f_j) and for gravity, one row per contributor
        zt_b = np.empty((z.shape[0], n_lines + 1, z.shape[2]))
        np.matmul(np.swapaxes(data["lever"][at], 1, 2), z, out=zt_b[:, :n_lines])
        zt_b[:, :n_lines] *= data["f"][at][:, :, None]
        np.matmul(data["gravity"][at][:, None, :], z, out=zt_b[:, n_lines:])
        x, lam, resid = sub._apply_rows(zt_b)
        w, y = x[:, :, :_N_WRENCH], x[:, :, _N_WRENCH:]

        # Motion: the measured state minus the sum of the others (b = 0).
        total = np.sum(x, axis=1)  # Σ_c [W_c Y_c]
        w_motion = measured_w[rows] - total[:, :_N_WRENCH]
        # stacked per frame (not one (m × 48) gemm, whose rows BLAS rounds by the row count):
        # a frame's contributions do not depend on the frames computed with it
        g_qddot = (data["qddot"][at][:, None, :] @ mass_t)[:, 0]
        inertia_motion = g_qddot - np.einsum("mij,mj->mi", sub.lg, total[:, _N_WRENCH:])
        lam_motion, resid_motion = sub.forces_of_interest(sub.zt @ inertia_motion[:, :, None], w_motion[:, :, None])

        wrench[at, :-1], wrench[at, -1] = w, w_motion
        inertial[at, :-1] = y
        forces[at, :-1], forces[at, -1] = lam, lam_motion[:, 0]
        residual[at, :-1], residual[at, -1] = resid, resid_motion[:, 0]
        motion_inertia[at] = inertia_motion
    vertical = _unit(dyn.kinematics.trial.vertical)
    w_support = support_wrench(op, measured_w)
    lam_support, _ = op.forces_of_interest(np.zeros((m, op.zt.shape[1], 1)), w_support[:, :, None])
    support_w = _on_frames(w_support, index, n)
    support_l = _on_frames(lam_support[:, 0], index, n)
    computed = np.zeros(n, dtype=bool)
    computed[index] = True
    names = tuple(dyn.paths.line_names)
    if len(names) != n_lines:
        raise MuscleContribError(f"contributions: {len(names)} line names for {n_lines} lever-arm columns")
    return Contributions(
        contributor_names=(*names, GRAVITY, MOTION),
        contributor_kinds=(*(("line",) * n_lines), "gravity", "motion"),
        force_names=tuple(dyn.result.force_names),
        frames=data["frames"],
        stance=data["stance"].copy(),
        computed=computed,
        wrench=wrench,
        free_moment_nm=np.einsum("nci,i->nc", wrench[:, :, 3:], vertical),  # per frame, whatever the frames
        inertial_wrench=inertial,
        motion_inertial_forces_n=motion_inertia,
        forces_n=forces,
        equation_residual_n=residual,
        support_wrench=support_w,
        support_forces_n=support_l,
        vertical=vertical,
        body_weight_n=float(dyn.body_weight_n),
        settings=settings,
    )


def _on_frames(values: NDArray[np.float64], index: NDArray[np.intp], n: int) -> NDArray[np.float64]:
    """``values`` (over the computed frames ``index``, sorted) on all ``n`` frames, NaN
    elsewhere (``values`` itself when every frame was computed)."""
    if index.size == n:
        return values
    out = np.full((n, *values.shape[1:]), np.nan)
    out[index] = values
    return out


def contribution_accelerations(contrib: Contributions, dyn: DynamicsOutput) -> NDArray[np.float64]:
    """Generalised accelerations ``Q̈_c = G⁺·LG·Y_c`` of every contributor (METHOD.md §7).

    The point-mass patella makes ``G`` singular; ``LG·Y_c`` lies in the range of ``G``
    (its patella block only has the CoM force columns), so ``G·Q̈_c = LG·Y_c`` holds
    exactly. The motion's is ``Q̈ − Σ_c Q̈_c`` (so that the contributions add up to the
    measured ``Q̈``). Analysed frames, lab frame.

    Parameters
    ----------
    contrib
        :func:`compute_contributions`'s output (lines, or pooled).
    dyn
        The static optimisation output it was computed from.

    Returns
    -------
    ndarray
        ``(n, n_c, 48)``, m/s² (per unit of the natural coordinates); NaN on frames not
        computed.
    """
    subject = dyn.kinematics.subject
    frames = np.asarray(dyn.frames, dtype=np.intp)
    if frames.shape != contrib.frames.shape or np.any(frames != contrib.frames):
        raise MuscleContribError("contributions: the contributions were not computed from this DynamicsOutput")
    n = frames.size
    out = np.full((n, contrib.n_contributors, 48), np.nan)
    idx = np.flatnonzero(contrib.computed)
    if idx.size == 0:
        return out
    q = np.asarray(dyn.kinematics.result.q, dtype=float)[frames[idx]]
    g_pinv = np.linalg.pinv(np.asarray(dyn.mass_matrix, dtype=float), hermitian=True)
    gl = g_pinv @ com_wrench_matrix(q, subject.model, subject.inertia)  # (m, 48, 24)
    motion = np.array([k == "motion" for k in contrib.contributor_kinds])
    if contrib.inertial_wrench is None:
        raise MuscleContribError("contributions: these contributions kept no inertial wrench (a chunked analysis)")
    acc = np.swapaxes(gl @ np.swapaxes(contrib.inertial_wrench[idx][:, ~motion], 1, 2), 1, 2)
    out[idx[:, None], np.flatnonzero(~motion)[None, :]] = acc
    qddot = np.asarray(dyn.kinematics.qddot, dtype=float)[frames[idx]]
    out[idx[:, None], np.flatnonzero(motion)[None, :]] = (qddot - np.sum(acc, axis=1))[:, None, :]
    return out
