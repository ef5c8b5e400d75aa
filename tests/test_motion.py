"""The motion model against hand-computed movej profiles, the timeline against sums, the path planner
against an independent dense signed-distance check, and order-and-connect against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vpdrake.cell.config import CellConfig, MotionConfig, cell_config_from_dict
from vpdrake.planning.movej import (
    MotionParams,
    movej_position,
    movej_time,
    movej_time_matrix,
    program_timeline,
)

PARAMS = MotionParams(speed=1.0, accel=1.0, settle_s=0.3, capture_s=0.1)


# ---- movej: closed-form cases worked by hand ----------------------------------------------------------

def test_trapezoid_by_hand():
    # Lead joint travels 2 rad at v = 1 rad/s, a = 1 rad/s^2: 1 s up to speed (0.5 rad), 1 s cruising
    # (1 rad), 1 s down (0.5 rad): 3 s in all. Joint 4 travels half as far on the same profile.
    q0, q1 = np.zeros(6), np.array([2.0, 0, 0, 0, -1.0, 0])
    assert movej_time(q0, q1, 1.0, 1.0) == pytest.approx(3.0)
    q = movej_position(q0, q1, 1.0, 1.0, np.array([0.0, 0.5, 1.0, 1.5, 2.5, 3.0, 4.0]))
    np.testing.assert_allclose(q[:, 0], [0.0, 0.125, 0.5, 1.0, 1.875, 2.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(q[:, 4], -q[:, 0] / 2, atol=1e-12)
    np.testing.assert_allclose(q[:, [1, 2, 3, 5]], 0.0)
    # v = 2, a = 4 (the default cell): 0.5 s ramps of 0.5 rad each, 3 rad => 1 s + 2 rad / 2 rad/s = 2 s.
    assert movej_time(q0, np.array([0, 0, 3.0, 0, 0, 0]), 2.0, 4.0) == pytest.approx(2.0)


def test_triangle_by_hand():
    # 0.5 rad < v^2/a = 1 rad: never reaches v; accelerates for sqrt(0.5) s to 0.25 rad, then brakes.
    q0, q1 = np.zeros(6), np.array([0, 0, 0, 0, 0, 0.5])
    T = np.sqrt(2.0)
    assert movej_time(q0, q1, 1.0, 1.0) == pytest.approx(T)
    q = movej_position(q0, q1, 1.0, 1.0, np.array([T / 4, T / 2, 3 * T / 4, T]))
    np.testing.assert_allclose(q[:, 5], [0.5 * (T / 4) ** 2, 0.25, 0.5 - 0.5 * (T / 4) ** 2, 0.5], atol=1e-12)
    # Exactly at the knee D = v^2 / a both formulas give 2 v / a.
    assert movej_time(q0, np.array([1.0, 0, 0, 0, 0, 0]), 1.0, 1.0) == pytest.approx(2.0)
    assert movej_time(q0, q0, 1.0, 1.0) == 0.0


def test_movej_profile_respects_speed_and_acceleration():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q0, q1 = rng.uniform(-3, 3, 6), rng.uniform(-3, 3, 6)
        v, a = rng.uniform(0.5, 3.0), rng.uniform(1.0, 8.0)
        T = movej_time(q0, q1, v, a)
        dt = 1e-4
        t = np.arange(0.0, T + dt, dt)
        q = movej_position(q0, q1, v, a, t)
        np.testing.assert_allclose(q[0], q0)
        np.testing.assert_allclose(q[-1], q1, atol=1e-9)
        vel = np.diff(q, axis=0) / dt
        assert np.max(np.abs(vel)) <= v * (1 + 1e-6)
        acc = np.diff(vel, axis=0) / dt
        assert np.max(np.abs(acc)) <= a * (1 + 1e-3)  # a kink inside one step averages the two slopes
        # synchronised: every joint is at the same fraction of its travel at every instant
        frac = (q - q0) / (q1 - q0)
        np.testing.assert_allclose(frac, frac[:, :1].repeat(6, axis=1), atol=1e-9)


def test_time_matrix_matches_pairwise():
    rng = np.random.default_rng(0)
    Q = rng.uniform(-np.pi, np.pi, (25, 6))
    T = movej_time_matrix(Q, 2.0, 4.0)
    np.testing.assert_allclose(np.diag(T), 0.0)
    np.testing.assert_allclose(T, T.T)
    for i, j in [(0, 1), (3, 17), (24, 5)]:
        assert T[i, j] == pytest.approx(movej_time(Q[i], Q[j], 2.0, 4.0), rel=1e-14)
    short = np.zeros((2, 6))
    short[1, 0] = 0.1  # below the knee (1 rad): a triangle, 2 sqrt(0.1 / 4)
    assert movej_time_matrix(short, 2.0, 4.0)[0, 1] == pytest.approx(2 * np.sqrt(0.025))


# ---- the timeline ---------------------------------------------------------------------------------

def _waypoints(rng: np.random.Generator, n_views: int, n_vias: int):
    home = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    kinds = ["view"] * n_views + ["via"] * n_vias
    rng.shuffle(kinds)
    wps, v = [("home", home, None)], 0
    for k in kinds:
        wps.append((k, rng.uniform(-2, 2, 6), v if k == "view" else None))
        v += k == "view"
    return wps + [("home", home, None)]


def test_timeline_cycle_is_the_sum_of_its_parts():
    rng = np.random.default_rng(7)
    wps = _waypoints(rng, 5, 3)
    tl = program_timeline(wps, PARAMS)
    # by hand: every move's trapezoid / triangle time, settle and capture at each of the 5 views
    moves = []
    for (_, a, _), (_, b, _) in zip(wps[:-1], wps[1:]):
        D = np.max(np.abs(b - a))
        moves.append(D / 1.0 + 1.0 / 1.0 if D >= 1.0 else 2 * np.sqrt(D / 1.0))
    c = tl.cycle
    assert c["motion_s"] == pytest.approx(sum(moves))
    assert c["settle_s"] == pytest.approx(5 * 0.3) and c["capture_s"] == pytest.approx(5 * 0.1)
    assert c["total_s"] == pytest.approx(sum(moves) + 5 * 0.4)
    # captures start after the moves up to their view, the earlier views' dwell and their own settle
    expected, t, seen = [], 0.0, 0
    for i in range(1, len(wps)):
        t += moves[i - 1]
        if wps[i][0] == "view":
            expected.append(t + 0.3)
            t += 0.4
            seen += 1
    np.testing.assert_allclose(tl.capture_times, expected)
    # the sampled motion passes every waypoint at its arrival time and stands still while capturing
    np.testing.assert_allclose(tl.position(tl.arrival_times), np.array([w[1] for w in wps]), atol=1e-12)
    t_s, q_s = tl.sample(0.01)
    assert t_s[0] == 0.0 and t_s[-1] == pytest.approx(c["total_s"]) and np.all(np.diff(t_s) <= 0.01 + 1e-12)
    np.testing.assert_allclose(q_s[-1], wps[-1][1])
    for tc in tl.capture_times:
        np.testing.assert_allclose(tl.position(np.array([tc, tc + 0.1])), tl.position(np.array([tc - 0.3] * 2)))


def test_motion_config_round_trip_and_errors():
    c = CellConfig(motion=MotionConfig(speed=1.5, accel=3.0, settle_s=0.2, capture_s=0.05))
    assert cell_config_from_dict(c.to_dict()) == c
    assert MotionParams.from_cell(c) == MotionParams(1.5, 3.0, 0.2, 0.05, 0.0)
    from vpdrake.util.errors import VpdrakeError

    with pytest.raises(VpdrakeError, match="motion keys"):
        cell_config_from_dict({"motion": {"sped": 1.0}})
    with pytest.raises(ValueError):
        MotionParams(speed=0.0, accel=1.0, settle_s=0.1, capture_s=0.1)
    # the defaults stay inside the UR10e's slowest joint speed limit (120 deg/s)
    assert MotionConfig().speed <= np.radians(120)


# ---- the path planner, checked with Drake signed distances outside the planner's checker --------------

@pytest.fixture(scope="module")
def bracket_checker():
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.views.reachability import ReachabilityChecker

    return ReachabilityChecker(CellConfig(), load_workpiece(None), load_sensor_spec())


class SignedDistance:
    """Smallest signed distance (m) robot/sensor vs everything, from SceneGraph's query object directly."""

    def __init__(self, checker) -> None:
        diagram = checker.robot_diagram
        self.plant, self.sg = diagram.plant(), diagram.scene_graph()
        self.context = diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.sg_context = self.sg.GetMyContextFromRoot(self.context)
        inspector = self.sg.model_inspector()
        self.body_of = {gid: self.plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
                        for gid in inspector.GetAllGeometryIds()}
        # robot links and the sensor move with q; table and workpiece are welded to the world
        self.moving = {b.index() for b in self.body_of.values() if not self.plant.IsAnchored(b)}
        # The bracket is bolted to the flange (the cell's only deliberate filter between moving bodies).
        self.bolted = {self.plant.GetBodyByName("n35_sensor").index(), self.plant.GetBodyByName("wrist_3_link").index()}

    def __call__(self, q: np.ndarray) -> float:
        self.plant.SetPositions(self.plant_context, q)
        query = self.sg.get_query_output_port().Eval(self.sg_context)
        best = np.inf
        for p in query.ComputeSignedDistancePairwiseClosestPoints(0.05):
            a, b = self.body_of[p.id_A].index(), self.body_of[p.id_B].index()
            if (a not in self.moving and b not in self.moving) or {a, b} == self.bolted:
                continue
            best = min(best, p.distance)
        return best


