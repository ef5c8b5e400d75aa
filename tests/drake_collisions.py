"""An independent collision check of a plan's joint path, for tests: Drake's SceneGraph on a plant built here.

Nothing of vpdrake's cell, checker or motion code is used: the arm comes from its URDF (models/NAME),
welded at plan.json's robot base; the table is a box from plan.json's figures; the part is the
folder's own mesh file as a convex hull (Drake's `Convex`, what proximity queries see of a mesh);
the sensor's housing and bracket are boxes on tool0 at the program's TCP, their sizes read from the
folder's sensor file. Distances are Drake's signed distances between every geometry pair the plant
does not filter (bodies joined by a joint or welded together are filtered, as Drake does by default):
the arm and sensor against the table and part, and the arm's non-adjacent links against each other.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import yaml

MODELS = Path(__file__).resolve().parents[1] / "models"
BRACKET_START_M = 0.01   # the sensor mount's bracket starts this far out of the flange face
BRACKET_GAP_M = 0.002    # and stops this short of the housing's back


def rotvec_matrix(rv) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis * angle), Rodrigues' formula."""
    rv = np.asarray(rv, dtype=float)
    theta = float(np.linalg.norm(rv))
    if theta < 1e-15:
        return np.eye(3)
    k = rv / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K


def tcp_of_program(text: str) -> np.ndarray:
    """X_FS (4,4): the program's set_tcp(p[x, y, z, rx, ry, rz]) as a transform."""
    import re

    m = re.search(r"set_tcp\(p\[([^\]]*)\]\)", text)
    v = [float(x) for x in m.group(1).split(",")]
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = rotvec_matrix(v[3:]), v[:3]
    return X


