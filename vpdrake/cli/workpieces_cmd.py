"""`vpdrake workpieces`: the bundled parts as a table, or as JSON with --json (stdout, or --json OUT)."""

from __future__ import annotations

import argparse

from vpdrake.cli.json_out import add_json_argument, json_output

from vpdrake.mesh.workpieces import catalog, default_workpiece_name, list_workpieces, workpiece_summary


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("workpieces", help="list the bundled workpieces")
    add_json_argument(p, "the catalogue (per part its name, file, description, extents (m), area (m2), triangles, "
                         "default pose, watertight, bodies and whether it is the default)", bare=True)
    p.set_defaults(func=run)


def catalogue_rows() -> list[dict]:
    """One row per bundled part, in catalogue order: its summary, catalogue file and description, default flag."""
    default = default_workpiece_name()
    entries = {e["name"]: e for e in catalog()}
    return [{**workpiece_summary(wp), "file": entries[wp.name]["file"],
             "description": entries[wp.name]["description"], "default": wp.name == default}
            for wp in list_workpieces()]


def run(args: argparse.Namespace) -> int:
    if args.json:
        with json_output(args.json) as sink:  # a file is checked before the catalogue is read
            sink.write(catalogue_rows())
        return 0
    rows = catalogue_rows()
    print(f"{'name':<18} {'extents x y z (m)':<22} {'area m2':>8} {'triangles':>9}  default pose (x y z r p y)")
    for r in rows:
        ext = " x ".join(f"{v:.3f}" for v in r["extents"])
        pose = " ".join(f"{v:g}" for v in r["pose_xyzrpy"])
        mark = " *" if r["default"] else ""
        print(f"{r['name'] + mark:<18} {ext:<22} {r['area_m2']:>8.4f} {r['triangles']:>9}  {pose}")
    print("* default workpiece")
    return 0