def _colliding_pair(checker, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Two free configurations whose straight move collides (seeded search near home)."""
    from vpdrake.robot.ur_kinematics import Q_HOME

    rng = np.random.default_rng(seed)
    while True:
        qa, qb = Q_HOME + rng.normal(0, 1.0, 6), Q_HOME + rng.normal(0, 1.0, 6)
        if checker.is_free(qa) and checker.is_free(qb) and not checker.edge_free(qa, qb):
            return qa, qb


@pytest.mark.parametrize("seed", [0, 1])
def test_planned_moves_are_collision_free_densely(bracket_checker, seed):
    from vpdrake.planning.motion import connect

    qa, qb = _colliding_pair(bracket_checker, seed)
    params = MotionParams.from_cell(CellConfig())
    vias = connect(bracket_checker, qa, qb, params, seed=seed)
    assert vias, "the planner found no path for a colliding move between free configurations"
    if seed == 0:  # seeded: the same vias again, and the same move planned the other way round
        again = connect(bracket_checker, qa, qb, params, seed=seed)
        assert len(again) == len(vias) and all(np.array_equal(a, b) for a, b in zip(vias, again))
        back = connect(bracket_checker, qb, qa, params, seed=seed)
        assert len(back) == len(vias) and all(np.array_equal(a, b) for a, b in zip(vias, back[::-1]))
    sd = SignedDistance(bracket_checker)
    assert sd(qa + 0.5 * (qb - qa)) < 10.0  # the query sees the cell (finite distances within 5 cm somewhere)
    chain = [qa, *vias, qb]
    worst = np.inf
    for a, b in zip(chain[:-1], chain[1:]):
        n = int(np.ceil(np.max(np.abs(b - a)) / 0.01))  # <= 0.01 rad between samples on every joint
        for s in np.linspace(0.0, 1.0, n + 1):
            worst = min(worst, sd(a + s * (b - a)))
    assert worst > 0.0, f"the planned path comes within {worst * 1000:.1f} mm (penetration) of the cell"
    # the straight move it replaces does collide in the same independent check
    n = int(np.ceil(np.max(np.abs(qb - qa)) / 0.01))
    assert min(sd(qa + s * (qb - qa)) for s in np.linspace(0, 1, n + 1)) <= CellConfig().collision_margin_m


def test_order_and_connect_matches_brute_force(bracket_checker):
    """Small case: the tour's cycle is the best over all orders and turn copies of the planned moves' times."""
    from vpdrake.planning.motion import _cached_connect, order_and_connect
    from vpdrake.planning.sequencing import turn_variants
    from vpdrake.robot.ur_kinematics import Q_HOME, UR10E

    qa, qb = _colliding_pair(bracket_checker, 0)
    rng = np.random.default_rng(5)
    extra = Q_HOME + rng.normal(0, 0.3, 6)
    while not bracket_checker.is_free(extra):
        extra = Q_HOME + rng.normal(0, 0.3, 6)
    params = MotionParams.from_cell(CellConfig())
    seq, path = order_and_connect(bracket_checker, Q_HOME, [qa[None], qb[None], extra[None]], params)
    assert path.collision_free and seq.optimal
    assert path.timeline.cycle["total_s"] == pytest.approx(seq.duration, rel=1e-12)
    # Brute force, best first by straight-line cycle: no tour's true cycle is below its straight one,
    # so the search can stop at the first straight cycle above the best true cycle found.
    lo, hi = np.asarray(UR10E.q_lower), np.asarray(UR10E.q_upper)
    options = [turn_variants(q[None], lo, hi) for q in (qa, qb, extra)]
    dwell = 3 * (params.settle_s + params.capture_s)
    tours = []
    for perm in itertools.permutations(range(3)):
        for pick in itertools.product(*(range(len(options[v])) for v in perm)):
            qs = [Q_HOME] + [options[v][k] for v, k in zip(perm, pick)] + [Q_HOME]
            tours.append((sum(movej_time(a, b, params.speed, params.accel) for a, b in zip(qs[:-1], qs[1:])), qs))
    tours.sort(key=lambda t: t[0])
    cache: dict = {}
    best = np.inf
    for straight, qs in tours:
        if straight + dwell >= best:
            break
        t = 0.0
        for a, b in zip(qs[:-1], qs[1:]):
            chain = [a, *_cached_connect(cache, bracket_checker, a, b, params, 0), b]
            t += sum(movej_time(x, y, params.speed, params.accel) for x, y in zip(chain[:-1], chain[1:]))
        best = min(best, t + dwell)
    assert seq.duration == pytest.approx(best, rel=1e-9)


def test_turn_variants_are_the_same_pose():
    from vpdrake.planning.sequencing import turn_variants
    from vpdrake.robot.ur_kinematics import UR10E, fk

    lo, hi = np.asarray(UR10E.q_lower), np.asarray(UR10E.q_upper)
    q = np.array([[1.0, -1.2, 1.5, -0.5, -1.6, -2.0], [-0.5, -1.0, 1.0, 0.2, 1.0, 0.0]])
    v = turn_variants(q, lo, hi)
    # each joint value in (-2 pi, 2 pi) \ {0} has exactly one copy a turn away within +-2 pi; 0 has two
    assert len(v) == 4 + 6
    assert np.all(v >= lo) and np.all(v <= hi)
    for x in v:
        src = q[np.argmin(np.abs(np.angle(np.exp(1j * (q - x)))).sum(axis=1))]
        np.testing.assert_allclose(fk(x), fk(src), atol=1e-12)
        np.testing.assert_allclose(x[1:5], src[1:5])  # only base and wrist 3 turn
