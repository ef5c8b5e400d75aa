"""An independent coverage reference for tests: trimesh ray casting, its own sampler and pinhole model."""

from __future__ import annotations

import numpy as np


def raycast_coverage(mesh_W, views, sensor: dict, n_samples: int = 30_000, seed: int = 3) -> float:
    """Fraction of the mesh area both N35 cameras see from the views, by trimesh ray casting.

    Independent of vpdrake's engine: its own area-uniform sampler, its own pinhole test from the
    sensor file's numbers, rays against the mesh instead of rendered depth images, no robot.
    """
    import trimesh

    pts, faces = trimesh.sample.sample_surface(mesh_W, n_samples, seed=seed)
    nrm = mesh_W.face_normals[faces]
    pts = pts + 1e-5 * nrm   # off the surface, so a ray does not hit its own triangle
    half = sensor["baseline"] / 2
    seen = np.zeros(len(pts), dtype=bool)
    tracer = trimesh.ray.ray_triangle.RayMeshIntersector(mesh_W)
    for X in views:
        both = np.ones(len(pts), dtype=bool)
        for dx in (-half, half):
            c = X[:3, 3] + X[:3, 0] * dx
            p_C = (pts - c) @ X[:3, :3]
            z = p_C[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = sensor["fx"] * p_C[:, 0] / z + sensor["cx"]
                v = sensor["fy"] * p_C[:, 1] / z + sensor["cy"]
            ok = (z >= sensor["depth_min"]) & (z <= sensor["depth_max"]) & (u >= -0.5) & (u < sensor["width"] - 0.5) \
                & (v >= -0.5) & (v < sensor["height"] - 0.5)
            to_c = c - pts
            d = np.linalg.norm(to_c, axis=1)
            ok &= np.einsum("ij,ij->i", nrm, to_c) / d >= np.cos(np.radians(sensor["max_incidence_deg"]))
            idx = np.flatnonzero(ok & both)
            blocked = np.zeros(len(pts), dtype=bool)
            if len(idx):
                # Occluded when the ray from the point towards the camera hits the part before the camera.
                hit = tracer.intersects_any(pts[idx], to_c[idx] / d[idx, None])
            if len(idx) and hit.any():
                locs, ray_i, _ = tracer.intersects_location(pts[idx][hit], (to_c[idx] / d[idx, None])[hit],
                                                            multiple_hits=False)
                near = np.linalg.norm(locs - pts[idx][hit][ray_i], axis=1) < d[idx][hit][ray_i]
                blocked[idx[np.flatnonzero(hit)[ray_i[near]]]] = True
            both &= ok & ~blocked
        seen |= both
    return float(seen.mean())
