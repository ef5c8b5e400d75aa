"""review.html: a Meshcat recording of the robot running the program, the part coloured by coverage.

The cell (the same plant description as every other Drake model here) is posed along the program's
movej timeline and recorded with MeshcatVisualizer's StartRecording / PublishRecording; Meshcat's
StaticHtml() then holds the scene and the animation in one self-contained file (three.js inlined)
that opens offline. The part's surface samples are drawn over it, each in the colour of the view
that first measures it (a hue per view, appearing at that view's capture; red where no view
measures it), and each capture shows both cameras' measured volume while the sensor stands still.
The camera frames the part; the page is titled with the part and the plan and carries a heads-up
line (view i of n, the time in the cycle, the coverage so far: vpdrake.exports.review_hud).
"""

from __future__ import annotations

import colorsys
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.exports.frustum import frustum_segments
from vpdrake.exports.review_hud import COVERAGE_KEY, add_heads_up, hud_phases, review_title
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.util.atomic import write_text_atomic

FPS = 30.0                       # animation frames per second (the recording's publish rate)
ROOT = "/review"
UNCOVERED_RGB = (0.85, 0.12, 0.12)
FRUSTUM_RGBA = (0.05, 0.05, 0.05, 1.0)  # black: no hue to mistake for a view, the robot or the table
# Hue bands (HSV, [0,1)) for the views' colours: yellow to cyan and violet to magenta, leaving out red
# (uncovered), the table's brown (~0.08), the UR arms' blue (~0.58) and the KUKA's and ABB's orange
# (~0.05-0.07; MeshcatVisualizer draws their URDFs' OBJ meshes as it does the UR's cylinders), so no
# view reads as any of them.
HUES = ((0.14, 0.48), (0.70, 0.92))
# The camera (Meshcat's perspective camera: a 75 deg vertical field, meshcat.js create_camera) frames the part:
# its bounding box spans PART_SHARE of the picture's half-height and half-width (a window of ASPECT width to
# height; a wider one shows more round it), leaving room for the sensor and the arm reaching in. It looks from
# the side of the robot base -> part line, turned VIEW_AZIMUTH_DEG away from the base (so the arm reaching in
# stands beside the part, not in front of it), from VIEW_ELEVATION_DEG above.
CAMERA_FOV_DEG = 75.0
ASPECT = 1.6
PART_SHARE = 0.75
VIEW_AZIMUTH_DEG = 30.0
VIEW_ELEVATION_DEG = 35.0
# Samples sit this far off the surface (m, along their normals) so the grey part never hides them.
_LIFT = 0.0005


@dataclass(frozen=True)
class Capture:
    """One capture of the program: the view it takes, when the sensor stands still there (settle start to capture
    end, s), when its capture segment starts (s) and its pose."""

    view: int
    t_start: float
    t_end: float
    X_WS: np.ndarray
    t_capture: float


def view_colors(k: int) -> np.ndarray:
    """(k,3) RGB in [0,1], one hue per view in golden-ratio steps over HUES, so neighbours in time differ."""
    u = (np.arange(k) * 0.6180339887) % 1.0
    width = np.array([b - a for a, b in HUES])
    pos = u * width.sum()
    band = np.minimum(np.searchsorted(np.cumsum(width), pos, side="right"), len(HUES) - 1)
    h = np.array([a for a, _ in HUES])[band] + pos - np.concatenate([[0.0], np.cumsum(width)])[band]
    return np.array([colorsys.hsv_to_rgb(x, 0.8, 0.95) for x in h]).reshape(k, 3)


def _set_points(meshcat, path: str, points: np.ndarray, rgb: Sequence[float], size: float) -> None:
    """A point cloud of one colour at `path` (points (n,3) m, squares `size` m wide)."""
    from pydrake.perception import BaseField, Fields, PointCloud

    cloud = PointCloud(len(points), Fields(BaseField.kXYZs | BaseField.kRGBs))
    cloud.mutable_xyzs()[:] = points.T
    cloud.mutable_rgbs()[:] = np.tile(np.round(255 * np.asarray(rgb, dtype=float)).astype(np.uint8)[:, None],
                                      (1, len(points)))
    meshcat.SetObject(path, cloud, size)


def _frame(t: float) -> int:
    """Animation frame of time t (s)."""
    return int(round(t * FPS))


