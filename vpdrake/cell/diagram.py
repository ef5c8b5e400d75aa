"""Builds the inspection cell as a Drake Diagram: the arm, table, workpiece, N35 sensor with RgbdSensors.

Two variants share one plant description (`populate_plant`):
- mode "robot": the sensor housing is welded to the arm's flange; input port `joint_positions` (6).
- mode "sensor": the sensor alone, as a free body; input port `sensor_pose` (7: qw qx qy qz x y z).
Either way the plant is posed kinematically (MultibodyPositionToGeometryPose), so rendering needs no
simulation. Output ports `depth_image_{i}` (metres, with seeded noise when enabled) and
`color_image_{i}` for each camera i (two for the stereo N35, one for the single-viewpoint model).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    Box,
    ClippingRange,
    Cylinder,
    CollisionFilterDeclaration,
    ColorRenderCamera,
    Convex,
    DepthRange,
    DepthRenderCamera,
    GeometrySet,
    MakeRenderEngineVtk,
    Mesh,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, ModelInstanceIndex, RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from vpdrake.cell.config import CellConfig
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.cell.sensor import SensorSpec
from vpdrake.cell.sensor_mount import bracket_box
from vpdrake.cell.depth_noise import DepthNoise

RENDERER = "vtk"
WORKPIECE_RGBA = (0.72, 0.74, 0.78, 1.0)
TABLE_RGBA = (0.45, 0.35, 0.25, 1.0)
SENSOR_RGBA = (0.15, 0.15, 0.18, 1.0)
TURNTABLE_RGBA = (0.3, 0.32, 0.36, 1.0)
TURNTABLE_JOINT = "turntable_angle"


def xyzrpy_to_transform(pose: tuple[float, ...] | np.ndarray) -> RigidTransform:
    """(x, y, z, roll, pitch, yaw) in m/rad -> RigidTransform (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    p = np.asarray(pose, dtype=float)
    return RigidTransform(RollPitchYaw(p[3:6]), p[:3])


def sensor_pose_positions(X_WS: np.ndarray) -> np.ndarray:
    """The sensor-alone cell's positions (its `sensor_pose` input) for X_WS: qw qx qy qz x y z."""
    X = RigidTransform(np.asarray(X_WS, dtype=float))
    return np.concatenate([X.rotation().ToQuaternion().wxyz(), X.translation()])


@dataclass
class CellHandles:
    """What `populate_plant` added: model instances, bodies and the frames users need."""

    robot: ModelInstanceIndex | None
    sensor_body_name: str
    X_WB: RigidTransform            # robot base in the world
    X_FS: RigidTransform            # sensor frame in the flange frame tool0
    workpiece_geometry: list = field(default_factory=list)
    table_geometry: list = field(default_factory=list)
    turntable_geometry: list = field(default_factory=list)   # the disc's visual and collision geometry
    turntable_joint: object = None   # the table's joint after the arm's (RevoluteJoint) where populate_plant made one


def populate_plant(plant: MultibodyPlant, config: CellConfig, workpiece: Workpiece,
                   spec: SensorSpec, mode: str = "robot", workpiece_visual: bool = True,
                   bracket: bool | None = None, turntable_joint: bool = False) -> CellHandles:
    """Add table, workpiece, sensor housing and (mode "robot") the cell's arm to an unfinalized plant.

    workpiece_visual=False leaves out the part's visual mesh (a plant that never renders or draws it);
    `bracket`: the sensor's mounting bracket too (default: on the robot only). A cell with a turntable gets
    its disc; `turntable_joint`: the disc and the part on a revolute joint about the table's axis (one more
    position after the arm's, 0 = the part at its pose), else both welded where they are."""
    world = plant.world_body()
    friction = CoulombFriction(0.8, 0.6)
    t = config.table
    X_WTable = RigidTransform([t.center_xy[0], t.center_xy[1], t.top_z - t.thickness / 2])
    table_box = Box(t.size_xy[0], t.size_xy[1], t.thickness)
    table_geom = [plant.RegisterVisualGeometry(world, X_WTable, table_box, "table_visual", np.array(TABLE_RGBA)),
                  plant.RegisterCollisionGeometry(world, X_WTable, table_box, "table_collision", friction)]

    carrier, X_CW, tt_geom, joint = _add_turntable(plant, config, turntable_joint)
    X_CP = RigidTransform(workpiece.X_WP()) if joint is None else X_CW @ RigidTransform(workpiece.X_WP())
    # Proximity queries see a mesh as its convex hull (conservative for robot/sensor clearance): give them the hull.
    hull = Convex(str(workpiece.hull_path()))
    wp_geom = [plant.RegisterVisualGeometry(carrier, X_CP, Mesh(str(workpiece.obj_path())), "workpiece_visual",
                                            np.array(WORKPIECE_RGBA)) if workpiece_visual else None,
               plant.RegisterCollisionGeometry(carrier, X_CP, hull, "workpiece_collision", friction)]

    X_WB = xyzrpy_to_transform(config.robot_base_xyzrpy)
    X_FS = RigidTransform(spec.X_FS)
    sensor_instance = plant.AddModelInstance("n35")
    sensor_body = plant.AddRigidBody("n35_sensor", sensor_instance,
                                     SpatialInertia(0.5, np.zeros(3), UnitInertia.SolidBox(*spec.housing_size)))
    _add_housing_geometry(plant, sensor_body, spec, with_bracket=(mode == "robot") if bracket is None else bracket)

    robot = None
    if mode == "robot":
        arm = config.robot_model()
        robot = Parser(plant).AddModels(str(arm.urdf_path))[0]
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(arm.base_link, robot), X_WB)
        plant.WeldFrames(plant.GetFrameByName(arm.flange_link, robot), sensor_body.body_frame(), X_FS)
    elif mode != "sensor":
        raise ValueError(f"mode must be 'robot' or 'sensor', not {mode!r}")
    return CellHandles(robot=robot, sensor_body_name="n35_sensor", X_WB=X_WB, X_FS=X_FS,
                       workpiece_geometry=wp_geom, table_geometry=table_geom, turntable_geometry=tt_geom,
                       turntable_joint=joint)


