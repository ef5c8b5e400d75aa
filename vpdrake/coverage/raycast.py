"""Occlusion by ray casting: the cell's visual geometry in Embree (Open3D), one ray from each camera to each sample.

The renderer (vpdrake.coverage.engine) rasterises one depth image per camera at 320 px and compares
each sample's depth with its pixel. For the visibility matrix this casts the ray from the camera to the
sample instead: no pixel grid, only the rays that matter, and one process whatever the part's size
(Embree threads the casts), so memory does not grow with workers. The test is the renderer's: a sample
is hidden when geometry lies between the near clipping plane and `depth_tolerance` in front of it.

The scene is the Drake plant's own perception geometry (`populate_plant`): the world's (table, part,
the welded robot base) in one Embree scene, every moving body's in its own scene in its body frame,
which a view's rays enter transformed by that body's pose (rigid, so the ray parameter is unchanged).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import trimesh

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.coverage.measurement import depth_tolerance
from vpdrake.coverage.visibility import camera_frame_mask, camera_poses
from vpdrake.mesh.workpieces import Workpiece

# Facets of a cylinder's tessellation: the chord deviates 0.12 % of the radius (under 0.1 mm on the arm).
CYLINDER_SECTIONS = 64


@dataclass(frozen=True)
class _Body:
    """A moving body's geometry: its Embree scene and bounding box, both in the body frame."""

    index: object            # Drake BodyIndex
    scene: object            # open3d.t.geometry.RaycastingScene
    corners: np.ndarray      # (8, 3) of the geometry's bounding box, body frame


def _shape_mesh(shape) -> trimesh.Trimesh:
    """A Drake shape as a triangle mesh in its geometry frame (the shapes a cell's visual geometry uses)."""
    from pydrake.geometry import Box, Convex, Cylinder, Mesh, Sphere

    if isinstance(shape, Box):
        return trimesh.creation.box(extents=[shape.width(), shape.depth(), shape.height()])
    if isinstance(shape, Cylinder):
        return trimesh.creation.cylinder(radius=shape.radius(), height=shape.length(), sections=CYLINDER_SECTIONS)
    if isinstance(shape, Sphere):
        return trimesh.creation.icosphere(subdivisions=3, radius=shape.radius())
    if isinstance(shape, (Mesh, Convex)):
        m = trimesh.load(str(shape.source().path()), force="mesh", process=False)
        m.apply_scale(shape.scale3())
        return m
    raise TypeError(f"ray casting does not know Drake shape {type(shape).__name__}")


@functools.cache
def _open3d():
    """open3d, imported whole: a signal during its extension's start-up would leave it half-initialised
    (pybind11 "initialization failed", and an exit status of 1 at shutdown), so it waits until the import ends."""
    from vpdrake.util.critical import critical_section

    with critical_section():
        import open3d
    return open3d


def _scene(vertices: np.ndarray, faces: np.ndarray):
    o3d = _open3d()

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)))
    return scene


def _occluded(scene, rays: np.ndarray) -> np.ndarray:
    """Rays (n, 6) [origin, segment] that hit the scene before the segment's end (t < 1)."""
    o3d = _open3d()

    if not len(rays):
        return np.zeros(0, dtype=bool)
    return scene.test_occlusions(o3d.core.Tensor(np.ascontiguousarray(rays, dtype=np.float32)),
                                 tnear=0.0, tfar=1.0).numpy()


def part_scene(workpiece: Workpiece, fixed: trimesh.Trimesh):
    """The part's triangles in the world with the cell's fixed geometry (`fixed`, world frame), as one Embree
    scene (the same in every mode: neither moves)."""
    m = trimesh.util.concatenate([workpiece.mesh_in_world(), fixed])
    return _scene(m.vertices, m.faces)


