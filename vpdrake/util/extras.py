"""The optional parts of the install (`pip install 'vpdrake[rl]'` ...): which modules each extra brings, and
the one-line error a command gives when its extra is missing.

The classical path (plan, verify, score, the exports) needs none of them; `make run` and `make test`
install them all.
"""

from __future__ import annotations

import importlib.util

from vpdrake.util.errors import VpdrakeError

# The top-level module names each extra installs (the import names, not the distribution names).
EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "rl": ("gymnasium", "stable_baselines3", "sb3_contrib", "torch", "tensorboard"),
    "ray": ("ray",),
    "dataset": ("manifold3d",),
}
# PyPI's torch is the CUDA build (GBs); where no GPU is used the CPU build is a tenth of that.
_RL_HINT = (" (first `pip install torch --index-url https://download.pytorch.org/whl/cpu` for the CPU build "
            "of torch, a tenth of the size)")


def extra_of(module: str) -> str | None:
    """The extra that installs top-level `module` (e.g. "torch" -> "rl"), or None if no extra does."""
    root = module.partition(".")[0]
    return next((extra for extra, mods in EXTRA_MODULES.items() if root in mods), None)


def missing_modules(extra: str) -> list[str]:
    """The modules of `extra` that this Python cannot import (found without importing them)."""
    return [m for m in EXTRA_MODULES[extra] if importlib.util.find_spec(m) is None]


def install_line(extra: str, what: str, missing: list[str]) -> str:
    """The one line telling a user which extra `what` (a command or option) needs and how to install it."""
    hint = _RL_HINT if extra == "rl" and "torch" in missing else ""
    return (f"{what} needs the '{extra}' extra ({', '.join(missing)} not installed): "
            f"pip install 'vpdrake[{extra}]'{hint}")


def require(extra: str, what: str) -> None:
    """Raise VpdrakeError in one line if a module of `extra`, which `what` needs, is not installed."""
    missing = missing_modules(extra)
    if missing:
        raise VpdrakeError(install_line(extra, what, missing))
