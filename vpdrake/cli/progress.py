"""Progress bars for the CLI (the library reports progress through callbacks)."""

from __future__ import annotations

from collections.abc import Callable

from tqdm import tqdm


def stage_progress() -> tuple[Callable[[str, int, int], None], Callable[[], None]]:
    """A callback (stage, done, total) drawing one tqdm bar per stage, and a function closing them."""
    bars: dict[str, tqdm] = {}

    def update(stage: str, done: int, total: int) -> None:
        bar = bars.get(stage)
        if bar is None:
            bar = bars[stage] = tqdm(total=total, desc=f"{stage:<12}", unit="view", leave=False)
        bar.n = done
        bar.refresh()

    def close() -> None:
        for bar in bars.values():
            bar.close()

    return update, close
