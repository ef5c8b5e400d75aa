"""Any 6-axis arm's URDF as a robot (load_robot("path/arm.urdf"), vpdrake.robot.urdf_arm): the KUKA KR 10 R1420's
URDF read by path against the bundled closed form, a hand-written 6R arm without a spherical wrist (numeric IK,
vpdrake.robot.numeric_ik) against vpdrake's own URDF reader, every bad input as one line, and a plan with it."""

from __future__ import annotations

import math
import pickle
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vpdrake.robot import load_robot
from vpdrake.robot.numeric_ik import NumericKinematics
from vpdrake.robot.opw import OPWKinematics
from vpdrake.robot.urdf_arm import DEFAULT_ACCEL_RAD_S2, arm_from_urdf
from vpdrake.robot.urdf_tree import load_urdf_tree
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.folders import MODELS_DIR

HERE = Path(__file__).parent
FIXTURE = HERE / "data" / "urdf_arms" / "offset_wrist_6r.urdf"
KR10_URDF = MODELS_DIR / "kr10r1420" / "kr10r1420.urdf"
TWO_PI = 2.0 * math.pi
# kuka_kr10_support/config/opw_parameters_kr10r1420.yaml (as tests/test_opw.py types it in).
ROS_I_KR10R1420 = dict(a1=0.150, a2=-0.020, b=0.0, c1=0.450, c2=0.610, c3=0.660, c4=0.080,
                       offsets=(0.0, math.radians(-90.0), 0.0, 0.0, 0.0, 0.0), sign_corrections=(-1, 1, 1, -1, 1, -1))


def _wrapped(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + math.pi) % TWO_PI - math.pi


class _DrakeFK:
    """Drake's FK of a URDF alone (base welded to the world), built here, not by the code under test."""

    def __init__(self, urdf: Path, base: str = "base_link", flange: str = "tool0") -> None:
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        self.plant = MultibodyPlant(0.0)
        Parser(self.plant).AddModels(str(urdf))
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName(base))
        self.plant.Finalize()
        self.ctx = self.plant.CreateDefaultContext()
        self.B, self.F = self.plant.GetFrameByName(base), self.plant.GetFrameByName(flange)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        self.plant.SetPositions(self.ctx, q)
        return self.plant.CalcRelativeTransform(self.ctx, self.B, self.F).GetAsMatrix4()


