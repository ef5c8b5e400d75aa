"""Named slices of a flat observation vector (`env.unwrapped.observation_layout`)."""

from __future__ import annotations

from collections.abc import Iterable


def observation_layout(parts: Iterable[tuple[str, int]]) -> dict[str, slice]:
    """Consecutive slices, one per (name, size) in order: {name: slice(start, start + size)}."""
    layout, start = {}, 0
    for name, size in parts:
        if name in layout or size < 0:
            raise ValueError(f"observation part {name!r} (size {size}) is repeated or negative")
        layout[name] = slice(start, start + int(size))
        start += int(size)
    return layout