def _cell_diagram(meshcat, config: CellConfig, workpiece: Workpiece, spec: SensorSpec):
    """(diagram, plant, visualizer): the robot cell's plant drawn in `meshcat`, published at FPS."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder

    from vpdrake.cell.diagram import populate_plant

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    plant = builder.AddSystem(MultibodyPlant(0.0))
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    populate_plant(plant, config, workpiece, spec, "robot")
    plant.Finalize()
    builder.Connect(plant.get_geometry_pose_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                                MeshcatVisualizerParams(publish_period=1.0 / FPS))
    return builder.Build(), plant, visualizer


def _draw_coverage_and_frusta(meshcat, spec: SensorSpec, camera_model: str, captures: Sequence[Capture],
                              points: np.ndarray, first_view: np.ndarray, n_views: int, point_size: float) -> None:
    """The samples, one cloud per first view (and the uncovered), and each capture's frustum lines, world frame."""
    from pydrake.geometry import Rgba

    colors = view_colors(n_views)
    _set_points(meshcat, f"{ROOT}/part/uncovered", points[first_view < 0], UNCOVERED_RGB, point_size)
    for i in range(n_views):
        if np.any(first_view == i):
            _set_points(meshcat, f"{ROOT}/part/view_{i}", points[first_view == i], colors[i], point_size)
    offsets = spec.camera_offsets(camera_model)
    for c in captures:
        segs = [frustum_segments(spec, np.asarray(p, dtype=float)) for p in offsets]
        start = np.vstack([s[0] for s in segs]) @ c.X_WS[:3, :3].T + c.X_WS[:3, 3]
        end = np.vstack([s[1] for s in segs]) @ c.X_WS[:3, :3].T + c.X_WS[:3, 3]
        meshcat.SetLineSegments(f"{ROOT}/frustum/{c.view}", start.T.copy(order="F"), end.T.copy(order="F"),
                                2.0, Rgba(*FRUSTUM_RGBA))


def _animate_visibility(recording, captures: Sequence[Capture], first_view: np.ndarray, n_views: int,
                        last_frame: int) -> None:
    """View i's samples appear at its capture segment's start (never, for a view without one), as the heads-up
    line's coverage does (review_hud); frustums show while the sensor stands still."""
    for i in range(n_views):
        if np.any(first_view == i):
            t_cap = next((c.t_capture for c in captures if c.view == i), None)
            f_cap = last_frame + 1 if t_cap is None else _frame(t_cap)
            for f, shown in ((0, False), (f_cap, True)):
                recording.SetProperty(f, f"{ROOT}/part/view_{i}", "visible", shown)
    for c in captures:
        for f, shown in ((0, False), (_frame(c.t_start), True), (_frame(c.t_end), False)):
            recording.SetProperty(f, f"{ROOT}/frustum/{c.view}", "visible", shown)


def record_review(meshcat, config: CellConfig, workpiece: Workpiece, spec: SensorSpec, times: np.ndarray,
                  joints: np.ndarray, captures: Sequence[Capture], sample_points: np.ndarray,
                  sample_normals: np.ndarray, sample_first_view: np.ndarray, n_views: int,
                  point_size: float) -> None:
    """Load the cell into `meshcat` and publish the recorded animation of the robot along (times (m,) s,
    joints (m,6) rad); samples (n,3) m with unit normals, coloured by their first view (-1: none)."""
    diagram, plant, visualizer = _cell_diagram(meshcat, config, workpiece, spec)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    points = np.asarray(sample_points, dtype=float) + _LIFT * np.asarray(sample_normals, dtype=float)
    first_view = np.asarray(sample_first_view)
    _draw_coverage_and_frusta(meshcat, spec, config.camera_model, captures, points, first_view, n_views, point_size)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)

    recording = visualizer.StartRecording()
    for t, q in zip(times, joints):
        context.SetTime(float(t))
        plant.SetPositions(plant_context, q)
        diagram.ForcedPublish(context)
    visualizer.StopRecording()
    _animate_visibility(recording, captures, first_view, n_views, _frame(times[-1]))
    visualizer.PublishRecording()
    _aim_camera(meshcat, config, workpiece)


