"""Collision-free joint paths between consecutive configurations: OMPL RRT-Connect on Drake's collision checker.

A straight joint move that is free (Drake's SceneGraphCollisionChecker, the cell's margin) is kept.
Otherwise OMPL's RRT-Connect plans in the arm's joint box with that checker as the state validity
and motion checker; OMPL's simplifier and then a shortcut that minimises the movej time of the via
chain (every via is a stop, so fewer and nearer vias are faster) shorten the path. Of a few seeded
runs the fastest shortcut chain is refined and kept. Timing always comes from vpdrake.planning.movej.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, replace

import numpy as np

from vpdrake.planning.movej import MotionParams, Timeline, move_time, program_timeline
from vpdrake.planning.sequencing import Sequence, order_views, turn_variants
from vpdrake.planning.time_budget import TimeBudget
from vpdrake.util.errors import VpdrakeError

CLEARANCE_STEP_RAD = 0.05
BLEND_STEP_S = 0.004      # s between samples of a blend's rounded corner (<= 0.01 rad at the cell's speed)
RESTARTS = 4              # seeded RRT-Connect runs per colliding move; the fastest after shortcutting is refined
SEGMENT_TIME_LIMIT = 5.0  # s of OMPL search per run before the move counts as failed
_REFINE_ROUNDS = 60       # local-search trials per via


@dataclass(frozen=True)
class Waypoint:
    kind: str                 # "home" | "via" | "view"
    q: np.ndarray             # (dof,) rad
    view_index: int | None = None
    blend_m: float = 0.0      # m, movej's r at a via-point (0: stop there); never at a view or home


@dataclass(frozen=True)
class JointPath:
    """Home -> (via...) -> view -> ... -> home, its controller timeline and clearance."""

    waypoints: list[Waypoint]
    timeline: Timeline
    min_clearance: float      # m, over the densely sampled path
    collision_free: bool
    planning_s: float         # s spent connecting the moves

    @property
    def times(self) -> np.ndarray:
        """Arrival time (s) at each waypoint."""
        return self.timeline.arrival_times

    @property
    def duration(self) -> float:
        """Program cycle time (s): moves, settles and captures."""
        return self.timeline.total_s


def _chain_time(qs: list[np.ndarray], params: MotionParams) -> float:
    """movej time (s) through the configurations qs, stopping at each."""
    return sum(move_time(a, b, params) for a, b in zip(qs[:-1], qs[1:]))


def _shortcut(checker, qs: list[np.ndarray]) -> list[np.ndarray]:
    """Drop vias: from each kept point jump to the farthest later point reachable by a free straight move."""
    out, i = [qs[0]], 0
    while i < len(qs) - 1:
        j = len(qs) - 1
        while j > i + 1 and not checker.edge_free(qs[i], qs[j]):
            j -= 1
        out.append(qs[j])
        i = j
    return out


def _refine(checker, qs: list[np.ndarray], params: MotionParams, rng: np.random.Generator) -> list[np.ndarray]:
    """Move each via to lower the chain's movej time while it and its two moves stay free.

    A (1+1) evolution strategy per via: a Gaussian step or a pull towards its neighbours' midpoint,
    kept when faster and free; the step grows on success and shrinks on failure (0.3 to 0.01 rad).
    """
    qs = [q.copy() for q in qs]
    lo, hi = checker.robot.lower, checker.robot.upper
    for k in range(1, len(qs) - 1):
        best = _chain_time(qs[k - 1:k + 2], params)
        step = 0.3
        for i in range(_REFINE_ROUNDS):
            if i % 3 == 0:
                trial = qs[k] + rng.uniform(0.1, 0.6) * (0.5 * (qs[k - 1] + qs[k + 1]) - qs[k])
            else:
                trial = qs[k] + rng.normal(0.0, step, len(qs[k]))
            trial = np.clip(trial, lo, hi)
            t = _chain_time([qs[k - 1], trial, qs[k + 1]], params)
            if t < best - 1e-9 and checker.is_free(trial) and checker.edge_free(qs[k - 1], trial) \
                    and checker.edge_free(trial, qs[k + 1]):
                qs[k], best, step = trial, t, min(0.3, step * 1.5)
            else:
                step = max(0.01, step * 0.85)
    return qs


def _rrt_connect(checker, qa: np.ndarray, qb: np.ndarray, seed: int, time_limit: float) -> list[np.ndarray] | None:
    """One seeded OMPL RRT-Connect run plus OMPL's simplifier; the configurations from qa to qb, or None."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)  # OMPL warns on every reseed; the result is checked here instead
    # OMPL seeds every planner's and sampler's generator from one global sequence: reseeding it
    # before each run makes a run depend on its own seed only, not on what ran before in the process.
    ou.RNG.setSeed(int(seed) + 1)
    dof = checker.robot.dof
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for i, (lo, hi) in enumerate(zip(checker.robot.q_lower, checker.robot.q_upper)):
        bounds.setLow(i, lo)
        bounds.setHigh(i, hi)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    as_q = lambda s: np.array([s[i] for i in range(dof)])  # noqa: E731
    setup.setStateValidityChecker(lambda s: checker.is_free(as_q(s)))
    si = setup.getSpaceInformation()
    validator = _edge_validator_class()(si, checker, as_q)  # kept referenced until the search ends
    si.setMotionValidator(validator)
    start, goal = space.allocState(), space.allocState()
    for i in range(dof):
        start[i], goal[i] = float(qa[i]), float(qb[i])
    setup.setStartAndGoalStates(start, goal)
    setup.setPlanner(og.RRTConnect(si))
    setup.solve(ob.timedPlannerTerminationCondition(time_limit))
    if not setup.haveExactSolutionPath():
        return None
    path = setup.getSolutionPath()
    og.PathSimplifier(si).reduceVertices(path, 100, 20)
    return [as_q(s) for s in path.getStates()]


