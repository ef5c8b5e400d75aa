"""View selection, one driver for both objectives: k views of most coverage, or fewest views reaching a target.

"greedy" is the lazy greedy plan with its proven bound. "ilp" goes on from it: merge identical
visibility rows (what makes the MIPs tractable at 20k-60k samples), polish the greedy start by swap
local search, run the HiGHS MIP from it (in a worker process for large models, so the time limit
holds), and meanwhile tighten a Lagrangian bound. Every reported bound is proven; the gap is
measured against the tightest one. Greedy runs once per call.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from vpdrake.planning.bounds import CoverageDual, max_coverage_dual, online_bound, set_cover_dual
from vpdrake.planning.cover_plan import (
    CoverPlan,
    canonical_matrix,
    check_target,
    coverable,
    finish_plan,
    merged_row_groups,
    sample_weights,
    union_mask,
)
from vpdrake.planning.greedy import greedy_plan, lazy_greedy, shrink_cover, swap_search
from vpdrake.planning.core_cover import prove_cover
from vpdrake.planning.mip import MIP_MAX_NNZ, MIP_REL_GAP, MipResult, MipTask, solve_mip
from vpdrake.planning.time_budget import DEFAULT_TIME_LIMIT_S, TimeBudget

PLANNERS = ("greedy", "ilp")
# HiGHS's dual bound on the view count is a float within its feasibility tolerance (~1e-7) of an
# integer: round it up only past this slack, or a bound of 4.0000001 would claim 5 views.
_VIEW_BOUND_SLACK = 1e-6


def select_views(A, weights, *, k: int | None = None, target_area: float | None = None, planner: str = "ilp",
                 time_limit: float = DEFAULT_TIME_LIMIT_S, polish_share: float = TimeBudget.polish_share,
                 start: np.ndarray | None = None, multipliers: np.ndarray | None = None) -> CoverPlan:
    """k views of largest coverage, or fewest views whose union covers target_area (m^2); one of the two.

    planner "greedy" or "ilp" (HiGHS from the polished greedy start, never worse than greedy; the
    bound is the tightest of greedy's, the MIP's and the Lagrangian's). `time_limit` (s) bounds the
    whole call, `polish_share` of it the swap polish of the start (vpdrake.planning.time_budget). `start`: views (column indices) known to be a plan, e.g. an earlier one on fewer columns;
    the search goes on from it where it beats greedy's, so the result is never worse than it.
    `multipliers`: a set cover's Lagrangian multipliers per row of A (CoverPlan.multipliers of a plan on fewer
    columns) for the bound to start from; any such start is valid, a good one saves most of the descent.
    Raises InfeasibleTargetError (a ValueError) when the target exceeds the union of all views.
    """
    t0 = time.perf_counter()
    if (k is None) == (target_area is None):
        raise ValueError("give exactly one of k (view budget) or target_area (m^2)")
    A, w = _inputs(A, weights, k, planner)
    return _select(A, w, coverable(A, w), k=k, target_area=target_area, planner=planner, time_limit=time_limit,
                   polish_share=polish_share, t0=t0, start=start, multipliers=multipliers)


def plan_views(A, weights, *, k: int | None = None, target_fraction: float | None = None,
               planner: str = "ilp", time_limit: float = DEFAULT_TIME_LIMIT_S,
               polish_share: float = TimeBudget.polish_share, start: np.ndarray | None = None,
               multipliers: np.ndarray | None = None) -> CoverPlan:
    """Select views: k views of largest coverage, or fewest views covering target_fraction of the coverable area.

    `select_views` with the target given as a share of what the union of all views covers.
    """
    t0 = time.perf_counter()
    if (k is None) == (target_fraction is None):
        raise ValueError("give exactly one of k (view budget) or target_fraction (of the coverable area)")
    A, w = _inputs(A, weights, k, planner)
    if target_fraction is not None and not 0.0 <= target_fraction <= 1.0:
        raise ValueError(f"target_fraction must lie in [0, 1], got {target_fraction}")
    coverable_m2 = coverable(A, w)
    target_area = None if target_fraction is None else float(target_fraction) * coverable_m2
    return _select(A, w, coverable_m2, k=k, target_area=target_area, planner=planner, time_limit=time_limit,
                   polish_share=polish_share, t0=t0, start=start, multipliers=multipliers)


def _inputs(A, weights, k: int | None, planner: str) -> tuple[sp.csc_matrix, np.ndarray]:
    """The canonical matrix and validated weights; ValueError for a bad planner name or a negative k."""
    if planner not in PLANNERS:
        raise ValueError(f"planner must be 'greedy' or 'ilp', got {planner!r}")
    if k is not None and k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    A = canonical_matrix(A)
    return A, sample_weights(weights, A.shape[0])


def _select(A: sp.csc_matrix, w: np.ndarray, coverable_m2: float, *, k: int | None, target_area: float | None,
            planner: str, time_limit: float, polish_share: float, t0: float, start: np.ndarray | None = None,
            multipliers: np.ndarray | None = None) -> CoverPlan:
    """The driver: the greedy plan (or `start`, where better), then (planner "ilp", not proven optimal) the MIP from it."""
    deadline = t0 - time.perf_counter() + time.time() + time_limit  # the limit counts from the call's start
    greedy = greedy_plan(A, w, coverable_m2, k=k, target_area=target_area, t0=t0)
    if start is not None:
        greedy = _better_start(A, w, greedy, np.asarray(start, dtype=np.int64), coverable_m2, k, target_area, t0)
    if planner == "greedy" or greedy.optimal:
        return greedy
    try:
        return _improve_by_mip(A, w, greedy, coverable_m2, k=k, target_area=target_area, deadline=deadline, t0=t0,
                               u_rows=multipliers, polish_share=polish_share)
    except RuntimeError:  # HiGHS failed outright: the greedy plan and its bound still stand
        return replace(greedy, seconds=time.perf_counter() - t0)


def _better_start(A: sp.csc_matrix, w: np.ndarray, greedy: CoverPlan, start: np.ndarray, coverable_m2: float,
                  k: int | None, target_area: float | None, t0: float) -> CoverPlan:
    """`start` in greedy order with greedy's bound where it is a better plan than greedy's, else greedy's plan."""
    if start.size == 0:
        return greedy
    if start.min() < 0 or start.max() >= A.shape[1]:
        raise ValueError(f"start views must be column indices of the matrix (0..{A.shape[1] - 1})")
    area = float(w[union_mask(A, start)].sum())
    if k is not None:
        better = len(start) <= k and area > greedy.covered_area
    else:
        target = coverable_m2 if target_area is None else float(target_area)
        better = area >= check_target(target, coverable_m2) and len(start) < len(greedy.views)
    if not better:
        return greedy
    views, gains, covered = lazy_greedy(A, w, candidates=start)
    return finish_plan(w, views, gains, covered, objective=greedy.objective, bound=greedy.bound, optimal=False,
                       solver=greedy.solver, t0=t0, method=greedy.bound_method)


