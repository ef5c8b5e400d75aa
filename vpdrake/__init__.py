"""vpdrake: view planning for robot-held 3D inspection on a Drake model of a robot arm + Ensenso N35 cell."""

from vpdrake.util import gym_ids as _gym_ids

__version__ = "0.1.0"

# `gymnasium.make("vpdrake/DiscreteViews-v0", ...)` works after `import vpdrake` where the `rl` extra is
# installed (see vpdrake.util.gym_ids).
_gym_ids.install()
