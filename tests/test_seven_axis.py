"""A 7-axis arm from its URDF (tests/data/urdf_arms/offset_wrist_7r.urdf, hand-written: the 6R fixture with a
seventh, redundant joint rolling its upper arm): numeric IK against Drake's FK built here, the redundancy
sampled, controllers without a seventh axis refused in one line, and a plan whose ABB RAPID program carries the
seventh joint in the jointtargets' eax_a (as ABB's YuMi) and that `verify` replays."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from vpdrake.robot import load_robot
from vpdrake.robot.numeric_ik import NumericKinematics
from vpdrake.util.errors import VpdrakeError

HERE = Path(__file__).parent
ARM7 = HERE / "data" / "urdf_arms" / "offset_wrist_7r.urdf"
ARM6 = HERE / "data" / "urdf_arms" / "offset_wrist_6r.urdf"
RUN = [sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())"]


class _DrakeFK:
    """Drake's FK of a URDF alone (base_link welded to the world), built here, not by the code under test."""

    def __init__(self, urdf: Path) -> None:
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        self.plant = MultibodyPlant(0.0)
        Parser(self.plant).AddModels(str(urdf))
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName("base_link"))
        self.plant.Finalize()
        self.ctx = self.plant.CreateDefaultContext()
        self.B, self.F = self.plant.GetFrameByName("base_link"), self.plant.GetFrameByName("tool0")

    def __call__(self, q: np.ndarray) -> np.ndarray:
        self.plant.SetPositions(self.ctx, q)
        return self.plant.CalcRelativeTransform(self.ctx, self.B, self.F).GetAsMatrix4()


@pytest.fixture(scope="module")
def arm():
    return load_robot(str(ARM7))


@pytest.fixture(scope="module")
def fk7():
    return _DrakeFK(ARM7)


def test_the_7r_urdf_loads_as_a_7_axis_arm_with_its_limits(arm):
    joints = [j for j in ET.parse(ARM7).getroot().findall("joint") if j.get("type") == "revolute"]
    assert arm.dof == 7 and arm.joint_names == tuple(j.get("name") for j in joints)
    assert isinstance(arm.kinematics, NumericKinematics)   # OPW is for 6 joints
    np.testing.assert_array_equal(arm.lower, [float(j.find("limit").get("lower")) for j in joints])
    np.testing.assert_array_equal(arm.upper, [float(j.find("limit").get("upper")) for j in joints])
    np.testing.assert_array_equal(arm.home, np.zeros(7))
    assert arm.a_max == (5.0,) * 7 and arm.wrist_link == "link_7"


def test_fk_is_drakes_and_with_the_seventh_joint_at_zero_the_6r_fixtures(arm, fk7):
    fk6 = _DrakeFK(ARM6)
    for q in np.random.default_rng(7).uniform(arm.lower, arm.upper, size=(40, 7)):
        np.testing.assert_allclose(arm.fk(q), fk7(q), rtol=0, atol=1e-12)
        q[2] = 0.0
        np.testing.assert_allclose(fk7(q), fk6(np.delete(q, 2)), rtol=0, atol=1e-12)


def test_ik_reaches_every_pose_by_drakes_fk_and_samples_the_redundancy(arm, fk7):
    rng = np.random.default_rng(11)
    q_true = rng.uniform(arm.lower, arm.upper, size=(60, 7))
    X = np.array([fk7(q) for q in q_true])
    q_ref = arm.home
    sols = arm.ik_solutions(X, q_ref=q_ref)
    spread = []
    for Xi, k in zip(X, sols):
        assert len(k), "a pose of a configuration within the limits has a solution"
        for q in k:
            np.testing.assert_allclose(fk7(q), Xi, rtol=0, atol=1e-9)
            assert arm.within_limits(q)
        d = np.linalg.norm(k - q_ref, axis=1)
        assert np.all(np.diff(d) >= -1e-12)          # nearest q_ref first
        spread.append(np.ptp(k[:, 2]))
    # A redundant arm has a one-parameter family per pose: the seeds find solutions spread along the upper-arm
    # roll, not one point (most poses: more than 0.5 rad between the extreme joint_3 values found).
    assert np.mean(np.array(spread) > 0.5) > 0.8 and np.mean([len(k) for k in sols]) > 4


