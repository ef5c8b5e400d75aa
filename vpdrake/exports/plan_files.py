"""Write a verified plan's files together: plan.json, program.script, poses.csv, log.mcap, report.png,
review.html, and copies of the part's mesh and the sensor file the plan was made with.

The folder is self-contained: every path in plan.json is a file name inside it (checked against its
sha256), so `vpdrake verify` works on the folder moved elsewhere and from any working directory.
Everything is written into a sibling folder first, which replaces the output folder in one step only
when all of it succeeded (vpdrake.util.atomic.replace_folder): a failed or interrupted run leaves no
partial program, and a reader never sees files of two runs together.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from vpdrake import __version__
from vpdrake.exports.mcap_log import write_plan_log
from vpdrake.views.poses_csv import write_poses_csv
from vpdrake.exports.report_png import ReportJob, write_report_png
from vpdrake.schemas import PLAN_SCHEMA_VERSION
from vpdrake.util.atomic import replace_folder
from vpdrake.exports.review_html import write_review_html
from vpdrake.cell.sensor_mount import load_payload
from vpdrake.util.errors import VpdrakeError

# Besides the controller's program files (program.script for URScript, program.src + .dat for KRL, ...).
PLAN_FILES = ("plan.json", "poses.csv", "log.mcap", "report.png", "review.html")
# The copies the folder keeps of its inputs; plan.json names them relative to the folder.
PART_STEM = "workpiece"
SENSOR_FILE = "sensor.yaml"


def part_file_name(workpiece) -> str:
    """The name of the part's mesh copy in a program folder: workpiece.<its file type>."""
    return PART_STEM + Path(workpiece.source).suffix.lower()


def wxyz(R: np.ndarray) -> list[float]:
    """A rotation's unit quaternion (w, x, y, z) with w >= 0, the one sign every vpdrake file uses."""
    return np.roll(Rotation.from_matrix(R).as_quat(canonical=True), 1).tolist()


def plan_document(plan, workpiece, spec, config, candidates: str, planner: str, seed_voxel: float,
                  sensor_sha256: str | None = None, planner_info: dict | None = None) -> dict:
    """The plan.json document; the part and the sensor file are named as their copies in the folder."""
    areas = plan.prepared.basis.areas_m2()
    cover = plan.cover
    part = part_file_name(workpiece)
    sensor = {**spec.to_dict(), "source": SENSOR_FILE}
    if sensor_sha256 is not None:
        sensor["sha256"] = sensor_sha256
    return {
        "schema_version": PLAN_SCHEMA_VERSION,  # vpdrake/schemas/plan.schema.json (docs/json.md)
        "vpdrake_version": __version__,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "workpiece": {"name": workpiece.name, "source": part, "sha256": workpiece.sha256,
                      "units": getattr(workpiece, "units", "m"), "pose_xyzrpy": list(workpiece.pose_xyzrpy),
                      "area_m2": areas["total_area"], "inspectable_area_m2": areas["inspectable"],
                      "measurable_area_m2": areas["measurable"], "reachable_area_m2": areas["reachable"]},
        "sensor": sensor,
        "cell": {**config.to_dict(), "workpiece": part, "sensor_file": SENSOR_FILE},
        "candidates": {"set": candidates, "count": len(plan.prepared.candidates),
                       "neighbours": plan.prepared.neighbours,  # of count: the plan's own views from around its first plan
                       "reachability": plan.prepared.candidate_reasons},
        # How the planning matrix decided occlusion; the coverage figures below come from rendering the views.
        "visibility": {"occlusion": plan.prepared.occlusion, "verification": "render"},
        "planner": {"name": planner, "objective": cover.objective, "solver": cover.solver,
                    "optimal": bool(cover.optimal), "gap": float(cover.gap), "bound": float(cover.bound),
                    "method": cover.bound_method, "seconds": float(cover.seconds), **(planner_info or {})},
        "views": [{"index": v.index, "position": v.X_WS[:3, 3].tolist(),
                   "quaternion_wxyz": wxyz(v.X_WS[:3, :3]),
                   "joints": v.joints.tolist(), "gain": v.gain, "coverage": v.coverage} for v in plan.views],
        "coverage": {**plan.coverage, "seed_voxel": seed_voxel},
        "coverage_curve": plan.curve,
        # The controller's movej profile at the cell's speed and acceleration (vpdrake.planning.movej).
        "cycle": plan.path.timeline.cycle,
        "path": {"duration_s": plan.path.timeline.cycle["motion_s"], "min_clearance_m": plan.path.min_clearance,
                 "waypoints": len(plan.path.waypoints),
                 "via_points": sum(w.kind == "via" for w in plan.path.waypoints)},
        "sequence": {"method": plan.sequence.method, "optimal": bool(plan.sequence.optimal)},
        # Everything program.script is made of beyond the cell and sensor above (urscript.program_from_plan).
        "program": {"waypoints": [{"kind": w.kind, "joints": np.asarray(w.q, float).tolist(),
                                   **({"view": int(w.view_index)} if w.kind == "view" else {}),
                                   **({"blend_m": float(w.blend_m)} if w.kind == "via" else {})}
                                  for w in plan.path.waypoints],
                    "payload": load_payload(spec).to_dict()},
        "verified": plan.verified,
        "timings_s": plan.timings,
    }


