"""Views around a plan's (`vpdrake plan --refine-views`) on the flange: the enlarged pool's bookkeeping, its new
columns against rendering, the new views' joints by forward kinematics, and a refined plan against the plain one."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp
from drake_collisions import CellCollisions, xyzrpy_transform
from raycast import raycast_coverage

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.planning.pipeline import plan_inspection, prepare
from vpdrake.planning import refinement
from vpdrake.planning.refinement import keep_own_views, refine_pool
from vpdrake.planning.selection import plan_views
from vpdrake.planning.time_budget import TimeBudget
from vpdrake.robot.ur_kinematics import fk
from vpdrake.views.neighbours import PER_VIEW, neighbour_views


@pytest.fixture(scope="module")
def flange():
    config, spec = CellConfig(noise=False), load_sensor_spec()
    return config, load_workpiece("flange", table_z=config.table.top_z), spec


def test_the_enlarged_pool_keeps_its_columns_and_adds_the_reachable_neighbours(flange):
    prep = prepare(*flange)
    w = prep.engine.samples.areas * prep.basis.reachable
    views = plan_views(prep.pool_matrix, w, k=3, planner="greedy").views
    wider = refine_pool(prep, views)
    n0, n1 = prep.pool_matrix.shape[1], wider.pool_matrix.shape[1]
    assert (wider.pool_matrix[:, :n0] != prep.pool_matrix).nnz == 0
    assert np.array_equal(wider.pool_index[:n0], prep.pool_index)
    assert wider.neighbours == 3 * PER_VIEW == len(wider.candidates) - len(prep.candidates)
    assert sum(wider.candidate_reasons.values()) == len(wider.candidates)
    assert wider.candidate_reasons["ok"] - prep.candidate_reasons["ok"] == n1 - n0 > PER_VIEW
    assert len(wider.pool_reach) == len(wider.pool_pending) == n1
    # The new views are the neighbours of the chosen ones, each rolled about its own axis at most.
    near = neighbour_views(prep.candidates.poses[prep.pool_index[views]], 0.5 * (prep.engine.spec.depth_min
                                                                               + prep.engine.spec.depth_max))
    new = wider.pool_index[n0:] - len(prep.candidates)
    X = wider.candidates.poses[wider.pool_index[n0:]]
    assert np.allclose(X[:, :3, 3], near.poses[new, :3, 3], atol=1e-12)
    assert np.allclose(X[:, :3, 2], near.poses[new, :3, 2], atol=1e-12)
    # Each new view's joints put the sensor at its pose (the closed-form forward kinematics).
    X_WB, X_FS = prep.checker.X_WB, prep.checker.X_FS
    for j in range(n0, n1):
        assert np.allclose(X_WB @ fk(wider.pool_reach[j].q) @ X_FS, wider.candidates.poses[wider.pool_index[j]],
                           atol=1e-9)
    # Their columns (rays) against rendering the view with the robot at those joints.
    differ = total = 0
    for j in range(n0, n1, max(1, (n1 - n0) // 12)):
        rendered = np.flatnonzero(prep.engine.measure(wider.candidates.poses[wider.pool_index[j]],
                                                      wider.pool_reach[j].q))
        col = wider.pool_matrix.indices[wider.pool_matrix.indptr[j]:wider.pool_matrix.indptr[j + 1]]
        differ += len(np.setxor1d(rendered, col))
        total += len(rendered)
        assert len(np.setxor1d(rendered, col)) <= 0.02 * max(1, len(rendered))
    assert total > 5_000 and differ <= 0.01 * total
    # A plan's own views kept, the other views around it dropped: the same columns and poses, renumbered.
    chosen = np.array([int(views[0]), n0 + 3, n1 - 1, n0])
    own, renumbered = keep_own_views(prep, wider, chosen)
    assert own.pool_matrix.shape[1] == n0 + 3 and own.neighbours == 3
    assert list(renumbered) == [int(views[0]), n0 + 1, n0 + 2, n0]
    assert (own.pool_matrix[:, renumbered] != wider.pool_matrix[:, chosen]).nnz == 0
    assert np.array_equal(own.candidates.poses[own.pool_index[renumbered]],
                          wider.candidates.poses[wider.pool_index[chosen]])
    assert sum(own.candidate_reasons.values()) == len(own.candidates) == len(prep.candidates) + 3
    assert len(own.pool_reach) == len(own.pool_pending) == n0 + 3


def _independent(plan, flange) -> float:
    """Checks of a plan that share nothing with its verification: on a Drake plant of the URDF, table, part hull and
    sensor boxes built by the tests, each view's joints inside the URDF's limits and putting the sensor at its pose,
    the straight joint moves between the path's waypoints outside the cell's margin (every 0.02 rad); returns the
    views' coverage of the whole mesh area by the test ray caster (no robot)."""
    config, wp, spec = flange
    t = config.table
    cell = CellCollisions(config.robot, xyzrpy_transform(config.robot_base_xyzrpy),
                          {"center_xy": t.center_xy, "size_xy": t.size_xy, "top_z": t.top_z, "thickness": t.thickness},
                          wp.obj_path(), wp.X_WP(), spec.source, spec.X_FS)
    targets = [w.q for w in plan.path.waypoints]
    assert [w.kind for w in plan.path.waypoints][::len(targets) - 1] == ["home", "home"]
    assert all(cell.limit_margin(q) > 0 for q in targets)
    every, env, _ = cell.path_clearances(targets, step=0.02)
    assert min(every, env) >= config.collision_margin_m
    for v in plan.views:
        np.testing.assert_allclose(cell.sensor_pose(v.joints), v.X_WS, atol=1e-9)
    return raycast_coverage(wp.mesh_in_world(), [v.X_WS for v in plan.views], spec.to_dict())


