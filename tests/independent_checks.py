"""Independent references for tests of coverage: trimesh ray casting per point, for either camera model, with
the arm in view or without.

tests/raycast.py scores a whole plan as a fraction of the mesh area from its own samples (both N35
cameras). This module answers per point (so a test can compare a covered-sample mask, its regions or a
single view's gain sample by sample), for the single-camera model too, and can put the arm in the way: the
UR10e URDF's own visual shapes (cylinders and boxes) posed by Drake's forward kinematics on the tests'
own plant of the URDF, each segment from a point to a camera tested against them in closed form. Nothing here imports
vpdrake: the pinhole test is written from the sensor file's numbers, the part's occlusion is rays against
its trimesh mesh.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from conftest import UR10E_URDF


def camera_centres(X_WS: np.ndarray, sensor: dict, cameras: str = "stereo") -> list[np.ndarray]:
    """World positions of the cameras of sensor pose X_WS: the two N35 cameras baseline/2 either side of the
    optical frame's origin along its x axis ("stereo"), or the origin itself ("single")."""
    if cameras == "single":
        return [X_WS[:3, 3].copy()]
    assert cameras == "stereo", cameras
    half = sensor["baseline"] / 2
    return [X_WS[:3, 3] + X_WS[:3, 0] * dx for dx in (-half, half)]


def _seen_from(tracers, pts: np.ndarray, nrm: np.ndarray, X: np.ndarray, sensor: dict, cameras: str,
               ask: np.ndarray, arm=None) -> np.ndarray:
    """(n,) bool: the points among `ask` that every camera of sensor pose X measures, no tracer's mesh between
    (nor a shape of `arm`, an ArmPose)."""
    cos_max = np.cos(np.radians(sensor["max_incidence_deg"]))
    both = ask.copy()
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
        with np.errstate(divide="ignore", invalid="ignore"):
            ok &= np.einsum("ij,ij->i", nrm, to_c) / d >= cos_max
        for tracer in tracers:
            idx = np.flatnonzero(ok & both)
            if not len(idx):
                break
            dirs = to_c[idx] / d[idx, None]
            locs, ray_i, _ = tracer.intersects_location(pts[idx], dirs, multiple_hits=False)
            if len(ray_i):
                # The first hit along the ray from the point: blocked when it lies before the camera.
                near = np.linalg.norm(np.reshape(locs, (-1, 3)) - pts[idx][ray_i], axis=1) < d[idx][ray_i]
                ok[idx[ray_i[near]]] = False
        idx = np.flatnonzero(ok & both)
        if arm is not None and len(idx):
            ok[idx[arm.blocks(pts[idx], c)]] = False
        both &= ok
    return both


def _tracers(mesh_W):
    import trimesh

    return [trimesh.ray.ray_triangle.RayMeshIntersector(mesh_W)]


def raycast_seen(mesh_W, points: np.ndarray, normals: np.ndarray, views, sensor: dict, cameras: str = "stereo",
                 arms=None) -> np.ndarray:
    """(len(views), n) bool: point i is measured from view j when every camera of the view has it inside its
    image and depth range, within max_incidence_deg of its normal, and no triangle of the mesh (nor a shape
    of arms[j], the arm's ArmPose for view j, where given) between them."""
    pts = np.asarray(points, dtype=float) + 1e-5 * np.asarray(normals, dtype=float)  # off its own triangle
    nrm = np.asarray(normals, dtype=float)
    arms = [None] * len(views) if arms is None else list(arms)
    assert len(arms) == len(views)
    part = _tracers(mesh_W)
    every = np.ones(len(pts), dtype=bool)
    return np.array([_seen_from(part, pts, nrm, np.asarray(X, dtype=float), sensor, cameras, every, arm)
                     for X, arm in zip(views, arms)]).reshape(len(views), len(pts))


def raycast_union(mesh_W, points: np.ndarray, normals: np.ndarray, views, sensor: dict,
                  cameras: str = "stereo") -> np.ndarray:
    """(n,) bool: raycast_seen(...).any(axis=0) without arms, casting only for the points no earlier view has
    seen (fast for hundreds of overlapping views)."""
    pts = np.asarray(points, dtype=float) + 1e-5 * np.asarray(normals, dtype=float)
    nrm = np.asarray(normals, dtype=float)
    part = _tracers(mesh_W)
    seen = np.zeros(len(pts), dtype=bool)
    for X in views:
        seen |= _seen_from(part, pts, nrm, np.asarray(X, dtype=float), sensor, cameras, ~seen)
    return seen


class ArmPose:
    """The arm's shapes at one set of joints: (kind, half extents or (radius, half length), X_WG) per shape."""

    def __init__(self, shapes: list[tuple[str, np.ndarray, np.ndarray]]) -> None:
        self.shapes = shapes

    def blocks(self, pts: np.ndarray, c: np.ndarray) -> np.ndarray:
        """(n,) bool: the open segment from each point to c passes through a shape (closed form per shape)."""
        hit = np.zeros(len(pts), dtype=bool)
        for kind, dims, X in self.shapes:
            a = (pts - X[:3, 3]) @ X[:3, :3]          # the segment's ends in the shape's frame
            d = (np.asarray(c) - X[:3, 3]) @ X[:3, :3] - a
            hit |= _segment_hits_box(a, d, dims) if kind == "box" else _segment_hits_cylinder(a, d, *dims)
        return hit


