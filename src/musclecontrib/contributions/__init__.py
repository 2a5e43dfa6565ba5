"""Individual contributions to the ground reaction and to the joint contact, ligament and
bone forces (METHOD.md §7, Moissenet et al. 2017 after Lin et al. 2011).

By topic:

- :mod:`~musclecontrib.contributions.metric`: the settings and the metric of the weighted
  pseudo-inverse (N·m, the authors' ``B*``, moments over a subject length, Gauss);
- :mod:`~musclecontrib.contributions.core`: the solution operator and the shares of
  every line of action, of gravity and of the motion remainder (formulas there);
- :mod:`~musclecontrib.contributions.diagnostics`: closure, remainder, cancellation;
- :mod:`~musclecontrib.contributions.ranking`: muscles, mean cycles, top contributors.

Every public name is importable from ``musclecontrib.contributions``.
"""

from musclecontrib.contributions.core import (
    GRAVITY,
    MOTION,
    ContributionOperator,
    Contributions,
    compute_contributions,
    contribution_accelerations,
    contribution_operator,
    support_direction,
    support_wrench,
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