def test_a_refined_plan_has_fewer_views_or_is_the_plain_one(flange):
    """Greedy's plan (never proven optimal here) with and without views around it: the refined one has fewer
    views, which (by the ray caster and Drake's own collision queries, not the plan's verification) are free and
    still see the target's area, and its candidates hold only its own views from around the plain plan's."""
    plain = plan_inspection(*flange, coverage=0.95, planner="greedy", refine_views=0)
    refined = plan_inspection(*flange, coverage=0.95, planner="greedy", refine_views=2)
    assert not plain.cover.optimal and plain.prepared.neighbours == 0
    assert all(refined.verified.values())  # what the plan claims; backed below
    # Greedy's 9 views become 8 here (the polish finds them deterministically: the flange's swaps end long
    # before their deadline).
    assert len(refined.views) < len(plain.views)
    seen = _independent(refined, flange)
    # The target, 95 % of the reachable area, as a share of the whole mesh area (0.673 here; the ray caster sees
    # 0.674, the plan claims 0.674): within 0.005, a third of the suite's tolerance for the ray caster.
    areas = refined.prepared.basis.areas_m2()
    assert seen >= 0.95 * areas["reachable"] / refined.prepared.engine.samples.areas.sum() - 0.005
    assert refined.coverage["total_area"] == pytest.approx(seen, abs=0.015)
    # The candidates: the plain plan's and the refined plan's own views from around it, no others.
    assert len(refined.prepared.candidates) == len(plain.prepared.candidates) + refined.prepared.neighbours
    assert refined.prepared.neighbours <= len(refined.views)


def test_a_refined_k_view_plan_covers_more_with_as_many_views(flange):
    """Greedy's 3 views of most coverage with and without the rounds around them: still 3 views, free by Drake's own
    queries, and more area by the ray caster (not the replay that chose them), the candidates only the plain plan's
    and the refined plan's own views."""
    plain = plan_inspection(*flange, views=3, planner="greedy", refine_views=0)
    refined = plan_inspection(*flange, views=3, planner="greedy", refine_views=2)
    assert len(plain.views) == len(refined.views) == 3 and all(refined.verified.values())
    seen_plain, seen = _independent(plain, flange), _independent(refined, flange)
    assert seen > seen_plain + 0.01  # 0.510 -> 0.532 of the whole area by the ray caster here
    assert len(refined.prepared.candidates) == len(plain.prepared.candidates) + refined.prepared.neighbours
    assert refined.prepared.neighbours <= 3


