"""The metric of the contributions' weighted pseudo-inverse (METHOD.md §7 step 1).

Every contributor's share ``x_c = [W_c; Y_c]`` (ground wrench at the CoP, then the
inertial wrench of foot, shank, patella and thigh at their CoM, 30 values) is the
solution of ``A·x_c = Z_Kᵀb_c`` that is *smallest* in some norm. The norm is the
method's choice and decides most of what the shares say (docs/contribution_metric.md).
Here it is written, frame by frame, through coordinates ``y`` with

    x = N·y,   N = T·S⁻¹   (block-diagonal: the reaction, then each segment),

and the share is the solution of least ``‖y‖``: ``x_c = N·(A·N)⁺·Z_Kᵀb_c``, i.e. the
one that minimises ``xᵀQx`` with ``Q = (N·Nᵀ)⁻¹ = T⁻ᵀS²T⁻¹``. ``T`` says what the
coordinates are (the moment itself, the moment over a length, the authors' ``B*``
coordinates, …) and ``S`` how much each costs (the reaction weight ``s_r`` on the
reaction's). The metrics (:data:`METRICS`):

``"newton_metre"``
    ``T = I``: forces in N and moments in N·m are added as equals (the paper as
    written; the package's default before issue 14). Not invariant under a change of
    the unit of length: in mm every moment costs 10⁶ times more.
``"authors_bstar"``
    The authors' public code (``computeContributions_Delp_U_Ankle.m``): each moment
    unknown is ``M = B*·t`` with ``B* = [w×u, u×v, −v×w]`` (``v = rP − rD``) of its
    segment, and ``t`` is weighted. ``u``, ``w`` are unit vectors and ``|v| = L``, so
    ``t₁`` is a moment (N·m) and ``t₂``, ``t₃`` are forces (N): two of the three
    coordinates are consistent, the first is not (not invariant either). The inertial
    wrenches use their own segment's ``B*``, as the authors. For the ground reaction
    the authors use a "force-plate segment" (in the kinematics code we read:
    ``u = w =`` lab X, ``rP`` = CoP, ``rD`` = lab origin), whose ``B*`` has rank 1 (its
    first column is ``w×u = 0`` and the other two are both ``X × r_CoP``) and depends on
    where the lab origin is; here the ground moment uses the ``B*`` of the foot, the
    segment it acts on (a deviation, stated).
``"subject_length"``
    Dimensionally consistent: every moment is divided by a length of the subject —
    the ground moment by the foot's length ``L_foot`` (ankle centre to the metatarsal
    heads), each inertial moment by its segment's length ``L_i`` — so every
    coordinate is a force (N) and the norm does not depend on the unit of length.
``"gyration_radius"``
    As ``"subject_length"``, with each inertial moment divided by its segment's radius
    of gyration ``k_i = √(tr I_C / 2m_i)`` (the RMS distance of its mass from its CoM)
    instead of its length.
``"gauss"``
    Gauss's principle of least constraint: the inertial wrenches are costed by the
    acceleration energy they produce, ``Σ_i |F_i|²/m_i + M_iᵀ I_C,i⁻¹ M_i``
    (``F_i = m_i a_C,i``, ``M_i = I_C,i·α_i`` up to the gyroscopic term), the natural
    metric of the mass matrix; the ground wrench, which acts on the foot, is costed as
    a wrench on the foot, ``s_r²(|F|² + |M/L_foot|²)/m_foot``. Invariant under a
    change of the unit of length (both terms are N²/kg).

``length_factor`` multiplies the subject's lengths of the consistent metrics (1: the
subject's own; other values only for the sensitivity sweep). Units: N, m, kg.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musclecontrib.dynamics import DEFAULT_RANK_RTOL
from musclecontrib.errors import MuscleContribError
from musclecontrib.model.segments import (
    DYNAMIC_SEGMENTS,
    RD,
    RP,
    U,
    W,
    scs_axes,
    segment_slice,
)

if TYPE_CHECKING:
    from musclecontrib.model.inertia import SegmentInertia
    from musclecontrib.model.joints import LowerLimbModel

__all__ = [
    "DEFAULT_METRIC",
    "METRICS",
    "ContributionSettings",
    "MetricFactors",
    "metric_factors",
    "metric_lengths",
    "weight_matrix",
]

Metric = Literal["newton_metre", "authors_bstar", "subject_length", "gyration_radius", "gauss"]
#: The metrics of the weighted pseudo-inverse (module docstring).
METRICS: tuple[str, ...] = ("newton_metre", "authors_bstar", "subject_length", "gyration_radius", "gauss")
#: The default metric; docs/contribution_metric.md gives the measurements that chose it.
DEFAULT_METRIC: Metric = "subject_length"
#: Metrics whose norm does not depend on the unit of length.
CONSISTENT_METRICS: tuple[str, ...] = ("subject_length", "gyration_radius", "gauss")

ReactionColumns = Literal["all", "all_but_free_moment", "all_but_sixth"]
REACTION_COLUMNS: tuple[str, ...] = ("all", "all_but_free_moment", "all_but_sixth")

_N_WRENCH = 6
_N_INERTIAL = 6 * len(DYNAMIC_SEGMENTS)


@dataclass(frozen=True)
class ContributionSettings:
    """Settings of the contribution analysis (METHOD.md §7).

    Attributes
    ----------
    reaction_weight
        ``s_r``: weight of the ground-reaction coordinates in the weighted
        pseudo-inverse (the inertial-wrench coordinates have weight 1). The authors use
        1e-2.
    reaction_columns
        ``"all"`` (default, the paper): all six reaction coordinates weighted by
        ``reaction_weight``. ``"all_but_free_moment"``: the moment about the vertical
        through the CoP keeps weight 1 (not with ``"authors_bstar"``, whose coordinates
        do not include it). ``"all_but_sixth"``: the sixth coordinate of the metric
        (the lab Z moment for ``"newton_metre"``, ``t₃`` for ``"authors_bstar"``) keeps
        weight 1, as the authors' later code does (core module docstring).
    metric
        The norm of the shares, one of :data:`METRICS` (module docstring).
    length_factor
        Multiplies the subject lengths of the consistent metrics (1: the subject's
        own; other values for sensitivity analyses only).
    rank_rtol
        Relative singular-value tolerance of the rank checks of ``A·N``, ``K1·Z``
        and ``ZᵀK1ᵀ``.
    """

    reaction_weight: float = 1e-2
    reaction_columns: ReactionColumns = "all"
    metric: Metric = DEFAULT_METRIC
    length_factor: float = 1.0
    rank_rtol: float = DEFAULT_RANK_RTOL

    def __post_init__(self) -> None:
        for label, value in (("reaction_weight", self.reaction_weight), ("length_factor", self.length_factor)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise MuscleContribError(f"contributions: {label} must be a positive number, got {value!r}")
        if self.reaction_columns not in REACTION_COLUMNS:
            raise MuscleContribError(
                f"contributions: reaction_columns must be one of {', '.join(REACTION_COLUMNS)}, "
                f"got {self.reaction_columns!r}"
            )
        if self.metric not in METRICS:
            raise MuscleContribError(f"contributions: metric must be one of {', '.join(METRICS)}, got {self.metric!r}")
        if self.metric == "authors_bstar" and self.reaction_columns == "all_but_free_moment":
            raise MuscleContribError(
                "contributions: reaction_columns='all_but_free_moment' needs a metric whose coordinates include "
                "the moment (not 'authors_bstar': use 'all' or 'all_but_sixth')"
            )
        if not 0.0 < self.rank_rtol < 1.0:
            raise MuscleContribError(f"contributions: rank_rtol must lie in (0, 1), got {self.rank_rtol!r}")

    @property
    def free_moment_weight(self) -> float:
        """Weight of the vertical-moment coordinate (``"all_but_free_moment"``: 1)."""
        return 1.0 if self.reaction_columns == "all_but_free_moment" else float(self.reaction_weight)

    @property
    def length_invariant(self) -> bool:
        """The metric's norm does not depend on the unit of length."""
        return self.metric in CONSISTENT_METRICS

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return asdict(self)