def _input_bytes(path: Path, what: str, sha256: str | None = None) -> bytes:
    """An input file's bytes for the folder's copy; VpdrakeError if it changed since it was loaded."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise VpdrakeError(f"{what} {path} cannot be read ({e.strerror}); re-run with a readable file") from None
    if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
        raise VpdrakeError(f"{what} {path} changed while planning; re-run `vpdrake plan`")
    return data


def write_plan_outputs(out_dir: Path, plan, workpiece, spec, config, *, candidates: str, planner: str,
                       seed_voxel: float, view_points: list[np.ndarray],
                       progress: Callable[[str, int, int], None] | None = None,
                       planner_info: dict | None = None, report_job: ReportJob | None = None,
                       extra: dict | None = None, target: float | None = None) -> list[Path]:
    """Write every plan file into out_dir, all or nothing; progress("exports", done, total) per file.

    `report_job`: report.png already being drawn beside this process (default: drawn here); `extra`: more
    top-level plan.json keys (a setup of a multi-setup plan: its `setup`); `target`: the coverage of the reachable
    area the plan was made to reach (plan.json's coverage.target, which verify checks), None for --views K."""
    out_dir = Path(out_dir)
    part_name = part_file_name(workpiece)
    part = _input_bytes(workpiece.source, "the mesh file", workpiece.sha256)
    sensor = _input_bytes(Path(spec.source), "the sensor file")
    doc = plan_document(plan, workpiece, spec, config, candidates, planner, seed_voxel,
                        sensor_sha256=hashlib.sha256(sensor).hexdigest(), planner_info=planner_info)
    doc.update(extra or {})
    if target is not None:
        doc["coverage"]["target"] = float(target)
    plan_text = json.dumps(doc, indent=2) + "\n"
    from vpdrake.controllers import controller_of

    # A pure function of plan.json: `vpdrake verify` regenerates it and compares.
    programs = controller_of(config).program_texts(doc, plan_text, 1.0)
    writers: list[tuple[str, Callable[[Path], object]]] = [
        ("plan.json", lambda p: p.write_text(plan_text)),
        *[(name, lambda p, text=text: p.write_text(text)) for name, text in programs.items()],
        ("poses.csv", lambda p: write_poses_csv(p, np.array([v.X_WS for v in plan.views]))),
        ("log.mcap", lambda p: write_plan_log(p, plan, workpiece, spec, config, view_points=view_points,
                                              created=doc["created"])),
        ("report.png", lambda p: report_job.write(p) if report_job else write_report_png(p, plan, workpiece)),
        ("review.html", lambda p: write_review_html(p, plan, workpiece, spec, config)),
        (part_name, lambda p: p.write_bytes(part)),
        (SENSOR_FILE, lambda p: p.write_bytes(sensor)),
    ]
    report = progress or (lambda stage, done, total: None)
    # Written into a sibling folder that replaces out_dir as a whole: a reader sees the old plan or the new.
    with replace_folder(out_dir) as tmp:
        report("exports", 0, len(writers))
        for k, (name, write) in enumerate(writers, start=1):
            write(tmp / name)
            report("exports", k, len(writers))
    return [out_dir / name for name, _ in writers]
