"""What both view environments share: render modes, the spec's episode length, and quiet Drake construction."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from collections.abc import Iterator

RENDER_MODES = ("human", "rgb_array")
RENDER_FPS = 2  # one view per step: a recorded episode (gymnasium.wrappers.RecordVideo) shows each for half a second


def env_metadata() -> dict:
    """A fresh `metadata` dict (each class and entry point its own: pydrake's DrakeGymEnv, for one, writes
    into the metadata it finds)."""
    return {"render_modes": list(RENDER_MODES), "render_fps": RENDER_FPS}


def check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode {render_mode!r} is not one of {', '.join(RENDER_MODES)} (or None)")
    return render_mode


class BudgetSpec:
    """`spec.max_episode_steps` is the env's view budget.

    `gymnasium.make` gives the env a spec with `max_episode_steps=None` (the registered ids cannot know
    the `budget` keyword); this fills in the budget. The episode ends itself after `budget` views, so
    no TimeLimit wrapper is added: one made with `gymnasium.make(id, max_episode_steps=n)` still reports n.
    """

    budget: int
    _spec = None

    @property
    def spec(self):
        return self._spec

    @spec.setter
    def spec(self, value) -> None:
        if value is not None and value.max_episode_steps is None:
            value = dataclasses.replace(value, max_episode_steps=int(self.budget))
        self._spec = value


@contextlib.contextmanager
def quiet_drake() -> Iterator[None]:
    """Drake's INFO lines off while an env is built ("Allocating contexts to support implicit context
    parallelism", one per collision checker).

    Only while Drake's logger is at pydrake's own default (INFO): a level the user set (DEBUG, or NOTSET
    through `pydrake.common.configure_logging`) is left alone, and the level is restored afterwards.
    """
    drake = logging.getLogger("drake")
    if drake.level != logging.INFO:
        yield
        return
    drake.setLevel(logging.WARNING)  # pydrake mirrors it into spdlog: C++ does not even format the line
    try:
        yield
    finally:
        if drake.level == logging.WARNING:  # unless changed meanwhile
            drake.setLevel(logging.INFO)


class Pictures:
    """`render()` of the view envs (vpdrake.rl.envs.render): a subclass sets `render_mode` and gives
    `_scene()` (the CellScene to draw) and `episode_state()` (what to draw of the episode now).

    "human" starts Meshcat at construction (`start_pictures`), so a missing Meshcat fails there, in one
    line; "rgb_array" builds its renderer at the first `render()`. After `close()` a render starts again.
    """

    render_mode: str | None = None
    meshcat = None
    _picture = None

    def start_pictures(self) -> None:
        from vpdrake.rl.envs.render import CellPicture, start_meshcat

        if self._picture is None:
            self.meshcat = start_meshcat() if self.render_mode == "human" else None
            self._picture = CellPicture(self._scene(), meshcat=self.meshcat)

    def render(self):
        """render_mode "rgb_array": the picture (480, 640, 3) uint8; "human": draw in Meshcat (returns None)."""
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() without a render_mode: make the env with render_mode='rgb_array' "
                                  "or 'human'")
            return None
        self.start_pictures()
        if self.render_mode == "human":
            self._picture.draw(self.episode_state())
            return None
        return self._picture.rgb(self.episode_state())

    def close(self) -> None:
        had_meshcat = self.meshcat is not None
        self._picture = self.meshcat = None  # a Meshcat server stops once nothing holds it
        if had_meshcat:
            # The picture's diagram sits in a reference cycle, so Python's collector would stop its Meshcat at some
            # later allocation; Drake's ~Meshcat joins a thread that logs, and with Drake's log at debug level that
            # thread waits for the GIL the joining thread holds (a deadlock). Stop it here, at close.
            import gc

            gc.collect()
        super().close()