@functools.cache
def _edge_validator_class():
    """ompl.base.MotionValidator subclass checking straight moves with Drake (built on first use: OMPL loads late)."""
    from ompl import base as ob

    class EdgeValidator(ob.MotionValidator):
        def __init__(self, si, checker, as_q) -> None:
            super().__init__(si)
            self._checker, self._as_q = checker, as_q

        def checkMotion(self, s1, s2) -> bool:  # noqa: N802 (OMPL's name)
            return self._checker.edge_free(self._as_q(s1), self._as_q(s2))

    return EdgeValidator


def connect(checker, qa: np.ndarray, qb: np.ndarray, params: MotionParams, *, seed: int = 0,
            restarts: int = RESTARTS, time_limit: float = SEGMENT_TIME_LIMIT) -> list[np.ndarray] | None:
    """Via-points making qa -> qb collision free ([] if the straight move is free), or None if none was found."""
    qa, qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
    if checker.edge_free(qa, qb):
        return []
    if not (checker.is_free(qa) and checker.is_free(qb)):
        return None  # no path starts or ends in collision: searching would only spend the connect budget
    if tuple(qb) < tuple(qa):  # plan every move in one direction, so b -> a is a -> b reversed
        back = connect(checker, qb, qa, params, seed=seed, restarts=restarts, time_limit=time_limit)
        return None if back is None else back[::-1]
    # The runs are cheap next to the refinement, and refining the fastest shortcut chain alone ends
    # nearly as fast as the best of all refinements (docs/planning.md): refine it, the next only where
    # the refined one misses the margin.
    shortcuts = []
    for r in range(restarts):
        qs = _rrt_connect(checker, qa, qb, seed * 1000 + r, time_limit)
        if qs is not None:
            short = _shortcut(checker, qs)
            shortcuts.append((_chain_time(short, params), r, short))
    best, best_key = None, (True, np.inf)
    for _, r, short in sorted(shortcuts, key=lambda c: c[:2]):
        for chain in (_refine(checker, short, params, np.random.default_rng(seed * 1000 + r)), short):
            # Between the edge checker's samples the distance can dip below the margin: prefer chains
            # whose sampled clearance (the figure plan.json reports) keeps it, then the fastest.
            key = (path_clearance(checker, chain) < checker.margin, _chain_time(chain, params))
            if key < best_key:
                best, best_key = chain[1:-1], key
            if not key[0]:
                break
        if not best_key[0]:
            break
    return best