def _add_turntable(plant: MultibodyPlant, config: CellConfig, joint: bool):
    """(the body the part rides on, X_CW of that body's frame, the disc's geometry ids, the joint or None).

    Without a turntable: the world. A disc is the same shape at every angle, so welded to the world it is the
    table at any angle; only the part it carries turns (a joint when the angle must move within one plant)."""
    tt = getattr(config, "turntable", None)
    world = plant.world_body()
    if tt is None:
        return world, RigidTransform(), [], None
    top = tt.top_z(config.table.top_z)
    X_WAxis = RigidTransform([tt.axis_xy[0], tt.axis_xy[1], top])
    carrier, X_CW, rev = world, RigidTransform(), None
    if joint:
        instance = plant.AddModelInstance("turntable")
        carrier = plant.AddRigidBody("turntable", instance, SpatialInertia.SolidCylinderWithMass(
            20.0, tt.radius, tt.height, [0.0, 0.0, 1.0]))
        frame = plant.AddFrame(FixedOffsetFrame("turntable_axis", world.body_frame(), X_WAxis))
        rev = plant.AddJoint(RevoluteJoint(TURNTABLE_JOINT, frame, carrier.body_frame(), [0.0, 0.0, 1.0]))
        X_CW = X_WAxis.inverse()
    disc = Cylinder(tt.radius, tt.height)
    X_CDisc = X_CW @ RigidTransform([tt.axis_xy[0], tt.axis_xy[1], top - tt.height / 2])
    geom = [plant.RegisterVisualGeometry(carrier, X_CDisc, disc, "turntable_visual", np.array(TURNTABLE_RGBA)),
            plant.RegisterCollisionGeometry(carrier, X_CDisc, disc, "turntable_collision", CoulombFriction(0.8, 0.6))]
    return carrier, X_CW, geom, rev



