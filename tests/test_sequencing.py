"""View sequencing on cycle time: exact DP against brute force, OR-Tools against nearest-neighbour + 2-opt, detours."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vpdrake.planning import sequencing as sq
from vpdrake.planning.movej import MotionParams
from vpdrake.planning.sequencing import Sequence, order_views

PARAMS = MotionParams(speed=2.0, accel=4.0, settle_s=0.3, capture_s=0.1)
DWELL = PARAMS.settle_s + PARAMS.capture_s


def travel_time(a: np.ndarray, b: np.ndarray, params: MotionParams = PARAMS) -> float:
    """movej time written out independently: trapezoid D/v + v/a, or triangle 2 sqrt(D/a) below D = v^2/a."""
    D = float(np.max(np.abs(np.asarray(b) - np.asarray(a))))
    v, acc = params.speed, params.accel
    return D / v + v / acc if D >= v * v / acc else 2.0 * np.sqrt(D / acc)


def random_views(seed: int, n: int, n_branches: int = 2) -> tuple[np.ndarray, list[np.ndarray]]:
    """Home and n views with n_branches IK-like alternatives each (elbow/wrist flips)."""
    rng = np.random.default_rng(seed)
    home = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
    views = []
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, 6)
        alts = [q]
        for _ in range(n_branches - 1):
            alt = q.copy()
            alt[1:4] += rng.normal(0.0, 1.0, 3)
            alt[5] -= np.sign(alt[5]) * 2 * np.pi  # the same flange pose one wrist turn away
            alts.append(alt)
        views.append(np.asarray(alts))
    return home, views


def tour_time(home: np.ndarray, joints: np.ndarray) -> float:
    """Independent home -> joints -> home cycle time: movej times plus settle and capture at each view."""
    path = [home, *joints, home]
    return sum(travel_time(a, b) for a, b in zip(path[:-1], path[1:])) + DWELL * len(joints)


def check_consistent(seq: Sequence, home: np.ndarray, views: list[np.ndarray]) -> None:
    """order is a permutation; joints are the chosen branches; duration matches the joints."""
    assert sorted(seq.order.tolist()) == list(range(len(views)))
    assert len(seq.branches) == len(seq.order) == len(seq.joints)
    for i, (v, b) in enumerate(zip(seq.order, seq.branches)):
        np.testing.assert_array_equal(seq.joints[i], views[v][b])
    assert seq.duration == pytest.approx(tour_time(home, seq.joints), rel=1e-12)


def brute_force(home: np.ndarray, views: list[np.ndarray]) -> float:
    """Best home -> views -> home time over all orders and branch choices."""
    best = np.inf
    for perm in itertools.permutations(range(len(views))):
        for choice in itertools.product(*(range(len(views[v])) for v in perm)):
            best = min(best, tour_time(home, np.array([views[v][b] for v, b in zip(perm, choice)])))
    return best


def two_opt_reference(home: np.ndarray, views: list[np.ndarray]) -> float:
    """Plain nearest neighbour (nearest branch) + first-improvement 2-opt, written independently."""
    todo = set(range(len(views)))
    cur, tour = home, []
    while todo:
        v, b = min(((v, b) for v in todo for b in range(len(views[v]))),
                   key=lambda vb: travel_time(cur, views[vb[0]][vb[1]]))
        tour.append(views[v][b])
        cur = views[v][b]
        todo.remove(v)
    path = [home, *tour, home]
    d = lambda a, b: travel_time(a, b)  # noqa: E731
    improved = True
    while improved:
        improved = False
        for i in range(1, len(path) - 2):
            for j in range(i + 1, len(path) - 1):
                if d(path[i - 1], path[j]) + d(path[i], path[j + 1]) < \
                        d(path[i - 1], path[i]) + d(path[j], path[j + 1]) - 1e-12:
                    path[i:j + 1] = path[i:j + 1][::-1]
                    improved = True
    return tour_time(home, np.array(path[1:-1]))


@pytest.mark.parametrize("seed", range(4))
def test_exact_equals_brute_force(seed):
    home, views = random_views(seed, 5, n_branches=2)
    seq = order_views(home, views, PARAMS)
    assert seq.method == "exact" and seq.optimal
    check_consistent(seq, home, views)
    assert seq.duration == pytest.approx(brute_force(home, views), rel=1e-12)


def test_exact_with_uneven_branch_counts():
    home, views = random_views(9, 4, n_branches=3)
    views[1] = views[1][:1]  # a view with a single branch
    views[2] = views[2][0]  # ... given as a plain (6,) configuration
    seq = order_views(home, views, PARAMS)
    as_2d = [np.atleast_2d(v) for v in views]
    check_consistent(seq, home, as_2d)
    assert seq.duration == pytest.approx(brute_force(home, as_2d), rel=1e-12)


def test_ortools_never_worse_than_nearest_two_opt():
    home, views = random_views(42, 30, n_branches=2)
    seq = order_views(home, views, PARAMS, time_limit=2.0)
    assert seq.method == "ortools" and not seq.optimal
    check_consistent(seq, home, views)
    g = sq._graph(home, views, PARAMS, None)
    internal = sq._tour_cost(g.T, sq._nearest_two_opt(g))
    assert seq.duration <= internal + 1e-9
    assert seq.duration <= two_opt_reference(home, views) * 1.03


def test_ortools_is_repeatable_when_the_solution_cap_stops_it(monkeypatch):
    monkeypatch.setattr(sq, "_SOLUTIONS_PER_S", 25)  # cap far below what even a loaded machine reaches
    home, views = random_views(7, 25, n_branches=2)
    a = order_views(home, views, PARAMS, time_limit=2.0)
    b = order_views(home, views, PARAMS, time_limit=2.0)
    assert a.method == b.method == "ortools"
    np.testing.assert_array_equal(a.order, b.order)
    np.testing.assert_array_equal(a.branches, b.branches)


def test_heuristics_agree_with_exact_on_few_views():
    home, views = random_views(5, 7, n_branches=2)
    exact = order_views(home, views, PARAMS)
    heur = order_views(home, views, PARAMS, exact_max=0, time_limit=1.0)
    check_consistent(heur, home, views)
    assert exact.duration <= heur.duration + 1e-9
    assert heur.duration <= exact.duration * 1.05


def test_fallback_when_ortools_fails(monkeypatch):
    home, views = random_views(3, 12)
    monkeypatch.setattr(sq, "_ortools", lambda *args, **kwargs: None)
    seq = order_views(home, views, PARAMS, exact_max=4)
    assert seq.method == "nearest"
    check_consistent(seq, home, views)
    assert seq.duration <= two_opt_reference(home, views) * 1.03


def test_seeded_multi_start_and_edge_cases():
    home, views = random_views(8, 15)
    a = order_views(home, views, PARAMS, exact_max=0, time_limit=0.5, seed=3)
    check_consistent(a, home, views)
    empty = order_views(home, [], PARAMS)
    assert empty.duration == 0.0 and empty.order.shape == (0,) and empty.joints.shape == (0, 6)
    one = order_views(home, views[:1], PARAMS)
    assert one.duration == pytest.approx(min(2 * travel_time(home, q) + DWELL for q in views[0]))
    with pytest.raises(ValueError):
        order_views(home, [np.zeros((0, 6))], PARAMS)
    with pytest.raises(ValueError):
        order_views(home, [np.zeros((1, 5))], PARAMS)


def brute_force_with_detours(home: np.ndarray, views: list[np.ndarray], detours: dict) -> float:
    """Best cycle over all orders and branches when some moves take their detour's time (either direction)."""
    def move(a, b, qa, qb):
        t = travel_time(qa, qb)
        return max(t, detours.get((*a, *b), detours.get((*b, *a), t)))

    best = np.inf
    for perm in itertools.permutations(range(len(views))):
        for choice in itertools.product(*(range(len(views[v])) for v in perm)):
            nodes = [(-1, -1)] + list(zip(perm, choice)) + [(-1, -1)]
            qs = [home] + [views[v][b] for v, b in zip(perm, choice)] + [home]
            t = sum(move(a, b, qa, qb) for a, b, qa, qb in zip(nodes[:-1], nodes[1:], qs[:-1], qs[1:]))
            best = min(best, t + DWELL * len(views))
    return best


