"""From depth images to measured points: back-projection and the stereo both-cameras test (numpy only)."""

from __future__ import annotations

import numpy as np

from vpdrake.cell.sensor import SensorSpec

# How far a point may lie behind the rendered surface and still count as that surface (depth_tolerance):
# a fixed floor (m) so that a point on the rendered surface itself is never hidden by rounding; this many
# pixel footprints (z / fx each), for the depth change across a pixel of a slanted surface; and this many
# sigmas of the depth noise, so that a noisy depth a little in front of the point does not hide it.
DEPTH_TOL_M = 0.002
DEPTH_TOL_PIXELS = 2.0
DEPTH_TOL_SIGMAS = 3.0
# Projected points round to the nearest pixel centre (OpenCV convention: centres at integers).
_PIXEL_ROUNDING = 0.5


def project(p_W: np.ndarray, X_WC: np.ndarray, spec: SensorSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project world points (n, 3) into camera C: pixel columns u, rows v (float) and depth z (m)."""
    R, t = X_WC[:3, :3], X_WC[:3, 3]
    p_C = (p_W - t) @ R
    z = p_C[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = spec.fx * p_C[:, 0] / z + spec.cx
        v = spec.fy * p_C[:, 1] / z + spec.cy
    return u, v, z


def depth_to_points(depth: np.ndarray, spec: SensorSpec, X_WC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Back-project valid pixels of a depth image (h, w, m) to world points (n, 3); also their pixel indices (n,)."""
    h, w = depth.shape
    flat = depth.reshape(-1)
    idx = np.flatnonzero(np.isfinite(flat) & (flat > 0))
    z = flat[idx].astype(float)
    v, u = np.divmod(idx, w)
    p_C = np.column_stack([(u - spec.cx) * z / spec.fx, (v - spec.cy) * z / spec.fy, z])
    return p_C @ X_WC[:3, :3].T + X_WC[:3, 3], idx


def depth_tolerance(z: np.ndarray, spec: SensorSpec) -> np.ndarray:
    """How far (m) a point may lie behind the rendered surface and still count as that surface.

    It grows with distance like a pixel's footprint (slopes inside one pixel) plus the noise.
    """
    z = np.asarray(z, dtype=float)
    return DEPTH_TOL_M + DEPTH_TOL_PIXELS * z / spec.fx + DEPTH_TOL_SIGMAS * spec.depth_sigma(z)


def visible_in_depth(p_W: np.ndarray, depth: np.ndarray, X_WC: np.ndarray, spec: SensorSpec) -> np.ndarray:
    """Mask (n,) of world points inside camera C's frustum and depth range that its depth image does not occlude."""
    h, w = depth.shape
    u, v, z = project(p_W, X_WC, spec)
    ok = (z >= spec.depth_min) & (z <= spec.depth_max)
    ui = np.floor(u + _PIXEL_ROUNDING)
    vi = np.floor(v + _PIXEL_ROUNDING)
    ok &= (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    idx = np.flatnonzero(ok)
    d = depth[vi[idx].astype(int), ui[idx].astype(int)]
    # Rendered 0 means something closer than the range blocks the ray; inf means nothing was hit.
    seen = np.isfinite(d) & (d > 0) & (d >= z[idx] - depth_tolerance(z[idx], spec))
    out = np.zeros(len(p_W), dtype=bool)
    out[idx[seen]] = True
    return out


def measured_points(depths: list[np.ndarray], X_WCs: list[np.ndarray], spec: SensorSpec) -> np.ndarray:
    """The sensor's point cloud (n, 3) in the world: camera 0's points that every other camera also sees."""
    points, _ = depth_to_points(depths[0], spec, X_WCs[0])
    keep = np.ones(len(points), dtype=bool)
    for depth, X_WC in zip(depths[1:], X_WCs[1:]):
        keep &= visible_in_depth(points, depth, X_WC, spec)
    return points[keep]