def _keeping_u(steps: Iterator, into: list, bound: int) -> Iterator[int]:
    """The bounds of set_cover_dual's (bound, u) steps from `bound`, keeping the u that raised it last in into[0]."""
    for b, u in steps:
        if b > bound:
            bound, into[0] = b, u
        yield b


def _record(values: Iterator, into: list) -> Iterator:
    """Pass `values` through, keeping the latest in into[0]."""
    for v in values:
        into[0] = v
        yield v


def _improve_by_mip(A: sp.csc_matrix, w: np.ndarray, greedy: CoverPlan, coverable_m2: float, *, k: int | None,
                    target_area: float | None, deadline: float, t0: float,
                    u_rows: np.ndarray | None = None, polish_share: float = TimeBudget.polish_share) -> CoverPlan:
    """The HiGHS plan from greedy's polished start, never worse than the start, with the tightest proven bound;
    `u_rows`: the set cover Lagrangian's start, per row of A."""
    R, wm, group = merged_row_groups(A, w)
    u0 = _to_merged(u_rows, group, len(wm))
    last_u: list = [None]  # set cover: the multipliers that raised the bound last, for the plan to carry
    M = R.tocsc()
    polish_deadline = time.time() + (deadline - time.time()) * polish_share
    scale = float(wm.mean())  # objective in "mean merged row" units suits HiGHS's tolerances
    dual = CoverageDual(M, wm)
    if k is not None:
        start = swap_search(M, wm, greedy.views, polish_deadline, R)
        covered_m = union_mask(M, start)
        side = max_coverage_dual(dual, covered_m, k, float(wm[covered_m].sum()))
        latest: list = [math.inf]
        rhs = float(k)
    else:
        target = check_target(float(target_area), coverable_m2)
        start = shrink_cover(M, wm, greedy.views, target, polish_deadline, R)
        if len(M.indices) > MIP_MAX_NNZ:  # too large for HiGHS whole: the Lagrangian, then the core MIP
            proof = prove_cover(dual, M, start, target, int(greedy.bound), greedy.bound_method, deadline, R, u0)
            views, gains, covered = lazy_greedy(A, w, candidates=proof.cover)
            if len(views) >= len(start) or float(w[covered].sum()) < target:  # never worse than the start
                views, gains, covered = lazy_greedy(A, w, candidates=start)
            plan = finish_plan(w, views, gains, covered, objective="set_cover", bound=proof.bound, optimal=False,
                               solver="highs", t0=t0, method=proof.method)
            return replace(plan, multipliers=_to_rows(proof.u, group, w, wm))
        side = _keeping_u(set_cover_dual(dual, M, start, target, int(greedy.bound), u0=u0), last_u,
                          int(greedy.bound))  # start: greedy order
        latest = [int(greedy.bound)]
        rhs = target / scale
    task = MipTask(kind=greedy.objective, indptr=M.indptr, indices=M.indices, shape=M.shape,
                   weights=wm / scale, rhs=rhs, start=start, deadline=deadline)
    if k is not None:  # nothing left to prove once the bound meets the start's area (to HiGHS's gap)
        done = lambda: latest[0] <= float(wm[covered_m].sum()) * (1.0 + MIP_REL_GAP)  # noqa: E731
    else:  # or once no cover with fewer views than the start exists
        done = lambda: latest[0] >= len(start)  # noqa: E731
    res = solve_mip(task, _record(side, latest), done)
    if k is not None:
        chosen = _better_max_coverage(A, w, k, start, res)
        views, gains, covered = lazy_greedy(A, w, candidates=chosen)
        online = online_bound(A, w, k, covered, float(w[covered].sum()), coverable_m2)
        found = [(greedy.bound, greedy.bound_method), (online, "greedy"), (latest[0], "lagrangian")]
        if not math.isnan(res.dual_bound):
            found.append((res.dual_bound * scale, "mip"))
        bound, method = min(found, key=lambda b: b[0])
    else:
        chosen = _better_cover(A, w, target, start, res)
        views, gains, covered = lazy_greedy(A, w, candidates=chosen)
        found = [(int(greedy.bound), greedy.bound_method), (latest[0], "lagrangian")]
        if not math.isnan(res.dual_bound):
            found.append((math.ceil(res.dual_bound - _VIEW_BOUND_SLACK), "mip"))
        bound, method = max(found, key=lambda b: b[0])  # the first of equal bounds: the cheapest proof
    if res.optimal:
        method = "mip"
    plan = finish_plan(w, views, gains, covered, objective=greedy.objective, bound=bound, optimal=res.optimal,
                       solver="highs", t0=t0, method=method)
    return plan if k is not None else replace(plan, multipliers=_to_rows(last_u[0], group, w, wm))


