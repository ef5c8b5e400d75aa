"""Where a command's `--json OUT` goes: a file (written atomically) or, for `-`, stdout.

With `--json -` stdout carries the JSON document alone, so that `vpdrake verify P --json - | jq` reads it:
the command's own lines go to stderr while it runs (Python's prints and anything a library or helper
process writes to file descriptor 1), and the document is written to stdout once the command has
succeeded. A command that fails writes no JSON at all: no half-written file, no partial document.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

STDOUT = "-"  # the `--json` value that means stdout


def add_json_argument(parser: argparse.ArgumentParser, what: str = "the result", bare: bool = False) -> None:
    """--json OUT|- on a command's parser; bare: `--json` alone means stdout (plan)."""
    extra = {"nargs": "?", "const": STDOUT} if bare else {}
    parser.add_argument("--json", default=None, metavar="OUT|-", **extra,
                        help=f"write {what} as JSON to OUT, or to stdout with -{' or alone' if bare else ''} "
                             "(the command's lines then go to stderr)")


def is_stdout(target: str | Path | None) -> bool:
    """target names stdout (`-`)."""
    return target is not None and str(target) == STDOUT


def json_text(data: Any) -> str:
    """The text every vpdrake JSON output has: indented by 2, one trailing newline."""
    return json.dumps(data, indent=2) + "\n"


def check_json_target(target: str | Path | None, option: str = "--json") -> None:
    """Refuse (VpdrakeError) an output file that cannot be written, before any work; `-` and None pass."""
    from vpdrake.cli.checks import check_output_file

    if target is not None and not is_stdout(target):
        check_output_file(target, option)


class JsonSink:
    """One command's JSON output: `write` sends a document to the file now, or to stdout when the command ends."""

    def __init__(self, target: str | Path | None) -> None:
        self.target = target
        self._pending: str | None = None

    def write(self, data: Any) -> None:
        """Write the document (a file: atomically, now; stdout: once the command has succeeded)."""
        self.write_text(json_text(data))

    def write_text(self, text: str) -> None:
        """Write a JSON document's text as it is (a file vpdrake wrote, copied byte for byte)."""
        from vpdrake.util.atomic import write_text_atomic

        if self.target is None:
            return
        if is_stdout(self.target):
            self._pending = text
        else:
            write_text_atomic(self.target, text)

    def write_file(self, path: str | Path) -> None:
        """Write the JSON file at path (plan.json) as the output."""
        self.write_text(Path(path).read_text(encoding="utf-8"))


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Everything written to stdout inside goes to stderr: Python's sys.stdout and file descriptor 1 both."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no file descriptor 1 at all: only Python's stream can be redirected
        saved = None
    if saved is not None:
        os.dup2(2, 1)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stderr.flush()
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)


@contextlib.contextmanager
def json_output(target: str | Path | None, option: str = "--json") -> Iterator[JsonSink]:
    """The command's JSON sink, target checked first; for `-` its lines go to stderr and the document to stdout."""
    check_json_target(target, option)
    sink = JsonSink(target)
    if not is_stdout(target):
        yield sink
        return
    out = sys.stdout  # the stream the document goes to (a test's capture, else file descriptor 1)
    with _stdout_to_stderr():
        yield sink
    if sink._pending is not None:
        out.write(sink._pending)
        out.flush()