def _unit(vertical: ArrayLike) -> NDArray[np.float64]:
    e = np.asarray(vertical, dtype=float).reshape(-1)
    norm = float(np.linalg.norm(e)) if e.shape == (3,) else 0.0
    if not np.isfinite(norm) or norm == 0.0:
        raise MuscleContribError(f"contributions: the vertical must be a non-zero 3-vector, got {vertical!r}")
    return e / norm


def _reaction_weights(settings: ContributionSettings, vertical: ArrayLike) -> NDArray[np.float64]:
    """``S_r`` (6×6): weights of the reaction's coordinates."""
    s_r = float(settings.reaction_weight)
    s = s_r * np.eye(_N_WRENCH)
    if settings.reaction_columns == "all_but_free_moment":
        e = _unit(vertical)
        s[3:, 3:] = s_r * (np.eye(3) - np.outer(e, e)) + np.outer(e, e)
    elif settings.reaction_columns == "all_but_sixth":
        s[5, 5] = 1.0
    return s


def weight_matrix(settings: ContributionSettings, vertical: ArrayLike) -> NDArray[np.float64]:
    """``S`` (30×30): the weights of the coordinates ``y`` (module docstring).

    For ``"newton_metre"`` the coordinates are ``x = [W; Y]`` itself. The reaction
    block is ``s_r·I`` (``"all"``), ``s_v·e·eᵀ + s_r(I − e·eᵀ)`` on the moment
    (``"all_but_free_moment"``, ``e`` the upward vertical) or ``s_r`` but 1 on the
    sixth coordinate (``"all_but_sixth"``); the inertial block is the identity.

    Parameters
    ----------
    settings
        Reaction weight and column choice.
    vertical
        ``(3,)`` upward vertical of the lab (normalised here).

    Returns
    -------
    ndarray
        ``(30, 30)`` symmetric positive definite.
    """
    s = np.eye(_N_WRENCH + _N_INERTIAL)
    s[:_N_WRENCH, :_N_WRENCH] = _reaction_weights(settings, vertical)
    return s