def _aim_camera(meshcat, config: CellConfig, workpiece: Workpiece) -> None:
    """Frame the part: look at its bounding box's centre from the side, above, from the nearest distance at
    which every corner of the box lies within PART_SHARE of the picture's half-height and half-width."""
    lo, hi = workpiece.mesh_in_world().bounds
    centre = 0.5 * (lo + hi)
    out = centre[:2] - np.asarray(config.robot_base_xyzrpy[:2], dtype=float)  # robot base -> part, horizontal
    out = out / np.linalg.norm(out) if np.linalg.norm(out) > 1e-9 else np.array([1.0, 0.0])
    side = np.array([out[1], -out[0]])
    az, el = np.radians(VIEW_AZIMUTH_DEG), np.radians(VIEW_ELEVATION_DEG)
    back = np.array([*(np.cos(el) * (np.cos(az) * side + np.sin(az) * out)), np.sin(el)])  # centre -> camera
    right = np.cross(-back, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -back)  # Meshcat's camera keeps world z up
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - centre
    # A corner q at depth d - q.back projects to (q.right, q.up) / depth in tangent units; each bound is linear in d.
    tan_v = PART_SHARE * np.tan(np.radians(CAMERA_FOV_DEG / 2))
    need = corners @ back + np.maximum(np.abs(corners @ up) / tan_v, np.abs(corners @ right) / (ASPECT * tan_v))
    meshcat.SetCameraPose(centre + float(need.max()) * back, centre)


def plan_captures(timeline, views_X_WS: np.ndarray) -> list[Capture]:
    """The captures of a movej Timeline (vpdrake.planning.movej): each view's still time, settle to capture end."""
    from vpdrake.planning.movej import CAPTURE, SETTLE

    still: dict[int, list[float]] = {}
    shot: dict[int, float] = {}
    for s in timeline.segments:
        if s.kind in (SETTLE, CAPTURE):
            span = still.setdefault(s.view_index, [s.t0, s.t0 + s.duration])
            span[0], span[1] = min(span[0], s.t0), max(span[1], s.t0 + s.duration)
        if s.kind == CAPTURE:
            shot[s.view_index] = min(shot.get(s.view_index, s.t0), s.t0)
    return [Capture(i, a, b, np.asarray(views_X_WS[i]), shot.get(i, a)) for i, (a, b) in sorted(still.items())]


def review_plan(meshcat, plan, workpiece: Workpiece, spec: SensorSpec, config: CellConfig) -> None:
    """Record the plan's program (its movej timeline) into `meshcat`, the part coloured by plan.first_view."""
    timeline = plan.path.timeline
    times, joints = timeline.sample(1.0 / FPS)
    s = plan.prepared.engine.samples
    views = np.array([v.X_WS for v in plan.views]).reshape(-1, 4, 4)
    # Squares a little wider than the sample spacing close the gaps between neighbours.
    record_review(meshcat, config, workpiece, spec, times, joints, plan_captures(timeline, views), s.points,
                  s.normals, plan.first_view, len(plan.views), point_size=1.5 * s.spacing)


def write_review_html(path: str | Path, plan, workpiece: Workpiece, spec: SensorSpec, config: CellConfig) -> None:
    """Write review.html (self-contained, opens offline) of the plan's program; atomic."""
    from pydrake.geometry import Meshcat, MeshcatParams

    # A private server on a free port: it only builds the page, nobody connects to it, so its
    # "listening at" notice would only mislead; Drake logs it through Python's `drake` logger.
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)
    try:
        meshcat = Meshcat(MeshcatParams(port=0, host="localhost"))
    finally:
        drake_log.setLevel(level)
    review_plan(meshcat, plan, workpiece, spec, config)
    write_text_atomic(path, heads_up_page(meshcat.StaticHtml(), plan, workpiece))


def heads_up_page(page: str, plan, workpiece: Workpiece) -> str:
    """StaticHtml's page titled with the part and the plan, with the heads-up line (view, time, coverage)."""
    timeline = plan.path.timeline
    n, total = len(plan.views), float(timeline.total_s)
    phases = hud_phases(timeline, [v.coverage[COVERAGE_KEY] for v in plan.views])
    title = review_title(workpiece.name, n, total, float(plan.coverage[COVERAGE_KEY]))
    return add_heads_up(page, title, phases, n, total)


def show_plan(plan, workpiece: Workpiece, spec: SensorSpec, config: CellConfig):
    """The plan's recording in a live Meshcat server (returned: it serves as long as it lives)."""
    from pydrake.geometry import StartMeshcat

    meshcat = StartMeshcat()
    review_plan(meshcat, plan, workpiece, spec, config)
    return meshcat
