"""Arguments several subcommands share (workpiece, units, pose, sensor, camera model) and how to load them."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from vpdrake.util.errors import VpdrakeError

if TYPE_CHECKING:
    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import SensorSpec
    from vpdrake.mesh.workpieces import Workpiece


def add_workpiece_args(p: argparse.ArgumentParser, positional: bool = False) -> None:
    """--workpiece NAME|FILE (or a positional), --units, --pose."""
    if positional:
        p.add_argument("workpiece", nargs="?", default=None, metavar="NAME|FILE",
                       help="bundled workpiece name or mesh file (STL/OBJ/PLY); default: the default part")
    else:
        p.add_argument("--workpiece", default=None, metavar="NAME|FILE",
                       help="bundled workpiece name or mesh file (STL/OBJ/PLY); default: the default part")
    p.add_argument("--units", choices=("m", "mm"), default="m", help="units of a mesh file (default m)")
    p.add_argument("--pose", nargs=6, type=float, default=None, metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
                   help="where the mesh origin (the file's coordinate origin, not its centre or bottom) goes in "
                        "the world (m, rad); default: the part's stored pose, a user file on the table")
    p.add_argument("--on-table", action="store_true",
                   help="after placing the part, move it up or down so its lowest point rests on the table top")


def add_cell_args(p: argparse.ArgumentParser) -> None:
    """--cell, --sensor, --camera, --no-noise, --seed."""
    p.add_argument("--cell", default=None, metavar="FILE", help="cell description YAML (default: the seed's cell)")
    p.add_argument("--robot", default=None, metavar="NAME|FILE.urdf",
                   help="the arm: a bundled name (`vpdrake robots`) or any 6-axis arm's URDF (the cell file then names "
                        "its controller:); default: the cell file's, else the default arm")
    p.add_argument("--sensor", default=None, metavar="FILE", help="sensor description YAML (default: Ensenso N35)")
    p.add_argument("--camera", choices=("stereo", "single"), default=None,
                   help="stereo: both N35 cameras must see a point (default); single: the seed's one viewpoint")
    p.add_argument("--no-noise", action="store_true", help="render depth without sensor noise")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the depth noise (default 0)")


def non_negative_int(text: str) -> int:
    """argparse type: a whole number >= 0."""
    return _whole_number(text, 0)


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    return _whole_number(text, 1)


def _whole_number(text: str, least: int) -> int:
    """`text` as a whole number of at least `least`, else argparse's error naming the problem."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"{value} must be at least {least}")
    return value


def positive_seconds(text: str) -> float:
    """argparse type: a finite time in seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text} must be a finite number of seconds above 0")
    return value


def unit_fraction(text: str) -> float:
    """argparse type: a fraction in (0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value <= 1:  # also refuses nan
        raise argparse.ArgumentTypeError(f"{text} must lie in (0, 1]")
    return value


def with_build_estimate(progress: Callable[[str, int, int], None], triangles: int,
                        method: str = "render", workers: int | None = None) -> Callable[[str, int, int], None]:
    """progress, which first prints the visibility build's expected time and memory when that build starts.

    `method`: how the build decides occlusion (vpdrake.coverage.matrix.METHODS); `workers`: its processes
    (default: as the build chooses)."""
    from tqdm import tqdm

    from vpdrake.coverage.matrix import estimate_build

    def update(stage: str, done: int, total: int) -> None:
        if stage == "visibility" and done == 0:
            est = estimate_build(triangles, total, workers=workers, method=method)
            tqdm.write(f"vpdrake: visibility: {total:,} views x {triangles:,} triangles: {est.describe()}",
                       file=sys.stderr)
        progress(stage, done, total)

    return update


def parse_floats(values: list[float], name: str) -> list[float]:
    """Reject NaN/inf in numeric options."""
    if any(not math.isfinite(v) for v in values):
        raise VpdrakeError(f"{name} must be finite numbers, got {values}")
    return values


def load_setup(args: argparse.Namespace) -> tuple[CellConfig, Workpiece, SensorSpec]:
    """The cell description, workpiece and sensor named by the common arguments (vpdrake.jobs.plan_job.load_part)."""
    from vpdrake.jobs.plan_job import load_part

    return load_part(args.workpiece, units=args.units,
                     pose=parse_floats(args.pose, "--pose") if args.pose is not None else None,
                     on_table=getattr(args, "on_table", False), cell=getattr(args, "cell", None),
                     robot=getattr(args, "robot", None), camera=getattr(args, "camera", None),
                     noise=not getattr(args, "no_noise", False), seed=getattr(args, "seed", None),
                     sensor=getattr(args, "sensor", None))
