"""Exports: URScript (round trip, structure, handshakes, sanitising, the reader), pose CSV (conventions, bad input), MCAP log."""

from __future__ import annotations

import json
import re
import signal
import sys
from pathlib import Path

import numpy as np

from vpdrake.util.folders import MODELS_DIR
import pytest
import trimesh
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from vpdrake.util.errors import VpdrakeError
from vpdrake.exports import mcap_log
from vpdrake.exports.mcap_log import write_mcap_log
from vpdrake.views.poses_csv import R_ES, read_poses_csv, write_poses_csv
from vpdrake.cell.config import CaptureConfig, CellConfig, cell_config_from_dict
from vpdrake.cell.sensor_mount import Payload
from vpdrake.controllers.urscript.writer import (ProgramHeader, ProgramStep, parse_urscript, pose_vector, render_urscript,
                                      sanitize_name)
from vpdrake.controllers.urscript.reader import ProgramError, read_program
from vpdrake.planning.movej import MotionParams

# --- URScript -------------------------------------------------------------------------------------

MOTION = MotionParams(speed=1.5, accel=3.0, settle_s=0.25, capture_s=0.2)
# A payload with a full inertia tensor about its centre of mass (kg m^2), products of inertia included.
INERTIA = np.array([[7.3e-3, -9.1e-5, -1.5e-3], [-9.1e-5, 6.6e-3, -3.5e-4], [-1.5e-3, -3.5e-4, 1.9e-3]])
PAYLOAD = Payload(0.74, np.array([0.05, 0.01, 0.26]), INERTIA)


def _header(**changes: object) -> ProgramHeader:
    base = dict(workpiece="bracket", part_sha256="ab" * 32, plan_sha256="cd" * 32,
                created="2025-01-02T03:04:05+00:00", version="0.1.0", coverage_reachable=0.9612,
                coverage_inspectable=0.9321,
                cycle={"motion_s": 8.0, "settle_s": 1.0, "capture_s": 0.8, "total_s": 9.8}, robot="UR10e")
    return ProgramHeader(**{**base, **changes})  # type: ignore[arg-type]


def _steps(rng: np.random.Generator, n_views: int = 4) -> list[ProgramStep]:
    """Home, then alternating via and view steps with random joints in [-2pi, 2pi], then home."""
    home = rng.uniform(-np.pi, np.pi, 6)
    steps = [ProgramStep("home", home)]
    for i in range(n_views):
        steps.append(ProgramStep("via", rng.uniform(-2 * np.pi, 2 * np.pi, 6)))
        steps.append(ProgramStep("view", rng.uniform(-2 * np.pi, 2 * np.pi, 6), view_index=i))
    return steps + [ProgramStep("home", home)]


