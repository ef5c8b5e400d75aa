"""The coverage LeafSystem wired to the cell: same numbers as the engine, state accumulates."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from vpdrake.cell.config import CellConfig
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.metrics import AreaBasis
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.views.reachability import default_view_of_part, rotate_about_optical_axis
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.cell.diagram import Cell
from vpdrake.coverage.system import CoverageSystem


def test_coverage_system_matches_engine_and_accumulates():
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
    X1 = rotate_about_optical_axis(X0, 0.7)
    X1[:3, 3] += [0.08, 0.05, 0.0]

    def pose_input(X):
        from pydrake.math import RigidTransform

        R = RigidTransform(X)
        return np.concatenate([R.rotation().ToQuaternion().wxyz(), R.translation()])

    expected = np.zeros(len(s), dtype=bool)
    total_gain = 0.0
    for k, X in enumerate((X0, X1)):
        diagram.get_input_port(0).FixValue(context, pose_input(X))
        sim.AdvanceTo(k + 0.5)  # the periodic measurement at t = k fires inside this step
        m = engine.measure(X)
        gain_expected = s.areas[m & ~expected & s.inspectable].sum() / s.inspectable_area
        expected |= m
        cov_ctx = cov.GetMyContextFromRoot(context)
        gain = cov.get_output_port(0).Eval(cov_ctx)[0]
        assert gain == pytest.approx(gain_expected, rel=1e-9)
        assert np.array_equal(cov.covered(cov_ctx), expected & s.inspectable | (cov.covered(cov_ctx) & ~s.inspectable))
        total_gain += gain
    cov_ctx = cov.GetMyContextFromRoot(context)
    coverage = cov.GetOutputPort("coverage").Eval(cov_ctx)
    assert coverage[2] == pytest.approx(total_gain, rel=1e-9)  # inspectable coverage = sum of gains
    regions = cov.GetOutputPort("region_coverage").Eval(cov_ctx)
    assert regions.shape == (s.num_regions,)
    assert np.all((regions >= 0) & (regions <= 1)) and regions.max() > 0
