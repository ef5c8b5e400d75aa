"""View selection: greedy and HiGHS plans checked against brute force on small instances and scipy's milp (the
tests' own model) on mid-size ones; on large ones the time limits, and the bounds against plans found without
vpdrake; areas by the tests' own dense union, not cover_plan's."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest
import scipy.sparse as sp

from vpdrake.planning import mip, selection
from vpdrake.planning.cover_plan import (
    InfeasibleTargetError,
    column_sums,
    coverable_area,
    coverage_curve,
    merge_identical_rows,
)
from vpdrake.planning.greedy import greedy_max_coverage
from vpdrake.planning.mip import MIP_REL_GAP
from vpdrake.planning.selection import plan_views, select_views

E_FACTOR = 1.0 - 1.0 / math.e


def random_instance(seed: int, n_samples: int = 40, n_views: int = 12,
                    density: float = 0.2) -> tuple[sp.csc_matrix, np.ndarray]:
    """Small random visibility matrix with a few zero-weight and unseen samples."""
    rng = np.random.default_rng(seed)
    A = rng.random((n_samples, n_views)) < density
    w = rng.uniform(0.5, 1.5, n_samples) * 1e-4
    w[rng.random(n_samples) < 0.1] = 0.0
    return sp.csc_matrix(A), w


def spatial_instance(seed: int = 0, n_samples: int = 20_000, n_views: int = 500,
                     cap_fraction: float = 0.03) -> tuple[sp.csc_matrix, np.ndarray]:
    """Samples on a sphere, each view sees a spherical cap (~cap_fraction of the surface) minus 3% dropout."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n_samples, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    C = rng.normal(size=(n_views, 3))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    cos_t = 1.0 - 2.0 * cap_fraction * rng.uniform(0.5, 1.5, n_views)
    vis = (P @ C.T > cos_t) & (rng.random((n_samples, n_views)) > 0.03)
    w = np.full(n_samples, 4 * np.pi * 0.1 ** 2 / n_samples) * rng.uniform(0.5, 1.5, n_samples)
    return sp.csc_matrix(vis), w


def union_area(A: sp.csc_matrix, w: np.ndarray, views) -> float:
    """Independent union area: any() over the dense selected columns."""
    views = list(views)
    if not views:
        return 0.0
    return float(w[np.asarray(A[:, views].todense()).any(axis=1)].sum())


def coverable(A: sp.csc_matrix, w: np.ndarray) -> float:
    """Independent coverable area: the weights of the rows with any True in the dense matrix."""
    return float(w[np.asarray(A.todense()).any(axis=1)].sum())


