"""Lazy greedy view selection (max coverage and partial set cover) and the local search that polishes its plan."""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from vpdrake.planning.bounds import max_coverage_bound, set_cover_lower_bound
from vpdrake.planning.cover_plan import (
    CoverPlan,
    canonical_matrix,
    check_target,
    column_sums,
    coverable,
    finish_plan,
    sample_weights,
    union_mask,
)
from vpdrake.util.sparse import column_rows

# A swap must add more than this share of the area it loses: equal-area swaps would cycle forever.
_SWAP_GAIN_RTOL = 1e-9
# CoverSearch: views dropped per round, and the share of area a round may lose and still be taken (sideways
# moves let the search cross the wide plateaus of equal-area selections instead of stopping on them).
_PERTURB_VIEWS = 3
_ACCEPT_RTOL = 1e-4


def lazy_greedy(A: sp.csc_matrix, w: np.ndarray, *, k: int | None = None, target: float | None = None,
                candidates: np.ndarray | None = None,
                initial: np.ndarray | None = None) -> tuple[list[int], list[float], np.ndarray]:
    """Lazy greedy: (chosen views, their marginal gains (m^2), final covered mask (n_samples,) bool).

    Stops after k views, once the covered area (counting `initial`) reaches `target`, or when no
    candidate adds area. Stale gains in the heap are upper bounds (coverage is submodular), so a
    recomputed gain that still beats the next stale one is the true maximum.
    """
    covered = np.zeros(A.shape[0], dtype=bool)
    if initial is not None and len(initial):
        covered |= union_mask(A, initial)
    area = float(w[covered].sum())
    cand = np.arange(A.shape[1]) if candidates is None else np.unique(np.asarray(candidates, dtype=np.int64))
    uncovered = np.where(covered, 0.0, w)
    if candidates is None:  # every view: no column copy of A (22 M entries on the largest part)
        gains0 = column_sums(A, uncovered)
    else:
        gains0 = A[:, cand].T @ uncovered if len(cand) else np.zeros(0)
    heap = [(-float(g), int(j)) for g, j in zip(gains0, cand) if g > 0]
    heapq.heapify(heap)
    views: list[int] = []
    gains: list[float] = []
    while heap and (k is None or len(views) < k) and (target is None or area < target):
        _, j = heapq.heappop(heap)
        rows = column_rows(A, j)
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


