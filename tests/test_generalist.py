"""The generalist end to end: generated parts, a tiny MaskablePPO run, a rollout on a held-out part, checked independently."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.mesh.part_generator import FAMILIES, SIZE_RANGE_M, generate_part
from vpdrake.rl.generalist.actions import MIN_ELEVATION_DEG, build_actions, hemisphere_directions
from vpdrake.rl.generalist.observation import GRID, voxel_indices

HELD_OUT_PART = "flange"  # the smallest bundled part: the cheapest rollout
TEST_DIRECTIONS = 24      # 48 actions instead of 256: the same code, a sixth of the renders


def test_generator_is_seeded_and_in_range():
    """The same (seed, index) gives the same mesh; sizes lie in the stated range; meshes are closed solids."""
    a, b = generate_part(3, 5), generate_part(3, 5)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices) and a.pose_xyzrpy == b.pose_xyzrpy
    parts = [generate_part(3, i) for i in range(12)]
    assert {p.family for p in parts} <= set(FAMILIES) and len({p.family for p in parts}) >= 3
    for p in parts:
        assert p.mesh.is_watertight
        assert SIZE_RANGE_M[0] - 1e-9 <= p.mesh.extents.max() <= SIZE_RANGE_M[1] + 1e-9
        lo, hi = p.mesh.bounds
        assert abs(lo[2]) < 1e-9 and np.allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9)


def test_hemisphere_directions_cover_the_cap_evenly():
    """Unit vectors above the minimum elevation; equal-area spacing puts the mean height at the cap's midpoint."""
    d = hemisphere_directions(128)
    z_lo = np.sin(np.radians(MIN_ELEVATION_DEG))
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0) and d[:, 2].min() >= z_lo
    assert abs(d[:, 2].mean() - (1 + z_lo) / 2) < 1e-9  # uniform on the cap: z is uniform in [z_lo, 1]
    assert np.linalg.norm(d[:, :2].mean(axis=0)) < 0.05  # no azimuth favoured


def test_actions_stand_off_from_the_near_surface():
    """Around a sphere of radius R every view sits R + its stand-off from the centre and looks at it."""
    spec = load_sensor_spec()
    R, c = 0.15, np.array([1.2, -0.5, 1.17])
    n = 40000  # a dense Fibonacci sphere: the point nearest any axis is within ~1 mm of it
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = k * np.pi * (3 - np.sqrt(5))
    pts = c + R * np.column_stack([np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z])
    acts = build_actions(pts, np.array([c - R, c + R]), spec, n_directions=16)
    assert len(acts) == 32 and np.allclose(acts.centre, c)
    for X, u, d in zip(acts.poses, acts.directions, acts.standoffs):
        assert abs(np.linalg.norm(X[:3, 3] - c) - (R + d)) < 2e-3 * R
        assert np.allclose(X[:3, 2], -u)  # the optical axis points from the sensor to the centre
    assert spec.depth_min <= acts.standoffs.min() and acts.standoffs.max() <= spec.depth_max


def test_voxel_indices_span_the_grid():
    """The bounding box's corners fall in the first and last voxel; the centre in the middle one."""
    bounds = np.array([[0.0, 0.0, 0.0], [0.4, 0.2, 0.1]])
    idx = voxel_indices(np.array([[0.0, -0.1, -0.15], [0.4, 0.3, 0.25], [0.2, 0.1, 0.05]]), bounds)
    half = GRID // 2
    assert idx[0] == 0 and idx[1] == GRID**3 - 1 and idx[2] == (half * GRID + half) * GRID + half


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """Two generated parts, 256 training steps: the plumbing, not a good policy."""
    from vpdrake.rl.dataset import build_dataset, dataset_files, load_part
    from vpdrake.rl.generalist.training import GeneralistConfig, train_generalist

    root = tmp_path_factory.mktemp("generalist")
    config, spec = CellConfig(), load_sensor_spec()
    index = build_dataset(root / "data", 2, 11, config, spec, n_directions=TEST_DIRECTIONS)
    files = dataset_files(root / "data")
    cfg = GeneralistConfig(name="generalist-test", dataset=str(root / "data"), dataset_parts=2, budgets=(3, 4),
                           steps=256, n_envs=4, head="per_action", features_dim=32, imitation_rounds=2,
                           imitation_epochs=2, hyperparameters={"n_steps": 32, "batch_size": 64, "n_epochs": 1})
    info = train_generalist(cfg, root / "run", parts=[load_part(f) for f in files])
    return root, index, files, info


