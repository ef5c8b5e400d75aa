"""How the CLI shows the library's progress reports, `progress(stage, done, total)`.

On a terminal a bar per stage while it runs; anywhere, one line per stage when it ends, with its
time. A log file or a pipe gets only those lines: no bars, no carriage returns.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

Progress = Callable[[str, int, int], None]

# What a stage counts, for its line ("3,392 views"); a stage not named here counts steps.
STAGE_UNITS = {"roll search": "view", "reachability": "view", "visibility": "view", "area basis": "view",
               "verification": "view", "view clouds": "view", "replay": "sample", "coverage": "view", "exports": "file",
               "score": "pose", "seed voxel": "pose", "train": "step", "imitation": "round"}
# Under this a rate says nothing: a visibility matrix read from the cache "renders" 6e8 views/s.
MIN_RATE_SECONDS = 1.0
# The bar without tqdm's rate, for the same reason (a first report at the end of a cached stage).
_BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}]"


def stage_line(stage: str, done: int, total: int, seconds: float) -> str:
    """One finished stage: 'vpdrake: visibility: 3,392 views in 85.3 s (39.8 views/s)'; rate only over a second."""
    if total <= 1:  # a stage reported as started and ended: its time is all there is to say
        return f"vpdrake: {stage}: {seconds:.1f} s"
    unit = STAGE_UNITS.get(stage, "step")
    text = f"vpdrake: {stage}: {done:,} {unit}{'' if done == 1 else 's'} in {seconds:.1f} s"
    if seconds >= MIN_RATE_SECONDS:
        text += f" ({done / seconds:,.1f} {unit}s/s)"
    return text


@dataclass
class _Stage:
    started: float
    bar: Any = None  # a tqdm bar, on a terminal only


def stage_progress(stream: TextIO | None = None, terminal: bool | None = None,
                   clock: Callable[[], float] = time.perf_counter) -> tuple[Progress, Callable[[], None]]:
    """A progress callback (stage, done, total) and a function closing what is still open.

    `stream` defaults to stderr; `terminal` (default: whether the stream is a terminal) draws bars.
    A stage ends when done reaches total; reported again after that, it is a new run of the stage.
    """
    out = stream if stream is not None else sys.stderr
    tty = terminal if terminal is not None else bool(getattr(out, "isatty", lambda: False)())
    open_stages: dict[str, _Stage] = {}

    def write(line: str) -> None:
        if tty:
            from tqdm import tqdm

            tqdm.write(line, file=out)  # above the bars still drawn
        else:
            out.write(line + "\n")
            out.flush()

    def update(stage: str, done: int, total: int) -> None:
        now = clock()
        st = open_stages.get(stage)
        if st is None:
            st = open_stages[stage] = _Stage(now)
            if tty and total > 1:
                from tqdm import tqdm

                st.bar = tqdm(total=total, desc=f"{stage:<12}", file=out, leave=False, bar_format=_BAR_FORMAT)
        if st.bar is not None:
            st.bar.total = total
            st.bar.n = done
            st.bar.refresh()
        if done >= total:
            if st.bar is not None:
                st.bar.close()
            del open_stages[stage]
            write(stage_line(stage, done, total, now - st.started))

    def close() -> None:
        # Stages cut short (an error, an interrupt) end without a line: the error says what happened.
        for st in open_stages.values():
            if st.bar is not None:
                st.bar.close()
        open_stages.clear()

    return update, close
