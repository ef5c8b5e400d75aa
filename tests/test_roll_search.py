"""The roll search against brute force over its own rolls and an exhaustive 1-degree sweep, on the bracket."""

from __future__ import annotations

import numpy as np
import pytest

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.planning.pipeline import make_candidates
from vpdrake.views.reachability import ReachabilityChecker, rotate_about_optical_axis
from vpdrake.views.roll_search import CLEARANCE_INFLUENCE_M, CLEARANCE_TIE_M, ROLL_OFFSETS_DEG, search_rolls


@pytest.fixture(scope="module")
def setup():
    config, spec = CellConfig(noise=False), load_sensor_spec()
    wp = load_workpiece("bracket", table_z=config.table.top_z)
    checker = ReachabilityChecker(config, wp, spec)
    cand = make_candidates("surface", CoverageEngine(config, wp, spec))
    # Every 13th candidate: a spread over the part's faces and the tilts, a few hundred poses.
    sub = type(cand)(cand.name, cand.poses[::13], cand.labels[::13])
    return checker, sub


def _env_clearance(checker: ReachabilityChecker, q: np.ndarray) -> float:
    """Distance from the arm and sensor to the part and table, by Drake's signed-distance pairs (1 m influence)."""
    from pydrake.planning import RobotCollisionType

    c = checker.checker.CalcRobotClearance(q, 1.0)
    d = [dist for dist, t in zip(c.distances(), c.collision_types()) if t != RobotCollisionType.kSelfCollision]
    return min(min(d) + checker.margin, CLEARANCE_INFLUENCE_M) if d else CLEARANCE_INFLUENCE_M


def _brute(checker, X, offsets) -> dict[float, float]:
    """Roll offset -> saturated clearance of its first collision-free branch, for the reachable rolls."""
    out = {}
    for off in offsets:
        r = checker.check(rotate_about_optical_axis(X, np.radians(off)))
        if r.reachable:
            out[off] = _env_clearance(checker, r.q)
    return out


def test_search_keeps_every_nominal_reachable_view_and_adds_others(setup):
    checker, cand = setup
    found = search_rolls(checker, cand)
    checked = [checker.check(X) for X in cand.poses]
    nominal = np.array([r.reachable for r in checked])
    searched = np.array([r.reachable for r in found.reaches])
    assert np.all(searched[nominal])              # reach never drops
    # A candidate no roll reaches keeps its nominal pose's reason, as checking that pose alone gives it.
    lost = [(r.reason, c.reason) for r, c in zip(found.reaches, checked) if not r.reachable]
    assert lost and all(a == b for a, b in lost) and len({a for a, _ in lost}) >= 2
    assert searched.sum() >= 1.3 * nominal.sum()  # and the roll is worth searching on this part
    # Each kept pose is the candidate rolled about its own optical axis: same position, same axis.
    assert np.allclose(found.candidates.poses[:, :3, 3], cand.poses[:, :3, 3])
    assert np.allclose(found.candidates.poses[:, :3, 2], cand.poses[:, :3, 2], atol=1e-12)


def test_search_picks_the_brute_force_best_of_its_rolls(setup):
    checker, cand = setup
    idx = np.arange(0, len(cand), 9)[:30]
    found = search_rolls(checker, type(cand)(cand.name, cand.poses[idx]))
    for j, X in enumerate(cand.poses[idx]):
        brute = _brute(checker, X, ROLL_OFFSETS_DEG)
        if not brute:
            assert not found.reaches[j].reachable
            continue
        assert found.reaches[j].reachable
        assert brute[found.rolls_deg[j]] >= max(brute.values()) - CLEARANCE_TIE_M - 1e-9


def test_search_is_close_to_an_exhaustive_one_degree_sweep(setup):
    """Within its baseline windows (+-30 deg of the nominal roll and of its half-turn), a 1-degree sweep finds
    little more clearance than the six rolls, and no reachable pose the search misses, on these poses."""
    checker, cand = setup
    fine = [float(a) for a in range(-30, 31)] + [float(a) for a in range(150, 211)]
    # The poses where the roll matters: their nominal roll fails or keeps less than the saturating clearance.
    whole = search_rolls(checker, cand)
    hard = [i for i, (X, c) in enumerate(zip(cand.poses, whole.clearance_m))
            if not (c >= CLEARANCE_INFLUENCE_M) or not checker.check(X).reachable]
    idx = np.array(hard[::max(1, len(hard) // 8)][:8])
    found = search_rolls(checker, type(cand)(cand.name, cand.poses[idx]))
    misses, shortfall = 0, []
    for j, X in enumerate(cand.poses[idx]):
        sweep = _brute(checker, X, fine)
        if not sweep:
            continue
        if not found.reaches[j].reachable:
            misses += 1
            continue
        shortfall.append(max(sweep.values()) - min(found.clearance_m[j], CLEARANCE_INFLUENCE_M))
    assert misses == 0
    assert len(shortfall) >= 3 and max(shortfall) <= 0.005


def test_lazy_branches_complete_to_the_full_search_with_fewer_collision_checks(setup):
    from vpdrake.views.roll_search import complete_branches

    checker, cand = setup
    calls = []
    free, batch = checker.is_free, checker.are_free

    def counted(q):
        calls.append(1)
        return free(q)

    def counted_batch(qs):  # configurations checked, whether one by one or in a parallel batch
        calls.extend([1] * len(qs))
        return batch(qs)

    checker.is_free, checker.are_free = counted, counted_batch
    try:
        full = search_rolls(checker, cand)
        n_full = len(calls)
        calls.clear()
        lazy = search_rolls(checker, cand, all_branches=False)
        n_lazy = len(calls)
        completed = [complete_branches(checker, r, p) for r, p in zip(lazy.reaches, lazy.pending)]
    finally:
        checker.is_free, checker.are_free = free, batch
    assert n_full > 0 and np.array_equal(full.candidates.poses, lazy.candidates.poses)
    for a, b in zip(full.reaches, completed):
        assert a.reason == b.reason
        if a.reachable:
            assert np.array_equal(a.q, b.q) and np.array_equal(a.branches, b.branches)
    assert n_lazy < 0.9 * n_full  # the other branches of every kept roll were most of the checks


def test_a_sensor_in_collision_rules_out_every_branch(setup):
    """The sensor-alone query against Drake's full check: where it reports the sensor in the cell, no branch is free."""
    from vpdrake.robot.ur_kinematics import Q_HOME, UR10E, ik_solutions
    from vpdrake.views.reachability import flange_target

    checker, cand = setup
    rng = np.random.default_rng(5)
    # The candidates pushed towards the part along their optical axes: the sensor enters it more and more often.
    poses = []
    for X in cand.poses[:120]:
        Y = X.copy()
        Y[:3, 3] += X[:3, 2] * rng.uniform(0.0, 0.4)
        poses.append(Y)
    sols = ik_solutions(flange_target(np.array(poses), checker.X_WB, checker.X_FS), UR10E, q_ref=Q_HOME)
    hit = free = 0
    for X, branches in zip(poses, sols):
        if not len(branches):
            continue
        if checker.sensor_collides(X):
            hit += 1
            assert not any(checker.is_free(q) for q in branches)
        elif any(checker.is_free(q) for q in branches):
            free += 1
    assert hit >= 10 and free >= 10