def _column_sums(R: sp.csr_matrix, rows: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(n_views,) area of `rows` each view measures (R: the matrix in CSR), in time linear in those rows' entries."""
    sub = R[rows]
    return np.bincount(sub.indices, weights=np.repeat(w[rows], np.diff(sub.indptr)), minlength=R.shape[1])


def swap_search(M: sp.csc_matrix, w: np.ndarray, views: np.ndarray, deadline: float,
                R: sp.csr_matrix | None = None) -> np.ndarray:
    """1-swap local search: replace a view by the best outside one while that adds area; same count.

    A cheap polish of the greedy start (typically +1-3 % area) that a large MIP may not reach in time.
    `R` is M in CSR, where the caller has it. A view's replacement gains are the uncovered rows' sums plus
    those of the rows only it covers, summed over those rows alone rather than by a product with the whole
    matrix per view (workpiece_1: 26 ms a product, 45 views a pass).
    """
    sel = [int(j) for j in views]
    R = M.tocsr() if R is None else R
    count = np.zeros(M.shape[0], dtype=np.int64)  # how many selected views see each row
    for j in sel:
        count[column_rows(M, j)] += 1
    improved = True
    while improved and time.time() < deadline:
        improved = False
        base = _column_sums(R, np.flatnonzero(count == 0), w)  # what each view would add as things stand
        for pos in range(len(sel)):
            if time.time() >= deadline:
                break
            j = sel[pos]
            rows = column_rows(M, j)
            lost = rows[count[rows] == 1]
            loss = float(w[lost].sum())
            gains = base + _column_sums(R, lost, w)
            gains[sel] = -1.0
            best = int(np.argmax(gains))
            if gains[best] > loss * (1.0 + _SWAP_GAIN_RTOL):
                count[rows] -= 1
                sel[pos] = best
                count[column_rows(M, best)] += 1
                base = _column_sums(R, np.flatnonzero(count == 0), w)
                improved = True
    return np.asarray(sel, dtype=np.int64)


def shrink_cover(M: sp.csc_matrix, w: np.ndarray, views: np.ndarray, target: float, deadline: float,
                 R: sp.csr_matrix | None = None) -> np.ndarray:
    """Drop one view at a time while a swap-polished prefix of the cover (greedy order) still reaches target.

    `R` is M in CSR, where the caller has it.
    """
    best = np.asarray(lazy_greedy(M, w, candidates=views)[0], dtype=np.int64)
    R = M.tocsr() if R is None else R
    while len(best) > 1 and time.time() < deadline:
        trial = swap_search(M, w, best[:-1], deadline, R)
        if w[union_mask(M, trial)].sum() < target:
            break
        best = np.asarray(lazy_greedy(M, w, candidates=trial)[0], dtype=np.int64)
    return best


class CoverSearch:
    """Iterated local search for a cover of one view fewer than the incumbent: drop a few views at random, add
    back as many greedily, swap-polish, and go on from the result unless it lost area (beyond a hair).

    Resumable (`run` until a time, then again); seeded, so it repeats itself. It finds what shrinking alone
    misses: the flange's 8-view cover in 3 rounds, the ribbed housing's 11 in 8 (0.8 s), the welded frame's
    42 in 102 (1.8 s), where shrinking stops at 9, 12 and 43 (dropping 2 views a round: 10, 11 and 381
    rounds; 1 view: none found).
    """

    def __init__(self, M: sp.csc_matrix, w: np.ndarray, target: float, cover: np.ndarray,
                 R: sp.csr_matrix | None = None, seed: int = 0) -> None:
        self.M, self.w, self.target = M, w, target
        self.R = M.tocsr() if R is None else R
        self.rng = np.random.default_rng(seed)
        self.aim_below(cover)

    def aim_below(self, cover: np.ndarray) -> None:
        """Look for a cover of len(cover) - 1 views, from the cover without its last (least adding) view."""
        self.n = len(cover)
        self.current = np.asarray(cover[:-1], dtype=np.int64)
        self.area = float(self.w[union_mask(self.M, self.current)].sum())
        self.best_area = self.area  # the most area n - 1 views have reached so far

    def run(self, until: float, deadline: float = math.inf) -> np.ndarray | None:
        """Search until `until` (time.time()); a cover of n - 1 views once found (then aim_below it), else None.

        A round begun goes to its end, or to `deadline`: a polish cut wherever a turn happens to end would
        make the search's course depend on the machine's load (it found the welded frame's cover in one
        run at 4.4 s and not by 10 s in the next).
        """
        aim = self.n - 1
        while aim > 0 and time.time() < until:
            drop = self.rng.choice(aim, min(_PERTURB_VIEWS, aim), replace=False)
            trial = _greedy_add(self.M, self.R, self.w, np.delete(self.current, drop), aim)
            trial = swap_search(self.M, self.w, trial, deadline, self.R)
            area = float(self.w[union_mask(self.M, trial)].sum())
            if area >= self.area * (1.0 - _ACCEPT_RTOL):  # a sideways move too: plateaus are wide here
                self.current, self.area = trial, area
                self.best_area = max(self.best_area, area)
            if self.area >= self.target:
                return self.current
        return None


def _greedy_add(M: sp.csc_matrix, R: sp.csr_matrix, w: np.ndarray, views: np.ndarray, size: int) -> np.ndarray:
    """`views` topped up to `size` views, each added the one that covers the most area still uncovered."""
    sel = [int(j) for j in views]
    count = np.zeros(M.shape[0], dtype=np.int64)
    for j in sel:
        count[column_rows(M, j)] += 1
    while len(sel) < size:
        gains = _column_sums(R, np.flatnonzero(count == 0), w)
        gains[sel] = -1.0
        j = int(np.argmax(gains))
        sel.append(j)
        count[column_rows(M, j)] += 1
    return np.asarray(sel, dtype=np.int64)


def greedy_plan(A: sp.csc_matrix, w: np.ndarray, coverable_m2: float, *, k: int | None = None,
                target_area: float | None = None, t0: float | None = None) -> CoverPlan:
    """`greedy_max_coverage` on a canonical A and validated w whose coverable area is known."""
    t0 = time.perf_counter() if t0 is None else t0
    if k is not None and target_area is None:
        views, gains, covered = lazy_greedy(A, w, k=k)
        bound = max_coverage_bound(A, w, k, covered, float(w[covered].sum()), coverable_m2)
        return finish_plan(w, views, gains, covered, objective="max_coverage", bound=bound, optimal=False,
                           solver="greedy", t0=t0, method="greedy")
    target = coverable_m2 if target_area is None else float(target_area)
    target_eff = check_target(target, coverable_m2)
    views, gains, covered = lazy_greedy(A, w, k=k, target=target_eff)
    plan = finish_plan(w, views, gains, covered, objective="set_cover",
                       bound=set_cover_lower_bound(A, w, target_eff), optimal=False, solver="greedy", t0=t0,
                       method="counting")
    if plan.covered_area < target_eff:  # stopped by k short of the target: not a cover at all
        plan = replace(plan, optimal=False)
    return plan


def greedy_max_coverage(A, weights, k: int | None = None, target_area: float | None = None) -> CoverPlan:
    """Lazy greedy view selection: stop at k views, once covered >= target_area (m^2), or when nothing adds area.

    With only k: objective "max_coverage", bound = the tightest of the (1-1/e) guarantee, the coverable
    area and the online submodular bound. With target_area (or neither: cover all coverable area):
    objective "set_cover", bound = fewest views whose individual areas reach the target. With both,
    it stops at whichever comes first (the plan may then fall short of the target).
    """
    t0 = time.perf_counter()
    A = canonical_matrix(A)
    w = sample_weights(weights, A.shape[0])
    if k is not None and k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    return greedy_plan(A, w, coverable(A, w), k=k, target_area=target_area, t0=t0)