def _to_merged(u_rows: np.ndarray | None, group: np.ndarray, n_merged: int) -> np.ndarray | None:
    """Multipliers per row of A summed into the merged rows (within each merged row's weight if they were within
    their rows' weights)."""
    if u_rows is None:
        return None
    u_rows = np.asarray(u_rows, dtype=np.float64)
    if u_rows.shape != group.shape:
        raise ValueError(f"multipliers must have one value per row of the matrix ({len(group)}), got {u_rows.shape}")
    kept = group >= 0
    return np.bincount(group[kept], weights=u_rows[kept], minlength=n_merged)


def _to_rows(u: np.ndarray | None, group: np.ndarray, w: np.ndarray, wm: np.ndarray) -> np.ndarray | None:
    """Merged rows' multipliers spread over their rows of A in proportion to the rows' weights: summed into the
    merged rows of any matrix with these rows and more columns (whose merged rows split these), they give
    every old column the same score, so they bound as well there as here. A row no view sees (dropped by the
    merge) takes its whole weight: nothing here can cover it, and so it adds nothing to the bound."""
    if u is None:
        return None
    out = np.array(w, dtype=np.float64)
    kept = group >= 0
    out[kept] = u[group[kept]] * w[kept] / wm[group[kept]]
    return out


def _better_max_coverage(A: sp.csc_matrix, w: np.ndarray, k: int, start: np.ndarray, res: MipResult) -> np.ndarray:
    """HiGHS's views where they fit the budget and cover at least as much as the start, else the start."""
    if res.views is not None and len(res.views) <= k:
        if w[union_mask(A, res.views)].sum() >= w[union_mask(A, start)].sum():
            return res.views
    return start


def _better_cover(A: sp.csc_matrix, w: np.ndarray, target: float, start: np.ndarray, res: MipResult) -> np.ndarray:
    """HiGHS's cover where it has fewer views than the start (topped up to the target), else the start."""
    if res.views is None or len(res.views) >= len(start):
        return start
    found = res.views
    if w[union_mask(A, found)].sum() < target:
        # HiGHS's feasibility tolerance let the cover fall short by a hair: top it up greedily
        extra, _, _ = lazy_greedy(A, w, target=target, initial=found)
        found = np.concatenate([found, np.asarray(extra, dtype=np.int64)])
    return found if len(found) < len(start) else start
