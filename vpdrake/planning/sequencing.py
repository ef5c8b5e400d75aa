"""View sequencing: choose one IK branch per view and an order, home -> views -> home, minimising cycle time.

This is a generalized TSP (one node per (view, branch), visit exactly one node per view) whose arc
cost is the controller's movej time (vpdrake.planning.movej) plus, on arriving at a view, its settle
and capture time, so a tour's cost is the program's cycle time. Arcs whose straight move collides
can be given their planned (via-point) time in `detours`. Few views: exact Held-Karp DP. More:
OR-Tools routing (guided local search) started from nearest-neighbour + 2-opt + branch DP, which is
also the fallback when OR-Tools is unavailable or fails.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from vpdrake.planning.movej import MotionParams, move_time_matrix

_MS = 1000.0  # OR-Tools needs integer arc costs: milliseconds
_EPS = 1e-12  # seconds: improvements below this are float noise
_SOLUTIONS_PER_S = 200  # OR-Tools stops after this many local-search solutions per second of time limit
_DP_MAX_CELLS = 1 << 24  # Held-Karp table (2^views x nodes) size above which the heuristics run instead
# Held-Karp's work (2^views x nodes^2) above which the heuristics run: about a second here; 12 views of 8 branches
# take 0.3 s exactly where OR-Tools' search spent its whole limit (5 s by default) for a tour no shorter.
_DP_MAX_WORK = 1 << 27


TURN_JOINTS = (0, 5)  # base and wrist 3: a full turn of either puts the same flange pose elsewhere in joint space


def turn_variants(branches: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                  joints: tuple[int, ...] = TURN_JOINTS) -> np.ndarray:
    """(k', dof) the configurations (rad) and their copies one full turn (+-2 pi) away on `joints`, within limits.

    Every copy puts the robot in the same physical pose (same collisions, same view), but moving to
    it from another view can be much shorter: the ordering picks among them.
    """
    b = np.atleast_2d(np.asarray(branches, dtype=np.float64))
    out = [b]
    for j in joints:
        grown = []
        for shift in (-2 * np.pi, 2 * np.pi):
            c = np.concatenate(out).copy()
            c[:, j] += shift
            grown.append(c[(c[:, j] >= lower[j]) & (c[:, j] <= upper[j])])
        out = out + grown
    return np.concatenate(out)


@dataclass(frozen=True)
class Sequence:
    """An execution order of views with the IK branch used at each, from home back to home."""

    order: np.ndarray  # (n,) view indices (into the list given) in execution order
    branches: np.ndarray  # (n,) chosen IK branch index per view, aligned with `order`
    joints: np.ndarray  # (n, dof) chosen configurations (rad) in execution order
    duration: float  # home -> views -> home cycle time (s): movej times (detours where given), settle + capture
    optimal: bool  # proven optimal (exact DP)
    method: str  # "exact" | "ortools" | "nearest"


@dataclass(frozen=True)
class _Graph:
    """Node 0 is home; nodes 1..N are the (view, branch) pairs with their pairwise travel times."""

    T: np.ndarray  # (N+1, N+1) arc costs (s): movej time, plus settle + capture when arriving at a view
    view_of: np.ndarray  # (N+1,) view of each node (-1 for home)
    branch_of: np.ndarray  # (N+1,) branch of each node (-1 for home)
    nodes_of: list[np.ndarray]  # per view, its node indices
    Q: np.ndarray  # (N+1, dof) configurations


# (view_a, branch_a, view_b, branch_b) -> time (s) of the planned move between them; home is view -1, branch -1
Detours = Mapping[tuple[int, int, int, int], float]


def _graph(q_home: np.ndarray, branches: list[np.ndarray], params: MotionParams, detours: Detours | None) -> _Graph:
    """The GTSP graph of home plus every (view, branch) configuration."""
    q_home = np.asarray(q_home, dtype=np.float64).reshape(-1)
    dof = len(q_home)
    blocks, view_of, branch_of, nodes_of = [q_home[None, :]], [-1], [-1], []
    start = 1
    for i, b in enumerate(branches):
        b = np.asarray(b, dtype=np.float64)
        if b.ndim == 1:
            b = b[None, :]
        if b.ndim != 2 or b.shape[1] != dof or len(b) == 0:
            raise ValueError(f"branches[{i}] must be a (k >= 1, {dof}) array of joint configurations, "
                             f"got shape {b.shape}")
        blocks.append(b)
        view_of += [i] * len(b)
        branch_of += list(range(len(b)))
        nodes_of.append(np.arange(start, start + len(b)))
        start += len(b)
    Q = np.concatenate(blocks)
    if not np.all(np.isfinite(Q)):
        raise ValueError("joint configurations must be finite")
    view_of, branch_of = np.asarray(view_of), np.asarray(branch_of)
    T = move_time_matrix(Q, params)
    if detours:
        node = {(int(v), int(b)): k for k, (v, b) in enumerate(zip(view_of, branch_of))}
        for (va, ba, vb, bb), t in detours.items():
            i, j = node.get((va, ba)), node.get((vb, bb))
            if i is None or j is None:
                raise ValueError(f"detour ({va}, {ba}, {vb}, {bb}) names a (view, branch) that is not given")
            # The same via chain runs backwards in the same time; a detour is never faster than the straight move.
            T[i, j] = T[j, i] = max(T[i, j], float(t))
    # Arriving at a view costs its settle and capture too (the same for every branch and order).
    T[:, 1:] += params.settle_s + params.capture_s
    np.fill_diagonal(T, 0.0)
    return _Graph(T=T, view_of=view_of, branch_of=branch_of, nodes_of=nodes_of, Q=Q)


def _tour_cost(T: np.ndarray, nodes: np.ndarray) -> float:
    """Cost (s) of home -> nodes -> home."""
    path = np.concatenate([[0], nodes, [0]]).astype(np.int64)
    return float(T[path[:-1], path[1:]].sum())


def _held_karp(g: _Graph) -> np.ndarray:
    """Optimal node sequence by DP over (set of visited views, last node): O(2^n N^2)."""
    n = len(g.nodes_of)
    N = len(g.view_of) - 1
    T = g.T[1:, 1:]
    bit = 1 << g.view_of[1:]
    full = (1 << n) - 1
    dp = np.full((full + 1, N), np.inf)
    parent = np.full((full + 1, N), -1, dtype=np.int64)
    dp[bit, np.arange(N)] = g.T[0, 1:]
    for mask in range(1, full):
        row = dp[mask]
        last = np.flatnonzero(np.isfinite(row))
        nxt = np.flatnonzero((mask & bit) == 0)
        if len(last) == 0 or len(nxt) == 0:
            continue
        cand = row[last][:, None] + T[np.ix_(last, nxt)]
        arg = np.argmin(cand, axis=0)
        best = cand[arg, np.arange(len(nxt))]
        new_mask = mask | bit[nxt]
        better = best < dp[new_mask, nxt]
        dp[new_mask[better], nxt[better]] = best[better]
        parent[new_mask[better], nxt[better]] = last[arg[better]]
    node = int(np.argmin(dp[full] + g.T[1:, 0]))
    seq, mask = [], full
    while node >= 0:
        seq.append(node)
        prev = int(parent[mask, node])
        mask ^= int(bit[node])
        node = prev
    return np.asarray(seq[::-1], dtype=np.int64) + 1


def _nearest_neighbour(g: _Graph, first: int | None = None) -> np.ndarray:
    """Greedy tour: from home (via view `first`'s nearest branch, if given), always to the nearest open view."""
    n = len(g.nodes_of)
    open_node = np.ones(len(g.view_of), dtype=bool)
    open_node[0] = False
    seq, cur = [], 0
    for step in range(n):
        d = np.where(open_node, g.T[cur], np.inf)
        if step == 0 and first is not None:
            d = np.where(g.view_of == first, d, np.inf)
        cur = int(np.argmin(d))
        seq.append(cur)
        open_node[g.nodes_of[g.view_of[cur]]] = False
    return np.asarray(seq, dtype=np.int64)


def _two_opt(T: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Best-improvement 2-opt on home -> nodes -> home until no reversal helps.

    The reversal delta assumes symmetric arcs: moves and detours are, and the dwell added on arriving
    at a view is the same for every view, so it cancels.
    """
    path = np.concatenate([[0], nodes, [0]]).astype(np.int64)
    n = len(nodes)
    if n < 2:
        return nodes.copy()
    iu, ju = np.triu_indices(n, k=1)  # reverse path[i..j], 1 <= i < j <= n
    iu, ju = iu + 1, ju + 1
    while True:
        a, b, c, d = path[iu - 1], path[iu], path[ju], path[ju + 1]
        delta = T[a, c] + T[b, d] - T[a, b] - T[c, d]
        best = int(np.argmin(delta))
        if delta[best] >= -_EPS:
            return path[1:-1]
        i, j = iu[best], ju[best]
        path[i:j + 1] = path[i:j + 1][::-1]


def _best_branches(g: _Graph, views: np.ndarray) -> np.ndarray:
    """Optimal branch per view for a fixed view order (layered shortest path), as node indices."""
    cost = g.T[0, g.nodes_of[views[0]]]
    back = []
    for prev_v, v in zip(views[:-1], views[1:]):
        cand = cost[:, None] + g.T[np.ix_(g.nodes_of[prev_v], g.nodes_of[v])]
        arg = np.argmin(cand, axis=0)
        back.append(arg)
        cost = cand[arg, np.arange(cand.shape[1])]
    k = int(np.argmin(cost + g.T[g.nodes_of[views[-1]], 0]))
    picks = [k]
    for arg in reversed(back):
        k = int(arg[k])
        picks.append(k)
    picks.reverse()
    return np.asarray([g.nodes_of[v][p] for v, p in zip(views, picks)], dtype=np.int64)


def _nearest_two_opt(g: _Graph, first: int | None = None) -> np.ndarray:
    """Nearest neighbour, then alternate 2-opt (fixed branches) and branch DP (fixed order) to a fixpoint."""
    nodes = _nearest_neighbour(g, first)
    cost = _tour_cost(g.T, nodes)
    while True:
        nodes = _two_opt(g.T, nodes)
        nodes = _best_branches(g, g.view_of[nodes])
        new_cost = _tour_cost(g.T, nodes)
        if new_cost >= cost - _EPS:
            return nodes
        cost = new_cost


def _ortools(g: _Graph, initial: np.ndarray, time_limit: float) -> np.ndarray | None:
    """OR-Tools routing with one mandatory disjunction per view, from `initial`; None if it fails."""
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError:
        return None
    n_nodes = len(g.view_of)
    manager = pywrapcp.RoutingIndexManager(n_nodes, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    cost = np.rint(g.T * _MS).astype(np.int64)
    transit = routing.RegisterTransitMatrix(cost.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    for nodes in g.nodes_of:
        # no penalty: exactly one configuration of every view must be on the route
        routing.AddDisjunction([manager.NodeToIndex(int(v)) for v in nodes])
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(1, int(time_limit * 1000)))
    # guided local search never stops by itself; a solution cap makes runs repeatable whenever it is
    # reached before the time limit (OR-Tools routing has no random seed: its search is deterministic)
    params.solution_limit = max(100, int(_SOLUTIONS_PER_S * time_limit))
    params.log_search = False
    start = routing.ReadAssignmentFromRoutes([[manager.NodeToIndex(int(v)) for v in initial]], True)
    if start is not None:
        solution = routing.SolveFromAssignmentWithParameters(start, params)
    else:
        solution = routing.SolveWithParameters(params)
    if solution is None:
        return None
    route, index = [], routing.Start(0)
    while True:
        index = solution.Value(routing.NextVar(index))
        if routing.IsEnd(index):
            break
        route.append(manager.IndexToNode(index))
    route = np.asarray(route, dtype=np.int64)
    if sorted(g.view_of[route].tolist()) != list(range(len(g.nodes_of))):
        return None  # not one configuration per view: do not trust it
    return route


def _sequence(g: _Graph, nodes: np.ndarray, optimal: bool, method: str) -> Sequence:
    """Assemble a Sequence from a node tour."""
    nodes = np.asarray(nodes, dtype=np.int64)
    return Sequence(order=g.view_of[nodes].astype(np.int64), branches=g.branch_of[nodes].astype(np.int64),
                    joints=g.Q[nodes].copy(), duration=_tour_cost(g.T, nodes), optimal=optimal, method=method)


def order_views(q_home: np.ndarray, branches: list[np.ndarray], params: MotionParams, *, exact_max: int = 12,
                time_limit: float = 5.0, seed: int = 0, detours: Detours | None = None) -> Sequence:
    """Order views and pick an IK branch for each, home -> views -> home, minimising cycle time (s).

    branches[i] is a (k_i, dof) array of alternative configurations (rad) for view i. Up to
    `exact_max` views (and a DP table of at most 2^24 cells, 2^27 steps): exact Held-Karp DP. More: OR-Tools guided local search for up to `time_limit` s
    from nearest-neighbour + 2-opt, never returning worse than that start. seed 0 starts the
    nearest-neighbour tour at the view nearest home; other seeds at a view drawn with the seed (for
    multi-start); OR-Tools's own search is deterministic.
    """
    g = _graph(q_home, branches, params, detours)
    n = len(g.nodes_of)
    if n == 0:
        return _sequence(g, np.zeros(0, dtype=np.int64), optimal=True, method="exact")
    nodes = len(g.view_of) - 1
    if n <= exact_max and (1 << n) * nodes <= _DP_MAX_CELLS and (1 << n) * nodes * nodes <= _DP_MAX_WORK:
        return _sequence(g, _held_karp(g), optimal=True, method="exact")
    first = None if seed == 0 else int(np.random.default_rng(seed).integers(n))
    base = _nearest_two_opt(g, first)
    route = _ortools(g, base, time_limit)
    if route is None or _tour_cost(g.T, route) > _tour_cost(g.T, base):
        return _sequence(g, base, optimal=False, method="nearest")
    return _sequence(g, route, optimal=False, method="ortools")
