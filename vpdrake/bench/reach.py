"""Roll search before/after, per part: reachable candidates, the reachable share of the inspectable surface, views.

Run: `python -m vpdrake.bench.reach [--parts NAME ...] [--json OUT]`. For each part (the bundled four and
the seed's two meshes at its poses) it prepares the plan twice, with each surface candidate at its
nominal roll and with the roll search (vpdrake.views.roll_search), and selects the fewest views
covering 0.95 of the inspectable area both can reach and of each one's own reachable area.
"""

from __future__ import annotations

import time

import numpy as np

from vpdrake.bench.tables import part_arguments, print_header, save_rows
from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.planning.cover_plan import InfeasibleTargetError, coverable_area
from vpdrake.planning.pipeline import prepare
from vpdrake.planning.selection import plan_views

TARGET = 0.95
TIME_LIMIT_S = 20.0


def _views_for(prep, target_m2: float) -> tuple[int | None, float]:
    """Fewest pool views (ILP from greedy) covering target_m2 of the reachable area, with the proven gap."""
    w = prep.engine.samples.areas * prep.basis.reachable
    poolable = coverable_area(prep.pool_matrix, w)
    if target_m2 > poolable:
        return None, float("nan")
    try:
        cover = plan_views(prep.pool_matrix, w, target_fraction=min(1.0, target_m2 / poolable), planner="ilp",
                           time_limit=TIME_LIMIT_S)
    except InfeasibleTargetError:
        return None, float("nan")
    return len(cover.views), float(cover.gap)


def measure(name: str, pose) -> dict:
    """Both preparations of one part and their figures."""
    config, spec = CellConfig(noise=False), load_sensor_spec()
    wp = load_workpiece(name, pose=pose, table_z=config.table.top_z)
    row = {"part": wp.name}
    for key, search in (("nominal", False), ("searched", True)):
        t = time.perf_counter()
        prep = prepare(config, wp, spec, "surface", roll_search=search)
        a = prep.basis.areas_m2()
        n, gap = _views_for(prep, TARGET * a["reachable"])
        row[key] = {"candidates": len(prep.candidates), "reachable": int(prep.candidate_reasons["ok"]),
                    "reachable_share": a["reachable"] / a["inspectable"], "views_for_reachable": n, "gap": gap,
                    "reachability_s": prep.timings["reachability_s"], "visibility_s": prep.timings["visibility_s"],
                    "seconds": time.perf_counter() - t, "_prep": prep}
    # The same target for both: 0.95 of the inspectable area the nominal candidates reach.
    common = TARGET * row["nominal"]["reachable_share"] * row["nominal"]["_prep"].basis.areas_m2()["inspectable"]
    for key in ("nominal", "searched"):
        row[key]["views_for_common"], _ = _views_for(row[key].pop("_prep"), common)
    return row


def main(argv: list[str] | None = None) -> int:
    args, parts = part_arguments("python -m vpdrake.bench.reach", __doc__, argv)
    print_header(["part", "candidates", "reachable (nominal -> searched)", "reachable share of inspectable",
                  f"views for {TARGET} of the nominal reachable area", f"views for {TARGET} of own reachable (gap)",
                  "reachability s"])
    rows = []
    for n, pose in parts:  # each row as soon as it is measured: a long run that is stopped keeps its rows
        r = measure(n, pose)
        rows.append(r)
        a, b = r["nominal"], r["searched"]
        print(f"| {r['part']} | {a['candidates']} | {a['reachable']} -> {b['reachable']} | "
              f"{a['reachable_share']:.1%} -> {b['reachable_share']:.1%} | {a['views_for_common']} -> "
              f"{b['views_for_common']} | {a['views_for_reachable']} ({a['gap']:.1%}) -> {b['views_for_reachable']} "
              f"({b['gap']:.1%}) | {a['reachability_s']:.1f} -> {b['reachability_s']:.1f} |", flush=True)
    save_rows(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
