"""The generalist's observation: a voxel grid of the part and what the views so far measured, plus the mask.

Built from the part's surface samples (its CAD) and the masks of the views already taken, never from
the visibility of views not taken. The grid is a cube around the part's world bounding box, axes along
the world's (the robot's reach and the action directions are fixed in the world, so the grid and
the actions share a frame), scaled so the part's largest extent fills it: the same grid for any size.
Beside it, per view direction of the action set, the share of the inspectable area not yet measured
whose normal faces that direction within the sensor's incidence limit (a spherical histogram of the
unmeasured surface's normals: CAD and measured state only, no occlusion, no frustum); and per action,
the share not yet measured that its cameras would see if nothing occluded them (frustum, depth range,
incidence: the part's CAD and the action's pose only). That estimate ignores self-occlusion and the
arm, which is what the rendered matrix knows and the policy has to learn around.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

GRID = 16
CHANNELS = ("surface", "measured", "normal_x", "normal_y", "normal_z")
MAX_BUDGET = 20          # step features are divided by it
SIZE_SCALE_M = 0.6       # extents are divided by it (the generator's largest part)
REACH_SCALE_M = 1.0      # the part centre's offset from the robot base is divided by it
# The vector: [available actions (A)], [unmeasured area each action would see unoccluded (A)], [unmeasured
# area facing each direction (D)], step, views left, budget, coverage so far, extents (3), centre - base (2).
EXTRA_FEATURES = 9


def unoccluded_views(points: np.ndarray, normals: np.ndarray, poses: np.ndarray, spec,
                     camera_offsets: list[np.ndarray], available: np.ndarray | None = None,
                     stride: int = 1) -> sp.csr_matrix:
    """(n, A) boolean: the samples each action's cameras would measure with nothing in the way (frustum, range,
    incidence; `geometric_mask` per camera), from the CAD and the actions' poses only; empty columns for the
    actions not `available` (A,) (never taken, so never worth the test).

    `stride`: only every stride-th sample is tested (the others' rows stay empty). Samples follow the
    surface's cumulative area (`sample_surface`), so every stride-th is the same systematic sampling
    at stride times the area per sample: a plan's 4 mm samples estimated at the training data's 8 mm.
    """
    from vpdrake.coverage.raycast import SampleBuckets
    from vpdrake.coverage.visibility import camera_poses

    keep = np.arange(0, len(points), stride)
    n = len(points)
    points, normals = points[keep], normals[keep]
    buckets = SampleBuckets(points, normals, spec)  # each view tests only the groups that can face it
    cols = []
    for a, X_WS in enumerate(np.asarray(poses, dtype=float).reshape(-1, 4, 4)):
        if available is not None and not available[a]:
            cols.append(np.zeros(0, dtype=np.int64))
            continue
        cols.append(keep[buckets.unoccluded(camera_poses(X_WS, camera_offsets))[0]])
    indptr = np.concatenate([[0], np.cumsum([len(c) for c in cols])])
    data = np.ones(int(indptr[-1]), dtype=bool)
    idx = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
    return sp.csc_matrix((data, idx, indptr), shape=(n, len(cols))).tocsr()


def voxel_indices(points: np.ndarray, bounds: np.ndarray, grid: int = GRID) -> np.ndarray:
    """Flat voxel index (n,) of each point (n, 3) in the cube of side max extent centred on bounds (2, 3)."""
    lo, hi = np.asarray(bounds, dtype=float)
    side = max(float((hi - lo).max()), 1e-6)
    origin = (lo + hi) / 2 - side / 2
    ijk = np.clip(np.floor((points - origin) / side * grid).astype(np.int64), 0, grid - 1)
    return (ijk[:, 0] * grid + ijk[:, 1]) * grid + ijk[:, 2]


class PartGrid:
    """What an observation needs of one part and does not change in an episode (built once per part).

    weights (n,): each sample's inspectable area (0 on the table); directions (D, 3): the action set's
    view directions; max_incidence_deg: the sensor's limit; base_xy: the robot base's position;
    unoccluded (n, A): what each action would see unoccluded (unoccluded_views, every `stride`-th sample).
    """

    def __init__(self, points: np.ndarray, normals: np.ndarray, weights: np.ndarray, bounds: np.ndarray,
                 base_xy: np.ndarray, directions: np.ndarray, max_incidence_deg: float, unoccluded: sp.spmatrix,
                 stride: int = 1, grid: int = GRID) -> None:
        self.grid = grid
        self.weights = np.asarray(weights, dtype=float)
        self.voxel = voxel_indices(points, bounds, grid)
        g3 = grid**3
        self.voxel_area = np.bincount(self.voxel, self.weights, minlength=g3)
        static = np.zeros((len(CHANNELS), g3), dtype=np.float32)
        static[0] = self.voxel_area > 0
        for k in range(3):  # area-weighted mean normal per voxel
            static[2 + k] = np.bincount(self.voxel, self.weights * normals[:, k], minlength=g3) / np.maximum(
                self.voxel_area, 1e-12)
        self.static = static
        lo, hi = np.asarray(bounds, dtype=float)
        self.extra = np.concatenate([(hi - lo) / SIZE_SCALE_M, ((lo + hi) / 2)[:2] - base_xy]).astype(np.float32)
        self.extra[3:] /= REACH_SCALE_M
        self.total = float(self.weights.sum())
        facing = (np.asarray(normals) @ np.asarray(directions).T) >= np.cos(np.radians(max_incidence_deg))
        self.facing = facing.astype(np.float32)  # (n, D)
        self.facing_area = (self.weights.astype(np.float32) @ self.facing) / max(self.total, 1e-12)
        self.unoccluded = sp.csr_matrix(unoccluded, dtype=np.float32)  # (n, A), from unoccluded_views
        # The estimate's samples (every stride-th) each stand for stride samples' area.
        self.unoccluded_weights = np.zeros(len(self.weights))
        self.unoccluded_weights[::stride] = stride * self.weights[::stride]
        self.unoccluded_area = (self.unoccluded.T @ self.unoccluded_weights).astype(np.float32) / max(self.total, 1e-12)


class EpisodeState:
    """One planning episode on one part: what is measured, which actions are left (mask (A,): reachable)."""

    def __init__(self, part: PartGrid, mask: np.ndarray, budget: int) -> None:
        self.part = part
        self.mask = np.array(mask, dtype=bool)  # a copy: forbid() changes it
        self.budget = int(budget)
        # Kept up to date by take(): an observation costs O(grid + actions), not O(samples).
        self.left_facing = part.facing_area.copy()
        self.left_unoccluded = part.unoccluded_area.copy()
        self.measured_area = np.zeros(len(part.voxel_area))
        self.covered_area = 0.0
        self.covered = np.zeros(len(part.weights), dtype=bool)
        self.taken = np.zeros(len(self.mask), dtype=bool)
        self.step = 0

    @property
    def coverage(self) -> float:
        """Fraction of the inspectable area measured so far."""
        return self.covered_area / self.part.total if self.part.total > 0 else 0.0

    def action_mask(self) -> np.ndarray:
        """Actions still allowed (A,): reachable and not taken."""
        return self.mask & ~self.taken

    def forbid(self, action: int) -> None:
        """Mask an action found unreachable after the episode started (lazy reachability)."""
        self.mask[action] = False

    @property
    def done(self) -> bool:
        return self.step >= self.budget or not self.action_mask().any()

    def take(self, action: int, measured: np.ndarray) -> float:
        """Record action `action` and the samples (n,) it measured; returns the coverage it added."""
        before = self.coverage
        p = self.part
        new = np.flatnonzero(measured & ~self.covered)
        w = p.weights[new]
        self.measured_area += np.bincount(p.voxel[new], w, minlength=len(self.measured_area))
        self.left_facing -= (w.astype(np.float32) @ p.facing[new]) / max(p.total, 1e-12)
        self.left_unoccluded -= (p.unoccluded[new].T @ p.unoccluded_weights[new]).astype(np.float32) / max(p.total, 1e-12)
        self.covered_area += float(w.sum())
        self.taken[action] = True
        self.covered[new] = True
        self.step += 1
        return self.coverage - before

    def observation(self) -> dict[str, np.ndarray]:
        """{"voxels": (C, G, G, G) float32, "vector": (2 A + D + EXTRA_FEATURES,) float32}."""
        p = self.part
        vox = p.static.copy()
        vox[1] = self.measured_area / np.maximum(p.voxel_area, 1e-12)
        steps = np.array([self.step, self.budget - self.step, self.budget], dtype=np.float32) / MAX_BUDGET
        vector = np.concatenate([self.action_mask().astype(np.float32), self.left_unoccluded, self.left_facing, steps,
                                 np.array([self.coverage], dtype=np.float32), p.extra])
        g = p.grid
        return {"voxels": vox.reshape(len(CHANNELS), g, g, g), "vector": vector.astype(np.float32)}


def observation_shapes(n_actions: int, n_directions: int, grid: int = GRID) -> dict[str, tuple[int, ...]]:
    """Shapes of the observation's two entries."""
    return {"voxels": (len(CHANNELS), grid, grid, grid), "vector": (2 * n_actions + n_directions + EXTRA_FEATURES,)}
