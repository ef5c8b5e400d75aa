"""The coverage LeafSystem wired to the cell: state accumulates; its mask, gains, coverage and regions against an
independent ray caster (per sample and from its own samples); the engine's numbers only as a wiring check."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from independent_checks import raycast_seen
from raycast import raycast_coverage

from vpdrake.cell.config import CellConfig
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.metrics import AreaBasis
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.views.reachability import default_view_of_part, rotate_about_optical_axis
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.cell.diagram import Cell
from vpdrake.coverage.system import CoverageSystem


def test_coverage_system_accumulates_what_a_ray_caster_sees():
    config = CellConfig(noise=False)
    wp = load_workpiece("flange")
    spec = load_sensor_spec()
    engine = CoverageEngine(config, wp, spec, spacing=0.006)
    s = engine.samples
    basis = AreaBasis(s, s.inspectable.copy(), s.inspectable.copy())
    occ = engine.occlusion_spec
    builder = DiagramBuilder()
    cell = Cell(config, wp, occ, mode="sensor", noise=False, depth_range=(occ.depth_min, occ.depth_max))
    cell_sys = builder.AddSystem(cell.diagram)
    cov = builder.AddSystem(CoverageSystem(basis, spec, occ, num_cameras=cell.num_cameras, period=1.0))
    for i in range(cell.num_cameras):
        builder.Connect(cell_sys.GetOutputPort(f"depth_image_{i}"), cov.GetInputPort(f"depth_image_{i}"))
        builder.Connect(cell_sys.GetOutputPort(f"camera_pose_{i}"), cov.GetInputPort(f"camera_pose_{i}"))
    builder.ExportInput(cell_sys.get_input_port(0), "sensor_pose")
    diagram = builder.Build()
    sim = Simulator(diagram)
    context = sim.get_mutable_context()
    X0 = default_view_of_part(wp, spec)
    # The second view, tilted 45 degrees about the world y axis through the part's centre, adds a side face
    # (about a third more than the first view's top, far more than the ray caster's tolerance).
    c = wp.mesh_in_world().bounds.mean(axis=0)
    T = np.eye(4)
    T[:3, :3] = RotationMatrix.MakeYRotation(np.radians(45.0)).matrix()
    T[:3, 3] = c - T[:3, :3] @ c
    X1 = T @ rotate_about_optical_axis(X0, 0.7)

    def pose_input(X):
        from pydrake.math import RigidTransform

        R = RigidTransform(X)
        return np.concatenate([R.rotation().ToQuaternion().wxyz(), R.translation()])

    mesh = wp.mesh_in_world()
    # Independent of the system and the engine: trimesh rays from each of the engine's samples to both cameras
    # of each view, against the mesh alone (sensor mode: no robot; the table lies below every camera's rays).
    seen = raycast_seen(mesh, s.points, s.normals, [X0, X1], spec.to_dict())
    assert not (seen & ~s.inspectable).any()  # the face on the table faces away from the cameras
    expected = np.zeros(len(s), dtype=bool)   # the engine's union: the wiring check
    independent_mask = np.zeros(len(s), dtype=bool)
    total_gain = 0.0
    independent_before = 0.0
    for k, X in enumerate((X0, X1)):
        diagram.get_input_port(0).FixValue(context, pose_input(X))
        sim.AdvanceTo(k + 0.5)  # the periodic measurement at t = k fires inside this step
        cov_ctx = cov.GetMyContextFromRoot(context)
        gain = cov.get_output_port(0).Eval(cov_ctx)[0]
        covered = cov.covered(cov_ctx)
        assert not (covered & ~s.inspectable).any()  # only inspectable samples count
        # Wiring: the system, fed by the cell's ports, holds what the engine measures from the same pose. Both
        # go through visibility.measured_mask, so this checks the ports and the state, not the measurement.
        m = engine.measure(X)
        gain_expected = s.areas[m & ~expected & s.inspectable].sum() / s.inspectable_area
        expected |= m
        assert gain == pytest.approx(gain_expected, rel=1e-9)
        assert np.array_equal(covered, expected & s.inspectable)
        # The measurement: sample by sample, the covered mask is the ray caster's union of the views so far
        # (they differ at the image's and the shadows' edges: 0.5 % of the covered area here).
        new = seen[k] & ~independent_mask
        independent_mask |= seen[k]
        assert s.areas[covered ^ independent_mask].sum() <= 0.02 * s.areas[independent_mask].sum()
        assert gain == pytest.approx(s.areas[new].sum() / s.inspectable_area, abs=0.005)
        # And from the ray caster's own samples, as a fraction of the whole mesh area.
        independent = raycast_coverage(mesh, [X0, X1][:k + 1], spec.to_dict())
        assert s.areas[covered].sum() / s.areas.sum() == pytest.approx(independent, abs=0.015)
        # The step's gain is what this view adds to the ray caster's union (its samples are the same each time).
        assert gain * s.inspectable_area / s.areas.sum() == pytest.approx(independent - independent_before, abs=0.015)
        independent_before = independent
        total_gain += gain
    assert total_gain > 0.3 and gain > 0.05  # the second view adds a side face: two real steps
    cov_ctx = cov.GetMyContextFromRoot(context)
    coverage = cov.GetOutputPort("coverage").Eval(cov_ctx)
    assert coverage[2] == pytest.approx(total_gain, rel=1e-9)  # inspectable coverage = sum of gains
    assert coverage[2] == pytest.approx(s.areas[independent_mask].sum() / s.inspectable_area, abs=0.005)
    assert coverage[3] == pytest.approx(independent, abs=0.015)  # of the whole area
    # Each region's covered fraction against the ray caster's samples in that region.
    regions = cov.GetOutputPort("region_coverage").Eval(cov_ctx)
    assert regions.shape == (s.num_regions,) and s.num_regions > 4
    region_area = np.bincount(s.region[s.region >= 0], weights=s.areas[s.region >= 0], minlength=s.num_regions)
    hit = independent_mask & (s.region >= 0)
    ray_regions = np.bincount(s.region[hit], weights=s.areas[hit], minlength=s.num_regions) / region_area
    # Regions seen little and much (0.17 to 0.62): every region at the whole's fraction would not pass.
    assert np.abs(ray_regions - coverage[2]).max() > 0.15
    np.testing.assert_allclose(regions, ray_regions, atol=0.05)
