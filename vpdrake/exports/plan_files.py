"""Write a verified plan's files together: plan.json, program.script, poses.csv, log.mcap, report.png,
review.html.

Everything is written into a sibling folder first, which replaces the output folder in one step only
when all of it succeeded (vpdrake.util.atomic.replace_folder): a failed or interrupted run leaves no
partial program, and a reader never sees files of two runs together.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from vpdrake import __version__
from vpdrake.exports.mcap_log import write_plan_log
from vpdrake.exports.poses_csv import write_poses_csv
from vpdrake.util.atomic import replace_folder
from vpdrake.exports.review_html import write_review_html
from vpdrake.cell.sensor_mount import load_payload
from vpdrake.exports.urscript import sanitize_name, write_program

PLAN_FILES = ("plan.json", "program.script", "poses.csv", "log.mcap", "report.png", "review.html")


def plan_document(plan, workpiece, spec, config, candidates: str, planner: str, seed_voxel: float) -> dict:
    """The plan.json document."""
    areas = plan.prepared.basis.areas_m2()
    cover = plan.cover
    return {
        "vpdrake_version": __version__,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "workpiece": {"name": workpiece.name, "source": str(workpiece.source), "sha256": workpiece.sha256,
                      "units": getattr(workpiece, "units", "m"), "pose_xyzrpy": list(workpiece.pose_xyzrpy),
                      "area_m2": areas["total_area"], "inspectable_area_m2": areas["inspectable"],
                      "measurable_area_m2": areas["measurable"], "reachable_area_m2": areas["reachable"]},
        "sensor": spec.to_dict(),
        "cell": config.to_dict(),
        "candidates": {"set": candidates, "count": len(plan.prepared.candidates),
                       "reachability": plan.prepared.candidate_reasons},
        "planner": {"name": planner, "objective": cover.objective, "solver": cover.solver,
                    "optimal": bool(cover.optimal), "gap": float(cover.gap), "bound": float(cover.bound),
                    "seconds": float(cover.seconds)},
        "views": [{"index": v.index, "position": v.X_WS[:3, 3].tolist(),
                   "quaternion_wxyz": np.roll(Rotation.from_matrix(v.X_WS[:3, :3]).as_quat(), 1).tolist(),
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
                                   **({"view": int(w.view_index)} if w.kind == "view" else {})}
                                  for w in plan.path.waypoints],
                    "payload": load_payload(spec).to_dict()},
        "verified": plan.verified,
        "timings_s": plan.timings,
    }


def write_report_png(path: Path, plan, workpiece) -> None:
    """Coverage vs number of views, and the part with covered (green) and uncovered (red) surface."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = plan.prepared.engine.samples
    fig = plt.figure(figsize=(15, 5))
    ax = fig.add_subplot(1, 3, 1)
    k = np.arange(1, len(plan.curve) + 1)
    for key, label in (("reachable", "of reachable"), ("inspectable", "of inspectable"),
                       ("total_area", "of whole mesh (seed)")):
        ax.plot(k, [c[key] for c in plan.curve], marker="o", label=label)
    ax.set_xlabel("views")
    ax.set_ylabel("coverage")
    ax.set_ylim(0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(f"{sanitize_name(workpiece.name)}: {len(plan.views)} views")
    idx = np.flatnonzero(s.inspectable)
    idx = idx[np.random.default_rng(0).permutation(len(idx))[:12000]]
    colors = np.where(plan.covered[idx, None], [[0.1, 0.7, 0.2]], [[0.85, 0.1, 0.1]])
    p = s.points[idx]
    for i, (elev, azim) in enumerate(((35, -60), (35, 120))):
        a3 = fig.add_subplot(1, 3, 2 + i, projection="3d")
        a3.scatter(p[:, 0], p[:, 1], p[:, 2], c=colors, s=1.5, depthshade=False)
        a3.view_init(elev=elev, azim=azim)
        a3.set_box_aspect(np.ptp(p, axis=0) + 1e-3)
        a3.set_axis_off()
        a3.set_title("covered (green) / not covered (red)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_plan_outputs(out_dir: Path, plan, workpiece, spec, config, *, candidates: str, planner: str,
                       seed_voxel: float, view_points: list[np.ndarray]) -> list[Path]:
    """Write every plan file into out_dir, all or nothing."""
    out_dir = Path(out_dir)
    # Written into a sibling folder that replaces out_dir as a whole: a reader sees the old plan or the new.
    with replace_folder(out_dir) as tmp:
        doc = plan_document(plan, workpiece, spec, config, candidates, planner, seed_voxel)
        plan_text = json.dumps(doc, indent=2) + "\n"
        (tmp / "plan.json").write_text(plan_text)
        # A pure function of plan.json: `vpdrake verify` regenerates it and compares.
        write_program(tmp / "program.script", doc, plan_text)
        write_poses_csv(tmp / "poses.csv", np.array([v.X_WS for v in plan.views]))
        write_plan_log(tmp / "log.mcap", plan, workpiece, spec, config, view_points=view_points,
                       created=doc["created"])
        write_report_png(tmp / "report.png", plan, workpiece)
        write_review_html(tmp / "review.html", plan, workpiece, spec, config)
    return [out_dir / n for n in PLAN_FILES]
