"""The part-relative action set: view directions over the upper hemisphere x stand-offs, aimed at the part.

The same rule builds it for any part: direction u (from the part towards the sensor) and stand-off d
put the sensor at c + u (h(u) + d), looking along -u, where c is the centre of the part's world
bounding box and h(u) how far the part's surface reaches towards the sensor near the axis. So the
views scale with the part and every stand-off lies within the sensor's depth range of the near
surface. Reachability (closed-form IK, limits, collisions, the best roll) gives the action mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpdrake.cell.sensor import SensorSpec
from vpdrake.views.candidates import CandidateSet, look_at_rotation

N_DIRECTIONS = 128
# Stand-offs as fractions of the sensor's depth range [depth_min, depth_max] (N35: 0.342 and 0.426 m).
STANDOFF_FRACTIONS = (0.2, 0.75)
# Lowest elevation of a view direction above the horizontal: lower views look under the table edge.
MIN_ELEVATION_DEG = 15.0
# Samples within this share of the image's half-height footprint of the axis set h(u).
AXIS_RADIUS_SHARE = 0.5
# h(u) is read from at most this many surface points (an even stride through them): about the density of
# the 8 mm training samples on a large part, and a fifth of the time on the planner's 4 mm samples.
MAX_REACH_POINTS = 10_000


@dataclass(frozen=True)
class ActionSet:
    """A part's actions: poses X_WS (A, 4, 4) at their nominal roll, unit directions u (A, 3), stand-offs (A,) m.

    Action a = s * n_directions + i: stand-off s, direction i.
    """

    poses: np.ndarray
    directions: np.ndarray
    standoffs: np.ndarray
    centre: np.ndarray  # (3,) world bounding-box centre the views aim at

    def __len__(self) -> int:
        return len(self.poses)

    def candidates(self, name: str = "generalist") -> CandidateSet:
        """The actions as a CandidateSet (for the roll search and the plan pipeline)."""
        labels = tuple(f"dir {a % N_DIRECTIONS} standoff {self.standoffs[a]:.3f}" for a in range(len(self)))
        return CandidateSet(name, self.poses, labels)


def hemisphere_directions(n: int = N_DIRECTIONS, min_elevation_deg: float = MIN_ELEVATION_DEG) -> np.ndarray:
    """n unit vectors (n, 3) spread evenly (Fibonacci spiral, equal area) over the cap z >= sin(min elevation)."""
    z_lo = np.sin(np.radians(min_elevation_deg))
    k = np.arange(n) + 0.5
    z = 1.0 - k / n * (1.0 - z_lo)  # equal steps in z are equal areas on a sphere
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z**2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def surface_reach(points: np.ndarray, centre: np.ndarray, u: np.ndarray, radii: list[float]) -> list[float]:
    """How far (m) along u from centre the surface points within each radius of the axis reach (0 if none)."""
    rel = points - centre
    along = rel @ u
    off_axis = np.linalg.norm(rel - np.outer(along, u), axis=1)
    out = []
    for radius in radii:
        near = along[off_axis <= radius]
        out.append(float(max(near.max(), 0.0)) if len(near) else 0.0)
    return out


def build_actions(points_W: np.ndarray, bounds_W: np.ndarray, spec: SensorSpec,
                  n_directions: int = N_DIRECTIONS) -> ActionSet:
    """The action set for a part from its surface points (n, 3) and world AABB (2, 3), both m."""
    centre = np.asarray(bounds_W, dtype=float).mean(axis=0)
    dirs = hemisphere_directions(n_directions)
    standoffs = [spec.depth_min + f * (spec.depth_max - spec.depth_min) for f in STANDOFF_FRACTIONS]
    pts = np.asarray(points_W, dtype=float)
    pts = pts[::max(1, -(-len(pts) // MAX_REACH_POINTS))]
    radii = [AXIS_RADIUS_SHARE * (spec.height / 2) / spec.fy * d for d in standoffs]
    reach = np.array([surface_reach(pts, centre, u, radii) for u in dirs])  # (D, stand-offs)
    poses, us, ds = [], [], []
    for k, d in enumerate(standoffs):
        for i, u in enumerate(dirs):
            X = np.eye(4)
            X[:3, :3] = look_at_rotation(-u)
            X[:3, 3] = centre + u * (reach[i, k] + d)
            poses.append(X), us.append(u), ds.append(d)
    return ActionSet(np.array(poses), np.array(us), np.array(ds), centre)
