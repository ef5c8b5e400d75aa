"""vpdrake's Gymnasium ids, registered as soon as both vpdrake and Gymnasium are imported, in either order.

`import vpdrake` must stay cheap and keep the classical plan path free of the RL stack, so it never
imports Gymnasium itself: if Gymnasium is loaded already the ids are registered at once, otherwise a
one-shot import hook registers them right after `import gymnasium` finishes. (Gymnasium 1.x dropped
its `gymnasium.envs` plugin entry points, which would otherwise do this.) The entry points are
strings: nothing of vpdrake.rl is imported until `gymnasium.make` builds an environment.
"""

from __future__ import annotations

import functools
import importlib.abc
import importlib.util
import sys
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


class _RegisterAfterGymnasium(importlib.abc.MetaPathFinder):
    """Finds Gymnasium through the other finders and makes its loader register ENV_IDS after loading it."""

    def __init__(self) -> None:
        self._finding = False

    def find_spec(self, fullname, path, target=None):  # noqa: ANN001 (the MetaPathFinder protocol)
        if fullname != "gymnasium" or self._finding:
            return None
        self._finding = True  # the lookup below walks sys.meta_path again, this finder included
        try:
            spec = importlib.util.find_spec(fullname)
        finally:
            self._finding = False
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        exec_module = spec.loader.exec_module

        @functools.wraps(exec_module)
        def exec_then_register(module: ModuleType) -> None:
            exec_module(module)
            _remove_hook()
            try:
                register_envs(module)
            except Exception as exc:  # a Gymnasium API change must not break `import gymnasium` itself
                warnings.warn(f"vpdrake could not register its Gymnasium ids ({exc}); "
                              "import vpdrake.rl.envs to register them", RuntimeWarning, stacklevel=2)

        spec.loader.exec_module = exec_then_register  # type: ignore[method-assign]
        return spec


def _remove_hook() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _RegisterAfterGymnasium)]


def install() -> None:
    """Register the ids now if Gymnasium is loaded, else once it is (called by `import vpdrake`)."""
    gymnasium = sys.modules.get("gymnasium")
    if gymnasium is not None and hasattr(gymnasium, "register"):
        register_envs(gymnasium)
    elif not any(isinstance(f, _RegisterAfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _RegisterAfterGymnasium())
