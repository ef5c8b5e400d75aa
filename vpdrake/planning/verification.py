"""Replaying a robot program in the Drake cell: coverage, clearance and joint-limit margins."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vpdrake.cell.config import cell_config_from_dict
from vpdrake.util.errors import VpdrakeError
from vpdrake.exports.urscript import parse_urscript
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.robot.ur_kinematics import UR10E
from vpdrake.cell.sensor import load_sensor_spec

COVERAGE_TOLERANCE = 0.005


@dataclass
class Verification:
    coverage: dict[str, float]
    min_clearance_m: float
    joint_limit_margin_rad: float
    ok: bool
    problems: list[str]

    def to_json(self) -> dict:
        return {"coverage": self.coverage, "min_clearance_m": self.min_clearance_m,
                "joint_limit_margin_rad": self.joint_limit_margin_rad, "ok": self.ok, "problems": self.problems}


def verify_program(program: str | Path, progress=None) -> tuple[Verification, dict]:
    """Re-run a program written by `vpdrake plan` (plan.json beside it) in the cell; also returns plan.json."""
    program = Path(program)
    if not program.is_file():
        raise VpdrakeError(f"program {program} not found; pass the program.script that `vpdrake plan` wrote")
    plan_path = program.with_name("plan.json")
    if not plan_path.is_file():
        raise VpdrakeError(f"{plan_path} not found; verify needs the plan.json written beside the program")
    try:
        doc = json.loads(plan_path.read_text())
        config = cell_config_from_dict(doc["cell"])
        wp_doc = doc["workpiece"]
        candidates = doc["candidates"]["set"]
    except (KeyError, ValueError, TypeError) as e:
        raise VpdrakeError(f"{plan_path} is not a vpdrake plan ({type(e).__name__}); re-run `vpdrake plan`") from None
    steps = parse_urscript(program.read_text())
    workpiece = load_workpiece(wp_doc["source"], units=wp_doc.get("units", "m"), pose=wp_doc["pose_xyzrpy"],
                               table_z=config.table.top_z)
    if workpiece.sha256 != wp_doc["sha256"]:
        raise VpdrakeError(f"the workpiece file {wp_doc['source']} changed since the plan was made; re-plan it")
    spec = load_sensor_spec(config.sensor_file)
    from vpdrake.coverage.scoring import seed_voxel_coverage
    from vpdrake.planning.motion import path_clearance
    from vpdrake.planning.pipeline import prepare, replay_views

    prep = prepare(config, workpiece, spec, candidates, progress)
    qs = [q for _, q in steps]
    view_q = np.array([q for kind, q in steps if kind == "view"]).reshape(-1, 6)
    replay, covered, _ = replay_views(prep.engine, prep.basis, view_q)
    coverage = prep.basis.coverage(covered)
    coverage["seed_voxel"] = seed_voxel_coverage(prep.engine, np.array([r["X_WS"] for r in replay]))
    lo, hi = np.asarray(UR10E.q_lower), np.asarray(UR10E.q_upper)
    Q = np.array(qs)
    margin = float(np.min(np.minimum(Q - lo, hi - Q))) if len(Q) else 0.0
    clearance = path_clearance(prep.checker, qs)
    problems = []
    if abs(coverage["reachable"] - doc["coverage"]["reachable"]) > COVERAGE_TOLERANCE:
        problems.append(f"coverage {coverage['reachable']:.4f} differs from the plan's {doc['coverage']['reachable']:.4f}")
    if margin < 0:
        problems.append(f"a joint target is {-margin:.4f} rad beyond its limit")
    if not all(prep.checker.edge_free(a, b) for a, b in zip(qs[:-1], qs[1:])):
        problems.append("a joint move collides (with the cell's margin)")
    return Verification(coverage, clearance, margin, not problems, problems), doc
