"""A turntable plan's folder: per fixture setup_k/ with one complete program folder per table angle
(setup_k/table_AAA/, each verifiable alone), the fixture's program turning the table between them
(setup_k/program.*, vpdrake.setups.turntable_program) and setup_k/turntable.json; at the top, plan.json
(the multi-setup plan's, each setup with its groups and turns, total time = robot cycles + turns + re-fixtures),
the part's mesh, the sensor file and SETUPS.md."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from vpdrake.setups.turntable import turntable_seconds
from vpdrake.setups.turntable_program import DOC, write_program

CYCLE_KEYS = ("motion_s", "settle_s", "capture_s")


def group_folder(angle_deg: float) -> str:
    """setup_k's folder name of the group at a table angle: table_090, table_m045 (minus), table_012.5."""
    text = f"{abs(angle_deg):06.2f}".rstrip("0").rstrip(".")
    return f"table_{'m' if angle_deg < 0 else ''}{text.zfill(3)}"


def _coverage(groups) -> dict[str, float]:
    """The fixture's union over its groups: the share of what they reach, and of the inspectable area, measured."""
    basis = groups[0].plan.prepared.basis
    covered = np.zeros(len(basis.reachable), dtype=bool)
    reach = np.zeros_like(covered)
    insp = np.zeros_like(covered)
    for g in groups:
        covered |= g.plan.covered
        reach |= g.plan.prepared.basis.reachable
        insp |= g.plan.prepared.engine.samples.inspectable
    w = groups[0].plan.prepared.engine.samples.areas
    return {"reachable": float(w[covered & reach].sum() / w[reach].sum()),
            "inspectable": float(w[covered & insp].sum() / w[insp].sum())}


def fixture_doc(k: int, groups, folders: list[str], plan_texts: list[str], controller: str, turntable,
                created: str, version: str) -> dict:
    """setup_k/turntable.json: the groups (angle, folder, plan.json sha256), the turns and the fixture's cycle."""
    from dataclasses import asdict

    from vpdrake.cell.turntable import turn_sequence

    angles = [float(g.angle_deg) for g in groups]
    turn_s = turntable_seconds(turntable, angles)
    cycle = {key: float(sum(g.plan.path.timeline.cycle[key] for g in groups)) for key in CYCLE_KEYS}
    cycle["turntable_s"] = turn_s
    cycle["total_s"] = float(sum(g.plan.path.timeline.cycle["total_s"] for g in groups)) + turn_s
    return {"fixture": k, "controller": controller, "created": created, "vpdrake_version": version,
            "turntable": asdict(turntable),
            "groups": [{"angle_deg": a, "folder": f, "views": len(g.plan.views),
                        "plan_sha256": hashlib.sha256(t.encode()).hexdigest(), "cycle": g.plan.path.timeline.cycle}
                       for a, f, g, t in zip(angles, folders, groups, plan_texts)],
            "turns": [{"from_deg": a, "to_deg": b, "seconds": s} for a, b, s in turn_sequence(turntable, angles)],
            "turntable_s": turn_s, "cycle": cycle, "coverage": _coverage(groups)}


