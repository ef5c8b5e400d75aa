"""View-selection planners (greedy / HiGHS max coverage and set cover) and view sequencing (GTSP)."""

from vpdrake.planning.sequencing import Sequence, order_views, travel_time, travel_time_matrix
from vpdrake.planning.set_cover import (
    CoverPlan,
    InfeasibleTargetError,
    coverable_area,
    coverage_curve,
    covered_area,
    greedy_max_coverage,
    ilp_max_coverage,
    ilp_set_cover,
    merge_identical_rows,
    plan_views,
)

__all__ = [
    "CoverPlan",
    "InfeasibleTargetError",
    "Sequence",
    "coverable_area",
    "coverage_curve",
    "covered_area",
    "greedy_max_coverage",
    "ilp_max_coverage",
    "ilp_set_cover",
    "merge_identical_rows",
    "order_views",
    "plan_views",
    "travel_time",
    "travel_time_matrix",
]
