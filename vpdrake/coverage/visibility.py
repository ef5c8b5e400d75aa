"""Which surface samples a sensor pose measures: frustum, depth range, incidence and occlusion (numpy only).

A sample is measured by one camera when it projects inside the image, its depth lies in the sensor's
range, the angle between its normal and the ray to the camera is below the sensor's maximum, and the
camera's rendered depth image shows nothing in front of it. The stereo N35 measures a sample when both
of its cameras do; the single-viewpoint model asks only the sensor frame's camera.
"""

from __future__ import annotations

import numpy as np

from vpdrake.coverage.samples import SurfaceSamples
from vpdrake.measurement import visible_in_depth
from vpdrake.sensor import SensorSpec


def geometric_mask(points: np.ndarray, normals: np.ndarray, X_WC: np.ndarray, spec: SensorSpec,
                   margin_px: float = 0.0) -> np.ndarray:
    """Samples (n,) inside camera C's image and depth range and seen below the maximum incidence."""
    R, t = X_WC[:3, :3], X_WC[:3, 3]
    p_C = (points - t) @ R
    z = p_C[:, 2]
    ok = (z >= spec.depth_min) & (z <= spec.depth_max)
    idx = np.flatnonzero(ok)
    pc = p_C[idx]
    zi = pc[:, 2]
    u = spec.fx * pc[:, 0] / zi + spec.cx
    v = spec.fy * pc[:, 1] / zi + spec.cy
    inside = (u >= -0.5 + margin_px) & (u < spec.width - 0.5 - margin_px) & \
             (v >= -0.5 + margin_px) & (v < spec.height - 0.5 - margin_px)
    # cos(incidence) = n . (camera - p) / |camera - p|
    to_cam = t - points[idx]
    cos_inc = np.einsum("ij,ij->i", normals[idx], to_cam) / np.linalg.norm(to_cam, axis=1)
    inside &= cos_inc >= np.cos(np.radians(spec.max_incidence_deg))
    out = np.zeros(len(points), dtype=bool)
    out[idx[inside]] = True
    return out


def camera_poses(X_WS: np.ndarray, offsets: list[np.ndarray]) -> list[np.ndarray]:
    """World poses (4x4) of cameras at `offsets` (sensor frame, m) for a sensor pose X_WS."""
    out = []
    for p_SC in offsets:
        X = X_WS.copy()
        X[:3, 3] = X_WS[:3, 3] + X_WS[:3, :3] @ p_SC
        out.append(X)
    return out


def measured_mask(samples: SurfaceSamples, X_WCs: list[np.ndarray], depths: list[np.ndarray] | None,
                  spec: SensorSpec, occlusion_spec: SensorSpec | None = None) -> np.ndarray:
    """Samples (n,) measured by every camera; `depths` are the cameras' rendered images (None: no occlusion).

    `occlusion_spec` describes the rendered images (the same sensor at a lower resolution, with a wide
    depth range) when they differ from `spec`.
    """
    occ = occlusion_spec or spec
    mask = np.ones(len(samples), dtype=bool)
    for i, X_WC in enumerate(X_WCs):
        cand = np.flatnonzero(mask)
        g = geometric_mask(samples.points[cand], samples.normals[cand], X_WC, spec)
        cand = cand[g]
        if depths is not None:
            cand = cand[visible_in_depth(samples.points[cand], depths[i], X_WC, _range_of(occ, spec))]
        new = np.zeros(len(samples), dtype=bool)
        new[cand] = True
        mask = new
    return mask


def _range_of(occ: SensorSpec, spec: SensorSpec) -> SensorSpec:
    """The occlusion image's intrinsics with the measuring sensor's depth range (for the range test)."""
    from dataclasses import replace

    return replace(occ, depth_min=spec.depth_min, depth_max=spec.depth_max)
