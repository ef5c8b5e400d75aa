"""Proven bounds for view selection: the greedy guarantee, the online submodular bound, a counting bound
for set cover, and a Lagrangian (LP) bound tightened by projected subgradient while the MIP runs.

Every value returned or yielded here is a valid bound, so a caller may stop at any time.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import scipy.sparse as sp

from vpdrake.planning.cover_plan import AREA_RTOL, column_sums, union_mask

# Polyak step length factor to start from: 2 is the top of the range (0, 2] where the method converges.
_STEP0 = 2.0
# The step halves after this many iterations without a better bound, and the descent ends below _STEP_MIN.
_STALL_ITERATIONS = 40
_STEP_MIN = 1e-3
# A bound must improve by this relative amount to count as progress (below it is float noise).
_PROGRESS_RTOL = 1e-9
# Polyak's step is (value - estimate) / |g|^2: with the target itself as the estimate the steps shrink to nothing
# as the bound nears it, and the last 1e-4 takes thousands of steps (the welded frame's 41 views: not refuted in
# 9,000 steps aimed at the target, refuted after 1,800 aimed 2 % below). Any estimate gives valid bounds; one
# below the optimum makes steps too long, which the halving after stalls corrects.
_AIM_BELOW = 2e-2
# A descent that ends short of refuting its aim starts afresh from its best multipliers while the previous
# fresh start lowered the bound by more than this share (a step length that halved too soon).
_RESTART_RTOL = 1e-4
# Deflection factor of the Camerini-Fratta-Maffioli direction (1.5 is their recommended value).
_DEFLECTION = 1.5
# Slack (relative to the target) keeping float rounding of the reduced costs from dropping a view.
_CORE_SLACK_RTOL = 1e-9
# Views a descent starts with active (_Active): this many times t, at least _ACTIVE_MIN; all views are
# priced at least every _PRICE_EVERY steps.
_ACTIVE_FACTOR = 3
_ACTIVE_MIN = 50
_PRICE_EVERY = 10
# Floor of the Polyak numerator (relative to the bound) once the bound meets the target, so steps stay > 0.
_STEP_FLOOR_RTOL = 1e-12


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b without BLAS: OpenBLAS threads a 1-D dot, and on a loaded 2-core machine its spinning threads
    cost ~5 ms a call and slow the sparse products around it 2.5x (ribbed housing: 50 -> 12 ms a step)."""
    return float(np.einsum("i,i->", a, b))


def online_bound(A: sp.csc_matrix, w: np.ndarray, k: int, covered: np.ndarray, area: float,
                 coverable_m2: float) -> float:
    """Upper bound (m^2) on any k-view coverage from one solution: area + its k largest marginal gains."""
    marginal = column_sums(A, np.where(covered, 0.0, w))
    return min(coverable_m2, area + float(np.sort(marginal)[::-1][:k].sum()))


def max_coverage_bound(A: sp.csc_matrix, w: np.ndarray, k: int, covered: np.ndarray, area: float,
                       coverable_m2: float) -> float:
    """Upper bound (m^2) on the best k-view coverage, given the greedy solution's covered mask and area.

    The tighter of the classic greedy guarantee area / (1 - (1 - 1/k)^k) and the online bound
    (coverable area, area + the k largest marginal gains w.r.t. the solution).
    """
    if k <= 0:
        return 0.0
    if area >= coverable_m2 * (1.0 - AREA_RTOL):
        return area
    classic = area / (1.0 - (1.0 - 1.0 / k) ** k)
    return max(area, min(classic, online_bound(A, w, k, covered, area, coverable_m2)))


def set_cover_lower_bound(A: sp.csc_matrix, w: np.ndarray, target: float) -> int:
    """Fewest views whose individual areas could sum to `target` (a valid lower bound on any cover)."""
    if target <= 0:
        return 0
    col_area = np.sort(column_sums(A, w))[::-1]
    return int(min(np.searchsorted(np.cumsum(col_area), target) + 1, len(col_area)))


