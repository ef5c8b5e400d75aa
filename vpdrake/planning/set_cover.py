"""View selection over a visibility matrix: lazy greedy and HiGHS MIP for max coverage and partial set cover.

`A` is a (n_samples, n_views) sparse bool matrix (A[i, j]: view j measures sample i) and `weights` the
area (m^2) each sample stands for. Budgeted max coverage picks k views maximising the covered area;
partial set cover picks the fewest views reaching a target area. Both MIPs run on the merged rows
(identical visibility rows summed), which is what makes them solvable at 20k-60k samples.
"""

from __future__ import annotations

import heapq
import math
import os
import threading
import time
from dataclasses import dataclass, replace

import highspy
import numpy as np
import scipy.sparse as sp

MIP_REL_GAP = 1e-4  # HiGHS stops (and calls the plan optimal) once the proven relative gap is below this
_TOL = 1e-9  # relative to the coverable area: float slack for "target reached" / "covers everything"
_SEED = 0

_banner_lock = threading.Lock()
_banner_done = False


@dataclass(frozen=True)
class CoverPlan:
    """A set of selected views with its covered area and a proven bound on how far from optimal it is."""

    views: np.ndarray  # (n_sel,) int view (column) indices, largest marginal gain first
    covered_area: float  # m^2 covered by the union of the selected views
    gains: np.ndarray  # (n_sel,) m^2 marginal area each view adds, in `views` order
    objective: str  # "max_coverage" (budget k) or "set_cover" (fewest views reaching a target area)
    optimal: bool  # proven optimal (for HiGHS: to the relative gap MIP_REL_GAP)
    gap: float  # proven relative gap: (bound - covered)/bound or (n_views - lower_bound)/n_views
    bound: float  # upper bound on covered area (max_coverage) / lower bound on #views (set_cover)
    solver: str  # "greedy" | "highs"
    seconds: float  # wall time of the call


class InfeasibleTargetError(ValueError):
    """The target area exceeds what the union of all views covers."""


# ----------------------------------------------------------------------------------------------------
# inputs


def _canonical(A) -> sp.csc_matrix:
    """A as a bool CSC matrix without duplicates or stored False entries (copies only when needed)."""
    M = sp.csc_matrix(A)
    if M.ndim != 2:
        raise ValueError(f"visibility matrix must be 2-D, got shape {M.shape}")
    if M.dtype != np.bool_ or not M.has_canonical_format or (M.nnz and not M.data.all()):
        M = M.copy()
        M.sum_duplicates()
        M = M.astype(bool)
        M.eliminate_zeros()
    return M


