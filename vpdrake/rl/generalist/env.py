"""GeneralistEnv: one episode = one part of the dataset and a budget; reward = the inspectable area a view adds.

Not a pydrake.gym.DrakeGymEnv: an episode has no dynamics to simulate, and the views' measurements
come from the dataset's renders (the same CoverageEngine on the same pose and joints), so a step is a
table lookup instead of a Drake render. The observation never reads those renders beyond the views taken.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from vpdrake.rl.dataset import PartData
from vpdrake.rl.generalist.actions import STANDOFF_FRACTIONS, hemisphere_directions
from vpdrake.cell.sensor import SensorSpec
from vpdrake.rl.generalist.observation import EpisodeState, PartGrid, observation_shapes, unoccluded_views

DEFAULT_BUDGETS = (5, 10, 20)


class GeneralistEnv(gym.Env):
    """Discrete actions over the part-relative action set; invalid (unreachable or taken) actions are masked."""

    metadata = {"render_modes": []}

    def __init__(self, parts: Sequence[PartData], base_xy: Sequence[float], spec: SensorSpec,
                 budgets: Sequence[int] = DEFAULT_BUDGETS, seed: int | None = None,
                 grids: dict[int, PartGrid] | None = None, camera_model: str = "stereo") -> None:
        if not parts:
            raise ValueError("GeneralistEnv needs at least one part")
        self.parts = list(parts)
        self.budgets = tuple(int(b) for b in budgets)
        self.base_xy = np.asarray(base_xy, dtype=float)
        n_actions = len(self.parts[0].mask)
        self.directions = hemisphere_directions(n_actions // len(STANDOFF_FRACTIONS))
        self.spec, self.camera_offsets = spec, spec.camera_offsets(camera_model)
        shapes = observation_shapes(n_actions, len(self.directions))
        self.action_space = gym.spaces.Discrete(n_actions)
        self.observation_space = gym.spaces.Dict({
            "voxels": gym.spaces.Box(-1.0, 1.0, shapes["voxels"], dtype=np.float32),
            "vector": gym.spaces.Box(-np.inf, np.inf, shapes["vector"], dtype=np.float32)})
        self._rng = np.random.default_rng(seed)
        self.part: PartData | None = None
        self.state: EpisodeState | None = None
        # Per part, built at its first episode; envs over the same parts may share one dict.
        self._grids: dict[int, PartGrid] = grids if grids is not None else {}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        i = int(options.get("part", self._rng.integers(len(self.parts))))
        budget = int(options.get("budget", self._rng.choice(self.budgets)))
        p = self.part = self.parts[i]
        if i not in self._grids:
            self._grids[i] = PartGrid(p.points, p.normals, p.weights, p.bounds, self.base_xy, self.directions,
                                      self.spec.max_incidence_deg,
                                      unoccluded_views(p.points, p.normals, p.poses, self.spec, self.camera_offsets,
                                                       p.mask))
        self.state = EpisodeState(self._grids[i], p.mask, budget)
        return self.state.observation(), {"part": p.name, "budget": budget, "coverage": 0.0}

    def step(self, action):
        a = int(action)
        s, p = self.state, self.part
        if not s.action_mask()[a]:
            raise ValueError(f"action {a} is masked (unreachable or already taken)")
        reward = s.take(a, p.visibility[a])
        terminated = s.done
        return s.observation(), float(reward), terminated, False, {"part": p.name, "coverage": s.coverage}

    def action_masks(self) -> np.ndarray:
        """For sb3-contrib's MaskablePPO."""
        return self.state.action_mask()
