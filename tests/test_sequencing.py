"""View sequencing: exact DP against brute force, OR-Tools against nearest-neighbour + 2-opt, travel-time basics."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vpdrake.planning import sequencing as sq
from vpdrake.planning.sequencing import Sequence, order_views, travel_time, travel_time_matrix

V_MAX = np.radians([120, 120, 180, 180, 180, 180])  # UR10e joint speed limits (rad/s)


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
    """Independent home -> joints -> home travel time."""
    path = [home, *joints, home]
    return sum(travel_time(a, b, V_MAX) for a, b in zip(path[:-1], path[1:]))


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
                   key=lambda vb: travel_time(cur, views[vb[0]][vb[1]], V_MAX))
        tour.append(views[v][b])
        cur = views[v][b]
        todo.remove(v)
    path = [home, *tour, home]
    d = lambda a, b: travel_time(a, b, V_MAX)  # noqa: E731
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


def test_travel_time_of_known_moves():
    q = np.zeros(6)
    base = q.copy()
    base[0] = np.radians(120)
    assert travel_time(q, base, V_MAX) == pytest.approx(1.0)
    wrist = q.copy()
    wrist[5] = -np.radians(90)
    assert travel_time(q, wrist, V_MAX) == pytest.approx(0.5)
    both = base + wrist
    assert travel_time(q, both, V_MAX) == pytest.approx(1.0)  # synchronous: the slowest joint sets the time
    assert travel_time(both, q, V_MAX) == travel_time(q, both, V_MAX)


def test_travel_time_matrix_matches_pairwise():
    rng = np.random.default_rng(0)
    Q = rng.uniform(-np.pi, np.pi, (25, 6))
    T = travel_time_matrix(Q, V_MAX)
    assert T.shape == (25, 25)
    np.testing.assert_allclose(np.diag(T), 0.0)
    np.testing.assert_allclose(T, T.T)
    for i, j in [(0, 1), (3, 17), (24, 5)]:
        assert T[i, j] == pytest.approx(travel_time(Q[i], Q[j], V_MAX), rel=1e-15)
    with pytest.raises(ValueError):
        travel_time_matrix(Q, V_MAX[:5])


@pytest.mark.parametrize("seed", range(4))
def test_exact_equals_brute_force(seed):
    home, views = random_views(seed, 5, n_branches=2)
    seq = order_views(home, views, V_MAX)
    assert seq.method == "exact" and seq.optimal
    check_consistent(seq, home, views)
    assert seq.duration == pytest.approx(brute_force(home, views), rel=1e-12)


def test_exact_with_uneven_branch_counts():
    home, views = random_views(9, 4, n_branches=3)
    views[1] = views[1][:1]  # a view with a single branch
    views[2] = views[2][0]  # ... given as a plain (6,) configuration
    seq = order_views(home, views, V_MAX)
    as_2d = [np.atleast_2d(v) for v in views]
    check_consistent(seq, home, as_2d)
    assert seq.duration == pytest.approx(brute_force(home, as_2d), rel=1e-12)


def test_ortools_never_worse_than_nearest_two_opt():
    home, views = random_views(42, 30, n_branches=2)
    seq = order_views(home, views, V_MAX, time_limit=2.0)
    assert seq.method == "ortools" and not seq.optimal
    check_consistent(seq, home, views)
    g = sq._graph(home, views, V_MAX)
    internal = sq._tour_cost(g.T, sq._nearest_two_opt(g))
    assert seq.duration <= internal + 1e-9
    assert seq.duration <= two_opt_reference(home, views) * 1.03


def test_ortools_is_repeatable_when_the_solution_cap_stops_it(monkeypatch):
    monkeypatch.setattr(sq, "_SOLUTIONS_PER_S", 25)  # cap far below what even a loaded machine reaches
    home, views = random_views(7, 25, n_branches=2)
    a = order_views(home, views, V_MAX, time_limit=2.0)
    b = order_views(home, views, V_MAX, time_limit=2.0)
    assert a.method == b.method == "ortools"
    np.testing.assert_array_equal(a.order, b.order)
    np.testing.assert_array_equal(a.branches, b.branches)


def test_heuristics_agree_with_exact_on_few_views():
    home, views = random_views(5, 7, n_branches=2)
    exact = order_views(home, views, V_MAX)
    heur = order_views(home, views, V_MAX, exact_max=0, time_limit=1.0)
    check_consistent(heur, home, views)
    assert exact.duration <= heur.duration + 1e-9
    assert heur.duration <= exact.duration * 1.05


def test_fallback_when_ortools_fails(monkeypatch):
    home, views = random_views(3, 12)
    monkeypatch.setattr(sq, "_ortools", lambda *args, **kwargs: None)
    seq = order_views(home, views, V_MAX, exact_max=4)
    assert seq.method == "nearest"
    check_consistent(seq, home, views)
    assert seq.duration <= two_opt_reference(home, views) * 1.03


def test_seeded_multi_start_and_edge_cases():
    home, views = random_views(8, 15)
    a = order_views(home, views, V_MAX, exact_max=0, time_limit=0.5, seed=3)
    check_consistent(a, home, views)
    empty = order_views(home, [], V_MAX)
    assert empty.duration == 0.0 and empty.order.shape == (0,) and empty.joints.shape == (0, 6)
    one = order_views(home, views[:1], V_MAX)
    assert one.duration == pytest.approx(min(2 * travel_time(home, q, V_MAX) for q in views[0]))
    with pytest.raises(ValueError):
        order_views(home, [np.zeros((0, 6))], V_MAX)
    with pytest.raises(ValueError):
        order_views(home, [np.zeros((1, 5))], V_MAX)
