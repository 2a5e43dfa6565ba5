"""Static optimisation of musculo-tendon, joint contact, ligament and bone forces
(METHOD.md §6, eqs. (2)–(3) of Moissenet et al. 2017).

Per frame, with ``Z`` an orthonormal basis of null(K2) and the unknowns
``X = [f; λ1]`` (musculo-tendon forces, then the forces of interest):

    Zᵀ(L·f + K1ᵀ·λ1) = Zᵀ(G·Q̈ − P − R),   min ½·XᵀWX,   f ≥ 0, sign bounds on λ1.

Sign convention. The dynamics are written ``G·Q̈ = R + P + L·f + Kᵀλ`` with every
multiplier λ scaled and signed to be a physical force (see
:mod:`musclecontrib.model.joints`), so the K1 term appears with a ``+``; METHOD.md
writes ``−Kᵀλ`` in eq. (1) and ``−K1ᵀλ1`` in eq. (2): the same equations with λ → −λ.

Weights (diagonal W, the paper's, METHOD.md §6): 1 for musculo-tendon forces; 1e-6 for
ligament (TiCaL, CaFiL, ACL, PCL, patellar tendon), bone and patellofemoral forces; 1 for
hip and ankle contact; 2 (medial) and 4 (lateral) tibiofemoral contact. Bounds:
``f ≥ 0``; the normal (Y) components of hip and ankle contact, both tibiofemoral
contacts and every ligament ≥ 0; patellofemoral contact and bone forces are free.

The muscle term (``OptimisationSettings.muscle_cost``, :func:`muscle_cost_terms`,
``docs/muscle_cost.md``): ``lines`` is the paper's Σ f² over the lines of action;
``muscle`` (Σ_l f_l²/φ_l, φ_l the line's share of its muscle's strength), ``activation2``
(Σ_l φ_l (f_l/F_max,l)², scaled) and ``activation3`` (Σ_l φ_l (f_l/F_max,l)³, scaled; not a
QP, solved by :mod:`musclecontrib.qp_cubic`) do not depend on how many lines a muscle is
drawn with. These three deviate from METHOD.md §6 by choice of the user.

The QP is strictly convex and small (≈ 185 unknowns and 24 equalities for TLEM 2.0).
By default all frames are solved at once by a semismooth Newton method on the dual
(:mod:`musclecontrib.qp_batched`, ``docs/qp_solver.md``); a frame it does not verify is
handed to DAQP (a dense dual active-set solver, frame by frame, warm-started from the
previous frame), then to quadprog. The other solvers can be chosen by name; the
benchmark is ``benchmarks/bench_static_optimisation.py``. A frame whose solve fails is
reported with its status and left NaN, never replaced.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import MuscleContribError
from musclecontrib.qp_batched import solve_sequence
from musclecontrib.qp_cubic import CUBIC_KKT_TOLERANCE, solve_cubic

SolverName = Literal["batched", "daqp", "quadprog", "proxsuite", "clarabel", "slsqp"]

#: The muscle terms of the cost (:func:`muscle_cost_terms`): ``lines`` is the paper's.
MuscleCost = Literal["lines", "muscle", "activation2", "activation3"]
MUSCLE_COSTS: tuple[str, ...] = ("lines", "muscle", "activation2", "activation3")

#: Solver of the frames that the batched solver hands over (then ``fallback_solver``).
BATCHED_FALLBACK: SolverName = "daqp"

#: The paper's weights of the forces of interest (METHOD.md §6), by constraint row name.
PAPER_FORCE_WEIGHTS: dict[str, float] = {
    "ankle.contact.x": 1.0,
    "ankle.contact.y": 1.0,
    "ankle.contact.z": 1.0,
    "ankle.tical": 1e-6,
    "ankle.cafil": 1e-6,
    "knee.medial_contact": 2.0,
    "knee.lateral_contact": 4.0,
    "knee.acl": 1e-6,
    "knee.pcl": 1e-6,
    "patellofemoral.hinge.x": 1e-6,
    "patellofemoral.hinge.y": 1e-6,
    "patellofemoral.hinge.z": 1e-6,
    "patellar_tendon": 1e-6,
    "hip.contact.x": 1.0,
    "hip.contact.y": 1.0,
    "hip.contact.z": 1.0,
    "thigh.rigid.vv": 1e-6,
    "patella.rigid.vv": 1e-6,
    "shank.rigid.vv": 1e-6,
}

#: Forces of interest bounded below by zero (compression or tension), METHOD.md §6.
PAPER_NONNEGATIVE_FORCES: tuple[str, ...] = (
    "ankle.contact.y",
    "ankle.tical",
    "ankle.cafil",
    "knee.medial_contact",
    "knee.lateral_contact",
    "knee.acl",
    "knee.pcl",
    "patellar_tendon",
    "hip.contact.y",
)

#: Human-readable names of the forces of interest, for results.
FORCE_LABELS: dict[str, str] = {
    "ankle.contact.x": "ankle_contact_anterior_posterior",
    "ankle.contact.y": "ankle_contact_superior_inferior",
    "ankle.contact.z": "ankle_contact_medial_lateral",
    "ankle.tical": "tical",
    "ankle.cafil": "cafil",
    "knee.medial_contact": "tibiofemoral_medial",
    "knee.lateral_contact": "tibiofemoral_lateral",
    "knee.acl": "acl",
    "knee.pcl": "pcl",
    "patellofemoral.hinge.x": "patellofemoral_anterior_posterior",
    "patellofemoral.hinge.y": "patellofemoral_superior_inferior",
    "patellofemoral.hinge.z": "patellofemoral_medial_lateral",
    "patellar_tendon": "patellar_tendon",
    "hip.contact.x": "hip_contact_anterior_posterior",
    "hip.contact.y": "hip_contact_superior_inferior",
    "hip.contact.z": "hip_contact_medial_lateral",
    "thigh.rigid.vv": "femur_bone",
    "patella.rigid.vv": "patella_bone",
    "shank.rigid.vv": "tibia_bone",
}


@dataclass(frozen=True)
class OptimisationSettings:
    """Settings of the static optimisation (the paper's by default).

    Attributes
    ----------
    solver
        QP solver: ``"batched"`` (default: every frame at once, semismooth Newton on the
        dual with an exact active-set finish, :mod:`musclecontrib.qp_batched`; the frames
        it does not verify go to DAQP, then to ``fallback_solver``; the same solutions as
        DAQP to 1e-6 N at a fraction of its time, ``docs/qp_solver.md``), ``"daqp"``,
        ``"quadprog"``, ``"proxsuite"``, ``"clarabel"`` or ``"slsqp"`` (SciPy; the
        baseline that resembles the authors' SQP).
    muscle_weight
        Weight of every musculo-tendon force in W.
    force_weights
        Weight of each force of interest, by constraint row name.
    nonnegative_forces
        Forces of interest bounded below by zero.
    equality_tolerance_n
        A frame whose equality residual ``max|A·X − b|`` exceeds this is failed, N.
    warm_start
        Start each frame's solve from the previous frame's solution (active set).
    fallback_solver
        Solver tried on a frame where ``solver`` fails (None: no second try). Its
        success is recorded in the frame's status (``"solved by quadprog (daqp: …)"``
        counts as solved); DAQP stalls on a few ill-conditioned frames near toe-off with
        the Delp geometry, where quadprog (Goldfarb–Idnani) converges.
    batched_iterations
        Newton iterations of the batched solver before a frame goes to DAQP.
    handover_tolerance_n
        With ``"batched"``: the equality residual that every accepted solution must reach,
        the batched solver's own and those of the solvers a frame is handed to, N. DAQP
        returns residuals up to 8e-7 N on ill-conditioned frames (cond(B_F·B_Fᵀ) ≈ 2e14,
        ``docs/qp_solver.md``): such a solution is refused with its residual in the status
        and the frame goes on to ``fallback_solver``. If no solver reaches it, the
        solution of smallest residual stands when it meets ``equality_tolerance_n``
        (status ``"solved by <solver> (...)"``); otherwise the frame fails.
    batched_levels
        The batched solver solves every ``2**batched_levels``-th frame cold, then the
        frames between them warm-started from a solved neighbour's active set
        (:func:`musclecontrib.qp_batched.solve_sequence`; 0 when ``warm_start`` is off).
    muscle_cost
        The muscle term of the cost (:func:`muscle_cost_terms`): ``"muscle"`` (default:
        a muscle costs its squared force however many lines it is drawn with; chosen
        on the in-vivo, paper-statement and EMG benchmarks, docs/default_choice.md),
        ``"lines"`` (the paper's Σ f² over lines, METHOD.md §6: preset
        ``moissenet2017``), ``"activation2"`` or ``"activation3"`` (these three
        independent of the number of lines per muscle). A deviation from METHOD.md §6.
    specific_tension_n_per_cm2
        Maximal isometric stress σ that turns TLEM 2.0's PCSA into a line's maximal
        force for ``muscle``, ``activation2`` and ``activation3``
        (:func:`musclecontrib.model.muscles.strength.line_max_isometric_force_n`), N/cm².
    cubic_iterations
        ``activation3``: iterations of the convex solver (:mod:`musclecontrib.qp_cubic`).
    cubic_tolerance
        ``activation3``: a frame is solved when its KKT residual, relative to the size
        of the cost's gradient, is at most this.
    emg_informed
        Let the measured EMG envelopes enter the optimisation (issue 22,
        :mod:`musclecontrib.optimisation_emg`, ``docs/emg_informed.md``): the trial's
        frames are solved together as one sparse QP with a tracking term and one gain
        per measured muscle. Off by default (the paper's static optimisation).
    emg_weight
        Weight of the tracking term relative to the tracked muscles' own cost weight
        (dimensionless; chosen on the Grand Challenge benchmark, ``docs/emg_informed.md``).
    emg_delay_s
        Electromechanical delay: a muscle's force at time t follows its envelope at
        t − delay, s (default 0.05 s, about the 50 ms measured by Cavanagh & Komi 1979,
        Eur J Appl Physiol 42:159–163).
    emg_leave_one_out
        With ``emg_informed``: also solve the QP once per tracked muscle with that muscle
        left out of the tracking, for its concordance with its EMG (the independent check).
    """

    solver: SolverName = "batched"
    muscle_weight: float = 1.0
    force_weights: dict[str, float] = field(default_factory=lambda: dict(PAPER_FORCE_WEIGHTS))
    nonnegative_forces: tuple[str, ...] = PAPER_NONNEGATIVE_FORCES
    equality_tolerance_n: float = 1e-6
    warm_start: bool = True
    fallback_solver: SolverName | None = "quadprog"
    batched_iterations: int = 50
    batched_levels: int = 2
    handover_tolerance_n: float = 1e-9
    muscle_cost: MuscleCost = "muscle"
    specific_tension_n_per_cm2: float = 60.0
    cubic_iterations: int = 200
    cubic_tolerance: float = CUBIC_KKT_TOLERANCE

    emg_informed: bool = False
    emg_weight: float = 1.0
    emg_delay_s: float = 0.05
    emg_leave_one_out: bool = True

    def __post_init__(self) -> None:
        if self.muscle_cost not in MUSCLE_COSTS:
            raise MuscleContribError(
                f"unknown muscle cost {self.muscle_cost!r}; expected one of {', '.join(MUSCLE_COSTS)}"
            )
        if not (np.isfinite(self.specific_tension_n_per_cm2) and self.specific_tension_n_per_cm2 > 0):
            raise MuscleContribError(
                f"specific tension must be a positive number of N/cm², got {self.specific_tension_n_per_cm2!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        out = asdict(self)
        out["nonnegative_forces"] = list(self.nonnegative_forces)
        return out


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


@dataclass(frozen=True, eq=False)
class StaticResult:
    """Solution of the static optimisation.

    Attributes
    ----------
    muscle_forces_n
        ``(n_frames, n_lines)`` musculo-tendon forces, N (NaN on failed frames).
    forces_n
        ``(n_frames, n_forces)`` forces of interest λ1, N (NaN on failed frames).
    force_names
        Row names of ``forces_n``'s columns.
    status
        ``(n_frames,)`` solver status per frame: ``"solved"``, ``"solved by <fallback>
        (<why the first solver failed>)"``, or the reason of the failure.
    iterations
        ``(n_frames,)`` solver iterations.
    equality_residual_n
        ``(n_frames,)`` ``max|A·X − b|``, N.
    solve_time_s
        ``(n_frames,)`` wall time of each solve, s.
    settings
        The settings used.
    """

    muscle_forces_n: NDArray[np.float64]
    forces_n: NDArray[np.float64]
    force_names: tuple[str, ...]
    status: NDArray[np.str_]
    iterations: NDArray[np.int_]
    equality_residual_n: NDArray[np.float64]
    solve_time_s: NDArray[np.float64]
    settings: OptimisationSettings

    @property
    def failed_frames(self) -> NDArray[np.intp]:
        """Indices of the frames whose solve failed."""
        return np.flatnonzero(~np.char.startswith(self.status.astype(str), "solved"))

    @property
    def fallback_frames(self) -> NDArray[np.intp]:
        """Indices of the frames solved by the fallback solver."""
        return np.flatnonzero(np.char.startswith(self.status.astype(str), "solved by"))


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


# ------------------------------------------------------------------------ solvers
class _Solver(ABC):
    """One QP solver: ``solve(a, b, x_start) -> (x, status, iterations)``."""

    def __init__(self, problem: StaticProblem) -> None:
        self.weights = problem.weights
        self.lower = problem.lower
        self.upper = problem.upper
        self.n_x = problem.weights.size

    @abstractmethod
    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        """Solve one frame: ``min ½xᵀWx, a·x = b, bounds``; warm start ``start``."""


class _Daqp(_Solver):
    def __init__(self, problem: StaticProblem) -> None:
        super().__init__(problem)
        import daqp

        self._daqp = daqp
        self.hessian = np.diag(self.weights)
        self.f = np.zeros(self.n_x)
        self.n_eq = problem.a_eq.shape[1]
        self.sense = np.concatenate([np.zeros(self.n_x), np.full(self.n_eq, 5)]).astype(np.int32)
        self.box_upper = np.where(np.isfinite(self.upper), self.upper, 1e30)
        self.box_lower = np.where(np.isfinite(self.lower), self.lower, -1e30)

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        # Equality rows scaled to unit norm: the same solution, better conditioned.
        norm = np.linalg.norm(a, axis=1)
        norm[norm == 0] = 1.0
        a, b = a / norm[:, None], b / norm
        upper = np.concatenate([self.box_upper, b])
        lower = np.concatenate([self.box_lower, b])
        options: dict[str, Any] = {"iter_limit": 5000}
        if start is not None:
            options["primal_start"] = start
        # DAQP writes the active set back into ``sense``: give it a fresh copy each frame
        # (the warm start is the previous frame's primal solution).
        x, _, flag, info = self._daqp.solve(self.hessian, self.f, a, upper, lower, self.sense.copy(), **options)
        return np.asarray(x, dtype=float), "solved" if flag == 1 else f"daqp exit flag {flag}", int(info["iterations"])


class _Quadprog(_Solver):
    def __init__(self, problem: StaticProblem) -> None:
        super().__init__(problem)
        import quadprog

        self._quadprog = quadprog
        self.hessian = np.diag(self.weights)
        self.a_vec = np.zeros(self.n_x)
        self.bounded = np.flatnonzero(np.isfinite(self.lower))
        self.bound_rows = np.eye(self.n_x)[self.bounded]

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        c = np.vstack([a, self.bound_rows]).T
        rhs = np.concatenate([b, self.lower[self.bounded]])
        try:
            x, _, _, iterations, _, _ = self._quadprog.solve_qp(self.hessian, self.a_vec, c, rhs, a.shape[0])
        except ValueError as error:
            return np.full(self.n_x, np.nan), f"quadprog: {error}", 0
        return np.asarray(x), "solved", int(iterations[0])


class _Proxsuite(_Solver):
    def __init__(self, problem: StaticProblem) -> None:
        super().__init__(problem)
        import proxsuite

        self.qp = proxsuite.proxqp.dense.QP(self.n_x, problem.a_eq.shape[1], 0, True)
        self.qp.settings.eps_abs = 1e-10
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.verbose = False
        self.hessian = np.diag(self.weights)
        self.l_box = np.where(np.isfinite(self.lower), self.lower, -1e20)
        self.u_box = np.where(np.isfinite(self.upper), self.upper, 1e20)
        self.started = False
        self._solved = proxsuite.proxqp.PROXQP_SOLVED

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        if not self.started:
            self.qp.init(self.hessian, np.zeros(self.n_x), a, b, None, None, None, self.l_box, self.u_box)
            self.started = True
        else:
            self.qp.update(A=a, b=b)
        if start is not None:
            self.qp.solve(start, None, None)
        else:
            self.qp.solve()
        info = self.qp.results.info
        status = "solved" if info.status == self._solved else f"proxsuite {info.status}"
        return np.array(self.qp.results.x), status, int(info.iter)


class _Clarabel(_Solver):
    def __init__(self, problem: StaticProblem) -> None:
        super().__init__(problem)
        import clarabel
        import scipy.sparse as sparse

        self._clarabel = clarabel
        self._sparse = sparse
        self.p = sparse.diags(self.weights).tocsc()
        self.bounded = np.flatnonzero(np.isfinite(self.lower))
        self.bound_rows = -sparse.eye(self.n_x, format="csr")[self.bounded]
        self.settings = clarabel.DefaultSettings()
        self.settings.verbose = False
        self.settings.tol_gap_abs = 1e-10
        self.settings.tol_gap_rel = 1e-10
        self.settings.tol_feas = 1e-10

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        sparse, clarabel = self._sparse, self._clarabel
        constraint = sparse.vstack([sparse.csr_matrix(a), self.bound_rows]).tocsc()
        rhs = np.concatenate([b, -self.lower[self.bounded]])
        cones = [clarabel.ZeroConeT(a.shape[0]), clarabel.NonnegativeConeT(self.bounded.size)]
        solution = clarabel.DefaultSolver(self.p, np.zeros(self.n_x), constraint, rhs, cones, self.settings).solve()
        status = str(solution.status)
        ok = status.endswith("Solved")
        return np.asarray(solution.x), "solved" if ok else f"clarabel {status}", int(solution.iterations)


class _Slsqp(_Solver):
    """SciPy's SLSQP: a general SQP method, the baseline that resembles the authors'
    MATLAB fmincon SQP (run here to a tight tolerance, not their TolFun 0.1)."""

    def solve(
        self, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int]:
        from scipy.optimize import minimize

        # SLSQP's stopping test is on the objective's value: scale it to order one.
        scale = 1.0 / max(1.0, float(b @ b))
        w = self.weights * scale
        x0 = start if start is not None else np.clip(np.zeros(self.n_x), self.lower, self.upper)
        bounds = [
            (lo if np.isfinite(lo) else None, up if np.isfinite(up) else None)
            for lo, up in zip(self.lower, self.upper, strict=True)
        ]

        def objective(x: NDArray[np.float64]) -> float:
            return 0.5 * float(np.dot(w * x, x))

        def gradient(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return w * x

        def equality(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return a @ x - b

        def equality_jacobian(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return a

        # scipy-stubs type a constraint dict's ``fun`` as scalar-valued; SLSQP takes vector-valued
        # equality constraints (all rows of a·x = b at once), as documented.
        result = minimize(  # type: ignore[call-overload]
            objective,
            x0,
            jac=gradient,
            method="SLSQP",
            bounds=bounds,
            constraints=[{"type": "eq", "fun": equality, "jac": equality_jacobian}],
            options={"ftol": 1e-12, "maxiter": 1000},
        )
        return np.asarray(result.x), "solved" if result.success else f"slsqp: {result.message}", int(result.nit)


_SOLVERS: dict[str, type[_Solver]] = {
    "daqp": _Daqp,
    "quadprog": _Quadprog,
    "proxsuite": _Proxsuite,
    "clarabel": _Clarabel,
    "slsqp": _Slsqp,
}


def available_solvers() -> tuple[str, ...]:
    """Names of the QP solvers that can be chosen."""
    return ("batched", *_SOLVERS)


def solve_problem(
    problem: StaticProblem, settings: OptimisationSettings | None = None, *, progress: Any = None
) -> StaticResult:
    """Solve every frame's problem: the QP (:func:`solve_qp`), or with a cubic muscle
    term (``activation3``) the convex problem by :func:`musclecontrib.qp_cubic.solve_cubic`,
    started from the QP's solution with the quadratic weights and solving each of its
    weighted QPs with :func:`solve_qp` (same solvers and fall-backs)."""
    settings = settings or OptimisationSettings()
    if problem.cubic is None:
        return solve_qp(problem, settings, progress=progress)
    start = solve_qp(problem, settings)
    x0 = np.concatenate([start.muscle_forces_n, start.forces_n], axis=1)

    def weighted_qp(
        a_scaled: NDArray[np.float64], b_frames: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.str_]]:
        sub = StaticProblem(
            a_scaled,
            b_frames,
            np.ones_like(problem.weights),
            problem.lower,
            problem.upper,
            problem.n_lines,
            problem.force_names,
        )
        out = solve_qp(sub, settings)
        ok = np.char.startswith(out.status.astype(str), "solved")
        return np.concatenate([out.muscle_forces_n, out.forces_n], axis=1), ok, out.status

    tic = time.perf_counter()
    if problem.max_force_n is None:
        raise MuscleContribError("static optimisation: the cubic muscle cost needs each line's maximal force")
    cubic = solve_cubic(
        problem.a_eq,
        problem.b_eq,
        problem.weights[problem.n_lines :],
        problem.cubic,
        problem.max_force_n,
        problem.lower,
        problem.upper,
        x0,
        weighted_qp,
        tolerance=settings.cubic_tolerance,
        max_iterations=settings.cubic_iterations,
    )
    elapsed = time.perf_counter() - tic
    status = np.where(np.char.startswith(start.status.astype(str), "solved"), cubic.status, start.status)
    x = np.where(np.char.startswith(status.astype(str), "solved")[:, None], cubic.x, np.nan)
    finite = np.all(np.isfinite(x), axis=1)
    residual = np.full(problem.n_frames, np.nan)
    residual[finite] = np.max(
        np.abs(np.einsum("fij,fj->fi", problem.a_eq[finite], x[finite]) - problem.b_eq[finite]), axis=1
    )
    if progress is not None:
        progress(problem.n_frames, problem.n_frames)
    return StaticResult(
        muscle_forces_n=x[:, : problem.n_lines],
        forces_n=x[:, problem.n_lines :],
        force_names=problem.force_names,
        status=status.astype(str),
        iterations=start.iterations + cubic.iterations,
        equality_residual_n=residual,
        solve_time_s=start.solve_time_s + elapsed / max(problem.n_frames, 1),
        settings=settings,
    )


def solve_qp(
    problem: StaticProblem, settings: OptimisationSettings | None = None, *, progress: Any = None
) -> StaticResult:
    """Solve every frame's QP (the quadratic weights; ``problem.cubic`` is not used).

    ``"batched"`` solves all finite frames at once (:func:`musclecontrib.qp_batched.solve_sequence`,
    each frame's ``solve_time_s`` is an equal share of the call) and hands the frames it
    does not verify to DAQP, then ``fallback_solver``; the other solvers go frame by
    frame, warm-started from the previous solution, then ``fallback_solver``.

    Parameters
    ----------
    problem
        From :func:`build_problem`.
    settings
        Solver choice and tolerances.
    progress
        Optional callable ``progress(frames_done, frames_total)`` called after each frame
        solved one by one (with ``"batched"``: after the batch, and after each frame
        handed over).

    Returns
    -------
    StaticResult
        Failed frames (solver failure, non-finite data, or an equality residual above
        the tolerance) are NaN and reported in ``status``.
    """
    settings = settings or OptimisationSettings()
    for name in (settings.solver, settings.fallback_solver):
        if name is not None and name not in available_solvers():
            raise MuscleContribError(f"unknown QP solver {name!r}; available: {', '.join(available_solvers())}")
    n, n_x = problem.n_frames, problem.weights.size
    x = np.full((n, n_x), np.nan)
    status = np.full(n, "non-finite input", dtype=object)
    iterations = np.zeros(n, dtype=int)
    residual = np.full(n, np.nan)
    times = np.zeros(n)
    tolerance = settings.handover_tolerance_n if settings.solver == "batched" else settings.equality_tolerance_n
    finite = np.all(np.isfinite(problem.a_eq), axis=(1, 2)) & np.all(np.isfinite(problem.b_eq), axis=1)
    first: SolverName = settings.solver
    chain: list[SolverName | None] = [settings.fallback_solver]
    if settings.solver == "batched":
        # Every finite frame at once; its time is shared equally among them.
        tic = time.perf_counter()
        frames = np.flatnonzero(finite)
        every = frames.size == n  # no copy of the stack then
        batch = solve_sequence(
            problem.a_eq if every else problem.a_eq[frames],
            problem.b_eq if every else problem.b_eq[frames],
            problem.weights,
            problem.lower,
            problem.upper,
            levels=settings.batched_levels if settings.warm_start else 0,
            max_iterations=settings.batched_iterations,
        )
        times[frames] = (time.perf_counter() - tic) / max(frames.size, 1)
        ok = frames[batch.solved]
        x[ok] = batch.x[batch.solved]
        iterations[frames] = batch.iterations
        a_ok = problem.a_eq if ok.size == n else problem.a_eq[ok]
        residual[ok] = np.max(np.abs(np.einsum("fij,fj->fi", a_ok, x[ok]) - problem.b_eq[ok]), axis=1)
        status[ok] = "solved"
        high = ok[residual[ok] > tolerance]
        for k in high:
            status[k] = f"equality residual {residual[k]:.2e} N above {tolerance:.0e} N"
        x[high] = np.nan
        status[frames[~batch.solved]] = batch.reason[~batch.solved]
        first, chain = BATCHED_FALLBACK, [settings.fallback_solver]
        todo = np.zeros(n, dtype=bool)
        todo[frames] = True
        todo[ok] = False
        todo[high] = True
    else:
        todo = finite.copy()
    order = [name for name in dict.fromkeys([first, *chain]) if name is not None]
    solvers = {name: _SOLVERS[name](problem) for name in order} if todo.any() else {}

    def attempt(
        chosen: _Solver, a: NDArray[np.float64], b: NDArray[np.float64], start: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], str, int, float]:
        xk, word, its = chosen.solve(a, b, start)
        if settings.solver == "batched":
            # Hand-over: bounds made exact as in the batched solutions (DAQP and quadprog
            # leave violations of 1e-13 to 1e-10 N); the residual is checked after.
            xk = np.clip(xk, problem.lower, problem.upper)
        res = float(np.max(np.abs(a @ xk - b))) if np.all(np.isfinite(xk)) else np.inf
        if word == "solved" and res > tolerance:
            word = f"equality residual {res:.2e} N above {tolerance:.0e} N"
        return xk, word, its, res

    # Warm start: the previous frame's solution, where it was solved. The batched solver
    # leaves only the frames it handed over to this loop.
    batched = settings.solver == "batched"
    for k in np.flatnonzero(todo) if batched else range(n):
        if todo[k]:
            a, b = problem.a_eq[k], problem.b_eq[k]
            solved_before = k > 0 and str(status[k - 1]).startswith("solved")
            start = x[k - 1] if settings.warm_start and solved_before else None
            tic = time.perf_counter()
            # Each solver of the chain in turn until one solves the frame; the
            # reasons of the earlier ones are kept in the status.
            failures = [] if first == settings.solver else [f"{settings.solver}: {status[k].removeprefix('batched: ')}"]
            best: tuple[float, SolverName, NDArray[np.float64]] | None = None
            for index, name in enumerate(order):
                xk, word, its, res = attempt(solvers[name], a, b, start if index == 0 else None)
                iterations[k] += its
                if word == "solved":
                    break
                failures.append(f"{name}: {word}")
                if word.startswith("equality residual") and (best is None or res < best[0]):
                    best = (res, name, xk)
            if word != "solved" and best is not None and best[0] <= settings.equality_tolerance_n:
                # No solver reached the hand-over tolerance, but one meets the failure
                # criterion of the settings (equality_tolerance_n): its solution stands.
                res, name, xk = best
                word = "solved"
            times[k] += time.perf_counter() - tic
            residual[k] = res
            if word == "solved":
                status[k] = f"solved by {name} ({'; '.join(failures)})" if failures else "solved"
                x[k] = xk
            else:
                status[k] = "; ".join(failures)
        if progress is not None:
            progress(k + 1, n)
    if progress is not None and batched and n and not todo[n - 1]:
        progress(n, n)
    return StaticResult(
        muscle_forces_n=x[:, : problem.n_lines],
        forces_n=x[:, problem.n_lines :],
        force_names=problem.force_names,
        status=status.astype(str),
        iterations=iterations,
        equality_residual_n=residual,
        solve_time_s=times,
        settings=settings,
    )