def contacts(checker, q: np.ndarray) -> list[tuple[str, str, float]]:
    """(geometry, geometry, signed distance m) of each pair the checker counts as a collision at q (nearer than
    its margin and not filtered by it), nearest first: Drake's SceneGraph query on the checker's own cell."""
    diagram = checker.robot_diagram
    plant, scene_graph = diagram.plant(), diagram.scene_graph()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), np.asarray(q, dtype=float))
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    out = []
    for p in query.ComputeSignedDistancePairwiseClosestPoints(checker.margin):
        a, b = (plant.GetBodyFromFrameId(inspector.GetFrameId(g)) for g in (p.id_A, p.id_B))
        if p.distance < checker.margin and not checker.checker.IsCollisionFilteredBetween(a, b):
            name_a, name_b = (inspector.GetName(g).split("::")[-1].removesuffix("_collision") for g in (p.id_A, p.id_B))
            out.append((name_a, name_b, float(p.distance)))
    return sorted(out, key=lambda c: c[2])


def check_home_free(checker, q_home: np.ndarray) -> None:
    """VpdrakeError naming the nearest contact where the arm's home collides in the cell (with the sensor mounted).

    Every program starts and ends at home, so no plan exists then; without this check the ordering would spend
    its whole connect budget on moves that cannot start (a small arm's flange-down home can put the sensor into
    the table).
    """
    if checker.is_free(q_home):
        return
    found = contacts(checker, q_home)
    what = (f"{found[0][0]} and {found[0][1]} " + (f"overlap by {-1000 * found[0][2]:.1f} mm" if found[0][2] < 0
            else f"are {1000 * found[0][2]:.1f} mm apart (cell margin {1000 * checker.margin:.0f} mm)")
            if found else "it collides")
    robot = checker.robot
    raise VpdrakeError(f"the arm's home {np.round(np.degrees(q_home), 1).tolist()} deg collides in this cell ({what}); "
                       f"every program starts and ends there: give {robot.label} a home clear of the table, the part "
                       "and itself with the sensor mounted (home_deg in its robot.yaml, or in the cell file's "
                       "robot: {urdf: ..., home_deg: [...]})")


def path_clearance(checker, qs: list[np.ndarray], step: float = CLEARANCE_STEP_RAD) -> float:
    """Smallest clearance (m) along straight joint moves through qs, sampled every `step` rad."""
    best = np.inf
    for qa, qb in zip(qs[:-1], qs[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(qb - qa)) / step)))
        for t in np.linspace(0.0, 1.0, n + 1):
            best = min(best, checker.clearance(qa + t * (qb - qa)))
    return float(best)


def _cached_connect(cache: dict, checker, qa: np.ndarray, qb: np.ndarray, params: MotionParams,
                    seed: int, deadline: float | None = None) -> list[np.ndarray] | None:
    """connect(), remembered per pair of configurations; a move planned the other way is reused reversed.

    Past `deadline` (time.perf_counter()) a colliding move not planned yet is not searched: no path (remembered,
    so the path of the final order does not search it either)."""
    key, back = (qa.tobytes(), qb.tobytes()), (qb.tobytes(), qa.tobytes())
    if key not in cache:
        if back in cache:
            return None if cache[back] is None else cache[back][::-1]
        if deadline is not None and time.perf_counter() > deadline and not checker.edge_free(qa, qb):
            cache[key] = None
            return None
        cache[key] = connect(checker, qa, qb, params, seed=seed)
    return cache[key]


