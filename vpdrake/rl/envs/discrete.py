"""Discrete view planning: actions are candidate views, coverage comes from the cached visibility matrix."""

from __future__ import annotations

import gymnasium
import numpy as np
import scipy.sparse as sp
from pydrake.gym import DrakeGymEnv
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from vpdrake.rl.envs.cached_coverage import CachedCoverageSystem
from vpdrake.rl.envs.common import BudgetSpec, Pictures, check_render_mode, env_metadata
from vpdrake.rl.envs.layout import observation_layout


def view_features(poses: np.ndarray, bounds_W: np.ndarray) -> np.ndarray:
    """Per view (m, 9): position scaled to the part's box ([-1, 1] across it) and the optical z and x axes."""
    lo, hi = np.asarray(bounds_W, dtype=float)
    c, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1e-3)
    p = (poses[:, :3, 3] - c) / half
    return np.concatenate([np.clip(p, -5, 5) / 5, poses[:, :3, 2], poses[:, :3, 0]], axis=1)


def _check_target(target: float | None) -> float | None:
    if target is not None and not 0 < float(target) <= 1:
        raise ValueError(f"coverage_target {target} must lie in (0, 1]")
    return None if target is None else float(target)


def episode_end(coverage: float, target: float | None, budget_used: bool) -> tuple[bool, bool]:
    """(terminated, truncated): a fixed budget ends the episode; with a target, reaching it terminates
    and running out of views before it truncates."""
    if target is None:
        return budget_used, False
    reached = coverage >= target
    return reached, budget_used and not reached


