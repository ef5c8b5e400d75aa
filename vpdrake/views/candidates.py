"""Candidate sensor views: the seed's grids (A1, A2), random poses (A3), its continuous box (A4), and
surface-driven views.

Pose convention (everywhere in vpdrake): a view is the sensor's optical frame S in the world as a 4x4
X_WS, in Drake's camera convention: +z along the optical axis, +x right and +y down in the image.
The quaternion (qx, qy, qz, qw) = (1, 0, 0, 0) therefore looks straight down. For the stereo N35 the
frame sits midway between its two cameras.

The seed describes views by a frame E with +x out of the lens. `X_WS = X_WE @ X_ES` with the fixed
R_ES below (the usual camera_link -> optical frame turn). Its grid angles are read so that pitch
270 deg looks straight down (the centre of its eq. 4 range [210, 330]): R_WE = Rz(yaw) Ry(-pitch) Rx(roll).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from vpdrake.coverage.samples import SurfaceSamples

# Columns: S's axes in E. z_S = x_E (out of the lens), x_S = -y_E, y_S = -z_E.
R_ES = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class CandidateSet:
    """Views (k, 4, 4) X_WS with the generator's name and a label per view."""

    name: str
    poses: np.ndarray
    labels: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.poses)


@dataclass(frozen=True)
class SeedGridParams:
    """The seed's grid settings (paper eqs. 2-3; SEED_SETUP.md): steps in m, angles in degrees."""

    step_x: float = 0.2
    step_y: float = 0.2
    eps: float = 0.1
    z_offsets: tuple[float, ...] = (0.3,)     # above the bounding-box centre (z fixed in the runs)
    rolls_deg: tuple[float, ...] = (0.0,)
    pitches_deg: tuple[float, ...] = (255.0,)
    yaws_deg: tuple[float, ...] = (45.0, 135.0, 225.0, 315.0)


def seed_frame_to_view(X_WE: np.ndarray) -> np.ndarray:
    """A seed pose (4x4, +x out of the lens) -> vpdrake view X_WS (+z out of the lens)."""
    X = np.array(X_WE, dtype=float, copy=True)
    X[:3, :3] = X_WE[:3, :3] @ R_ES
    return X


def view_to_seed_frame(X_WS: np.ndarray) -> np.ndarray:
    """Inverse of seed_frame_to_view."""
    X = np.array(X_WS, dtype=float, copy=True)
    X[:3, :3] = X_WS[:3, :3] @ R_ES.T
    return X


