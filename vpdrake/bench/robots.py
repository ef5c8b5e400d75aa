"""Every bundled arm on one part: a cold `vpdrake plan --robot R`, then `vpdrake verify` of its program.

`vpdrake bench --only robots` runs it and prints the docs/robots.md table (robot, controller, reachable
share, views, coverage, cycle by that controller's own timing, verify's verdict, seconds).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vpdrake.util.markdown import markdown_table

COLUMNS = ("robot", "controller", "reachable share", "views", "coverage of reachable", "cycle s", "verify",
           "plan s")


def _cli(*args: str, timeout: float) -> subprocess.CompletedProcess:
    """`vpdrake ARGS` in a fresh process (its own cold start)."""
    code = "import sys; from vpdrake.cli.main import main; sys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=timeout)


def robot_row(robot: str, part: str, folder: Path, timeout: float = 1800.0) -> dict:
    """Plan `part` with `robot` into folder/robot and verify it: the figures of plan.json and the verdict."""
    from vpdrake.controllers import load_controller
    from vpdrake.robot import load_robot

    out = folder / robot
    t0 = time.perf_counter()
    r = _cli("plan", part, "--robot", robot, "--out", str(out), timeout=timeout)
    seconds = time.perf_counter() - t0
    row = {"robot": robot, "controller": load_robot(robot).controller, "plan_s": seconds, "ok": r.returncode == 0}
    if r.returncode != 0:
        row["error"] = (r.stderr.strip().splitlines() or ["?"])[-1]
        return row
    doc = json.loads((out / "plan.json").read_text())
    cov = doc["coverage"]
    main = load_controller(row["controller"]).program_files[0]
    v = _cli("verify", str(out / main), timeout=timeout)
    row.update(views=len(doc["views"]), reachable_share=cov["inspectable"] / cov["reachable"],
               coverage_reachable=cov["reachable"], cycle_s=doc["cycle"]["total_s"], verified=v.returncode == 0)
    return row


def robot_figures(part: str = "bracket", names: list[str] | None = None) -> dict:
    """robot_row for every bundled arm (or those `names`); {"part", "rows", "table"} (the table in markdown)."""
    from vpdrake.robot import robot_names

    with tempfile.TemporaryDirectory() as tmp:
        rows = [robot_row(name, part, Path(tmp)) for name in (names or robot_names())]
    cells = []
    for r in rows:
        if not r["ok"]:
            cells.append((r["robot"], r["controller"], "-", "-", "-", "-", f"plan failed: {r['error']}",
                          f"{r['plan_s']:.0f}"))
            continue
        cells.append((r["robot"], r["controller"], f"{r['reachable_share']:.3f}", r["views"],
                      f"{r['coverage_reachable']:.4f}", f"{r['cycle_s']:.2f}", "ok" if r["verified"] else "FAILED",
                      f"{r['plan_s']:.0f}"))
    return {"part": part, "rows": rows, "table": markdown_table(COLUMNS, cells)}


def main(argv: list[str] | None = None) -> int:
    """`python -m vpdrake.bench.robots [NAME ...]`: the table for those bundled arms (default: all)."""
    import argparse

    from vpdrake.robot import robot_names

    parser = argparse.ArgumentParser(prog="python -m vpdrake.bench.robots", description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME", help="bundled arms (default: every one)")
    parser.add_argument("--part", default="bracket", help="the part to plan (default bracket)")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(robot_names()))
    if unknown:
        print(f"unknown robot {unknown[0]!r}: bundled robots are {', '.join(robot_names())}", file=sys.stderr)
        return 2
    print(robot_figures(args.part, args.names or None)["table"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