def _add_housing_geometry(plant: MultibodyPlant, body, spec: SensorSpec, with_bracket: bool) -> None:
    """The N35 housing box and (on the robot) the bracket from the flange to the housing's back."""
    housing = Box(*spec.housing_size)
    X_SH = RigidTransform(np.asarray(spec.housing_center))
    plant.RegisterVisualGeometry(body, X_SH, housing, "n35_housing_visual", np.array(SENSOR_RGBA))
    plant.RegisterCollisionGeometry(body, X_SH, housing, "n35_housing_collision", CoulombFriction(0.8, 0.6))
    if not with_bracket:
        return
    # One bracket for the drawing and the payload (vpdrake.cell.sensor_mount).
    box = bracket_box(spec)
    if box is None:
        return
    centre_S, axis_S, size = box
    X_SBracket = RigidTransform(RotationMatrix.MakeFromOneVector(axis_S, 2), centre_S)
    bracket = Box(*size)
    plant.RegisterVisualGeometry(body, X_SBracket, bracket, "n35_bracket_visual", np.array((0.6, 0.6, 0.62, 1.0)))
    plant.RegisterCollisionGeometry(body, X_SBracket, bracket, "n35_bracket_collision", CoulombFriction(0.8, 0.6))


def make_depth_camera(spec: SensorSpec, depth_range: tuple[float, float] | None = None) -> DepthRenderCamera:
    """A Drake depth camera with the sensor's intrinsics; `depth_range` defaults to the sensor's range."""
    # The description uses the OpenCV convention (pixel centres at integers); Drake puts them at +0.5.
    info = CameraInfo(spec.width, spec.height, spec.fx, spec.fy, spec.cx + 0.5, spec.cy + 0.5)
    core = RenderCameraCore(RENDERER, info, ClippingRange(spec.clipping_near, spec.clipping_far), RigidTransform())
    lo, hi = depth_range if depth_range is not None else (spec.depth_min, spec.depth_max)
    return DepthRenderCamera(core, DepthRange(lo, hi))


