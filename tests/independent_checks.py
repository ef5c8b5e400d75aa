"""Independent references for tests of coverage: trimesh ray casting per point, for either camera model.

tests/raycast.py scores a whole plan as a fraction of the mesh area from its own samples (both N35
cameras). This module answers per point (so a test can compare a covered-sample mask, its regions or a
single view's gain sample by sample), and for the single-camera model too. Nothing here imports vpdrake:
the pinhole test is written from the sensor file's numbers, occlusion is rays against the mesh alone.
"""

from __future__ import annotations

import numpy as np


def camera_centres(X_WS: np.ndarray, sensor: dict, cameras: str = "stereo") -> list[np.ndarray]:
    """World positions of the cameras of sensor pose X_WS: the two N35 cameras baseline/2 either side of the
    optical frame's origin along its x axis ("stereo"), or the origin itself ("single")."""
    if cameras == "single":
        return [X_WS[:3, 3].copy()]
    assert cameras == "stereo", cameras
    half = sensor["baseline"] / 2
    return [X_WS[:3, 3] + X_WS[:3, 0] * dx for dx in (-half, half)]


def raycast_seen(mesh_W, points: np.ndarray, normals: np.ndarray, views, sensor: dict,
                 cameras: str = "stereo") -> np.ndarray:
    """(len(views), n) bool: point i is measured from view j when every camera of the view has it inside its
    image and depth range, within max_incidence_deg of its normal, and no triangle of the mesh between them."""
    import trimesh

    pts = np.asarray(points, dtype=float) + 1e-5 * np.asarray(normals, dtype=float)  # off its own triangle
    nrm = np.asarray(normals, dtype=float)
    tracer = trimesh.ray.ray_triangle.RayMeshIntersector(mesh_W)
    cos_max = np.cos(np.radians(sensor["max_incidence_deg"]))
    out = np.zeros((len(views), len(pts)), dtype=bool)
    for j, X in enumerate(views):
        X = np.asarray(X, dtype=float)
        both = np.ones(len(pts), dtype=bool)
        for c in camera_centres(X, sensor, cameras):
            p_C = (pts - c) @ X[:3, :3]   # the camera shares the sensor frame's orientation
            z = p_C[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = sensor["fx"] * p_C[:, 0] / z + sensor["cx"]
                v = sensor["fy"] * p_C[:, 1] / z + sensor["cy"]
            ok = (z >= sensor["depth_min"]) & (z <= sensor["depth_max"]) & (u >= -0.5) & (u < sensor["width"] - 0.5) \
                & (v >= -0.5) & (v < sensor["height"] - 0.5)
            to_c = c - pts
            d = np.linalg.norm(to_c, axis=1)
            ok &= np.einsum("ij,ij->i", nrm, to_c) / d >= cos_max
            idx = np.flatnonzero(ok & both)
            if len(idx):
                dirs = to_c[idx] / d[idx, None]
                locs, ray_i, _ = tracer.intersects_location(pts[idx], dirs, multiple_hits=False)
                # The first hit along the ray from the point: blocked when it lies before the camera.
                near = np.linalg.norm(locs - pts[idx][ray_i], axis=1) < d[idx][ray_i]
                ok[idx[ray_i[near]]] = False
            both &= ok
        out[j] = both
    return out


def raycast_fraction(mesh_W, views, sensor: dict, cameras: str = "stereo", n_samples: int = 30_000,
                     seed: int = 3) -> np.ndarray:
    """(len(views),) the fraction of the whole mesh area measured by the first 1, 2, ... views together, from
    this module's own area-uniform samples (trimesh's sampler, not vpdrake's)."""
    import trimesh

    pts, faces = trimesh.sample.sample_surface(mesh_W, n_samples, seed=seed)
    seen = raycast_seen(mesh_W, pts, mesh_W.face_normals[faces], views, sensor, cameras)
    return np.logical_or.accumulate(seen, axis=0).mean(axis=1)
