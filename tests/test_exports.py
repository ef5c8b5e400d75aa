"""Exports: URScript (round trip, sanitising, structure), pose CSV (conventions, bad input), MCAP log."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from vpdrake.util.errors import VpdrakeError
from vpdrake.exports import mcap_log
from vpdrake.exports.mcap_log import write_mcap_log
from vpdrake.exports.poses_csv import R_ES, read_poses_csv, write_poses_csv
from vpdrake.exports.urscript import (ProgramStep, parse_urscript, render_urscript, sanitize_name,
                                      write_urscript)

META = dict(workpiece="bracket", sha256="ab" * 32, version="0.1.0", created="2025-01-02T03:04:05+00:00")


def _steps(rng: np.random.Generator, n_views: int = 4) -> list[ProgramStep]:
    """Alternate via and view steps with random joints in [-2pi, 2pi]."""
    steps = []
    for i in range(n_views):
        steps.append(ProgramStep("via", rng.uniform(-2 * np.pi, 2 * np.pi, 6)))
        steps.append(ProgramStep("view", rng.uniform(-2 * np.pi, 2 * np.pi, 6), view_index=i))
    return steps


# --- URScript -------------------------------------------------------------------------------------

def test_urscript_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    steps = _steps(rng)
    q_home = rng.uniform(-np.pi, np.pi, 6)
    path = tmp_path / "prog.script"
    write_urscript(path, steps, q_home=q_home, **META)
    parsed = parse_urscript(path.read_text())
    expected = [("home", q_home)] + [(s.kind, s.joints) for s in steps] + [("home", q_home)]
    assert [k for k, _ in parsed] == [k for k, _ in expected]
    for (_, q), (_, q_ref) in zip(parsed, expected):
        np.testing.assert_allclose(q, q_ref, rtol=0, atol=1e-9)
    assert not list(tmp_path.glob(".*"))  # atomic write left no temp file


def test_urscript_structure() -> None:
    rng = np.random.default_rng(1)
    text = render_urscript(_steps(rng, 3), q_home=np.zeros(6), **META, joint_speed=0.5, joint_accel=0.8, settle_s=0.3)
    lines = text.splitlines()
    # Balanced def/end, and each block indented 2 spaces deeper than its def.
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
        if word.startswith("def "):
            assert re.fullmatch(r"def [A-Za-z_]\w*\([\w, ]*\):", word), line
            depth += 1
    assert depth == 0
    assert "def vpdrake_inspection():" in lines and lines[-1] == "vpdrake_inspection()"
    assert "  speed = 0.5" in lines and "  accel = 0.8" in lines and "  settle = 0.3" in lines
    assert "  def capture(index):" in lines
    # Every movej has 6 numbers and uses the program's accel and speed.
    movej = [l for l in lines if "movej(" in l and not l.lstrip().startswith("#")]
    assert len(movej) == 2 + 6
    for line in movej:
        m = re.search(r"movej\(\[([^\]]*)\], a=accel, v=speed\)", line)
        assert m is not None, line
        assert len([float(v) for v in m.group(1).split(",")]) == 6
    # After each view: settle, then capture with the view index.
    for i in range(3):
        j = next(n for n, l in enumerate(lines) if l.endswith(f"# view {i}"))
        assert lines[j + 1] == "  sleep(settle)" and lines[j + 2] == f"  capture({i})"
    assert "# views: 3" in lines
    assert lines[0].startswith("#") and lines[6].startswith("#")  # header is comments only


@pytest.mark.parametrize("evil", ["evil\nmovej([0,0,0,0,0,0])\n# x", 'a"); popup("x', "x\r\nend\ndef y():", "#(a b)"])
def test_urscript_sanitises_names(evil: str) -> None:
    name = sanitize_name(evil)
    assert re.fullmatch(r"[A-Za-z0-9_.\-]{1,64}", name)
    assert sanitize_name("") == "_" and len(sanitize_name("x" * 200)) == 64
    steps = [ProgramStep("view", np.zeros(6), view_index=0)]
    text = render_urscript(steps, q_home=np.ones(6), **{**META, "workpiece": evil, "created": evil, "version": evil})
    lines = text.splitlines()
    assert sum("movej(" in l for l in lines) == 3  # home, view, home: nothing injected
    header = [l for l in lines if l.startswith("# workpiece:")]
    assert header == [f"# workpiece: {name}"]
    assert not any("popup" in l and not l.startswith("#") for l in lines)
    assert [k for k, _ in parse_urscript(text)] == ["home", "view", "home"]


def test_urscript_rejects_bad_input() -> None:
    with pytest.raises(VpdrakeError):
        render_urscript([], q_home=np.zeros(6), **META, program_name="1bad-name")
    with pytest.raises(VpdrakeError):
        render_urscript([], q_home=np.zeros(6), **META, joint_speed=0.0)
    with pytest.raises(ValueError):
        render_urscript([ProgramStep("view", np.zeros(6))], q_home=np.zeros(6), **META)
    with pytest.raises(ValueError):
        render_urscript([ProgramStep("via", np.zeros(5))], q_home=np.zeros(6), **META)
    with pytest.raises(ValueError):
        render_urscript([ProgramStep("via", np.full(6, np.nan))], q_home=np.zeros(6), **META)
    with pytest.raises(VpdrakeError, match="6 numbers"):
        parse_urscript("  movej([1, 2, 3], a=accel, v=speed)  # via\n")
    with pytest.raises(VpdrakeError, match="marker"):
        parse_urscript("  movej([1, 2, 3, 4, 5, 6], a=accel, v=speed)\n")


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

def _log_inputs(rng: np.random.Generator) -> dict:
    box = trimesh.creation.box(extents=(0.2, 0.1, 0.05))
    box.apply_translation((0.6, 0.0, 0.025))
    k, m = 3, 31
    views = _random_poses(rng, k)
    samples = rng.uniform(-0.1, 0.1, (50, 3))
    first = rng.integers(-1, k, 50)
    times = np.linspace(0.0, 3.0, m)
    return dict(workpiece_mesh_W=box, table_box=(np.array([0.6, 0.0, -0.02]), np.array([1.0, 0.8, 0.04])),
                views_X_WS=views, view_points=[rng.uniform(-0.1, 0.1, (n, 3)) for n in (10, 0, 25)],
                sample_points=samples, sample_first_view=first, joint_times=times,
                joint_path=rng.uniform(-np.pi, np.pi, (m, 6)),
                link_poses={"tool0": _random_poses(rng, m), "wrist_3_link": _random_poses(rng, m)},
                view_times=np.array([0.5, 1.5, 2.5]), start_ns=1_700_000_000_000_000_000)


def _decoder(schema):
    """Protobuf message class of a foxglove schema (a FileDescriptorSet)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def test_mcap_log_contents(tmp_path: Path) -> None:
    inputs = _log_inputs(np.random.default_rng(3))
    path = tmp_path / "plan.mcap"
    write_mcap_log(path, **inputs)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.mcap"]  # no temp file left

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == {"/cell", "/tf", "/views/points", "/coverage", "/robot/joints"}
        schema_of = {t: summary.schemas[c.schema_id] for t, c in channels.items()}
        assert {t: (s.name, s.encoding, channels[t].message_encoding) for t, s in schema_of.items()} == {
            "/cell": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
            "/tf": ("foxglove.FrameTransform", "protobuf", "protobuf"),
            "/views/points": ("foxglove.PointCloud", "protobuf", "protobuf"),
            "/coverage": ("foxglove.PointCloud", "protobuf", "protobuf"),
            "/robot/joints": ("vpdrake.JointPositions", "jsonschema", "json"),
        }
        counts = {channels_t: summary.statistics.channel_message_counts[c.id] for channels_t, c in channels.items()}
        assert counts == {"/cell": 1, "/tf": 3 + 2 * 31, "/views/points": 3, "/coverage": 3, "/robot/joints": 31}
        msgs = [(ch.topic, msg) for _, ch, msg in reader.iter_messages(log_time_order=True)]

    start = inputs["start_ns"]
    classes = {t: _decoder(s) for t, s in schema_of.items() if s.encoding == "protobuf"}
    decoded = {t: [] for t in channels}
    for topic, msg in msgs:
        body = json.loads(msg.data) if topic == "/robot/joints" else classes[topic].FromString(msg.data)
        decoded[topic].append((msg.log_time, body))

    (t_cell, cell), = decoded["/cell"]
    assert t_cell == start
    ents = {e.id: e for e in cell.entities}
    assert ents["table"].cubes[0].size.x == pytest.approx(1.0)
    tri = ents["workpiece"].triangles[0]
    assert len(tri.points) == 8 and len(tri.indices) == 3 * 12

    sensor = [(t, m) for t, m in decoded["/tf"] if m.child_frame_id == "sensor"]
    assert [t - start for t, _ in sensor] == [500_000_000, 1_500_000_000, 2_500_000_000]
    for (_, m), X in zip(sensor, inputs["views_X_WS"]):
        assert m.parent_frame_id == "world"
        q = [m.rotation.x, m.rotation.y, m.rotation.z, m.rotation.w]
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), X[:3, :3], atol=1e-9)
        np.testing.assert_allclose([m.translation.x, m.translation.y, m.translation.z], X[:3, 3], atol=1e-12)
    assert {m.child_frame_id for _, m in decoded["/tf"]} == {"sensor", "tool0", "wrist_3_link"}

    for (t, pc), pts, vt in zip(decoded["/views/points"], inputs["view_points"], inputs["view_times"]):
        assert pc.frame_id == "world" and pc.point_stride == 12 and t == start + round(vt * 1e9)
        np.testing.assert_allclose(np.frombuffer(pc.data, "<f4").reshape(-1, 3), pts, atol=1e-6)

    first = inputs["sample_first_view"]
    for i, (_, pc) in enumerate(decoded["/coverage"]):
        assert [f.name for f in pc.fields] == ["x", "y", "z", "red", "green", "blue", "alpha"]
        rgba = np.frombuffer(pc.data, np.uint8).reshape(-1, pc.point_stride)[:, 12:16]
        covered = (first >= 0) & (first <= i)
        assert np.all(rgba[covered, 1] > 100) and np.all(rgba[covered, 0] == 0)
        assert np.all(rgba[~covered, 0] > 200) and np.all(rgba[~covered, 1] < 100)
    # Greener for earlier views: grading tells the views apart.
    rgba_last = np.frombuffer(decoded["/coverage"][-1][1].data, np.uint8).reshape(-1, 16)[:, 12:16]
    assert rgba_last[first == 0, 1].min() > rgba_last[first == 2, 1].max()

    t0, j0 = decoded["/robot/joints"][0]
    assert j0["names"][0] == "shoulder_pan_joint" and len(j0["names"]) == 6
    np.testing.assert_allclose(j0["positions"], inputs["joint_path"][0])
    assert j0["timestamp"] == {"sec": start // 10**9, "nsec": start % 10**9} and t0 == start
    log_times = [m.log_time for _, m in msgs]
    assert log_times == sorted(log_times)


def test_mcap_log_default_times_and_no_links(tmp_path: Path) -> None:
    inputs = _log_inputs(np.random.default_rng(4))
    del inputs["view_times"], inputs["link_poses"], inputs["start_ns"]
    path = tmp_path / "plan.mcap"
    write_mcap_log(path, **inputs)
    write_mcap_log(path, **inputs)  # overwriting an existing log is fine
    with open(path, "rb") as f:
        msgs = [(ch.topic, msg.log_time) for _, ch, msg in make_reader(f).iter_messages()]
    assert sorted(t for topic, t in msgs if topic == "/tf") == [0, 1_000_000_000, 2_000_000_000]
    assert sorted(t for topic, t in msgs if topic == "/coverage") == [0, 1_000_000_000, 2_000_000_000]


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


def test_mcap_log_rejects_bad_shapes(tmp_path: Path) -> None:
    inputs = _log_inputs(np.random.default_rng(6))
    with pytest.raises(ValueError):
        write_mcap_log(tmp_path / "x.mcap", **{**inputs, "view_points": inputs["view_points"][:2]})
    with pytest.raises(ValueError):
        write_mcap_log(tmp_path / "x.mcap", **{**inputs, "sample_first_view": np.full(50, 3)})
    assert list(tmp_path.iterdir()) == []
