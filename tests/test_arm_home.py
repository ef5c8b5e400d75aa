"""Every program starts and ends at the arm's home: each bundled arm's home is clear of the seed's cell with the N35
mounted (Drake's own query on a plant built by the tests), a home in collision is refused at once naming the contact,
no move is searched from a configuration in collision, and the UR3e plans and verifies the bracket."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from drake_collisions import CellCollisions, xyzrpy_transform
from plan_folder import run_vpdrake as vpdrake
from vpdrake.cell.config import CellConfig
from vpdrake.robot import load_robot, robot_names

ROOT = Path(__file__).resolve().parents[1]
# The UR family's home (upper arm up, forearm horizontal, flange down) that the UR3e's robot.yaml had: its flange
# is 0.30 m above the base plate there, and the N35 hangs 0.34 m off the flange.
UR_FLANGE_DOWN_HOME = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])


def _seed_cell(robot: str) -> CellCollisions:
    """The default cell (robot base, table) with the bundled part at its catalogue pose and the N35's own mount."""
    from vpdrake.cell.sensor import load_sensor_spec

    cell = CellConfig()
    part = next(w for w in yaml.safe_load((ROOT / "workpieces" / "catalog.yaml").read_text())["workpieces"]
                if w["name"] == "bracket")
    table = {"center_xy": cell.table.center_xy, "size_xy": cell.table.size_xy, "top_z": cell.table.top_z,
             "thickness": cell.table.thickness}
    return CellCollisions(robot, xyzrpy_transform(cell.robot_base_xyzrpy), table, ROOT / "workpieces" / part["file"],
                          xyzrpy_transform(part["pose_xyzrpy"]), ROOT / "models" / "ensenso_n35" / "n35.yaml",
                          load_sensor_spec().X_FS)


@pytest.mark.parametrize("name", robot_names())
def test_every_bundled_home_is_clear_of_the_cell_with_the_sensor_mounted(name):
    every, env = _seed_cell(name).clearances(load_robot(name).home)
    assert min(every, env) >= CellConfig().collision_margin_m, (name, every, env)


def test_the_ur_flange_down_home_puts_the_n35_into_the_table_on_a_ur3e():
    """Why the UR3e's home differs from its family's: there the housing is under the table top."""
    pairs = _seed_cell("ur3e").pairs(UR_FLANGE_DOWN_HOME, max_distance=0.01)
    assert pairs[("housing", "table")] < -0.04


@pytest.fixture(scope="module")
def ur3e_checker():
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.views.reachability import ReachabilityChecker

    return ReachabilityChecker(CellConfig(robot="ur3e"), load_workpiece("bracket"), load_sensor_spec())


def test_a_home_in_collision_is_refused_at_once_naming_the_contact(ur3e_checker, monkeypatch):
    from vpdrake.controllers import cell_motion
    from vpdrake.planning import motion
    from vpdrake.util.errors import VpdrakeError

    monkeypatch.setattr(motion, "_rrt_connect", lambda *a, **k: pytest.fail("searched from a home in collision"))
    home = ur3e_checker.robot.home
    t0 = time.perf_counter()
    with pytest.raises(VpdrakeError) as e:
        motion.order_and_connect(ur3e_checker, UR_FLANGE_DOWN_HOME, [home[None]], cell_motion(CellConfig(robot="ur3e")))
    assert time.perf_counter() - t0 < 10.0
    message = str(e.value)
    assert "\n" not in message and "table" in message and "n35_housing" in message and "home_deg" in message
    depth = -1000 * _seed_cell("ur3e").pairs(UR_FLANGE_DOWN_HOME, max_distance=0.01)[("housing", "table")]
    assert f"overlap by {depth:.1f} mm" in message


def test_no_move_is_searched_from_or_to_a_configuration_in_collision(ur3e_checker, monkeypatch):
    from vpdrake.planning import motion
    from vpdrake.planning.movej import MotionParams

    monkeypatch.setattr(motion, "_rrt_connect", lambda *a, **k: pytest.fail("searched a move that cannot start"))
    params = MotionParams(speed=2.0, accel=4.0, settle_s=0.3, capture_s=0.1)
    home = ur3e_checker.robot.home
    assert ur3e_checker.is_free(home) and not ur3e_checker.is_free(UR_FLANGE_DOWN_HOME)
    assert motion.connect(ur3e_checker, UR_FLANGE_DOWN_HOME, home, params) is None
    assert motion.connect(ur3e_checker, home, UR_FLANGE_DOWN_HOME, params) is None


def test_the_ur3e_plans_and_verifies_the_bracket(tmp_path):
    """The issue's target for the smallest arm: >= 0.95 of the reachable area, `verify` passing, and the program's
    joint path (home to home) clear of the cell by Drake's query on the tests' own plant at every 0.02 rad."""
    out = tmp_path / "ur3e"
    r = vpdrake("plan", "bracket", "--robot", "ur3e", "--out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "plan.json").read_text())
    assert doc["coverage"]["reachable"] >= 0.95 and doc["verified"] == {"reachable": True, "collision_free": True}
    v = vpdrake("verify", str(out / "program.script"))
    assert v.returncode == 0, v.stdout + v.stderr
    targets = [w["joints"] for w in doc["program"]["waypoints"]]
    home = load_robot("ur3e").home
    assert np.allclose(targets[0], home) and np.allclose(targets[-1], home)
    cell = CellCollisions.of_plan_folder(out)
    assert all(cell.limit_margin(q) > 0 for q in targets)
    assert cell.path_clearances(targets, step=0.02)[0] >= doc["cell"]["collision_margin_m"]
    assert math.isfinite(doc["cycle"]["total_s"]) and doc["cycle"]["total_s"] > 0


def test_a_cell_whose_arm_home_collides_is_refused_before_any_search(tmp_path):
    """`vpdrake plan` with a cell file giving the UR3e's URDF the UR family's flange-down home: exit 2, one line
    naming the contact, before the roll search starts, no folder written."""
    urdf = Path(__file__).resolve().parents[1] / "models" / "ur3e" / "ur3e.urdf"
    cell = tmp_path / "cell.yaml"
    cell.write_text(yaml.safe_dump({"robot": {"urdf": str(urdf), "controller": "urscript",
                                              "home_deg": [float(v) for v in np.degrees(UR_FLANGE_DOWN_HOME)]}}))
    r = vpdrake("plan", "bracket", "--cell", str(cell), "--out", str(tmp_path / "out"), timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert "collides in this cell" in lines[-1] and "table" in lines[-1] and "roll search" not in r.stderr
    assert not (tmp_path / "out").exists()