def _render(steps: list[ProgramStep], handshake: str = "digital_out", **kw: object) -> str:
    rng = np.random.default_rng(11)
    X_FS = np.eye(4)
    X_FS[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    X_FS[:3, 3] = rng.uniform(-0.3, 0.3, 3)
    args = dict(motion=MOTION, capture=CaptureConfig(handshake=handshake, trigger_output=3, ack_input=5),
                X_FS=X_FS, payload=PAYLOAD, header=_header())
    return render_urscript(steps, **{**args, **kw})  # type: ignore[arg-type]


def _balanced(lines: list[str]) -> None:
    """Balanced def/while/if ... end, each block indented 2 spaces deeper than its opener."""
    depth = 0
    for line in lines:
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        indent = len(line) - len(line.lstrip(" "))
        word = line.strip()
        if word == "end":
            depth -= 1
            assert depth >= 0 and indent == 2 * depth, line
            continue
        assert indent == 2 * depth, line
        if word.startswith(("def ", "while ", "if ")):
            assert word.endswith(":"), line
            depth += 1
    assert depth == 0


def test_urscript_round_trip() -> None:
    steps = _steps(np.random.default_rng(0))
    text = _render(steps)
    parsed = parse_urscript(text)
    assert [k for k, _ in parsed] == [s.kind for s in steps]
    for (_, q), s in zip(parsed, steps):
        np.testing.assert_allclose(q, s.joints, rtol=0, atol=1e-11)
    prog = read_program(text)
    assert prog.name == "vpdrake_inspection" and prog.top_level_other == []
    assert [s.kind for s in prog.statements if s.kind == "other"] == []


@pytest.mark.parametrize("handshake", ["digital_out", "none"])
def test_urscript_structure(handshake: str) -> None:
    text = _render(_steps(np.random.default_rng(1), 3), handshake)
    lines = text.splitlines()
    _balanced(lines)
    first_code = next(i for i, l in enumerate(lines) if not l.startswith("#"))
    assert lines[first_code] == "def vpdrake_inspection():" and lines[-1] == "vpdrake_inspection()"
    assert lines[first_code + 1].startswith("  set_tcp(p[")
    # set_target_payload(m, cog, [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]), not the deprecated set_payload.
    assert lines[first_code + 2] == ("  set_target_payload(0.74, [0.050000000000, 0.010000000000, 0.260000000000], "
                                     "[0.007300000000, 0.006600000000, 0.001900000000, -0.000091000000, "
                                     "-0.001500000000, -0.000350000000])")
    assert "set_payload(" not in text
    assert "  speed = 1.5 * speed_fraction" in lines and "  accel = 3.0 * speed_fraction * speed_fraction" in lines
    assert "  settle = 0.25" in lines and any(l.startswith("  speed_fraction = 1.0") for l in lines)
    movej = [l for l in lines if "movej(" in l]
    assert len(movej) == 2 + 6 and all(re.search(r"movej\(\[[^\]]*\], a=accel, v=speed\)", l) for l in movej)
    for i in range(3):
        j = next(n for n, l in enumerate(lines) if l.endswith(f"# view {i}"))
        assert lines[j + 1] == "  sleep(settle)" and lines[j + 2] == f"  capture({i})"
    for key in ("# views: 3", "# coverage: 0.9612 of the reachable area, 0.9321 of the inspectable area",
                "# part sha256: " + "ab" * 32, "# plan.json sha256: " + "cd" * 32):
        assert key in lines
    assert any(l.startswith("# cycle: 9.800 s") for l in lines)
    body = "\n".join(lines)
    if handshake == "none":
        assert "  def capture(index):" in lines and "    sleep(0.2)" in lines
        assert "set_standard_digital_out" not in body and "popup" not in body
    else:
        # Pulse on output 3, acknowledgement on input 5 (low before, high after), popup and halt on timeout.
        assert "    set_standard_digital_out(3, True)" in lines and "    set_standard_digital_out(3, False)" in lines
        assert "    while get_standard_digital_in(5) != level:" in lines and "      if waited >= 5.0:" in lines
        assert lines.index("    await_ack(False)") < lines.index("    set_standard_digital_out(3, True)") \
            < lines.index("    await_ack(True)")
        assert sum("popup(" in l for l in lines) == 1 and "        halt" in lines


def test_urscript_blends_only_at_via_points() -> None:
    text = _render(_steps(np.random.default_rng(2), 2), motion=MotionParams(1.5, 3.0, 0.25, 0.2, blend_m=0.05))
    for line in text.splitlines():
        if "movej(" in line:
            assert ("r=0.05" in line) == line.endswith("# via"), line


def test_pose_vector_against_rodrigues() -> None:
    rng = np.random.default_rng(3)
    Rs = list(Rotation.random(20, random_state=rng).as_matrix())
    Rs.append(Rotation.from_rotvec([0, np.pi - 1e-9, 0]).as_matrix())  # near a half-turn
    for R in Rs:
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R, rng.uniform(-1, 1, 3)
        v = pose_vector(X)
        theta = np.linalg.norm(v[3:])
        k = v[3:] / theta
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        np.testing.assert_allclose(np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K, R, atol=1e-9)
        np.testing.assert_allclose(v[:3], X[:3, 3])
        assert theta <= np.pi + 1e-12


@pytest.mark.parametrize("evil", ["evil\nmovej([0,0,0,0,0,0])\n# x", 'a"); popup("x', "x\r\nend\ndef y():", "#(a b)"])
def test_urscript_sanitises_names(evil: str) -> None:
    name = sanitize_name(evil)
    assert re.fullmatch(r"[A-Za-z0-9_.\-]{1,64}", name)
    assert sanitize_name("") == "_" and len(sanitize_name("x" * 200)) == 64
    steps = [ProgramStep("home", np.ones(6)), ProgramStep("view", np.zeros(6), view_index=0), ProgramStep("home", np.ones(6))]
    text = _render(steps, "none", header=_header(workpiece=evil, created=evil, version=evil, part_sha256=evil))
    lines = text.splitlines()
    assert sum("movej(" in l for l in lines) == 3  # home, view, home: nothing injected
    assert [l for l in lines if l.startswith("# workpiece:")] == [f"# workpiece: {name}"]
    assert not any("popup" in l and not l.startswith("#") for l in lines)
    prog = read_program(text)
    assert prog.top_level_other == [] and all(s.kind != "other" for s in prog.statements)
    assert [k for k, _ in parse_urscript(text)] == ["home", "view", "home"]


def test_urscript_rejects_bad_input() -> None:
    rng = np.random.default_rng(4)
    steps = _steps(rng, 1)
    for bad in ([ProgramStep("via", np.zeros(6))] + steps, steps[:-1], [steps[0], ProgramStep("view", np.zeros(6)), steps[0]],
                [steps[0], ProgramStep("via", np.zeros(5)), steps[0]], [steps[0], ProgramStep("via", np.full(6, np.nan)), steps[0]],
                [steps[0], ProgramStep("view", np.zeros(6), 0), ProgramStep("view", np.ones(6), 0), steps[0]]):
        with pytest.raises(ValueError):
            _render(bad)
    for fraction in (0.0, 1.5, float("nan")):
        with pytest.raises(VpdrakeError, match="speed_fraction"):
            _render(steps, speed_fraction=fraction)
    assert "  speed_fraction = 0.25  #" in _render(steps, speed_fraction=0.25)
    for inertia in (np.diag([-1e-3, 1e-3, 1e-3]), np.full((3, 3), np.nan), np.zeros(6)):
        with pytest.raises(ValueError, match="inertia"):
            _render(steps, payload=Payload(0.74, np.zeros(3), inertia))


def test_reader_reads_set_target_payload() -> None:
    """The reader evaluates set_target_payload's three arguments as the controller does: mass, cog, inertia."""
    prog = read_program(_render(_steps(np.random.default_rng(5), 1)))
    (call,) = [s for s in prog.statements if s.kind == "call" and s.name == "set_target_payload"]
    mass, cog, inertia = call.args
    assert mass == 0.74 and call.kwargs == {}
    np.testing.assert_allclose(cog, PAYLOAD.cog_F, rtol=0, atol=1e-12)
    xx, yy, zz, xy, xz, yz = inertia
    np.testing.assert_allclose([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], INERTIA, rtol=0, atol=1e-12)


def test_reader_follows_the_controller_and_flags_the_rest() -> None:
    text = "\n".join([
        "def main():", "  f = 0.5", "  speed = 2.0 * f", "  accel = speed * speed / 2 - 1", "  def capture(i):",
        "    sleep(0.1)", "  end", "  movej([0, 0, 0, 0, 0, 1], a=accel, v=speed)  # view 0", "  sleep(f)",
        "  capture(0)", "  movel(p[0.1, 0.2, 0.3, 0, 3.14, 0], a=1, v=0.1)", "  if True:", "    popup(\"x\")",
        "  end", "  set_tcp(p[0.1, -0.2, 0.3, 0, 0, 0])", "end", "main()", "textmsg(\"after\")"])
    prog = read_program(text)
    assert prog.variables == {"f": 0.5, "speed": 1.0, "accel": -0.5}
    (move,) = prog.moves
    assert move.line == 8 and move.kwargs == {"a": -0.5, "v": 1.0} and move.marker_kind == "view"
    np.testing.assert_array_equal(move.q, [0, 0, 0, 0, 0, 1])
    kinds = [(s.line, s.kind, s.name) for s in prog.statements if s.kind != "assign"]
    assert kinds == [(8, "movej", "movej"), (9, "sleep", "sleep"), (10, "call", "capture"), (11, "call", "movel"),
                     (12, "other", None), (15, "call", "set_tcp")]
    assert prog.statements[-1].args == (("pose", [0.1, -0.2, 0.3, 0.0, 0.0, 0.0]),)
    assert list(prog.functions) == ["capture"] and prog.functions["capture"][1] == (6, "sleep(0.1)")
    assert [(s.line, s.text) for s in prog.top_level_other] == [(18, 'textmsg("after")')]
    for broken, line in (("def main():\n  sleep(1)\nmain()\n", 1), ("def main():\nend\nend\nmain()\n", 3),
                         ("def main():\n  x = y\nend\nmain()\n", 2), ("def main():\nend\n", 2),
                         ("def main():\n  movej([1, 2], a=1, v=1)\nend\nmain()\n", 2)):
        with pytest.raises(ProgramError) as e:
            read_program(broken)
        assert e.value.line == line, (broken, e.value)


def test_capture_handshake_in_the_cell_description() -> None:
    config = CellConfig(capture=CaptureConfig(handshake="none", trigger_output=7, ack_input=2, timeout_s=1.5))
    assert cell_config_from_dict(config.to_dict()) == config
    assert CellConfig().capture.handshake == "digital_out"
    for bad in ({"handshake": "wifi"}, {"trigger_output": 8}, {"ack_input": -1}, {"ack_input": True},
                {"timeout_s": 0}, {"pulse_s": float("inf")}, {"tcp": 1}):
        with pytest.raises(VpdrakeError):
            cell_config_from_dict({"capture": bad})


# --- pose CSV -------------------------------------------------------------------------------------

def _random_poses(rng: np.random.Generator, k: int) -> np.ndarray:
    X = np.tile(np.eye(4), (k, 1, 1))
    X[:, :3, :3] = Rotation.random(k, random_state=rng).as_matrix()
    X[:, :3, 3] = rng.uniform(-2, 2, (k, 3))
    return X


def test_poses_csv_round_trip(tmp_path: Path) -> None:
    X = _random_poses(np.random.default_rng(2), 20)
    path = tmp_path / "views.csv"
    write_poses_csv(path, X)
    lines = path.read_text().splitlines()
    assert lines[0] == "x,y,z,qx,qy,qz,qw" and len(lines) == 21
    np.testing.assert_allclose(read_poses_csv(path), X, atol=1e-12)
    # No header is accepted too.
    path.write_text("\n".join(lines[1:]) + "\n")
    np.testing.assert_allclose(read_poses_csv(path), X, atol=1e-12)
    # Seed convention: the file holds X_WE; the sensor frame is X_WE @ R_ES.
    X_seed = read_poses_csv(path, convention="seed")
    np.testing.assert_allclose(X_seed[:, :3, :3], X[:, :3, :3] @ R_ES, atol=1e-12)
    np.testing.assert_allclose(X_seed[:, :3, 3], X[:, :3, 3], atol=1e-12)
    assert not list(tmp_path.glob(".*"))


def test_poses_csv_seed_convention_known_frame(tmp_path: Path) -> None:
    # E with +x pointing down (-z world): a rotation of +90 deg about world y maps x -> -z.
    q = Rotation.from_euler("y", 90, degrees=True).as_quat()
    assert np.allclose(Rotation.from_quat(q).apply([1, 0, 0]), [0, 0, -1])
    path = tmp_path / "seed.csv"
    path.write_text("x,y,z,qx,qy,qz,qw\n" + ",".join(str(v) for v in (0.1, 0.2, 1.0, *(q * (1 + 5e-4)))) + "\n")
    X = read_poses_csv(path, convention="seed")[0]  # a rounded quaternion (norm within 1e-3) is normalised
    np.testing.assert_allclose(X[:3, 2], [0, 0, -1], atol=1e-12)  # optical axis +z points down
    np.testing.assert_allclose(X[:3, :3].T @ X[:3, :3], np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(X[:3, :3]), 1.0)
    np.testing.assert_allclose(X[:3, 3], [0.1, 0.2, 1.0])
    # The optical reading of the same file keeps +z where the file's z axis is.
    X_opt = read_poses_csv(path)[0]
    np.testing.assert_allclose(X_opt[:3, 0], [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize("content, match", [
    ("x,y,z,qx,qy,qz\n1,2,3,0,0,0\n", "header"),
    ("x,y,z,qx,qy,qz,qw\n1,2,3,0,0,0\n", "7 columns"),
    ("1,2,3,0,0,0,1,5\n", "7 columns"),
    ("x,y,z,qx,qy,qz,qw\n1,2,abc,0,0,0,1\n", "not a number"),
    ("x,y,z,qx,qy,qz,qw\n1,2,nan,0,0,0,1\n", "finite"),
    ("x,y,z,qx,qy,qz,qw\n1,2,3,0,0,0,inf\n", "finite"),
    ("x,y,z,qx,qy,qz,qw\n1,2,3,0,0,0,0\n", "zero norm"),
    ("x,y,z,qx,qy,qz,qw\n", "no poses"),
    ("", "no poses"),
])
def test_poses_csv_bad_input(tmp_path: Path, content: str, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(VpdrakeError, match=match) as exc:
        read_poses_csv(path)
    assert "\n" not in str(exc.value)


def test_poses_csv_missing_file_and_convention(tmp_path: Path) -> None:
    with pytest.raises(VpdrakeError, match="not found"):
        read_poses_csv(tmp_path / "nope.csv")
    (tmp_path / "ok.csv").write_text("0,0,0,0,0,0,1\n")
    with pytest.raises(VpdrakeError, match="convention"):
        read_poses_csv(tmp_path / "ok.csv", convention="camera")
    with pytest.raises(ValueError):
        write_poses_csv(tmp_path / "w.csv", np.zeros((2, 4, 4)))  # no rotation


# --- MCAP -----------------------------------------------------------------------------------------

CREATED = "2025-01-02T03:04:05+00:00"


def _log_inputs(rng: np.random.Generator) -> dict:
    """A small cell: a box part, 3 views at random joints (X_WS by DH FK), the movej timeline through them."""
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import pose_to_matrix
    from vpdrake.planning.movej import CAPTURE, MotionParams, program_timeline
    from vpdrake.robot.ur_kinematics import Q_HOME, fk

    box = trimesh.creation.box(extents=(0.2, 0.1, 0.05))
    box.apply_translation((0.6, 0.0, 0.025))
    spec = load_sensor_spec()
    X_WB = pose_to_matrix((0.5, -0.6, 1.02, 0.0, 0.0, 0.3))
    view_q = Q_HOME + rng.uniform(-0.8, 0.8, (3, 6))
    waypoints = ([("home", Q_HOME, None), ("via", Q_HOME + rng.uniform(-0.5, 0.5, 6), None)]
                 + [("view", q, i) for i, q in enumerate(view_q)] + [("home", Q_HOME, None)])
    timeline = program_timeline(waypoints, MotionParams(speed=1.05, accel=1.4, settle_s=0.3, capture_s=0.2))
    t, q = timeline.sample(1.0 / mcap_log.LOG_RATE_HZ)
    views = np.array([X_WB @ fk(v) @ spec.X_FS for v in view_q])
    samples = rng.uniform(-0.1, 0.1, (50, 3))
    return dict(workpiece_mesh_W=box, table_box=(np.array([0.6, 0.0, -0.02]), np.array([1.0, 0.8, 0.04])),
                views_X_WS=views, view_points=[rng.uniform(-0.1, 0.1, (n, 3)) for n in (10, 0, 25)],
                sample_points=samples, sample_first_view=rng.integers(-1, 3, 50),
                motion=mcap_log.RobotMotion(t, q, X_WB, spec.X_FS),
                capture_times=np.array([s.t0 for s in timeline.segments if s.kind == CAPTURE]),
                sensor=spec, camera_offsets=spec.camera_offsets("stereo"), start_ns=mcap_log.created_ns(CREATED),
                urdf_path=MODELS_DIR / "ur10e" / "ur10e.urdf")


def _decoder(schema):
    """Protobuf message class of a foxglove schema (a FileDescriptorSet)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def _read_log(path: Path) -> tuple[dict, dict, list]:
    """(topic -> schema name, topic -> [(log_time, decoded message)], attachments) of an MCAP file."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        classes = {t: _decoder(s) for t, s in schemas.items()}
        decoded: dict[str, list] = {t: [] for t in schemas}
        for _, ch, msg in reader.iter_messages(log_time_order=True):
            decoded[ch.topic].append((msg.log_time, classes[ch.topic].FromString(msg.data)))
        attachments = list(reader.iter_attachments())
    return {t: s.name for t, s in schemas.items()}, decoded, attachments


def _X(translation, rotation) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = Rotation.from_quat([rotation.x, rotation.y, rotation.z, rotation.w]).as_matrix()
    X[:3, 3] = [translation.x, translation.y, translation.z]
    return X


def _world_poses(tf_msg) -> dict[str, np.ndarray]:
    """Every frame's pose in `world`, composed from one FrameTransforms message's parent -> child links."""
    rel = {t.child_frame_id: (t.parent_frame_id, _X(t.translation, t.rotation)) for t in tf_msg.transforms}
    out = {"world": np.eye(4)}

    def pose(frame: str) -> np.ndarray:
        if frame not in out:
            parent, X = rel[frame]
            out[frame] = pose(parent) @ X
        return out[frame]

    for frame in rel:
        pose(frame)
    return out


def _drake_link_poses(X_WB: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
    """Each UR10e link's pose in the world by Drake's own URDF parser and kinematics (independent of the log)."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from vpdrake.util.folders import MODELS_DIR
    UR10E_URDF = MODELS_DIR / "ur10e" / "ur10e.urdf"

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(UR10E_URDF))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"), RigidTransform(X_WB))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    names = ("base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
             "wrist_3_link", "tool0")
    return {n: plant.GetFrameByName(n).CalcPoseInWorld(ctx).GetAsMatrix4() for n in names}


def test_mcap_log_robot_follows_the_timeline(tmp_path: Path) -> None:
    """Joint states and link transforms over the whole timeline at >= 30 Hz, from `created`, matching Drake's FK."""
    import calendar

    inputs = _log_inputs(np.random.default_rng(3))
    path = tmp_path / "plan.mcap"
    write_mcap_log(path, **inputs)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.mcap"]  # no temp file left
    names, decoded, attachments = _read_log(path)
    assert names == {"/cell": "foxglove.SceneUpdate", "/robot/model": "foxglove.SceneUpdate",
                     "/tf": "foxglove.FrameTransforms", "/robot/joints": "foxglove.JointStates",
                     "/sensor/frustums": "foxglove.SceneUpdate", "/views/points": "foxglove.PointCloud",
                     "/coverage": "foxglove.PointCloud", "/sensor/camera_0/calibration": "foxglove.CameraCalibration",
                     "/sensor/camera_1/calibration": "foxglove.CameraCalibration"}
    start = calendar.timegm((2025, 1, 2, 3, 4, 5)) * 10**9
    motion = inputs["motion"]
    end = start + round(motion.times[-1] * 1e9)
    for topic in ("/tf", "/robot/joints"):
        times = np.array([t for t, _ in decoded[topic]])
        assert times[0] == start and times[-1] == end, topic
        assert np.diff(times).max() <= 10**9 / 30 and np.all(np.diff(times) > 0), topic
    # The joint states are the movej timeline's positions, in the URDF's joint order.
    for (t, js), q in zip(decoded["/robot/joints"], motion.joints):
        assert [j.name for j in js.joints] == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
        assert js.timestamp.seconds * 10**9 + js.timestamp.nanos == t
        np.testing.assert_allclose([j.position for j in js.joints], q, atol=1e-12)
    # Link poses composed from the logged transforms = Drake's FK of the URDF at the logged joints.
    by_time = dict(decoded["/tf"])
    for j in range(0, len(motion.times), 7):
        t = start + round(motion.times[j] * 1e9)
        logged = _world_poses(by_time[t])
        for link, X in _drake_link_poses(motion.X_WB, motion.joints[j]).items():
            np.testing.assert_allclose(logged[link], X, atol=1e-9, err_msg=link)
        X_WS = logged["tool0"] @ motion.X_FS
        np.testing.assert_allclose(logged["sensor"], X_WS, atol=1e-9)
        for i, p in enumerate(inputs["camera_offsets"]):
            np.testing.assert_allclose(logged[f"camera_{i}"][:3, 3], X_WS[:3, :3] @ p + X_WS[:3, 3], atol=1e-9)
    # At each capture the logged sensor frame stands at the view's pose (the views came from DH FK).
    for tc, X in zip(inputs["capture_times"], inputs["views_X_WS"]):
        tf = min(by_time, key=lambda t: abs(t - (start + tc * 1e9)))
        np.testing.assert_allclose(_world_poses(by_time[tf])["sensor"], X, atol=1e-9)
    # The robot is drawn: every link's visuals locked to its frame, and the URDF rides along.
    (_, model), = decoded["/robot/model"]
    ents = {e.id: e for e in model.entities}
    assert {e.frame_id for e in ents.values()} == {"base_link", "shoulder_link", "upper_arm_link", "forearm_link",
                                                   "wrist_1_link", "wrist_2_link", "wrist_3_link", "sensor"}
    assert all(e.frame_locked for e in ents.values())
    assert sum(len(e.cylinders) for e in ents.values()) == 14 and len(ents["robot/sensor"].cubes) == 1
    (att,) = attachments
    assert att.name == "ur10e.urdf" and att.data.startswith(b"<?xml") and b'<robot name="ur10e">' in att.data


def test_mcap_log_frustums_and_calibration_at_each_capture(tmp_path: Path) -> None:
    """At capture i: frustum i (both cameras' measured volumes) whose far/near corners project to the image corners."""
    inputs = _log_inputs(np.random.default_rng(4))
    path = tmp_path / "plan.mcap"
    write_mcap_log(path, **inputs)
    _, decoded, _ = _read_log(path)
    spec, start = inputs["sensor"], inputs["start_ns"]
    capture_ns = [start + round(t * 1e9) for t in inputs["capture_times"]]
    assert [t for t, _ in decoded["/sensor/frustums"]] == capture_ns
    K = np.array([[spec.fx, 0, spec.cx], [0, spec.fy, spec.cy], [0, 0, 1]])
    corners = np.array([[-0.5, -0.5], [spec.width - 0.5, -0.5], [spec.width - 0.5, spec.height - 0.5],
                        [-0.5, spec.height - 0.5]])
    for i, ((_, upd), X_WS) in enumerate(zip(decoded["/sensor/frustums"], inputs["views_X_WS"])):
        ents = {e.id: e for e in upd.entities}
        assert set(ents) == ({"frustum/0"} if i == 0 else {f"frustum/{i}", f"frustum/{i - 1}"})
        now = ents[f"frustum/{i}"].lines[0]
        assert now.color.a == 1.0 and ents[f"frustum/{i}"].frame_id == "world"
        P_W = np.array([[p.x, p.y, p.z] for p in now.points])
        assert len(P_W) == 2 * 16 * 2  # 16 segments per camera, 2 cameras, 2 ends each
        for c, p_SC in enumerate(inputs["camera_offsets"]):
            P_C = (P_W[64 * c // 2: 64 * (c + 1) // 2] - X_WS[:3, 3]) @ X_WS[:3, :3] - p_SC
            depths = np.round(P_C[:, 2], 9)
            assert set(depths) == {0.0, spec.depth_min, spec.depth_max}
            for z in (spec.depth_min, spec.depth_max):
                pts = np.unique(np.round(P_C[depths == round(z, 9)], 12), axis=0)
                uv = (pts @ K.T)[:, :2] / z
                assert len(pts) == 4
                assert sorted(map(tuple, np.round(uv, 6))) == sorted(map(tuple, corners))
    for c in (0, 1):
        cals = decoded[f"/sensor/camera_{c}/calibration"]
        assert [t for t, _ in cals] == capture_ns
        cal = cals[0][1]
        assert cal.frame_id == f"camera_{c}" and (cal.width, cal.height) == (spec.width, spec.height)
        np.testing.assert_allclose(np.reshape(cal.K, (3, 3)), K)
    # Points and coverage after each view at its capture; coverage graded by the covering view.
    for (t, pc), pts, tc in zip(decoded["/views/points"], inputs["view_points"], capture_ns):
        assert pc.frame_id == "world" and pc.point_stride == 12 and t == tc
        np.testing.assert_allclose(np.frombuffer(pc.data, "<f4").reshape(-1, 3), pts, atol=1e-6)
    cov = decoded["/coverage"]
    assert [t for t, _ in cov] == [start, *capture_ns]
    first = inputs["sample_first_view"]
    for i, (_, pc) in enumerate(cov):
        rgba = np.frombuffer(pc.data, np.uint8).reshape(-1, pc.point_stride)[:, 12:16]
        covered = (first >= 0) & (first <= i - 1)
        assert np.all(rgba[covered, 1] > 100) and np.all(rgba[covered, 0] == 0)
        assert np.all(rgba[~covered, 0] > 200) and np.all(rgba[~covered, 1] < 100)
    rgba_last = np.frombuffer(cov[-1][1].data, np.uint8).reshape(-1, 16)[:, 12:16]
    assert rgba_last[first == 0, 1].min() > rgba_last[first == 2, 1].max()
    (_, cell), = decoded["/cell"]
    ents = {e.id: e for e in cell.entities}
    assert ents["table"].cubes[0].size.x == pytest.approx(1.0)
    assert len(ents["workpiece"].triangles[0].points) == 8 and len(ents["workpiece"].triangles[0].indices) == 36


def test_created_ns_reads_plan_json_time() -> None:
    assert mcap_log.created_ns("1970-01-01T00:00:01+00:00") == 10**9
    assert mcap_log.created_ns("2025-01-02T04:04:05.5+01:00") == mcap_log.created_ns(CREATED) + 5 * 10**8
    with pytest.raises(ValueError):
        mcap_log.created_ns("2025-01-02T03:04:05")


def test_mcap_log_failure_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    inputs = _log_inputs(np.random.default_rng(5))
    calls = {"n": 0}
    real = mcap_log._point_cloud

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("disk on fire")
        return real(*args, **kwargs)

    monkeypatch.setattr(mcap_log, "_point_cloud", failing)
    path = tmp_path / "plan.mcap"
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_mcap_log(path, **inputs)
    assert list(tmp_path.iterdir()) == []
    # An existing log survives a failed rewrite untouched.
    monkeypatch.setattr(mcap_log, "_point_cloud", real)
    write_mcap_log(path, **inputs)
    before = path.read_bytes()
    calls["n"] = 0
    monkeypatch.setattr(mcap_log, "_point_cloud", failing)
    with pytest.raises(RuntimeError):
        write_mcap_log(path, **inputs)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["plan.mcap"]


def test_mcap_log_rejects_bad_input(tmp_path: Path) -> None:
    inputs = _log_inputs(np.random.default_rng(6))
    m = inputs["motion"]
    bad = [{"view_points": inputs["view_points"][:2]}, {"sample_first_view": np.full(50, 3)},
           {"capture_times": inputs["capture_times"][:2]},
           {"capture_times": inputs["capture_times"] + 100.0},
           # 10 Hz is too coarse for a log that shows the robot move.
           {"motion": mcap_log.RobotMotion(m.times[::5], m.joints[::5], m.X_WB, m.X_FS)},
           {"motion": mcap_log.RobotMotion(m.times, m.joints[:, :5], m.X_WB, m.X_FS)}]
    for change in bad:
        with pytest.raises(ValueError):
            write_mcap_log(tmp_path / "x.mcap", **{**inputs, **change})
    assert list(tmp_path.iterdir()) == []


def test_a_report_process_that_cannot_start_leaves_the_drawing_here(monkeypatch, caplog) -> None:
    """No interpreter to start (an embedded Python): ReportJob.start says so in a warning and returns None; a
    job closed without a figure (a plan that failed) ends its process."""
    from vpdrake.exports import report_png

    job = report_png.ReportJob.start()
    assert job is not None and job._proc.poll() is None
    job.close()  # kills it and returns at once: the process goes in its own time
    assert job._proc.wait(timeout=30) == -signal.SIGKILL

    def no_interpreter(*args, **kwargs):
        raise FileNotFoundError(2, "No such file or directory", sys.executable)

    monkeypatch.setattr(report_png.subprocess, "Popen", no_interpreter)
    with caplog.at_level("WARNING"):
        assert report_png.ReportJob.start() is None
    assert "report.png is drawn in this process" in caplog.text