@pytest.mark.parametrize("seed", range(3))
def test_detours_price_moves_and_exact_still_equals_brute_force(seed):
    home, views = random_views(seed + 20, 5, n_branches=2)
    rng = np.random.default_rng(seed)
    nodes = [(-1, -1)] + [(v, b) for v in range(5) for b in range(2)]
    detours = {}
    for _ in range(8):  # some moves (home ones included) collide and cost 1-4 s more through vias
        a, b = (nodes[i] for i in rng.choice(len(nodes), 2, replace=False))
        if a[0] != b[0]:
            qa = home if a[0] < 0 else views[a[0]][a[1]]
            qb = home if b[0] < 0 else views[b[0]][b[1]]
            detours[(*a, *b)] = travel_time(qa, qb) + rng.uniform(1.0, 4.0)
    plain = order_views(home, views, PARAMS)
    seq = order_views(home, views, PARAMS, detours=detours)
    assert seq.duration == pytest.approx(brute_force_with_detours(home, views, detours), rel=1e-12)
    assert seq.duration >= plain.duration - 1e-12  # detours only add time
    heur = order_views(home, views, PARAMS, exact_max=0, time_limit=0.5, detours=detours)
    assert seq.duration <= heur.duration + 1e-9
    with pytest.raises(ValueError):
        order_views(home, views, PARAMS, detours={(0, 7, 1, 0): 1.0})  # view 0 has no branch 7
