"""`robot: {urdf: FILE, ...}` in a cell file (vpdrake.robot.cell_arm): a URDF arm with the figures a URDF cannot give
(controller, label, home, speeds, accelerations, payload, reach), FILE relative to the cell file; each key checked in
one line naming robot.KEY; a plan with it writes the mapping's controller's program from the mapping's home."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from vpdrake.cell.config import cell_config_from_dict, load_cell_config
from vpdrake.robot.cell_arm import UrdfArm
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.folders import MODELS_DIR

HERE = Path(__file__).parent
FIXTURE = HERE / "data" / "urdf_arms" / "offset_wrist_6r.urdf"


def _urdf_limits(path: Path) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """Names, lower, upper (rad) and velocity (rad/s) of the revolute joints, read off the XML here."""
    joints = [j for j in ET.parse(path).getroot().findall("joint") if j.get("type") == "revolute"]
    lim = [j.find("limit") for j in joints]
    return ([j.get("name") for j in joints], *(np.array([float(x.get(k)) for x in lim])
                                                for k in ("lower", "upper", "velocity")))


@pytest.fixture()
def cell_dir(tmp_path) -> Path:
    """A cell folder with the fixture arm under arms/ (the cell file names it relative to itself)."""
    (tmp_path / "arms").mkdir()
    shutil.copy(FIXTURE, tmp_path / "arms" / "arm.urdf")
    return tmp_path


def _cell(folder: Path, robot: object, **more: object) -> Path:
    path = folder / "cell.yaml"
    path.write_text(yaml.safe_dump({"robot": robot, **more}, sort_keys=False))
    return path


def test_the_mapping_gives_the_arm_its_figures_relative_to_the_cell_file(cell_dir, monkeypatch, tmp_path_factory):
    monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))   # not the cell's folder: the path is the cell file's
    names, lo, hi, vel = _urdf_limits(FIXTURE)
    home = [10.0, -20.0, 30.0, -40.0, 50.0, -60.0]
    speed = [math.degrees(v) / 2 for v in vel]
    config = load_cell_config(_cell(cell_dir, {
        "urdf": "arms/arm.urdf", "controller": "rapid", "label": "Test 6R", "home_deg": home, "speed_deg_s": speed,
        "accel_rad_s2": [1, 2, 3, 4, 5, 6], "payload_kg": 7.5, "reach_m": 1.1}))
    assert config.robot.urdf == str((cell_dir / "arms" / "arm.urdf").resolve())
    arm = config.robot_model()
    assert arm.joint_names == tuple(names) and arm.controller == "rapid" and arm.label == "Test 6R"
    np.testing.assert_allclose(arm.lower, lo, rtol=0, atol=0)
    np.testing.assert_allclose(arm.upper, hi, rtol=0, atol=0)
    np.testing.assert_allclose(arm.home, np.radians(home), rtol=0, atol=1e-15)
    np.testing.assert_allclose(arm.v_max, vel / 2, rtol=1e-12)
    assert arm.a_max == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0) and arm.payload_kg == 7.5 and arm.reach_m == 1.1
    # One acceleration for every joint; without the mapping's keys, the URDF's rules (zeros home, 5 rad/s^2).
    one = load_cell_config(_cell(cell_dir, {"urdf": "arms/arm.urdf", "accel_rad_s2": 3.5})).robot_model()
    assert one.a_max == (3.5,) * 6 and one.controller == ""
    plain = load_cell_config(_cell(cell_dir, {"urdf": "arms/arm.urdf"})).robot_model()
    np.testing.assert_allclose(plain.home, np.clip(0.0, lo, hi), rtol=0, atol=0)
    assert plain.a_max == (5.0,) * 6
    # plan.json's cell reads back as the same cell (the URDF's absolute path), wherever verify runs.
    back = cell_config_from_dict(json.loads(json.dumps(config.to_dict())))
    assert back == config and back.robot_model() == arm


def test_the_mappings_fk_is_the_urdfs_by_drake(cell_dir):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    arm = load_cell_config(_cell(cell_dir, {"urdf": "arms/arm.urdf", "home_deg": [0, 10, 20, 0, 0, 0]})).robot_model()
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(FIXTURE))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(arm.base_link))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    for q in np.random.default_rng(5).uniform(arm.lower, arm.upper, size=(10, 6)):
        plant.SetPositions(ctx, q)
        X = plant.CalcRelativeTransform(ctx, plant.GetFrameByName(arm.base_link),
                                        plant.GetFrameByName(arm.flange_link)).GetAsMatrix4()
        np.testing.assert_allclose(arm.fk(q), X, rtol=0, atol=1e-9)


BAD = [  # (the robot mapping, words its one-line refusal must contain)
    ({"home_deg": [0, 0, 0]}, "robot.home_deg must be 6 numbers, one per joint"),
    ({"home_deg": [0, 0, 0, 0, 0, 400]}, "robot.home_deg must be inside the URDF's joint limits"),
    ({"home_deg": "up"}, "robot.home_deg"),
    ({"speed_deg_s": [1e3] * 6}, "robot.speed_deg_s must be at most the URDF's velocity limits"),
    ({"speed_deg_s": [-1] * 6}, "robot.speed_deg_s"),
    ({"accel_rad_s2": 0}, "robot.accel_rad_s2"),
    ({"accel_rad_s2": [1, 2]}, "robot.accel_rad_s2 must be 6 numbers"),
    ({"payload_kg": -1}, "robot.payload_kg"),
    ({"reach_m": 0}, "robot.reach_m"),
    ({"controller": "fanuc"}, "robot.controller must be one of"),
    ({"kinematics": "dh"}, "robot.kinematics"),
    ({"kinematics": "opw"}, "not of the OPW form"),
    ({"label": "two\nlines"}, "robot.label"),
    ({"homes": [0] * 6}, "unknown key robot.homes"),
    ({"urdf": "arms/none.urdf"}, "robot.urdf"),
    ({"urdf": None}, "robot.urdf"),
]


@pytest.mark.parametrize("change,words", BAD, ids=[next(iter(c)) + str(i) for i, (c, _) in enumerate(BAD)])
def test_a_bad_robot_key_is_one_line_naming_it(change, words, cell_dir):
    mapping = {"urdf": "arms/arm.urdf", **change}
    if mapping["urdf"] is None:
        del mapping["urdf"]
    cell = _cell(cell_dir, mapping)
    with pytest.raises(VpdrakeError) as e:
        load_cell_config(cell)
    assert words in str(e.value) and "\n" not in str(e.value), str(e.value)
    assert str(e.value).startswith(f"cell file {cell}") or "robot URDF" in str(e.value), str(e.value)


def test_an_eight_joint_urdf_in_the_mapping_is_refused_as_by_path(cell_dir):
    from test_urdf_arm import _eight_joints   # the same edit test_urdf_arm refuses by path

    text = _eight_joints((cell_dir / "arms" / "arm.urdf").read_text())
    assert text.count('type="revolute"') == 8
    (cell_dir / "arms" / "arm8.urdf").write_text(text)
    with pytest.raises(VpdrakeError) as e:
        load_cell_config(_cell(cell_dir, {"urdf": "arms/arm8.urdf"}))
    assert "has 8 joints" in str(e.value) and "\n" not in str(e.value)


def test_plan_refuses_a_bad_robot_key_in_one_line_before_any_work(cell_dir):
    cell = _cell(cell_dir, {"urdf": "arms/arm.urdf", "home_deg": [0, 0, 0, 0, 0, 400]})
    out = cell_dir / "out"
    r = subprocess.run([sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())",
                        "plan", "flange", "--cell", str(cell), "--out", str(out)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "robot.home_deg" in r.stderr and not out.exists()


def test_plan_and_verify_with_a_mapped_urdf_arm_its_controller_home_and_a_cell_mount(tmp_path):
    """The KR 10 R1420's URDF (copied, meshes beside it) as a mapping: RAPID instead of its maker's KRL, another
    home; the program starts and ends at that home, its tooldata is the cell mount's closed form, verify passes."""
    shutil.copytree(MODELS_DIR / "kr10r1420", tmp_path / "kuka")
    home = [20.0, -80.0, 90.0, 0.0, 80.0, 0.0]
    mount = {"parent": "tool0", "position_m": [0.094, 0.019, 0.30], "z_axis": [0.866, 0.0, 0.5],
             "x_axis": [0.0, -1.0, 0.0]}
    cell = _cell(tmp_path, {"urdf": "kuka/kr10r1420.urdf", "controller": "rapid", "home_deg": home,
                            "label": "KR 10 R1420 by URDF"}, sensor_mount=mount)
    out = tmp_path / "out"
    run = [sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())"]
    r = subprocess.run([*run, "plan", "flange", "--cell", str(cell), "--out", str(out), "--views", "4",
                        "--time-limit", "5", "--workers", "1"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((out / "plan.json").read_text())
    assert doc["cell"]["robot"]["urdf"] == str((tmp_path / "kuka" / "kr10r1420.urdf").resolve())
    assert UrdfArm(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in doc["cell"]["robot"].items()}) \
        == load_cell_config(cell).robot
    program = (out / "program.mod").read_text()
    targets = re.findall(r"CONST jointtarget jtWp\d+\w* := \[\[([^\]]*)\]", program)
    first, last = (np.array([float(x) for x in t.split(",")]) for t in (targets[0], targets[-1]))
    np.testing.assert_allclose(first, home, rtol=0, atol=1e-9)
    np.testing.assert_allclose(last, home, rtol=0, atol=1e-9)
    # tooldata's tframe: [trans mm, quaternion q1..q4 = w x y z] of the closed-form mount (z the optical axis).
    tframe = re.search(r"tooldata \w+ := \[TRUE,\[\[([^\]]*)\],\[([^\]]*)\]\]", program)
    trans, quat = (np.array([float(x) for x in g.split(",")]) for g in tframe.groups())
    z = np.array(mount["z_axis"]) / np.linalg.norm(mount["z_axis"])
    x = np.array(mount["x_axis"]) - z * (np.array(mount["x_axis"]) @ z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    np.testing.assert_allclose(trans, 1000 * np.array(mount["position_m"]), rtol=0, atol=1e-6)
    xyzw = Rotation.from_matrix(R).as_quat()
    want = np.array([xyzw[3], *xyzw[:3]])
    assert min(np.abs(quat - want).max(), np.abs(quat + want).max()) < 1e-9
    r = subprocess.run([*run, "verify", str(out / "program.mod")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.stdout + r.stderr)[-2000:]
