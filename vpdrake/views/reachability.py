"""Can the cell's arm put the sensor at a pose? Closed-form IK branches, joint limits, then Drake collision checks."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.cell.sensor import SensorSpec

REASONS = ("ok", "out_of_reach", "joint_limits", "collision")


@dataclass(frozen=True)
class Reach:
    """Outcome for one sensor pose: the chosen configuration (or None) and why it failed."""

    reason: str                 # one of REASONS
    q: np.ndarray | None        # (dof,) collision-free branch closest to q_ref, or None
    branches: np.ndarray        # (k, dof) all collision-free branches within the joint limits

    @property
    def reachable(self) -> bool:
        return self.reason == "ok"


def flange_target(X_WS: np.ndarray, X_WB: np.ndarray, X_FS: np.ndarray) -> np.ndarray:
    """Flange pose(s) in the robot base frame (X_BF, (4,4) or (n,4,4)) that put the sensor frame at X_WS."""
    return np.linalg.inv(X_WB) @ X_WS @ np.linalg.inv(X_FS)


class ReachabilityChecker:
    """IK + collision checking in a Drake RobotDiagram of the same cell (robot + sensor vs cell and itself)."""

    def __init__(self, config: CellConfig, workpiece: Workpiece, spec: SensorSpec) -> None:
        from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

        from vpdrake.cell.diagram import populate_plant

        builder = RobotDiagramBuilder(time_step=0.0)
        handles = populate_plant(builder.plant(), config, workpiece, spec, mode="robot", workpiece_visual=False)
        builder.plant().Finalize()
        self.robot_diagram = builder.Build()
        plant = self.robot_diagram.plant()
        sensor_instance = plant.GetModelInstanceByName("n35")
        margin = config.collision_margin_m
        self.checker = SceneGraphCollisionChecker(
            model=self.robot_diagram, robot_model_instances=[handles.robot, sensor_instance],
            edge_step_size=0.02, env_collision_padding=margin, self_collision_padding=margin)
        # The bracket is bolted to the flange: sensor vs wrist_3 is no collision.
        self.robot = config.robot_model()
        self.checker.SetCollisionFilteredBetween(plant.GetBodyByName("n35_sensor"),
                                                 plant.GetBodyByName(self.robot.wrist_link, handles.robot), True)
        self.X_WB = handles.X_WB.GetAsMatrix4()
        self.X_FS = handles.X_FS.GetAsMatrix4()
        self.margin = margin
        self._setup = (config, workpiece, spec)
        self._sensor_alone = None

    def sensor_collides(self, X_WS: np.ndarray) -> bool:
        """The sensor (housing and bracket) at X_WS comes within the margin of the part or table, whatever the arm does.

        Where it does, every IK branch of the pose collides: one query instead of one check per branch.
        """
        if self._sensor_alone is None:
            from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
            from pydrake.systems.framework import DiagramBuilder

            from vpdrake.cell.diagram import populate_plant

            builder = DiagramBuilder()
            plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
            populate_plant(plant, *self._setup, mode="sensor", workpiece_visual=False, bracket=True)
            plant.Finalize()
            diagram = builder.Build()
            context = diagram.CreateDefaultContext()
            # The plant filters world-vs-world pairs: every pair left is the sensor against the cell.
            self._sensor_alone = (plant, scene_graph, context, plant.GetMyMutableContextFromRoot(context),
                                  scene_graph.GetMyContextFromRoot(context))
        from vpdrake.cell.diagram import sensor_pose_positions

        plant, scene_graph, _, plant_context, sg_context = self._sensor_alone
        plant.SetPositions(plant_context, sensor_pose_positions(np.asarray(X_WS, dtype=float)))
        query = scene_graph.get_query_output_port().Eval(sg_context)
        return any(p.distance < self.margin for p in query.ComputeSignedDistancePairwiseClosestPoints(self.margin))

    def is_free(self, q: np.ndarray) -> bool:
        """Configuration q (dof,) is collision free with the cell's margin."""
        return bool(self.checker.CheckConfigCollisionFree(np.asarray(q, dtype=float)))

    def are_free(self, qs: list[np.ndarray]) -> list[bool]:
        """`is_free` of each configuration, checked in parallel (Drake's own threads)."""
        if not len(qs):
            return []
        return [bool(v) for v in self.checker.CheckConfigsCollisionFree([np.asarray(q, dtype=float) for q in qs])]

    def clearance(self, q: np.ndarray, influence: float = 1.0) -> float:
        """Smallest signed distance (m) between the robot (with sensor) and anything it may hit, at q;
        inf where nothing lies within `influence` (m) of it (a smaller influence is faster)."""
        c = self.checker.CalcRobotClearance(np.asarray(q, dtype=float), influence)
        d = c.distances()
        # Drake reports distances less the padding; add the (uniform) margin back for true distances.
        return float(d.min()) + self.margin if len(d) else float("inf")

    def environment_clearance(self, q: np.ndarray, influence: float = 1.0) -> float:
        """Smallest distance (m) between the robot (with sensor) and the cell (part, table), at q; inf beyond
        `influence`. Self-distances are left out: the mount fixes some of them whatever the pose."""
        from pydrake.planning import RobotCollisionType

        c = self.checker.CalcRobotClearance(np.asarray(q, dtype=float), influence)
        d = np.asarray(c.distances())
        env = np.array([t in (RobotCollisionType.kEnvironmentCollision, RobotCollisionType.kEnvironmentAndSelfCollision)
                        for t in c.collision_types()], dtype=bool)
        return float(d[env].min()) + self.margin if env.any() else float("inf")

    def edge_free(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        """The straight joint-space segment q0 -> q1 is collision free (checked every edge_step_size rad).

        The edge's configurations are split over Drake's threads: the same ones as the serial check, so
        the same answer (the ordering's motion planning was ~1.5 s of the default plan on one core)."""
        return bool(self.checker.CheckEdgeCollisionFreeParallel(np.asarray(q0, float), np.asarray(q1, float)))

    def check(self, X_WS: np.ndarray, q_ref: np.ndarray | None = None) -> Reach:
        """All IK branches for sensor pose X_WS, filtered by joint limits and collisions."""
        return self.check_many([X_WS], q_ref)[0]

    def free_branches(self, poses: Sequence[np.ndarray], branches: Sequence[np.ndarray],
                      first_only: bool = False) -> list[np.ndarray]:
        """Per pose, flags (one per IK branch) of the branches checked collision-free; `first_only`: a pose
        stops at its first free branch (the later ones stay False, unchecked).

        The checks are batched a branch level at a time over every pose still open (are_free, Drake's
        threads). A first branch in collision because the sensor itself hits the cell leaves no branch free:
        one query instead of the pose's other checks (a quarter of the rolls on the default part).
        """
        flags = [np.zeros(len(b), dtype=bool) for b in branches]
        todo = [j for j, b in enumerate(branches) if len(b)]
        level = 0
        while todo:
            nxt = []
            for j, ok in zip(todo, self.are_free([branches[j][level] for j in todo])):
                flags[j][level] = ok
                last = level + 1 >= len(branches[j])
                if last or (ok and first_only) or (level == 0 and not ok and self.sensor_collides(poses[j])):
                    continue
                nxt.append(j)
            todo, level = nxt, level + 1
        return flags

    def check_many(self, poses: Sequence[np.ndarray], q_ref: np.ndarray | None = None) -> list[Reach]:
        """`check` for each pose; the IK of all poses is one batched solve (ik_solutions)."""
        q_ref = self.robot.home if q_ref is None else q_ref
        if len(poses) == 0:
            return []
        X_BF = flange_target(np.asarray(poses, dtype=float).reshape(-1, 4, 4), self.X_WB, self.X_FS)
        solutions = self.robot.ik_solutions(X_BF, q_ref=q_ref)
        unsolved = [i for i, b in enumerate(solutions) if len(b) == 0]
        status = dict(zip(unsolved, self.robot.ik_status_batch(X_BF[unsolved]))) if unsolved else {}
        free = self.free_branches(poses, solutions)
        out = []
        for i, branches in enumerate(solutions):
            if len(branches) == 0:
                reason = "out_of_reach" if status[i] == "out_of_reach" else "joint_limits"
                out.append(Reach(reason, None, np.zeros((0, self.robot.dof))))
                continue
            ok = branches[free[i]]
            out.append(Reach("ok", ok[0], ok) if len(ok) else Reach("collision", None, np.zeros((0, self.robot.dof))))
        return out


def count_reasons(reaches: Sequence[Reach]) -> dict[str, int]:
    """How many poses ended with each reason (all REASONS present)."""
    c = Counter(r.reason for r in reaches)
    return {k: int(c.get(k, 0)) for k in REASONS}


def rotate_about_optical_axis(X_WS: np.ndarray, angle: float) -> np.ndarray:
    """The same view (4, 4), or views (n, 4, 4), rolled by `angle` (rad) about its own +z."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    X = np.array(X_WS, dtype=float)
    X[..., :3, :3] = X[..., :3, :3] @ R
    return X


def default_view_of_part(workpiece: Workpiece, spec: SensorSpec) -> np.ndarray:
    """Straight down onto the part's top centre at the middle of the working range."""
    lo, hi = workpiece.mesh_in_world().bounds
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2]])
    standoff = 0.5 * (spec.depth_min + spec.depth_max)
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])  # (qx, qy, qz, qw) = (1, 0, 0, 0): looking straight down
    X[:3, 3] = centre + np.array([0.0, 0.0, standoff])
    return X


def reachable_joints(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, X_WS: np.ndarray,
                     rolls: int = 12) -> tuple[np.ndarray, np.ndarray] | None:
    """A collision-free configuration for X_WS or the same view rolled about its axis; (q, X_WS) or None."""
    checker = ReachabilityChecker(config, workpiece, spec)
    for k in range(rolls):
        X = rotate_about_optical_axis(X_WS, 2 * np.pi * k / rolls)
        r = checker.check(X)
        if r.reachable:
            return r.q, X
    return None
