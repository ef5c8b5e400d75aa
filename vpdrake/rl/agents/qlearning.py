"""Tabular Q-learning as in the seed paper (Table 1a), with the environment's action mask in selection.

The seed's state is the sensor pose, i.e. the last view taken; the table is Q[last view + 1, view].
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class QLearningParams:
    """The seed's settings: alpha 0.1, gamma 0.7, epsilon 0.9 decayed x0.999 per episode."""

    alpha: float = 0.1
    gamma: float = 0.7
    epsilon: float = 0.9
    epsilon_decay: float = 0.999
    epsilon_min: float = 0.01
    episodes: int = 2500


class QLearningAgent:
    """Q[s, a] over s = last view (0 = none yet) and a = next view; masked epsilon-greedy."""

    def __init__(self, num_actions: int, params: QLearningParams = QLearningParams(), seed: int = 0) -> None:
        self.params = params
        self.q = np.zeros((num_actions + 1, num_actions))
        self.rng = np.random.default_rng(seed)
        self.epsilon = params.epsilon

    def act(self, state: int, mask: np.ndarray, greedy: bool = False) -> int:
        """A valid action: random with probability epsilon (unless greedy), else the best masked Q."""
        valid = np.flatnonzero(mask)
        if len(valid) == 0:
            raise RuntimeError("no valid action left: the budget is larger than the reachable candidate set")
        if not greedy and self.rng.uniform() < self.epsilon:
            return int(self.rng.choice(valid))
        qv = self.q[state, valid]
        return int(valid[np.flatnonzero(qv == qv.max())[0]])

    def update(self, s: int, a: int, r: float, s2: int, mask2: np.ndarray, done: bool) -> None:
        """One Q-learning backup (seed eq. 9), bootstrapping over the next state's valid actions."""
        future = 0.0 if done or not mask2.any() else float(self.q[s2, mask2].max())
        self.q[s, a] += self.params.alpha * (r + self.params.gamma * future - self.q[s, a])

    def run_episode(self, env, learn: bool = True, seed: int | None = None) -> float:
        """Play one episode (learning unless learn=False, then greedy); returns its final coverage."""
        env.reset(seed=seed)
        s, done, coverage = 0, False, 0.0
        while not done:
            a = self.act(s, env.action_masks(), greedy=not learn)
            _, r, term, trunc, info = env.step(a)
            done = term or trunc
            if learn:
                self.update(s, a, r, a + 1, env.action_masks(), done)
            s, coverage = a + 1, info["coverage"]
        if learn:
            self.epsilon = max(self.params.epsilon_min, self.epsilon * self.params.epsilon_decay)
        return coverage

    def train(self, env, episodes: int | None = None, progress=None, history: list[float] | None = None,
              checkpoint=None, checkpoint_every: int = 0) -> np.ndarray:
        """Train until `episodes` (default the params') have run, continuing `history` (a resumed run).

        Returns every episode's coverage; `checkpoint(history)` is called every `checkpoint_every` episodes.
        """
        n = episodes or self.params.episodes
        out = list(history or [])
        for k in range(len(out), n):
            out.append(self.run_episode(env, learn=True, seed=None))
            if progress:
                progress(k + 1, n)
            if checkpoint and checkpoint_every and ((k + 1) % checkpoint_every == 0 or k + 1 == n):
                checkpoint(out)
        return np.asarray(out)

    def save(self, path: Path, history: list[float] | None = None) -> None:
        """Q-table, exploration rate, random state and the episode history (a resumable .npz archive)."""
        with open(path, "wb") as f:
            np.savez(f, q=self.q, kind=np.array("qlearning"), num_actions=np.array(self.q.shape[1]),
                     epsilon=np.array(self.epsilon), history=np.asarray(history or [], dtype=float),
                     rng=np.array(json.dumps(self.rng.bit_generator.state)))

    def load(self, path: Path) -> list[float]:
        """Restore what `save` wrote; returns the episode history."""
        data = np.load(path)
        if data["q"].shape != self.q.shape:
            raise ValueError(f"{path} holds a Q-table of shape {data['q'].shape}, expected {self.q.shape}")
        self.q = data["q"].copy()
        self.epsilon = float(data["epsilon"])
        self.rng.bit_generator.state = json.loads(str(data["rng"]))
        return data["history"].tolist()
