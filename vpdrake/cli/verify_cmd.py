"""`vpdrake verify`: replay an exported program in the Drake cell and check it."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help="replay program.script in the cell: coverage, clearance, joint limits")
    p.add_argument("program", metavar="PROGRAM", help="programs/<name>/program.script (plan.json beside it)")
    p.add_argument("--json", default=None, metavar="OUT", help="write the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vpdrake.util.atomic import write_json_atomic
    from vpdrake.cli.progress import stage_progress
    from vpdrake.planning.verification import verify_program

    progress, close = stage_progress()
    try:
        result, doc = verify_program(args.program, progress)
    finally:
        close()
    c = result.coverage
    print(f"coverage {c['reachable']:.4f} of reachable (plan: {doc['coverage']['reachable']:.4f}), "
          f"{c['inspectable']:.4f} of inspectable, {c['total_area']:.4f} of the whole mesh")
    print(f"min clearance {result.min_clearance_m * 1000:.1f} mm, joint-limit margin {result.joint_limit_margin_rad:.3f} rad")
    for p in result.problems:
        print(f"FAILED: {p}")
    print("ok" if result.ok else "verification failed")
    if args.json:
        write_json_atomic(args.json, result.to_json())
    return 0 if result.ok else 1
