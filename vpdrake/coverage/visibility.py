"""Which surface samples a sensor pose measures: frustum, depth range, incidence and occlusion (numpy only).

A sample is measured by one camera when it projects inside the image, its depth lies in the sensor's
range, the angle between its normal and the ray to the camera is below the sensor's maximum, and the
camera's rendered depth image shows nothing in front of it. The stereo N35 measures a sample when both
of its cameras do; the single-viewpoint model asks only the sensor frame's camera.
"""

from __future__ import annotations

import numpy as np

from vpdrake.coverage.samples import SurfaceSamples
from vpdrake.coverage.measurement import visible_in_depth
from vpdrake.cell.sensor import SensorSpec


def _in_image(x: np.ndarray, y: np.ndarray, z: np.ndarray, spec: SensorSpec, margin_px: float = 0.0) -> np.ndarray:
    """Camera-frame points inside the image and the depth range."""
    # The image bounds as u = fx x / z + cx in [lo, hi), multiplied out by z > 0: no division.
    lo, hi_u, hi_v = -0.5 + margin_px, spec.width - 0.5 - margin_px, spec.height - 0.5 - margin_px
    fx_x, fy_y = spec.fx * x, spec.fy * y
    return (z >= spec.depth_min) & (z <= spec.depth_max) & \
        (fx_x >= (lo - spec.cx) * z) & (fx_x < (hi_u - spec.cx) * z) & \
        (fy_y >= (lo - spec.cy) * z) & (fy_y < (hi_v - spec.cy) * z)


def _facing(normals: np.ndarray, to_cam: np.ndarray, spec: SensorSpec) -> np.ndarray:
    """Points whose normal is within the maximum incidence of the ray to the camera (to_cam = camera - p)."""
    cos_inc = np.einsum("ij,ij->i", normals, to_cam) / np.sqrt(np.einsum("ij,ij->i", to_cam, to_cam))
    return cos_inc >= np.cos(np.radians(spec.max_incidence_deg))


def camera_frame_mask(p_C: np.ndarray, n_C: np.ndarray, spec: SensorSpec) -> np.ndarray:
    """`geometric_mask` for samples given in the camera's frame: positions and normals as rows (3, n)."""
    x, y, z = p_C
    idx = np.flatnonzero(_in_image(x, y, z, spec))
    q, m = np.take(p_C, idx, axis=1), np.take(n_C, idx, axis=1)
    # The ray to the camera is -p in its own frame.
    cos_inc = -np.einsum("ij,ij->j", m, q) / np.sqrt(np.einsum("ij,ij->j", q, q))
    out = np.zeros(len(x), dtype=bool)
    out[idx[cos_inc >= np.cos(np.radians(spec.max_incidence_deg))]] = True
    return out


def geometric_mask(points: np.ndarray, normals: np.ndarray, X_WC: np.ndarray, spec: SensorSpec,
                   margin_px: float = 0.0) -> np.ndarray:
    """Samples (n,) inside camera C's image and depth range and seen below the maximum incidence."""
    R, t = X_WC[:3, :3], X_WC[:3, 3]
    x, y, z = (points @ R - t @ R).T
    # On a part larger than the view the incidence is computed only for the few samples inside.
    idx = np.flatnonzero(_in_image(x, y, z, spec, margin_px))
    out = np.zeros(len(points), dtype=bool)
    out[idx[_facing(np.take(normals, idx, axis=0), t - np.take(points, idx, axis=0), spec)]] = True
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
    cand = np.arange(len(samples))   # samples every camera so far measures
    for i, X_WC in enumerate(X_WCs):
        # The first camera tests the arrays as they are: no copy of every sample.
        pts, nrm = (samples.points, samples.normals) if i == 0 else \
            (np.take(samples.points, cand, axis=0), np.take(samples.normals, cand, axis=0))
        cand = cand[geometric_mask(pts, nrm, X_WC, spec)]
        if depths is not None:
            pts = np.take(samples.points, cand, axis=0)
            cand = cand[visible_in_depth(pts, depths[i], X_WC, _range_of(occ, spec))]
    mask = np.zeros(len(samples), dtype=bool)
    mask[cand] = True
    return mask


def _range_of(occ: SensorSpec, spec: SensorSpec) -> SensorSpec:
    """The occlusion image's intrinsics with the measuring sensor's depth range (for the range test)."""
    from dataclasses import replace

    return replace(occ, depth_min=spec.depth_min, depth_max=spec.depth_max)