def _weights(weights, n_samples: int) -> np.ndarray:
    """(n_samples,) float64 non-negative finite sample areas (m^2)."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n_samples,):
        raise ValueError(f"weights must have shape ({n_samples},) to match the matrix rows, got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative (sample areas in m^2)")
    return w


def _column_rows(A: sp.csc_matrix, j: int) -> np.ndarray:
    """Row indices of column j."""
    return A.indices[A.indptr[j]:A.indptr[j + 1]]


def _union_mask(A: sp.csc_matrix, views: np.ndarray) -> np.ndarray:
    """(n_samples,) bool: rows measured by any of `views`."""
    mask = np.zeros(A.shape[0], dtype=bool)
    if len(views):
        mask[A[:, np.asarray(views, dtype=np.int64)].indices] = True
    return mask


def coverable_area(A, weights) -> float:
    """Area (m^2) of the samples that at least one view measures: the most any plan can cover."""
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    return float(w[np.unique(A.indices)].sum())


def covered_area(A, weights, views) -> float:
    """Area (m^2) covered by the union of `views`."""
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    return float(w[_union_mask(A, _views_array(views, A.shape[1]))].sum())


def _views_array(views, n_views: int) -> np.ndarray:
    """Validated (n,) int64 view indices."""
    v = np.asarray(views, dtype=np.int64).reshape(-1)
    if v.size and (v.min() < 0 or v.max() >= n_views):
        raise ValueError(f"view indices must lie in [0, {n_views}), got range [{v.min()}, {v.max()}]")
    return v


def merge_identical_rows(A, weights) -> tuple[sp.csc_matrix, np.ndarray]:
    """Merge samples with identical visibility rows (weights summed); drop rows with zero weight or no view.

    Returns the (n_merged, n_views) bool CSC matrix and its (n_merged,) weights, rows in first-seen order.
    """
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    R = A.tocsr()
    R.sort_indices()
    keep = np.flatnonzero((w > 0) & (np.diff(R.indptr) > 0))
    group_of = np.empty(len(keep), dtype=np.int64)
    first: dict[bytes, int] = {}
    reps: list[int] = []
    indptr, indices = R.indptr, R.indices
    for n, i in enumerate(keep):
        key = indices[indptr[i]:indptr[i + 1]].tobytes()
        g = first.setdefault(key, len(reps))
        if g == len(reps):
            reps.append(int(i))
        group_of[n] = g
    merged_w = np.bincount(group_of, weights=w[keep], minlength=len(reps)).astype(np.float64)
    return R[np.asarray(reps, dtype=np.int64)].tocsc(), merged_w


# ----------------------------------------------------------------------------------------------------
# greedy


def _greedy(A: sp.csc_matrix, w: np.ndarray, *, k: int | None = None, target: float | None = None,
            candidates: np.ndarray | None = None,
            initial: np.ndarray | None = None) -> tuple[list[int], list[float], np.ndarray]:
    """Lazy greedy: (chosen views, their marginal gains (m^2), final covered mask (n_samples,) bool).

    Stops after k views, once the covered area (counting `initial`) reaches `target`, or when no
    candidate adds area. Stale gains in the heap are upper bounds (coverage is submodular), so a
    recomputed gain that still beats the next stale one is the true maximum.
    """
    covered = np.zeros(A.shape[0], dtype=bool)
    if initial is not None and len(initial):
        covered |= _union_mask(A, initial)
    area = float(w[covered].sum())
    cand = np.arange(A.shape[1]) if candidates is None else np.unique(np.asarray(candidates, dtype=np.int64))
    gains0 = A[:, cand].T @ np.where(covered, 0.0, w) if len(cand) else np.zeros(0)
    heap = [(-float(g), int(j)) for g, j in zip(gains0, cand) if g > 0]
    heapq.heapify(heap)
    views: list[int] = []
    gains: list[float] = []
    while heap and (k is None or len(views) < k) and (target is None or area < target):
        _, j = heapq.heappop(heap)
        rows = _column_rows(A, j)
        new = rows[~covered[rows]]
        g = float(w[new].sum())
        if g <= 0.0:
            continue
        if heap and g < -heap[0][0]:
            heapq.heappush(heap, (-g, j))
            continue
        covered[new] = True
        area += g
        views.append(j)
        gains.append(g)
    return views, gains, covered


def _max_coverage_bound(A: sp.csc_matrix, w: np.ndarray, k: int, covered: np.ndarray, area: float,
                        coverable: float) -> float:
    """Upper bound (m^2) on the best k-view coverage, given a greedy solution's covered mask and area.

    The tightest of: the classic greedy guarantee area / (1 - (1 - 1/k)^k); the coverable area; and
    the submodular online bound area + (sum of the k largest marginal gains w.r.t. the solution).
    """
    if k <= 0:
        return 0.0
    if area >= coverable * (1.0 - _TOL):
        return area
    classic = area / (1.0 - (1.0 - 1.0 / k) ** k)
    marginal = A.T @ np.where(covered, 0.0, w)
    online = area + float(np.sort(marginal)[::-1][:k].sum())
    return max(area, min(classic, coverable, online))


def _set_cover_lower_bound(A: sp.csc_matrix, w: np.ndarray, target: float) -> int:
    """Fewest views whose individual areas could sum to `target` (a valid lower bound on any cover)."""
    if target <= 0:
        return 0
    col_area = np.sort(A.T @ w)[::-1]
    return int(min(np.searchsorted(np.cumsum(col_area), target) + 1, len(col_area)))


def _check_target(target_area: float, coverable: float) -> float:
    """The target relaxed by float slack; raises InfeasibleTargetError if no set of views reaches it."""
    if not math.isfinite(target_area):
        raise ValueError(f"target_area must be finite, got {target_area}")
    if target_area > coverable * (1.0 + _TOL) + 1e-300:
        raise InfeasibleTargetError(
            f"target area {target_area:.6g} m^2 exceeds the {coverable:.6g} m^2 that the union of all "
            f"views covers; lower the target (e.g. use a target fraction of the coverable area)")
    return target_area - _TOL * coverable


def _plan(A: sp.csc_matrix, w: np.ndarray, views: list[int], gains: list[float], covered: np.ndarray, *,
          objective: str, bound: float, optimal: bool, solver: str, t0: float) -> CoverPlan:
    """Assemble a CoverPlan, computing the gap from the bound."""
    area = float(w[covered].sum())
    n = len(views)
    if objective == "max_coverage":
        bound = max(bound, area)
        gap = (bound - area) / bound if bound > 0 else 0.0
        optimal = optimal or gap <= _TOL
    else:
        bound = float(min(bound, n))
        gap = (n - bound) / n if n else 0.0
        optimal = optimal or gap == 0.0
    return CoverPlan(views=np.asarray(views, dtype=np.int64), covered_area=area,
                     gains=np.asarray(gains, dtype=np.float64), objective=objective, optimal=bool(optimal),
                     gap=float(max(gap, 0.0)), bound=float(bound), solver=solver,
                     seconds=time.perf_counter() - t0)


def greedy_max_coverage(A, weights, k: int | None = None, target_area: float | None = None) -> CoverPlan:
    """Lazy greedy view selection: stop at k views, once covered >= target_area (m^2), or when nothing adds area.

    With only k: objective "max_coverage", bound = the tightest of the (1-1/e) guarantee, the coverable
    area and the online submodular bound. With target_area (or neither: cover all coverable area):
    objective "set_cover", bound = fewest views whose individual areas reach the target. With both,
    it stops at whichever comes first (the plan may then fall short of the target).
    """
    t0 = time.perf_counter()
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    if k is not None and k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    coverable = float(w[np.unique(A.indices)].sum())
    if k is not None and target_area is None:
        views, gains, covered = _greedy(A, w, k=k)
        area = float(w[covered].sum())
        bound = _max_coverage_bound(A, w, k, covered, area, coverable)
        return _plan(A, w, views, gains, covered, objective="max_coverage", bound=bound, optimal=False,
                     solver="greedy", t0=t0)
    target = coverable if target_area is None else float(target_area)
    target_eff = _check_target(target, coverable)
    views, gains, covered = _greedy(A, w, k=k, target=target_eff)
    lb = _set_cover_lower_bound(A, w, target_eff)
    return _plan(A, w, views, gains, covered, objective="set_cover", bound=lb, optimal=False,
                 solver="greedy", t0=t0)


def coverage_curve(A, weights, views: np.ndarray) -> np.ndarray:
    """(len(views),) cumulative covered area (m^2) after each view, in the given order."""
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    covered = np.zeros(A.shape[0], dtype=bool)
    out = np.empty(len(views), dtype=np.float64)
    area = 0.0
    for n, j in enumerate(_views_array(views, A.shape[1])):
        rows = _column_rows(A, int(j))
        new = rows[~covered[rows]]
        covered[new] = True
        area += float(w[new].sum())
        out[n] = area
    return out


# ----------------------------------------------------------------------------------------------------
# HiGHS MIPs


def _new_highs() -> highspy.Highs:
    """A silent, seeded Highs instance; the once-per-process banner is kept off stdout."""
    global _banner_done
    with _banner_lock:
        if _banner_done:
            h = highspy.Highs()
        else:
            # HiGHS prints a copyright banner on stdout (fd 1) the first time a Highs is made, before any
            # option can silence it; a CLI writing JSON to stdout must not get it.
            try:
                saved = os.dup(1)
            except OSError:
                saved = None
            try:
                if saved is not None:
                    devnull = os.open(os.devnull, os.O_WRONLY)
                    os.dup2(devnull, 1)
                    os.close(devnull)
                h = highspy.Highs()
            finally:
                if saved is not None:
                    os.dup2(saved, 1)
                    os.close(saved)
            _banner_done = True
    h.setOptionValue("output_flag", False)
    h.setOptionValue("random_seed", _SEED)
    h.setOptionValue("mip_rel_gap", MIP_REL_GAP)
    h.setOptionValue("threads", _threads())
    return h


def _threads() -> int:
    """CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class _MipResult:
    """What a HiGHS solve gave: selected views (None without a feasible solution) and the dual bound."""

    views: np.ndarray | None
    dual_bound: float  # in the model's objective units; nan when HiGHS has none
    optimal: bool


