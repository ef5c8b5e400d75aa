"""Critical sections: code an interrupt must not cut in the middle (starting a worker process).

The CLI's signal handler calls `defer_or_raise`; inside a section the interrupt is held and raised
when the section ends, so a half-started child process never reads half its start-up data.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

_state = {"depth": 0, "held": None}


@contextlib.contextmanager
def critical_section() -> Iterator[None]:
    """Hold interrupts raised through `defer_or_raise` until the block ends, then raise the first."""
    _state["depth"] += 1
    try:
        yield
    finally:
        _state["depth"] -= 1
        held = _state["held"]
        if _state["depth"] == 0 and held is not None:
            _state["held"] = None
            raise held


def defer_or_raise(exc: BaseException) -> None:
    """Raise exc now, or, inside a critical section, when it ends."""
    if _state["depth"] == 0:
        raise exc
    if _state["held"] is None:
        _state["held"] = exc
