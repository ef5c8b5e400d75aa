"""The motion model against hand-computed movej profiles, the timeline against sums, the path planner
against an independent dense signed-distance check, and order-and-connect against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vpdrake.cell.config import CellConfig, MotionConfig, cell_config_from_dict
from vpdrake.controllers import cell_motion
from vpdrake.planning.movej import (
    MotionParams,
    blend_overlap,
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


# ---- blends through via-points: closed-form cases, limits by fine sampling, never at views ----------

CELL = MotionParams(speed=2.0, accel=4.0, settle_s=0.3, capture_s=0.1)
E = np.eye(6)


def test_collinear_blend_is_one_long_move():
    # 2 rad + 2 rad on the base at v = 2, a = 4: each move 1.5 s (0.5 s ramps of 0.5 rad). A radius
    # whose joint arc is a full ramp (rho = 0.5 rad, tau = sqrt(2 rho / a) = 0.5 s) overlaps the first
    # move's braking with the second's speeding up: exactly one 4 rad trapezoid, 2 s + 0.5 s.
    r = 0.5 * CELL.reach_m  # the UR10e's 1.3 m reach turns r into a joint arc
    assert blend_overlap(np.zeros(6), 2 * E[0], 4 * E[0], r, 2.0, 4.0, 1.3) == pytest.approx(0.5)
    tl = program_timeline([("home", np.zeros(6), None), ("via", 2 * E[0], None, r), ("home", 4 * E[0], None)], CELL)
    assert tl.total_s == pytest.approx(2.5) and tl.cycle["motion_s"] == pytest.approx(2.5)
    t = np.linspace(0.0, 2.5, 251)
    np.testing.assert_allclose(tl.position(t), movej_position(np.zeros(6), 4 * E[0], 2.0, 4.0, t), atol=1e-12)
    # a radius beyond a ramp is capped at it: the moves never overlap their cruise
    assert blend_overlap(np.zeros(6), 2 * E[0], 4 * E[0], 5.0, 2.0, 4.0, 1.3) == pytest.approx(0.5)


def test_right_angle_blend_by_hand():
    # Base 0 -> 2 rad, then shoulder 0 -> 2 rad. r = 0.13 m: rho = 0.1 rad, tau = sqrt(0.2 / 4) s.
    tau = np.sqrt(0.05)
    wps = [("home", np.zeros(6), None), ("via", 2 * E[0], None, 0.13), ("home", 2 * E[0] + 2 * E[1], None)]
    tl = program_timeline(wps, CELL)
    assert tl.total_s == pytest.approx(3.0 - tau)
    # In the overlap [1.5 - tau, 1.5] the base brakes (2 - 2 (1.5 - t)^2) while the shoulder starts
    # (2 (t - 1.5 + tau)^2); at the overlap's middle each is 0.5 a (tau / 2)^2 = rho / 4 from the via.
    t = np.linspace(1.5 - tau, 1.5, 11)
    q = tl.position(t)
    np.testing.assert_allclose(q[:, 0], 2 - 2 * (1.5 - t) ** 2, atol=1e-12)
    np.testing.assert_allclose(q[:, 1], 2 * (t - 1.5 + tau) ** 2, atol=1e-12)
    mid = tl.position(tl.arrival_times[1])
    np.testing.assert_allclose(mid[:2], [2 - 0.1 / 4, 0.1 / 4], atol=1e-12)
    # outside the overlap each move is its own straight trapezoid
    t_out = np.array([0.3, 1.0, 1.5 - tau - 1e-9])
    np.testing.assert_allclose(tl.position(t_out), movej_position(np.zeros(6), 2 * E[0], 2.0, 4.0, t_out), atol=1e-9)
    end = np.array([2.0, 3.0 - tau])
    np.testing.assert_allclose(tl.position(end), movej_position(2 * E[0], 2 * E[0] + 2 * E[1], 2.0, 4.0, end - 1.5 + tau),
                               atol=1e-12)


def test_no_blend_where_a_joint_would_exceed_the_acceleration():
    # The base reverses: braking and speeding up the other way add to 2 a, so no overlap is granted.
    assert blend_overlap(np.zeros(6), E[0], np.zeros(6), 0.2, 2.0, 4.0, 1.3) == 0.0
    # a right angle needs exactly a on each joint (allowed); a 120 degree turn in joint space does not
    assert blend_overlap(np.zeros(6), E[0], E[0] + E[1], 0.2, 2.0, 4.0, 1.3) > 0.0
    assert blend_overlap(np.zeros(6), E[0], 0.5 * E[0] + E[1], 0.2, 2.0, 4.0, 1.3) == 0.0
    assert blend_overlap(np.zeros(6), E[0], 2 * E[0], 0.0, 2.0, 4.0, 1.3) == 0.0


def test_no_blend_at_views_or_home():
    q = [np.zeros(6), E[0], 2 * E[0]]
    for kind in ("view", "home"):
        with pytest.raises(ValueError, match="only via-points blend"):
            program_timeline([("home", q[0], None), (kind, q[1], 0, 0.05), ("home", q[2], None)], CELL)
    # the cell's blend_m alone blends nothing: each via carries the radius it was granted
    params = MotionParams(2.0, 4.0, 0.3, 0.1, blend_m=0.3)
    tl = program_timeline([("home", q[0], None), ("view", q[1], 0), ("via", q[2], None), ("home", q[0], None)],
                          params)
    assert tl.total_s == pytest.approx(sum(movej_time(a, b, 2.0, 4.0) for a, b in zip(q[:2] + q[2:], q[1:] + q[:1]))
                                       + 0.4)


def test_blended_timeline_keeps_speed_acceleration_and_views():
    rng = np.random.default_rng(11)
    home = np.zeros(6)
    wps, k = [("home", home, None)], 0
    for n in range(12):
        if n % 3 == 2:
            wps.append(("view", rng.uniform(-2, 2, 6), k))
            k += 1
        else:
            # two vias in a row heading the same way (every joint's sign kept), so the first always blends
            if n % 3 == 0:
                heading = np.sign(rng.normal(size=6))
            step = rng.uniform(0.1, 1.5) * heading * rng.uniform(0.2, 1, 6)
            wps.append(("via", wps[-1][1] + step, None, rng.uniform(0.02, 0.4)))
    wps.append(("home", home, None))
    tl = program_timeline(wps, CELL)
    flat = program_timeline([w[:3] for w in wps], CELL)
    assert np.count_nonzero(tl.blends) >= 3
    # the program is exactly the overlaps shorter
    assert tl.total_s == pytest.approx(flat.total_s - tl.blends.sum(), rel=1e-12)
    dt = 1e-4
    t = np.arange(0.0, tl.total_s + dt, dt)
    q = tl.position(t)
    vel = np.diff(q, axis=0) / dt
    acc = np.diff(vel, axis=0) / dt
    assert np.max(np.abs(vel)) <= CELL.speed * (1 + 1e-6)
    assert np.max(np.abs(acc)) <= CELL.accel * (1 + 1e-3)  # a kink inside one step averages the two slopes
    # the sensor stands still at every view from its arrival through settle and capture; a blended via is missed
    for i, w in enumerate(wps):
        if w[0] == "view":
            ts = tl.arrival_times[i] + np.linspace(0.0, 0.4, 9)
            np.testing.assert_allclose(tl.position(ts), np.repeat(w[1][None], 9, axis=0), atol=1e-12)
        elif tl.blends[i] > 0:
            assert np.max(np.abs(tl.position(tl.arrival_times[i]) - w[1])) > 1e-4
    np.testing.assert_allclose(q[-1], home, atol=1e-12)


def test_motion_config_round_trip_and_errors():
    c = CellConfig(motion=MotionConfig(speed=1.5, accel=3.0, settle_s=0.2, capture_s=0.05))
    assert cell_config_from_dict(c.to_dict()) == c
    assert cell_motion(c) == MotionParams(1.5, 3.0, 0.2, 0.05, 0.0)
    from vpdrake.util.errors import VpdrakeError

    with pytest.raises(VpdrakeError, match=r"unknown key motion\.sped \(did you mean motion\.speed\?\)"):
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


def test_edge_check_is_the_configurations_along_the_edge(bracket_checker):
    """edge_free (split over Drake's threads) answers as checking each configuration on the edge one by one
    would, at the checker's step (0.02 rad of joint distance), on free and colliding moves near home."""
    from vpdrake.robot.ur_kinematics import Q_HOME

    rng = np.random.default_rng(3)
    answers = []
    for _ in range(30):
        qa, qb = Q_HOME + rng.normal(0, 0.8, 6), Q_HOME + rng.normal(0, 0.8, 6)
        n = max(1, int(np.ceil(np.linalg.norm(qb - qa) / 0.02)))
        one_by_one = all(bracket_checker.is_free(qa + s * (qb - qa)) for s in np.linspace(0.0, 1.0, n + 1))
        assert bracket_checker.edge_free(qa, qb) == one_by_one
        answers.append(one_by_one)
    assert 5 <= sum(answers) <= 25  # both kinds of move were checked


@pytest.mark.parametrize("seed", [0, 1])
def test_planned_moves_are_collision_free_densely(bracket_checker, seed):
    from vpdrake.planning.motion import connect

    qa, qb = _colliding_pair(bracket_checker, seed)
    params = cell_motion(CellConfig())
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


class _StricterMargin:
    """The cell's checker with a larger margin: every rounded corner counts as too close."""

    def __init__(self, checker, margin: float) -> None:
        self._checker, self.margin = checker, margin

    def clearance(self, q: np.ndarray) -> float:
        return self._checker.clearance(q)


def test_blended_corners_keep_the_margin_or_get_no_blend(bracket_checker):
    from vpdrake.planning.motion import Waypoint, _blend_vias
    from vpdrake.robot.ur_kinematics import Q_HOME

    # A free straight move near home with two vias just off it: corners a joint needs < a to round.
    qa, qb = Q_HOME.copy(), Q_HOME + np.array([0.8, -0.3, 0.4, 0.2, 0.5, 0.6])
    assert bracket_checker.edge_free(qa, qb)
    vias = [qa + f * (qb - qa) + 0.03 * E[k] for f, k in ((1 / 3, 2), (2 / 3, 4))]
    wps = [Waypoint("home", qa), *(Waypoint("via", v) for v in vias), Waypoint("view", qb, 0), Waypoint("home", qa)]
    params = MotionParams(2.0, 4.0, 0.3, 0.1, blend_m=0.1)
    out, tl, corner_clearance = _blend_vias(bracket_checker, wps, params)
    assert [w.blend_m for w in out] == [0.0, 0.1, 0.1, 0.0, 0.0] and np.all(tl.blends[1:3] > 0)
    flat = program_timeline(wps, params)
    assert tl.total_s == pytest.approx(flat.total_s - tl.blends.sum(), rel=1e-12) and tl.total_s < flat.total_s
    # the blended path sampled every 2 ms, checked with SceneGraph's signed distances directly
    sd = SignedDistance(bracket_checker)
    t = np.arange(0.0, tl.total_s, 0.002)
    worst = min(sd(q) for q in tl.position(t))
    assert worst >= bracket_checker.margin - 1e-3 and corner_clearance >= bracket_checker.margin
    # with a margin no corner keeps, every via stops (r = 0) and the timeline is the unblended one
    out, tl, _ = _blend_vias(_StricterMargin(bracket_checker, 10.0), wps, params)
    assert all(w.blend_m == 0.0 for w in out) and tl.total_s == pytest.approx(flat.total_s, rel=1e-15)


def _three_views(checker) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two free configurations whose straight move collides, and a third free one near home (seeded)."""
    from vpdrake.robot.ur_kinematics import Q_HOME

    qa, qb = _colliding_pair(checker, 0)
    rng = np.random.default_rng(5)
    extra = Q_HOME + rng.normal(0, 0.3, 6)
    while not checker.is_free(extra):
        extra = Q_HOME + rng.normal(0, 0.3, 6)
    return qa, qb, extra


def test_order_and_connect_matches_brute_force(bracket_checker):
    """Small case: the tour's cycle is the best over all orders and turn copies of the planned moves' times."""
    from vpdrake.planning.motion import _cached_connect, order_and_connect
    from vpdrake.planning.sequencing import turn_variants
    from vpdrake.robot.ur_kinematics import Q_HOME, UR10E

    qa, qb, extra = _three_views(bracket_checker)
    params = cell_motion(CellConfig())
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


def test_an_ordering_again_prices_the_moves_it_planned(bracket_checker, monkeypatch):
    """The pipeline orders again where a view must keep its branch: with the first ordering's moves (`vias`) it
    plans none of them again, knows their times from the start, and ends at the same tour and cycle."""
    from vpdrake.planning import motion
    from vpdrake.robot.ur_kinematics import Q_HOME

    qa, qb, extra = _three_views(bracket_checker)
    views = [qa[None], qb[None], extra[None]]
    params = cell_motion(CellConfig())
    vias: dict = {}
    first, _ = motion.order_and_connect(bracket_checker, Q_HOME, views, params, vias=vias)
    assert any(found for found in vias.values())  # a colliding move was planned (the case's point)
    real, calls = motion.connect, []
    monkeypatch.setattr(motion, "connect", lambda *a, **k: calls.append(a[1:3]) or real(*a, **k))
    rounds = []
    real_order = motion.order_views
    monkeypatch.setattr(motion, "order_views", lambda *a, **k: rounds.append(1) or real_order(*a, **k))
    again, path = motion.order_and_connect(bracket_checker, Q_HOME, views, params, vias=vias)
    assert calls == [] and len(rounds) == 1  # every move of its tour priced before its first round
    assert tuple(again.order) == tuple(first.order) and again.duration == pytest.approx(first.duration, rel=1e-12)
    assert path.timeline.cycle["total_s"] == pytest.approx(again.duration, rel=1e-12)


def test_the_ordering_keeps_its_fastest_rounds_tour(bracket_checker, monkeypatch):
    """A re-ordering round that returns a slower tour than an earlier round (as OR-Tools on a shorter time
    share can) does not replace it: the kept tour is the fastest by its moves' planned times, and its
    duration is the path's cycle."""
    from vpdrake.planning import motion
    from vpdrake.planning import sequencing as sq
    from vpdrake.robot.ur_kinematics import Q_HOME

    qa, qb, extra = _three_views(bracket_checker)
    params = cell_motion(CellConfig())
    views = [qa[None], qb[None], extra[None]]
    orders = [[0, 1, 2], [0, 2, 1], [2, 0, 1]]  # round by round; the last one repeats until its moves are priced
    given = []

    def rounds(q_home, branches, params_, *, time_limit, seed, detours):
        g = sq._graph(q_home, branches, params_, detours)
        order = orders[min(len(given), len(orders) - 1)]
        given.append(order)
        nodes = np.array([g.nodes_of[v][0] for v in order])  # each view's own configuration (branch 0)
        return sq._sequence(g, nodes, optimal=False, method="ortools")

    monkeypatch.setattr(motion, "order_views", rounds)
    seq, path = motion.order_and_connect(bracket_checker, Q_HOME, views, params)
    assert len(given) >= 2 and path.collision_free

    def planned(order) -> float:  # movej time with every colliding move at its via chain's time
        qs = [Q_HOME, *(views[v][0] for v in order), Q_HOME]
        t = 0.0
        for a, b in zip(qs[:-1], qs[1:]):
            chain = [a, *motion.connect(bracket_checker, a, b, params), b]
            t += sum(movej_time(x, y, params.speed, params.accel) for x, y in zip(chain[:-1], chain[1:]))
        return t

    times = {tuple(o): planned(o) for o in given}
    fastest = min(times, key=times.get)
    assert tuple(seq.order) == fastest
    assert seq.duration == pytest.approx(times[fastest] + 3 * (params.settle_s + params.capture_s), rel=1e-9)
    assert path.timeline.cycle["total_s"] == pytest.approx(seq.duration, rel=1e-12)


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


def test_past_the_connect_budget_a_colliding_move_is_not_searched(monkeypatch):
    """Where moves keep failing (e.g. a tour's views that no collision-free path joins), ordering would search move
    after move: past the budget a colliding move counts as without path at once, and is remembered; a free one is
    still taken straight."""
    import time as _time

    from vpdrake.planning import motion

    class Walls:
        margin = 0.01

        def edge_free(self, qa, qb):
            return bool(qb[0] < 1.0)   # moves to joint-1 >= 1 rad collide

    monkeypatch.setattr(motion, "connect", lambda *a, **k: pytest.fail("searched past the budget"))
    cache, past = {}, _time.perf_counter() - 1.0
    params = MotionParams(speed=2.0, accel=4.0, settle_s=0.3, capture_s=0.1)
    qa, qb = np.zeros(6), np.r_[2.0, np.zeros(5)]
    assert motion._cached_connect(cache, Walls(), qa, qb, params, 0, deadline=past) is None
    assert cache[(qa.tobytes(), qb.tobytes())] is None
    monkeypatch.setattr(motion, "connect", lambda checker, a, b, p, seed=0: [])
    free = np.r_[0.5, np.zeros(5)]
    assert motion._cached_connect(cache, Walls(), qa, free, params, 0, deadline=past) == []