def milp_reference(A: sp.csc_matrix, w: np.ndarray, *, k: int | None = None, target: float | None = None):
    """The optimum by scipy.optimize.milp on the tests' own formulation (x_j: view j taken, y_i: row i covered,
    y_i <= sum_j A_ij x_j), solved to a zero gap: (best union area for k views) or (fewest views reaching
    target). Shares no code with vpdrake.planning (which builds its own model for highspy)."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    m, n = A.shape
    link = sp.hstack([-sp.csr_matrix(A, dtype=float), sp.eye(m)]).tocsr()   # y - A x <= 0
    cons = [LinearConstraint(link, -np.inf, 0.0)]
    integrality = np.concatenate([np.ones(n), np.zeros(m)])
    if k is not None:
        cons.append(LinearConstraint(np.concatenate([np.ones(n), np.zeros(m)])[None], -np.inf, k))
        c = np.concatenate([np.zeros(n), -w])
    else:
        cons.append(LinearConstraint(np.concatenate([np.zeros(n), w])[None], target, np.inf))
        c = np.concatenate([np.ones(n), np.zeros(m)])
    r = milp(c, constraints=cons, integrality=integrality, bounds=Bounds(0, 1),
             options={"mip_rel_gap": 0.0, "time_limit": 60})
    assert r.status == 0, r.message
    chosen = np.flatnonzero(r.x[:n] > 0.5)
    # The reference's own answer, re-scored by the independent union (not by its objective value).
    return (union_area(A, w, chosen), chosen) if k is not None else (len(chosen), chosen)


def dense_greedy(A: sp.csc_matrix, w: np.ndarray, *, k: int | None = None, target: float | None = None,
                 rng_seed: int | None = None) -> tuple[float, int]:
    """The tests' own greedy by scipy's sparse products (with rng_seed, from a random first view): (union area, views
    taken). A feasible plan found without vpdrake: no valid bound of a budget plan lies below its area, no valid
    lower bound on a cover's size above its count."""
    F = sp.csc_matrix(A, dtype=float)
    covered = np.zeros(F.shape[0], dtype=bool)
    taken = 0

    def take(j: int) -> None:
        covered[F.indices[F.indptr[j]:F.indptr[j + 1]]] = True

    if rng_seed is not None:
        take(int(np.random.default_rng(rng_seed).integers(F.shape[1])))
        taken = 1
    while (k is None or taken < k) and (target is None or w[covered].sum() < target * (1 - 1e-12)):
        gains = F.T @ np.where(covered, 0.0, w)
        if gains.max() <= 0:
            break
        take(int(np.argmax(gains)))
        taken += 1
    return float(w[covered].sum()), taken


def brute_max_coverage(A: sp.csc_matrix, w: np.ndarray, k: int) -> float:
    """Best k-view union area over all k-subsets."""
    return max(union_area(A, w, c) for c in itertools.combinations(range(A.shape[1]), k))


def brute_set_cover(A: sp.csc_matrix, w: np.ndarray, target: float) -> int:
    """Fewest views whose union area reaches target (with 1e-12 relative float slack)."""
    for t in range(A.shape[1] + 1):
        if any(union_area(A, w, c) >= target * (1 - 1e-12) for c in itertools.combinations(range(A.shape[1]), t)):
            return t
    raise AssertionError("target not reachable")


@pytest.mark.parametrize("seed", range(8))
def test_max_coverage_matches_brute_force(seed):
    A, w = random_instance(seed)
    k = 3
    best = brute_max_coverage(A, w, k)
    ilp = select_views(A, w, k=k, time_limit=10)
    greedy = greedy_max_coverage(A, w, k=k)
    assert ilp.covered_area == pytest.approx(best, rel=1e-9)
    assert ilp.optimal and ilp.solver == "highs" and ilp.objective == "max_coverage"
    assert 0.0 <= ilp.gap <= MIP_REL_GAP
    assert len(ilp.views) <= k
    assert ilp.covered_area == pytest.approx(union_area(A, w, ilp.views), rel=1e-12)
    # greedy: never better than optimal, within the (1 - 1/e) guarantee, and its bound really bounds OPT
    assert greedy.covered_area <= best * (1 + 1e-12)
    assert greedy.covered_area >= E_FACTOR * best
    assert greedy.bound >= best * (1 - 1e-12)
    assert ilp.bound >= best * (1 - 1e-9)
    assert 0.0 <= greedy.gap <= 1.0 and greedy.solver == "greedy"