class CoverageDual:
    """Lagrangian bounds: for any u in [0, w], no t views cover more than sum(w - u) + top_t(A^T u).

    (Relax y_i <= sum_j A_ij x_j with multipliers u_i.) Minimising over u by projected subgradient
    approaches the LP bound in a few hundred sparse products, while the MIP's root LP may take minutes;
    every iterate is a valid bound, so stopping early is always safe.
    """

    def __init__(self, M: sp.csc_matrix, w: np.ndarray):
        self.w = w
        self._M = sp.csc_matrix(M)
        self._At = self._M.T.tocsr().astype(np.float64)
        self._last: tuple = (None, None)  # (u, A^T u) of the latest product: the descent asks twice per step

    def _scores(self, u: np.ndarray) -> np.ndarray:
        """A^T u, the multiplier mass each view collects."""
        if self._last[0] is not u:
            self._last = (u, self._At @ u)
        return self._last[1]

    def value(self, u: np.ndarray, t: int) -> tuple[float, np.ndarray]:
        """(Upper bound (m^2) on any t-view coverage, the t columns attaining it)."""
        s = self._scores(u)
        top = np.argpartition(-s, t - 1)[:t] if t < len(s) else np.arange(len(s))
        return float((self.w - u).sum() + s[top].sum()), top

    def values(self, u: np.ndarray, t_max: int) -> np.ndarray:
        """(t_max,) upper bounds (m^2) on any t-view coverage for t = 1..t_max, from the one multiplier u."""
        s = self._scores(u)
        t_max = min(t_max, len(s))
        top = np.sort(s[np.argpartition(-s, t_max - 1)[:t_max]] if t_max < len(s) else s)[::-1]
        return float((self.w - u).sum()) + np.cumsum(top)

    def _subgradient(self, u: np.ndarray, top: np.ndarray) -> np.ndarray:
        """d/du_i of the bound at u with `top` chosen: (#chosen views covering i) - 1, projected on the box."""
        rows = [self._M.indices[self._M.indptr[j]:self._M.indptr[j + 1]] for j in top]
        g = np.bincount(np.concatenate(rows), minlength=len(u)).astype(np.float64) - 1.0 if rows else -np.ones(len(u))
        g[((u <= 0.0) & (g > 0.0)) | ((u >= self.w) & (g < 0.0))] = 0.0
        return g

    def descend(self, u: np.ndarray, t: int, target: float) -> Iterator[tuple[float, np.ndarray]]:
        """Polyak steps towards `target` (a t-view coverage achieved): yields (best bound so far, its u).

        A step prices only the active views (`_Active`); all views are priced, making the value a bound,
        wherever it could be a new best (the active value is never above the full one, so no step that
        would improve the bound is missed) and every _PRICE_EVERY steps.
        """
        step, stall, best, best_u, d = _STEP0, 0, math.inf, u, None
        active = _Active(self._At, self._scores(u), t)
        k = 0
        while step >= _STEP_MIN:
            val, top = active.value(self.w, u, t)
            if k % _PRICE_EVERY == 0 or val < best * (1.0 - _PROGRESS_RTOL):
                val, top = self.value(u, t)
                active.extend(self._At, self._scores(u), t)
            k += 1
            if val < best * (1.0 - _PROGRESS_RTOL):
                best, best_u, stall = val, u, 0
            else:
                stall += 1
                if stall >= _STALL_ITERATIONS:
                    step, stall = step * 0.5, 0
            yield best, best_u
            if best <= target:
                return  # the bound meets an achieved coverage: nothing left to prove
            g = self._subgradient(u, top)
            if d is not None:
                # Deflection (Camerini, Fratta and Maffioli): where the new subgradient turns back against the
                # last direction, keep part of that direction. It damps the zig-zag of plain subgradient steps:
                # on the flange the bound reaches in 200 steps what plain steps had not after 1,300.
                dot = _dot(g, d)
                if dot < 0.0:
                    gd = g - _DEFLECTION * dot / _dot(d, d) * d
                    gd[((u <= 0.0) & (gd > 0.0)) | ((u >= self.w) & (gd < 0.0))] = 0.0
                    g = gd if _dot(gd, gd) > 0.0 else g  # deflected onto the box's faces: the plain step instead
            d = g
            nn = _dot(g, g)
            if nn == 0.0:
                return
            u = np.clip(u - step * max(val - target, _STEP_FLOOR_RTOL * val) / nn * g, 0.0, self.w)