def _toy_pool(columns: list[set[int]], n_rows: int) -> SimpleNamespace:
    """A pool of the given columns (row sets), each its own candidate: what refine_around reads of a Prepared."""
    M = sp.csc_matrix((np.ones(sum(map(len, columns)), dtype=bool),
                       (np.array([r for c in columns for r in sorted(c)], dtype=np.int64),
                        np.repeat(np.arange(len(columns)), [len(c) for c in columns]))),
                      shape=(n_rows, len(columns)))
    return SimpleNamespace(pool_index=np.arange(len(columns)), pool_matrix=M)


def test_the_rounds_go_on_below_each_cover_they_find(monkeypatch):
    """A 4-view cover whose views have wider neighbours: the rounds find 3 views, then 2 around those, which
    brute force says is the fewest of all the columns; none are found where the neighbours add nothing."""
    base = [set(range(0, 3)), set(range(3, 6)), set(range(6, 9)), set(range(9, 12))]
    # Around view 0: rows 0-5; around view 2: rows 6-11; around those, nothing new.
    around = {0: [set(range(0, 6))], 2: [set(range(6, 12))]}
    revealed: list[list[int]] = []

    def fake_refine(prep, views):
        cols = [set(prep.pool_matrix[:, j].nonzero()[0]) for j in range(prep.pool_matrix.shape[1])]
        added = [c for j in views for c in around.get(int(j), [])]
        revealed.append(sorted(int(j) for j in views))
        return _toy_pool(cols + added, 12)

    monkeypatch.setattr(refinement, "refine_pool", fake_refine)
    w = np.ones(12)
    wider, best = refinement.refine_around(_toy_pool(base, 12), w, SimpleNamespace(views=np.arange(4)), 12.0,
                                           rounds=2, budget=TimeBudget(1.0))
    M = wider.pool_matrix
    assert np.all(M[:, best].sum(axis=1) > 0)  # the cover reaches the target (all 12 rows)
    fewest = min(k for k in range(1, M.shape[1] + 1)
                 for c in itertools.combinations(range(M.shape[1]), k) if np.all(M[:, list(c)].sum(axis=1) > 0))
    assert len(best) == fewest == 2 and len(revealed) >= 2  # two covers found, one round each at least
    # Neighbours that add nothing: the rounds stop after `rounds` rounds, and the plan's own cover comes back.
    around.clear()
    revealed.clear()
    wider, best = refinement.refine_around(_toy_pool(base, 12), w, SimpleNamespace(views=np.arange(4)), 12.0,
                                           rounds=2, budget=TimeBudget(1.0))
    assert sorted(best) == [0, 1, 2, 3] and 1 <= len(revealed) <= 2


def test_the_area_basis_is_the_same_whatever_candidate_set_plans(flange):
    """Planning from the surface, its columns hold the reachable union; planning from another set (here three of the
    surface's own reachable views, as a learned planner's would be), the surface views are tested only on what the
    union lacks and get no columns. The basis is the same sample by sample, and the pool is the other set's."""
    from vpdrake.views.candidates import CandidateSet

    full = prepare(*flange)
    picked = full.pool_index[[0, len(full.pool_index) // 2, -1]]
    few = CandidateSet("three", full.candidates.poses[picked], tuple(f"view {i}" for i in picked))
    other = prepare(*flange, candidates=few)
    assert np.array_equal(other.basis.reachable, full.basis.reachable)
    assert np.array_equal(other.basis.measurable, full.basis.measurable)
    assert full.basis.reachable.sum() > 0.5 * full.engine.samples.inspectable.sum()
    assert other.pool_matrix.shape == (len(full.engine.samples), len(other.pool_index))
    assert list(other.pool_index) == [0, 1, 2]
