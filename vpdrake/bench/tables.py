"""What the per-part bench scripts share: their arguments, the machine line, a markdown header, rows, the JSON file."""

from __future__ import annotations

import argparse
import os
import platform
from collections.abc import Callable, Sequence
from pathlib import Path


def bench_parts(quick: bool) -> list[tuple[str, tuple | None]]:
    """The bundled parts, and the seed's two meshes at its poses where they are present."""
    from vpdrake.mesh.workpieces import bundled_names, comparison_parts

    if quick:
        return [("flange", None)]
    bundled = set(bundled_names())
    return [(name, pose) for name, pose in comparison_parts() if name in bundled or Path(name).is_file()]


def part_arguments(prog: str, doc: str, argv: Sequence[str] | None,
                   more: Callable[[argparse.ArgumentParser], None] | None = None
                   ) -> tuple[argparse.Namespace, list[tuple[str, tuple | None]]]:
    """Parse `--parts NAME|FILE ...` (default: the six bench parts), `--json OUT` and `more`'s options."""
    p = argparse.ArgumentParser(prog=prog, description=doc.splitlines()[0])
    p.add_argument("--parts", nargs="*", default=None, help="part names or mesh files (default: all six)")
    p.add_argument("--json", default=None, metavar="OUT")
    if more:
        more(p)
    args = p.parse_args(argv)
    known = {Path(str(name)).stem: (name, pose) for name, pose in bench_parts(quick=False)}
    if not args.parts:
        return args, list(known.values())
    # A bench part named again (its name, or the seed mesh's path) is that part, at its pose.
    return args, [known.get(Path(n).stem, (n, None)) for n in args.parts]


def print_header(columns: Sequence[str]) -> None:
    """The machine, then a markdown table's header (printed at once: rows follow as they are measured)."""
    from vpdrake.util.markdown import table_header

    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores")
    print(table_header(columns), flush=True)


def save_rows(path: str | None, rows: list[dict]) -> None:
    """The measured rows as JSON at `path` (atomic), where one was given."""
    if path:
        from vpdrake.util.atomic import write_json_atomic

        write_json_atomic(path, rows)
