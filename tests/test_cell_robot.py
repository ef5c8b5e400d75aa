"""The cell with the robot: the sensor rides on the flange, the mount is where the description says."""

from __future__ import annotations

import numpy as np
import pytest

from vpdrake.cell.config import CellConfig
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.views.reachability import ReachabilityChecker, default_view_of_part, reachable_joints
from vpdrake.robot.ur_kinematics import Q_HOME, UR10E, fk
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.cell.diagram import Cell, xyzrpy_to_transform


@pytest.fixture(scope="module")
def setup():
    config = CellConfig(noise=False)
    wp = load_workpiece(None)
    spec = load_sensor_spec().scaled(160)
    return config, wp, spec


def test_sensor_pose_is_base_times_fk_times_mount(setup):
    config, wp, spec = setup
    cell = Cell(config, wp, spec, mode="robot")
    context = cell.new_context()
    X_WB = xyzrpy_to_transform(config.robot_base_xyzrpy).GetAsMatrix4()
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.uniform(UR10E.q_lower, UR10E.q_upper)
        cell.set_joints(context, q)
        assert np.allclose(cell.X_WS(), X_WB @ fk(q) @ spec.X_FS, atol=1e-9)
        # The camera pose the renderer uses (RgbdSensor's body pose) is the same frame.
        X_WC0 = cell.diagram.GetOutputPort("camera_pose_0").Eval(context).GetAsMatrix4()
        assert np.allclose(X_WC0, cell.X_WC(0), atol=1e-9)


def test_default_view_is_reached_without_collision(setup):
    config, wp, spec = setup
    X_WS = default_view_of_part(wp, spec)
    found = reachable_joints(config, wp, spec, X_WS)
    assert found is not None
    q, X = found
    X_WB = xyzrpy_to_transform(config.robot_base_xyzrpy).GetAsMatrix4()
    assert np.allclose(X_WB @ fk(q) @ spec.X_FS, X, atol=1e-9)
    # Straight down, still: only the roll about the optical axis may differ.
    assert np.allclose(X[:3, 2], [0, 0, -1], atol=1e-9)


def test_home_is_collision_free_and_table_contact_is_a_collision(setup):
    config, wp, spec = setup
    checker = ReachabilityChecker(config, wp, spec)
    assert checker.is_free(Q_HOME)
    assert checker.clearance(Q_HOME) > config.collision_margin_m
    # Shoulder lift pointing the arm down into the table.
    q = Q_HOME.copy()
    q[1] = 0.3
    assert not checker.is_free(q)
