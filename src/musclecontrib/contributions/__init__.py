"""Individual contributions to the ground reaction and to the joint contact, ligament and
bone forces (METHOD.md §7, Moissenet et al. 2017 after Lin et al. 2011).

By topic:

- :mod:`~musclecontrib.contributions.metric`: the settings and the metric of the weighted
  pseudo-inverse (N·m, the authors' ``B*``, moments over a subject length, Gauss);
- :mod:`~musclecontrib.contributions.pseudo_inverse`: rank-certified pseudo-inverses,
  one per frame (QR and a triangular solve);
- :mod:`~musclecontrib.contributions.solution_operator`: the solution operator of
  METHOD.md §7 steps 1–2 on the computed frames, and the support direction of the
  remainder;
- :mod:`~musclecontrib.contributions.core`: the shares of every line of action, of
  gravity and of the motion remainder, frame by frame (formulas there);
- :mod:`~musclecontrib.contributions.diagnostics`: closure, remainder, cancellation;
- :mod:`~musclecontrib.contributions.ranking`: muscles, mean cycles, top contributors.

Every public name is importable from ``musclecontrib.contributions``.
"""

from musclecontrib.contributions.core import (
    GRAVITY,
    MOTION,
    Contributions,
    compute_contributions,
    contribution_accelerations,
)
from musclecontrib.contributions.diagnostics import cancellation_ratios, closure_errors
from musclecontrib.contributions.metric import (
    DEFAULT_METRIC,
    METRICS,
    ContributionSettings,
    MetricFactors,
    metric_factors,
    metric_lengths,
    weight_matrix,
)
from musclecontrib.contributions.ranking import (
    RANKING_FLOOR_BW,
    cycle_curves,
    mean_cycle,
    muscle_contributions,
    pool_contributions,
    ranking_scale,
    top_contributors,
)
from musclecontrib.contributions.solution_operator import (
    ContributionOperator,
    contribution_operator,
    support_direction,
    support_wrench,
)

__all__ = [
    "DEFAULT_METRIC",
    "GRAVITY",
    "METRICS",
    "MOTION",
    "RANKING_FLOOR_BW",
    "ContributionOperator",
    "ContributionSettings",
    "Contributions",
    "MetricFactors",
    "cancellation_ratios",
    "closure_errors",
    "compute_contributions",
    "contribution_accelerations",
    "contribution_operator",
    "cycle_curves",
    "mean_cycle",
    "metric_factors",
    "metric_lengths",
    "muscle_contributions",
    "pool_contributions",
    "ranking_scale",
    "support_direction",
    "support_wrench",
    "top_contributors",
    "weight_matrix",
]