class _Active:
    """The views a descent prices every step: those of highest score at its start, and any that entered the
    top t when all were priced. Near the LP optimum a few hundred views take turns in the top t (the welded
    frame: 217 of 2,390; workpiece_1: 154 of 10,870), so a step costs a fraction of a full product."""

    def __init__(self, At: sp.csr_matrix, s: np.ndarray, t: int) -> None:
        k = min(len(s), max(_ACTIVE_MIN, _ACTIVE_FACTOR * t))
        self.cols = np.sort(np.argpartition(-s, k - 1)[:k]) if k < len(s) else np.arange(len(s))
        self._At = At[self.cols]

    def value(self, w: np.ndarray, u: np.ndarray, t: int) -> tuple[float, np.ndarray]:
        """(The bound over the active views only, not a bound over all; the t active views attaining it)."""
        s = self._At @ u
        top = np.argpartition(-s, t - 1)[:t] if t < len(s) else np.arange(len(s))
        return float((w - u).sum() + s[top].sum()), self.cols[top]

    def extend(self, At: sp.csr_matrix, s: np.ndarray, t: int) -> None:
        """Activate the views of the t highest full scores `s` that are not active yet."""
        top = np.argpartition(-s, t - 1)[:t] if t < len(s) else np.arange(len(s))
        new = np.setdiff1d(top, self.cols)
        if len(new):
            self.cols = np.union1d(self.cols, new)
            self._At = At[self.cols]


def max_coverage_dual(dual: CoverageDual, covered: np.ndarray, k: int, area: float) -> Iterator[float]:
    """Upper bounds (m^2) on the best k-view coverage, from the incumbent's uncovered rows as start."""
    for val, _ in dual.descend(np.where(covered, 0.0, dual.w), k, area):
        yield val


def refuted_counts(values: np.ndarray, target: float) -> int:
    """Largest t whose bound values[t - 1] lies below target (0 if none): no t views reach the target."""
    below = np.flatnonzero(values < target * (1.0 - _PROGRESS_RTOL))
    return int(below[-1] + 1) if len(below) else 0


def set_cover_dual(dual: CoverageDual, M: sp.csc_matrix, order: np.ndarray, target: float,
                   lb: int, u0: np.ndarray | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """(lower bound on #views, the multiplier u behind the latest) per step; bounds non-decreasing from lb.

    t is refuted once some u bounds every t-view coverage below target, and one u bounds every t at
    once. `order` is a cover in greedy order; refuting len(order) - 1 views proves it optimal. The
    descent aims at the fewest views not yet refuted and, once they are, at the next count, warm; it ends
    where a descent ends without refuting its aim (about the LP bound). Counts below the LP bound fall in
    a few steps each, where a descent aimed straight at len(order) - 1 views spends itself on a count the
    LP may never refute (abc_mesh_1_scale_4's 24-view cover: 21 after 11 s upwards; aimed at 23 and down,
    not past 20 in 40 s).
    `u0`: multipliers to start from (a descent resumed past a bound proven elsewhere), else the rows the
    cover's first lb views leave uncovered.
    """
    n = len(order)
    best = lb
    if u0 is not None:
        u = np.clip(u0, 0.0, dual.w)
    else:
        u = np.where(union_mask(M, order[:lb]), 0.0, dual.w) if lb > 0 else dual.w.copy()
    while best < n:
        aim, seen, last = max(best, 1), None, math.inf
        while best <= aim:
            for value, u in dual.descend(u, aim, target * (1.0 - _AIM_BELOW)):
                if u is not seen:  # a new best multiplier: what it refutes for every count at once
                    seen = u
                    best = max(best, refuted_counts(dual.values(u, max(1, n - 1)), target) + 1)
                yield best, u
                if best > aim:
                    break
            else:  # ended short of its aim: a fresh descent from its best multipliers, while one still gains
                if value >= last * (1.0 - _RESTART_RTOL):
                    return
                last = value


def core_views(dual: CoverageDual, u: np.ndarray, t: int, target: float) -> np.ndarray:
    """Sorted views that can belong to a t-view selection reaching `target`, by reduced cost at u.

    Forcing view j into the Lagrangian bound gives sum(w - u) + s_j + top_(t-1)(s without j) with
    s = A^T u; where that lies below the target, no t views containing j reach it, so every such
    selection uses only the views returned (those at or above the threshold, with float slack).
    """
    s = dual._scores(u)
    t = max(1, min(t, len(s)))
    others = np.sort(s[np.argpartition(-s, t - 2)[:t - 1]]).sum() if t > 1 else 0.0
    threshold = target - float((dual.w - u).sum()) - others
    return np.flatnonzero(s >= threshold - _CORE_SLACK_RTOL * target)
