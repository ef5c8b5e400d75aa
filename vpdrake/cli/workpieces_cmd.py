"""`vpdrake workpieces`: the bundled parts as a table."""

from __future__ import annotations

import argparse

from vpdrake.mesh.workpieces import default_workpiece_name, list_workpieces, workpiece_summary


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("workpieces", help="list the bundled workpieces")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    default = default_workpiece_name()
    rows = [workpiece_summary(wp) for wp in list_workpieces()]
    print(f"{'name':<18} {'extents x y z (m)':<22} {'area m2':>8} {'triangles':>9}  default pose (x y z r p y)")
    for r in rows:
        ext = " x ".join(f"{v:.3f}" for v in r["extents"])
        pose = " ".join(f"{v:g}" for v in r["pose_xyzrpy"])
        mark = " *" if r["name"] == default else ""
        print(f"{r['name'] + mark:<18} {ext:<22} {r['area_m2']:>8.4f} {r['triangles']:>9}  {pose}")
    print("* default workpiece")
    return 0
