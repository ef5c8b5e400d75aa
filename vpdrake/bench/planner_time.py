"""The plan command's time by planner: `python -m vpdrake.bench.planner_time [--parts ...] [--rounds N]`.

Each round runs the cold `vpdrake plan PART --planner P` of every planner (greedy, generalist by default) in a
process of its own with an empty cache, one after the other, so that load beside the bench falls on both; it
prints per part the seconds of each (median over rounds), the generalist's share of greedy's and both plans'
views and coverage of the whole mesh, as docs/generalist.md's table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vpdrake.util.markdown import markdown_table

PLANNERS = ("greedy", "generalist")


def time_plan(part: str, pose: Sequence[float] | None, planner: str) -> dict:
    """One cold `vpdrake plan` in its own process and cache: seconds, views and coverage from its plan.json."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "vpdrake.cli.main", "plan", part, "--planner", planner, "--out", f"{tmp}/plan"]
        if pose is not None:
            cmd += ["--pose", *(str(v) for v in pose)]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "VPDRAKE_CACHE": f"{tmp}/cache"})
        seconds = time.perf_counter() - t0
        if r.returncode != 0:
            tail = (r.stderr.strip().splitlines() or ["no message"])[-1]
            return {"planner": planner, "seconds": seconds, "error": tail}
        plan = json.loads(Path(f"{tmp}/plan/plan.json").read_text())
    return {"planner": planner, "seconds": seconds, "views": len(plan["views"]),
            "whole": plan["coverage"]["total_area"], "reachable": plan["coverage"]["reachable"]}


def rows(parts: list[tuple[str, tuple | None]], planners: Sequence[str], rounds: int) -> list[dict]:
    """Per part: each planner's runs, round by round in turn."""
    out = []
    for part, pose in parts:
        runs: dict[str, list[dict]] = {p: [] for p in planners}
        for _ in range(rounds):
            for p in planners:
                runs[p].append(time_plan(part, pose, p))
                print(f"{Path(part).stem} {p}: {runs[p][-1]['seconds']:.0f} s", file=sys.stderr, flush=True)
        out.append({"part": Path(part).stem, "runs": runs})
    return out


def table(results: list[dict]) -> str:
    """The markdown table: seconds per planner (median), the generalist's share of greedy's, views, coverage."""
    body = []
    for r in results:
        g, p = r["runs"]["greedy"], r["runs"]["generalist"]
        if any("error" in x for x in (*g, *p)):
            body.append([r["part"], "failed", "", "", "", ""])
            continue
        gs, ps = float(np.median([x["seconds"] for x in g])), float(np.median([x["seconds"] for x in p]))
        share = float(np.median([b["seconds"] / a["seconds"] for a, b in zip(g, p)]))
        body.append([r["part"], f"{gs:.0f}", f"{ps:.0f}", f"{share:.2f}",
                     f"{g[0]['views']} / {p[0]['views']}", f"{g[0]['whole']:.3f} / {p[0]['whole']:.3f}"])
    return markdown_table(["part", "greedy s", "generalist s", "generalist / greedy", "views (greedy / generalist)",
                           "whole mesh (greedy / generalist)"], body)


def main(argv: Sequence[str] | None = None) -> int:
    from vpdrake.mesh.workpieces import SEED_MESH_POSES, seed_mesh

    p = argparse.ArgumentParser(prog="python -m vpdrake.bench.planner_time", description=__doc__.splitlines()[0])
    p.add_argument("--parts", nargs="*", default=None, help="part names or mesh files (default: abc_mesh_1_scale_4)")
    p.add_argument("--rounds", type=int, default=1, help="rounds of every planner (default 1)")
    p.add_argument("--json", default=None, help="also write the runs here")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be at least 1")
    parts = ([(name, None) for name in args.parts] if args.parts
             else [seed_mesh("abc_mesh_1_scale_4")] if "abc_mesh_1_scale_4" in SEED_MESH_POSES else [])
    results = rows(parts, PLANNERS, args.rounds)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
