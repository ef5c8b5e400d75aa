"""Candidate generators: the seed's grids by its equations, its frame convention, surface-driven views."""

from __future__ import annotations

import numpy as np
import pytest

from vpdrake.views.candidates import (
    SeedGridParams,
    SurfaceCandidateParams,
    action_box,
    seed_angles_to_rotation,
    seed_continuous_bounds,
    seed_frame_to_view,
    seed_grid,
    seed_random,
    surface_views,
    view_to_seed_frame,
)
from vpdrake.cell.config import CellConfig
from vpdrake.coverage.samples import sample_surface
from vpdrake.mesh.workpieces import load_workpiece

BOUNDS = np.array([[1.0, -1.0, 1.02], [1.62, -0.18, 1.114]])  # workpiece_1's extents 0.62 x 0.82 x 0.094


def test_square_grid_follows_equation_3():
    p = SeedGridParams(step_x=0.2, step_y=0.2, eps=0.1)
    grid = seed_grid(BOUNDS, p)
    # x from x0 = xmin - eps while x < xmax + eps: ceil((0.62 + 0.2) / 0.2) = 5; y: ceil(1.02 / 0.2) = 6.
    assert len(grid) == 5 * 6 * 4
    xs = np.unique(np.round(grid.poses[:, 0, 3], 9))
    assert np.allclose(xs, 0.9 + 0.2 * np.arange(5))
    assert np.allclose(grid.poses[:, 2, 3], BOUNDS.mean(axis=0)[2] + 0.3)


def test_triangular_grid_shifts_every_second_column():
    sq, tri = seed_grid(BOUNDS), seed_grid(BOUNDS, triangular=True)
    assert len(sq) == len(tri)
    x = sq.poses[:, 0, 3]
    odd = np.isclose(x, np.unique(np.round(x, 9))[1])
    assert np.allclose(tri.poses[odd, 1, 3] - sq.poses[odd, 1, 3], 0.1)
    even = np.isclose(x, np.unique(np.round(x, 9))[0])
    assert np.allclose(tri.poses[even, 1, 3], sq.poses[even, 1, 3])


def test_seed_angles_pitch_270_looks_down_and_255_tilts_15_degrees():
    assert np.allclose(seed_angles_to_rotation(0, 270, 0)[:, 2], [0, 0, -1], atol=1e-12)
    for yaw in (45, 135, 225, 315):
        z = seed_angles_to_rotation(0, 255, yaw)[:, 2]
        assert np.degrees(np.arccos(-z[2])) == pytest.approx(15.0)


def test_seed_frame_conversion_round_trips_and_maps_lens_axis():
    rng = np.random.default_rng(2)
    from scipy.spatial.transform import Rotation

    X = np.eye(4)
    X[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    X[:3, 3] = rng.normal(size=3)
    S = seed_frame_to_view(X)
    assert np.allclose(S[:3, 2], X[:3, 0])       # +x out of the lens becomes +z
    assert np.allclose(view_to_seed_frame(S), X)


def test_random_poses_point_at_the_part_inside_the_box():
    c = seed_random(BOUNDS, n=70, seed=4)
    lo, hi = action_box(BOUNDS, 0.1, 0.312, 0.464)
    p = c.poses[:, :3, 3]
    assert np.all((p >= lo - 1e-12) & (p <= hi + 1e-12))
    to_centre = BOUNDS.mean(axis=0) - p
    to_centre /= np.linalg.norm(to_centre, axis=1, keepdims=True)
    assert np.allclose(np.einsum("ij,ij->i", c.poses[:, :3, 2], to_centre), 1.0)
    low, high = seed_continuous_bounds(BOUNDS)
    assert np.allclose(low[3:], [0, 210, 0]) and np.allclose(high[3:], [360, 330, 360])


def _surface_views_one_by_one(samples, depth_range, params):
    """The surface views built anchor by anchor, each direction in turn (the definition, written plainly)."""
    from vpdrake.views.candidates import _anchors, look_at_rotation

    standoff = params.standoff if params.standoff is not None else 0.5 * sum(depth_range)
    up = np.array([0.0, 0.0, 1.0])
    poses, labels = [], []
    for i in _anchors(samples, params.anchor_spacing):
        p, n = samples.points[i], samples.normals[i]
        dirs = [-n]
        t1 = np.cross(n, up if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0]))
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        for tilt in np.radians(params.tilts_deg):
            for k in range(params.tilt_directions):
                a = 2 * np.pi * k / params.tilt_directions
                dirs.append(-np.cos(tilt) * n + np.sin(tilt) * (np.cos(a) * t1 + np.sin(a) * t2))
        n_h = n - up * n[2]
        if np.linalg.norm(n_h) > 0.7:
            n_h /= np.linalg.norm(n_h)
            dirs += [-np.cos(el) * n_h - np.sin(el) * up for el in np.radians(params.side_elevations_deg)]
        for d in dirs:
            d = d / np.linalg.norm(d)
            if d[2] > 0.2:
                continue
            for roll in np.radians(params.rolls_deg):
                X = np.eye(4)
                X[:3, :3], X[:3, 3] = look_at_rotation(d, roll), p - d * standoff
                poses.append(X)
                labels.append(f"surface sample {i}")
    return np.array(poses), tuple(labels)


