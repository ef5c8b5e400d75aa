"""`vpdrake` command line: parses, loads, calls the library, writes; errors become one line and exit 2."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
from collections.abc import Callable, Sequence

from vpdrake import __version__
from vpdrake.cli.escape import printable
from vpdrake.cli.interrupts import GRACE_S, Interrupted, stop_on_signals
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.extras import extra_of, install_line, require


# Commands that only read bundled data; every other one may read and write the cache.
_NO_CACHE = ("workpieces",)
# Commands whose own interrupt handling takes its time (training saves a checkpoint to resume from).
_NO_WATCHDOG = ("train",)
# The optional extras (vpdrake.util.extras) a command needs; --ray and a learned --planner add theirs.
_COMMAND_EXTRAS = {"train": ("rl",), "evaluate": ("rl",), "sweep": ("rl",), "dataset": ("dataset",)}
_CLASSICAL_PLANNERS = (None, "greedy", "ilp")


class _OneLineFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"vpdrake: {record.levelname.lower()}: {printable(record.getMessage())}"


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (what is wrong, where to look) and exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {printable(message)} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, one subcommand per module in vpdrake.cli."""
    from vpdrake.cli import (batch_cmd, bench_cmd, cell_cmd, dataset_cmd, plan_cmd, robots_cmd, score_cmd, sweep_cmd,
                             train_cmd, verify_cmd, workpieces_cmd)

    parser = _OneLineParser(
        prog="vpdrake",
        description="View planning for robot-held 3D inspection: a robot arm + Ensenso N35 cell in Drake.",
    )
    parser.add_argument("-V", "--version", action="version", version=f"vpdrake {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log debug messages, Drake's info messages among them")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in (workpieces_cmd, robots_cmd, cell_cmd, score_cmd, plan_cmd, verify_cmd, batch_cmd, train_cmd, sweep_cmd,
                   bench_cmd, dataset_cmd):
        module.register(sub)
    return parser


def _drake_log_level(verbose: bool) -> None:
    """Drake's C++ info chatter ("Allocating contexts ...", "Meshcat listening ...") only with -v.

    pydrake ties its C++ log threshold to the "drake" logger's level from its import on, and does not
    read a level set before: so it is imported first, then the level set.
    """
    import pydrake.common  # noqa: F401

    logging.getLogger("drake").setLevel(logging.DEBUG if verbose else logging.WARNING)


def needed_extras(args: argparse.Namespace) -> list[tuple[str, str]]:
    """(extra, what needs it) for the parsed command, in the order they are checked."""
    command = f"vpdrake {args.command}"
    needed = [(extra, command) for extra in _COMMAND_EXTRAS.get(args.command, ())]
    planner = getattr(args, "planner", None)
    if planner not in _CLASSICAL_PLANNERS and not needed:
        needed.append(("rl", f"{command} --planner {planner}"))  # a trained model or the generalist
    if getattr(args, "ray", False):
        needed.append(("ray", f"{command} --ray"))
    return needed


def check_extras(args: argparse.Namespace) -> None:
    """Refuse, in one line and before any work, a command whose optional extra is not installed."""
    for extra, what in needed_extras(args):
        require(extra, what)


def interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt among exc's causes and contexts, if any."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _interrupted(e: KeyboardInterrupt, say: Callable[[int], None]) -> int:
    """Say the one interrupted line; the exit status 128 + the signal."""
    signum = e.signum if isinstance(e, Interrupted) else signal.SIGINT
    say(signum)
    return 128 + signum


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `vpdrake` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_OneLineFormatter())
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING, handlers=[handler], force=True)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        grace = None if args.command in _NO_WATCHDOG else GRACE_S
        with stop_on_signals(grace_s=grace) as say:
            try:
                check_extras(args)
                if args.command not in _NO_CACHE:  # every command but `workpieces` runs Drake
                    from vpdrake.cli.checks import check_cache_folder

                    _drake_log_level(args.verbose)
                    check_cache_folder()
                return int(args.func(args) or 0)
            except Exception as e:
                # An interrupt inside a C extension's start-up (pybind11's "initialization failed") or a
                # library call surfaces as another exception caused by it: it is still the interrupt.
                cause = interrupt_behind(e)
                if cause is None:
                    raise
                return _interrupted(cause, say)
            except KeyboardInterrupt as e:
                return _interrupted(e, say)
    except VpdrakeError as e:
        print(f"vpdrake: error: {printable(e)}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        # A path the up-front check did not foresee reached an optional extra: still one line.
        extra = extra_of(e.name or "")
        if extra is None:
            raise
        print(f"vpdrake: error: {install_line(extra, f'vpdrake {args.command}', [e.name])}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader stopped reading (`vpdrake workpieces --json | head`): nothing to report. Python's
        # own flush at exit would fail again, so stdout goes to devnull (the recipe in the signal docs).
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as e:
        # What the up-front checks could not foresee (a disk filling up, a folder removed under us).
        where = f"{e.filename}: " if e.filename else ""
        print(f"vpdrake: error: {printable(where)}{printable(e.strerror or e)}; check the path, its permissions "
              "and free space", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
