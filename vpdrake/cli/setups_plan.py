"""`vpdrake plan PART --setups auto|N|FILE`: one plan over several placements of the part, its folder and summary."""

from __future__ import annotations

import argparse
import gc
from pathlib import Path

from vpdrake.cli.escape import printable
from vpdrake.planning.time_budget import TimeBudget
from vpdrake.util.errors import VpdrakeError

MAX_AUTO_SETUPS = 3  # the part as given and its two most likely other resting faces


def parse_setups(value: str) -> tuple[str, int | None, Path | None]:
    """("auto", None, None), ("count", N, None) or ("file", None, path) for --setups; VpdrakeError otherwise."""
    if value == "auto":
        return "auto", None, None
    if value.isdigit():
        n = int(value)
        if not 1 <= n <= 6:
            raise VpdrakeError(f"--setups {value}: give 1 to 6 setups, auto, or a setups.yaml")
        return "count", n, None
    path = Path(value)
    if not path.is_file():
        raise VpdrakeError(f"--setups {value!r}: not auto, a number of setups or an existing setups.yaml")
    return "file", None, path


def plan_over_setups(args: argparse.Namespace, config, workpiece, spec, out: Path, coverage: float | None,
                     policy) -> int:
    """Plan the part over its setups, write the folder, print the summary; exit status."""
    from vpdrake.cli.progress import stage_progress
    from vpdrake.exports.setup_files import SHEET, write_setup_outputs
    from vpdrake.setups import candidate_setups, load_setups_file
    from vpdrake.setups.multi import plan_setups

    turntable = getattr(args, "turntable", False)
    # --turntable alone: the part as given, one fixture on the table.
    kind, count, path = parse_setups(args.setups) if args.setups is not None else ("given", 1, None)
    flag = "--setups" if args.setups is not None else "--turntable"
    if turntable:
        from vpdrake.setups.turntable import require_turntable

        require_turntable(config)
    if policy is not None or args.planner not in ("greedy", "ilp"):
        raise VpdrakeError(f"{flag} plans with greedy or ilp; a policy or the generalist plans one setup")
    if args.views is not None:
        raise VpdrakeError(f"{flag} plans the fewest views reaching --coverage; --views does not apply")
    if kind == "file":
        candidates = load_setups_file(path, workpiece, config.table.top_z)
    elif kind == "given":
        candidates = candidate_setups(workpiece, config.table.top_z, 1)
    else:
        candidates = candidate_setups(workpiece, config.table.top_z, max(MAX_AUTO_SETUPS, count or 0))
    progress, close = stage_progress()
    try:
        mplan = plan_setups(config, workpiece, spec, candidates, count=count, coverage=coverage or 0.95,
                            planner=args.planner, budget=TimeBudget(args.time_limit), setup_change_s=config.setup_change_s,
                            search_yaw=kind != "file", strict=kind == "file", progress=progress, turntable=turntable,
                            target_of="geometric_limit" if kind == "auto" else "reachable_union")
        failed = [(k, name) for k, sp in enumerate(mplan.setups, 1) for name, ok in sp.plan.verified.items() if not ok]
        if failed:
            raise VpdrakeError(f"setup {failed[0][0]} failed verification ({failed[0][1]}); no program written")
        # Drake's Meshcat (each setup's review page builds one) must be destroyed on the thread that made it;
        # one left in a reference cycle would be freed by whichever thread's allocation runs the collector (the
        # progress printer's): collected in this thread once the outputs are written.
        gc.disable()
        if turntable:
            from vpdrake.setups.turntable_files import write_turntable_outputs

            files = write_turntable_outputs(out, mplan, workpiece, spec, config, planner=args.planner,
                                            progress=progress)
        else:
            files = write_setup_outputs(out, mplan, workpiece, spec, config, planner=args.planner, progress=progress)
    finally:
        close()
        gc.enable()
        gc.collect()
    c = mplan.coverage
    print(f"setups: {len(mplan.fixtures)} of {mplan.considered} placed ({len(mplan.refused)} refused); views: "
          f"{mplan.views} (>= {mplan.bound:.0f} for these setups); whole surface {c['whole_surface']:.4f} measured, "
          f"geometric limit {c['geometric_limit']:.4f}, reachable over the setups {c['reachable_union']:.4f}")
    of = "the geometric limit" if mplan.target_of == "geometric_limit" else "what the setups reach"
    print(f"target {coverage or 0.95:g} of {of} ({c['target']:.4f} of the whole part): " +
          ("met" if mplan.target_met else f"NOT met, {c['whole_surface']:.4f} measured" +
           ("" if mplan.target_reachable else f": no {'<= ' if kind == 'auto' else ''}{len(mplan.fixtures)} "
            f"of the {mplan.considered} setups reach it; the plan takes what they reach")))
    for k, groups in enumerate(mplan.fixtures, start=1):
        for sp in groups:
            at = "" if sp.angle_deg is None else f", turntable at {sp.angle_deg:g} deg"
            print(f"setup {k} ({sp.setup.source}{at}): {len(sp.plan.views)} views, cycle {sp.plan.path.duration:.1f} s, "
                  f"coverage {sp.plan.coverage['total_area']:.4f} of the whole part alone")
    for s, why in mplan.refused:
        print(f"refused: {s.source}: {printable(why)}")
    for _, why in mplan.dropped_angles:
        print(f"turntable: {printable(why)}")
    turns = f" + {mplan.turntable_s:.1f} s of table turns" if turntable else ""
    print(f"total {mplan.total_s:.1f} s (robot cycles{turns} + {mplan.setup_change_s:g} s per re-fixture); how to "
          f"place the part: {printable(str(out / SHEET))}")
    print(f"wrote {len(files)} files under {printable(str(out))}")
    return 0
