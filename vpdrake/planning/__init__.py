"""View-selection planners (greedy / HiGHS max coverage and set cover) and view sequencing (GTSP)."""

from vpdrake.planning.sequencing import Sequence, order_views
from vpdrake.planning.cover_plan import (
    CoverPlan,
    InfeasibleTargetError,
    coverable_area,
    coverage_curve,
    covered_area,
    merge_identical_rows,
)
from vpdrake.planning.greedy import greedy_max_coverage
from vpdrake.planning.selection import plan_views, select_views

__all__ = [
    "CoverPlan",
    "InfeasibleTargetError",
    "Sequence",
    "coverable_area",
    "coverage_curve",
    "covered_area",
    "greedy_max_coverage",
    "merge_identical_rows",
    "order_views",
    "plan_views",
    "select_views",
]
