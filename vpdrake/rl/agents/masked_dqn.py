"""SB3's DQN with the environment's action mask applied in action selection (exploration and greedy)."""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import DQN


class MaskedDQN(DQN):
    """DQN that never picks a masked action: random exploration draws among valid actions and the
    greedy action maximises Q over valid actions. Masks come from the envs' `action_masks()`."""

    def _masks(self) -> np.ndarray:
        return np.asarray(self.env.env_method("action_masks"), dtype=bool)

    def masked_greedy(self, obs: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """Greedy actions (n,) for observations (n, d) under masks (n, m)."""
        with th.no_grad():
            q = self.q_net(th.as_tensor(obs, dtype=th.float32, device=self.device)).cpu().numpy()
        q[~masks] = -np.inf
        return q.argmax(axis=1)

    def _sample_action(self, learning_starts, action_noise=None, n_envs: int = 1):
        masks = self._masks()
        explore = self.num_timesteps < learning_starts or np.random.rand() < self.exploration_rate
        if explore:
            action = np.array([np.random.choice(np.flatnonzero(m)) if m.any() else 0 for m in masks])
        else:
            action = self.masked_greedy(self._last_obs, masks)
        return action, action

    def predict(self, observation, state=None, episode_start=None, deterministic=False, action_masks=None):
        """As DQN.predict; with `action_masks` (m,) or (n, m) the choice is restricted to valid actions."""
        if action_masks is None:
            return super().predict(observation, state, episode_start, deterministic)
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        masks = np.atleast_2d(np.asarray(action_masks, dtype=bool))
        a = self.masked_greedy(np.atleast_2d(obs), masks)
        return (a[0] if single else a), state