def _random_q(robot, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(robot.lower, robot.upper, size=(n, 6))


def _check_solutions(robot, sols: np.ndarray, X: np.ndarray, q_ref: np.ndarray, fk) -> None:
    """Each row reaches X by `fk` to 1e-9, lies within the limits with every joint its 2 pi-equivalent nearest
    q_ref there; rows pairwise distinct and sorted nearest q_ref first."""
    for q in sols:
        np.testing.assert_allclose(fk(q), X, rtol=0, atol=1e-9)
        assert robot.within_limits(q)
        for turn in (-TWO_PI, TWO_PI):
            other = q + turn
            inside = (other >= robot.lower) & (other <= robot.upper)
            assert np.all(~inside | (np.abs(other - q_ref) >= np.abs(q - q_ref) - 1e-12))
    d = np.linalg.norm(sols - q_ref, axis=1)
    assert np.all(np.diff(d) >= -1e-12)
    for i in range(len(sols)):
        for j in range(i):
            assert np.abs(_wrapped(sols[i] - sols[j])).max() > 1e-7


# -- (a) the KR 10 R1420's URDF by path: the bundled arm, closed form ------------------------------------------


@pytest.fixture(scope="module")
def kr10():
    return load_robot(str(KR10_URDF)), load_robot("kr10r1420"), _DrakeFK(KR10_URDF)


def test_kr10_urdf_by_path_is_an_opw_arm_with_the_ros_industrial_parameters(kr10):
    robot, bundled, _ = kr10
    assert isinstance(robot.kinematics, OPWKinematics)
    for key, value in ROS_I_KR10R1420.items():
        np.testing.assert_allclose(getattr(robot.kinematics, key), value, rtol=0, atol=1e-12, err_msg=key)
    assert robot.joint_names == bundled.joint_names
    np.testing.assert_allclose(robot.lower, bundled.lower, rtol=0, atol=1e-12)
    np.testing.assert_allclose(robot.upper, bundled.upper, rtol=0, atol=1e-12)
    np.testing.assert_allclose(robot.v_max, bundled.v_max, rtol=0, atol=1e-12)
    assert robot.a_max == (DEFAULT_ACCEL_RAD_S2,) * 6
    assert (robot.base_link, robot.flange_link, robot.wrist_link) == ("base_link", "tool0", "link_6")
    assert robot.home.tolist() == [0.0] * 6 and robot.controller == "" and robot.payload_kg == 0.0
    assert robot.label == "kuka_kr10r1420" and robot.name == str(KR10_URDF.resolve())
    # The model's name finds it again (every process of a plan reloads the cell's robot by it), and a Path too.
    assert load_robot(robot.name) is robot and load_robot(KR10_URDF) is robot
    assert robot.files[0] == KR10_URDF.resolve() and len(robot.files) == 1 + 15   # 7 visual + 8 collision meshes
    # The cell's sanity figures are the bundled arm's at the same joint-1 angle.
    assert robot.shoulder_B == bundled.kinematics.shoulder_point(0.0)
    assert robot.flange_reach_m == pytest.approx(bundled.kinematics.flange_reach_bound(0.0), abs=1e-12)
    assert robot.reach_m <= robot.flange_reach_m


def test_kr10_urdf_fk_is_the_bundled_fk(kr10):
    robot, bundled, _ = kr10
    qs = np.vstack([_random_q(bundled, 300, seed=1), np.random.default_rng(2).uniform(-TWO_PI, TWO_PI, (100, 6))])
    np.testing.assert_allclose(robot.fk_batch(qs), bundled.fk_batch(qs), rtol=0, atol=1e-9)


def test_kr10_urdf_ik_reaches_in_drake_and_includes_the_bundled_nearest_solution(kr10):
    robot, bundled, drake = kr10
    qs = _random_q(bundled, 200, seed=3)
    targets = bundled.fk_batch(qs)
    q_ref = bundled.home
    for X, sols, ref in zip(targets, robot.ik_solutions(targets, q_ref=q_ref), bundled.ik_solutions(targets, q_ref)):
        assert len(sols) >= 1
        _check_solutions(robot, sols, X, q_ref, drake)
        assert np.abs(sols - ref[0]).max(axis=1).min() < 1e-9


def test_kr10_urdf_numeric_ik_finds_the_closed_form_solutions(kr10):
    """The numeric solver forced on an OPW arm: every solution it returns is one of the closed form's, and it
    finds nearly all of them (measured: 99.6 % of the solutions, the nearest q_ref in 296 of 300 poses)."""
    _, bundled, drake = kr10
    robot = arm_from_urdf(KR10_URDF, kinematics="numeric")
    assert isinstance(robot.kinematics, NumericKinematics)
    qs = _random_q(bundled, 150, seed=4)
    targets = bundled.fk_batch(qs)
    q_ref = bundled.home
    found = total = nearest = 0
    for X, sols, ref in zip(targets, robot.ik_solutions(targets, q_ref=q_ref), bundled.ik_solutions(targets, q_ref)):
        _check_solutions(robot, sols, X, q_ref, drake)
        for q in sols:
            assert np.abs(ref - q).max(axis=1).min() < 1e-7      # a closed-form solution
        found, total = found + len(sols), total + len(ref)
        nearest += bool(len(sols)) and np.abs(sols[0] - ref[0]).max() < 1e-7
    assert found >= 0.97 * total and nearest >= 0.95 * len(qs)


def test_the_other_bundled_urdfs_by_path_opw_where_they_fit_numeric_where_not():
    """ABB's IRB 1600 fits OPW: the bundled parameters. A UR arm (no spherical wrist) does not: numeric IK, whose
    every solution is one of the UR closed form's and whose first is its first in nearly every pose."""
    irb = load_robot("irb1600_8_145")
    by_path = load_robot(str(irb.urdf_path))
    assert isinstance(by_path.kinematics, OPWKinematics)
    for key in ("a1", "a2", "b", "c1", "c2", "c3", "c4", "offsets", "sign_corrections"):
        np.testing.assert_allclose(getattr(by_path.kinematics, key), getattr(irb.kinematics, key), rtol=0, atol=1e-12)
    ur = load_robot("ur10e")
    by_path = load_robot(str(ur.urdf_path))
    assert isinstance(by_path.kinematics, NumericKinematics) and by_path.wrist_link == "wrist_3_link"
    qs = _random_q(ur, 40, seed=10)
    targets = ur.fk_batch(qs)
    np.testing.assert_allclose(by_path.fk_batch(qs), targets, rtol=0, atol=1e-9)
    first = 0
    for sols, ref in zip(by_path.ik_solutions(targets, q_ref=ur.home), ur.ik_solutions(targets, q_ref=ur.home)):
        for q in sols:
            assert np.abs(ref - q).max(axis=1).min() < 1e-7
        first += bool(len(sols)) and np.abs(sols[0] - ref[0]).max() < 1e-7
    assert first >= 0.9 * len(qs)


# -- (b) a 6R arm without a spherical wrist: numeric IK ---------------------------------------------------------


@pytest.fixture(scope="module")
def arm():
    robot = load_robot(str(FIXTURE))
    tree = load_urdf_tree(FIXTURE)

    def fk(q):  # vpdrake's own URDF reader (numpy, no Drake): independent of the IK's chain and of Drake
        return tree.link_poses(np.asarray(q, dtype=float)[None])["tool0"][0]
    return robot, fk


def test_the_fixture_arm_loads_with_numeric_ik_and_the_urdf_figures(arm):
    robot, _ = arm
    assert isinstance(robot.kinematics, NumericKinematics)
    assert robot.joint_names == tuple(f"joint_{i}" for i in range(1, 7))
    np.testing.assert_allclose(robot.lower, [-2.9670597283903604, -2.0, -2.6, -3.05, -2.1, -6.0], rtol=0, atol=0)
    np.testing.assert_allclose(robot.v_max, [3.0, 3.0, 3.0, 4.0, 4.0, 5.0], rtol=0, atol=0)
    assert robot.a_max == (5.0,) * 6 and robot.home.tolist() == [0.0] * 6
    assert (robot.base_link, robot.flange_link, robot.wrist_link) == ("base_link", "tool0", "link_6")
    assert robot.label == "offset_wrist_6r" and robot.files == (FIXTURE.resolve(),) and robot.dof == 6
    # Home: upper arm up, forearm level, flange pointing down.
    np.testing.assert_allclose(robot.fk(robot.home)[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)
    assert robot.shoulder_B == pytest.approx((0.05, 0.0, 0.25), abs=1e-15)


def test_the_reach_bound_holds_by_brute_force(arm):
    robot, _ = arm
    qs = np.random.default_rng(5).uniform(robot.lower, robot.upper, (20000, 6))
    d = np.linalg.norm(robot.kinematics.chain.fk(qs)[:, :3, 3] - np.asarray(robot.shoulder_B), axis=1)
    assert d.max() <= robot.flange_reach_m and robot.reach_m <= robot.flange_reach_m
    assert robot.flange_reach_m < 1.05 * max(d.max(), robot.reach_m)     # and is not loose


def test_the_fixture_fk_is_the_urdfs(arm):
    robot, fk = arm
    qs = np.vstack([_random_q(robot, 200, seed=6), np.random.default_rng(7).uniform(-TWO_PI, TWO_PI, (50, 6))])
    for q, X in zip(qs, robot.fk_batch(qs)):
        np.testing.assert_allclose(X, fk(q), rtol=0, atol=1e-12)


def test_numeric_ik_round_trips_on_reachable_poses(arm):
    robot, fk = arm
    qs = _random_q(robot, 200, seed=8)
    targets = robot.fk_batch(qs)
    q_ref = robot.home
    recovered = 0
    sols_all = robot.ik_solutions(targets, q_ref=q_ref)
    for q_src, X, sols in zip(qs, targets, sols_all):
        assert len(sols) >= 1                                       # every pose is reachable: found
        _check_solutions(robot, sols, X, q_ref, fk)
        recovered += np.abs(_wrapped(sols - q_src)).max(axis=1).min() < 1e-7
    assert recovered >= 0.9 * len(qs)                               # measured: 96 %
    assert (robot.ik_status_batch(targets) == "ok").all()
    # Without q_ref: angles nearest 0, rows in lexicographic order, each reaching its pose.
    for X, sols in zip(targets[:30], robot.ik_solutions(targets[:30])):
        for q in sols:
            np.testing.assert_allclose(fk(q), X, rtol=0, atol=1e-9)
        assert [tuple(r) for r in sols] == sorted(tuple(r) for r in sols)


def test_numeric_ik_is_deterministic_and_independent_of_the_batch(arm):
    robot, _ = arm
    targets = robot.fk_batch(_random_q(robot, 12, seed=9))
    a = robot.ik_solutions(targets, q_ref=robot.home)
    b = robot.ik_solutions(targets[::-1], q_ref=robot.home)[::-1]
    alone = [robot.ik_solutions(X, q_ref=robot.home)[0] for X in targets[:3]]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(a, alone):
        np.testing.assert_array_equal(x, y)
    # A copy in another process (pickled) builds its own Drake plant and solves alike.
    copy = pickle.loads(pickle.dumps(robot.kinematics))
    for x, y in zip(a, copy.ik_solutions(targets, q_ref=robot.home)):
        np.testing.assert_array_equal(x, y)


def test_ik_status_out_of_reach_and_joint_limits(arm, tmp_path):
    robot, _ = arm
    far = robot.fk(robot.home)
    far[:3, 3] = [3.0, 0.0, 0.5]
    assert robot.ik_solutions(far[None])[0].shape == (0, 6)
    assert robot.ik_status_batch(far[None]).tolist() == ["out_of_reach"]
    # Joint 1 held within +-0.1 rad: a pose made with joint 1 at 2 rad is reachable only outside the limits.
    text = FIXTURE.read_text().replace('lower="-2.9670597283903604" upper="2.9670597283903604"',
                                       'lower="-0.1" upper="0.1"')
    narrow = tmp_path / "narrow.urdf"
    narrow.write_text(text)
    tight = load_robot(str(narrow))
    X = robot.fk(np.array([2.0, 0.3, 0.4, 0.2, 0.5, 0.1]))
    assert tight.ik_solutions(X[None], q_ref=tight.home)[0].shape == (0, 6)
    assert tight.ik_status_batch(X[None]).tolist() == ["joint_limits"]
    assert tight.kinematics.ik_status_batch(X[None]).tolist() == ["joint_limits"]      # remembered or solved alike
    fresh = pickle.loads(pickle.dumps(tight.kinematics))
    assert fresh.ik_status_batch(X[None]).tolist() == ["joint_limits"]


# -- (c) bad robot input: one line naming the problem and the fix, before any work --------------------------------

_TOOL_JOINT = '''  <joint name="joint_6-tool0" type="fixed">'''
_EXTRA_JOINT = '''  <link name="link_7"/>
  <joint name="joint_7" type="revolute">
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <parent link="link_6"/>
    <child link="link_7"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="2.0" effort="10"/>
  </joint>
'''
_FINGER = '''  <link name="finger"/>
  <joint name="finger_joint" type="revolute">
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <parent link="link_3"/>
    <child link="finger"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="2.0" effort="10"/>
  </joint>
'''
_LINK6_COLLISION = '''    <collision name="flange_disc">
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>'''


def _mesh(name: str) -> str:
    return _LINK6_COLLISION.replace('<cylinder radius="0.035" length="0.04"/>', f'<mesh filename="{name}"/>')


def _seven_joints(t: str) -> str:
    return t.replace(_TOOL_JOINT, _EXTRA_JOINT + _TOOL_JOINT).replace(
        '<parent link="link_6"/>\n    <child link="tool0"/>', '<parent link="link_7"/>\n    <child link="tool0"/>')


def _eight_joints(t: str) -> str:
    """Two joints more than the 6R: vpdrake plans for 6- and 7-axis arms."""
    eighth = _EXTRA_JOINT.replace("link_7", "link_8").replace("joint_7", "joint_8").replace(
        '<parent link="link_6"/>', '<parent link="link_7"/>')
    return _seven_joints(t).replace(_TOOL_JOINT, eighth + _TOOL_JOINT).replace(
        '<parent link="link_7"/>\n    <child link="tool0"/>', '<parent link="link_8"/>\n    <child link="tool0"/>')


def _untooled_branch(t: str) -> str:
    """No tool0 (the leaf is the flange) and a second leaf after a movable joint."""
    t = t.replace('  <link name="tool0"/>\n', "").replace(_TOOL_JOINT + '''
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <parent link="link_6"/>
    <child link="tool0"/>
  </joint>
''', "")
    return t.replace("</robot>", _FINGER + "</robot>")


def _stl(t: str, folder: Path) -> str:
    import trimesh

    trimesh.creation.box((0.05, 0.05, 0.04)).export(folder / "disc.stl")
    return t.replace(_LINK6_COLLISION, _mesh("disc.stl"))


# (name, edit of the fixture's text (with the test's folder), words the one-line message must contain)
BAD = [
    ("5 joints", lambda t, d: t.replace('name="joint_6" type="revolute"', 'name="joint_6" type="fixed"'),
     ["vpdrake plans for 6- and 7-axis arms; this chain (base_link -> tool0) has 5 joints",
      "pass a 6- or 7-axis arm's URDF"]),
    ("8 joints", lambda t, d: _eight_joints(t),
     ["vpdrake plans for 6- and 7-axis arms; this chain (base_link -> tool0) has 8 joints",
      "make the extra joints fixed"]),
    ("branch off the chain", lambda t, d: t.replace("</robot>", _FINGER + "</robot>"),
     ["joint 'finger_joint' (to link 'finger') branches off the chain base_link -> tool0",
      "make 'finger_joint' fixed"]),
    ("branching tree", lambda t, d: _untooled_branch(t),
     ["its tree branches (leaf links", "name the flange link tool0"]),
    ("prismatic", lambda t, d: t.replace('name="joint_3" type="revolute"', 'name="joint_3" type="prismatic"'),
     ["joint 'joint_3' is prismatic", "6 revolute joints"]),
    ("continuous", lambda t, d: t.replace('name="joint_6" type="revolute"', 'name="joint_6" type="continuous"'),
     ["joint 'joint_6' is continuous (no position limits)", "make it revolute with <limit"]),
    ("no limit", lambda t, d: t.replace('    <limit lower="-2.0" upper="2.0" velocity="3.0" effort="300"/>\n', ""),
     ["joint 'joint_2' has no <limit>", "add <limit lower="]),
    ("no velocity", lambda t, d: t.replace('lower="-2.0" upper="2.0" velocity="3.0"', 'lower="-2.0" upper="2.0"'),
     ["joint 'joint_2': its <limit> has no velocity", "add velocity=\"...\" (rad/s)"]),
    ("not a number", lambda t, d: t.replace('lower="-2.0" upper="2.0"', 'lower="-2.0" upper="2 rad"'),
     ["joint 'joint_2': its limit upper is '2 rad', not a finite number", "fix the URDF"]),
    ("bad limits", lambda t, d: t.replace('lower="-2.0" upper="2.0"', 'lower="2.0" upper="-2.0"'),
     ["joint 'joint_2': its limit lower 2 is not below upper -2 rad", "fix the URDF"]),
    ("missing mesh", lambda t, d: t.replace(_LINK6_COLLISION, _mesh("meshes/flange.obj")),
     ["mesh meshes/flange.obj that link 'link_6' names is missing",
      "relative names resolve against the URDF's folder"]),
    ("package uri", lambda t, d: t.replace(_LINK6_COLLISION, _mesh("package://my_arm/meshes/flange.obj")),
     ["link 'link_6' names mesh 'package://my_arm/meshes/flange.obj'; vpdrake resolves no package:// URIs",
      "copy the mesh next to the URDF"]),
    ("stl mesh", _stl, ["mesh disc.stl of link 'link_6' is .stl format", "convert it to OBJ"]),
    ("not xml", lambda t, d: "robot: this is a YAML file, not a URDF <", ["not XML", "pass the URDF of a 6-axis arm"]),
    ("not a urdf", lambda t, d: '<?xml version="1.0"?><sdf version="1.7"><model name="m"/></sdf>',
     ["XML but not a URDF (its root element is <sdf>", "pass a URDF file"]),
    ("world root", lambda t, d: t.replace('<link name="base_link">', '<link name="world"/>\n  <joint name="fix" '
                                          'type="fixed"><parent link="world"/><child link="base_link"/></joint>\n'
                                          '  <link name="base_link">'),
     ["its root link is 'world'", "remove the world link and its joint"]),
    ("two trees", lambda t, d: t.replace("</robot>", '  <link name="loose"/>\n</robot>'),
     ["its links form 2 separate trees (roots base_link, loose)", "join or remove them"]),
    ("undeclared link", lambda t, d: t.replace('<child link="link_3"/>', '<child link="link_33"/>'),
     ["joint 'joint_3' names child link 'link_33', which the URDF does not declare", "fix it"]),
]


@pytest.mark.parametrize("name,edit,words", BAD, ids=[b[0] for b in BAD])
def test_bad_robot_urdf_is_one_line_naming_the_problem_and_the_fix(name, edit, words, tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(edit(FIXTURE.read_text(), tmp_path))
    with pytest.raises(VpdrakeError) as e:
        load_robot(str(path))
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"robot URDF {path.resolve()}: "), msg
    for w in words:
        assert w in msg, msg


def test_a_file_not_named_urdf_and_a_missing_urdf_are_named(tmp_path):
    xml = tmp_path / "arm.xml"
    xml.write_text(FIXTURE.read_text())
    with pytest.raises(VpdrakeError, match=r"Drake reads a URDF only by its \.urdf suffix, and this is arm\.xml: "
                                           r"rename it \(or copy it\) to arm\.urdf$"):
        load_robot(str(xml))
    with pytest.raises(VpdrakeError, match=r"^robot URDF nowhere/arm\.urdf not found; pass an existing \.urdf file"):
        load_robot("nowhere/arm.urdf")
    with pytest.raises(VpdrakeError,
                       match=r"unknown robot 'kr10': did you mean .*'kr10r1420'.*, or pass a 6-axis arm's URDF file$"):
        load_robot("kr10")


def test_the_bundled_names_are_unchanged():
    assert load_robot("KR10R1420") is load_robot("kr10r1420") and load_robot(None).name == "ur10e"
    assert isinstance(load_robot("ur10e").kinematics, type(load_robot("ur5e").kinematics))


def _vpdrake(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())",
                           *args], capture_output=True, text=True, timeout=timeout)


