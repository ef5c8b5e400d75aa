"""The coverage engine against closed-form geometry (footprints, shadows, stereo bands) and the tests' own ray caster
(incidence, the arm in the way); the cache, helpers and unions against the one-process build."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest
import trimesh

from vpdrake.cell.config import CellConfig
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.matrix import build_visibility_matrix, cache_key
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.views.reachability import ReachabilityChecker
from vpdrake.cell.sensor import load_sensor_spec

TABLE_Z = 1.02
CENTRE = np.array([1.25, -0.6])


def _part(tmp_path, mesh: trimesh.Trimesh, name: str):
    path = tmp_path / f"{name}.stl"
    mesh.export(path)
    return load_workpiece(path)  # default pose: centred at (1.25, -0.6), resting on the table


def _down(z: float, xy=CENTRE) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = [xy[0], xy[1], z]
    return X


def _top_area(engine, mask, z_top):
    s = engine.samples
    top = (s.normals[:, 2] > 0.99) & (np.abs(s.points[:, 2] - z_top) < 1e-6)
    return float(s.areas[mask & top].sum())


@pytest.fixture(scope="module")
def spec():
    return load_sensor_spec()


def _measure(engine, X, method: str):
    """What the engine measures from X, occlusion by rendered depth images or by rays (vpdrake.coverage.raycast)."""
    return engine.measure(X) if method == "render" else engine.measure_rays(X)


METHODS = pytest.mark.parametrize("method", ["render", "rays"])


@METHODS
@pytest.mark.parametrize("camera", ["single", "stereo"])
def test_flat_plate_footprint_is_analytic(tmp_path, spec, camera, method):
    plate = trimesh.creation.box((1.0, 0.8, 0.01))
    wp = _part(tmp_path, plate, "plate")
    engine = CoverageEngine(CellConfig(noise=False), wp, spec, spacing=0.003, camera_model=camera)
    d = 0.39
    top = TABLE_Z + 0.01
    m = _measure(engine, _down(top + d), method)
    w, h = spec.width * d / spec.fx, spec.height * d / spec.fy
    if camera == "stereo":
        w -= spec.baseline  # both cameras: the overlap of two footprints shifted by the baseline
    footprint = w * h
    assert _top_area(engine, m, top) == pytest.approx(footprint, rel=0.02)
    # As coverage: footprint over the inspectable area (the bottom rests on the table).
    s = engine.samples
    assert s.areas[m].sum() / s.inspectable_area == pytest.approx(footprint / (1.0 * 0.8 + 2 * 0.01 * 1.8), rel=0.02)


@METHODS
def test_cube_from_above_sees_its_top_only_and_a_block_casts_the_predicted_shadow(tmp_path, spec, method):
    cube = trimesh.creation.box((0.2, 0.2, 0.2))
    wp = _part(tmp_path, cube, "cube")
    engine = CoverageEngine(CellConfig(noise=False), wp, spec, spacing=0.004, camera_model="single")
    top = TABLE_Z + 0.2
    m = _measure(engine, _down(top + 0.39), method)
    s = engine.samples
    assert np.all(s.normals[m][:, 2] > 0.99)
    assert _top_area(engine, m, top) == pytest.approx(0.04, rel=0.02)

    # A 0.1 m block on a plate: from height H above the plate the block's top hides a square of
    # side a * H / (H - h) of the plate (central projection), the block's own footprint included.
    a, h, H = 0.1, 0.05, 0.40
    plate = trimesh.creation.box((0.6, 0.5, 0.01))
    block = trimesh.creation.box((a, a, h))
    block.apply_translation([0, 0, 0.005 + h / 2])
    wp2 = _part(tmp_path, trimesh.util.concatenate([plate, block]), "plate_block")
    engine2 = CoverageEngine(CellConfig(noise=False), wp2, spec, spacing=0.003, camera_model="single")
    plate_top = TABLE_Z + 0.01
    m2 = _measure(engine2, _down(plate_top + H), method)
    foot = (spec.width * H / spec.fx) * (spec.height * H / spec.fy)
    shadow = (a * H / (H - h)) ** 2
    assert _top_area(engine2, m2, plate_top) == pytest.approx(foot - shadow, rel=0.02)
    unoccluded = engine2.measure_without_occlusion(_down(plate_top + H))
    assert _top_area(engine2, unoccluded, plate_top) == pytest.approx(foot, rel=0.02)


@METHODS
@pytest.mark.parametrize("h", [0.09, 0.12])
def test_stereo_shadow_band_at_a_step_has_the_predicted_width(tmp_path, spec, h, method):
    # A plate with a block of height h on its -x half; the step's vertical face at x = CENTRE[0] faces +x.
    step = trimesh.util.concatenate([trimesh.creation.box((0.5, 0.4, 0.01)),
                                     trimesh.creation.box((0.25, 0.4, h)).apply_translation([-0.125, 0, 0.005 + h / 2])])
    wp = _part(tmp_path, step, "step")
    H = 0.40  # the sensor, looking down, right above the step's edge, H above the plate
    X = _down(TABLE_Z + 0.01 + H, xy=CENTRE)
    single = CoverageEngine(CellConfig(noise=False), wp, spec, spacing=0.003, camera_model="single")
    stereo = CoverageEngine(CellConfig(noise=False), wp, spec, samples=single.samples, camera_model="stereo")
    ms, mt = _measure(single, X, method), _measure(stereo, X, method)
    a, p = single.samples.areas, single.samples.points
    assert a[mt].sum() < a[ms].sum()
    # The camera b/2 over the block sees past the step's edge (height h) onto the plate only beyond
    # x - edge = w; by similar triangles w / (b/2) = h / (H - h). The viewpoint above the edge sees it all.
    w = spec.baseline / 2 * h / (H - h)
    s = p[:, 0] - CENTRE[0]
    plate = (np.abs(p[:, 2] - (TABLE_Z + 0.01)) < 1e-6) & (s > 0) & (s < 0.08)
    band = plate & ms & ~mt
    tol = single.samples.spacing  # one sample column either side of the predicted edge
    assert s[plate & ms].min() < tol  # the single viewpoint sees right up to the foot
    assert abs(s[band].max() - w) < tol  # the band ends where predicted
    assert np.all(mt[plate & ms & (s > w + tol)])  # and beyond it both cameras see what the viewpoint sees
    # Along y the band runs as far as the image reaches on the plate (its footprint height there).
    depth_seen = min(0.4, spec.height * H / spec.fy)
    assert a[band].sum() == pytest.approx(w * depth_seen, rel=0.05)


@METHODS
@pytest.mark.parametrize("tilt_deg", [60.0, 68.0, 72.0, 75.0])
def test_incidence_beyond_the_maximum_is_not_measured(tmp_path, spec, tilt_deg, method):
    """A plate tilted about x, seen from above its centre: the area measured on its upper face is the tests' own
    ray caster's (tests/independent_checks.py, its incidence test from the sensor file's 70 degrees). The rays
    to the camera fan out across the plate, so the limit cuts the face part way at 68 and 72 degrees (against
    the same caster without a limit) and wholly at 75."""
    from independent_checks import raycast_seen

    plate = trimesh.creation.box((0.3, 0.3, 0.004))
    plate.apply_transform(trimesh.transformations.rotation_matrix(np.radians(tilt_deg), [1, 0, 0]))
    wp = _part(tmp_path, plate, f"tilted{tilt_deg:g}")
    engine = CoverageEngine(CellConfig(noise=False), wp, spec, spacing=0.003, camera_model="single")
    centre = wp.mesh_in_world().bounds.mean(axis=0)
    X = _down(centre[2] + 0.39, xy=centre[:2])
    m = _measure(engine, X, method)
    s = engine.samples
    # The plate's upper face: its normal is tilted by tilt_deg from +z.
    upper = s.normals[:, 2] > np.cos(np.radians(tilt_deg)) - 0.01
    assert not (m & ~upper).any()
    ref, unlimited = (raycast_seen(wp.mesh_in_world(), s.points, s.normals, [X], {**spec.to_dict(), **limit},
                                   cameras="single")[0] for limit in ({}, {"max_incidence_deg": 89.0}))
    expected, without = s.areas[ref & upper].sum(), s.areas[unlimited & upper].sum()
    assert s.areas[m].sum() == pytest.approx(expected, rel=0.01, abs=1e-4)
    if tilt_deg == 75.0:
        assert expected == 0.0 and without > 0.01
    elif tilt_deg > 65.0:
        assert 0.005 < expected < 0.9 * without


def test_a_pose_two_metres_away_is_out_of_reach(spec):
    config = CellConfig()
    wp = load_workpiece("flange")
    checker = ReachabilityChecker(config, wp, spec)
    X = _down(TABLE_Z + 0.5, xy=np.array([0.5 + 2.0, -0.6]))
    r = checker.check(X)
    assert not r.reachable and r.reason == "out_of_reach" and r.q is None


def test_visibility_cache_is_identical_and_invalidated(tmp_path, spec):
    wp = load_workpiece("flange")
    engine = CoverageEngine(CellConfig(noise=False), wp, spec, spacing=0.008)
    poses = np.array([_down(TABLE_Z + 0.09 + 0.39, xy=CENTRE + [dx, 0]) for dx in (-0.1, 0.0, 0.1)])
    a = build_visibility_matrix(engine, poses, workers=1)
    b = build_visibility_matrix(engine, poses, workers=1)
    fresh = build_visibility_matrix(engine, poses, workers=1, use_cache=False)
    assert a.key == b.key
    assert (a.matrix != b.matrix).nnz == 0 and (a.matrix != fresh.matrix).nnz == 0
    assert a.matrix.nnz > 0
    moved = load_workpiece("flange", pose=(1.26, -0.6, 1.02, 0, 0, 0))
    other = [CoverageEngine(CellConfig(noise=False), moved, spec, spacing=0.008),
             CoverageEngine(CellConfig(noise=False), wp, spec, spacing=0.006),
             CoverageEngine(CellConfig(noise=False), wp, spec.scaled(640), spacing=0.008),
             CoverageEngine(CellConfig(noise=False), wp, spec, spacing=0.008, camera_model="single")]
    keys = {cache_key(e, poses, None) for e in other} | {cache_key(engine, poses[:2], None)}
    assert a.key not in keys and len(keys) == 5


def test_geometric_mask_matches_projecting_each_point(spec):
    from vpdrake.coverage.visibility import geometric_mask
    from vpdrake.coverage.measurement import project

    rng = np.random.default_rng(3)
    X = _down(1.5)
    X[:3, :3] = X[:3, :3] @ trimesh.transformations.rotation_matrix(0.3, [1, 1, 0])[:3, :3]
    points = np.column_stack([rng.uniform(0.8, 1.7, 4000), rng.uniform(-1.0, -0.2, 4000), rng.uniform(0.9, 1.3, 4000)])
    normals = rng.normal(size=(4000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    u, v, z = project(points, X, spec)
    to_cam = X[:3, 3] - points
    incidence = np.degrees(np.arccos(np.sum(normals * to_cam, axis=1) / np.linalg.norm(to_cam, axis=1)))
    expected = (z >= spec.depth_min) & (z <= spec.depth_max) & (u >= -0.5) & (u < spec.width - 0.5) & \
        (v >= -0.5) & (v < spec.height - 0.5) & (incidence <= spec.max_incidence_deg)
    got = geometric_mask(points, normals, X, spec)
    assert 100 < expected.sum() < 3900 and np.array_equal(got, expected)


def test_rays_and_rendered_images_agree_with_a_ray_caster_with_the_arm_in_the_way(spec):
    """Two occlusion methods of the package (Embree rays, rendered depth images) on the default part from views
    the robot reaches, each against the tests' own reference (tests/independent_checks.py: trimesh rays to the
    part, the URDF's shapes at the same joints posed by the tests' Drake plant, segment by segment in closed
    form), on every fifth sample; the arm hides the whole of one view, which both methods must see."""
    from independent_checks import raycast_seen, ur10e_arm
    from vpdrake.views.candidates import surface_views

    config, wp = CellConfig(noise=False), load_workpiece("bracket")
    engine = CoverageEngine(config, wp, spec)
    cands = surface_views(engine.samples, (spec.depth_min, spec.depth_max))
    reaches = ReachabilityChecker(config, wp, spec).check_many(cands.poses[::41])
    ok = [i for i, r in enumerate(reaches) if r.reachable]
    assert len(ok) >= 20
    poses, qs = cands.poses[::41][ok], np.array([reaches[i].q for i in ok])
    cols = engine.ray_measurer().measure_many(poses, qs)
    s = engine.samples
    sub = np.arange(0, len(s), 5)
    arm = ur10e_arm(tuple(config.robot_base_xyzrpy))
    ref = raycast_seen(wp.mesh_in_world(), s.points[sub], s.normals[sub], poses, spec.to_dict(),
                       arms=[arm.at(q) for q in qs])
    few = sub[::3]   # the arm is in the way of some view (the check sees the robot, not the part alone):
    no_arm = raycast_seen(wp.mesh_in_world(), s.points[few], s.normals[few], poses, spec.to_dict())
    assert (no_arm & ~ref[:, ::3]).sum(axis=1).max() > 15
    differ = {"rays": 0, "render": 0}
    per_view = {"rays": 0.005, "render": 0.03}   # edge samples: a few for the rays, the images' pixels more
    for X, q, col, expected in zip(poses, qs, cols, ref):
        rays = np.zeros(len(s), dtype=bool)
        rays[col] = True
        for name, got in (("rays", rays[sub]), ("render", engine.measure(X, q)[sub])):
            n = int((got ^ expected).sum())
            assert n <= 3 + per_view[name] * expected.sum(), (name, n, int(expected.sum()))
            differ[name] += n
    total = int(ref.sum())
    assert total > 20 * 200 and differ["rays"] <= 0.002 * total and differ["render"] <= 0.01 * total


def test_a_batch_of_ray_views_gives_each_view_its_own_closed_form_area(tmp_path, spec):
    """measure_many over views of different heights and places, in one batch: each column is that view's own
    footprint on a plate, less the shadow of a block on it where the block is in view (nothing carries from one
    view to the next, nor is a view's column another's)."""
    a, h = 0.1, 0.05
    plate = trimesh.creation.box((1.3, 0.6, 0.01))
    block = trimesh.creation.box((a, a, h)).apply_translation([0, 0, 0.005 + h / 2])
    wp = _part(tmp_path, trimesh.util.concatenate([plate, block]), "plate_block_batch")
    engine = CoverageEngine(CellConfig(noise=False), wp, spec, spacing=0.004, camera_model="single")
    plate_top = TABLE_Z + 0.01
    # (height above the plate, x offset from the block): right above it, or 0.35 m aside, where the footprint
    # (half width 1.23 H <= 0.27 m) lies wholly on the plate and no ray to the plate passes the block.
    views = [(0.36, 0.0), (0.40, 0.35), (0.44, 0.0), (0.36, -0.35), (0.40, 0.0)]
    poses = np.array([_down(plate_top + H, xy=CENTRE + [dx, 0.0]) for H, dx in views])
    cols = engine.ray_measurer().measure_many(poses, None)
    assert len(cols) == len(views)
    for (H, dx), col in zip(views, cols):
        mask = np.zeros(len(engine.samples), dtype=bool)
        mask[col] = True
        foot = (spec.width * H / spec.fx) * (spec.height * H / spec.fy)
        shadow = (a * H / (H - h)) ** 2 if dx == 0.0 else 0.0  # central projection of the block's top
        assert _top_area(engine, mask, plate_top) == pytest.approx(foot - shadow, rel=0.01), (H, dx)


def test_skipping_unreachable_views_changes_no_column_and_no_plan(spec, tmp_path, monkeypatch):
    """Visibility is measured for the reachable views only: measuring every candidate, then dropping the
    unreachable ones, gives the same matrix and the same plan (no view's column depends on another's)."""
    from vpdrake.planning.selection import plan_views
    from vpdrake.views.candidates import surface_views

    monkeypatch.setenv("VPDRAKE_CACHE", str(tmp_path / "cache"))
    config, wp = CellConfig(noise=False), load_workpiece("flange")
    engine = CoverageEngine(config, wp, spec)
    cands = surface_views(engine.samples, (spec.depth_min, spec.depth_max))
    poses = cands.poses[::9]
    reaches = ReachabilityChecker(config, wp, spec).check_many(poses)
    ok = np.array([r.reachable for r in reaches])
    assert 0.2 < ok.mean() < 0.95
    # Unreachable views get the sensor alone (NaN joints): they are measured, then dropped.
    qs = np.array([r.q if r.reachable else np.full(6, np.nan) for r in reaches])
    every = build_visibility_matrix(engine, poses, qs, method="rays", use_cache=False).matrix
    only = build_visibility_matrix(engine, poses[ok], qs[ok], method="rays", use_cache=False).matrix
    assert (every[:, np.flatnonzero(ok)] != only).nnz == 0
    w = engine.samples.areas
    a = plan_views(every[:, np.flatnonzero(ok)], w, target_fraction=0.9, planner="greedy")
    b = plan_views(only, w, target_fraction=0.9, planner="greedy")
    assert list(a.views) == list(b.views) and a.covered_area == b.covered_area


def _flange_views_mixed(spec, stride: int):
    """The flange's engine and every `stride`-th surface view with its joints, NaN (the sensor alone) where
    the robot cannot reach it: a mix of both kinds of view."""
    from vpdrake.views.candidates import surface_views

    config, wp = CellConfig(noise=False), load_workpiece("flange")
    engine = CoverageEngine(config, wp, spec)
    poses = surface_views(engine.samples, (spec.depth_min, spec.depth_max)).poses[::stride]
    reaches = ReachabilityChecker(config, wp, spec).check_many(poses)
    qs = np.array([r.q if r.reachable else np.full(6, np.nan) for r in reaches])
    assert 0.2 < np.isfinite(qs[:, 0]).mean() < 0.95
    return engine, poses, qs


def test_union_of_views_tests_only_what_it_lacks_and_equals_the_columns_union(spec, tmp_path, monkeypatch):
    """measured_union skips the samples it already holds: the same mask as the union of every view's full
    column (robot and sensor-alone views mixed), whatever it starts from; cached under what it starts from."""
    from vpdrake.coverage.matrix import measured_union

    monkeypatch.setenv("VPDRAKE_CACHE", str(tmp_path / "cache"))
    engine, poses, qs = _flange_views_mixed(spec, 13)
    cols = build_visibility_matrix(engine, poses, qs, method="rays", use_cache=False).matrix
    seen = np.asarray(cols.sum(axis=1)).ravel() > 0
    n = len(engine.samples)
    assert 0.2 * n < seen.sum() < n
    rng = np.random.default_rng(4)
    for known in (np.zeros(n, dtype=bool), rng.random(n) < 0.5, seen & (rng.random(n) < 0.9)):
        assert np.array_equal(measured_union(engine, poses, qs, known, method="rays"), seen | known)
    # A second call is read back from the cache; another start is another entry.
    entries = list((tmp_path / "cache" / "visibility").glob("union-*.npz"))
    assert len(entries) == 3
    assert np.array_equal(measured_union(engine, poses, qs, np.zeros(n, dtype=bool), method="rays"), seen)
    assert len(list((tmp_path / "cache" / "visibility").glob("union-*.npz"))) == 3


def test_ray_scene_poses_every_body_as_the_plant_does(spec):
    """The ray scene's batched kinematics (the URDF's joints in numpy, welds read once) against Drake's
    MultibodyPlant body by body, at random joint positions; the sensor alone is its own pose."""
    from vpdrake.coverage.raycast import CellRayScene

    config, wp = CellConfig(noise=False), load_workpiece("flange")
    rays = CoverageEngine(config, wp, spec).ray_measurer()
    scene = rays.scene("robot")
    qs = np.random.default_rng(7).uniform(-np.pi, np.pi, (5, 6))
    X_WS, X_WB = scene.poses_many(qs=qs)
    assert X_WB.shape == (5, len(scene.bodies), 4, 4) and len(scene.bodies) >= 6
    plant, ctx = scene.plant, scene.plant.CreateDefaultContext()
    for q, X_S, X_B in zip(qs, X_WS, X_WB):
        plant.SetPositions(ctx, q)
        assert np.allclose(X_S, plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("n35_sensor")).GetAsMatrix4(),
                           atol=1e-12)
        for b, X in zip(scene.bodies, X_B):
            assert np.allclose(X, plant.EvalBodyPoseInWorld(ctx, plant.get_body(b.index)).GetAsMatrix4(), atol=1e-12)
    alone = rays.scene("sensor")
    assert isinstance(alone, CellRayScene)
    X_WS, X_WB = alone.poses_many(X_WSs=X_WS)
    assert np.array_equal(X_WB[:, 0], X_WS)


def test_helper_processes_build_the_same_matrix_and_unions_and_survive_a_dead_one(spec, tmp_path, monkeypatch,
                                                                                 caplog):
    """Views shared with a helper process (vpdrake.coverage.cast_helpers) give the one-process matrix and
    unions exactly, robot and sensor-alone views mixed; a helper that dies leaves its views to this process
    (the same matrix, a warning); a failing task is a VpdrakeError."""
    from vpdrake.coverage.matrix import measured_union
    from vpdrake.coverage.cast_helpers import CastHelpers
    from vpdrake.util.errors import VpdrakeError

    monkeypatch.setenv("VPDRAKE_CACHE", str(tmp_path / "cache"))
    engine, poses, qs = _flange_views_mixed(spec, 7)
    assert len(poses) > 3 * 64
    alone = build_visibility_matrix(engine, poses, qs, method="rays", use_cache=False).matrix
    n = len(engine.samples)
    known = np.random.default_rng(2).random(n) < 0.3
    with CastHelpers(engine, 1) as helpers:
        shared = build_visibility_matrix(engine, poses, qs, method="rays", use_cache=False, helpers=helpers).matrix
        union = measured_union(engine, poses, qs, known, method="rays", use_cache=False, helpers=helpers)
        assert helpers._helpers[0].proc.poll() is None  # it took part: still alive, and answered below
    assert (shared != alone).nnz == 0
    assert np.array_equal(union, known | (np.asarray(alone.sum(axis=1)).ravel() > 0))
    # A helper that dies leaves its chunks to this process: the same matrix, a warning.
    with caplog.at_level(logging.WARNING, logger="vpdrake.coverage.cast_helpers"):
        with CastHelpers(engine, 1) as helpers:
            helpers._helpers[0].proc.kill()
            late = build_visibility_matrix(engine, poses, qs, method="rays", use_cache=False, helpers=helpers).matrix
            for _ in range(200):  # the helper's thread says so once it has seen the end (before or during the build)
                if helpers._helpers[0].dead:
                    break
                time.sleep(0.05)
    assert (late != alone).nnz == 0 and "ray helper process ended" in caplog.text
    # A task that fails in a helper fails the build, in one line.
    with CastHelpers(engine, 1) as helpers:
        with pytest.raises(VpdrakeError, match="a ray helper failed: .*Error"):
            helpers._helpers[0].submit("columns", np.zeros(5), None).result(timeout=120)  # no 4x4 poses
