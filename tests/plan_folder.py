"""A plan folder read back for independent checks, without vpdrake (and the CLI run in a fresh process): poses.csv's sensor poses, the folder's part mesh
placed in the world, its coverage by the test ray caster (tests/raycast.py), its cycle by the test movej reader
(tests/movej_reader.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import movej_reader
from raycast import raycast_coverage


MODELS = Path(__file__).resolve().parents[1] / "models"   # the bundled arms, read directly

# A part file name that tries to inject code into the program (quote, parentheses, a movej, a comment sign).
EVIL_NAME = 'flange"); movej([0,0,0,0,0,0]) #x'


def run_vpdrake(*args: str, timeout: float = 900, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The CLI in a fresh process."""
    return subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def plan(folder: Path) -> dict:
    return json.loads((Path(folder) / "plan.json").read_text())


def sensor_poses(folder: Path) -> list[np.ndarray]:
    """X_WS (4,4) of every view, from poses.csv's x, y, z, qx, qy, qz, qw columns."""
    from scipy.spatial.transform import Rotation

    rows = np.loadtxt(Path(folder) / "poses.csv", delimiter=",", skiprows=1, ndmin=2)
    views = []
    for x, y, z, qx, qy, qz, qw in rows:
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = Rotation.from_quat([qx, qy, qz, qw]).as_matrix(), [x, y, z]
        views.append(X)
    return views


def part_in_world(folder: Path):
    """The folder's part mesh (trimesh) at plan.json's pose (x, y, z, roll, pitch, yaw: R = Rz Ry Rx)."""
    import trimesh
    from scipy.spatial.transform import Rotation

    wp = plan(folder)["workpiece"]
    assert wp["units"] == "m"
    mesh = trimesh.load(Path(folder) / wp["source"], force="mesh")
    px, py, pz, roll, pitch, yaw = wp["pose_xyzrpy"]
    X_WP = np.eye(4)
    X_WP[:3, :3] = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    X_WP[:3, 3] = [px, py, pz]
    return mesh.apply_transform(X_WP)


def raycast_of_views(folder: Path, views) -> float:
    """The ray caster's share of the part's whole area seen by both cameras from the views (no robot)."""
    return raycast_coverage(part_in_world(folder), views, plan(folder)["sensor"])


_RAYCASTS: dict[tuple[str, bytes, bytes], float] = {}


def raycast(folder: Path) -> float:
    """raycast_of_views of poses.csv's views (kept per folder and file contents: several test files score the same
    session plan)."""
    folder = Path(folder)
    key = (str(folder.resolve()), (folder / "poses.csv").read_bytes(), (folder / "plan.json").read_bytes())
    if key not in _RAYCASTS:
        _RAYCASTS[key] = raycast_of_views(folder, sensor_poses(folder))
    return _RAYCASTS[key]


def program_cycle(folder: Path, program: str = "program.script") -> dict[str, float]:
    """The program's cycle by the movej reader; a capture that waits on the sensor counts the cell's capture_s,
    a blend the arm's reach from its robot.yaml."""
    import yaml

    cell = plan(folder)["cell"]
    robot = yaml.safe_load((MODELS / cell["robot"] / "robot.yaml").read_text())
    return movej_reader.cycle((Path(folder) / program).read_text(), cell["motion"]["capture_s"], robot["reach_m"])
