"""The continuous (A4) environment: Gymnasium checks, unreachable views, agreement with the discrete one and with an
independent ray caster."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from independent_checks import raycast_seen, raycast_union, ur10e_arm
from raycast import raycast_coverage

from vpdrake.cell.config import CellConfig
from vpdrake.coverage.matrix import build_visibility_matrix
from vpdrake.rl.envs.continuous import ContinuousViewEnv
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.cell.sensor import load_sensor_spec


def ray_gains(env, actions, cameras: str = "stereo", arm: bool = True) -> np.ndarray:
    """(len(actions),) what each action's view adds, as a fraction of the inspectable area, by trimesh rays from
    the env's samples (tests/independent_checks.py): the gains the rewards are made of. With `arm`, the UR10e's
    URDF shapes at the env's joints for the view, posed by the tests' own Drake plant, are in the way too."""
    s = env.engine.samples
    poses = [env.pose_of(a) for a in actions]
    arms = None
    if arm:
        meshes = ur10e_arm(tuple(env.engine.config.robot_base_xyzrpy))
        arms = [meshes.at(env.checker.check(X).q) for X in poses]
    seen = raycast_seen(env.engine.workpiece.mesh_in_world(), s.points, s.normals, poses, env.engine.spec.to_dict(),
                        cameras, arms)
    union = np.logical_or.accumulate(seen, axis=0) & s.inspectable
    return np.diff(union @ s.areas, prepend=0.0) / s.inspectable_area


@pytest.fixture(scope="module")
def env():
    return ContinuousViewEnv(CellConfig(), load_workpiece("flange"), load_sensor_spec(), budget=3)


def test_check_env_and_reset(env):
    check_env(env, skip_render_check=True)
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    assert np.array_equal(a, b) and env.observation_space.contains(a)


def test_coverage_agrees_with_an_independent_ray_caster_and_the_cached_matrix(env):
    actions = [np.array([-0.3, 0.2]), np.array([0.4, -0.1]), np.array([0.0, 0.5])]
    env.reset(seed=0)
    rewards = []
    for a in actions:
        _, r, _, _, info = env.step(a)
        assert info["reachable"]
        rewards.append(r)
    # Each reward is the view's gain: what the ray caster's union, the arm in the way, gains from it on the
    # env's samples.
    gains = ray_gains(env, actions)
    assert gains[1] > 0.05 and gains[2] > 0.005
    np.testing.assert_allclose(rewards, gains, atol=0.003)
    # The package's second route: the same poses, robot at the same IK branch, through the cached matrix.
    e = env.engine
    poses = np.array([env.pose_of(a) for a in actions])
    qs = np.array([env.checker.check(X).q for X in poses])
    M = build_visibility_matrix(e, poses, qs, workers=1).matrix
    covered = np.asarray(M.sum(axis=1)).ravel() > 0
    s = e.samples
    assert info["coverage"] == pytest.approx(s.areas[covered & s.inspectable].sum() / s.inspectable_area, rel=1e-9)
    # Independent of the engine: trimesh rays against the mesh alone (the robot can only hide), as a fraction of
    # the whole mesh area, within the suite's tolerance for that ray caster.
    whole = info["coverage"] * s.inspectable_area / s.areas.sum()
    assert whole == pytest.approx(raycast_coverage(e.workpiece.mesh_in_world(), poses, e.spec.to_dict()), abs=0.015)


def test_unreachable_views_earn_the_penalty_and_a_reason():
    wp = load_workpiece("flange", pose=(2.6, -0.6, 1.02, 0, 0, 0))  # beyond the UR10e's reach
    env = ContinuousViewEnv(CellConfig(), wp, load_sensor_spec(), budget=2, penalty=0.05)
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(2))
    assert r == pytest.approx(-0.05) and not info["reachable"] and info["reason"] == "out_of_reach"
    assert info["coverage"] == 0.0


def test_nan_actions_are_rejected(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))


def test_a_finer_coverage_state_and_growing_rewards():
    wp = load_workpiece("flange")
    env = ContinuousViewEnv(CellConfig(), wp, load_sensor_spec(), budget=3, regions=6, reward_growth=2.0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2 + 3 + 6,) and env.observation_space.contains(obs)
    rewards, covs = [], [0.0]
    for a in (np.array([-0.3, 0.2]), np.array([0.4, -0.1])):
        obs, r, _, _, info = env.step(a)
        rewards.append(r)
        covs.append(info["coverage"])
    # View t's reward is its gain times 2**t; the coverage itself is not scaled. The gains by the ray caster.
    assert rewards == pytest.approx([covs[1], 2.0 * (covs[2] - covs[1])], rel=1e-9) and covs[2] > covs[1] > 0
    gains = ray_gains(env, [np.array([-0.3, 0.2]), np.array([0.4, -0.1])])
    assert gains[1] > 0.05
    np.testing.assert_allclose(rewards, gains * [1.0, 2.0], atol=0.006)
    # Observation: action (2), last gain, coverage, six regions, budget used. The regions split the
    # inspectable samples: their area-weighted coverage is the whole's.
    s = env.engine.samples
    area = np.bincount(s.region[s.inspectable], weights=s.areas[s.inspectable], minlength=6)
    assert s.num_regions == 6 and set(np.unique(s.region[s.inspectable])) == set(range(6))
    assert obs[4:10] @ area / area.sum() == pytest.approx(info["coverage"], rel=1e-6)  # float32 observations
    assert info["coverage"] > 0


def test_seeable_regions_and_relative_rewards():
    """Regions over what the reference grid's views see, and rewards as shares of what they see still uncovered."""
    env = ContinuousViewEnv(CellConfig(), load_workpiece("flange"), load_sensor_spec(), budget=3, regions=6,
                            occlusion_width=256, seeable_regions=True, relative_reward=True, observe_left=True)
    # Seeable: what the ray caster sees from any of the grid's reachable views, sample by sample (not the
    # engine's measurement, through which the env's visibility matrix goes). The robot, absent there, hides
    # next to nothing in that union (0.04 % of the area apart).
    _, poses, qs = env.grid_views()
    assert 100 < len(poses) <= 256
    s = env.observed_samples
    half = np.arange(0, len(s), 2)   # every other sample: half the casting
    seen = raycast_union(env.engine.workpiece.mesh_in_world(), s.points[half], s.normals[half], poses,
                         env.engine.spec.to_dict()) & s.inspectable[half]
    assert s.areas[half][env.seeable[half] ^ seen].sum() <= 0.005 * s.areas[half][seen].sum()
    seen = env.seeable  # the regions and rewards below are exactly of the env's own seeable set
    assert 0 < s.areas[seen].sum() < s.inspectable_area
    assert np.array_equal(s.region >= 0, seen) and set(np.unique(s.region[seen])) == set(range(6))
    seeable = s.areas[seen].sum() / s.inspectable_area
    # Actions on the grid: their views are among the reference views, so all they cover is seeable.
    g = np.linspace(-1, 1, 16)
    env.reset(seed=0)
    rewards, covs = [], [0.0]
    for a in (np.array([g[7], g[7]]), np.array([g[10], g[5]])):
        obs, r, _, _, info = env.step(a)
        rewards.append(r)
        covs.append(info["coverage"])
    assert covs[2] > covs[1] > 0
    # The gains by the ray caster: the arm hides 2.5 % of the area from the first of these views (0.3223 with
    # it, 0.3475 without), which the check sees.
    np.testing.assert_allclose(np.diff(covs), ray_gains(env, [np.array([g[7], g[7]]), np.array([g[10], g[5]])]),
                               atol=0.003)
    assert rewards == pytest.approx([covs[1] / seeable, (covs[2] - covs[1]) / (seeable - covs[1])], rel=1e-9)
    # A region's fraction is of its seeable area: weighted by those areas they give coverage / seeable.
    area = np.bincount(s.region[seen], weights=s.areas[seen], minlength=6)
    assert obs.shape == (2 + 3 + 2 * 6,) and env.observation_space.contains(obs)
    assert obs[4:10] @ area / area.sum() == pytest.approx(covs[2] / seeable, rel=1e-6)
    # Then each region's share of the seeable area still uncovered, from the covered samples themselves.
    covered = env.coverage_system.covered(env.coverage_system.GetMyContextFromRoot(env._drake.simulator.get_context()))
    left = np.bincount(s.region[seen & ~covered], weights=s.areas[seen & ~covered], minlength=6)
    np.testing.assert_allclose(obs[10:16], left / left.sum(), rtol=1e-6, atol=1e-7)
    check_env(env, skip_render_check=True)


