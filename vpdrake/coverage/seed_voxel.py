"""The seed paper's coverage measure, for comparison: smoothed point clouds merged into a 2 mm voxel grid.

Each scan is smoothed by moving least squares (radius 3.5 mm, first order: each point is projected
onto the plane fitted to its neighbours), the cumulative cloud is voxelised as Open3D's VoxelGrid
indexes it, and the covered area is voxels x voxel^2 (SEED_SETUP.md). It is not vpdrake's measure: voxel counting
over-counts slanted and noisy surfaces and under-counts thin ones. Given the part's surface, only
points on it count (a comparison figure must not count the table).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

SEED_VOXEL_M = 0.002
SEED_MLS_RADIUS_M = 0.0035
# A measured point belongs to the part within this distance of its surface: about 4 sigma of the
# N35's depth noise at its far range (0.26 mm there), so the part's own points all count and the
# table only in a 1 mm band along the part's outline.
ON_PART_TOLERANCE_M = 0.001


class SurfaceDistance:
    """Unsigned distance (m) from points to a triangle mesh (Open3D's BVH), for the on-part test."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        import open3d as o3d

        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, dtype=np.float32)),
                                  o3d.core.Tensor(np.asarray(faces, dtype=np.uint32)))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Distance (n,) from each point (n, 3) to the nearest point of the surface."""
        import open3d as o3d

        if len(points) == 0:
            return np.zeros(0)
        query = o3d.core.Tensor(np.asarray(points, dtype=np.float32))
        return self._scene.compute_distance(query).numpy().astype(float)


def mls_smooth(points: np.ndarray, radius: float = SEED_MLS_RADIUS_M, max_neighbours: int = 16) -> np.ndarray:
    """Project each point (n, 3) onto the least-squares plane of its neighbours within `radius`."""
    if len(points) < 4:
        return points.copy()
    tree = cKDTree(points)
    # The neighbour query is a third of the fit and splits over the cores (workers=-1): the same neighbours.
    dist, idx = tree.query(points, k=min(max_neighbours, len(points)), distance_upper_bound=radius, workers=-1)
    valid = np.isfinite(dist)
    idx = np.where(valid, idx, np.arange(len(points))[:, None])  # pad with the point itself
    nbrs = points[idx]                                             # (n, k, 3)
    w = valid.astype(float)
    cnt = w.sum(axis=1, keepdims=True)
    centroid = (nbrs * w[..., None]).sum(axis=1) / cnt
    d = (nbrs - centroid[:, None, :]) * w[..., None]
    cov = np.einsum("nki,nkj->nij", d, d)
    _, vecs = np.linalg.eigh(cov)
    normal = vecs[:, :, 0]
    enough = cnt[:, 0] >= 4  # fewer neighbours cannot define a plane: leave the point as it is
    offset = np.einsum("ni,ni->n", points - centroid, normal)
    out = points.copy()
    out[enough] -= offset[enough, None] * normal[enough]
    return out


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """Sorted unique int64 keys of the voxels holding `points` (n, 3), on a grid anchored at the world origin.

    The index arithmetic of Open3D's `VoxelGrid.create_from_point_cloud_within_bounds` (floor of the offset
    from the grid's lower corner over the voxel size, that corner a whole number of voxels below the
    points) without building the grid and reading its voxels back one Python object at a time.
    """
    lower = np.floor(points.min(axis=0) / voxel) * voxel - voxel
    idx = np.floor((points - lower) / voxel).astype(np.int64) + np.round(lower / voxel).astype(np.int64)
    # One int64 per voxel (21 bits an axis: +-4 km at 2 mm) so merging is a sorted union.
    keys = ((idx[:, 0] + (1 << 20)) << 42) | ((idx[:, 1] + (1 << 20)) << 21) | (idx[:, 2] + (1 << 20))
    return np.unique(keys)


class SeedVoxelCoverage:
    """Cumulative voxel-grid area of the measured clouds, as the seed computes its reward."""

    def __init__(self, voxel: float = SEED_VOXEL_M, smooth: bool = True, surface: SurfaceDistance | None = None,
                 tolerance: float = ON_PART_TOLERANCE_M) -> None:
        self.voxel = voxel
        self.smooth = smooth
        self.surface = surface
        self.tolerance = tolerance
        self._keys = np.zeros(0, dtype=np.int64)

    def add(self, points: np.ndarray) -> float:
        """Merge one scan (n, 3 world points; with a surface, only those on it); returns the newly covered area (m^2)."""
        if self.surface is not None and len(points):
            points = points[self.surface(points) <= self.tolerance]
        if len(points) == 0:
            return 0.0
        keys = voxel_keys(mls_smooth(points) if self.smooth else points, self.voxel)
        # Sorted keys: the scan's new ones are those a binary search does not find, inserted in place.
        at = np.searchsorted(self._keys, keys)
        known = at < len(self._keys)
        known[known] = self._keys[at[known]] == keys[known]
        self._keys = np.insert(self._keys, at[~known], keys[~known])
        return int((~known).sum()) * self.voxel**2

    @property
    def area(self) -> float:
        """Covered area so far (m^2)."""
        return len(self._keys) * self.voxel**2
