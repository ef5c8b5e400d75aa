"""The discrete view-planning environment through DrakeGymEnv, on real geometry, and tabular Q-learning."""

from __future__ import annotations

import types

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from independent_checks import raycast_seen
from raycast import raycast_coverage

import vpdrake.rl.envs  # noqa: F401  (registers the ids)
from vpdrake.rl.agents.qlearning import QLearningAgent, QLearningParams
from vpdrake.views.candidates import SeedGridParams, seed_grid
from vpdrake.cell.config import CellConfig
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.matrix import build_visibility_matrix
from vpdrake.rl.envs.factory import discrete_env_from_prepared
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.cell.sensor import load_sensor_spec


@pytest.fixture(scope="module")
def prepared():
    """A small real setup: the flange, the seed's square grid looking straight down at 0.4 m."""
    wp = load_workpiece("flange")
    engine = CoverageEngine(CellConfig(noise=False), wp, load_sensor_spec(), spacing=0.006)
    bounds = wp.mesh_in_world().bounds
    cands = seed_grid(bounds, SeedGridParams(step_x=0.15, step_y=0.15, z_offsets=(0.42,), pitches_deg=(255.0,),
                                             yaws_deg=(45.0, 225.0)))
    reachable = np.arange(len(cands)) % 5 != 3  # mark some as unreachable: they must be masked
    idx = np.flatnonzero(reachable)
    M = build_visibility_matrix(engine, cands.poses[idx], None, workers=1).matrix
    return types.SimpleNamespace(engine=engine, candidates=cands, pool_index=idx, pool_matrix=M)


def test_check_env_reset_and_spaces(prepared):
    env = discrete_env_from_prepared(prepared, budget=4)
    check_env(env, skip_render_check=True)
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    assert np.array_equal(a, b) and env.observation_space.contains(a)


def test_masking_prevents_repeats_and_unreachable(prepared):
    env = discrete_env_from_prepared(prepared, budget=6)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    taken, done = [], False
    assert not env.action_masks()[~np.isin(np.arange(len(prepared.candidates)), prepared.pool_index)].any()
    while not done:
        a = int(rng.choice(np.flatnonzero(env.action_masks())))
        _, _, term, trunc, info = env.step(a)
        assert not env.action_masks()[a]
        taken.append(a)
        done = term or trunc
    assert len(taken) == len(set(taken)) == 6


def test_env_rewards_and_coverage_are_what_a_ray_caster_sees(prepared):
    """Each reward is the view's gain and the coverage their sum, by trimesh rays from the engine's samples to
    both cameras (tests/independent_checks.py; the pool's views are the sensor alone) and from the ray
    caster's own samples (tests/raycast.py); the engine's measurement only as the route the env should take."""
    env = discrete_env_from_prepared(prepared, budget=3)
    env.reset(seed=1)
    views = prepared.pool_index[[0, 4, 9]]
    rewards = []
    for a in views:
        _, r, _, _, info = env.step(int(a))
        rewards.append(r)
    e = prepared.engine
    s = e.samples
    poses = prepared.candidates.poses[views]
    seen = raycast_seen(e.workpiece.mesh_in_world(), s.points, s.normals, poses, e.spec.to_dict())
    gains = np.diff(np.logical_or.accumulate(seen, axis=0) @ s.areas, prepend=0.0) / s.inspectable_area
    assert not (seen & ~s.inspectable).any() and gains.sum() > 0.2  # the first view sees nothing, the others 1/8
    np.testing.assert_allclose(rewards, gains, atol=0.003)
    assert info["coverage"] == pytest.approx(gains.sum(), abs=0.005)
    # The route: the env's matrix column per view, as the engine measures it now.
    covered = np.zeros(len(s), dtype=bool)
    for a in views:
        covered |= e.measure(prepared.candidates.poses[a])
    assert info["coverage"] == pytest.approx(s.areas[covered & s.inspectable].sum() / s.inspectable_area, rel=1e-9)
    # From the ray caster's own samples, as a fraction of the whole mesh area.
    whole = info["coverage"] * s.inspectable_area / s.areas.sum()
    independent = raycast_coverage(e.workpiece.mesh_in_world(), poses, e.spec.to_dict())
    assert whole == pytest.approx(independent, abs=0.015)


