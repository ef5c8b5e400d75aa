"""The volume a sensor camera measures, as line segments: its image pyramid cut at the depth range."""

from __future__ import annotations

import numpy as np

from vpdrake.cell.sensor import SensorSpec


def frustum_corners(spec: SensorSpec, depth: float) -> np.ndarray:
    """(4,3) points (m, camera frame) where the image's outer corners' rays reach depth z = `depth`.

    Pixel centres sit at integer coordinates (OpenCV), so the image spans [-0.5, w - 0.5] x [-0.5, h - 0.5];
    order: top-left, top-right, bottom-right, bottom-left.
    """
    u = np.array([-0.5, spec.width - 0.5, spec.width - 0.5, -0.5])
    v = np.array([-0.5, -0.5, spec.height - 0.5, spec.height - 0.5])
    return np.column_stack([(u - spec.cx) / spec.fx * depth, (v - spec.cy) / spec.fy * depth,
                            np.full(4, float(depth))])


def frustum_segments(spec: SensorSpec, p_SC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Line segments (starts (16,3), ends (16,3), m, sensor frame) of the camera at p_SC in the sensor frame.

    The 12 edges of the measured volume (the pyramid between the depth range's near and far planes) and,
    first, 4 rays from the camera centre to the near plane's corners.
    """
    near = frustum_corners(spec, spec.depth_min) + p_SC
    far = frustum_corners(spec, spec.depth_max) + p_SC
    nxt = [1, 2, 3, 0]
    starts = np.vstack([np.tile(p_SC, (4, 1)), near, far, near])
    ends = np.vstack([near, near[nxt], far[nxt], far])
    return starts, ends
