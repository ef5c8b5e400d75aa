"""Independent references for tests of coverage: trimesh ray casting per point, for either camera model, with
the arm in view or without.

tests/raycast.py scores a whole plan as a fraction of the mesh area from its own samples (both N35
cameras). This module answers per point (so a test can compare a covered-sample mask, its regions or a
single view's gain sample by sample), for the single-camera model too, and can put the arm in the way: the
UR10e URDF's own visual shapes posed by Drake's forward kinematics on a plant built here. Nothing here
imports vpdrake: the pinhole test is written from the sensor file's numbers, occlusion is rays against
trimesh meshes.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

UR10E_URDF = Path(__file__).resolve().parents[1] / "models" / "ur10e" / "ur10e.urdf"


def camera_centres(X_WS: np.ndarray, sensor: dict, cameras: str = "stereo") -> list[np.ndarray]:
    """World positions of the cameras of sensor pose X_WS: the two N35 cameras baseline/2 either side of the
    optical frame's origin along its x axis ("stereo"), or the origin itself ("single")."""
    if cameras == "single":
        return [X_WS[:3, 3].copy()]
    assert cameras == "stereo", cameras
    half = sensor["baseline"] / 2
    return [X_WS[:3, 3] + X_WS[:3, 0] * dx for dx in (-half, half)]


def _seen_from(tracers, pts: np.ndarray, nrm: np.ndarray, X: np.ndarray, sensor: dict, cameras: str,
               ask: np.ndarray) -> np.ndarray:
    """(n,) bool: the points among `ask` that every camera of sensor pose X measures, no tracer's mesh between."""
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
        both &= ok
    return both


def _tracers(mesh_W, arm_W):
    import trimesh

    return [trimesh.ray.ray_triangle.RayMeshIntersector(m) for m in (mesh_W, arm_W) if m is not None]


def raycast_seen(mesh_W, points: np.ndarray, normals: np.ndarray, views, sensor: dict, cameras: str = "stereo",
                 arms=None) -> np.ndarray:
    """(len(views), n) bool: point i is measured from view j when every camera of the view has it inside its
    image and depth range, within max_incidence_deg of its normal, and no triangle of the mesh (nor of
    arms[j], the arm's mesh for view j where given) between them."""
    pts = np.asarray(points, dtype=float) + 1e-5 * np.asarray(normals, dtype=float)  # off its own triangle
    nrm = np.asarray(normals, dtype=float)
    arms = [None] * len(views) if arms is None else list(arms)
    assert len(arms) == len(views)
    part = _tracers(mesh_W, None)
    every = np.ones(len(pts), dtype=bool)
    return np.array([_seen_from(part + _tracers(None, arm), pts, nrm, np.asarray(X, dtype=float), sensor, cameras,
                                every) for X, arm in zip(views, arms)]).reshape(len(views), len(pts))


def raycast_union(mesh_W, points: np.ndarray, normals: np.ndarray, views, sensor: dict,
                  cameras: str = "stereo") -> np.ndarray:
    """(n,) bool: raycast_seen(...).any(axis=0) without arms, casting only for the points no earlier view has
    seen (fast for hundreds of overlapping views)."""
    pts = np.asarray(points, dtype=float) + 1e-5 * np.asarray(normals, dtype=float)
    nrm = np.asarray(normals, dtype=float)
    part = _tracers(mesh_W, None)
    seen = np.zeros(len(pts), dtype=bool)
    for X in views:
        seen |= _seen_from(part, pts, nrm, np.asarray(X, dtype=float), sensor, cameras, ~seen)
    return seen


class ArmMeshes:
    """The arm's visual shapes as one trimesh in the world at joints q: the URDF parsed into a Drake plant built
    here (base_link welded at X_W_base), every illustration geometry's shape meshed by trimesh and posed by
    that plant's SceneGraph. The cell's sensor and bracket are not in the URDF and are not here."""

    def __init__(self, X_W_base: np.ndarray, urdf: Path = UR10E_URDF) -> None:
        from pydrake.geometry import Role
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        Parser(self.plant).AddModels(str(urdf))
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName("base_link"))
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self._plant_ctx = self.plant.GetMyMutableContextFromRoot(self.context)
        self._sg_ctx = self.scene_graph.GetMyContextFromRoot(self.context)
        inspector = self.scene_graph.model_inspector()
        self._shapes = [(g, _shape_mesh(inspector.GetShape(g))) for g in inspector.GetAllGeometryIds(Role.kIllustration)]
        assert len(self._shapes) >= 6
        self.X_W_base = np.asarray(X_W_base, dtype=float)

    def at(self, q):
        """One trimesh of every visual shape at joints q (6,), in the world."""
        import trimesh

        self.plant.SetPositions(self._plant_ctx, np.asarray(q, dtype=float))
        poses = self.scene_graph.get_query_output_port().Eval(self._sg_ctx)
        parts = []
        for g, m in self._shapes:
            m = m.copy()
            m.apply_transform(self.X_W_base @ poses.GetPoseInWorld(g).GetAsMatrix4())
            parts.append(m)
        return trimesh.util.concatenate(parts)


def _shape_mesh(shape):
    import trimesh
    from pydrake.geometry import Box, Cylinder, Sphere

    if isinstance(shape, Cylinder):
        return trimesh.creation.cylinder(shape.radius(), shape.length(), sections=48)
    if isinstance(shape, Box):
        return trimesh.creation.box((shape.width(), shape.depth(), shape.height()))
    if isinstance(shape, Sphere):
        return trimesh.creation.icosphere(3, shape.radius())
    raise TypeError(f"no trimesh for {shape}")


@functools.lru_cache(maxsize=4)
def ur10e_arm(base_xyzrpy: tuple[float, ...]) -> ArmMeshes:
    """ArmMeshes of the bundled UR10e with its base at (x, y, z, roll, pitch, yaw), one per base."""
    from pydrake.math import RigidTransform, RollPitchYaw

    x, y, z, r, p, yaw = base_xyzrpy
    return ArmMeshes(RigidTransform(RollPitchYaw(r, p, yaw), [x, y, z]).GetAsMatrix4())


def raycast_fraction(mesh_W, views, sensor: dict, cameras: str = "stereo", n_samples: int = 30_000,
                     seed: int = 3) -> np.ndarray:
    """(len(views),) the fraction of the whole mesh area measured by the first 1, 2, ... views together, from
    this module's own area-uniform samples (trimesh's sampler, not vpdrake's)."""
    import trimesh

    pts, faces = trimesh.sample.sample_surface(mesh_W, n_samples, seed=seed)
    seen = raycast_seen(mesh_W, pts, mesh_W.face_normals[faces], views, sensor, cameras)
    return np.logical_or.accumulate(seen, axis=0).mean(axis=1)