def plan_joint_path(checker, q_home: np.ndarray, view_joints: np.ndarray, params: MotionParams, *, seed: int = 0,
                    vias: dict | None = None) -> JointPath:
    """Connect home, the views in order, and home again; planned via-points where a straight move collides.

    `vias` (optional) caches connect() results keyed by the two configurations' bytes.
    """
    t0 = time.perf_counter()
    stops = [Waypoint("home", np.asarray(q_home, float))] + \
            [Waypoint("view", np.asarray(q, float), i) for i, q in enumerate(view_joints)] + \
            [Waypoint("home", np.asarray(q_home, float))]
    cache = {} if vias is None else vias
    waypoints = [stops[0]]
    ok = True
    for a, b in zip(stops[:-1], stops[1:]):
        found = _cached_connect(cache, checker, a.q, b.q, params, seed)
        if found is None:
            ok = False
        else:
            waypoints += [Waypoint("via", q) for q in found]
        waypoints.append(b)
    qs = [w.q for w in waypoints]
    waypoints, timeline, blend_clearance = _blend_vias(checker, waypoints, params)
    return JointPath(waypoints, timeline, min(path_clearance(checker, qs), blend_clearance), ok,
                     time.perf_counter() - t0)


def _blend_vias(checker, waypoints: list[Waypoint], params: MotionParams) -> tuple[list[Waypoint], Timeline, float]:
    """Give each via the cell's blend radius where its rounded corner keeps the margin; r = 0 elsewhere.

    Returns the waypoints, their timeline and the smallest clearance (m) sampled on the kept corners.
    A rounded corner leaves the straight moves the edge checker passed, so it is sampled every
    BLEND_STEP_S along the blended timeline and checked with the checker's distance query. A via
    movej.blend_overlap grants no overlap (a joint would exceed the acceleration) also gets r = 0,
    so the program never asks the controller for a blend the model does not time.
    """
    if params.blend_m <= 0 or not any(w.kind == "via" for w in waypoints):
        return waypoints, program_timeline(waypoints, params), np.inf
    wps = [Waypoint(w.kind, w.q, w.view_index, params.blend_m if w.kind == "via" else 0.0) for w in waypoints]
    timeline = program_timeline(wps, params)
    worst = np.inf
    for i, w in enumerate(wps):
        if w.kind == "via" and timeline.blends[i] <= 0:
            wps[i] = Waypoint(w.kind, w.q, w.view_index, 0.0)
    for i in np.flatnonzero(timeline.blends > 0):
        mid, tau = timeline.arrival_times[i], timeline.blends[i]
        t = np.linspace(mid - 0.5 * tau, mid + 0.5 * tau, max(2, int(np.ceil(tau / BLEND_STEP_S)) + 1))
        c = min(checker.clearance(q) for q in timeline.position(t))
        if c < checker.margin:
            wps[i] = Waypoint(wps[i].kind, wps[i].q, wps[i].view_index, 0.0)
        else:
            worst = min(worst, c)
    # A corner's shape depends on its via and two neighbours only, so dropping one leaves the others as checked.
    return wps, program_timeline(wps, params), worst


_NO_PATH_S = 1e4  # s: the cost of a move no path was found for, so the ordering avoids it
# The re-orderings after the first share this many times its time limit, each taking half of what is
# left (at least _MIN_REORDER_S): rounds at the full limit each would make the ordering outlast the plan.
_REORDER_BUDGET = 1.0
_MIN_REORDER_S = 0.2


