"""Rendering the bundled parts in the Drake cell: depth against an independent ray cast, noise statistics."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from vpdrake.cell.config import CellConfig
from vpdrake.mesh.workpieces import list_workpieces, load_workpiece
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.cell.diagram import Cell


def _down_view(p: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])  # quaternion (qx, qy, qz, qw) = (1, 0, 0, 0)
    X[:3, 3] = p
    return X


def _ray_depth(mesh_W: trimesh.Trimesh, origin: np.ndarray, direction: np.ndarray) -> float:
    locs, _, _ = mesh_W.ray.intersects_location([origin], [direction])
    return float(np.min(np.linalg.norm(locs - origin, axis=1))) if len(locs) else np.inf


@pytest.mark.parametrize("name", [wp.name for wp in list_workpieces()])
def test_centre_depth_equals_ray_cast(name):
    """Noise off: the depth at each camera's principal point equals the analytic hit distance (< 1 mm)."""
    wp = load_workpiece(name)
    spec = load_sensor_spec().scaled(321)  # odd width: the principal point is a pixel centre
    spec = type(spec)(**{**spec.__dict__, "cx": 160.0, "cy": 128.0, "height": 257})
    cell = Cell(CellConfig(noise=False), wp, spec, mode="sensor")
    context = cell.new_context()
    mesh_W = wp.mesh_in_world()
    lo, hi = mesh_W.bounds
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(12):
        xy = rng.uniform(lo[:2] + 0.02, hi[:2] - 0.02)
        surface_z = hi[2] + 1.0 - _ray_depth(mesh_W, np.array([xy[0], xy[1], hi[2] + 1.0]), np.array([0, 0, -1.0]))
        if not np.isfinite(surface_z):
            continue  # between the members of a frame: nothing below
        X_WS = _down_view(np.array([xy[0], xy[1], min(surface_z, hi[2]) + 0.39]))
        cell.set_sensor_pose(context, X_WS)
        for i, depth in enumerate(cell.depth_images(context)):
            X_WC = cell.X_WC(i)
            expected = _ray_depth(mesh_W, X_WC[:3, 3], X_WC[:3, 2])
            measured = float(depth[128, 160])
            if not (spec.depth_min <= expected <= spec.depth_max):
                continue  # through a hole onto the table, or out of range: not a part measurement
            assert measured == pytest.approx(expected, abs=1e-3)
            checked += 1
    assert checked >= 3


def test_depth_outside_the_range_is_not_measured():
    wp = load_workpiece("flange")
    spec = load_sensor_spec().scaled(160)
    cell = Cell(CellConfig(noise=False), wp, spec, mode="sensor")
    context = cell.new_context()
    top = wp.mesh_in_world().bounds[1, 2]
    cell.set_sensor_pose(context, _down_view(np.array([1.25 + 0.12, -0.6, top + 0.2])))  # too close
    d = cell.depth_images(context)[0]
    valid = d[np.isfinite(d) & (d > 0)]
    assert np.all((valid >= spec.depth_min) & (valid <= spec.depth_max))
    assert (d == 0).any()  # the part is closer than the clearing distance


def test_noise_is_seeded_and_has_the_stereo_sigma():
    wp = load_workpiece("bracket")
    spec = load_sensor_spec().scaled(320)
    top = wp.mesh_in_world().bounds[1, 2]
    X_WS = _down_view(np.array([1.25, -0.6, top - 0.22 + 0.40]))  # base plate ~0.40 m away
    images = {}
    for noise, seed in ((False, 0), (True, 1), (True, 1), (True, 2)):
        cell = Cell(CellConfig(noise=noise, noise_seed=seed), wp, spec, mode="sensor")
        context = cell.new_context()
        cell.set_sensor_pose(context, X_WS)
        images.setdefault((noise, seed), []).append(cell.depth_images(context)[0])
    clean = images[(False, 0)][0]
    a, b = images[(True, 1)]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, images[(True, 2)][0])
    valid = np.isfinite(clean) & (clean > 0)
    err = (a - clean)[valid]
    expected = spec.depth_sigma(clean[valid].astype(float))
    assert np.std(err / expected) == pytest.approx(1.0, abs=0.05)
    assert abs(np.mean(err / expected)) < 0.05