def write_turntable_outputs(out_dir: Path, mplan, workpiece, spec, config, *, planner: str,
                            progress=None) -> list[Path]:
    """Write the whole turntable plan folder, all or nothing."""
    from vpdrake import __version__
    from vpdrake.controllers import controller_of
    from vpdrake.coverage.scoring import seed_voxel_coverage
    from vpdrake.exports.plan_files import SENSOR_FILE, part_file_name, write_plan_outputs
    from vpdrake.exports.setup_files import SHEET, multi_plan_document
    from vpdrake.exports.view_clouds import simulated_view_clouds
    from vpdrake.util.atomic import replace_folder

    out_dir = Path(out_dir)
    sensor = Path(spec.source).read_bytes()
    part = Path(workpiece.source).read_bytes()
    controller = controller_of(config)
    written, entries = [], []
    doc = multi_plan_document(mplan, workpiece, spec, config, planner, hashlib.sha256(sensor).hexdigest())
    with replace_folder(out_dir) as tmp:
        for k, groups in enumerate(mplan.fixtures, start=1):
            folders, texts = [], []
            for g in groups:
                name = group_folder(g.angle_deg)
                poses = np.array([v.X_WS for v in g.plan.views])
                joints = np.array([v.joints for v in g.plan.views])
                extra = {"setup": {"index": k, "of": len(mplan.fixtures),
                                   "source": f"{g.setup.source}, turntable at {g.angle_deg:g} deg",
                                   "X_WP": g.setup.to_dict()["X_WP"], "samples": "part frame"}}
                files = write_plan_outputs(tmp / f"setup_{k}" / name, g.plan, g.workpiece, spec, g.config,
                                           candidates="surface", planner=planner,
                                           seed_voxel=seed_voxel_coverage(g.plan.prepared.engine, poses),
                                           view_points=simulated_view_clouds(g.config, g.workpiece, spec, joints),
                                           progress=progress, extra=extra)
                written += [out_dir / f.relative_to(tmp) for f in files]
                folders.append(name)
                texts.append((tmp / f"setup_{k}" / name / "plan.json").read_text(encoding="utf-8"))
            fdoc = fixture_doc(k, groups, folders, texts, controller.name, mplan.turntable, doc["created"],
                               __version__)
            ftext = json.dumps(fdoc, indent=2) + "\n"
            (tmp / f"setup_{k}" / DOC).write_text(ftext)
            written += [out_dir / f.relative_to(tmp) for f in write_program(tmp / f"setup_{k}", fdoc, ftext)]
            written.append(out_dir / f"setup_{k}" / DOC)
            home = groups[0].setup   # the fixture as the operator places it: the table at its home angle
            entries.append({"index": k, "source": home.source.split(", turntable")[0],
                            "probability": home.probability,
                            "X_WP": _at_home(mplan.turntable, groups[0]),
                            "folder": f"setup_{k}", "program": f"setup_{k}/{controller.program_files[0]}",
                            "views": int(sum(len(g.plan.views) for g in groups)),
                            "cycle": {k: v for k, v in fdoc["cycle"].items() if k != "turntable_s"},
                            "turntable": {"angles_deg": [g["angle_deg"] for g in fdoc["groups"]],
                                          "groups": [f"setup_{k}/{f}" for f in folders],
                                          "turns": fdoc["turns"], "seconds": fdoc["turntable_s"]}})
        doc["setups"] = entries
        doc["total_s"] = float(mplan.total_s)
        doc["turntable_s"] = float(mplan.turntable_s)
        (tmp / "plan.json").write_text(json.dumps(doc, indent=2) + "\n")
        (tmp / part_file_name(workpiece)).write_bytes(part)
        (tmp / SENSOR_FILE).write_bytes(sensor)
        (tmp / SHEET).write_text(turntable_sheet(mplan, workpiece, entries) + "\n")
    return written + [out_dir / n for n in ("plan.json", part_file_name(workpiece), SENSOR_FILE, SHEET)]


def _at_home(turntable, group) -> list[list[float]]:
    """The fixture's X_WP with the table at its home angle (row-major)."""
    from vpdrake.cell.turntable import X_axis_rotation

    X = X_axis_rotation(turntable, turntable.home_deg - group.angle_deg) @ group.setup.X_WP
    return [[float(v) for v in row] for row in X]


def turntable_sheet(mplan, workpiece, entries: list[dict]) -> str:
    """SETUPS.md for a turntable plan: per fixture, how the part rests on the disc, its angles and its program."""
    from vpdrake.exports.setup_files import _down_words

    tt = mplan.turntable
    lines = [f"# {workpiece.name}: {len(entries)} fixture(s) on the turntable, {mplan.views} views", "",
             f"Whole surface measured: {mplan.coverage['whole_surface']:.1%} (the sensor could measure "
             f"{mplan.coverage['geometric_limit']:.1%} from any direction). Total time {mplan.total_s:.1f} s: robot "
             f"cycles, {mplan.turntable_s:.1f} s of table turns and {mplan.setup_change_s:g} s per re-fixture.", ""]
    for e, groups in zip(entries, mplan.fixtures):
        X = np.asarray(e["X_WP"])
        angles = ", ".join(f"{a:g}" for a in e["turntable"]["angles_deg"])
        lines += [f"## Setup {e['index']} ({e['source']})", "",
                  f"With the table at {tt.home_deg:g} deg, rest the part on its {_down_words(groups[0].setup.down_P)} "
                  f"(the mesh file's axes) on the disc, its frame at x {X[0, 3]:.4f}, y {X[1, 3]:.4f}, "
                  f"z {X[2, 3]:.4f} m. Run `{e['program']}` ({e['views']} views at table angles {angles} deg, "
                  f"{e['cycle']['total_s']:.1f} s with {e['turntable']['seconds']:.1f} s of turns); each angle's "
                  "views are a program folder of their own: " + ", ".join(f"`{g}/`" for g in e["turntable"]["groups"]),
                  "", "X_WP at the home angle (the part frame in the world):", "", "```"]
        lines += ["  ".join(f"{v: .6f}" for v in row) for row in X]
        lines += ["```", ""]
    return "\n".join(lines)