def test_plan_refuses_a_bad_robot_urdf_in_one_line_before_any_work(tmp_path):
    bad = tmp_path / "arm.urdf"
    bad.write_text(_eight_joints(FIXTURE.read_text()))
    out = tmp_path / "out"
    r = _vpdrake("plan", "flange", "--robot", str(bad), "--out", str(out))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "this chain (base_link -> tool0) has 8 joints" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


# -- (d) a plan with the fixture arm, the program written by the cell's controller --------------------------------


def test_plan_flange_with_a_urdf_arm_and_the_cells_controller(tmp_path):
    cell = tmp_path / "cell.yaml"
    cell.write_text("controller: krl\n")
    out = tmp_path / "plan"
    r = _vpdrake("plan", "flange", "--robot", str(FIXTURE.relative_to(Path.cwd()) if FIXTURE.is_relative_to(Path.cwd())
                                                   else FIXTURE), "--cell", str(cell), "--out", str(out),
                 "--views", "4", "--time-limit", "5", "--workers", "1", timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    import json

    doc = json.loads((out / "plan.json").read_text())
    assert doc["cell"]["robot"] == str(FIXTURE.resolve()) and doc["cell"]["controller"] == "krl"
    assert (out / "program.src").is_file() and (out / "program.dat").is_file()
    assert re.search(r"verified reachable and collision free", r.stdout), r.stdout