def test_greedy_takes_the_largest_gain_each_step_and_plans_report_their_union_increments():
    """Greedy's step t adds the most area of any view given steps < t (every view's gain recomputed here by
    the independent union); each plan's gains (greedy's and HiGHS's, in greedy-gain order) are the union
    area's increments along its views, and its curve their running sum."""
    A, w = random_instance(3, n_samples=200, n_views=30, density=0.1)
    greedy = greedy_max_coverage(A, w, k=8)
    for t, j in enumerate(greedy.views):
        before = union_area(A, w, greedy.views[:t])
        best_gain = max(union_area(A, w, [*greedy.views[:t], c]) - before for c in range(A.shape[1]))
        assert union_area(A, w, greedy.views[:t + 1]) - before == pytest.approx(best_gain, rel=1e-12, abs=1e-18)
    for plan in (greedy, select_views(A, w, k=8, time_limit=10)):
        prefix = np.array([union_area(A, w, plan.views[:t + 1]) for t in range(len(plan.views))])
        np.testing.assert_allclose(np.diff(prefix, prepend=0.0), plan.gains, rtol=1e-9, atol=1e-18)
        assert prefix[-1] == pytest.approx(plan.covered_area, rel=1e-12)
        np.testing.assert_allclose(coverage_curve(A, w, plan.views), prefix, rtol=1e-12)
        assert np.all(np.diff(plan.gains) <= 1e-15)  # greedy-gain order, ILP plans included
        assert np.all(plan.gains > 0)


def test_coverage_curve_arbitrary_order_is_monotone():
    A, w = random_instance(5, n_samples=100, n_views=20)
    views = np.array([7, 3, 3, 19, 0, 11])
    curve = coverage_curve(A, w, views)
    assert np.all(np.diff(curve) >= 0)
    assert curve[2] == curve[1]  # a repeated view adds nothing
    for i in range(len(views)):
        assert curve[i] == pytest.approx(union_area(A, w, views[:i + 1]), rel=1e-12)
    assert coverage_curve(A, w, np.array([], dtype=int)).shape == (0,)