def _solve(lp: highspy.HighsLp, n_views: int, start: np.ndarray, time_limit: float) -> _MipResult:
    """Solve the MIP with `start` (full column vector) as MIP start, within `time_limit` seconds."""
    h = _new_highs()
    h.setOptionValue("time_limit", max(float(time_limit), 1e-3))
    status = h.passModel(lp)
    if status == highspy.HighsStatus.kError:
        raise RuntimeError("HiGHS rejected the coverage MIP model")
    sol = highspy.HighsSolution()
    sol.col_value = start
    sol.value_valid = True
    h.setSolution(sol)  # a rejected (infeasible) start only costs HiGHS its own first incumbent
    if h.run() == highspy.HighsStatus.kError:
        raise RuntimeError(f"HiGHS failed: {h.modelStatusToString(h.getModelStatus())}")
    model_status = h.getModelStatus()
    info = h.getInfo()
    views = None
    if info.primal_solution_status == 2:  # kSolutionStatusFeasible
        x = np.asarray(h.getSolution().col_value[:n_views])
        views = np.flatnonzero(x > 0.5)
    bound = float(info.mip_dual_bound)
    if not math.isfinite(bound):
        bound = math.nan
    return _MipResult(views=views, dual_bound=bound, optimal=model_status == highspy.HighsModelStatus.kOptimal)


