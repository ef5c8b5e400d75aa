"""The cell with the turntable's angle as one more joint (the seventh of a 6-axis arm): the arm's positions, then
the table's.

The planning cells hold the table still (one cell per angle, the part placed at that angle); this plant
moves it, for what happens while the table turns: the part sweeping past the parked arm and sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.mesh.workpieces import Workpiece

SWEEP_STEP_DEG = 1.0   # the sweep is sampled this finely (a 0.5 m part's far end moves under 5 mm per step)


@dataclass
class TurntablePlant:
    """A finalized plant and SceneGraph of the cell whose part rides the turntable's revolute joint."""

    plant: object
    scene_graph: object
    diagram: object
    context: object
    handles: object

    def set_positions(self, q: np.ndarray, angle_deg: float) -> None:
        """The arm at q (its joints, rad) and the table turned angle_deg from the part's pose."""
        p = self.plant.GetMyMutableContextFromRoot(self.context)
        self.plant.SetPositions(p, self.handles.robot, np.asarray(q, dtype=float))
        self.handles.turntable_joint.set_angle(p, math.radians(angle_deg))

    def X_WP(self) -> np.ndarray:
        """The part frame in the world at the joint's angle (the carrier body's pose times the part's offset)."""
        p = self.plant.GetMyMutableContextFromRoot(self.context)
        body = self.handles.turntable_joint.child_body()
        inspector = self.scene_graph.model_inspector()
        X_BP = inspector.GetPoseInFrame(self.handles.workpiece_geometry[1]).GetAsMatrix4()
        return body.EvalPoseInWorld(p).GetAsMatrix4() @ X_BP


def turntable_plant(config: CellConfig, workpiece: Workpiece, spec: SensorSpec) -> TurntablePlant:
    """The robot cell with the part (at its pose for angle 0) and the disc on the turntable's joint."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from vpdrake.cell.diagram import populate_plant

    if config.turntable is None:
        raise ValueError("the cell has no turntable")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    handles = populate_plant(plant, config, workpiece, spec, mode="robot", workpiece_visual=False,
                             turntable_joint=True)
    plant.Finalize()
    diagram = builder.Build()
    return TurntablePlant(plant, scene_graph, diagram, diagram.CreateDefaultContext(), handles)


def sweep_clearance(cell: TurntablePlant, q: np.ndarray, from_deg: float, to_deg: float,
                    margin_m: float) -> tuple[float, float]:
    """(smallest distance m, angle deg where) between the turning part or disc and the arm or sensor parked at q,
    over the turn from from_deg to to_deg (angles from the part's pose); distances beyond margin_m read margin_m."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    plant, sg = cell.plant, cell.scene_graph
    sg_context = sg.GetMyMutableContextFromRoot(cell.context)
    turning = [cell.handles.workpiece_geometry[1], *cell.handles.turntable_geometry[1:]]
    parked = [g for inst in (cell.handles.robot, plant.GetModelInstanceByName("n35"))
              for b in plant.GetBodyIndices(inst) for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
    # The base is welded to the world, the disc's parent: Drake filters that pair; a turning part must see it.
    sg.collision_filter_manager(sg_context).Apply(
        CollisionFilterDeclaration().AllowBetween(GeometrySet(turning), GeometrySet(parked)))
    steps = max(1, int(math.ceil(abs(to_deg - from_deg) / SWEEP_STEP_DEG)))
    best = (float(margin_m), float(from_deg))
    ids, arm = set(turning), set(parked)
    for a in np.linspace(from_deg, to_deg, steps + 1):
        cell.set_positions(q, float(a))
        query = sg.get_query_output_port().Eval(sg_context)
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(margin_m):
            if ((pair.id_A in ids and pair.id_B in arm) or (pair.id_B in ids and pair.id_A in arm)) \
                    and pair.distance < best[0]:
                best = (float(pair.distance), float(a))
    return best