def _segment_hits_box(a: np.ndarray, d: np.ndarray, half: np.ndarray) -> np.ndarray:
    """a + t d, t in (0, 1), meets the box |x_i| <= half_i (slabs)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - a) / d, (half - a) / d
    lo = np.where(d == 0, np.where(np.abs(a) <= half, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=1)
    hi = np.where(d == 0, np.where(np.abs(a) <= half, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=1)
    return (lo <= hi) & (hi > 1e-9) & (lo < 1.0 - 1e-9)


def _segment_hits_cylinder(a: np.ndarray, d: np.ndarray, r: float, h: float) -> np.ndarray:
    """a + t d, t in (0, 1), meets the solid cylinder x^2 + y^2 <= r^2, |z| <= h: the t interval inside the
    infinite cylinder intersected with the one between the end planes."""
    A = d[:, 0] ** 2 + d[:, 1] ** 2
    B = 2 * (a[:, 0] * d[:, 0] + a[:, 1] * d[:, 1])
    C = a[:, 0] ** 2 + a[:, 1] ** 2 - r * r
    disc = B * B - 4 * A * C
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        lo_r, hi_r = (-B - sq) / (2 * A), (-B + sq) / (2 * A)
        tz1, tz2 = (-h - a[:, 2]) / d[:, 2], (h - a[:, 2]) / d[:, 2]
    parallel = A < 1e-18   # along the axis: inside the radius or not at all
    lo_r = np.where(parallel, np.where(C <= 0, -np.inf, np.inf), np.where(disc >= 0, lo_r, np.inf))
    hi_r = np.where(parallel, np.where(C <= 0, np.inf, -np.inf), np.where(disc >= 0, hi_r, -np.inf))
    flat = d[:, 2] == 0
    lo_z = np.where(flat, np.where(np.abs(a[:, 2]) <= h, -np.inf, np.inf), np.minimum(tz1, tz2))
    hi_z = np.where(flat, np.where(np.abs(a[:, 2]) <= h, np.inf, -np.inf), np.maximum(tz1, tz2))
    lo, hi = np.maximum(lo_r, lo_z), np.minimum(hi_r, hi_z)
    return (lo <= hi) & (hi > 1e-9) & (lo < 1.0 - 1e-9)


class ArmShapes:
    """The arm's visual shapes, posed at joints q: the URDF in a Drake plant of the tests' (conftest.DrakeArm,
    base_link welded at X_W_base), every illustration geometry's pose from that plant's SceneGraph. The cell's sensor
    and bracket are not in the URDF and are not here."""

    def __init__(self, X_W_base: np.ndarray, urdf: Path = UR10E_URDF) -> None:
        from pydrake.geometry import Box, Cylinder, Role

        from conftest import DrakeArm   # the tests' URDF plant with its SceneGraph (a fresh one: its own context)

        arm = DrakeArm(urdf)
        self.plant, self.scene_graph = arm.plant, arm.scene_graph
        self._plant_ctx = arm.plant_context
        self._sg_ctx = self.scene_graph.GetMyContextFromRoot(arm.context)
        self._arm = arm
        inspector = self.scene_graph.model_inspector()
        self._shapes = []
        self.bodies = []   # the body each shape is fixed to, by name, in the order of ArmPose.shapes
        for g in inspector.GetAllGeometryIds(Role.kIllustration):
            self.bodies.append(self.plant.GetBodyFromFrameId(inspector.GetFrameId(g)).name())
            shape = inspector.GetShape(g)
            if isinstance(shape, Cylinder):
                self._shapes.append((g, "cylinder", np.array([shape.radius(), shape.length() / 2])))
            elif isinstance(shape, Box):
                self._shapes.append((g, "box", np.array([shape.width(), shape.depth(), shape.height()]) / 2))
            else:
                raise TypeError(f"no closed-form segment test for {shape}")
        assert len(self._shapes) >= 6
        self.X_W_base = np.asarray(X_W_base, dtype=float)

    def at(self, q) -> ArmPose:
        """The shapes at joints q (6,), in the world."""
        self.plant.SetPositions(self._plant_ctx, np.asarray(q, dtype=float))
        poses = self.scene_graph.get_query_output_port().Eval(self._sg_ctx)
        return ArmPose([(kind, dims, self.X_W_base @ poses.GetPoseInWorld(g).GetAsMatrix4())
                        for g, kind, dims in self._shapes])


@functools.lru_cache(maxsize=4)
def ur10e_arm(base_xyzrpy: tuple[float, ...]) -> ArmShapes:
    """ArmShapes of the bundled UR10e with its base at (x, y, z, roll, pitch, yaw), one per base."""
    from pydrake.math import RigidTransform, RollPitchYaw

    x, y, z, r, p, yaw = base_xyzrpy
    return ArmShapes(RigidTransform(RollPitchYaw(r, p, yaw), [x, y, z]).GetAsMatrix4())


def raycast_fraction(mesh_W, views, sensor: dict, cameras: str = "stereo", n_samples: int = 30_000,
                     seed: int = 3) -> np.ndarray:
    """(len(views),) the fraction of the whole mesh area measured by the first 1, 2, ... views together, from
    this module's own area-uniform samples (trimesh's sampler, not vpdrake's)."""
    import trimesh

    pts, faces = trimesh.sample.sample_surface(mesh_W, n_samples, seed=seed)
    seen = raycast_seen(mesh_W, pts, mesh_W.face_normals[faces], views, sensor, cameras)
    return np.logical_or.accumulate(seen, axis=0).mean(axis=1)
