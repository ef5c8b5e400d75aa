"""Gymnasium environments built with Drake's adapter (pydrake.gym.DrakeGymEnv).

`import vpdrake` registers the ids `vpdrake/DiscreteViews-v0` and `vpdrake/ContinuousViews-v0`
(vpdrake.util.gym_ids); `gymnasium.make` builds them by part name through vpdrake.rl.envs.by_name.
"""

import gymnasium

from vpdrake.util.gym_ids import register_envs

register_envs(gymnasium)  # already done by `import vpdrake`'s hook; explicit for readers of this package
