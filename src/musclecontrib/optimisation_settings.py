"""The static optimisation's settings and the paper's constants (METHOD.md §6).

:class:`OptimisationSettings` (frozen, recorded in every result) chooses the solver,
the weights and bounds of the QP, the muscle term of the cost and the EMG-informed
variant. The constants are the paper's:

Weights (diagonal W, the paper's, METHOD.md §6): 1 for musculo-tendon forces; 1e-6 for
ligament (TiCaL, CaFiL, ACL, PCL, patellar tendon), bone and patellofemoral forces; 1 for
hip and ankle contact; 2 (medial) and 4 (lateral) tibiofemoral contact. Bounds:
``f ≥ 0``; the normal (Y) components of hip and ankle contact, both tibiofemoral
contacts and every ligament ≥ 0; patellofemoral contact and bone forces are free.
:data:`FORCE_LABELS` names the forces of interest in the results; :data:`MUSCLE_COSTS`
and ``SolverName`` list the muscle terms and the solvers that can be chosen.

Every name here is also importable from :mod:`musclecontrib.optimisation`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np

from musclecontrib.errors import MuscleContribError
from musclecontrib.qp_cubic import CUBIC_KKT_TOLERANCE

__all__ = [
    "FORCE_LABELS",
    "MUSCLE_COSTS",
    "PAPER_FORCE_WEIGHTS",
    "PAPER_NONNEGATIVE_FORCES",
    "MuscleCost",
    "OptimisationSettings",
    "SolverName",
]

SolverName = Literal["batched", "daqp", "quadprog", "proxsuite", "clarabel", "slsqp"]

#: The muscle terms of the cost (:func:`~musclecontrib.optimisation_problem.muscle_cost_terms`):
#: ``lines`` is the paper's.
MuscleCost = Literal["lines", "muscle", "activation2", "activation3"]
MUSCLE_COSTS: tuple[str, ...] = ("lines", "muscle", "activation2", "activation3")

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
        The muscle term of the cost
        (:func:`~musclecontrib.optimisation_problem.muscle_cost_terms`): ``"muscle"``
        (default: a muscle costs its squared force however many lines it is drawn with; chosen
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
