"""Render modes, float32 observations, the spec's episode length and quiet construction of both Gymnasium ids.

Per id and render mode, Drake's checker trio (as pydrake.gym's own tests run it): Gymnasium's and
Stable-Baselines3's `check_env`, the same observation after two `reset(seed=7)`, and
`observation_space.contains(obs)`. Then the picture itself: a real image of the cell, the part at its
centre, the views and the coverage drawn on it.
"""

from __future__ import annotations

import gc
import logging
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vpdrake  # noqa: F401  (registers the ids)
from vpdrake.rl.envs import by_name
from vpdrake.rl.envs.render import BACKGROUND_RGB, RENDER_HEIGHT, RENDER_WIDTH, EpisodeState
from vpdrake.util.errors import VpdrakeError

try:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
except ImportError:  # the checker trio runs with Gymnasium's checker alone
    sb3_check_env = None

IDS = ("vpdrake/DiscreteViews-v0", "vpdrake/ContinuousViews-v0")
BUDGET = 3


def make(env_id: str, render_mode: str | None, **kwargs):
    return gym.make(env_id, workpiece="flange", budget=BUDGET, render_mode=render_mode, **kwargs)


def some_action(env, rng: np.random.Generator):
    """A valid action: an unmasked view (discrete) or a point of the box (continuous)."""
    if isinstance(env.action_space, gym.spaces.Discrete):
        return int(rng.choice(np.flatnonzero(env.get_wrapper_attr("action_masks")())))
    return rng.uniform(-0.6, 0.6, env.action_space.shape).astype(np.float32)


@pytest.fixture(scope="module", params=[(i, m) for i in IDS for m in ("rgb_array", "human")],
                ids=lambda p: f"{p[0].split('/')[1]}-{p[1]}")
def env(request):
    env_id, mode = request.param
    try:
        env = make(env_id, mode)
    except VpdrakeError as e:
        if mode == "human" and "Meshcat" in str(e):
            pytest.skip(f"no Meshcat here: {e}")
        raise
    yield env
    env.close()


def test_metadata_spec_and_float32(env):
    meta = env.unwrapped.metadata
    assert set(meta["render_modes"]) == {"human", "rgb_array"} and meta["render_fps"] > 0
    assert env.render_mode in meta["render_modes"]
    assert env.spec.max_episode_steps == BUDGET == env.unwrapped.spec.max_episode_steps
    assert env.observation_space.dtype == np.float32
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32
    obs, *_ = env.step(some_action(env, np.random.default_rng(0)))
    assert obs.dtype == np.float32


def test_checker_trio(env):
    """Gymnasium's checker (render modes included: it re-makes the env in each), SB3's, then the seeded resets."""
    check_env(env.unwrapped)
    if sb3_check_env is not None:
        sb3_check_env(env.unwrapped, warn=True, skip_render_check=False)
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    assert np.array_equal(a, b) and a.dtype == b.dtype == np.float32
    assert env.observation_space.contains(a) and env.observation_space.contains(b)


def test_a_whole_episode_ends_at_the_budget(env):
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for t in range(1, BUDGET + 1):
        obs, _, terminated, truncated, _ = env.step(some_action(env, rng))
        assert env.observation_space.contains(obs)
        assert (terminated or truncated) == (t == BUDGET)
    assert env.render() is None if env.render_mode == "human" else env.render().shape == (RENDER_HEIGHT,
                                                                                            RENDER_WIDTH, 3)


@pytest.fixture(scope="module", params=IDS, ids=lambda i: i.split("/")[1])
def pictures(request):
    env = make(request.param, "rgb_array")
    yield env
    env.close()


