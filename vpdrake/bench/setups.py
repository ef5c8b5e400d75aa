"""Multi-setup plans of the bench parts: a cold `vpdrake plan PART --setups auto` beside the one-setup plan.

`vpdrake bench --only setups` runs it and prints the docs/setups.md table: per part the setups, views, their
bound and gap, the whole surface measured against the geometric limit, the total time (robot cycles and
re-fixtures) and the plan time as a ratio to the one-setup plan's, both timed in this run.
`python -m vpdrake.bench.setups [--parts NAME|FILE ...] [--json OUT]` prints it for those parts (default: all six).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vpdrake.util.markdown import markdown_table

COLUMNS = ("part", "setups (prepared)", "views", "bound", "whole surface (one setup)", "geometric limit",
           "of the limit", "target", "total s", "plan s", "x one setup")


def _plan(part: str, pose: tuple | None, out: Path, *more: str) -> tuple[float, dict | None, str]:
    """(seconds, plan.json, error) of a cold `vpdrake plan` in its own process, with a cache of its own."""
    import os

    code = "import sys; from vpdrake.cli.main import main; sys.exit(main())"
    env = {**os.environ, "VPDRAKE_CACHE": str(out.parent / f"cache-{out.name}")}
    args = [sys.executable, "-c", code, "plan", part, "--out", str(out), *more]
    if pose is not None:
        args += ["--pose", *map(str, pose)]
    t0 = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True, timeout=7200, env=env)
    seconds = time.perf_counter() - t0
    if r.returncode != 0:
        return seconds, None, (r.stderr.strip().splitlines() or ["?"])[-1]
    return seconds, json.loads((out / "plan.json").read_text()), ""


def setup_row(part: str, pose: tuple | None, folder: Path) -> dict:
    """One part's figures: the one-setup plan, then --setups auto, each cold in its own process."""
    one_s, one, err1 = _plan(part, pose, folder / "one")
    multi_s, multi, err2 = _plan(part, pose, folder / "multi", "--setups", "auto")
    row = {"part": Path(part).stem, "one_setup_s": one_s, "setups_s": multi_s, "error": err1 or err2}
    if one is not None:
        row["one_setup_whole_surface"] = one["coverage"]["total_area"]
    if multi is not None:
        c = multi["coverage"]
        row.update(setups=len(multi["setups"]), views=multi["planner"]["views"], bound=multi["planner"]["bound"],
                   gap=multi["planner"]["gap"], whole_surface=c["whole_surface"], geometric_limit=c["geometric_limit"],
                   total_s=multi["total_s"], ratio=multi_s / one_s, prepared=multi["planner"]["setups_prepared"],
                   target=c["target"], target_met=multi["planner"]["target_met"],
                   target_reachable=multi["planner"]["target_reachable"])
    return row


def setup_figures(parts: list[tuple[str, tuple | None]]) -> dict:
    """setup_row per part; {"rows", "table"} (markdown)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (part, pose) in enumerate(parts):
            rows.append(setup_row(part, pose, Path(tmp) / str(k)))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)  # each row as it ends (a long run)
    return {"rows": rows, "table": setup_table(rows)}


def setup_table(rows: list[dict]) -> str:
    """The markdown table of setup_row's rows."""
    cells = []
    for r in rows:
        if "setups" not in r:
            cells.append((r["part"], "-", "-", "-", "-", "-", "-", "-", "-", f"{r['setups_s']:.0f}",
                          f"failed: {r['error']}"))
            continue
        one = r.get("one_setup_whole_surface")
        met = "met" if r["target_met"] else "not met" if r["target_reachable"] else "not reachable"
        cells.append((r["part"], f"{r['setups']} ({r['prepared']})", r["views"], f">= {r['bound']:.0f} ({r['gap']:.1%})",
                      f"{r['whole_surface']:.3f} ({one:.3f})" if one is not None else f"{r['whole_surface']:.3f}",
                      f"{r['geometric_limit']:.3f}", f"{r['whole_surface'] / r['geometric_limit']:.3f}",
                      f"{r['target']:.3f} {met}",
                      f"{r['total_s']:.1f}", f"{r['setups_s']:.0f}", f"{r['ratio']:.2f}"))
    return markdown_table(COLUMNS, cells)


def main(argv: list[str] | None = None) -> int:
    """`python -m vpdrake.bench.setups [--parts ...] [--json OUT]`: the table for those parts, each row as it ends."""
    from vpdrake.bench.tables import part_arguments

    args, parts = part_arguments("python -m vpdrake.bench.setups", __doc__, argv)
    res = setup_figures(parts)
    print(res["table"])
    if args.json:
        Path(args.json).write_text(json.dumps(res["rows"], indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
