"""The simulated point cloud each view of a program measures (for the MCAP log), rendered in the robot cell."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.coverage.measurement import measured_points
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.cell.sensor import SensorSpec
from vpdrake.cell.diagram import Cell


def simulated_view_clouds(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, joints: np.ndarray,
                          width: int = 320, progress: Callable[[int, int], None] | None = None) -> list[np.ndarray]:
    """Per view, the noisy points (world frame) the N35 measures with the robot at those joints; progress(done, total)."""
    small = spec.scaled(width)
    cell = Cell(config, workpiece, small, mode="robot", noise=True)
    context = cell.new_context()
    out = []
    for k, q in enumerate(joints):
        cell.set_joints(context, q)
        # One noise seed per view, so a re-run of the same program logs the same clouds.
        cell.set_noise_seed(context, config.noise_seed + k)
        out.append(measured_points(cell.depth_images(context), [cell.X_WC(i) for i in range(cell.num_cameras)], small))
        if progress:
            progress(k + 1, len(joints))
    return out