class CellRayScene:
    """The cell's perception geometry for occlusion rays, posed by joint positions (robot) or a sensor pose (alone).

    The part comes from its mesh in memory (`part`: a scene of `part_scene`, shared between modes), not
    from the plant, which would parse the mesh file once more.
    """

    def __init__(self, config: CellConfig, workpiece: Workpiece, spec: SensorSpec, mode: str = "robot",
                 part=None) -> None:
        from pydrake.geometry import Role
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        from vpdrake.cell.diagram import populate_plant

        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        populate_plant(plant, config, workpiece, spec, mode, workpiece_visual=False)
        plant.Finalize()
        self.plant, self._context, self._config = plant, plant.CreateDefaultContext(), config
        self._sensor = plant.GetBodyByName("n35_sensor")
        inspector = scene_graph.model_inspector()
        world_parts: list[trimesh.Trimesh] = []
        by_body: dict = {}
        for gid in inspector.GetAllGeometryIds(Role.kPerception):
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            m = _shape_mesh(inspector.GetShape(gid))
            m.apply_transform(inspector.GetPoseInFrame(gid).GetAsMatrix4())
            if body.index() == plant.world_body().index():
                world_parts.append(m)
            else:
                # A body welded to the world (the robot's base) is one more body at a constant pose: culled
                # by its box like the arm's links, it costs no cast in most views.
                by_body.setdefault(body.index(), []).append(m)
        # The world body's geometry (the table, the same in every mode) shares the part's scene: one cast.
        self.world = part if part is not None else part_scene(workpiece, trimesh.util.concatenate(world_parts))
        self.bodies: list[_Body] = []
        for index, parts in by_body.items():
            m = trimesh.util.concatenate(parts)
            corners = trimesh.bounds.corners(m.bounds)
            self.bodies.append(_Body(index, _scene(m.vertices, m.faces), corners))
        self._tree = self._links = None
        if mode == "robot":
            self._robot_kinematics()
        elif any(b.index != self._sensor.index() for b in self.bodies):
            raise ValueError("ray scene: the sensor-alone cell moves a body other than the sensor")

    def _robot_kinematics(self) -> None:
        """Each moving body as a link of the committed URDF (the plant parsed the same file) or welded to one."""
        from vpdrake.robot.urdf_tree import load_urdf_tree
        plant, ctx = self.plant, self._context
        urdf = self._config.robot_model().urdf_path
        self._tree = load_urdf_tree(urdf)
        links = {j.child for j in self._tree.joints} | {self._tree.root}
        welds = {plant.get_joint(j).child_body().index(): plant.get_joint(j) for j in plant.GetJointIndices()
                 if plant.get_joint(j).type_name() == "weld"}
        X_W = lambda body: plant.EvalBodyPoseInWorld(ctx, body).GetAsMatrix4()  # noqa: E731
        # Welds are constant: the base in the world and a body on its link, read off the plant once.
        self._X_W_root = X_W(plant.GetBodyByName(self._tree.root))
        self._links = []
        for body in [plant.get_body(b.index) for b in self.bodies] + [self._sensor]:
            if body.name() in links:
                self._links.append((body.name(), np.eye(4)))
            elif body.index() in welds and welds[body.index()].parent_body().name() in links:
                parent = welds[body.index()].parent_body()
                self._links.append((parent.name(), np.linalg.solve(X_W(parent), X_W(body))))
            else:
                raise ValueError(f"ray scene: moving body {body.name()} is neither a link of {urdf.name} "
                                 "nor welded to one")

    def poses_many(self, qs: np.ndarray | None = None,
                   X_WSs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Sensor poses (n, 4, 4) and moving bodies' poses (n, B, 4, 4) for joints qs (n, dof) (mode robot) or
        sensor poses X_WSs (n, 4, 4) (alone): the plant's kinematics in numpy, for a chunk of views at once."""
        if self._tree is None:  # the sensor alone: its body is its frame
            X = np.asarray(X_WSs, dtype=float).reshape(-1, 4, 4)
            return X, np.repeat(X[:, None], len(self.bodies), axis=1)
        qs = np.asarray(qs, dtype=float)
        L = self._tree.link_poses(qs.reshape(-1, qs.shape[-1]))
        X = np.stack([self._X_W_root @ L[link] @ X_LB for link, X_LB in self._links], axis=1)
        return X[:, -1], X[:, :-1]


def segment_rays(X_WC: np.ndarray, points: np.ndarray, z: np.ndarray, occ: SensorSpec) -> np.ndarray:
    """Rays (n, 6) from camera C's near clipping plane to `depth_tolerance` in front of each point (t in [0, 1]);
    z (n,): the points' depths in camera C (the frustum test's).

    Along the ray from the camera centre the depth grows linearly with the ray parameter, so the near
    plane lies at the fraction near / z of the way and the tolerance ends it at 1 - tol(z) / z.
    """
    o = X_WC[:3, 3]
    d = points - o
    near = occ.clipping_near / z
    rays = np.empty((len(points), 6), dtype=np.float32)  # what Embree takes: no conversion later
    rays[:, :3] = o + d * near[:, None]
    rays[:, 3:] = d * (1.0 - depth_tolerance(z, occ) / z - near)[:, None]
    return rays


def _image_planes(spec: SensorSpec) -> np.ndarray:
    """Inward unit normals (4, 3), camera frame, of the planes through the camera centre that bound the image."""
    lo, hi_u, hi_v = -0.5, spec.width - 0.5, spec.height - 0.5
    a_lo, a_hi = (lo - spec.cx) / spec.fx, (hi_u - spec.cx) / spec.fx
    b_lo, b_hi = (lo - spec.cy) / spec.fy, (hi_v - spec.cy) / spec.fy
    n = np.array([[1.0, 0.0, -a_lo], [-1.0, 0.0, a_hi], [0.0, 1.0, -b_lo], [0.0, -1.0, b_hi]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


class SampleBuckets:
    """Samples grouped by cube and normal direction, so a view tests only the groups that can face it inside its frustum.

    Each group keeps a bounding sphere and a normal cone (mean normal, half-angle): a group is skipped
    when its sphere misses the frustum or depth range, or when every normal of the cone is turned
    further than the maximum incidence from every direction the sphere can be seen from.
    """

    def __init__(self, points: np.ndarray, normals: np.ndarray, spec: SensorSpec, size: float = 0.04) -> None:
        # 26 normal bins: the sign pattern of the normal's components beyond +-cos(67.5 deg) of each axis.
        nbin = np.clip(np.round(normals * 1.3), -1, 1).astype(np.int64)
        keys = np.hstack([np.floor(points / size).astype(np.int64), nbin])
        self.order = np.lexsort(keys.T[::-1])
        _, self.starts, self.counts = np.unique(keys[self.order], axis=0, return_index=True, return_counts=True)
        p, n = points[self.order], normals[self.order]
        self.centres = np.add.reduceat(p, self.starts, axis=0) / self.counts[:, None]
        self.radii = np.maximum.reduceat(np.linalg.norm(p - np.repeat(self.centres, self.counts, axis=0), axis=1),
                                         self.starts)
        mean = np.add.reduceat(n, self.starts, axis=0)
        self.axes = mean / np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-12)
        cos = np.einsum("ij,ij->i", n, np.repeat(self.axes, self.counts, axis=0))
        cone = np.arccos(np.clip(np.minimum.reduceat(cos, self.starts), -1.0, 1.0))
        # Seen from at least depth_min - r away, a sphere of radius r spans at most asin(r / (depth_min - r)):
        # a normal turned further than max incidence + cone + that from every camera faces none of them.
        r = self.radii
        span = np.arcsin(np.clip(r / np.maximum(spec.depth_min - r, 1e-9), 0.0, 1.0))
        span[r >= spec.depth_min] = np.pi
        self.cos_facing = np.cos(np.minimum(np.pi, np.radians(spec.max_incidence_deg) + cone + span))
        self.spec, self.planes = spec, _image_planes(spec)
        self.points, self.normals = points, normals

    def candidates(self, X_WCs: list[np.ndarray], groups: np.ndarray | None = None) -> np.ndarray:
        """Sorted sample indices of the groups that every camera could measure (a superset of what it does).

        `groups`: the indices of the groups to test (default all)."""
        spec = self.spec
        idx = np.arange(len(self.centres)) if groups is None else groups
        # Centres and cone axes in the first camera's frame; the others differ by a shift (camera_poses).
        R, t0 = X_WCs[0][:3, :3], X_WCs[0][:3, 3]
        c0, a, rr = (self.centres[idx] - t0) @ R, self.axes[idx] @ R, self.radii[idx]
        for X_WC in X_WCs:
            c = c0 - R.T @ (X_WC[:3, 3] - t0)
            ok = (c[:, 2] >= spec.depth_min - rr) & (c[:, 2] <= spec.depth_max + rr)
            ok &= np.all(c @ self.planes.T >= -rr[:, None], axis=1)
            # Facing: the ray to the camera, -c, within the cone's reach of its axis.
            ok &= -np.einsum("ij,ij->i", c, a) >= self.cos_facing[idx] * np.linalg.norm(c, axis=1)
            idx, c0, a, rr = idx[ok], c0[ok], a[ok], rr[ok]
        # The kept groups' runs of `order`, gathered without touching the others.
        counts = self.counts[idx]
        run_start = np.repeat(self.starts[idx] - np.cumsum(counts) + counts, counts)
        return np.sort(self.order[run_start + np.arange(int(counts.sum()))])

    def unoccluded(self, X_WCs: list[np.ndarray], skip: np.ndarray | None = None,
                   groups: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """The samples every camera would measure with nothing in the way (frustum, depth range, incidence),
        sorted; also their positions in the first camera's frame (3, m) and each camera's shift from it in
        that frame. `skip` (n,): samples left untested; `groups`: the groups that may hold a sample outside `skip`
        (a superset will do; default: found from `skip`, which costs a pass over every sample).

        The cameras differ by a translation only (`camera_poses`), so the samples are brought into the
        first camera's frame once and into the others' by a shift.
        """
        if skip is None:
            cand = self.candidates(X_WCs)
        else:
            cand = self.candidates(X_WCs, self.groups_with(~skip) if groups is None else groups)
            cand = cand[~skip[cand]]
        R, t0 = X_WCs[0][:3, :3], X_WCs[0][:3, 3]
        # Rows x, y, z (contiguous, the tests' layout); normals alike.
        p_C = R.T @ np.take(self.points, cand, axis=0).T - (R.T @ t0)[:, None]
        n_C = R.T @ np.take(self.normals, cand, axis=0).T
        shifts = [R.T @ (X_WC[:3, 3] - t0) for X_WC in X_WCs]
        idx = np.arange(len(cand))
        for shift in shifts:
            sub = np.take(p_C, idx, axis=1) - shift[:, None]
            idx = idx[camera_frame_mask(sub, np.take(n_C, idx, axis=1), self.spec)]
        return cand[idx], np.take(p_C, idx, axis=1), shifts

    def groups_with(self, mask: np.ndarray) -> np.ndarray:
        """Indices of the groups holding at least one sample of `mask` (n,)."""
        return np.flatnonzero(np.logical_or.reduceat(mask[self.order], self.starts))


class RayMeasurer:
    """What each view measures, occlusion by ray casting: frustum, range and incidence as the renderer's path, then rays."""

    def __init__(self, config: CellConfig, workpiece: Workpiece, samples, spec: SensorSpec, occlusion_spec: SensorSpec,
                 camera_offsets: list[np.ndarray]) -> None:
        self.config, self.workpiece, self.samples = config, workpiece, samples
        self.spec, self.occ, self.offsets = spec, occlusion_spec, camera_offsets
        self.buckets = SampleBuckets(samples.points, samples.normals, spec)
        self._scenes: dict[str, CellRayScene] = {}
        self._corners: dict[str, np.ndarray] = {}

    def scene(self, mode: str) -> CellRayScene:
        """The ray scene for "robot" (joints) or "sensor" (the sensor alone), built once."""
        if mode not in self._scenes:
            part = next(iter(self._scenes.values())).world if self._scenes else None
            sc = CellRayScene(self.config, self.workpiece, self.occ, mode, part)
            self._scenes[mode] = sc
            self._corners[mode] = np.array([b.corners for b in sc.bodies]).reshape(-1, 8, 3)
        return self._scenes[mode]

    def _bodies_in_view(self, mode: str, X_WCs: list[np.ndarray], X_WB: np.ndarray) -> np.ndarray:
        """Mask (cameras, bodies) of moving bodies whose bounding box is not wholly outside each camera's rays."""
        c_W = np.einsum("bij,bkj->bki", X_WB[:, :3, :3], self._corners[mode]) + X_WB[:, None, :3, 3]
        R, t0 = X_WCs[0][:3, :3], X_WCs[0][:3, 3]
        c0 = (c_W - t0) @ R
        out = []
        for X_WC in X_WCs:
            c_C = c0 - R.T @ (X_WC[:3, 3] - t0)
            z = c_C[..., 2]
            outside = np.all(z < self.occ.clipping_near, axis=1) | np.all(z > self.spec.depth_max, axis=1)
            outside |= np.any(np.all(c_C @ self.buckets.planes.T < 0, axis=1), axis=1)
            out.append(~outside)
        return np.array(out).reshape(len(X_WCs), -1)

    def measure(self, mode: str, X_WCs: list[np.ndarray], X_WB: np.ndarray, skip: np.ndarray | None = None,
                groups: np.ndarray | None = None) -> np.ndarray:
        """Sorted indices of the samples measured by cameras X_WCs with the moving bodies at X_WB (B, 4, 4).

        `skip` (n,): samples left untested (never in the result), e.g. those a union already holds; `groups`: as
        `SampleBuckets.unoccluded`'s.
        """
        idx, p_C, shifts = self.buckets.unoccluded(X_WCs, skip, groups)
        p = np.take(self.samples.points, idx, axis=0)
        sc = self._scenes[mode]
        in_view = self._bodies_in_view(mode, X_WCs, X_WB) if len(sc.bodies) and len(idx) else None
        for i, (X_WC, shift) in enumerate(zip(X_WCs, shifts)):
            if not len(idx):
                break
            rays = segment_rays(X_WC, p, p_C[2] - shift[2], self.occ)
            hit = _occluded(sc.world, rays)
            if in_view is not None:
                for b in np.flatnonzero(in_view[i]):
                    free = np.flatnonzero(~hit)
                    R_b, t_b = X_WB[b, :3, :3], X_WB[b, :3, 3]
                    # Into the body frame: origins p -> R^T (p - t), directions d -> R^T d (row vectors: x @ R).
                    hit[free] |= _occluded(sc.bodies[b].scene, np.hstack([(rays[free, :3] - t_b) @ R_b,
                                                                          rays[free, 3:] @ R_b]))
            idx, p, p_C = idx[~hit], p[~hit], p_C[:, ~hit]
        return idx.astype(np.int32)

    def _posed_many(self, poses: np.ndarray, qs: np.ndarray | None) -> list[tuple[str, list[np.ndarray], np.ndarray]]:
        """Per view, its mode, camera poses and moving bodies' poses (robot at qs[j]; the sensor alone at poses[j]
        where qs is None or row j is not finite)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
        robot = (np.zeros(len(poses), dtype=bool) if qs is None
                 else np.all(np.isfinite(np.asarray(qs, dtype=float).reshape(len(poses), -1)), axis=1))
        out: list = [None] * len(poses)
        for mode, rows in (("robot", np.flatnonzero(robot)), ("sensor", np.flatnonzero(~robot))):
            if not len(rows):
                continue
            sc = self.scene(mode)
            X_WS, X_WB = sc.poses_many(qs=np.asarray(qs, dtype=float)[rows]) if mode == "robot" \
                else sc.poses_many(X_WSs=poses[rows])
            for k, j in enumerate(rows):
                out[j] = (mode, camera_poses(X_WS[k], self.offsets), X_WB[k])
        return out

    def measure_many(self, poses: np.ndarray, qs: np.ndarray | None) -> list[np.ndarray]:
        """Per view, the sorted indices of the samples it measures (robot at qs[j]; sensor alone where qs is None / NaN).

        One thread: Embree threads each cast, and Python threads over views measured no faster (the GIL).
        Measured side by side, all views' tests in one array per step were no faster either: the cost is
        the arithmetic per (view, sample), not Python's per view.
        """
        return [self.measure(*posed) for posed in self._posed_many(poses, qs)]

    def add_to_union(self, known: np.ndarray, poses: np.ndarray, qs: np.ndarray | None) -> None:
        """Mark in `known` (n,) every sample one of the views measures; each view tests only the samples still unmarked.

        Where only the union counts (the area bases), a view costs what is still unknown: once the views
        so far cover most of the part, little.
        """
        # The groups still holding an unknown sample, found once for the batch: as the union grows they are a
        # superset, and each view still skips what is known by then.
        groups = self.buckets.groups_with(~known)
        for posed in self._posed_many(poses, qs):
            known[self.measure(*posed, skip=known, groups=groups)] = True
