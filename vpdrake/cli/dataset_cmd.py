"""`vpdrake dataset build`: generated training parts for the generalist view planner."""

from __future__ import annotations

import argparse
from pathlib import Path

from vpdrake.cli.common import non_negative_int, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="training data for the generalist planner (generated parts)")
    dsub = p.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)
    b = dsub.add_parser("build", help="generate, place and render N parts into DIR (resumes an interrupted build)")
    b.add_argument("--parts", type=positive_int, required=True, metavar="N", help="number of parts")
    b.add_argument("--seed", type=non_negative_int, default=0, help="generator seed (default 0)")
    b.add_argument("--out", required=True, metavar="DIR", help="dataset folder")
    b.add_argument("--cell", default=None, metavar="FILE", help="cell description YAML (default: the seed's cell)")
    b.add_argument("--sensor", default=None, metavar="FILE", help="sensor description YAML (default: Ensenso N35)")
    b.add_argument("--camera", choices=("stereo", "single"), default=None, help="camera model (default stereo)")
    b.add_argument("--ray", action="store_true",
                   help="one Ray task per part (the cluster at RAY_ADDRESS, else a local instance)")
    b.set_defaults(func=run_build)


def run_build(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tqdm import tqdm

    from vpdrake.cell.config import CellConfig, load_cell_config
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.rl.dataset import build_dataset

    config = load_cell_config(args.cell) if args.cell else CellConfig()
    if args.camera:
        config = replace(config, camera_model=args.camera)
    spec = load_sensor_spec(args.sensor or config.sensor_file, config.sensor_mount)
    bar = tqdm(total=args.parts, desc="parts", unit="part")

    def progress(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    try:
        if args.ray:
            from vpdrake.rl.dataset_ray import build_dataset_ray
            from vpdrake.util.cluster import ray_cluster

            with ray_cluster():
                index = build_dataset_ray(Path(args.out), args.parts, args.seed, config, spec, progress)
        else:
            index = build_dataset(Path(args.out), args.parts, args.seed, config, spec, progress)
    finally:
        bar.close()
    print(f"dataset {args.out}: {len(index['parts'])} parts (seed {args.seed}); held out: {', '.join(index['held_out'])}")
    return 0