def test_the_picture_is_the_cell_with_the_part_at_its_centre(pictures):
    pictures.reset(seed=0)
    image = pictures.render()
    assert image.shape == (RENDER_HEIGHT, RENDER_WIDTH, 3) and image.dtype == np.uint8
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 100  # shaded geometry, not a flat fill
    picture = pictures.unwrapped._picture
    lo, hi = picture.scene.workpiece.mesh_in_world().bounds
    (uv,), _ = picture.project((lo + hi) / 2)
    u, v = uv
    assert abs(u - RENDER_WIDTH / 2) < RENDER_WIDTH / 6 and abs(v - RENDER_HEIGHT / 2) < RENDER_HEIGHT / 6
    background = 255 * np.array(BACKGROUND_RGB)
    corner = image[30:60, :20].reshape(-1, 3).astype(float)  # above the table, behind everything: the clear colour
    assert np.abs(corner - background).max() < 3
    u, v = int(round(u)), int(round(v))
    patch = image[v - 4:v + 5, u - 4:u + 5].reshape(-1, 3).astype(float)
    # The part (grey, shaded) near the centre: neither the background nor the dark table around it.
    assert np.abs(patch - background).sum(axis=1).min() > 30
    table = image[RENDER_HEIGHT - 40, RENDER_WIDTH // 2].astype(float)
    assert np.abs(patch.mean(axis=0) - table).sum() > 60


def test_the_picture_shows_the_views_and_the_coverage(pictures):
    pictures.reset(seed=0)
    before = pictures.render()
    rng = np.random.default_rng(3)
    for _ in range(10):  # a view that covers something (the first candidates may see little)
        _, _, terminated, truncated, info = pictures.step(some_action(pictures, rng))
        if info["coverage"] > 0.05 or terminated or truncated:
            break
    assert info["coverage"] > 0.05, "no view covered anything: pick other actions"
    after = pictures.render()
    changed = np.any(before != after, axis=2)
    assert changed.sum() > 2000  # frustum, sensor marker, painted samples, the bar
    # The covered samples are painted: the same state with nothing covered differs on the part.
    state = pictures.unwrapped.episode_state()
    blank = EpisodeState(state.views, state.reached, state.q, np.full_like(state.first_view, -1), state.coverage,
                         state.budget)
    painted = np.any(pictures.unwrapped._picture.rgb(blank) != after, axis=2)
    assert painted.sum() > 300
    # The coverage bar along the bottom: its green part is the coverage's share of the width.
    bar = after[RENDER_HEIGHT - 6]
    green = (bar[:, 1] > 150) & (bar[:, 0] < 100) & (bar[:, 2] < 130)
    assert green.sum() == pytest.approx(info["coverage"] * (RENDER_WIDTH - 3), abs=3)


def test_the_sensor_alone_is_drawn_in_the_seed_setting():
    env = gym.make("vpdrake/ContinuousViews-v0", workpiece="flange", budget=2, setting="seed", render_mode="rgb_array")
    env.reset(seed=0)
    before = env.render()
    env.step(np.zeros(2, dtype=np.float32))
    after = env.render()
    assert env.unwrapped._picture.scene.mode == "sensor"
    assert np.any(before != after, axis=2).sum() > 2000
    env.close()


def test_rgb_array_list_collects_the_pictures():
    env = make("vpdrake/DiscreteViews-v0", "rgb_array_list")  # Gymnasium's RenderCollection over rgb_array
    env.reset(seed=0)
    env.step(some_action(env, np.random.default_rng(0)))
    frames = env.render()
    assert len(frames) == 2 and all(f.shape == (RENDER_HEIGHT, RENDER_WIDTH, 3) for f in frames)


def test_human_without_meshcat_is_one_clear_line(monkeypatch):
    import pydrake.geometry

    def no_meshcat(*args, **kwargs):
        raise RuntimeError("Meshcat failed to open a websocket port.\nmore detail")

    monkeypatch.setattr(pydrake.geometry, "StartMeshcat", no_meshcat)
    for env_id in IDS:
        with pytest.raises(VpdrakeError) as err:
            make(env_id, "human")
        message = str(err.value)
        assert "\n" not in message and "Meshcat" in message and "websocket" in message and "rgb_array" in message


def test_unknown_render_modes_and_render_without_one():
    with pytest.raises(VpdrakeError, match="render_mode 'ansi' is not one of"):
        by_name.make_discrete_views("flange", budget=2, render_mode="ansi")
    env = make("vpdrake/DiscreteViews-v0", None)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None


def test_a_factory_with_a_scene_pickles():
    """Subprocess vector envs get the factory pickled: with a render_mode it carries the cell's scene."""
    from vpdrake.rl.envs.factory import discrete_env_factory

    prep = by_name._prepared("flange", "m", None, "seed-square", "robot", 0)
    factory = pickle.loads(pickle.dumps(discrete_env_factory(prep, budget=2, render_mode="rgb_array")))
    env = factory()
    env.reset(seed=0)
    assert env.render().shape == (RENDER_HEIGHT, RENDER_WIDTH, 3)


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(level=logging.DEBUG)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@pytest.mark.parametrize("env_id", IDS, ids=lambda i: i.split("/")[1])
def test_making_an_env_logs_no_drake_info_and_leaves_the_level_alone(env_id, monkeypatch):
    drake = logging.getLogger("drake")
    records = _Records()
    drake.addHandler(records)
    before = drake.level  # an earlier test in this process (a CLI run) may have raised it: start from the default
    # An earlier test's Meshcat left to Python's collector would stop during the debug-level part below, and Drake's
    # ~Meshcat deadlocks when its thread logs at debug level while the collecting thread holds the GIL.
    gc.collect()
    drake.setLevel(logging.INFO)  # pydrake's default
    try:
        # A part not made yet in this process: the discrete env prepares it (its collision checker logs).
        make(env_id, None, pose=(1.25, -0.62, 1.02, 0.0, 0.0, 0.3))
        assert not [m for m in records.messages if "Allocating contexts" in m], records.messages
        assert drake.level == logging.INFO
        # Whoever asks for Drake's details still gets them.
        drake.setLevel(logging.DEBUG)
        make(env_id, None, pose=(1.25, -0.64, 1.02, 0.0, 0.0, 0.2))
        assert [m for m in records.messages if "Allocating contexts" in m]
        assert drake.level == logging.DEBUG
    finally:
        drake.setLevel(before)
        drake.removeHandler(records)