def test_merge_identical_rows_keeps_the_optimum():
    A, w = random_instance(11, n_samples=30, n_views=10, density=0.3)
    rng = np.random.default_rng(0)
    dup = rng.integers(0, 30, 40)  # 40 extra copies of existing rows, with their own weights
    A_big = sp.vstack([A, A[dup], sp.csc_matrix((5, 10), dtype=bool)]).tocsc()  # + 5 unseen rows
    w_big = np.concatenate([w, rng.uniform(0, 2e-4, 40), np.full(5, 1e-4)])
    M, wm = merge_identical_rows(A_big, w_big)
    assert M.shape[1] == 10 and M.shape[0] <= 30
    assert np.all(wm > 0) and np.all(np.diff(M.tocsr().indptr) > 0)
    rows = {tuple(r) for r in np.asarray(M.todense())}
    assert len(rows) == M.shape[0]  # no two merged rows alike
    assert wm.sum() == pytest.approx(coverable(A_big, w_big), rel=1e-12)
    for k in (2, 3):
        best = brute_max_coverage(A_big, w_big, k)
        assert brute_max_coverage(M, wm, k) == pytest.approx(best, rel=1e-12)
        assert select_views(A_big, w_big, k=k, time_limit=10).covered_area == pytest.approx(best, rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_set_cover_matches_brute_force(seed):
    A, w = random_instance(seed + 100)
    assert coverable_area(A, w) == pytest.approx(coverable(A, w), rel=1e-12)
    target = 0.85 * coverable(A, w)
    fewest = brute_set_cover(A, w, target)
    ilp = select_views(A, w, target_area=target, time_limit=10)
    greedy = greedy_max_coverage(A, w, target_area=target)
    assert len(ilp.views) == fewest
    assert ilp.optimal and ilp.gap == 0.0 and ilp.bound == fewest and ilp.objective == "set_cover"
    assert ilp.covered_area >= target * (1 - 1e-9)
    assert union_area(A, w, ilp.views) == pytest.approx(ilp.covered_area, rel=1e-12)
    assert len(greedy.views) >= fewest and greedy.bound <= fewest
    assert greedy.covered_area >= target * (1 - 1e-9)


def test_infeasible_target_raises():
    A, w = random_instance(1)
    too_much = coverable(A, w) * 1.01
    with pytest.raises(ValueError, match="exceeds"):
        select_views(A, w, target_area=too_much)
    with pytest.raises(InfeasibleTargetError):
        greedy_max_coverage(A, w, target_area=too_much)
    with pytest.raises(ValueError):
        plan_views(A, w, target_fraction=1.2)
    # the whole coverable area is a feasible target
    plan = select_views(A, w, target_area=coverable(A, w), time_limit=10)
    assert union_area(A, w, plan.views) == pytest.approx(union_area(A, w, range(A.shape[1])), rel=1e-12)
    assert len(plan.views) == brute_set_cover(A, w, coverable(A, w))


def test_plan_views_arguments_and_edge_cases():
    A, w = random_instance(2)
    with pytest.raises(ValueError):
        plan_views(A, w)
    with pytest.raises(ValueError):
        plan_views(A, w, k=2, target_fraction=0.5)
    with pytest.raises(ValueError):
        plan_views(A, w, k=2, planner="magic")
    with pytest.raises(ValueError):
        greedy_max_coverage(A, w[:-1], k=2)
    empty = plan_views(A, w, k=0)
    assert len(empty.views) == 0 and empty.covered_area == 0.0
    every = plan_views(A, w, k=A.shape[1])  # budget for all views: covers all, trivially optimal
    assert every.covered_area == pytest.approx(union_area(A, w, range(A.shape[1])), rel=1e-12)
    assert every.optimal and every.gap == 0.0
    nothing = plan_views(A, w, target_fraction=0.0)
    assert len(nothing.views) == 0 and nothing.optimal


def subset_union_areas(A: sp.csc_matrix, w: np.ndarray, t: int, chunk: int = 20_000) -> np.ndarray:
    """Independent union area of every t-subset of the views: dense any() over each subset's columns, in chunks."""
    D = np.asarray(A.todense(), dtype=bool)
    if t == 0:
        return np.zeros(1)
    subsets = itertools.combinations(range(D.shape[1]), t)
    areas = []
    while len(c := np.array(list(itertools.islice(subsets, chunk)), dtype=int).reshape(-1, t)):
        areas.append(D[:, c].any(axis=2).T @ w)
    return np.concatenate(areas)


def test_plan_views_ilp_is_the_brute_force_optimum_where_greedy_is_not():
    """plan_views (merged rows, greedy start, HiGHS) against every subset of 20 views: the best 5-view union (15,504
    subsets) and the fewest views for 90 % (no 11-subset of the 167,960 reaches it); on this instance greedy misses
    both, so a route that fell back to greedy's plan fails."""
    small = random_instance(0)
    assert subset_union_areas(*small, 3).max() == pytest.approx(brute_max_coverage(*small, 3), rel=1e-12)
    A, w = random_instance(3, n_samples=300, n_views=20, density=0.08)
    best = subset_union_areas(A, w, 5).max()
    greedy = plan_views(A, w, k=5, planner="greedy")
    ilp = plan_views(A, w, k=5)
    assert len(ilp.views) <= 5 and union_area(A, w, ilp.views) == pytest.approx(best, rel=1e-9)
    assert ilp.covered_area == pytest.approx(best, rel=1e-9)
    assert greedy.covered_area < best * (1 - 1e-6)
    assert best * (1 - 1e-9) <= ilp.bound <= greedy.bound + 1e-15  # a true bound, the tighter of both
    np.testing.assert_array_equal(ilp.views, plan_views(A, w, k=5).views)  # and deterministic
    target = 0.9 * coverable(A, w)
    sc_greedy = plan_views(A, w, target_fraction=0.9, planner="greedy")
    sc_ilp = plan_views(A, w, target_fraction=0.9)
    fewest = len(sc_ilp.views)
    assert union_area(A, w, sc_ilp.views) >= target * (1 - 1e-9)
    assert not np.any(subset_union_areas(A, w, fewest - 1) >= target * (1 - 1e-12))  # no fewer views reach it
    assert len(sc_greedy.views) > fewest
    assert sc_ilp.covered_area == pytest.approx(union_area(A, w, sc_ilp.views), rel=1e-12)


def test_worker_process_and_in_process_solves_give_the_brute_force_optimum(monkeypatch):
    """The MIP in-process and in its worker process (forced by SUBPROCESS_MIN_NNZ = 0): both the best 4-view
    union over all 1,001 subsets and the fewest views for 90 % by brute force."""
    A, w = random_instance(4, n_samples=120, n_views=14, density=0.15)
    target = 0.9 * coverable(A, w)
    best = subset_union_areas(A, w, 4).max()
    fewest = next(t for t in range(A.shape[1] + 1) if np.any(subset_union_areas(A, w, t) >= target * (1 - 1e-12)))
    for where in ("here", "worker"):
        if where == "worker":
            monkeypatch.setattr(mip, "SUBPROCESS_MIN_NNZ", 0)
        mc = select_views(A, w, k=4, time_limit=20)
        sc = select_views(A, w, target_area=target, time_limit=20)
        assert mc.optimal and len(mc.views) <= 4, where
        assert union_area(A, w, mc.views) == pytest.approx(best, rel=1e-9), where
        assert sc.optimal and len(sc.views) == fewest and union_area(A, w, sc.views) >= target * (1 - 1e-9), where


@pytest.mark.parametrize("seed", [45])
def test_plan_views_matches_scipy_milp_where_brute_force_is_out_of_reach(seed):
    """60 views, 400 rows: C(60, 6) = 50 M subsets, so the reference is scipy's milp on the tests' own model,
    solved to a zero gap. plan_views' 6-view union is that optimum (HiGHS may stop within MIP_REL_GAP) and
    its bound bounds it; its cover of 90 % has the reference's count. Greedy misses both on this seed."""
    A, w = random_instance(seed, n_samples=400, n_views=60, density=0.05)
    best, _ = milp_reference(A, w, k=6)
    plan = plan_views(A, w, k=6, time_limit=20)
    got = union_area(A, w, plan.views)
    assert len(plan.views) <= 6 and best * (1 - MIP_REL_GAP) <= got <= best * (1 + 1e-12)
    assert plan.bound >= best * (1 - 1e-9)
    assert union_area(A, w, plan_views(A, w, k=6, planner="greedy").views) < best * (1 - MIP_REL_GAP)
    target = 0.9 * coverable(A, w)
    fewest, chosen = milp_reference(A, w, target=target)
    assert union_area(A, w, chosen) >= target * (1 - 1e-9)
    cover = plan_views(A, w, target_fraction=0.9, time_limit=20)
    assert len(cover.views) == fewest and cover.optimal
    assert len(plan_views(A, w, target_fraction=0.9, planner="greedy").views) > fewest
    assert union_area(A, w, cover.views) >= target * (1 - 1e-9) and cover.bound <= fewest


def test_large_instance_respects_time_limit_and_reports_a_gap():
    A, w = spatial_instance()
    limit = 4.0
    for kwargs in ({"k": 25}, {"target_fraction": 0.95}):
        greedy = plan_views(A, w, planner="greedy", **kwargs)
        t0 = time.perf_counter()
        plan = plan_views(A, w, time_limit=limit, **kwargs)
        wall = time.perf_counter() - t0
        assert wall <= limit + 1.0, f"{kwargs}: {wall:.2f} s for a {limit} s limit"
        assert plan.seconds <= wall
        assert 0.0 <= plan.gap <= 1.0
        assert plan.covered_area == pytest.approx(union_area(A, w, plan.views), rel=1e-9)
        if "k" in kwargs:
            assert len(plan.views) <= 25
            assert plan.covered_area >= greedy.covered_area
            # A valid bound: no plan found without vpdrake (greedy from 3 random first views) beats it.
            assert plan.bound >= max(dense_greedy(A, w, k=25, rng_seed=r)[0] for r in range(3)) * (1 - 1e-9)
        else:
            assert len(plan.views) <= len(greedy.views)
            # A valid lower bound: no cover found without vpdrake is smaller than it.
            target = 0.95 * coverable(A, w)
            assert plan.bound <= min(dense_greedy(A, w, target=target, rng_seed=r)[1] for r in range(3))
            assert union_area(A, w, plan.views) >= 0.95 * coverable(A, w) * (1 - 1e-9)


def test_worker_is_killed_at_the_deadline(monkeypatch):
    A, w = spatial_instance(seed=1)
    monkeypatch.setattr(mip, "HIGHS_MARGIN_S", -60.0)  # HiGHS would run a minute past the deadline
    greedy = greedy_max_coverage(A, w, k=20)
    t0 = time.perf_counter()
    plan = select_views(A, w, k=20, time_limit=3.0)
    wall = time.perf_counter() - t0
    assert wall <= 4.0
    assert len(plan.views) <= 20 and plan.covered_area >= greedy.covered_area
    assert plan.bound <= greedy.bound
    assert plan.bound >= max(dense_greedy(A, w, k=20, rng_seed=r)[0] for r in range(3)) * (1 - 1e-9)


def test_greedy_runs_once_per_plan_views_call(monkeypatch):
    from vpdrake.planning import greedy as greedy_module

    full_runs = []
    original = greedy_module.lazy_greedy

    def counting(A, w, **kw):
        if kw.get("candidates") is None and kw.get("initial") is None:
            full_runs.append(kw)  # a greedy over every view, not a reordering of a chosen few
        return original(A, w, **kw)

    monkeypatch.setattr(greedy_module, "lazy_greedy", counting)
    monkeypatch.setattr(selection, "lazy_greedy", counting)
    A, w = random_instance(7, n_samples=300, n_views=40, density=0.08)
    for kwargs in ({"k": 5}, {"target_fraction": 0.9}):
        for planner in ("greedy", "ilp"):
            full_runs.clear()
            plan_views(A, w, planner=planner, **kwargs)
            assert len(full_runs) == 1, (kwargs, planner, full_runs)


def test_large_model_route_respects_time_limit(monkeypatch):
    # The route for models too large for HiGHS whole (the Lagrangian, then the core MIP), on a model that
    # would otherwise take the whole-model route: the limit holds and the plan is a cover with a bound.
    A, w = spatial_instance(seed=2)
    monkeypatch.setattr(selection, "MIP_MAX_NNZ", 0)
    greedy = plan_views(A, w, planner="greedy", target_fraction=0.95)
    limit = 4.0
    t0 = time.perf_counter()
    plan = plan_views(A, w, time_limit=limit, target_fraction=0.95)
    wall = time.perf_counter() - t0
    assert wall <= limit + 1.0, f"{wall:.2f} s for a {limit} s limit"
    assert len(plan.views) <= len(greedy.views) and greedy.bound <= plan.bound
    assert plan.bound <= min(dense_greedy(A, w, target=0.95 * coverable(A, w), rng_seed=r)[1] for r in range(3))
    assert plan.bound_method in ("counting", "lagrangian", "core", "core mip")
    assert plan.covered_area == pytest.approx(union_area(A, w, plan.views), rel=1e-9)
    assert union_area(A, w, plan.views) >= 0.95 * coverable(A, w) * (1 - 1e-9)


def test_column_sums_match_the_dense_product_with_empty_columns_anywhere():
    rng = np.random.default_rng(0)
    for _ in range(20):
        D = rng.random((30, 12)) < 0.1
        D[:, rng.integers(12, size=3)] = False  # empty columns, the first and last among them at times
        v = rng.random(30)
        assert np.allclose(column_sums(sp.csc_matrix(D), v), D.T.astype(float) @ v, rtol=1e-14, atol=0.0)
    assert np.array_equal(column_sums(sp.csc_matrix((5, 4), dtype=bool), np.ones(5)), np.zeros(4))


def test_a_start_better_than_greedy_is_kept_and_a_worse_one_is_not():
    """plan_views(start=...) goes on from a known plan where it beats greedy's (the refinement's start): the
    brute-force optimum as start comes back, for a target and for a budget; a worse start changes nothing."""
    kept_cover = kept_budget = 0
    for seed in range(300, 400):
        A, w = random_instance(seed)
        target = 0.85 * coverable(A, w)
        greedy = plan_views(A, w, target_fraction=0.85, planner="greedy")
        fewest = brute_set_cover(A, w, target)
        if len(greedy.views) > fewest and kept_cover < 3:
            best = next(c for c in itertools.combinations(range(A.shape[1]), fewest)
                        if union_area(A, w, c) >= target * (1 - 1e-12))
            plan = plan_views(A, w, target_fraction=0.85, planner="greedy", start=np.array(best))
            assert sorted(plan.views) == sorted(best) and plan.bound == greedy.bound
            assert union_area(A, w, plan.views) == pytest.approx(plan.covered_area, rel=1e-12)
            every = plan_views(A, w, target_fraction=0.85, planner="greedy", start=np.arange(A.shape[1]))
            assert list(every.views) == list(greedy.views)
            kept_cover += 1
        k = 3
        budget = plan_views(A, w, k=k, planner="greedy")
        top = brute_max_coverage(A, w, k)
        if budget.covered_area < top * (1 - 1e-9) and kept_budget < 3:
            best = max(itertools.combinations(range(A.shape[1]), k), key=lambda c: union_area(A, w, c))
            plan = plan_views(A, w, k=k, planner="greedy", start=np.array(best))
            assert plan.covered_area == pytest.approx(top, rel=1e-12) and plan.bound >= top * (1 - 1e-12)
            assert list(plan_views(A, w, k=k, planner="greedy", start=np.array(best[:1])).views) == list(budget.views)
            kept_budget += 1
        if kept_cover == kept_budget == 3:
            break
    assert kept_cover == kept_budget == 3
    with pytest.raises(ValueError, match="column indices"):
        plan_views(A, w, k=2, start=np.array([0, A.shape[1]]))


def test_a_plans_multipliers_refute_its_bound_and_start_a_plan_on_more_columns(monkeypatch):
    """CoverPlan.multipliers, per row of the matrix, recomputed here by the Lagrangian's closed form
    sum(w - u) + top_t(A^T u): they refute every count below the plan's bound (the merged rows' multipliers
    spread back over their rows without losing anything), and a plan on more columns started from them keeps
    a valid bound (at most brute force's fewest views)."""
    monkeypatch.setattr(selection, "MIP_MAX_NNZ", 0)  # the Lagrangian's route, where the multipliers come from
    checked = 0
    for seed in range(500, 540):
        A, w = random_instance(seed, n_samples=300, n_views=15, density=0.12)
        old = A[:, :10].tocsc()
        target = 0.85 * coverable(old, w)
        plan = plan_views(old, w, target_fraction=0.85, time_limit=1)
        if plan.bound_method != "lagrangian" or plan.bound < 2:
            continue
        u = plan.multipliers
        assert u.shape == w.shape and np.all(u >= 0) and np.all(u <= w * (1 + 1e-12))
        s = np.sort(np.asarray(old.T @ u).ravel())[::-1]
        t = int(plan.bound) - 1
        assert float((w - u).sum() + s[:t].sum()) < target  # no t views reach the target
        wider = select_views(A, w, target_area=target, time_limit=1, start=plan.views, multipliers=u)
        fewest = brute_set_cover(A, w, target)
        assert wider.bound <= fewest <= len(wider.views) <= len(plan.views)
        checked += 1
        if checked == 3:
            break
    assert checked >= 3
    with pytest.raises(ValueError, match="one value per row"):
        select_views(A, w, target_area=target, multipliers=np.zeros(3))