def _known_detours(cache: dict, q_home: np.ndarray, branches: list[np.ndarray],
                   params: MotionParams) -> dict[tuple[int, int, int, int], float]:
    """The planned times of the moves in `cache` between these nodes ((view, branch), home (-1, -1)) that
    collide straight: their via chain's, or _NO_PATH_S where none was found."""
    node = {np.asarray(q_home, dtype=float).tobytes(): (-1, -1)}
    for v, qs in enumerate(branches):
        for b, q in enumerate(qs):
            node.setdefault(q.tobytes(), (v, b))
    detours = {}
    for (ka, kb), found in cache.items():
        a, b = node.get(ka), node.get(kb)
        if a is None or b is None or (found is not None and len(found) == 0):  # not these, or free straight
            continue
        qa, qb = np.frombuffer(ka), np.frombuffer(kb)
        detours[(*a, *b)] = _NO_PATH_S if found is None else _chain_time([qa, *found, qb], params)
    return detours


def order_and_connect(checker, q_home: np.ndarray, branches: list[np.ndarray], params: MotionParams, *,
                      budget: TimeBudget = TimeBudget(), seed: int = 0, max_rounds: int = 12,
                      vias: dict | None = None) -> tuple[Sequence, JointPath]:
    """Order the views (branch per view) for the least cycle time, with every colliding move at its planned time.

    Each branch also enters with its copies a full base or wrist-3 turn away (the same pose). `vias`: the
    moves planned so far, keyed by their two configurations (plan_joint_path's cache; filled here): an
    ordering of the same views again, some with fewer branches, prices the moves it knows from the start.

    Straight movej times are lower bounds of any via chain's (movej time is subadditive), so ordering
    on them, planning the tour's colliding moves, pricing those at their via chain's time and
    re-ordering until the tour has no unpriced colliding move ends at the best tour for these paths
    (exactly so when the ordering is exact). `budget`: the ordering's seconds and, since a part the arm barely
    reaches makes move after move a failed RRT search, the motion planning's: past it the moves left
    unplanned count as without path, so such a plan fails in bounded time.
    """
    q_home = np.asarray(q_home, dtype=float)
    check_home_free(checker, q_home)
    lo, hi = checker.robot.lower, checker.robot.upper
    branches = [turn_variants(b, lo, hi) for b in branches]
    cache: dict = {} if vias is None else vias
    detours = _known_detours(cache, q_home, branches, params)
    deadline = time.perf_counter() + budget.connect_s
    time_limit = budget.ordering_s
    left = _REORDER_BUDGET * time_limit
    best: tuple[float, Sequence] | None = None  # the tour of least movej time with every move planned
    for r in range(max_rounds):
        limit = time_limit if r == 0 else max(_MIN_REORDER_S, left / 2)
        left -= 0.0 if r == 0 else limit
        seq = order_views(q_home, branches, params, time_limit=limit, seed=seed, detours=detours)
        nodes = [(-1, -1)] + [(int(v), int(b)) for v, b in zip(seq.order, seq.branches)] + [(-1, -1)]
        qs = [q_home, *seq.joints, q_home]
        priced, seen, total = True, 0.0, 0.0  # movej time of the tour as the graph priced it, and as planned
        for a, b, qa, qb in zip(nodes[:-1], nodes[1:], qs[:-1], qs[1:]):
            known = detours.get((*a, *b), detours.get((*b, *a)))
            if known is not None:  # priced before this round: the graph knew its time
                seen, total = seen + known, total + known
                continue
            straight = move_time(qa, qb, params)
            found = _cached_connect(cache, checker, qa, qb, params, seed, deadline)
            if found:
                detours[(*a, *b)] = _chain_time([qa, *found, qb], params)
                priced = False
            elif found is None:
                detours[(*a, *b)] = _NO_PATH_S
                priced = False
            seen, total = seen + straight, total + detours.get((*a, *b), straight)
        # A later round searches a shorter time on a graph with more moves priced: its tour can come out
        # slower than an earlier one (docs/planning.md), so the fastest is kept, its duration with its
        # moves as planned (ties: the later round's).
        if best is None or total <= best[0]:
            best = (total, replace(seq, duration=seq.duration - seen + total))
        if priced:
            break
    seq = best[1]
    return seq, plan_joint_path(checker, q_home, seq.joints, params, seed=seed, vias=cache)
