"""MCAP log of an inspection plan for Foxglove: cell, sensor views, measured points, coverage, joint path."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

import foxglove
from foxglove import channels as fch

try:
    from foxglove import messages as fm
except ImportError:  # foxglove-sdk before the rename of `schemas` to `messages`
    from foxglove import schemas as fm  # type: ignore[no-redef]

from vpdrake.util.atomic import atomic_path

TOPIC_CELL = "/cell"
TOPIC_TF = "/tf"
TOPIC_VIEW_POINTS = "/views/points"
TOPIC_COVERAGE = "/coverage"
TOPIC_JOINTS = "/robot/joints"
TOPICS = (TOPIC_CELL, TOPIC_TF, TOPIC_VIEW_POINTS, TOPIC_COVERAGE, TOPIC_JOINTS)

WORLD_FRAME = "world"
SENSOR_FRAME = "sensor"
UR_JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                  "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")

JOINTS_SCHEMA: dict[str, Any] = {
    "title": "vpdrake.JointPositions",
    "description": "UR10e joint positions (rad) along the planned path",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {"sec": {"type": "integer", "minimum": 0},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
        },
        "names": {"type": "array", "items": {"type": "string"}},
        "positions": {"type": "array", "items": {"type": "number"}},
    },
}

_TABLE_COLOR = (0.55, 0.45, 0.35, 1.0)
_WORKPIECE_COLOR = (0.7, 0.72, 0.75, 1.0)
_RED = (230, 40, 40, 255)


def _ns(t_s: float, start_ns: int) -> int:
    """Seconds after the start -> absolute nanoseconds."""
    return int(start_ns) + int(round(float(t_s) * 1e9))


def _stamp(ns: int) -> Any:
    """Foxglove Timestamp of an absolute nanosecond time."""
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _pose(X: np.ndarray) -> Any:
    """Foxglove Pose of a 4x4 transform."""
    qx, qy, qz, qw = Rotation.from_matrix(X[:3, :3]).as_quat()
    p = X[:3, 3]
    return fm.Pose(position=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                   orientation=fm.Quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw)))


def _identity_pose() -> Any:
    """Foxglove Pose of the identity."""
    return _pose(np.eye(4))


def _frame_transform(ns: int, child: str, X_WC: np.ndarray) -> Any:
    """FrameTransform world -> child at absolute time ns."""
    qx, qy, qz, qw = Rotation.from_matrix(X_WC[:3, :3]).as_quat()
    p = X_WC[:3, 3]
    return fm.FrameTransform(timestamp=_stamp(ns), parent_frame_id=WORLD_FRAME, child_frame_id=child,
                             translation=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                             rotation=fm.Quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw)))


def _point_cloud(ns: int, points: np.ndarray, rgba: np.ndarray | None = None) -> Any:
    """PointCloud in the world frame: float32 x,y,z (m), plus uint8 red,green,blue,alpha when rgba (n,4) is given."""
    f32, u8 = fm.PackedElementFieldNumericType.Float32, fm.PackedElementFieldNumericType.Uint8
    fields = [fm.PackedElementField(name=n, offset=4 * i, type=f32) for i, n in enumerate("xyz")]
    if rgba is None:
        dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    else:
        dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                          ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")])
        fields += [fm.PackedElementField(name=n, offset=12 + i, type=u8)
                   for i, n in enumerate(("red", "green", "blue", "alpha"))]
    buf = np.zeros(len(points), dtype=dtype)
    for i, n in enumerate("xyz"):
        buf[n] = points[:, i]
    if rgba is not None:
        for i, n in enumerate(("red", "green", "blue", "alpha")):
            buf[n] = rgba[:, i]
    return fm.PointCloud(timestamp=_stamp(ns), frame_id=WORLD_FRAME, pose=_identity_pose(),
                         point_stride=dtype.itemsize, fields=fields, data=buf.tobytes())


def coverage_colors(sample_first_view: np.ndarray, after_view: int, n_views: int) -> np.ndarray:
    """(n,4) uint8 RGBA after view `after_view`: covered green (bright = early view, dark = late), uncovered red."""
    first = np.asarray(sample_first_view)
    rgba = np.tile(np.array(_RED, dtype=np.uint8), (len(first), 1))
    covered = (first >= 0) & (first <= after_view)
    # Grade by the covering view so the viewer shows what each view added.
    frac = first[covered] / max(n_views - 1, 1)
    rgba[covered, 0] = 0
    rgba[covered, 1] = np.round(255 - 150 * frac).astype(np.uint8)
    rgba[covered, 2] = np.round(40 + 60 * frac).astype(np.uint8)
    return rgba


def _cell_update(workpiece_mesh_W: trimesh.Trimesh, table_box: tuple[np.ndarray, np.ndarray]) -> Any:
    """SceneUpdate with the table (CubePrimitive) and the workpiece (TriangleListPrimitive), world frame."""
    center, size = (np.asarray(a, dtype=float).reshape(3) for a in table_box)
    X_table = np.eye(4)
    X_table[:3, 3] = center
    table = fm.SceneEntity(
        timestamp=_stamp(0), frame_id=WORLD_FRAME, id="table",
        cubes=[fm.CubePrimitive(pose=_pose(X_table),
                                size=fm.Vector3(x=float(size[0]), y=float(size[1]), z=float(size[2])),
                                color=_color(_TABLE_COLOR))])
    vertices = np.asarray(workpiece_mesh_W.vertices, dtype=float)
    faces = np.asarray(workpiece_mesh_W.faces, dtype=np.int64)
    triangles = fm.TriangleListPrimitive(
        pose=_identity_pose(),
        points=[fm.Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in vertices],
        color=_color(_WORKPIECE_COLOR),
        indices=[int(i) for i in faces.reshape(-1)])
    workpiece = fm.SceneEntity(timestamp=_stamp(0), frame_id=WORLD_FRAME, id="workpiece", triangles=[triangles])
    return fm.SceneUpdate(entities=[table, workpiece])


def _color(rgba: tuple[float, float, float, float]) -> Any:
    """Foxglove Color of an RGBA tuple in [0, 1]."""
    return fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _check(views_X_WS: np.ndarray, view_points: list[np.ndarray], sample_points: np.ndarray,
           sample_first_view: np.ndarray, joint_times: np.ndarray, joint_path: np.ndarray,
           link_poses: dict[str, np.ndarray] | None, view_times: np.ndarray) -> None:
    """Validate shapes and values before anything is written (caller bugs -> ValueError)."""
    k = len(views_X_WS)
    if views_X_WS.ndim != 3 or views_X_WS.shape[1:] != (4, 4):
        raise ValueError(f"views_X_WS must be (k,4,4), got {views_X_WS.shape}")
    if len(view_points) != k or any(np.asarray(p).ndim != 2 or np.asarray(p).shape[1] != 3 for p in view_points):
        raise ValueError(f"view_points must be {k} arrays of shape (n_i,3)")
    if sample_points.ndim != 2 or sample_points.shape[1] != 3:
        raise ValueError(f"sample_points must be (n,3), got {sample_points.shape}")
    if sample_first_view.shape != (len(sample_points),):
        raise ValueError(f"sample_first_view must be ({len(sample_points)},), got {sample_first_view.shape}")
    if np.any((sample_first_view < -1) | (sample_first_view >= k)):
        raise ValueError(f"sample_first_view values must be -1 or a view index in [0, {k})")
    if joint_times.ndim != 1 or joint_path.shape != (len(joint_times), 6):
        raise ValueError(f"joint_times (m,) and joint_path (m,6) disagree: {joint_times.shape}, {joint_path.shape}")
    if view_times.shape != (k,):
        raise ValueError(f"view_times must be ({k},), got {view_times.shape}")
    for name, arr in (("joint_times", joint_times), ("view_times", view_times)):
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise ValueError(f"{name} must be finite seconds >= 0")
    for name, X in (link_poses or {}).items():
        if np.asarray(X).shape != (len(joint_times), 4, 4):
            raise ValueError(f"link_poses[{name!r}] must be ({len(joint_times)},4,4), got {np.asarray(X).shape}")


def write_mcap_log(path: str | Path, *, workpiece_mesh_W: trimesh.Trimesh,
                   table_box: tuple[np.ndarray, np.ndarray], views_X_WS: np.ndarray,
                   view_points: list[np.ndarray], sample_points: np.ndarray, sample_first_view: np.ndarray,
                   joint_times: np.ndarray, joint_path: np.ndarray,
                   link_poses: dict[str, np.ndarray] | None = None, start_ns: int = 0,
                   view_times: np.ndarray | None = None) -> None:
    """Write a Foxglove MCAP (world frame, m, s after start_ns; view i at view_times[i], default i s); atomic."""
    views_X_WS = np.asarray(views_X_WS, dtype=float)
    sample_points = np.asarray(sample_points, dtype=float)
    sample_first_view = np.asarray(sample_first_view).astype(np.int64)
    joint_times = np.asarray(joint_times, dtype=float).reshape(-1)
    joint_path = np.asarray(joint_path, dtype=float)
    k = len(views_X_WS)
    vt = np.arange(k, dtype=float) if view_times is None else np.asarray(view_times, dtype=float).reshape(-1)
    _check(views_X_WS, view_points, sample_points, sample_first_view, joint_times, joint_path, link_poses, vt)

    # Each event: (time ns, order within a time, topic, message factory); logged in time order so the
    # file is log-time ordered for any reader. Factories defer building big messages until logging.
    events: list[tuple[int, int, str, Callable[[], Any]]] = []
    events.append((_ns(0.0, start_ns), 0, TOPIC_CELL, lambda: _cell_update(workpiece_mesh_W, table_box)))
    for i in range(k):
        ns = _ns(vt[i], start_ns)
        events.append((ns, 1, TOPIC_TF, lambda ns=ns, i=i: _frame_transform(ns, SENSOR_FRAME, views_X_WS[i])))
        events.append((ns, 2, TOPIC_VIEW_POINTS,
                       lambda ns=ns, i=i: _point_cloud(ns, np.asarray(view_points[i], dtype=float).reshape(-1, 3))))
        events.append((ns, 3, TOPIC_COVERAGE,
                       lambda ns=ns, i=i: _point_cloud(ns, sample_points, coverage_colors(sample_first_view, i, k))))
    if k == 0:  # still say what is uncovered
        ns0 = _ns(0.0, start_ns)
        events.append((ns0, 3, TOPIC_COVERAGE,
                       lambda: _point_cloud(ns0, sample_points, coverage_colors(sample_first_view, -1, 0))))
    for j, t in enumerate(joint_times):
        ns = _ns(t, start_ns)
        events.append((ns, 4, TOPIC_JOINTS, lambda ns=ns, j=j: {
            "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
            "names": list(UR_JOINT_NAMES),
            "positions": [float(v) for v in joint_path[j]]}))
        for name, X in (link_poses or {}).items():
            events.append((ns, 5, TOPIC_TF, lambda ns=ns, j=j, name=name, X=X:
                           _frame_transform(ns, name, np.asarray(X[j], dtype=float))))
    events.sort(key=lambda e: (e[0], e[1]))

    # A private context keeps this log independent of the SDK's global context (and of other logs).
    ctx = foxglove.Context()
    with atomic_path(path) as tmp:
        # The writer must be closed (footer written) before atomic_path renames or removes the file.
        with foxglove.open_mcap(tmp, allow_overwrite=True, context=ctx):
            chans: dict[str, Any] = {
                TOPIC_CELL: fch.SceneUpdateChannel(TOPIC_CELL, context=ctx),
                TOPIC_TF: fch.FrameTransformChannel(TOPIC_TF, context=ctx),
                TOPIC_VIEW_POINTS: fch.PointCloudChannel(TOPIC_VIEW_POINTS, context=ctx),
                TOPIC_COVERAGE: fch.PointCloudChannel(TOPIC_COVERAGE, context=ctx),
                TOPIC_JOINTS: foxglove.Channel(TOPIC_JOINTS, schema=JOINTS_SCHEMA, context=ctx),
            }
            try:
                for ns, _, topic, make in events:
                    chans[topic].log(make(), log_time=ns)
            finally:
                for ch in chans.values():
                    ch.close()