def metric_lengths(model: LowerLimbModel, inertia: Mapping[str, SegmentInertia]) -> dict[str, dict[str, float]]:
    """The subject's lengths used by the consistent metrics, m.

    Returns
    -------
    dict
        ``{"length": {segment: L}, "gyration_radius": {segment: k}}`` for the dynamic
        segments, ``L = |rP − rD|`` and ``k = √(tr I_C / 2m)`` (0 for a point mass).
    """
    lengths = {name: float(model.segments[name].length_m) for name in DYNAMIC_SEGMENTS}
    gyration = {}
    for name in DYNAMIC_SEGMENTS:
        m = float(inertia[name].mass_kg)
        ic = np.asarray(inertia[name].inertia_com_scs_kgm2, dtype=float)
        gyration[name] = float(np.sqrt(max(np.trace(ic), 0.0) / (2.0 * m)))
    return {"length": lengths, "gyration_radius": gyration}


@dataclass(frozen=True, eq=False)
class MetricFactors:
    """The metric on ``m`` frames.

    Attributes
    ----------
    n
        ``(m, 30, 30)`` ``N = T·S⁻¹`` (block-diagonal): ``x = N·y``.
    reaction_metric
        ``(m, 6, 6)`` ``Q_r``, the reaction block of ``Q = (N·Nᵀ)⁻¹``
        (``‖y‖² = xᵀQx``).
    """

    n: NDArray[np.float64]
    reaction_metric: NDArray[np.float64]