def test_bad_actions_are_rejected(prepared):
    env = discrete_env_from_prepared(prepared, budget=3)
    env.reset(seed=0)
    for bad in (np.nan, -1, len(prepared.candidates), 1.5):
        with pytest.raises(ValueError, match="view index"):
            env.step(bad)


def test_q_learning_beats_random(prepared):
    env = discrete_env_from_prepared(prepared, budget=3)
    rng = np.random.default_rng(4)
    random_cov = []
    for _ in range(40):
        env.reset()
        for _ in range(3):
            _, _, _, _, info = env.step(int(rng.choice(np.flatnonzero(env.action_masks()))))
        random_cov.append(info["coverage"])
    agent = QLearningAgent(env.action_space.n, QLearningParams(epsilon_decay=0.99), seed=0)
    agent.train(env, episodes=400)
    learned = agent.run_episode(env, learn=False)
    assert learned > np.mean(random_cov) + 2 * np.std(random_cov) / np.sqrt(len(random_cov))
    assert learned >= np.percentile(random_cov, 75)


def test_a_coverage_target_terminates_and_the_budget_truncates(prepared):
    """With coverage_target the episode terminates on reaching it; short of it, the budget truncates."""
    from vpdrake.rl.envs.factory import discrete_env_factory

    free = discrete_env_from_prepared(prepared, budget=8)
    free.reset(seed=0)
    order = [int(np.flatnonzero(free.action_masks())[k]) for k in range(8)]
    curve = [free.step(a)[4]["coverage"] for a in order]
    target = (curve[2] + curve[3]) / 2  # reached at the 4th of these views, not before
    assert curve[2] < target <= curve[3]
    env = discrete_env_factory(prepared, budget=8, coverage_target=target)()
    env.reset(seed=0)
    ends = [env.step(a)[2:4] for a in order[:4]]
    assert ends == [(False, False)] * 3 + [(True, False)]
    env = discrete_env_factory(prepared, budget=3, coverage_target=1.0)()
    env.reset(seed=0)
    assert [env.step(a)[2:4] for a in order[:3]] == [(False, False), (False, False), (False, True)]
    check_env(env, skip_render_check=True)
    with pytest.raises(ValueError, match="coverage_target"):
        discrete_env_factory(prepared, budget=3, coverage_target=1.5)()


def test_every_observation_entry_against_sets_of_samples():
    """A random matrix (not a 32-sample multiple: the bitset's last word is partial), some samples not counted,
    some in no region: after each step the observation is what Python sets of sample indices say."""
    from vpdrake.rl.envs.discrete import DiscreteViewEnv, view_features
    import scipy.sparse as sp

    rng = np.random.default_rng(3)
    n, m, regions, area = 203, 9, 4, 0.25
    dense = rng.random((n, m)) < 0.3
    count = rng.random(n) < 0.8
    region = rng.integers(-1, regions, n)
    poses = np.tile(np.eye(4), (m, 1, 1))
    poses[:, :3, 3] = rng.uniform(-1, 1, (m, 3))
    bounds = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    env = DiscreteViewEnv(sp.csc_matrix(dense), area, count, region, regions, poses, bounds, budget=5)
    layout = env.observation_layout
    features = view_features(poses, bounds)
    env.reset(seed=0)
    counted = set(np.flatnonzero(count))
    seen: set[int] = set()
    for t, a in enumerate([4, 0, 1, 7, 2], start=1):
        before = len(seen)
        seen |= set(np.flatnonzero(dense[:, a])) & counted
        obs, reward, term, trunc, info = env.step(a)
        gain = (len(seen) - before) / len(counted)
        assert reward == pytest.approx(gain, abs=1e-12) and info["coverage"] == pytest.approx(len(seen) / len(counted))
        np.testing.assert_allclose(obs[layout["coverage"]], len(seen) / len(counted), atol=1e-6)
        np.testing.assert_allclose(obs[layout["last_gain"]], gain, atol=1e-6)
        np.testing.assert_allclose(obs[layout["budget_used"]], t / 5, atol=1e-6)
        for key in ("view_position", "view_axis_z", "view_axis_x"):
            np.testing.assert_allclose(obs[layout[key]], features[a][layout[key]], atol=1e-6)
        for r in range(regions):
            members = set(np.flatnonzero(region == r)) & counted
            np.testing.assert_allclose(obs[layout["region_coverage"]][r], len(seen & members) / len(members), atol=1e-6)
        assert term == (t == 5) and not trunc