def seed_angles_to_rotation(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """The seed's (roll, pitch, yaw) in degrees -> R_WS (3x3) of the view."""
    R_WE = Rotation.from_euler("ZYX", [yaw_deg, -pitch_deg, roll_deg], degrees=True).as_matrix()
    return R_WE @ R_ES


def action_box(bounds_W: np.ndarray, eps: float, z_dist_min: float, z_dist_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The seed's eq. 2 limits (x0, y0, z0) and (x_lim, y_lim, z_lim) from the part's world AABB (2, 3)."""
    lo, hi = np.asarray(bounds_W, dtype=float)
    c = (lo + hi) / 2
    size = hi - lo
    low = np.array([c[0] - size[0] / 2 - eps, c[1] - size[1] / 2 - eps, c[2] + z_dist_min])
    high = np.array([c[0] + size[0] / 2 + eps, c[1] + size[1] / 2 + eps, c[2] + z_dist_max])
    return low, high


def _axis_values(start: float, limit: float, step: float) -> np.ndarray:
    """start + i*step for i = 0, 1, ... while below limit (the seed's eq. 3)."""
    n = max(1, int(np.ceil((limit - start) / step - 1e-6)))  # a tolerance: 0.8 / 0.2 is 4, not 4.0000001
    return start + step * np.arange(n)


def seed_grid(bounds_W: np.ndarray, params: SeedGridParams = SeedGridParams(), triangular: bool = False) -> CandidateSet:
    """The seed's square grid A1 or triangular grid A2 (every second column shifted by step_y / 2)."""
    lo, hi = np.asarray(bounds_W, dtype=float)
    c = (lo + hi) / 2
    x0, y0 = lo[0] - params.eps, lo[1] - params.eps
    xs = _axis_values(x0, hi[0] + params.eps, params.step_x)
    ys = _axis_values(y0, hi[1] + params.eps, params.step_y)
    poses, labels = [], []
    for i, x in enumerate(xs):
        shift = params.step_y / 2 if (triangular and i % 2 == 1) else 0.0
        for y in ys + shift:
            for dz in params.z_offsets:
                for r in params.rolls_deg:
                    for p in params.pitches_deg:
                        for yw in params.yaws_deg:
                            X = np.eye(4)
                            X[:3, :3] = seed_angles_to_rotation(r, p, yw)
                            X[:3, 3] = (x, y, c[2] + dz)
                            poses.append(X)
                            labels.append(f"grid x={x:.3f} y={y:.3f} yaw={yw:g}")
    return CandidateSet("seed-triangle" if triangular else "seed-square", np.array(poses), tuple(labels))


def look_at_rotation(direction: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """R_WS (3x3) with +z along `direction`, +x as horizontal as possible, then rolled about +z."""
    return look_at_rotations(np.asarray(direction, dtype=float)[None], np.array([roll], dtype=float))[0]


def look_at_rotations(directions: np.ndarray, rolls: np.ndarray) -> np.ndarray:
    """`look_at_rotation` for many (direction, roll) pairs at once: (n, 3, 3)."""
    z = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    ref = np.where((np.abs(z[:, 2]) < 0.99)[:, None], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0])
    # Image "down" (+y) points as much as possible towards world -z (or +y when looking vertically).
    y = ref - z * np.einsum("ij,ij->i", ref, z)[:, None]
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    c, s = np.cos(rolls)[:, None], np.sin(rolls)[:, None]
    # R = [x y z] @ Rz(roll): the rolled image axes are c x + s y and -s x + c y.
    return np.stack([c * x + s * y, -s * x + c * y, z], axis=2)


def seed_random(bounds_W: np.ndarray, n: int = 70, params: SeedGridParams = SeedGridParams(),
                z_dist: tuple[float, float] = (0.312, 0.464), seed: int = 0) -> CandidateSet:
    """The seed's A3: n random positions in the action box, each pointing at the part's centre."""
    rng = np.random.default_rng(seed)
    lo, hi = action_box(bounds_W, params.eps, *z_dist)
    target = np.asarray(bounds_W, dtype=float).mean(axis=0)
    poses = []
    for _ in range(n):
        p = rng.uniform(lo, hi)
        X = np.eye(4)
        X[:3, :3] = look_at_rotation(target - p, roll=rng.uniform(0, 2 * np.pi))
        X[:3, 3] = p
        poses.append(X)
    return CandidateSet("seed-random", np.array(poses), tuple(f"random {i}" for i in range(n)))


def seed_continuous_bounds(bounds_W: np.ndarray, params: SeedGridParams = SeedGridParams(),
                           z_dist: tuple[float, float] = (0.312, 0.464)) -> tuple[np.ndarray, np.ndarray]:
    """The seed's A4 box over (x, y, z, roll, pitch, yaw) in m and degrees (eq. 5)."""
    lo, hi = action_box(bounds_W, params.eps, *z_dist)
    return np.concatenate([lo, [0.0, 210.0, 0.0]]), np.concatenate([hi, [360.0, 330.0, 360.0]])


def pose_from_seed_action(a: np.ndarray) -> np.ndarray:
    """(x, y, z, roll, pitch, yaw) in m and degrees (the seed's A4) -> X_WS."""
    X = np.eye(4)
    X[:3, :3] = seed_angles_to_rotation(a[3], a[4], a[5])
    X[:3, 3] = a[:3]
    return X


@dataclass(frozen=True)
class SurfaceCandidateParams:
    """Surface-driven views: per anchor sample, the axis along -normal and tilted variants.

    `standoff` None means the middle of the sensor's range. Side faces (normals near horizontal)
    also get views from above at `side_elevations_deg` below the horizontal, which low parts need.
    """

    anchor_spacing: float = 0.06
    standoff: float | None = None
    rolls_deg: tuple[float, ...] = (0.0, 90.0)
    tilts_deg: tuple[float, ...] = (25.0,)
    tilt_directions: int = 4
    side_elevations_deg: tuple[float, ...] = (45.0, 65.0)


def _anchors(samples: SurfaceSamples, spacing: float) -> np.ndarray:
    """Indices of inspectable samples thinned to about one per spacing (voxel grid over position+normal)."""
    idx = np.flatnonzero(samples.inspectable)
    if len(idx) == 0:
        return idx
    key_p = np.floor(samples.points[idx] / spacing).astype(np.int64)
    key_n = np.round(samples.normals[idx] * 2).astype(np.int64)  # split opposite faces of thin walls
    # The six small integers packed into one int64 (17 bits a cell index, 3 a normal's): a 1-D unique is
    # many times faster than one over rows (abc_mesh_1_scale_4: 0.17-0.29 s -> 0.02 s a call). np.unique keeps each key's
    # first occurrence either way, so the anchors are the same.
    cell = key_p - key_p.min(axis=0)
    if cell.max() < (1 << 17):
        packed = (cell[:, 0] << 43) | (cell[:, 1] << 26) | (cell[:, 2] << 9) | \
            ((key_n[:, 0] + 2) << 6) | ((key_n[:, 1] + 2) << 3) | (key_n[:, 2] + 2)
        _, first = np.unique(packed, return_index=True)
    else:  # a part thousands of anchor spacings across: unique over the rows themselves
        _, first = np.unique(np.concatenate([key_p, key_n], axis=1), axis=0, return_index=True)
    return idx[np.sort(first)]


def surface_views(samples: SurfaceSamples, depth_range: tuple[float, float],
                  params: SurfaceCandidateParams = SurfaceCandidateParams()) -> CandidateSet:
    """Views that look at anchor samples along their normals, tilted, and from above for side faces.

    Per anchor, in order: the axis along -normal, its tilts, then (side faces) the views from above; each
    at every roll. Computed for all anchors at once: the plan's four calls on abc_mesh_1_scale_4 (its
    surface set and the reference set's three stand-offs) took 2.2-3.5 s one anchor at a time, 0.11-0.13 s so.
    """
    standoff = params.standoff if params.standoff is not None else 0.5 * (depth_range[0] + depth_range[1])
    anchors = _anchors(samples, params.anchor_spacing)
    p, n = samples.points[anchors], samples.normals[anchors]
    up = np.array([0.0, 0.0, 1.0])
    # Tilts: the axis rotated away from -n in `tilt_directions` directions, about two axes across n.
    t1 = np.cross(n, np.where((np.abs(n[:, 2]) < 0.9)[:, None], up, [1.0, 0.0, 0.0]))
    t1 /= _norms(t1)
    t2 = np.cross(n, t1)
    dirs, valid = [-n], [np.ones(len(n), dtype=bool)]
    for tilt in np.radians(params.tilts_deg):
        for k in range(params.tilt_directions):
            a = 2 * np.pi * k / params.tilt_directions
            dirs.append(-np.cos(tilt) * n + np.sin(tilt) * (np.cos(a) * t1 + np.sin(a) * t2))
            valid.append(valid[0])
    n_h = n - up * n[:, 2:3]
    h = _norms(n_h)[:, 0]
    side = h > 0.7  # a side face: look at it from above as well
    n_h = n_h / np.where(side, h, 1.0)[:, None]
    for el in np.radians(params.side_elevations_deg):
        dirs.append(-np.cos(el) * n_h - np.sin(el) * up)
        valid.append(side)
    d = np.stack(dirs, axis=1)                        # (anchors, slots, 3)
    d = d / _norms(d.reshape(-1, 3)).reshape(d.shape[0], d.shape[1], 1)
    keep = np.stack(valid, axis=1) & (d[..., 2] <= 0.2)  # the sensor cannot look up from below the table
    a_idx, s_idx = np.nonzero(keep)                  # anchor-major, then slot: the order of the views
    rolls = np.radians(params.rolls_deg)
    n_rolls = len(rolls)
    d = np.repeat(d[a_idx, s_idx], n_rolls, axis=0)
    points = np.repeat(p[a_idx], n_rolls, axis=0) - d * standoff
    poses = np.tile(np.eye(4), (len(d), 1, 1))
    if len(d):
        poses[:, :3, :3] = look_at_rotations(d, np.tile(rolls, len(a_idx)))
        poses[:, :3, 3] = points
    labels = tuple(f"surface sample {i}" for i in np.repeat(anchors[a_idx], n_rolls))
    return CandidateSet("surface", poses, labels)


def _norms(v: np.ndarray) -> np.ndarray:
    """(n, 1) Euclidean norms of the rows of v (n, 3): bit for bit np.linalg.norm's of each row alone (an
    einsum's differ in the last bits, and so would the candidates)."""
    return np.linalg.norm(v, axis=1, keepdims=True)