def test_the_seed_setting_measures_every_view_with_the_sensor_alone():
    """The seed's setting: the sensor put straight at the pose, even where the robot cannot reach it."""
    from vpdrake.rl.candidate_pool import seed_setting_engine

    wp = load_workpiece("flange", pose=(2.6, -0.6, 1.02, 0, 0, 0))  # beyond the UR10e's reach
    env = ContinuousViewEnv(CellConfig(), wp, load_sensor_spec(), budget=2, setting="seed")
    assert env.engine.occlusion_spec.width == 256 and env.engine.camera_model == "single"
    actions = [np.array([-0.2, 0.1]), np.array([0.3, -0.3])]
    env.reset(seed=0)
    rewards = []
    for a in actions:
        _, r, _, _, info = env.step(a)
        assert not info["reachable"] and info["reason"] == "out_of_reach"
        rewards.append(r)
    # A second engine of the seed's setting, through the visibility matrix: the same covered area.
    e = seed_setting_engine(CellConfig(noise=False), wp, load_sensor_spec(), samples=env.engine.samples)
    M = build_visibility_matrix(e, np.array([env.pose_of(a) for a in actions]), None, workers=1, use_cache=False).matrix
    s = e.samples
    first = np.asarray(M[:, 0].todense()).ravel() > 0
    both = np.asarray(M.sum(axis=1)).ravel() > 0
    assert info["coverage"] == pytest.approx(s.areas[both & s.inspectable].sum() / s.inspectable_area, rel=1e-9)
    assert rewards[0] == pytest.approx(s.areas[first & s.inspectable].sum() / s.inspectable_area, rel=1e-9)
    assert rewards[0] > 0.05
    # By the ray caster from the sensor's own optical centre (the single camera; both N35 cameras would give
    # 0.349 and 0.040 here, not 0.372 and 0.058).
    np.testing.assert_allclose(rewards, ray_gains(env, actions, cameras="single", arm=False), atol=0.005)
    name, poses, qs = env.grid_views()
    assert name == "16^2 actions" and poses.shape == (256, 4, 4) and qs is None
    check_env(env, skip_render_check=True)
    with pytest.raises(ValueError, match="setting"):
        ContinuousViewEnv(CellConfig(), wp, load_sensor_spec(), setting="gazebo")
