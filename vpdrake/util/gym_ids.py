"""vpdrake's Gymnasium ids, registered by `import vpdrake` wherever Gymnasium (the `rl` extra) is installed.

The entry points are strings: nothing of vpdrake.rl (nor torch, nor Drake) is imported until
`gymnasium.make` builds an environment. Gymnasium 1.x has no plugin entry points, so registering at
package import is the one way `gymnasium.make("vpdrake/...")` works after `import vpdrake` alone.
"""

from __future__ import annotations

import importlib.util
import warnings
from types import ModuleType

ENV_IDS = {
    "vpdrake/DiscreteViews-v0": "vpdrake.rl.envs.by_name:make_discrete_views",
    "vpdrake/ContinuousViews-v0": "vpdrake.rl.envs.by_name:make_continuous_views",
}


def register_envs(gymnasium: ModuleType) -> None:
    """Register ENV_IDS with `gymnasium` (ids already there are left alone, so calling twice is harmless)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)


def install() -> None:
    """Register the ids if Gymnasium is installed; without it (a base install) do nothing."""
    if importlib.util.find_spec("gymnasium") is None:
        return
    import gymnasium

    try:
        register_envs(gymnasium)
    except Exception as exc:  # a Gymnasium API change must not break `import vpdrake` itself
        warnings.warn(f"vpdrake could not register its Gymnasium ids ({exc}); "
                      "import vpdrake.rl.envs to register them", RuntimeWarning, stacklevel=2)
