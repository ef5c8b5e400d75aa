"""Gymnasium environments built with Drake's adapter (pydrake.gym.DrakeGymEnv)."""

import gymnasium

gymnasium.register(id="vpdrake/DiscreteViews-v0", entry_point="vpdrake.rl.envs.discrete:DiscreteViewEnv")
gymnasium.register(id="vpdrake/ContinuousViews-v0", entry_point="vpdrake.rl.envs.continuous:ContinuousViewEnv")