def test_dataset_resumes_and_matches_a_fresh_render(tiny_run):
    """A second build reuses the files; stored visibility rows equal a fresh engine's renders of those views."""
    from vpdrake.coverage.engine import CoverageEngine
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.rl.dataset import TRAIN_SPACING_M, build_dataset, load_part

    root, index, files, _ = tiny_run
    before = [f.stat().st_mtime_ns for f in files]
    assert build_dataset(root / "data", 2, 11, CellConfig(), load_sensor_spec(), n_directions=TEST_DIRECTIONS) == index
    assert [f.stat().st_mtime_ns for f in files] == before
    part = load_part(files[0])
    with np.load(files[0]) as z:
        wp = load_workpiece(root / "data" / "meshes" / str(z["mesh"]), pose=z["pose"])
    engine = CoverageEngine(replace(CellConfig(), noise=False), wp, load_sensor_spec(), spacing=TRAIN_SPACING_M)
    assert np.allclose(engine.samples.points, part.points, atol=1e-6)
    for a in np.flatnonzero(part.mask)[[0, -1]]:
        assert np.array_equal(engine.measure(part.poses[a], part.joints[a]), part.visibility[a])
    assert HELD_OUT_PART in index["held_out"] and not any(HELD_OUT_PART in n for n in index["parts"])


def test_rollout_on_a_held_out_part(tiny_run):
    """On the bundled flange: masked actions only, no repeats, joints that put the sensor at the view and are
    collision free, and coverage equal to an independent re-measurement of the views."""
    from vpdrake.coverage.engine import CoverageEngine
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.rl.generalist.planning import action_directions, load_model, prepare_actions, prepare_lazy, roll_out
    from vpdrake.robot.ur_kinematics import fk
    from vpdrake.views.reachability import ReachabilityChecker

    root, _, _, info = tiny_run
    assert info["finished"] and info["steps_done"] >= 256 and (root / "run" / "model.zip").is_file()
    config, spec = CellConfig(), load_sensor_spec()
    wp = load_workpiece(HELD_OUT_PART)
    policy = load_model(root / "run" / "model.zip")
    prepared = prepare_actions(config, wp, spec, action_directions(policy))
    assert len(prepared.mask) == 2 * TEST_DIRECTIONS
    run = roll_out(policy, prepared, 4)
    assert len(run.actions) == 4 and len(set(run.actions)) == 4
    assert all(prepared.mask[a] for a in run.actions)
    checker = ReachabilityChecker(config, wp, spec)
    engine = CoverageEngine(replace(config, noise=False), wp, spec)
    covered = np.zeros(len(engine.samples), dtype=bool)
    for a in run.actions:
        q = prepared.joints[a]
        assert checker.is_free(q)
        X_WS = checker.X_WB @ fk(q) @ checker.X_FS
        assert np.allclose(X_WS, prepared.poses[a], atol=1e-6)
        covered |= engine.measure(X_WS, q)
    s = engine.samples
    expected = float((s.areas * s.inspectable)[covered].sum() / s.inspectable_area)
    assert 0 < run.coverage == pytest.approx(expected, abs=1e-12)
    # Lazy reachability (what `plan --planner generalist` uses): only picked views are checked, and each gets
    # the pose and joints the full roll search gives it.
    lazy = prepare_lazy(config, wp, spec, action_directions(policy))
    assert lazy.mask.sum() >= prepared.mask.sum() and not lazy.checked.any()
    lazy_run = roll_out(policy, lazy, 4)
    assert len(set(lazy_run.actions)) == 4 and lazy.checked.sum() >= 4
    for a in lazy_run.actions:
        assert prepared.mask[a] and np.allclose(lazy.poses[a], prepared.poses[a])
        assert np.allclose(lazy.joints[a], prepared.joints[a])


