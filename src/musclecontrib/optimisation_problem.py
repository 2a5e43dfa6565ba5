"""The per-frame QPs of the static optimisation and their cost (METHOD.md §6, eq. (2)).

:func:`build_problem` assembles, vectorised over frames, with ``Z`` an orthonormal
basis of null(K2) and the unknowns ``X = [f; λ1]`` (musculo-tendon forces, then the
forces of interest):

    Zᵀ(L·f + K1ᵀ·λ1) = Zᵀ(G·Q̈ − P − R),   min ½·XᵀWX,   f ≥ 0, sign bounds on λ1,

as a :class:`StaticProblem` (the weights and bounds of
:class:`~musclecontrib.optimisation_settings.OptimisationSettings`). Sign convention:
the dynamics are written ``G·Q̈ = R + P + L·f + Kᵀλ`` with every multiplier λ scaled and
signed to be a physical force (see :mod:`musclecontrib.model.joints`), so the K1 term
appears with a ``+``; METHOD.md writes ``−Kᵀλ`` in eq. (1) and ``−K1ᵀλ1`` in eq. (2):
the same equations with λ → −λ.

The muscle term (``OptimisationSettings.muscle_cost``, :func:`muscle_cost_terms`,
``docs/muscle_cost.md``): ``lines`` is the paper's Σ f² over the lines of action;
``muscle`` (Σ_l f_l²/φ_l, φ_l the line's share of its muscle's strength), ``activation2``
(Σ_l φ_l (f_l/F_max,l)², scaled) and ``activation3`` (Σ_l φ_l (f_l/F_max,l)³, scaled; not a
QP, solved by :mod:`musclecontrib.qp_cubic`) do not depend on how many lines a muscle is
drawn with. These three deviate from METHOD.md §6 by choice of the user.

Units are those of :func:`build_problem`'s parameters (N, m/s²); every name here is
also importable from :mod:`musclecontrib.optimisation`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import MuscleContribError
from musclecontrib.optimisation_settings import MUSCLE_COSTS, OptimisationSettings

__all__ = ["StaticProblem", "build_problem", "muscle_cost_terms"]


@dataclass(frozen=True, eq=False)
class StaticProblem:
    """The QPs of all frames.

    Attributes
    ----------
    a_eq
        ``(n_frames, n_eq, n_x)`` equality matrices ``Zᵀ[L, K1ᵀ]``.
    b_eq
        ``(n_frames, n_eq)`` right-hand sides ``Zᵀ(G·Q̈ − P − R)``, N (generalised).
    weights
        ``(n_x,)`` diagonal of W.
    lower, upper
        ``(n_x,)`` bounds (``±inf`` where free), N.
    n_lines
        Number of musculo-tendon unknowns (the first ``n_lines`` entries of X).
    force_names
        Constraint row names of the λ1 unknowns (the last entries of X).
    cubic
        ``(n_lines,)`` coefficients κ of the muscle term Σ κ·f³ that replaces the
        quadratic one (``activation3``; ``weights`` then holds the quadratic
        ``activation2`` weights of the warm start), or None: the problem is a QP.
    max_force_n
        ``(n_lines,)`` maximal isometric force of each line, N (None with ``lines``).
    """

    a_eq: NDArray[np.float64]
    b_eq: NDArray[np.float64]
    weights: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    n_lines: int
    force_names: tuple[str, ...]
    cubic: NDArray[np.float64] | None = None
    max_force_n: NDArray[np.float64] | None = None

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.a_eq.shape[0])


def muscle_cost_terms(
    cost: str,
    max_force_n: NDArray[np.float64] | None,
    line_muscle_index: NDArray[np.intp] | None,
    muscle_weight: float = 1.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """The muscle term of the cost: quadratic weights per line and cubic coefficients.

    With ``φ_l = F_max,l / Σ_{k∈m(l)} F_max,k`` the line's share of its muscle's strength
    and ``a_l = f_l / F_max,l`` its activation:

    - ``lines``: ``½ Σ_l f_l²`` (the paper, METHOD.md §6): a muscle drawn with n
      identical lines costs F²/n, so muscles with many lines are cheap.
    - ``muscle``: ``½ Σ_l f_l² / φ_l``. A muscle whose lines share its force F in
      proportion to their strength costs ½F² whatever its number of lines (the minimum
      over such splits); a one-line muscle costs what it costs with ``lines``, so the
      term keeps the paper's unit (N²) and scale.
    - ``activation2``: ``½ S² Σ_l φ_l a_l²``: with the lines of a muscle at one
      activation a it is ½ S² a² per muscle, whatever its lines. The scale
      ``S² = Σ_m F_max,m² / n_muscles`` (N², over the muscles' strengths, so that it too
      is independent of the lines) makes a uniform activation a of every muscle cost
      ½ Σ_m (a·F_max,m)², what ``muscle`` charges for the same forces (and ``lines`` for
      one-line muscles), so the joint forces' weights (1e-6, 1, 2, 4) weigh against the
      muscles as in the paper. σ cancels out.
    - ``activation3``: ``½ S² Σ_l φ_l a_l³`` with the same S: equal to ``activation2``'s
      at full activation (a = 1), smaller below it. Returned as coefficients
      ``κ_l = ½ S² φ_l / F_max,l³`` (N⁻¹) of ``Σ κ_l f_l³``; the quadratic weights are
      ``activation2``'s (the warm start of :func:`musclecontrib.qp_cubic.solve_cubic`).

    Parameters
    ----------
    cost
        One of :data:`MUSCLE_COSTS`.
    max_force_n
        ``(n_lines,)`` maximal isometric force per line, N
        (:func:`musclecontrib.model.muscles.strength.line_max_isometric_force_n`);
        needed for every cost but ``lines``.
    line_muscle_index
        ``(n_lines,)`` muscle of each line (``MuscleGeometry.line_muscle_index``).
    muscle_weight
        Factor on the whole muscle term (``OptimisationSettings.muscle_weight``).

    Returns
    -------
    weights, cubic
        ``(n_lines,)`` quadratic weights of ½ Σ w f², and the ``(n_lines,)`` cubic
        coefficients (``activation3``) or None.
    """
    if cost not in MUSCLE_COSTS:
        raise MuscleContribError(f"unknown muscle cost {cost!r}; expected one of {', '.join(MUSCLE_COSTS)}")
    if cost == "lines":
        n = None if max_force_n is None else np.asarray(max_force_n).size
        return np.full(n if n is not None else 0, float(muscle_weight)), None
    if max_force_n is None or line_muscle_index is None:
        raise MuscleContribError(f"muscle cost {cost!r} needs each line's maximal isometric force and muscle")
    from musclecontrib.model.muscles.strength import line_strength_shares

    fmax = np.asarray(max_force_n, dtype=float)
    share = line_strength_shares(fmax, np.asarray(line_muscle_index, dtype=np.intp))
    if cost == "muscle":
        return float(muscle_weight) / share, None
    muscle_fmax = np.bincount(np.asarray(line_muscle_index, dtype=np.intp), weights=fmax)
    muscle_fmax = muscle_fmax[muscle_fmax > 0]
    scale2 = float(np.sum(muscle_fmax**2)) / muscle_fmax.size
    weights = float(muscle_weight) * scale2 * share / fmax**2
    if cost == "activation2":
        return weights, None
    return weights, float(muscle_weight) * 0.5 * scale2 * share / fmax**3


def build_problem(
    lever_arms: NDArray[np.float64],
    k1: NDArray[np.float64],
    z: NDArray[np.float64],
    mass_matrix: NDArray[np.float64],
    qddot: NDArray[np.float64],
    gravity: NDArray[np.float64],
    ground: NDArray[np.float64],
    force_names: Sequence[str],
    settings: OptimisationSettings | None = None,
    *,
    max_force_n: NDArray[np.float64] | None = None,
    line_muscle_index: NDArray[np.intp] | None = None,
) -> StaticProblem:
    """Assemble the per-frame QPs (vectorised over frames).

    Parameters
    ----------
    lever_arms
        ``L``, ``(n_frames, 48, n_lines)``.
    k1
        ``(n_frames, n_forces, 48)`` rows of K of the forces of interest.
    z
        ``(n_frames, 48, n_eq)`` orthonormal basis of null(K2).
    mass_matrix
        ``G``, ``(48, 48)``.
    qddot
        ``(n_frames, 48)`` generalised accelerations, m/s².
    gravity
        ``P``, ``(48,)`` or ``(n_frames, 48)``, N.
    ground
        ``R``, ``(n_frames, 48)``, N.
    force_names
        Row names of ``k1``.
    settings
        Weights, bounds and the muscle cost.
    max_force_n, line_muscle_index
        ``(n_lines,)`` each line's maximal isometric force (N) and muscle: needed by
        every ``muscle_cost`` but ``lines`` (:func:`muscle_cost_terms`).
    """
    settings = settings or OptimisationSettings()
    force_names = tuple(force_names)
    unknown = [name for name in force_names if name not in settings.force_weights]
    if unknown:
        raise MuscleContribError(f"static optimisation: no weight for the forces {', '.join(unknown)}")
    n_lines = lever_arms.shape[2]
    zt = np.swapaxes(z, 1, 2)
    # Zᵀ·[L, K1ᵀ] written block by block into A (the same products, without the
    # concatenated copy of [L, K1ᵀ]).
    a_eq = np.empty((zt.shape[0], zt.shape[1], n_lines + k1.shape[1]))
    np.matmul(zt, lever_arms, out=a_eq[:, :, :n_lines])
    np.matmul(zt, np.swapaxes(k1, 1, 2), out=a_eq[:, :, n_lines:])
    rhs = qddot @ mass_matrix.T - gravity - ground
    b_eq = np.einsum("fij,fj->fi", zt, rhs)
    if settings.muscle_cost == "lines":
        muscle, cubic = np.full(n_lines, settings.muscle_weight), None
    else:
        for name, value in (("max_force_n", max_force_n), ("line_muscle_index", line_muscle_index)):
            if value is None or np.asarray(value).shape != (n_lines,):
                raise MuscleContribError(
                    f"static optimisation: muscle cost {settings.muscle_cost!r} needs {name} of the {n_lines} lines"
                )
        muscle, cubic = muscle_cost_terms(settings.muscle_cost, max_force_n, line_muscle_index, settings.muscle_weight)
    weights = np.concatenate([muscle, [settings.force_weights[n] for n in force_names]])
    lower = np.concatenate(
        [np.zeros(n_lines), [0.0 if n in settings.nonnegative_forces else -np.inf for n in force_names]]
    )
    upper = np.full(lower.shape, np.inf)
    strength = None if max_force_n is None else np.asarray(max_force_n, dtype=float)
    return StaticProblem(a_eq, b_eq, weights, lower, upper, n_lines, force_names, cubic, strength)
