"""Is the cell possible at all? The part on or above the table, clear of the robot at home, within reach.

Run before any planning work, so an impossible set-up is refused in one line instead of being planned
as "collision free" (the reachability checker cannot see a part inside the robot's base: the base and
the part are both welded to the world, and Drake filters collisions between welded bodies).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.robot.model import RobotModel
from vpdrake.util.errors import VpdrakeError

# How far below the table top the part's lowest point may lie: the same 1 mm the area basis uses to
# call a face "resting on the table", so a part exported with rounding at its bottom still passes.
TABLE_TOLERANCE_M = 0.001


def lowest_point_z(workpiece: Workpiece) -> float:
    """World z (m) of the part's lowest vertex at its pose."""
    return float(workpiece.mesh_in_world().vertices[:, 2].min())


def drop_on_table(workpiece: Workpiece, table_top_z: float) -> Workpiece:
    """The same part with its pose's z changed so that its lowest point rests on the table top."""
    pose = list(workpiece.pose_xyzrpy)
    pose[2] += table_top_z - lowest_point_z(workpiece)
    return replace(workpiece, pose_xyzrpy=tuple(pose))


def check_on_table(config: CellConfig, workpiece: Workpiece, tolerance: float = TABLE_TOLERANCE_M) -> None:
    """Refuse a part reaching more than `tolerance` (m) below the table top plane."""
    top = config.table.top_z
    low = lowest_point_z(workpiece)
    if low < top - tolerance:
        z_fix = workpiece.pose_xyzrpy[2] + (top - low)
        raise VpdrakeError(
            f"the part reaches {1000 * (top - low):.1f} mm below the table top (lowest point z {low:.4f} m, "
            f"table top {top:.4f} m, tolerance {1000 * tolerance:.0f} mm); --pose places the mesh origin: "
            f"raise its Z to {z_fix:.4f} or pass --on-table")


def max_measurable_distance(spec: SensorSpec, robot: RobotModel) -> float:
    """Upper bound (m) on the distance from the shoulder point to any point a view can measure.

    Triangle inequality over the arm's links (shoulder to flange), the sensor's offset from the
    flange and the farthest corner of the camera frustum at the far end of the depth range.
    """
    arm = robot.flange_reach_m
    sensor = float(np.linalg.norm(spec.X_FS[:3, 3])) + spec.baseline / 2
    corner = math.hypot(max(spec.cx, spec.width - 1 - spec.cx) / spec.fx,
                        max(spec.cy, spec.height - 1 - spec.cy) / spec.fy)
    return arm + sensor + spec.depth_max * math.sqrt(1.0 + corner**2)


def check_within_reach(config: CellConfig, workpiece: Workpiece, spec: SensorSpec) -> None:
    """Refuse a part whose every point lies beyond what any sensor pose the arm reaches can measure."""
    from vpdrake.mesh.workpieces import pose_to_matrix

    X_WB = pose_to_matrix(config.robot_base_xyzrpy)
    robot = config.robot_model()
    p_W_shoulder = X_WB[:3, :3] @ np.asarray(robot.shoulder_B) + X_WB[:3, 3]
    dist = float(np.linalg.norm(workpiece.mesh_in_world().vertices - p_W_shoulder, axis=1).min())
    limit = max_measurable_distance(spec, robot)
    if dist > limit:
        raise VpdrakeError(
            f"the part's nearest point is {dist:.2f} m from the robot's shoulder, beyond the {limit:.2f} m any "
            "reachable view can measure; move the part closer to the robot (--pose X Y) or check --units")


def robot_contacts(config: CellConfig, workpiece: Workpiece, spec: SensorSpec,
                   q: np.ndarray | None = None) -> list[tuple[str, str, float]]:
    """(body, geometry, signed distance m) for each robot or sensor geometry within the cell's margin of the part at q
    (None: the arm's home).

    The part is seen as its convex hull (as Drake's proximity queries see a mesh): conservative.
    """
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from vpdrake.cell.diagram import populate_plant

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    handles = populate_plant(plant, config, workpiece, spec, mode="robot", workpiece_visual=False)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    q = config.robot_model().home if q is None else np.asarray(q, dtype=float)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    sg_context = scene_graph.GetMyMutableContextFromRoot(context)
    part = handles.workpiece_geometry[1]
    moving = [g for inst in (handles.robot, plant.GetModelInstanceByName("n35"))
              for b in plant.GetBodyIndices(inst) for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
    # The plant filters the part (on the world body) against the base (welded to it): allow that pair here.
    scene_graph.collision_filter_manager(sg_context).Apply(
        CollisionFilterDeclaration().AllowBetween(GeometrySet(part), GeometrySet(moving)))
    query = scene_graph.get_query_output_port().Eval(sg_context)
    inspector = query.inspector()
    out = []
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(config.collision_margin_m):
        if part not in (pair.id_A, pair.id_B):
            continue
        other = pair.id_B if pair.id_A == part else pair.id_A
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(other)).name()
        out.append((body, inspector.GetName(other).split("::")[-1], float(pair.distance)))
    return sorted(out, key=lambda c: c[2])


def check_clear_of_robot(config: CellConfig, workpiece: Workpiece, spec: SensorSpec) -> None:
    """Refuse a part that intersects (or comes within the collision margin of) the robot or sensor at home."""
    contacts = robot_contacts(config, workpiece, spec)
    if not contacts:
        return
    body, geometry, d = contacts[0]
    what = "the sensor" if body == "n35_sensor" else f"the robot's {body} ({geometry})"
    how = (f"intersects {what} by {-1000 * d:.1f} mm" if d < 0 else
           f"comes within {1000 * d:.1f} mm of {what} (collision margin {1000 * config.collision_margin_m:.0f} mm)")
    bx, by = config.robot_base_xyzrpy[:2]
    raise VpdrakeError(f"the part {how} with the robot at home; move it away from the robot "
                       f"(base at x {bx:.2f}, y {by:.2f}) with --pose X Y Z")