def test_cli_refuses_a_generalist_evaluate_without_budget():
    """One line and exit 2 for what the user must fix."""
    r = subprocess.run([sys.executable, "-m", "vpdrake.cli.main", "evaluate", "generalist", "--workpiece", "flange"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--views K" in r.stderr and "Traceback" not in r.stderr


def test_per_action_head_scores_each_action_from_its_own_entries():
    """Changing the unmeasured area facing direction i moves only the logits of its two stand-offs' actions."""
    import torch

    from vpdrake.rl.generalist.features import PerActionHead

    torch.manual_seed(0)
    n_dir, ctx = 8, 5
    head = PerActionHead(ctx, torch.as_tensor(hemisphere_directions(n_dir), dtype=torch.float32), 2)
    n_act = 2 * n_dir
    latent = torch.rand(3, ctx + 2 * n_act + n_dir + 9)
    base = head(latent)
    for entry, expected in ((ctx + 2 * n_act + 3, [3, 3 + n_dir]),   # the facing entry of direction 3
                            (ctx + n_act + 5, [5])):                 # the unoccluded area of action 5
        changed = latent.clone()
        changed[:, entry] += 1.0
        moved = (head(changed) - base).abs().amax(dim=0) > 0
        assert base.shape == (3, n_act) and moved.nonzero().flatten().tolist() == expected


def test_unoccluded_estimate_bounds_the_rendered_views_and_follows_the_episode(tiny_run):
    """What an action would see unoccluded holds every sample the robot's rendered view measures (occlusion only
    removes samples), and more where the part occludes itself; the episode's remaining estimate after some
    views equals a recount over the samples still unmeasured."""
    from vpdrake.rl.dataset import load_part
    from vpdrake.rl.generalist.observation import EpisodeState, PartGrid, unoccluded_views

    _, _, files, _ = tiny_run
    spec = load_sensor_spec()
    part = load_part(files[0])
    E = unoccluded_views(part.points, part.normals, part.poses, spec, spec.camera_offsets("stereo")).toarray()
    reach = np.flatnonzero(part.mask)
    assert len(reach) >= 10
    for a in reach:
        assert not (part.visibility[a] & ~E[:, a]).any()
    assert (E[:, reach].T & ~part.visibility[reach]).sum() > 0.01 * part.visibility[reach].sum()
    dirs = hemisphere_directions(len(part.mask) // 2)
    grid = PartGrid(part.points, part.normals, part.weights, part.bounds, np.zeros(2), dirs, spec.max_incidence_deg, E)
    state = EpisodeState(grid, part.mask, 3)
    for a in reach[[0, len(reach) // 2, -1]]:
        state.take(int(a), part.visibility[a])
    left = (part.weights * ~state.covered) @ E / part.weights.sum()
    obs = state.observation()["vector"]
    assert np.allclose(obs[len(part.mask):2 * len(part.mask)], left, atol=1e-6)
    # Every 2nd sample standing for two (how a plan's denser samples are estimated): the same areas.
    E2 = unoccluded_views(part.points, part.normals, part.poses, spec, spec.camera_offsets("stereo"), stride=2)
    assert not E2[1::2].count_nonzero() and np.array_equal(E2[::2].toarray(), E[::2])
    grid2 = PartGrid(part.points, part.normals, part.weights, part.bounds, np.zeros(2), dirs, spec.max_incidence_deg,
                     E2, stride=2)
    big = grid.unoccluded_area > 0.05
    assert big.sum() >= 5
    assert np.allclose(grid2.unoccluded_area[big], grid.unoccluded_area[big], rtol=0.1)


def test_greedy_teacher_matches_brute_force_and_dagger_records_every_state(tiny_run):
    """The teacher's choice is the brute-force best gain among available actions; the tiny run's imitation saw
    each part and budget's states (one per view) in its first round and twice as many after the second."""
    from vpdrake.rl.generalist.imitation import greedy_action

    rng = np.random.default_rng(2)
    for _ in range(20):
        vis = rng.random((12, 40)) < 0.3
        w, covered, avail = rng.random(40), rng.random(40) < 0.4, rng.random(12) < 0.7
        avail[0] = True
        gains = [(w[vis[a] & ~covered].sum() if avail[a] else -1.0) for a in range(12)]
        assert greedy_action(vis, w, covered, avail) == int(np.argmax(gains))
    _, _, _, info = tiny_run
    rounds = info["imitation"]["rounds"]
    assert [r["states"] for r in rounds] == [2 * (3 + 4), 4 * (3 + 4)] and all(np.isfinite(r["loss"]) for r in rounds)