class DiscreteViewEnv(BudgetSpec, Pictures, gymnasium.Env):
    """One step = one view from a fixed candidate set; the episode ends after `budget` views, or, with
    `coverage_target`, once coverage reaches it (terminated) or the budget runs out first (truncated).

    Reward: the view's gain of coverage (newly covered area / the normalising area, by default the
    inspectable area). Observation: the last view's pose features, last gain, cumulative coverage,
    coverage of each surface region, and the fraction of the budget used. Unreachable candidates and
    views already taken are masked (`action_masks()`, as sb3-contrib's MaskablePPO expects; through
    `gymnasium.make`'s wrappers use `env.get_wrapper_attr("action_masks")()` or sb3-contrib's
    `get_action_masks(env)`). The Drake diagram is a `CachedCoverageSystem` wrapped by `pydrake.gym.DrakeGymEnv`.

    `observation_layout` names the observation's slices: `view_position` (3: the last view's sensor
    position relative to the part's bounding-box centre in half-extents, divided by 5 and clipped to
    [-1, 1]), `view_axis_z` and `view_axis_x` (3 each: its optical axis and image x axis in the world),
    `last_gain` (1), `coverage` (1), `region_coverage` (num_regions: the covered fraction of each
    surface region) and `budget_used` (1: views taken / budget). Before the first view the view slices are 0.
    Observations are float32 (the Box and the arrays); `spec.max_episode_steps` is the budget (BudgetSpec).

    `render_mode` "rgb_array" (`render()` returns the cell from a fixed camera: the robot at the last
    view's `joints`, the views' frusta, the covered samples in their first view's colour, the coverage)
    or "human" (the same in Meshcat, updated at every reset and step) needs `scene`, the cell and its
    samples (vpdrake.rl.envs.render.CellScene; `gymnasium.make` passes it).
    """

    metadata = env_metadata()

    def __init__(self, matrix: sp.csc_matrix, sample_area: float, count_mask: np.ndarray, region: np.ndarray,
                 num_regions: int, poses: np.ndarray, bounds_W: np.ndarray, reachable: np.ndarray | None = None,
                 budget: int = 5, coverage_target: float | None = None, *, render_mode: str | None = None,
                 scene=None, joints: np.ndarray | None = None) -> None:
        super().__init__()
        self.render_mode = check_render_mode(render_mode)
        if render_mode is not None and scene is None:
            raise ValueError(f"render_mode {render_mode!r} needs the cell's scene (vpdrake.rl.envs.render.CellScene): "
                             "build the env with gymnasium.make, or pass scene=")
        self.coverage_target = _check_target(coverage_target)
        self.poses = np.asarray(poses, dtype=float)
        m = matrix.shape[1]
        self.reachable = np.ones(m, dtype=bool) if reachable is None else np.asarray(reachable, dtype=bool)
        self.budget = int(budget)
        builder = DiagramBuilder()
        self.coverage_system = builder.AddSystem(CachedCoverageSystem(
            matrix, sample_area, count_mask, region, num_regions, view_features(self.poses, bounds_W), budget))
        builder.ExportInput(self.coverage_system.get_input_port(0), "actions")
        builder.ExportOutput(self.coverage_system.GetOutputPort("observations"), "observations")
        builder.ExportOutput(self.coverage_system.GetOutputPort("reward"), "reward")
        builder.ExportOutput(self.coverage_system.GetOutputPort("coverage"), "coverage")
        diagram = builder.Build()
        # No monitor: the budget is counted here (a monitor is a Python call at every Drake step; the episode's
        # end is the env's decision either way).
        simulator = Simulator(diagram)
        n_obs = self.coverage_system.obs_size
        self.observation_layout = observation_layout([
            ("view_position", 3), ("view_axis_z", 3), ("view_axis_x", 3), ("last_gain", 1), ("coverage", 1),
            ("region_coverage", int(num_regions)), ("budget_used", 1)])
        if self.observation_layout["budget_used"].stop != n_obs:
            raise AssertionError(f"observation layout covers {self.observation_layout['budget_used'].stop} "
                                 f"of the {n_obs} entries CachedCoverageSystem outputs")
        self._coverage_index = self.observation_layout["coverage"].start
        self.observation_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(n_obs,), dtype=np.float32)
        self.action_space = gymnasium.spaces.Discrete(m)
        self._drake = DrakeGymEnv(simulator, time_step=1.0,
                                  action_space=gymnasium.spaces.Box(0.0, float(m - 1), shape=(1,), dtype=np.float64),
                                  observation_space=self.observation_space, reward="reward",
                                  action_port_id="actions", observation_port_id="observations",
                                  reset_handler=self._reset_handler)
        self._used = np.zeros(m, dtype=bool)
        self._taken: list[int] = []
        self._matrix = matrix.tocsc()
        self._coverage = 0.0
        self.joints = None if joints is None else np.asarray(joints, dtype=float).reshape(m, 6)
        self.scene = scene
        self._first_view = None if scene is None else np.full(len(scene.points), -1, dtype=np.int32)
        if render_mode == "human":
            self.start_pictures()  # Meshcat now: where it cannot start, the env says so at once

    def _reset_handler(self, simulator, context, seed) -> None:
        self.coverage_system.reset(self.coverage_system.GetMyMutableContextFromRoot(context))

    def action_masks(self) -> np.ndarray:
        """Valid actions now: reachable views not taken yet."""
        return self.reachable & ~self._used

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._used[:] = False
        self._taken.clear()
        self._coverage = 0.0
        if self._first_view is not None:
            self._first_view[:] = -1
        obs, _ = self._drake.reset(seed=seed)
        if self.render_mode == "human":
            self.render()
        return np.asarray(obs, dtype=np.float32), {"coverage": 0.0}

    def step(self, action):
        if isinstance(action, (int, np.integer)) and 0 <= action < self.action_space.n:
            a = int(action)
        else:
            a = np.asarray(action)
            if a.size != 1 or not np.isfinite(a.astype(float)).all() or float(a) != int(a) or not 0 <= int(a) < self.action_space.n:
                raise ValueError(f"action {action!r} is not a view index in [0, {self.action_space.n})")
            a = int(a)
        self._used[a] = True
        obs, reward, _, _, _ = self._drake.step(np.array([float(a)]))
        coverage = float(obs[self._coverage_index])
        info = {"coverage": coverage, "gain": float(reward), "view": a, "reachable": bool(self.reachable[a])}
        terminated, truncated = episode_end(coverage, self.coverage_target, len(self._taken) + 1 >= self.budget)
        self._taken.append(a)
        self._coverage = coverage
        if self._first_view is not None:
            seen = self._matrix.indices[self._matrix.indptr[a]:self._matrix.indptr[a + 1]]
            seen = seen[self._first_view[seen] < 0]
            self._first_view[seen] = len(self._taken) - 1
        if self.render_mode == "human":
            self.render()
        return np.asarray(obs, dtype=np.float32), float(reward), terminated, truncated, info

    def _scene(self):
        return self.scene

    def episode_state(self):
        """What `render` draws now (vpdrake.rl.envs.render.EpisodeState)."""
        from vpdrake.rl.envs.render import EpisodeState

        taken = np.array(self._taken, dtype=int)
        q = None
        if self.joints is not None and len(taken):
            reached = taken[self.reachable[taken]]
            q = self.joints[reached[-1]] if len(reached) else None
        first = self._first_view if self._first_view is not None else np.zeros(0, dtype=np.int32)
        return EpisodeState(self.poses[taken].reshape(-1, 4, 4), self.reachable[taken], q, first, self._coverage,
                            self.budget, self.coverage_target)
