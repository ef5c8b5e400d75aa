"""The default plan's proven gap per part, on saved instances (#16): views, bound, gap, method, seconds.

Run `python -m vpdrake.bench.cover_gap save DIR [--parts NAME ...]` once: `prepare()` on each part of `bench_parts` (the
bundled four and the seed's meshes at their poses) and DIR/NAME.npz with its pool matrix, the reachable
sample areas and the target fraction that `vpdrake plan` (--coverage 0.95) hands `plan_views`. Then
`python -m vpdrake.bench.cover_gap run DIR [--time-limit S] [--parts NAME ...]` plans each saved instance in turn,
in this one process, and prints a line per part with the load average when it ended.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from vpdrake.bench.tables import bench_parts
from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.planning.cover_plan import coverable_area
from vpdrake.planning.pipeline import prepare
from vpdrake.planning.selection import plan_views

COVERAGE = 0.95  # the CLI's default --coverage, of the reachable area


def save(folder: Path, names: list[str]) -> None:
    """Prepare each bench part (or those of `names`) once and save its instance as folder/NAME.npz."""
    folder.mkdir(parents=True, exist_ok=True)
    config = CellConfig()
    for part, pose in bench_parts(quick=False):
        if names and Path(part).stem not in names:
            continue
        workpiece = load_workpiece(part, pose=pose if pose is not None else config.workpiece_pose,
                                   table_z=config.table.top_z)
        prep = prepare(config, workpiece, load_sensor_spec(config.sensor_file, config.sensor_mount))
        A = sp.csc_matrix(prep.pool_matrix)
        w = prep.engine.samples.areas * prep.basis.reachable
        fraction = min(1.0, COVERAGE * prep.basis.areas_m2()["reachable"] / coverable_area(A, w))
        name = Path(part).stem
        np.savez(folder / f"{name}.npz", indptr=A.indptr, indices=A.indices, shape=np.array(A.shape), w=w,
                 fraction=fraction)
        print(f"{name}: {A.shape[0]} x {A.shape[1]}, {A.nnz} nonzeros, target fraction {fraction:.6f}", flush=True)


def load(path: Path) -> tuple[sp.csc_matrix, np.ndarray, float]:
    """(pool matrix, reachable sample areas, target fraction) of a saved instance."""
    z = np.load(path)
    A = sp.csc_matrix((np.ones(len(z["indices"]), dtype=bool), z["indices"], z["indptr"]), shape=tuple(z["shape"]))
    return A, z["w"], float(z["fraction"])


def run(folder: Path, seconds: float, names: list[str]) -> None:
    """Plan each saved instance (all in folder, or `names`) with the given time limit; a line per part."""
    paths = [folder / f"{n}.npz" for n in names] if names else sorted(folder.glob("*.npz"))
    for path in paths:
        A, w, fraction = load(path)
        t0 = time.perf_counter()
        plan = plan_views(A, w, target_fraction=fraction, time_limit=seconds)
        print(f"{path.stem}: {len(plan.views)} views >= {plan.bound:g}, gap {100 * plan.gap:.1f} %, "
              f"{plan.bound_method}, {time.perf_counter() - t0:.1f} s (load {os.getloadavg()[0]:.1f})", flush=True)


def main() -> None:
    """`save DIR [--parts NAME ...]` or `run DIR [--time-limit S] [--parts NAME ...]`."""
    p = argparse.ArgumentParser(prog="python -m vpdrake.bench.cover_gap", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    for name in ("save", "run"):
        c = sub.add_parser(name)
        c.add_argument("dir", type=Path)
        c.add_argument("--parts", nargs="+", default=[], metavar="NAME", help="parts by name (file stem); default: all")
    r = sub.choices["run"]
    r.add_argument("--time-limit", type=float, default=10.0, help="plan_views's time limit (s), the CLI's default")
    args = p.parse_args()
    if args.cmd == "save":
        save(args.dir, args.parts)
    else:
        run(args.dir, args.time_limit, args.parts)


if __name__ == "__main__":
    main()