def xyzrpy_transform(xyzrpy) -> np.ndarray:
    """X (4,4) of (x, y, z, roll, pitch, yaw): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    from scipy.spatial.transform import Rotation

    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("ZYX", list(xyzrpy[3:])[::-1]).as_matrix()
    X[:3, 3] = xyzrpy[:3]
    return X


class CellCollisions:
    """A cell in Drake, for signed distances at joint positions q (6,): the arm's URDF at X_WB, a table box, the part
    file's convex hull at X_WP, the sensor file's housing and bracket on the flange at X_FS."""

    def __init__(self, robot: str, X_WB: np.ndarray, table: dict, part_file: Path, X_WP: np.ndarray,
                 sensor_file: Path, X_FS: np.ndarray) -> None:
        from pydrake.geometry import Box, Convex
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
        from pydrake.systems.framework import DiagramBuilder

        arm = yaml.safe_load((MODELS / robot / "robot.yaml").read_text())
        builder = DiagramBuilder()
        plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        Parser(plant).AddModels(str(MODELS / robot / arm["urdf"]))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(arm["links"]["base"]),
                         RigidTransform(np.asarray(X_WB, float)))
        friction = CoulombFriction(0.8, 0.6)
        world = plant.world_body()
        t = table
        plant.RegisterCollisionGeometry(world, RigidTransform([*t["center_xy"], t["top_z"] - t["thickness"] / 2]),
                                        Box(*t["size_xy"], t["thickness"]), "table", friction)
        plant.RegisterCollisionGeometry(world, RigidTransform(np.asarray(X_WP, float)), Convex(str(part_file)),
                                        "part", friction)
        # The sensor: housing box in the sensor frame; the bracket from just out of the flange to the housing's back.
        housing = yaml.safe_load(Path(sensor_file).read_text())["housing"]
        size, centre = np.array(housing["size_m"], float), np.array(housing["center_m"], float)
        self.flange = plant.GetFrameByName(arm["links"]["flange"])
        flange = plant.GetBodyByName(arm["links"]["flange"])
        X_FS = RigidTransform(np.asarray(X_FS, float))
        plant.RegisterCollisionGeometry(flange, X_FS @ RigidTransform(centre), Box(*size), "housing", friction)
        start_F = np.array([0.0, 0.0, BRACKET_START_M])
        end_F = X_FS.multiply(centre - [0.0, 0.0, size[2] / 2])
        axis = end_F - start_F
        length = float(np.linalg.norm(axis))
        w = float(housing["bracket_width_m"])
        plant.RegisterCollisionGeometry(
            flange, RigidTransform(RotationMatrix.MakeFromOneVector(axis / length, 2), (start_F + end_F) / 2),
            Box(w, w, length - BRACKET_GAP_M), "bracket", friction)
        plant.Finalize()
        self.plant = plant
        self.X_FS = X_FS.GetAsMatrix4()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self._sg_context = self.scene_graph.GetMyContextFromRoot(self.context)
        self.lower, self.upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()

    @classmethod
    def of_plan_folder(cls, folder: Path) -> "CellCollisions":
        """The cell of a plan folder: plan.json's robot, base, table and part pose, the folder's part and sensor
        files, the program's set_tcp."""
        folder = Path(folder)
        doc = json.loads((folder / "plan.json").read_text())
        cell, wp = doc["cell"], doc["workpiece"]
        assert wp["units"] == "m"
        return cls(cell["robot"], xyzrpy_transform(cell["robot_base_xyzrpy"]), cell["table"], folder / wp["source"],
                   xyzrpy_transform(wp["pose_xyzrpy"]), folder / cell["sensor_file"],
                   tcp_of_program((folder / "program.script").read_text()))

    def sensor_pose(self, q) -> np.ndarray:
        """X_WS (4,4) at joints q: Drake's FK of the flange times X_FS."""
        self.plant.SetPositions(self._plant_context, np.asarray(q, float))
        X_WF = self.plant.CalcRelativeTransform(self._plant_context, self.plant.world_frame(), self.flange)
        return X_WF.GetAsMatrix4() @ self.X_FS

    def limit_margin(self, q) -> float:
        """Smallest distance (rad) of q to the URDF's joint limits (negative: outside)."""
        q = np.asarray(q, float)
        return float(min((q - self.lower).min(), (self.upper - q).min()))

    def pairs(self, q, max_distance: float = 10.0) -> dict[tuple[str, str], float]:
        """Smallest signed distance (m) per unfiltered (geometry name, geometry name) pair at q."""
        self.plant.SetPositions(self._plant_context, np.asarray(q, float))
        qo = self.scene_graph.get_query_output_port().Eval(self._sg_context)
        inspector = qo.inspector()
        out: dict[tuple[str, str], float] = {}
        for p in qo.ComputeSignedDistancePairwiseClosestPoints(max_distance):
            key = tuple(sorted(inspector.GetName(g).split("::")[-1] for g in (p.id_A, p.id_B)))
            out[key] = min(out.get(key, math.inf), p.distance)
        return out

    def clearances(self, q, max_distance: float = 1.0) -> tuple[float, float]:
        """(smallest signed distance over every unfiltered pair, over the pairs with the table or the part) in m at
        q; inf where nothing lies within max_distance; negative: penetration."""
        self.plant.SetPositions(self._plant_context, np.asarray(q, float))
        qo = self.scene_graph.get_query_output_port().Eval(self._sg_context)
        inspector = qo.inspector()
        every = env = math.inf
        for p in qo.ComputeSignedDistancePairwiseClosestPoints(max_distance):
            every = min(every, p.distance)
            if {inspector.GetName(g).split("::")[-1] for g in (p.id_A, p.id_B)} & {"table", "part"}:
                env = min(env, p.distance)
        return every, env

    def collides(self, q) -> bool:
        """Drake's own yes/no: any unfiltered pair in contact or penetrating at q."""
        self.plant.SetPositions(self._plant_context, np.asarray(q, float))
        return self.scene_graph.get_query_output_port().Eval(self._sg_context).HasCollisions()

    def path_clearances(self, targets, step: float = 0.01) -> tuple[float, float, int]:
        """(smallest clearance, smallest clearance to the table and part, samples) along straight joint moves
        through the targets, every `step` rad of the leading joint (movej's path is the straight line in joint
        space whatever its timing)."""
        every = env = math.inf
        n_samples = 0
        qs = [np.asarray(q, float) for q in targets]
        for a, b in zip(qs[:-1], qs[1:]):
            n = max(1, int(math.ceil(np.max(np.abs(b - a)) / step)))
            for s in np.linspace(0.0, 1.0, n + 1):
                c, e = self.clearances(a + s * (b - a))
                every, env = min(every, c), min(env, e)
                n_samples += 1
        return every, env, n_samples
