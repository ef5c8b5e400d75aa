"""The sensor mount in the cell file (`sensor_mount:`): where the sensor sits on the flange, instead of the sensor
file's `mount:`. A plan with the mount in the cell equals the plan with the same mount in a sensor file; a changed
mount moves the sensor by exactly the changed transform (the closed form of the mount's keys, built here); a
mount that puts the sensor inside the arm is one line, exit 2, before any work."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from vpdrake.cell.config import CellConfig, cell_config_from_dict, load_cell_config
from vpdrake.cell.diagram import Cell
from vpdrake.cell.sensor import DEFAULT_SENSOR_FILE, MountKeys, load_sensor_spec
from vpdrake.mesh.workpieces import load_workpiece, pose_to_matrix
from vpdrake.util.errors import VpdrakeError

# A mount other than the N35 file's (0.329, -0.094, -0.019): 29 mm nearer the flange and 14 mm across, the same
# optical axis, so the flange part stays in view and reach.
MOUNT = {"parent": "ee_link", "position_m": [0.30, -0.08, -0.019], "z_axis": [0.5, -0.866, 0.0],
         "x_axis": [0.0, 0.0, 1.0]}


def _closed_form_X_FS(mount: dict) -> np.ndarray:
    """The sensor frame in tool0 from the mount's keys, by hand: z the optical axis, x the image x made
    orthogonal to it, y = z x x; ee_link's axes in tool0 are x_ee = z_tool0, y_ee = -x_tool0, z_ee = -y_tool0."""
    z = np.asarray(mount["z_axis"], float)
    z /= np.linalg.norm(z)
    x = np.asarray(mount["x_axis"], float)
    x -= z * (x @ z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    p = np.asarray(mount["position_m"], float)
    if mount.get("parent", "tool0") == "ee_link":
        R_tool0_ee = np.column_stack([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        R, p = R_tool0_ee @ R, R_tool0_ee @ p
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    return X


def _vpdrake(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())",
                           *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)


def _sensor_file_with(mount: dict, path: Path) -> Path:
    raw = yaml.safe_load(DEFAULT_SENSOR_FILE.read_text())
    raw["mount"] = mount
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def _tcp(program: Path) -> str:
    return re.search(r"set_tcp\((p\[[^\]]*\])\)", program.read_text()).group(1)


def _tcp_of(X: np.ndarray) -> list[float]:
    """URScript's pose vector [x, y, z, rx, ry, rz] (rotation vector) of a 4x4, by scipy."""
    return [*X[:3, 3], *Rotation.from_matrix(X[:3, :3]).as_rotvec()]


def test_the_cell_mount_is_read_typed_and_replaces_the_sensor_files(tmp_path):
    cell = tmp_path / "cell.yaml"
    cell.write_text(yaml.safe_dump({"sensor_mount": MOUNT}))
    config = load_cell_config(cell)
    assert config.sensor_mount == MountKeys(parent="ee_link", position_m=(0.30, -0.08, -0.019),
                                            z_axis=(0.5, -0.866, 0.0), x_axis=(0.0, 0.0, 1.0))
    np.testing.assert_allclose(load_sensor_spec(None, config.sensor_mount).X_FS, _closed_form_X_FS(MOUNT),
                               rtol=0, atol=1e-12)
    # Without one, the sensor file's mount, and plan.json's cell writes no key (as before there was one).
    np.testing.assert_allclose(load_sensor_spec(None, CellConfig().sensor_mount).X_FS,
                               _closed_form_X_FS(yaml.safe_load(DEFAULT_SENSOR_FILE.read_text())["mount"]),
                               rtol=0, atol=1e-12)
    assert "sensor_mount" not in CellConfig().to_dict()
    back = cell_config_from_dict(json.loads(json.dumps(config.to_dict())))
    assert back == config
    # tool0 is the default parent, as in the sensor file.
    tool0 = {k: v for k, v in MOUNT.items() if k != "parent"}
    assert cell_config_from_dict({"sensor_mount": tool0}).sensor_mount.parent == "tool0"


def test_a_changed_mount_moves_the_sensor_by_exactly_the_transform():
    """X_WS = X_WB FK(q) X_FS, so at the same joints the Drake cell's sensor moves by X_FS1^-1 X_FS2, the
    mounts' closed forms; the flange target of a view (reachability's IK input) by the inverse."""
    from vpdrake.views.reachability import ReachabilityChecker

    wp = load_workpiece("flange")
    default = yaml.safe_load(DEFAULT_SENSOR_FILE.read_text())["mount"]
    X1, X2 = _closed_form_X_FS(default), _closed_form_X_FS(MOUNT)
    c1, c2 = CellConfig(noise=False), CellConfig(noise=False, sensor_mount=MountKeys(**MOUNT))
    s1 = load_sensor_spec(None, c1.sensor_mount).scaled(64)
    s2 = load_sensor_spec(None, c2.sensor_mount).scaled(64)
    cell1, cell2 = Cell(c1, wp, s1), Cell(c2, wp, s2)
    ctx1, ctx2 = cell1.new_context(), cell2.new_context()
    robot = c1.robot_model()
    X_WB = pose_to_matrix(c1.robot_base_xyzrpy)
    for q in np.random.default_rng(3).uniform(robot.lower, robot.upper, size=(8, 6)):
        cell1.set_joints(ctx1, q)
        cell2.set_joints(ctx2, q)
        np.testing.assert_allclose(cell2.X_WS(), cell1.X_WS() @ np.linalg.inv(X1) @ X2, rtol=0, atol=1e-9)
        # The rendering camera rides on the same frame.
        X_WC = cell2.diagram.GetOutputPort("camera_pose_0").Eval(ctx2).GetAsMatrix4()
        np.testing.assert_allclose(X_WC, cell2.X_WC(0), rtol=0, atol=1e-9)
    checker1, checker2 = ReachabilityChecker(c1, wp, s1), ReachabilityChecker(c2, wp, s2)
    np.testing.assert_allclose(checker2.X_FS, X2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(checker1.X_FS, X1, rtol=0, atol=1e-12)
    # One sensor pose: the arm must put its flange where the new mount's inverse says.
    X_WS = X_WB @ robot.fk(robot.home) @ X1
    from vpdrake.views.reachability import flange_target

    np.testing.assert_allclose(flange_target(X_WS, X_WB, checker2.X_FS),
                               robot.fk(robot.home) @ X1 @ np.linalg.inv(X2), rtol=0, atol=1e-9)


def test_the_payload_follows_the_cell_mount():
    """Mass and centre of mass of N35 plus bracket, by hand from the sensor file's payload keys and the closed-form
    mount: the body (0.5 kg) at the housing centre, the bracket a square aluminium tube from 10 mm out of the flange
    face to the housing's back (2 mm short of it), its mass at the segment's midpoint."""
    from vpdrake.cell.sensor_mount import load_payload

    spec = load_sensor_spec(None, MountKeys(**MOUNT))
    raw = yaml.safe_load(DEFAULT_SENSOR_FILE.read_text())
    X = _closed_form_X_FS(MOUNT)
    R, p = X[:3, :3], X[:3, 3]
    size, centre = np.asarray(raw["housing"]["size_m"]), np.asarray(raw["housing"]["center_m"])
    m_s = raw["payload"]["sensor_mass_kg"]
    w, t = raw["housing"]["bracket_width_m"], raw["payload"]["bracket_wall_m"]
    rho = raw["payload"]["bracket_density_kg_m3"]
    start = np.array([0.0, 0.0, 0.01])
    end = R @ (centre - [0.0, 0.0, size[2] / 2]) + p
    length = np.linalg.norm(end - start) - 0.002
    m_b = rho * (w * w - (w - 2 * t) ** 2) * length
    cog = (m_s * (R @ centre + p) + m_b * (start + end) / 2) / (m_s + m_b)
    pay = load_payload(spec)
    assert pay.mass_kg == pytest.approx(m_s + m_b, rel=1e-12)
    np.testing.assert_allclose(pay.cog_F, cog, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def mount_plans(tmp_path_factory) -> tuple[Path, Path]:
    """Two flange plans of 4 views: the mount in a sensor file (A) and the same mount in the cell file (B)."""
    tmp = tmp_path_factory.mktemp("mount_plans")
    sensor = _sensor_file_with(MOUNT, tmp / "n35_moved.yaml")
    cell = tmp / "cell.yaml"
    cell.write_text(yaml.safe_dump({"sensor_mount": MOUNT}))
    common = ("--views", "4", "--time-limit", "5", "--workers", "1")
    a, b = tmp / "a", tmp / "b"
    ra = _vpdrake("plan", "flange", "--sensor", str(sensor), "--out", str(a), *common)
    assert ra.returncode == 0, ra.stderr[-2000:]
    rb = _vpdrake("plan", "flange", "--cell", str(cell), "--out", str(b), *common)
    assert rb.returncode == 0, rb.stderr[-2000:]
    return a, b


def test_a_plan_with_the_mount_in_the_cell_equals_the_plan_with_it_in_the_sensor_file(mount_plans):
    a, b = mount_plans
    da, db = (json.loads((d / "plan.json").read_text()) for d in (a, b))
    assert [v["joints"] for v in da["views"]] == [v["joints"] for v in db["views"]]
    assert [v["position"] for v in da["views"]] == [v["position"] for v in db["views"]]
    assert da["sensor"]["X_FS"] == db["sensor"]["X_FS"]
    np.testing.assert_allclose(db["sensor"]["X_FS"], _closed_form_X_FS(MOUNT), rtol=0, atol=1e-12)
    assert da["program"]["payload"] == db["program"]["payload"]
    assert _tcp(a / "program.script") == _tcp(b / "program.script")
    tcp = [float(x) for x in _tcp(b / "program.script")[2:-1].split(",")]
    np.testing.assert_allclose(tcp, _tcp_of(_closed_form_X_FS(MOUNT)), rtol=0, atol=1e-9)
    assert db["cell"]["sensor_mount"]["position_m"] == MOUNT["position_m"] and "sensor_mount" not in da["cell"]
    # Each view's sensor position is the arm's FK through the closed-form mount (not the plan's own numbers).
    config = CellConfig()
    robot, X_WB, X = config.robot_model(), pose_to_matrix(config.robot_base_xyzrpy), _closed_form_X_FS(MOUNT)
    for v in db["views"]:
        np.testing.assert_allclose((X_WB @ robot.fk(np.asarray(v["joints"])) @ X)[:3, 3], v["position"],
                                   rtol=0, atol=1e-6)


def test_verify_replays_a_cell_mount_plan_and_rejects_a_program_with_the_sensor_files_mount(mount_plans, tmp_path):
    import shutil

    a, b = mount_plans
    r = _vpdrake("verify", str(b / "program.script"))
    assert r.returncode == 0, (r.stdout + r.stderr)[-2000:]
    # plan.json's cell without its sensor_mount: the sensor file's mount, which the plan's X_FS and TCP are not.
    c = tmp_path / "c"
    shutil.copytree(b, c)
    doc = json.loads((c / "plan.json").read_text())
    del doc["cell"]["sensor_mount"]
    (c / "plan.json").write_text(json.dumps(doc, indent=2))
    r = _vpdrake("verify", str(c / "program.script"))
    assert r.returncode != 0 and "FAILED: sensor: plan.json's sensor.X_FS" in r.stdout, r.stdout[-2000:]


INSIDE = [  # (mount, the link it is inside): sensor frames on or behind the flange face, the N35's 52 mm deep
    # housing behind its front glass, so its back lies in the wrist.
    ({"parent": "tool0", "position_m": [0.0, 0.0, 0.03], "z_axis": [0, 0, 1], "x_axis": [1, 0, 0]}, "wrist_3_link"),
    ({"parent": "tool0", "position_m": [0.0, 0.0, -0.05], "z_axis": [0, 0, 1], "x_axis": [1, 0, 0]}, "wrist_"),
]


@pytest.mark.parametrize("mount,link", INSIDE, ids=["housing in the wrist", "behind the flange"])
def test_a_cell_mount_inside_the_arm_is_one_line_exit_2_before_any_work(mount, link, tmp_path):
    cell = tmp_path / "cell.yaml"
    cell.write_text(yaml.safe_dump({"sensor_mount": mount}))
    out = tmp_path / "out"
    r = _vpdrake("plan", "flange", "--cell", str(cell), "--out", str(out), timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "sensor_mount puts the sensor inside the arm" in r.stderr and link in r.stderr, r.stderr
    assert not out.exists()


def test_a_sensor_file_mount_inside_the_arm_is_refused_too(tmp_path):
    sensor = _sensor_file_with(INSIDE[0][0], tmp_path / "n35_inside.yaml")
    out = tmp_path / "out"
    r = _vpdrake("plan", "flange", "--sensor", str(sensor), "--out", str(out), timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert f"the mount of {sensor}" in r.stderr and "inside the arm" in r.stderr and not out.exists()


def test_the_default_mount_is_outside_every_bundled_arm():
    """Drake's signed distance of the N35's housing to each arm's last two links, asked here, pair by pair at home
    and over the last joint: positive (the refusal's own query is not what decides this)."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from vpdrake.cell.diagram import populate_plant
    from vpdrake.cell.sanity import check_mount_outside_arm
    from vpdrake.robot import robot_names

    wp, spec = load_workpiece("flange"), load_sensor_spec()
    for name in robot_names():
        config = CellConfig(robot=name)
        robot = config.robot_model()
        check_mount_outside_arm(config, wp, spec)
        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
        h = populate_plant(plant, config, wp, spec, mode="robot", workpiece_visual=False)
        plant.Finalize()
        ctx = builder.Build().CreateDefaultContext()
        housing = [g for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName("n35_sensor"))
                   if "housing" in sg.model_inspector().GetName(g)]
        links = [plant.GetBodyByName(robot.wrist_link, h.robot),
                 plant.GetJointByName(robot.joint_names[-1], h.robot).parent_body()]
        for q6 in np.linspace(-np.pi, np.pi, 9):
            q = robot.home
            q[-1] = q6
            plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), h.robot, q)
            query = sg.get_query_output_port().Eval(sg.GetMyMutableContextFromRoot(ctx))
            for body in links:
                for g in plant.GetCollisionGeometriesForBody(body):
                    assert min(query.ComputeSignedDistancePairClosestPoints(s, g).distance for s in housing) > 0.0, \
                        (name, body.name())


def test_a_mount_with_parallel_axes_in_the_cell_is_one_line():
    with pytest.raises(VpdrakeError) as e:
        cell_config_from_dict({"sensor_mount": {**MOUNT, "x_axis": [1.0, -1.732, 0.0]}}, "cell file c.yaml")
    assert "cell file c.yaml: sensor_mount.x_axis" in str(e.value) and "\n" not in str(e.value)