def _lp(cost: np.ndarray, col_upper: np.ndarray, n_int: int, C: sp.spmatrix, row_lower: np.ndarray,
        row_upper: np.ndarray, maximize: bool) -> highspy.HighsLp:
    """A HighsLp from arrays: first n_int columns integer, constraint matrix C passed column-wise in one go."""
    C = sp.csc_matrix(C, dtype=np.float64)
    C.sort_indices()
    lp = highspy.HighsLp()
    lp.num_col_ = C.shape[1]
    lp.num_row_ = C.shape[0]
    lp.col_cost_ = np.ascontiguousarray(cost, dtype=np.float64)
    lp.col_lower_ = np.zeros(C.shape[1])
    lp.col_upper_ = np.ascontiguousarray(col_upper, dtype=np.float64)
    lp.row_lower_ = np.ascontiguousarray(row_lower, dtype=np.float64)
    lp.row_upper_ = np.ascontiguousarray(row_upper, dtype=np.float64)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_ = C.shape[1]
    lp.a_matrix_.num_row_ = C.shape[0]
    lp.a_matrix_.start_ = C.indptr.astype(np.int32)
    lp.a_matrix_.index_ = C.indices.astype(np.int32)
    lp.a_matrix_.value_ = C.data
    lp.integrality_ = [highspy.HighsVarType.kInteger] * n_int + \
        [highspy.HighsVarType.kContinuous] * (C.shape[1] - n_int)
    lp.sense_ = highspy.ObjSense.kMaximize if maximize else highspy.ObjSense.kMinimize
    return lp


def _start_vector(M: sp.csc_matrix, views: np.ndarray) -> np.ndarray:
    """(n_views + n_rows,) MIP start: x_j = 1 for `views`, y_i = 1 for the rows they cover."""
    x = np.zeros(M.shape[1])
    x[views] = 1.0
    return np.concatenate([x, _union_mask(M, views).astype(np.float64)])


