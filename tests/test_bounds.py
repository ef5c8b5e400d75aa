"""The proven bounds of view selection, exercised directly: brute force on small random instances, the LP
written out here (scipy's linprog), and closed forms. On these instances HiGHS would close the MIP at once
and the Lagrangian would never run inside `select_views`, so it is called here by itself, and once through
the driver with the MIP replaced by one that only lets the bound run. On 150 views a descent prices only
its active views most steps; the local searches are checked by brute force over every swap and against
the fewest views."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

from vpdrake.planning import bounds as bounds_module
from vpdrake.planning import selection
from vpdrake.planning.bounds import (
    CoverageDual,
    core_views,
    max_coverage_bound,
    max_coverage_dual,
    online_bound,
    set_cover_dual,
    set_cover_lower_bound,
)
from vpdrake.planning.cover_plan import coverable_area, merge_identical_rows, union_mask
from vpdrake.planning.greedy import CoverSearch, greedy_max_coverage, lazy_greedy, shrink_cover, swap_search
from vpdrake.planning.mip import MipResult
from vpdrake.planning.selection import select_views


def random_instance(seed: int, n_samples: int = 40, n_views: int = 12,
                    density: float = 0.2) -> tuple[sp.csc_matrix, np.ndarray]:
    """Small random visibility matrix and sample areas (m^2)."""
    rng = np.random.default_rng(seed)
    return sp.csc_matrix(rng.random((n_samples, n_views)) < density), rng.uniform(0.5, 1.5, n_samples) * 1e-4


def brute_max_coverage(A: sp.csc_matrix, w: np.ndarray, k: int) -> float:
    """Best k-view union area over all k-subsets (dense columns)."""
    D = A.toarray()
    return max(float(w[D[:, list(c)].any(axis=1)].sum()) for c in itertools.combinations(range(A.shape[1]), k))


def brute_fewest(A: sp.csc_matrix, w: np.ndarray, target: float) -> int:
    """Fewest views whose union reaches target (1e-12 relative float slack), over all subsets by size."""
    D = A.toarray()
    for t in range(A.shape[1] + 1):
        if any(float(w[D[:, list(c)].any(axis=1)].sum()) >= target * (1 - 1e-12)
               for c in itertools.combinations(range(A.shape[1]), t)):
            return t
    raise AssertionError("target not reachable")


def lp_max_coverage(A: sp.csc_matrix, w: np.ndarray, k: int) -> float:
    """The LP relaxation max w.y s.t. y_i <= sum_j A_ij x_j, sum x <= k, 0 <= x, y <= 1 (dense, by linprog)."""
    m, n = A.shape
    D = A.toarray().astype(float)
    cost = np.concatenate([np.zeros(n), -w])
    A_ub = np.vstack([np.hstack([-D, np.eye(m)]), np.concatenate([np.ones(n), np.zeros(m)])[None, :]])
    b_ub = np.concatenate([np.zeros(m), [k]])
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, bounds=(0.0, 1.0), method="highs")
    assert res.status == 0
    return -res.fun


@pytest.mark.parametrize("seed", range(4))
def test_lagrangian_value_bounds_every_k_subset_for_any_multipliers(seed):
    A, w = random_instance(seed)
    dual = CoverageDual(A, w)
    rng = np.random.default_rng(seed)
    for t in (1, 2, 3):
        best = brute_max_coverage(A, w, t)
        for _ in range(20):
            u = w * rng.random(len(w))  # any u in [0, w] is a valid multiplier
            val, top = dual.value(u, t)
            assert val >= best * (1 - 1e-12)
            assert len(top) == t
        # Closed forms at the box corners: u = 0 gives the whole area, u = w the t largest single views.
        assert dual.value(np.zeros_like(w), t)[0] == pytest.approx(w.sum(), rel=1e-12)
        col = np.sort(np.asarray(A.T.astype(float) @ w).ravel())[::-1]
        assert dual.value(w.copy(), t)[0] == pytest.approx(col[:t].sum(), rel=1e-12)


@pytest.mark.parametrize("seed", [1, 3, 5, 7])  # instances where the LP bound lies above the optimum
def test_lagrangian_descent_reaches_the_lp_bound_and_never_passes_the_optimum(seed):
    A, w = random_instance(seed)
    k = 3
    M, wm = merge_identical_rows(A, w)
    best = brute_max_coverage(A, w, k)
    lp = lp_max_coverage(M, wm, k)
    greedy = greedy_max_coverage(A, w, k=k)
    covered = union_mask(M, greedy.views)
    values = list(max_coverage_dual(CoverageDual(M, wm), covered, k, float(wm[covered].sum())))
    assert len(values) > 20  # it really iterates: the bound does not meet the optimum at once
    assert np.all(np.diff(values) <= 0)  # best-so-far
    # Every iterate is a bound on the optimum, and (a Lagrangian of this relaxation) at least the LP value.
    assert min(values) >= best * (1 - 1e-12) and min(values) >= lp * (1 - 1e-9)
    assert values[-1] <= lp * (1 + 1e-3)  # it gets to the LP bound
    assert values[-1] < greedy.bound * 0.9  # far tighter than the greedy guarantee
    assert greedy.covered_area <= best * (1 + 1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_set_cover_dual_lower_bounds_never_exceed_the_fewest_views(seed):
    A, w = random_instance(100 + seed, n_samples=60, n_views=14, density=0.15)
    target = 0.9 * coverable_area(A, w)
    M, wm = merge_identical_rows(A, w)
    fewest = brute_fewest(A, w, target)
    order = np.asarray(lazy_greedy(M, wm, target=target)[0])
    counting = set_cover_lower_bound(M, wm, target)
    bounds = [b for b, _ in set_cover_dual(CoverageDual(M, wm), M, order, target, counting)]
    assert bounds and np.all(np.diff(bounds) >= 0)
    assert counting <= max(bounds) <= fewest <= len(order)
    assert max(bounds) >= fewest - 1  # within one view of the optimum on every one of these instances
    assert max(bounds) > counting  # and beyond what counting view areas proves


def test_greedy_bounds_against_brute_force_and_closed_form():
    # Three views over four unit samples: view 0 sees {0, 1}, view 1 sees {1, 2}, view 2 sees {3}.
    A = sp.csc_matrix(np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1]], dtype=bool))
    w = np.ones(4)
    covered = union_mask(A, np.array([0]))
    # After view 0: marginal gains 0, 1, 1; area 2 + the two largest = 4 (the coverable area).
    assert online_bound(A, w, 2, covered, 2.0, 4.0) == 4.0
    assert online_bound(A, w, 1, covered, 2.0, 4.0) == 3.0
    # classic guarantee for k = 1 is area / (1 - 0) = area itself: the greedy first view is optimal.
    assert max_coverage_bound(A, w, 1, covered, 2.0, 4.0) == 2.0
    assert set_cover_lower_bound(A, w, 3.5) == 2 and set_cover_lower_bound(A, w, 0.0) == 0
    for seed in range(4):
        A, w = random_instance(seed)
        for k in (2, 3, 4):
            g = greedy_max_coverage(A, w, k=k)
            assert g.bound >= brute_max_coverage(A, w, k) * (1 - 1e-12)
        target = 0.8 * coverable_area(A, w)
        assert set_cover_lower_bound(A, w, target) <= brute_fewest(A, w, target)


def _mip_out_of_time(task, side, done) -> MipResult:
    """A HiGHS stand-in that finds nothing and proves nothing while the Lagrangian runs to its end."""
    for _ in side:
        if done():
            break
    return MipResult(views=None, dual_bound=math.nan, optimal=False)


@pytest.mark.parametrize("seed", [1, 3, 7])
def test_select_views_reports_the_lagrangian_bound_when_the_mip_proves_nothing(monkeypatch, seed):
    A, w = random_instance(seed)
    k = 3
    greedy = greedy_max_coverage(A, w, k=k)
    monkeypatch.setattr(selection, "solve_mip", _mip_out_of_time)
    plan = select_views(A, w, k=k, time_limit=20)
    best = brute_max_coverage(A, w, k)
    assert plan.solver == "highs" and not plan.optimal
    assert greedy.covered_area <= plan.covered_area <= best * (1 + 1e-12)  # the polished start, never worse
    assert best * (1 - 1e-9) <= plan.bound < 0.9 * greedy.bound  # the Lagrangian's, not greedy's
    assert plan.gap == pytest.approx((plan.bound - plan.covered_area) / plan.bound, rel=1e-12)
    # Set cover: the reported lower bound is the Lagrangian's, and still below the brute-force optimum.
    A, w = random_instance(100 + seed, n_samples=60, n_views=14, density=0.15)
    target = 0.9 * coverable_area(A, w)
    counting = greedy_max_coverage(A, w, target_area=target).bound
    cover = select_views(A, w, target_area=target, time_limit=20)
    assert counting < cover.bound <= brute_fewest(A, w, target) <= len(cover.views)


def _subsets_reaching(A: sp.csc_matrix, w: np.ndarray, t: int, target: float) -> list[tuple[int, ...]]:
    """Every t-subset of views whose union reaches target (dense brute force)."""
    D = A.toarray()
    return [c for c in itertools.combinations(range(A.shape[1]), t)
            if float(w[D[:, list(c)].any(axis=1)].sum()) >= target * (1 - 1e-12)]


@pytest.mark.parametrize("seed", [13, 213, 218])
def test_core_views_hold_every_selection_that_reaches_the_target(seed):
    A, w = random_instance(seed, n_samples=60, n_views=16, density=0.15)
    target = 0.9 * coverable_area(A, w)
    M, wm = merge_identical_rows(A, w)
    dual = CoverageDual(M, wm)
    fewest = brute_fewest(A, w, target)
    order = np.asarray(lazy_greedy(M, wm, target=target)[0])
    _, u_end = list(set_cover_dual(dual, M, order, target, 1))[-1]
    rng = np.random.default_rng(seed)
    for t in (fewest, fewest + 1):
        reaching = _subsets_reaching(A, w, t, target)
        assert reaching  # the check below is not vacuous
        for u in [u_end] + [wm * rng.random(len(wm)) for _ in range(10)]:
            core = set(core_views(dual, u, t, target).tolist())
            assert all(set(c) <= core for c in reaching)
    # Where no selection reaches the target, the descent's multipliers do drop views: a smaller core MIP.
    assert len(core_views(dual, u_end, fewest - 1, target)) < M.shape[1]


@pytest.mark.parametrize("seed", [205, 213, 218, 222, 225, 228, 234])
def test_core_mip_proves_the_fewest_views_where_the_lagrangian_stops_one_short(monkeypatch, seed):
    A, w = random_instance(seed, n_samples=60, n_views=16, density=0.15)
    target = 0.9 * coverable_area(A, w)
    M, wm = merge_identical_rows(A, w)
    order = shrink_cover(M, wm, np.asarray(lazy_greedy(M, wm, target=target)[0]), target, math.inf)
    lagrangian = max(b for b, _ in set_cover_dual(CoverageDual(M, wm), M, order, target, 1))
    fewest = brute_fewest(A, w, target)
    assert lagrangian < fewest or len(order) > fewest  # the Lagrangian alone does not settle these
    monkeypatch.setattr(selection, "MIP_MAX_NNZ", 0)  # take the large-model path: Lagrangian, then core MIP
    plan = select_views(A, w, target_area=target, time_limit=20)
    assert len(plan.views) == fewest == plan.bound and plan.optimal and plan.gap == 0.0
    assert plan.covered_area >= target * (1 - 1e-9)
    assert plan.bound_method == ("core mip" if lagrangian < fewest else "lagrangian")


def lp_fewest(A: sp.csc_matrix, w: np.ndarray, target: float) -> float:
    """The LP relaxation min sum x s.t. sum w.y >= target, y_i <= sum_j A_ij x_j, 0 <= x, y <= 1 (by linprog)."""
    m, n = A.shape
    D = A.toarray().astype(float)
    cost = np.concatenate([np.ones(n), np.zeros(m)])
    A_ub = np.vstack([np.hstack([-D, np.eye(m)]), np.concatenate([np.zeros(n), -w])[None, :]])
    res = linprog(cost, A_ub=A_ub, b_ub=np.concatenate([np.zeros(m), [-target]]), bounds=(0.0, 1.0), method="highs")
    assert res.status == 0
    return res.fun


@pytest.mark.parametrize("seed", range(4))
def test_descent_pricing_only_its_active_views_still_bounds_and_reaches_the_lp(monkeypatch, seed):
    # 150 views, of which a descent starts with ~50 active: the restricted steps really run here.
    A, w = random_instance(seed, n_samples=80, n_views=150, density=0.04)
    M, wm = merge_identical_rows(A, w)
    active_sizes = []
    init = bounds_module._Active.__init__

    def spy(self, *args):
        init(self, *args)
        active_sizes.append(len(self.cols))

    monkeypatch.setattr(bounds_module._Active, "__init__", spy)
    k = 4
    lp = lp_max_coverage(M, wm, k)
    covered = union_mask(M, greedy_max_coverage(A, w, k=k).views)
    values = list(max_coverage_dual(CoverageDual(M, wm), covered, k, float(wm[covered].sum())))
    assert active_sizes and active_sizes[0] < M.shape[1]
    assert min(values) >= lp * (1 - 1e-9) and values[-1] <= lp * (1 + 1e-4)
    # Set cover: every bound is at most the LP's ceiling (so at most the fewest views), and within one of it.
    target = 0.9 * coverable_area(A, w)
    order = np.asarray(lazy_greedy(M, wm, target=target)[0])
    found = [b for b, _ in set_cover_dual(CoverageDual(M, wm), M, order, target, 1)]
    lp_ceiling = math.ceil(lp_fewest(M, wm, target) - 1e-9)
    assert lp_ceiling - 1 <= max(found) <= lp_ceiling < len(order)
    assert all(size < M.shape[1] for size in active_sizes)


@pytest.mark.parametrize("seed", range(4))
def test_swap_search_leaves_no_swap_that_adds_area(seed):
    A, w = random_instance(seed, n_samples=60, n_views=16, density=0.15)
    M, wm = merge_identical_rows(A, w)
    start = np.random.default_rng(seed).choice(M.shape[1], 4, replace=False)
    out = swap_search(M, wm, start, math.inf)
    area = float(wm[union_mask(M, out)].sum())
    assert len(set(out.tolist())) == 4 and area >= float(wm[union_mask(M, start)].sum())
    for pos, j in itertools.product(range(4), range(M.shape[1])):  # brute force over every single swap
        if j not in out:
            swapped = out.copy()
            swapped[pos] = j
            assert float(wm[union_mask(M, swapped)].sum()) <= area * (1 + 1e-9)


@pytest.mark.parametrize("seed", [323, 425, 460, 544, 600])  # shrinking stops one view above the fewest
def test_cover_search_finds_the_cover_of_one_view_fewer_that_shrinking_misses(seed):
    A, w = random_instance(seed, n_samples=60, n_views=16, density=0.15)
    target = 0.9 * coverable_area(A, w)
    M, wm = merge_identical_rows(A, w)
    order = shrink_cover(M, wm, np.asarray(lazy_greedy(M, wm, target=target)[0]), target, math.inf)
    fewest = brute_fewest(A, w, target)
    assert len(order) == fewest + 1
    found = CoverSearch(M, wm, target, order, seed=0).run(time.time() + 30)
    assert found is not None and len(set(found.tolist())) == len(found) == fewest
    assert float(wm[union_mask(M, found)].sum()) >= target


@pytest.mark.parametrize("seed", range(8))
def test_set_cover_descent_reaches_the_lp_ceiling(seed):
    # Covers of 16-19 views over an LP of 13.5-15.5: counts below the LP's ceiling are refuted one after another,
    # up to the ceiling itself (a descent aimed at the cover's n - 1 stopped one short on seeds 2 and 5).
    A, w = random_instance(seed, n_samples=80, n_views=150, density=0.04)
    M, wm = merge_identical_rows(A, w)
    target = 0.9 * coverable_area(A, w)
    order = np.asarray(lazy_greedy(M, wm, target=target)[0])
    found = [b for b, _ in set_cover_dual(CoverageDual(M, wm), M, order, target, 1)]
    lp_ceiling = math.ceil(lp_fewest(M, wm, target) - 1e-9)
    assert len(order) >= lp_ceiling + 1  # the cover leaves something to prove
    assert max(found) == lp_ceiling
