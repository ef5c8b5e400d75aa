"""The one plan workflow of `vpdrake plan` and `vpdrake batch`: load a part, plan it, measure it, write its folder.

Both commands go through these functions, so a part planned either way gets the same default target,
the same refusal of a plan that fails verification, the same seed voxel figure and view clouds and the
same files (plan.json, the program, poses.csv, log.mcap, report.png, review.html, the part and the
sensor file); only what they print or summarise differs. `load_part` -> `plan_part` -> `write_part`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from vpdrake.cell.config import CellConfig, load_cell_config
from vpdrake.cell.sensor import SensorSpec, load_sensor_spec
from vpdrake.mesh.workpieces import Workpiece, load_workpiece
from vpdrake.planning.refinement import REFINE_ROUNDS
from vpdrake.planning.time_budget import DEFAULT_TIME_LIMIT_S, TimeBudget
from vpdrake.util.errors import VpdrakeError

if TYPE_CHECKING:
    from vpdrake.exports.report_png import ReportJob
    from vpdrake.planning.pipeline import InspectionPlan
    from vpdrake.views.candidates import CandidateSet

Progress = Callable[[str, int, int], None]
# The target of a plan given neither a view count nor a coverage (`vpdrake plan`, a catalogue entry).
DEFAULT_COVERAGE = 0.95


def load_part(workpiece: str | None, *, units: str = "m", pose: Sequence[float] | None = None,
              on_table: bool = False, cell: str | None = None, robot: str | None = None,
              camera: str | None = None, noise: bool = True, seed: int | None = None,
              sensor: str | None = None) -> tuple[CellConfig, Workpiece, SensorSpec]:
    """The cell, workpiece and sensor of a part: the cell file's (default the seed's cell) with these changes.

    None keeps the cell's own value (its workpiece, pose, arm, camera model, noise seed, sensor file)."""
    config = load_cell_config(cell) if cell else CellConfig()
    changes: dict = {}
    if robot:
        from vpdrake.robot import load_robot

        changes["robot"] = load_robot(robot).name
    if camera:
        changes["camera_model"] = camera
    if not noise:
        changes["noise"] = False
    if seed is not None:
        changes["noise_seed"] = seed
    if sensor:
        changes["sensor_file"] = sensor
    name = workpiece if workpiece is not None else config.workpiece
    place = list(pose) if pose is not None else config.workpiece_pose
    units = units if units != "m" else config.workpiece_units  # "m" is also the flag's default: the cell's then
    part = load_workpiece(name, units=units, pose=place, table_z=config.table.top_z)
    if on_table:
        from vpdrake.cell.sanity import drop_on_table

        part = drop_on_table(part, config.table.top_z)
    changes.update(workpiece=str(part.source), workpiece_units=units, workpiece_pose=tuple(part.pose_xyzrpy))
    config = replace(config, **changes)
    from vpdrake.controllers import controller_of

    controller_of(config)  # an arm without a controller is refused before any work
    return config, part, load_sensor_spec(config.sensor_file, config.sensor_mount)


def coverage_target(views: int | None, coverage: float | None) -> float | None:
    """The coverage of the reachable area a plan aims at: `coverage`, else none for K views, else the default."""
    return coverage if coverage is not None else (None if views else DEFAULT_COVERAGE)


@dataclass(frozen=True)
class PlanRequest:
    """What to plan: `vpdrake plan`'s options, which a catalogue entry gives too.

    `coverage` is the target as `coverage_target` makes it. `candidates` is a candidate set's name, or the
    views a policy chose (a CandidateSet): then those views are the plan ("given"), with no target.
    `planner` is the name plan.json records; `planner_info` more of its planner keys (a model's hash)."""

    views: int | None = None
    coverage: float | None = DEFAULT_COVERAGE
    planner: str = "ilp"
    candidates: str | CandidateSet = "surface"
    time_limit: float = DEFAULT_TIME_LIMIT_S
    refine_views: int = REFINE_ROUNDS
    occlusion: str = "rays"
    workers: int | None = None
    planner_info: dict | None = None

    @property
    def given(self) -> bool:
        """The candidates are a policy's views, taken as they are."""
        return not isinstance(self.candidates, str)

    @property
    def candidates_name(self) -> str:
        """The candidate set's name as plan.json records it."""
        return self.candidates if isinstance(self.candidates, str) else self.candidates.name


@dataclass(frozen=True)
class PartResult:
    """A written part: its plan, the files written (in the order written) and the seed's voxel figure."""

    plan: InspectionPlan
    files: list[Path]
    seed_voxel: float


def plan_part(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, request: PlanRequest, *,
              progress: Progress | None = None, visibility_backend: str = "local") -> InspectionPlan:
    """The ordered, verified plan of a loaded part (vpdrake.planning.pipeline.plan_inspection); `write_part`
    refuses it if a verification failed."""
    from vpdrake.planning.pipeline import plan_inspection

    return plan_inspection(config, workpiece, spec, views=request.views, coverage=request.coverage,
                           planner="given" if request.given else request.planner, candidates=request.candidates,
                           budget=TimeBudget(request.time_limit), progress=progress,
                           visibility_backend=visibility_backend, visibility_workers=request.workers,
                           occlusion=request.occlusion, refine_views=request.refine_views)


def write_part(out: Path, plan: InspectionPlan, config: CellConfig, workpiece: Workpiece, spec: SensorSpec,
               request: PlanRequest, *, progress: Progress | None = None, report: ReportJob | None = None,
               retry: str = "--pose or --candidates") -> PartResult:
    """A verified plan's folder `out` (replaced as a whole), with the seed voxel figure and the view clouds.

    Raises VpdrakeError, writing nothing, if a verification failed (`retry`: what to change, as the caller's
    user names it). `report`: report.png already drawing beside this process (default: drawn here)."""
    import numpy as np

    from vpdrake.coverage.scoring import seed_voxel_coverage
    from vpdrake.exports.plan_files import write_plan_outputs
    from vpdrake.exports.view_clouds import simulated_view_clouds

    tell = progress or _quiet
    failed = [k for k, ok in plan.verified.items() if not ok]
    if failed:
        raise VpdrakeError(f"the plan failed verification ({', '.join(failed)}); no program written. "
                           f"Try another {retry}")
    if report is not None:
        report.draw(plan, workpiece)  # drawn in its own process while the rest is computed
    poses = np.array([v.X_WS for v in plan.views])
    joints = np.array([v.joints for v in plan.views])
    tell("seed voxel", 0, len(poses))
    seed_voxel = seed_voxel_coverage(plan.prepared.engine, poses, progress=lambda d, n: tell("seed voxel", d, n))
    tell("view clouds", 0, len(joints))
    points = simulated_view_clouds(config, workpiece, spec, joints, progress=lambda d, n: tell("view clouds", d, n))
    files = write_plan_outputs(out, plan, workpiece, spec, config, candidates=request.candidates_name,
                               planner=request.planner, seed_voxel=seed_voxel, view_points=points,
                               progress=progress, planner_info=request.planner_info, report_job=report,
                               target=None if request.given else request.coverage)
    return PartResult(plan, files, seed_voxel)


def _quiet(stage: str, done: int, total: int) -> None:
    """No progress shown (a batch part, a library call)."""