def ilp_max_coverage(A, weights, k: int, time_limit: float = 30.0,
                     warm_start: np.ndarray | None = None) -> CoverPlan:
    """Budgeted max coverage by HiGHS MIP: max sum w_i y_i s.t. sum x_j <= k, y_i <= sum_j A_ij x_j.

    Runs on the merged rows with `warm_start` (default: the greedy plan) as MIP start; the whole call
    keeps to `time_limit` seconds. The bound is HiGHS's dual bound; views adding nothing are dropped.
    """
    t0 = time.perf_counter()
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    coverable = float(w[np.unique(A.indices)].sum())
    if warm_start is None:
        warm_start = greedy_max_coverage(A, w, k=k).views
    start = _views_array(warm_start, A.shape[1])[:k]  # an over-budget start would be rejected anyway
    M, wm = merge_identical_rows(A, w)
    m, n = M.shape
    if m == 0 or k == 0:
        views, gains, covered = _greedy(A, w, candidates=start)
        return _plan(A, w, views, gains, covered, objective="max_coverage", bound=coverable if k else 0.0,
                     optimal=True, solver="highs", t0=t0)
    scale = float(wm.mean())  # objective in "average merged row" units keeps HiGHS's tolerances meaningful
    # rows 0..m-1: y_i - sum_j A_ij x_j <= 0; row m: sum_j x_j <= k
    C = sp.bmat([[-M.astype(np.float64), sp.identity(m, format="csc")],
                 [sp.csc_matrix(np.ones((1, n))), None]], format="csc")
    lp = _lp(cost=np.concatenate([np.zeros(n), wm / scale]), col_upper=np.ones(n + m), n_int=n, C=C,
             row_lower=np.full(m + 1, -np.inf), row_upper=np.concatenate([np.zeros(m), [float(k)]]),
             maximize=True)
    res = _solve(lp, n, _start_vector(M, start), time_limit - (time.perf_counter() - t0))
    chosen = start if res.views is None else res.views
    views, gains, covered = _greedy(A, w, candidates=chosen)
    area = float(w[covered].sum())
    start_area = float(w[_union_mask(A, start)].sum())
    if start_area > area:  # HiGHS found nothing better than (or dropped) the start
        views, gains, covered = _greedy(A, w, candidates=start)
    bound = coverable if math.isnan(res.dual_bound) else min(coverable, res.dual_bound * scale)
    return _plan(A, w, views, gains, covered, objective="max_coverage", bound=bound, optimal=res.optimal,
                 solver="highs", t0=t0)


def ilp_set_cover(A, weights, target_area: float, time_limit: float = 30.0,
                  warm_start: np.ndarray | None = None) -> CoverPlan:
    """Partial set cover by HiGHS MIP: min sum x_j s.t. sum w_i y_i >= target_area (m^2), y_i <= sum_j A_ij x_j.

    Runs on the merged rows with `warm_start` (default: greedy up to the target) as MIP start; the
    whole call keeps to `time_limit` seconds. Raises InfeasibleTargetError (a ValueError) when the
    target exceeds the union of all views.
    """
    t0 = time.perf_counter()
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    coverable = float(w[np.unique(A.indices)].sum())
    target_eff = _check_target(float(target_area), coverable)
    if warm_start is None:
        warm_start = greedy_max_coverage(A, w, target_area=target_area).views
    start = _views_array(warm_start, A.shape[1])
    lb_cheap = _set_cover_lower_bound(A, w, target_eff)
    M, wm = merge_identical_rows(A, w)
    m, n = M.shape
    if target_eff <= 0 or m == 0:
        return _plan(A, w, [], [], np.zeros(A.shape[0], dtype=bool), objective="set_cover", bound=0,
                     optimal=True, solver="highs", t0=t0)
    scale = float(wm.mean())
    # rows 0..m-1: y_i - sum_j A_ij x_j <= 0; row m: sum_i w_i y_i >= target
    C = sp.bmat([[-M.astype(np.float64), sp.identity(m, format="csc")],
                 [None, sp.csc_matrix((wm / scale)[None, :])]], format="csc")
    lp = _lp(cost=np.concatenate([np.ones(n), np.zeros(m)]), col_upper=np.ones(n + m), n_int=n, C=C,
             row_lower=np.concatenate([np.full(m, -np.inf), [target_eff / scale]]),
             row_upper=np.concatenate([np.zeros(m), [np.inf]]), maximize=False)
    res = _solve(lp, n, _start_vector(M, start), time_limit - (time.perf_counter() - t0))
    chosen = start if res.views is None else res.views
    if float(w[_union_mask(A, chosen)].sum()) < target_eff:
        # HiGHS's feasibility tolerance let the cover fall short by a hair: top it up greedily
        extra, _, _ = _greedy(A, w, target=target_eff, initial=chosen)
        chosen = np.concatenate([chosen, np.asarray(extra, dtype=np.int64)])
    views, gains, covered = _greedy(A, w, candidates=chosen)
    start_ok = float(w[_union_mask(A, start)].sum()) >= target_eff
    if start_ok and len(start) < len(views):
        views, gains, covered = _greedy(A, w, candidates=start)
    lb = lb_cheap if math.isnan(res.dual_bound) else max(lb_cheap, math.ceil(res.dual_bound - 1e-6))
    return _plan(A, w, views, gains, covered, objective="set_cover", bound=lb, optimal=res.optimal,
                 solver="highs", t0=t0)


