"""SIGINT and SIGTERM stop the CLI within about a second, whatever it is doing, and leave nothing behind.

Both signals raise `Interrupted` in the main thread (held while a vpdrake.util.critical section
runs), so every `finally` and context manager runs (temporary folders removed, worker processes ended). Python runs that handler only between
bytecodes: a long call into C++ (a render, a solver) would delay it. A watchdog thread, woken by the
signal itself through Python's wakeup fd, therefore ends the process after a grace period: it kills
the child processes, removes the pending temporaries of vpdrake.util.atomic and exits.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from vpdrake.util.atomic import pending_temporaries
from vpdrake.util.critical import defer_or_raise

SIGNALS = (signal.SIGINT, signal.SIGTERM)
GRACE_S = 0.8


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (its number in `signum`)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def interrupted_line(signum: int) -> str:
    """The one line the CLI prints when stopped."""
    return f"vpdrake: interrupted by {signal.Signals(signum).name}; stopped, no partial output left"


class _Line:
    """The interrupted line, said once by whichever thread comes first: the main thread, done with its
    clean-up, or the watchdog at the end of the grace period. A flag set after printing let both print it
    when the main thread was still printing as the grace ran out."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._said = False

    def say(self, signum: int) -> None:
        """Print the interrupted line unless it has been printed (waits while the other thread prints it)."""
        with self._lock:
            if not self._said:
                print(interrupted_line(signum), file=sys.stderr, flush=True)
                self._said = True


def kill_children(passes: int = 5) -> None:
    """Kill every process this one started (visibility workers, the HiGHS worker) and their children, pass after
    pass while any are left: the main thread runs on meanwhile and may have started another, which, its start-up
    data cut off by the exit, would print a traceback (a pool worker spawned while the first pass killed one)."""
    import psutil

    for _ in range(passes):
        children = _children()
        if not children:
            return
        for child in children:
            try:
                child.kill()
            except psutil.Error:
                pass
        psutil.wait_procs(children, timeout=1.0)


def _children() -> list:
    """This process's children and theirs (psutil.Process), now; none where psutil cannot tell."""
    import psutil

    try:
        return psutil.Process().children(recursive=True)
    except psutil.Error:
        return []


def _emergency_exit(signum: int, say: Callable[[int], None]) -> None:
    """The main thread did not stop in time: clean up from here and end the process."""
    kill_children()
    for path in pending_temporaries():
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    say(signum)
    kill_children()  # any started since the first passes (the main thread still runs)
    os._exit(128 + signum)


@contextmanager
def stop_on_signals(grace_s: float | None = GRACE_S) -> Iterator[Callable[[int], None]]:
    """Within the block, SIGINT/SIGTERM raise Interrupted; after grace_s (None: never) the watchdog ends the process.

    Yields `say(signum)`, which prints the interrupted line once: the block's code calls it when it has
    stopped, the watchdog when it ends the process, and only the first prints. The previous handlers are
    restored on exit (the CLI's main may run inside a test process).
    """
    line = _Line()
    if threading.current_thread() is not threading.main_thread():
        yield line.say
        return
    r, w = os.pipe()
    os.set_blocking(w, False)

    def raise_interrupted(signum, frame):
        defer_or_raise(Interrupted(signum))

    def watch() -> None:
        while True:
            try:
                data = os.read(r, 16)
            except OSError:
                return
            if not data:
                return  # the pipe was closed: the block ended
            hits = [b for b in data if b in SIGNALS]
            if hits and grace_s is not None:
                timer = threading.Timer(grace_s, _emergency_exit, (hits[0], line.say))
                timer.daemon = True
                timer.start()
                return

    old = {s: signal.signal(s, raise_interrupted) for s in SIGNALS}
    old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    watcher = threading.Thread(target=watch, name="vpdrake-interrupt-watchdog", daemon=True)
    watcher.start()
    try:
        yield line.say
    finally:
        signal.set_wakeup_fd(old_fd)
        for s, h in old.items():
            signal.signal(s, h)
        os.close(w)
        watcher.join(timeout=1.0)
        os.close(r)
