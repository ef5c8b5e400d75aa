"""`vpdrake robots`: the bundled arms as a table, or as JSON with --json (stdout, or --json OUT)."""

from __future__ import annotations

import argparse
import math

from vpdrake.cli.json_out import add_json_argument, json_output

from vpdrake.robot import DEFAULT_ROBOT, load_robot, robot_names


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robots", help="list the bundled robot arms (for --robot and cell.yaml's robot:)")
    add_json_argument(p, "them (per arm its name, label, maker, controller, joints, reach (m), payload (kg), joint "
                         "limits (rad), speed (rad/s) and acceleration (rad/s^2) limits, home, URDF, source)", bare=True)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robots = [load_robot(name) for name in robot_names()]
    if args.json:
        with json_output(args.json) as sink:
            sink.write([{**r.summary(), "default": r.name == DEFAULT_ROBOT} for r in robots])
        return 0
    rows = [(r.name + (" *" if r.name == DEFAULT_ROBOT else ""), r.label, r.maker, r.controller, f"{r.reach_m:.2f}",
             f"{r.payload_kg:.1f}", " ".join(f"{math.degrees(v):.0f}" for v in r.v_max)) for r in robots]
    head = ("name", "model", "maker", "controller", "reach m", "payload kg", "max joint speeds deg/s")
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    for row in (head, *rows):
        print("  ".join(str(x).ljust(w) if i not in (4, 5) else str(x).rjust(w)
                        for i, (x, w) in enumerate(zip(row, widths))).rstrip())
    print("* default robot")
    return 0