class Cell:
    """The built cell: a Diagram plus the handles to pose it and read its images.

    Use `new_context()`, then `set_joints` (mode "robot") or `set_sensor_pose` (mode "sensor"),
    then `depth_images` / `color_images`.
    """

    def __init__(self, config: CellConfig, workpiece: Workpiece, spec: SensorSpec, *, mode: str = "robot",
                 camera_model: str | None = None, noise: bool | None = None,
                 depth_range: tuple[float, float] | None = None, meshcat=None) -> None:
        self.config = config
        self.workpiece = workpiece
        self.spec = spec
        self.mode = mode
        self.camera_model = camera_model or config.camera_model
        self.noise = config.noise if noise is None else noise

        builder = DiagramBuilder()
        self.scene_graph = builder.AddSystem(SceneGraph())
        self.scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
        self.plant = MultibodyPlant(0.0)
        self.plant.RegisterAsSourceForSceneGraph(self.scene_graph)
        self.handles = populate_plant(self.plant, config, workpiece, spec, mode)
        self.plant.Finalize()
        self._plant_context = self.plant.CreateDefaultContext()
        self.sensor_frame = self.plant.GetBodyByName(self.handles.sensor_body_name).body_frame()
        if mode == "robot":
            self._exclude_flange_contacts()

        to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(self.plant))
        builder.Connect(to_pose.get_output_port(), self.scene_graph.get_source_pose_port(self.plant.get_source_id()))
        builder.ExportInput(to_pose.get_input_port(), "joint_positions" if mode == "robot" else "sensor_pose")

        sensor_frame_id = self.plant.GetBodyFrameIdOrThrow(self.plant.GetBodyByName(self.handles.sensor_body_name).index())
        depth_camera = make_depth_camera(spec, depth_range)
        color_camera = ColorRenderCamera(depth_camera.core(), False)
        self.camera_offsets = spec.camera_offsets(self.camera_model)
        self.rgbd_sensors: list[RgbdSensor] = []
        self.noise_systems: list[DepthNoise] = []
        for i, p_SC in enumerate(self.camera_offsets):
            rgbd = builder.AddSystem(RgbdSensor(sensor_frame_id, RigidTransform(p_SC), color_camera, depth_camera))
            rgbd.set_name(f"camera_{i}")
            builder.Connect(self.scene_graph.get_query_output_port(), rgbd.query_object_input_port())
            noise_sys = builder.AddSystem(DepthNoise(spec, enabled=self.noise, stream=i))
            noise_sys.set_name(f"depth_noise_{i}")
            builder.Connect(rgbd.depth_image_32F_output_port(), noise_sys.get_input_port(0))
            builder.ExportOutput(noise_sys.get_output_port(0), f"depth_image_{i}")
            builder.ExportOutput(rgbd.color_image_output_port(), f"color_image_{i}")
            builder.ExportOutput(rgbd.body_pose_in_world_output_port(), f"camera_pose_{i}")
            self.rgbd_sensors.append(rgbd)
            self.noise_systems.append(noise_sys)

        self.meshcat = meshcat
        if meshcat is not None:
            from pydrake.geometry import MeshcatVisualizer

            MeshcatVisualizer.AddToBuilder(builder, self.scene_graph, meshcat)
        self.diagram: Diagram = builder.Build()
        self.diagram.set_name(f"vpdrake_cell_{mode}")

    def _exclude_flange_contacts(self) -> None:
        """The bracket is bolted to the flange: never report sensor vs wrist_3 / tool0 contacts."""
        sensor = self.plant.GetBodyByName(self.handles.sensor_body_name)
        wrist3 = self.plant.GetBodyByName(self.config.robot_model().wrist_link, self.handles.robot)
        ids = [*self.plant.GetCollisionGeometriesForBody(sensor), *self.plant.GetCollisionGeometriesForBody(wrist3)]
        self.scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(ids)))

    @property
    def num_cameras(self) -> int:
        """Cameras rendered per measurement (2 stereo, 1 single)."""
        return len(self.rgbd_sensors)

    def new_context(self) -> Context:
        """A fresh diagram context posed at the home configuration (robot) or above the part (sensor)."""
        context = self.diagram.CreateDefaultContext()
        if self.mode == "robot":
            self.set_joints(context, self.config.robot_model().home)
        else:
            self.set_sensor_pose(context, np.eye(4))
        self.set_noise_seed(context, self.config.noise_seed)
        return context

    def set_noise_seed(self, context: Context, seed: int) -> None:
        """Choose the depth-noise realisation of every camera."""
        for i, sys in enumerate(self.noise_systems):
            sys.set_seed(sys.GetMyMutableContextFromRoot(context), seed)

    def set_joints(self, context: Context, q: np.ndarray) -> None:
        """Pose the robot (mode "robot") at joint positions q (6, rad)."""
        q = np.asarray(q, dtype=float)
        self.diagram.get_input_port(0).FixValue(context, q)
        self.plant.SetPositions(self._plant_context, q)

    def set_sensor_pose(self, context: Context, X_WS: np.ndarray) -> None:
        """Place the sensor alone (mode "sensor") at X_WS (4x4, sensor optical frame in the world)."""
        q = sensor_pose_positions(X_WS)
        self.diagram.get_input_port(0).FixValue(context, q)
        self.plant.SetPositions(self._plant_context, q)

    def X_WS(self) -> np.ndarray:
        """Sensor optical frame in the world (4x4) at the last pose set."""
        return self.sensor_frame.CalcPoseInWorld(self._plant_context).GetAsMatrix4()

    def X_WC(self, i: int) -> np.ndarray:
        """Camera i's frame in the world (4x4)."""
        X = self.X_WS().copy()
        X[:3, 3] += X[:3, :3] @ self.camera_offsets[i]
        return X

    def depth_images(self, context: Context) -> list[np.ndarray]:
        """Depth (m) per camera, (h, w) float32; 0 = closer than the range, inf = beyond it."""
        return [self.diagram.GetOutputPort(f"depth_image_{i}").Eval(context).data[:, :, 0].copy()
                for i in range(self.num_cameras)]

    def color_images(self, context: Context) -> list[np.ndarray]:
        """RGB colour image per camera, (h, w, 3) uint8."""
        return [self.diagram.GetOutputPort(f"color_image_{i}").Eval(context).data[:, :, :3].copy()
                for i in range(self.num_cameras)]

    def publish(self, context: Context) -> None:
        """Send the current pose to Meshcat, when the cell was built with one."""
        if self.meshcat is not None:
            self.diagram.ForcedPublish(context)