@pytest.mark.parametrize("controller", ["urscript", "krl"])
def test_a_controller_without_a_seventh_axis_is_refused_in_one_line(controller, tmp_path):
    from vpdrake.cell.config import load_cell_config
    from vpdrake.controllers import controller_of

    cell = tmp_path / "cell.yaml"
    cell.write_text(yaml.safe_dump({"robot": {"urdf": str(ARM7), "controller": controller}}))
    with pytest.raises(VpdrakeError) as e:
        controller_of(load_cell_config(cell))
    assert "writes programs for 6-axis arms" in str(e.value) and "has 7 joints" in str(e.value)
    assert "controller: rapid" in str(e.value) and "\n" not in str(e.value)
    out = tmp_path / "out"
    r = subprocess.run([*RUN, "plan", "flange", "--cell", str(cell), "--out", str(out)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and not out.exists(), r.stderr


def test_rapid_holds_the_seventh_joint_in_eax_a():
    from vpdrake.controllers.rapid.writer import jointtarget_axes

    q = np.radians([10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0])
    rob, ext = jointtarget_axes(q)
    np.testing.assert_allclose(rob, [10.0, 20.0, 40.0, 50.0, 60.0, 70.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ext, [30.0] + [9e9] * 5, rtol=0, atol=1e-12)
    rob, ext = jointtarget_axes(q[:6])
    np.testing.assert_allclose(rob, np.degrees(q[:6]), rtol=0, atol=1e-12)
    assert list(ext) == [9e9] * 6


def _jointtargets(program: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(robax, extax) in degrees of each CONST jointtarget, in file order, read here."""
    out = []
    for rob, ext in re.findall(r"CONST jointtarget \w+ := \[\[([^\]]*)\],\[([^\]]*)\]\];", program):
        out.append((np.array([float(x) for x in rob.split(",")]), np.array([float(x) for x in ext.split(",")])))
    return out


def test_plan_and_verify_a_7_axis_arm_with_rapid(tmp_path):
    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import pose_to_matrix

    cell = tmp_path / "cell.yaml"
    cell.write_text(yaml.safe_dump({"robot": {"urdf": str(ARM7), "controller": "rapid"}}))
    out = tmp_path / "out"
    r = subprocess.run([*RUN, "plan", "flange", "--cell", str(cell), "--out", str(out), "--views", "4",
                        "--time-limit", "5", "--workers", "1"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((out / "plan.json").read_text())
    program = (out / "program.mod").read_text()
    targets = _jointtargets(program)
    waypoints = [np.degrees(w["joints"]) for w in doc["program"]["waypoints"]]
    assert len(targets) == len(waypoints) and all(len(w) == 7 for w in waypoints)
    for (rob, ext), w in zip(targets, waypoints):
        np.testing.assert_allclose(ext[0], w[2], rtol=0, atol=1e-9)            # joint_3 in eax_a
        np.testing.assert_allclose(rob, np.delete(w, 2), rtol=0, atol=1e-9)    # the other six in rax_1..rax_6
        assert list(ext[1:]) == [9e9] * 5
    # Each view's sensor pose is Drake's FK of the URDF (built here) at its 7 joints, through base and mount.
    fk = _DrakeFK(ARM7)
    config = CellConfig()
    X_WB, X_FS = pose_to_matrix(config.robot_base_xyzrpy), load_sensor_spec().X_FS
    for v in doc["views"]:
        assert len(v["joints"]) == 7
        np.testing.assert_allclose((X_WB @ fk(np.asarray(v["joints"])) @ X_FS)[:3, 3], v["position"], rtol=0,
                                   atol=1e-6)
    r = subprocess.run([*RUN, "verify", str(out / "program.mod")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.stdout + r.stderr)[-2000:]
    # A hand edit of one view's seventh joint is caught on its axis.
    lines = program.split("\n")
    k = next(i for i, line in enumerate(lines) if "CONST jointtarget jtWp1View" in line)
    lines[k] = re.sub(r"\],\[(-?[0-9.]+),", lambda m: f"],[{float(m.group(1)) + 5.0:.12f},", lines[k], count=1)
    (out / "program.mod").write_text("\n".join(lines))
    r = subprocess.run([*RUN, "verify", str(out / "program.mod")], capture_output=True, text=True, timeout=600)
    assert r.returncode != 0 and "off plan.json's waypoint 1" in r.stdout and "on eax_a" in r.stdout, r.stdout[-3000:]
    assert math.isfinite(doc["cycle"]["total_s"])
