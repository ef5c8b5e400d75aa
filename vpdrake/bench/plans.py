"""The README's plan-quality table: `vpdrake plan` per part as a user runs it, cold, with what it proved and cost.

Run: `python -m vpdrake.bench.plans [--parts NAME|FILE ...] [--refine-views N] [--json OUT]` (`--refine-views`:
passed to each command, e.g. 0 for the plans without views around the first plan's). For each part (the bundled four and
the seed's two meshes at its poses) it runs the `vpdrake` command in a fresh process with an empty cache
and reads its plan.json: views for 0.95 of the reachable area, the proven lower bound, the gap and how
it was proven, the reachable share of the inspectable surface, the wall time of the whole command
(imports, exports and verification included), its peak memory and the program's cycle time. Each row is
printed as soon as it is measured.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vpdrake.bench.tables import part_arguments, print_header, save_rows


def plan_row(part: str, pose: tuple | None, more: tuple[str, ...] = ()) -> dict:
    """One cold `vpdrake plan` of `part` (with `more` arguments): plan.json's figures, the command's wall seconds
    and peak RSS (MB)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        cmd = [sys.executable, "-m", "vpdrake.cli.main", "plan", part, "--out", str(out), *more]
        if pose is not None:
            cmd += ["--pose", *map(str, pose)]
        env = {**os.environ, "VPDRAKE_CACHE": str(Path(tmp) / "cache")}
        log = Path(tmp) / "stderr.txt"
        t0 = time.perf_counter()
        # Output to a file, not a pipe: nothing reads a pipe while wait4 waits, and a full one would block the run.
        with open(log, "w") as err_file:
            proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err_file)
            _, status, usage = os.wait4(proc.pid, 0)  # its own rusage: the peak memory of this run alone
        seconds = time.perf_counter() - t0
        code = proc.returncode = os.waitstatus_to_exitcode(status)
        if code != 0:
            raise RuntimeError(f"vpdrake plan {part} failed ({code}): {log.read_text().strip().splitlines()[-1:]}")
        doc = json.loads((out / "plan.json").read_text())
    w = doc["workpiece"]
    return {"part": w["name"], "views": len(doc["views"]), "bound": doc["planner"]["bound"],
            "gap": doc["planner"]["gap"], "method": doc["planner"]["method"],
            "reachable_share": w["reachable_area_m2"] / w["inspectable_area_m2"],
            "coverage_of_reachable": doc["coverage"]["reachable"], "seconds": seconds,
            "peak_rss_mb": usage.ru_maxrss / 1024, "cycle_s": doc["cycle"]["total_s"],
            "candidates": doc["candidates"]["count"], "timings_s": doc["timings_s"]}


def main(argv: list[str] | None = None) -> int:
    args, parts = part_arguments("python -m vpdrake.bench.plans", __doc__, argv, lambda p: p.add_argument(
        "--refine-views", type=int, default=None, metavar="N", help="vpdrake plan's --refine-views (default: its own)"))
    more = () if args.refine_views is None else ("--refine-views", str(args.refine_views))
    print_header(["part", "candidates", "views (0.95 of reachable)", "proven bound", "gap", "method", "reachable share",
                  "plan s (cold)", "peak MB", "cycle s"])
    rows = []
    for part, pose in parts:
        r = plan_row(str(part), pose, more)
        rows.append(r)
        print(f"| {r['part']} | {r['candidates']:,} | {r['views']} | {r['bound']:g} | {r['gap']:.1%} | {r['method']} "
              f"| {r['reachable_share']:.1%} | {r['seconds']:.0f} | {r['peak_rss_mb']:,.0f} | {r['cycle_s']:.1f} |",
              flush=True)
    save_rows(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