@pytest.mark.parametrize("part", ["bracket", "welded_frame"])
def test_surface_views_are_the_ones_built_anchor_by_anchor(part):
    """The batched construction gives the views the per-anchor definition gives, in its order, bit for bit
    (tilts, side faces seen from above, views looking up dropped, both rolls)."""
    wp = load_workpiece(part)
    samples = sample_surface(wp.mesh_in_world(), 0.01, table_z=CellConfig().table.top_z)
    params = SurfaceCandidateParams(side_elevations_deg=(45.0, 65.0))
    views = surface_views(samples, (0.312, 0.464), params)
    poses, labels = _surface_views_one_by_one(samples, (0.312, 0.464), params)
    assert views.labels == labels and np.array_equal(views.poses, poses)
    assert len(set(labels)) < len(labels)  # several views per anchor


def test_surface_views_look_at_their_anchor_from_the_middle_of_the_range():
    wp = load_workpiece("bracket")
    samples = sample_surface(wp.mesh_in_world(), 0.01, table_z=CellConfig().table.top_z)
    views = surface_views(samples, (0.312, 0.464))
    assert len(views) > 100
    R = views.poses[:, :3, :3]
    assert np.allclose(np.einsum("nij,nik->njk", R, R), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)
    # Each view's axis passes through a sample 0.388 m ahead of it.
    ahead = views.poses[:, :3, 3] + 0.388 * views.poses[:, :3, 2]
    from scipy.spatial import cKDTree

    d, _ = cKDTree(samples.points).query(ahead)
    assert np.all(d < 1e-9)
    assert np.all(views.poses[:, 2, 2] <= 0.2)  # never looking up from under the table


def test_neighbour_views_tilt_about_the_point_ahead_and_shift_across_and_along_the_axis():
    """Each block of neighbour_views against its closed form: tilts keep the point `standoff` ahead and turn
    the axis by the tilt, in directions 45 degrees apart; shifts keep the rotation and move across the axis;
    stand-off steps move along it."""
    from scipy.spatial.transform import Rotation

    from vpdrake.views import neighbours as nb

    rng = np.random.default_rng(5)
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, :3, :3] = Rotation.random(3, random_state=7).as_matrix()
    poses[:, :3, 3] = rng.uniform(-1, 1, (3, 3))
    standoff = 0.42
    near = nb.neighbour_views(poses, standoff, ("a", "b", "c"))
    assert len(near) == 3 * nb.PER_VIEW == 3 * (16 + 8 + 2)
    assert near.labels == tuple(f"near {lab}" for lab in "abc" for _ in range(nb.PER_VIEW))
    R = near.poses[:, :3, :3]
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-12) and np.allclose(np.linalg.det(R), 1.0)
    n_tilts = len(nb.TILTS_DEG) * nb.TILT_DIRECTIONS
    for i, X in enumerate(poses):
        block = near.poses[i * nb.PER_VIEW:(i + 1) * nb.PER_VIEW]
        look = X[:3, 3] + standoff * X[:3, 2]
        tilts, rest = block[:n_tilts], block[n_tilts:]
        assert np.allclose(tilts[:, :3, 3] + standoff * tilts[:, :3, 2], look, atol=1e-12)
        angles = np.degrees(np.arccos(np.clip(tilts[:, :3, 2] @ X[:3, 2], -1, 1)))
        assert np.allclose(angles, np.repeat(nb.TILTS_DEG, nb.TILT_DIRECTIONS), atol=1e-9)
        # The tilted axes' directions in the image plane, 360 / TILT_DIRECTIONS degrees apart.
        across = (tilts[:, :3, 2] - X[:3, 2]) @ X[:3, :2]
        az = np.degrees(np.arctan2(across[:, 1], across[:, 0])).reshape(len(nb.TILTS_DEG), -1)
        steps = np.diff(np.unwrap(np.radians(az), axis=1), axis=1)
        assert np.allclose(np.abs(np.degrees(steps)), 360 / nb.TILT_DIRECTIONS, atol=1e-6)
        assert np.allclose(rest[:, :3, :3], X[:3, :3], atol=1e-15)
        moves = rest[:, :3, 3] - X[:3, 3]
        shifts, along = moves[:4 * len(nb.SHIFTS_M)], moves[4 * len(nb.SHIFTS_M):]
        assert np.allclose(shifts @ X[:3, 2], 0.0, atol=1e-12)
        assert np.allclose(np.linalg.norm(shifts, axis=1), np.repeat(nb.SHIFTS_M, 4), atol=1e-12)
        assert np.allclose(along, -np.array(nb.STANDOFF_STEPS_M)[:, None] * X[:3, 2], atol=1e-12)
    assert len(nb.neighbour_views(np.zeros((0, 4, 4)), standoff)) == 0
