"""The seed's voxel figure counts only points on the part: checked against a flat plate's closed form."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.scoring import seed_voxel_coverage
from vpdrake.coverage.seed_voxel import SurfaceDistance
from vpdrake.mesh.workpieces import load_workpiece

TOP = 1.02
# 11 mm thick: the plate's top (z 1.031) lies mid-way in a 2 mm voxel layer, so noise cannot split it in two.
PLATE = (0.2, 0.2, 0.011)


def _down(x: float, y: float, z: float) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = [x, y, z]
    return X


def test_surface_distance_matches_a_box_in_closed_form():
    rng = np.random.default_rng(1)
    half = np.array([0.1, 0.05, 0.02])
    box = trimesh.creation.box(2 * half)
    p = rng.uniform(-0.2, 0.2, size=(5000, 3))
    d = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
    inside = -np.max(d, axis=1)  # inside the box: distance to the nearest face
    expected = np.where(np.all(d < 0, axis=1), inside, outside)
    got = SurfaceDistance(box.vertices, box.faces)(p)
    np.testing.assert_allclose(got, expected, atol=2e-6)  # float32 in Open3D


@pytest.fixture(scope="module")
def plate_engine(tmp_path_factory):
    path = tmp_path_factory.mktemp("plate") / "plate.stl"
    trimesh.creation.box(PLATE).export(path)
    wp = load_workpiece(path)  # default placement: centred at (1.25, -0.6), resting on the table
    return CoverageEngine(CellConfig(), wp, load_sensor_spec())


def test_a_plate_seen_from_above_counts_its_top_face_only(plate_engine):
    """Closed form: the top face (0.04 m2) over the whole plate's area; the table around it is not counted."""
    z = TOP + PLATE[2] + 0.4
    got = seed_voxel_coverage(plate_engine, np.array([_down(1.25, -0.6, z)]))
    a, b, c = PLATE
    expected = a * b / (2 * (a * b + a * c + b * c))
    # The 100 x 100 voxel top grows by at most one voxel row on each edge (4 %); the sides add little
    # at near-normal incidence.
    assert expected * 0.97 < got < expected * 1.06


def test_a_pose_over_the_empty_table_counts_nothing(plate_engine):
    assert seed_voxel_coverage(plate_engine, np.array([_down(1.8, -0.6, TOP + 0.4)])) == 0.0


def _open3d_voxel_keys(points: np.ndarray, voxel: float) -> set[tuple[int, int, int]]:
    """The voxels Open3D's VoxelGrid puts the points in, as world-anchored integer indices."""
    import open3d as o3d

    lower = np.floor(points.min(axis=0) / voxel) * voxel - voxel
    upper = np.ceil(points.max(axis=0) / voxel) * voxel + voxel
    grid = o3d.geometry.VoxelGrid.create_from_point_cloud_within_bounds(
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)), voxel, lower, upper)
    origin = np.round(np.asarray(grid.origin) / voxel).astype(np.int64)
    return {tuple(int(c) for c in np.asarray(v.grid_index) + origin) for v in grid.get_voxels()}


def test_voxels_are_the_ones_open3ds_voxel_grid_finds():
    """voxel_keys against Open3D's own VoxelGrid on seeded clouds, points on voxel faces and a hair off them
    included; and each scan's new area is what the union of those voxel sets grows by."""
    from vpdrake.coverage.seed_voxel import SeedVoxelCoverage, voxel_keys

    rng = np.random.default_rng(7)
    voxel = 0.002
    union: set = set()
    acc = SeedVoxelCoverage(voxel=voxel, smooth=False)
    for t in range(40):
        pts = rng.uniform(-0.05, 0.05, (int(rng.integers(1, 3000)), 3)) + rng.uniform(-2, 2, 3)
        if t % 3 == 0:
            pts = np.round(pts / voxel) * voxel
        elif t % 3 == 1:
            pts = np.round(pts / voxel) * voxel + rng.choice([-1e-12, 0.0, 1e-12], pts.shape)
        expected = _open3d_voxel_keys(pts, voxel)
        keys = voxel_keys(pts, voxel)
        idx = np.stack([(keys >> 42) - (1 << 20), ((keys >> 21) & ((1 << 21) - 1)) - (1 << 20),
                        (keys & ((1 << 21) - 1)) - (1 << 20)], axis=1)
        assert {tuple(int(c) for c in r) for r in idx} == expected and np.all(np.diff(keys) > 0)
        new = acc.add(pts)
        assert new == pytest.approx(len(expected - union) * voxel**2, abs=1e-15)
        union |= expected
    assert acc.area == pytest.approx(len(union) * voxel**2)
