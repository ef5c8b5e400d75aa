"""`vpdrake score`: coverage of a given pose list (a hand-taught program), per pose and cumulative."""

from __future__ import annotations

import argparse

from vpdrake.cli.common import add_cell_args, add_workpiece_args, load_setup, with_build_estimate
from vpdrake.cli.escape import printable
from vpdrake.cli.json_out import add_json_argument, is_stdout, json_output


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("score", help="coverage and reachability of a pose list (CSV x,y,z,qx,qy,qz,qw)")
    add_workpiece_args(p)
    add_cell_args(p)
    p.add_argument("--poses", required=True, metavar="FILE.csv",
                   help="sensor optical frames in the world, x,y,z,qx,qy,qz,qw (+z along the optical axis)")
    p.add_argument("--convention", choices=("optical", "seed"), default="optical",
                   help="seed: the file's frames have +x out of the lens (the seed's files)")
    add_json_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vpdrake.cli.progress import stage_progress
    from vpdrake.coverage.scoring import score_poses
    from vpdrake.views.poses_csv import read_poses_csv
    from vpdrake.planning.pipeline import prepare

    poses = read_poses_csv(args.poses, convention=args.convention)
    with json_output(args.json) as sink:
        config, workpiece, spec = load_setup(args)
        progress, close = stage_progress()
        progress = with_build_estimate(progress, len(workpiece.mesh.faces))
        try:
            prep = prepare(config, workpiece, spec, "surface", progress=progress)
            result = score_poses(prep.engine, prep.basis, poses, prep.checker.check_many(poses), progress=progress)
        finally:
            close()
        print(f"{'pose':>4} {'reach':<13} {'gain':>7} {'reachable':>9} {'inspect.':>8} {'total':>7}")
        for p in result.poses:
            c = p.coverage
            print(f"{p.index:>4} {p.reason:<13} {p.gain:>7.4f} {c['reachable']:>9.4f} {c['inspectable']:>8.4f} "
                  f"{c['total_area']:>7.4f}")
        a, c = result.areas, result.coverage
        print(f"areas (m2): whole {a['total_area']:.4f}, inspectable {a['inspectable']:.4f}, "
              f"measurable {a['measurable']:.4f}, reachable {a['reachable']:.4f}")
        print(f"coverage: {c['reachable']:.4f} of reachable, {c['measurable']:.4f} of measurable, "
              f"{c['inspectable']:.4f} of inspectable, {c['total_area']:.4f} of the whole mesh (seed's normalisation); "
              f"seed voxel method {c['seed_voxel']:.4f}")
        sink.write(result.to_json())
        if args.json and not is_stdout(args.json):
            print(f"wrote {printable(args.json)}")
    return 0