# How deep (m) the sensor's housing may reach into a link of the arm before it counts as inside
# the arm: rounding only.
MOUNT_TOLERANCE_M = 1e-6
# Angles of the last joint at which the sensor is checked against the link before the wrist.
MOUNT_SWEEP_ANGLES = 36


def mount_intrusions(config: CellConfig, workpiece: Workpiece, spec: SensorSpec) -> list[tuple[str, float, bool]]:
    """(arm link, signed distance m, at every angle) for each link the mounted sensor's housing lies inside.

    The sensor is bolted to the wrist link (the flange's), so its distance to that link is the same in every
    configuration; Drake's own cell filters that pair, so no planning query sees it. The link before the wrist
    turns about the last joint's axis under it: the sensor is inside that one when it is inside at every angle of
    the last joint within its limits (one turn). Convex hulls of the links' meshes, as Drake's proximity sees them.
    The bracket is not asked: it is vpdrake's box from the flange to the housing, and a steeply tilted one dips its
    corners behind the flange face where a real bracket would be shaped round the wrist.
    """
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from vpdrake.cell.diagram import populate_plant

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    handles = populate_plant(plant, config, workpiece, spec, mode="robot", workpiece_visual=False)
    plant.Finalize()
    context = builder.Build().CreateDefaultContext()
    robot = config.robot_model()
    wrist = plant.GetBodyByName(robot.wrist_link, handles.robot)
    before = plant.GetJointByName(robot.joint_names[-1], handles.robot).parent_body()
    inspector = scene_graph.model_inspector()
    sensor = [g for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(handles.sensor_body_name))
              if "housing" in inspector.GetName(g)]
    lo, hi = robot.q_lower[-1], min(robot.q_upper[-1], robot.q_lower[-1] + 2 * math.pi)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    sg_context = scene_graph.GetMyMutableContextFromRoot(context)
    out = []
    for body, angles in ((wrist, [robot.home[-1]]), (before, np.linspace(lo, hi, MOUNT_SWEEP_ANGLES))):
        worst: dict[tuple[int, int], float] = {}
        for angle in angles:
            q = robot.home
            q[-1] = angle
            plant.SetPositions(plant_context, handles.robot, q)
            query = scene_graph.get_query_output_port().Eval(sg_context)
            for i, a in enumerate(sensor):
                for j, b in enumerate(plant.GetCollisionGeometriesForBody(body)):
                    d = query.ComputeSignedDistancePairClosestPoints(a, b).distance   # filters do not apply here
                    worst[i, j] = max(worst.get((i, j), -math.inf), d)   # the sensor's way out, if it has one
        d = min(worst.values(), default=math.inf)
        if d < -MOUNT_TOLERANCE_M:
            out.append((body.name(), d, len(angles) > 1))
    return sorted(out, key=lambda c: c[1])


def check_mount_outside_arm(config: CellConfig, workpiece: Workpiece, spec: SensorSpec) -> None:
    """Refuse a sensor mount that puts the sensor's housing or bracket inside the arm (mount_intrusions)."""
    found = mount_intrusions(config, workpiece, spec)
    if not found:
        return
    link, d, swept = found[0]
    where = "the cell file's sensor_mount" if config.sensor_mount is not None else f"the mount of {spec.source}"
    at = f" at every angle of {config.robot_model().joint_names[-1]}" if swept else ""
    p = ", ".join(f"{1000 * v:.0f}" for v in spec.X_FS[:3, 3])
    raise VpdrakeError(f"{where} puts the sensor inside the arm: its housing is {-1000 * d:.1f} mm deep in the robot's "
                       f"{link}{at} (sensor origin at ({p}) mm in tool0, z out of the flange); move it out of the arm "
                       "(position_m, z_axis)")


def check_on_table_top(config: CellConfig, workpiece: Workpiece) -> None:
    """Refuse a part whose footprint overhangs the table's edge (nothing would hold it there)."""
    (cx, cy), (sx, sy) = config.table.center_xy, config.table.size_xy
    lo, hi = workpiece.mesh_in_world().bounds[:, :2]
    over = max(cx - sx / 2 - lo[0], hi[0] - (cx + sx / 2), cy - sy / 2 - lo[1], hi[1] - (cy + sy / 2))
    if over > TABLE_TOLERANCE_M:
        raise VpdrakeError(f"the part overhangs the table's edge by {1000 * over:.0f} mm (footprint x {lo[0]:.3f} to "
                           f"{hi[0]:.3f}, y {lo[1]:.3f} to {hi[1]:.3f} m; table x {cx - sx / 2:.3f} to "
                           f"{cx + sx / 2:.3f}, y {cy - sy / 2:.3f} to {cy + sy / 2:.3f}); move it onto the table (--pose)")


def check_cell(config: CellConfig, workpiece: Workpiece, spec: SensorSpec) -> None:
    """All sanity checks, cheapest first; raises VpdrakeError naming the first problem and its fix."""
    check_on_table(config, workpiece)
    check_on_table_top(config, workpiece)
    check_within_reach(config, workpiece, spec)
    check_mount_outside_arm(config, workpiece, spec)
    check_clear_of_robot(config, workpiece, spec)