def _b_star(q_segment: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(m, 3, 3)`` ``B* = [w×u, u×v, −v×w]`` (columns), ``v = rP − rD``."""
    u, v, w = q_segment[:, U], q_segment[:, RP] - q_segment[:, RD], q_segment[:, W]
    return np.stack([np.cross(w, u), np.cross(u, v), -np.cross(v, w)], axis=-1)


def metric_factors(
    settings: ContributionSettings,
    q: ArrayLike,
    model: LowerLimbModel,
    inertia: Mapping[str, SegmentInertia],
    vertical: ArrayLike,
) -> MetricFactors:
    """The metric's ``N`` and ``Q_r`` on each frame (module docstring).

    Parameters
    ----------
    settings
        Metric, weights and length factor.
    q
        ``(m, 48)`` natural coordinates of the frames, m.
    model, inertia
        The subject's segments and inertial parameters (lengths, masses, inertia).
    vertical
        ``(3,)`` upward vertical of the lab.

    Returns
    -------
    MetricFactors
    """
    qq = np.asarray(q, dtype=float).reshape(-1, 12 * len(DYNAMIC_SEGMENTS))
    m = qq.shape[0]
    metric = settings.metric
    lengths = metric_lengths(model, inertia)
    factor = float(settings.length_factor)
    foot_length = factor * lengths["length"]["foot"]
    t = np.zeros((m, _N_WRENCH + _N_INERTIAL, _N_WRENCH + _N_INERTIAL))
    eye3 = np.eye(3)
    # Reaction: x_r = T_r·t_r.
    t[:, :3, :3] = eye3
    if metric == "newton_metre":
        t[:, 3:6, 3:6] = eye3
    elif metric == "authors_bstar":
        t[:, 3:6, 3:6] = _b_star(qq[:, segment_slice("foot")])
    else:
        t[:, 3:6, 3:6] = foot_length * eye3
    if metric == "gauss":
        t[:, :6, :6] *= np.sqrt(float(inertia["foot"].mass_kg))
    # Inertial wrenches, segment by segment.
    for k, name in enumerate(DYNAMIC_SEGMENTS):
        f_sl, m_sl = slice(6 + 6 * k, 9 + 6 * k), slice(9 + 6 * k, 12 + 6 * k)
        mass = float(inertia[name].mass_kg)
        length = factor * lengths["length"][name]
        gyration = factor * lengths["gyration_radius"][name]
        t[:, f_sl, f_sl] = eye3
        if metric == "newton_metre":
            t[:, m_sl, m_sl] = eye3
        elif metric == "authors_bstar":
            t[:, m_sl, m_sl] = _b_star(qq[:, segment_slice(name)])
        elif metric == "subject_length":
            t[:, m_sl, m_sl] = length * eye3
        elif metric == "gyration_radius":
            # A point mass (no moment columns in LG) keeps its length: any scale does.
            t[:, m_sl, m_sl] = (gyration if gyration > 0 else length) * eye3
        else:  # gauss: Q_i = diag(I/m, I_C⁻¹) ⇒ T_i = diag(√m·I, I_C^½) (lab frame)
            t[:, f_sl, f_sl] = np.sqrt(mass) * eye3
            ic = factor**2 * np.asarray(inertia[name].inertia_com_scs_kgm2, dtype=float)
            if np.any(ic):
                evals, evecs = np.linalg.eigh(0.5 * (ic + ic.T))
                root = (evecs * np.sqrt(np.clip(evals, 0.0, None))) @ evecs.T
                rot = scs_axes(qq[:, segment_slice(name)], model.segments[name])
                t[:, m_sl, m_sl] = rot @ root @ np.swapaxes(rot, 1, 2)
            else:
                t[:, m_sl, m_sl] = np.sqrt(mass) * length * eye3
    s_inv = np.linalg.inv(weight_matrix(settings, vertical))
    n = t @ s_inv
    n_r = n[:, :_N_WRENCH, :_N_WRENCH]
    n_r_inv = np.linalg.inv(n_r)
    return MetricFactors(n=n, reaction_metric=np.swapaxes(n_r_inv, 1, 2) @ n_r_inv)
