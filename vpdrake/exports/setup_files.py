"""A multi-setup plan's folder: one complete program folder per setup (setup_1/ ...: its program, plan.json,
poses, MCAP log, review page, report, each verifiable alone) and, at the top, plan.json with every setup's
placement and the whole part's coverage, the part's mesh, the sensor file and the operator's sheet SETUPS.md."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from pathlib import Path

import numpy as np

from vpdrake import __version__
from vpdrake.exports.plan_files import SENSOR_FILE, part_file_name, write_plan_outputs
from vpdrake.schemas import SETUPS_PLAN_SCHEMA_VERSION
from vpdrake.util.atomic import replace_folder

SHEET = "SETUPS.md"


def _down_words(down_P: np.ndarray) -> str:
    """Which side of the part rests on the table, in the part's own axes, e.g. "-z (0.00, 0.00, -1.00)"."""
    axis = int(np.argmax(np.abs(down_P)))
    sign = "+" if down_P[axis] > 0 else "-"
    return f"{sign}{'xyz'[axis]} side ({', '.join(f'{v:.2f}' for v in down_P)})"


def operator_sheet(mplan, workpiece) -> str:
    """SETUPS.md: how to place the part for each setup, in order, with its transform and program."""
    from vpdrake.controllers import controller_of

    lines = [f"# {workpiece.name}: {len(mplan.setups)} setup(s), {mplan.views} views", "",
             f"Whole surface measured: {mplan.coverage['whole_surface']:.1%} (the sensor could measure "
             f"{mplan.coverage['geometric_limit']:.1%} from any direction). Total time {mplan.total_s:.1f} s: "
             f"robot cycles plus {mplan.setup_change_s:g} s per re-fixture.", ""]
    for k, sp in enumerate(mplan.setups, start=1):
        main = controller_of(sp.config).program_files[0]
        X = sp.setup.X_WP
        lines += [f"## Setup {k} ({sp.setup.source})", "",
                  f"Rest the part on its {_down_words(sp.setup.down_P)} (the mesh file's axes), its frame at "
                  f"x {X[0, 3]:.4f}, y {X[1, 3]:.4f}, z {X[2, 3]:.4f} m in the cell. Run `setup_{k}/{main}` "
                  f"({len(sp.plan.views)} views, {sp.plan.path.duration:.1f} s); setup_{k}/report.png and "
                  f"review.html show the placement.", "", "X_WP (the part frame in the world):", "", "```"]
        lines += ["  ".join(f"{v: .6f}" for v in row) for row in X]
        lines += ["```", ""]
    return "\n".join(lines)


def multi_plan_document(mplan, workpiece, spec, config, planner: str, sensor_sha256: str) -> dict:
    """The top plan.json: each setup's placement, views and cycle, the whole part's coverage and total time."""
    from vpdrake.controllers import controller_of

    return {
        "schema_version": SETUPS_PLAN_SCHEMA_VERSION,  # vpdrake/schemas/setups_plan.schema.json (docs/json.md)
        "vpdrake_version": __version__,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "workpiece": {"name": workpiece.name, "source": part_file_name(workpiece), "sha256": workpiece.sha256,
                      "units": getattr(workpiece, "units", "m"), "area_m2": float(workpiece.mesh.area)},
        "sensor": {"source": SENSOR_FILE, "sha256": sensor_sha256},
        "cell": {k: v for k, v in config.to_dict().items() if k not in ("workpiece", "workpiece_pose", "sensor_file")},
        "planner": {"name": planner, "views": mplan.views, "bound": float(mplan.bound), "gap": float(mplan.gap),
                    "setups_considered": mplan.considered, "setups_prepared": mplan.prepared,
                    "target_of": mplan.target_of, "target_met": bool(mplan.target_met),
                    "target_reachable": bool(mplan.target_reachable),
                    "refused": [{"source": s.source, "reason": why} for s, why in mplan.refused],
                    "seconds": float(mplan.seconds)},
        "setups": [{**sp.setup.to_dict(), "index": k, "folder": f"setup_{k}",
                    "program": f"setup_{k}/{controller_of(sp.config).program_files[0]}",
                    "views": len(sp.plan.views), "cycle": sp.plan.path.timeline.cycle}
                   for k, sp in enumerate(mplan.setups, start=1)],
        # Of the part's whole area (bottom included, the seed's normalisation): measured over all setups, and
        # the share the sensor alone could measure from some direction in any of the setups considered.
        "coverage": {k: float(v) for k, v in mplan.coverage.items()},
        "total_s": float(mplan.total_s), "setup_change_s": float(mplan.setup_change_s),
    }


def write_setup_outputs(out_dir: Path, mplan, workpiece, spec, config, *, planner: str, progress=None) -> list[Path]:
    """Write the whole multi-setup folder, all or nothing; its top-level files and each setup folder."""
    from vpdrake.coverage.scoring import seed_voxel_coverage
    from vpdrake.exports.view_clouds import simulated_view_clouds

    out_dir = Path(out_dir)
    sensor = Path(spec.source).read_bytes()
    part = Path(workpiece.source).read_bytes()
    written = []
    with replace_folder(out_dir) as tmp:
        for k, sp in enumerate(mplan.setups, start=1):
            poses = np.array([v.X_WS for v in sp.plan.views])
            joints = np.array([v.joints for v in sp.plan.views])
            seed_voxel = seed_voxel_coverage(sp.plan.prepared.engine, poses)
            points = simulated_view_clouds(sp.config, sp.workpiece, spec, joints)
            extra = {"setup": {"index": k, "of": len(mplan.setups), "source": sp.setup.source,
                               "X_WP": sp.setup.to_dict()["X_WP"], "samples": "part frame"}}
            files = write_plan_outputs(tmp / f"setup_{k}", sp.plan, sp.workpiece, spec, sp.config,
                                       candidates="surface", planner=planner, seed_voxel=seed_voxel,
                                       view_points=points, progress=progress, extra=extra)
            written += [out_dir / f.relative_to(tmp) for f in files]
        doc = multi_plan_document(mplan, workpiece, spec, config, planner, hashlib.sha256(sensor).hexdigest())
        (tmp / "plan.json").write_text(json.dumps(doc, indent=2) + "\n")
        (tmp / part_file_name(workpiece)).write_bytes(part)
        (tmp / SENSOR_FILE).write_bytes(sensor)
        (tmp / SHEET).write_text(operator_sheet(mplan, workpiece) + "\n")
    return written + [out_dir / n for n in ("plan.json", part_file_name(workpiece), SENSOR_FILE, SHEET)]