# ----------------------------------------------------------------------------------------------------
# entry point


def _better(greedy: CoverPlan, ilp: CoverPlan) -> CoverPlan:
    """The better of a greedy and an ILP plan for the same problem, with the tighter of both bounds."""
    if greedy.objective == "max_coverage":
        best = ilp if ilp.covered_area >= greedy.covered_area else greedy
        bound = max(min(greedy.bound, ilp.bound), best.covered_area)
        gap = (bound - best.covered_area) / bound if bound > 0 else 0.0
        optimal = best.optimal or gap <= _TOL
    else:
        best = ilp if len(ilp.views) <= len(greedy.views) else greedy
        bound = float(min(max(greedy.bound, ilp.bound), len(best.views)))
        gap = (len(best.views) - bound) / len(best.views) if len(best.views) else 0.0
        optimal = best.optimal or gap == 0.0
    return replace(best, bound=float(bound), gap=float(max(gap, 0.0)), optimal=bool(optimal))


def plan_views(A, weights, *, k: int | None = None, target_fraction: float | None = None,
               planner: str = "ilp", time_limit: float = 30.0) -> CoverPlan:
    """Select views: k views of largest coverage, or fewest views covering target_fraction of the coverable area.

    planner "greedy" or "ilp" (HiGHS from the greedy start; the better plan of the two is returned with
    the tighter of their bounds). `time_limit` (s) bounds the whole call.
    """
    t0 = time.perf_counter()
    if (k is None) == (target_fraction is None):
        raise ValueError("give exactly one of k (view budget) or target_fraction (of the coverable area)")
    if planner not in ("greedy", "ilp"):
        raise ValueError(f"planner must be 'greedy' or 'ilp', got {planner!r}")
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    if k is not None:
        greedy = greedy_max_coverage(A, w, k=k)
    else:
        if not 0.0 <= target_fraction <= 1.0:
            raise ValueError(f"target_fraction must lie in [0, 1], got {target_fraction}")
        target = float(target_fraction) * float(w[np.unique(A.indices)].sum())
        greedy = greedy_max_coverage(A, w, target_area=target)
    if planner == "greedy" or greedy.optimal:
        return replace(greedy, seconds=time.perf_counter() - t0)
    remaining = time_limit - (time.perf_counter() - t0)
    try:
        if k is not None:
            ilp = ilp_max_coverage(A, w, k, time_limit=remaining, warm_start=greedy.views)
        else:
            ilp = ilp_set_cover(A, w, target, time_limit=remaining, warm_start=greedy.views)
    except RuntimeError:  # HiGHS failed outright: the greedy plan and its bound still stand
        return replace(greedy, seconds=time.perf_counter() - t0)
    return replace(_better(greedy, ilp), seconds=time.perf_counter() - t0)
