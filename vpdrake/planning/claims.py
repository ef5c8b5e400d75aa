"""Every figure a plan folder claims, judged against what does not come from it (#32): the part and sensor
files against their sha256, the program's own timeline, the arm's FK, the replay's own measurement, and the
coverage target; what cannot be judged is its own "not checked: why" line (vpdrake.planning.verification
runs these beside the controller's program checks and the replay)."""

from __future__ import annotations

from typing import Any

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.controllers import Check, ProgramRun
from vpdrake.controllers.base import header_claims, not_checked, number
from vpdrake.planning.movej import Timeline
from vpdrake.util.errors import VpdrakeError
from vpdrake.planning.verify_inputs import VerifyInputs

COVERAGE_TOLERANCE = 0.005      # coverage of the reachable area, absolute (as plan's own re-render check)
CYCLE_TOLERANCE = 0.02          # relative, program's cycle vs plan.json's
# Every figure the folder claims, against what verify measures itself (#32):
CYCLE_FIGURE_TOLERANCE_S = 0.005    # s, each of plan.json's cycle.* against the program's own timeline ...
CYCLE_FIGURE_TOLERANCE = 0.001      # ... or this fraction of it, whichever is larger
CLEARANCE_TOLERANCE_M = 0.002   # m, path.min_clearance_m (the plan's 0.05 rad steps) vs the replay's (10 ms samples)
AREA_TOLERANCE = 0.005          # relative, workpiece.*area_m2 vs the replay's own area basis (a sample or two)
POSE_TOLERANCE_M = 1e-6         # m, a view's position (plan.json, poses.csv) vs the arm's FK of its joints
POSE_TOLERANCE_RAD = 1e-6       # rad, a view's orientation likewise
JOINT_TOLERANCE_RAD = 1e-9      # rad, a view's joints in plan.json vs the program's capture target
DESCRIPTION_TOLERANCE = 1e-9    # relative, plan.json's sensor description and payload vs the sensor file's
# The header prints coverage with 4 decimals and seconds with 3: their rounding on top of the tolerances.
HEADER_COVERAGE_ROUNDING = 5e-5
HEADER_SECONDS_ROUNDING = 5e-4
DEFAULT_COVERAGE_TARGET = 0.95  # `vpdrake plan`'s --coverage when neither --coverage nor --views is given


def _sha(text: Any) -> str:
    """A sha256 as printed in a check: its first 16 hex digits."""
    return f"{str(text)[:16]}..."


def _main_header(inp: VerifyInputs) -> dict[str, Any]:
    """The figures the main program file's header claims (controllers.base.header_claims)."""
    return header_claims(inp.program_files[inp.controller.program_files[0]])


def _first_difference(claimed: Any, actual: Any, key: str = "") -> str | None:
    """The first key path where plan.json's `claimed` is not `actual` (numbers to DESCRIPTION_TOLERANCE); None."""
    if isinstance(actual, dict):
        if not isinstance(claimed, dict):
            return key or "(the whole entry)"
        for k in sorted(set(actual) | set(claimed)):
            if k not in claimed or k not in actual:
                return f"{key}.{k}".lstrip(".")
            d = _first_difference(claimed[k], actual[k], f"{key}.{k}")
            if d is not None:
                return d.lstrip(".")
        return None
    if isinstance(actual, (list, tuple, np.ndarray)):
        actual = list(np.asarray(actual).tolist()) if isinstance(actual, np.ndarray) else list(actual)
        if not isinstance(claimed, (list, tuple)) or len(claimed) != len(actual):
            return key
        for n, (a, b) in enumerate(zip(claimed, actual)):
            d = _first_difference(a, b, f"{key}[{n}]")
            if d is not None:
                return d
        return None
    a, b = number(claimed), number(actual)
    if b is not None:
        return None if a is not None and abs(a - b) <= DESCRIPTION_TOLERANCE * max(1.0, abs(b)) else key
    return None if claimed == actual else key


def _part_checks(inp: VerifyInputs) -> list[Check]:
    """The part's mesh copy against plan.json's workpiece.sha256 and the program header's part sha256, its
    placement as plan.json's cell states it, and (a bundled part) against the bundled file itself."""
    from vpdrake.mesh.loading import mesh_sha256  # a file's sha256, mesh or not
    from vpdrake.mesh.workpieces import bundled_names, load_workpiece

    doc, wp = inp.doc, inp.doc["workpiece"]
    part = inp.folder / wp["source"]
    if not part.is_file():
        raise VpdrakeError(f"the part's mesh {part} is missing; copy the whole program folder or re-plan it")
    got = mesh_sha256(part)
    claims = [("plan.json's workpiece.sha256", wp["sha256"])]
    header = _main_header(inp)
    if "part_sha256" in header:
        claims.append(("the program header's part sha256", header["part_sha256"]))
    bad = [f"{what} {_sha(sha)}" for what, sha in claims if sha != got]
    if bad:
        return [Check("part mesh", False, f"{wp['source']} has sha256 {_sha(got)}, {' and '.join(bad)}: the part's "
                                          "mesh changed since the plan was made; re-plan it")]
    cell = doc["cell"]
    placed = [(f"cell.workpiece {cell.get('workpiece')!r}", cell.get("workpiece"), wp["source"]),
              (f"cell.workpiece_units {cell.get('workpiece_units')!r}", cell.get("workpiece_units"),
               wp.get("units", "m")),
              ("cell.workpiece_pose", cell.get("workpiece_pose"), wp["pose_xyzrpy"])]
    for what, value, want in placed:
        if value is not None and _first_difference(value, list(want) if isinstance(want, tuple) else want,
                                                   what) is not None:
            return [Check("part mesh", False, f"plan.json's {what} is not its workpiece entry's "
                                              f"({want!r}): the replay would place another part than the plan")]
    checks = [Check("part mesh", True, f"{wp['source']} sha256 {_sha(got)}, as plan.json's workpiece.sha256"
                                       + (" and the program header's" if len(claims) > 1 else ""))]
    name = wp.get("name")
    if name in bundled_names():
        bundled = load_workpiece(name).sha256
        if bundled == got:
            return [Check("part mesh", True, checks[0].detail + f"; the bundled part {name}'s own file")]
        checks.append(not_checked("part mesh origin", f"{wp['source']} is not the bundled {name}'s file (a mesh "
                                                      "of the cell's own of that name, or a copy edited with plan.json "
                                                      "and the program): it is checked only against them, from this "
                                                      "folder"))
    else:
        checks.append(not_checked("part mesh origin", f"{name} is no bundled part: its mesh is checked only against "
                                                      "plan.json and the program header, both from this folder"))
    return checks


def _sensor_checks(inp: VerifyInputs) -> list[Check]:
    """The sensor file against plan.json's sensor.sha256; plan.json's sensor description (the program's TCP)
    and program.payload (its set_target_payload) against what that file says."""
    from vpdrake.cell.sensor import DEFAULT_SENSOR_FILE, load_sensor_spec
    from vpdrake.cell.sensor_mount import load_payload
    from vpdrake.mesh.loading import mesh_sha256

    doc, config = inp.doc, inp.config
    sensor = inp.folder / config.sensor_file if config.sensor_file else None
    if sensor is not None and not sensor.is_file():
        raise VpdrakeError(f"the sensor file {sensor} is missing; copy the whole program folder or re-plan it")
    path = sensor if sensor is not None else DEFAULT_SENSOR_FILE
    got = mesh_sha256(path)
    want = doc["sensor"].get("sha256") if isinstance(doc["sensor"], dict) else None
    checks: list[Check] = []
    if want is not None and want != got:
        return [Check("sensor", False, f"{path.name} has sha256 {_sha(got)}, plan.json's sensor.sha256 {_sha(want)}: "
                                       "the sensor file changed since the plan was made; re-plan it")]
    spec = load_sensor_spec(path, config.sensor_mount)
    described = {k: v for k, v in doc["sensor"].items() if k not in ("source", "sha256")}
    diff = _first_difference(described, {k: v for k, v in spec.to_dict().items() if k != "source"})
    if diff is not None:
        whose = f"{path.name}'s" + (" on plan.json's cell.sensor_mount" if config.sensor_mount is not None else "")
        return [Check("sensor", False, f"plan.json's sensor.{diff} is not {whose} (the TCP and the views are "
                                       "planned with them)")]
    diff = _first_difference(doc["program"].get("payload"), load_payload(spec).to_dict())
    if diff is not None:
        return [Check("sensor", False, f"plan.json's program.payload.{diff} is not the payload of {path.name} (its "
                                       "sensor mass and bracket)")]
    checks.append(Check("sensor", True, f"{path.name}" + (f" sha256 {_sha(got)} as plan.json's" if want else "")
                        + "; plan.json's sensor description and payload are the file's"))
    if want is None:
        checks.append(not_checked("sensor file sha256", "plan.json records none (a plan of an older vpdrake)"))
    if got != mesh_sha256(DEFAULT_SENSOR_FILE):
        checks.append(not_checked("sensor file origin", f"{path.name} is not the bundled N35's file: it is checked "
                                                        "only against plan.json, from this folder"))
    return checks


def input_checks(inp: VerifyInputs) -> list[Check]:
    """The folder's copies of the plan's inputs (no Drake): the part's mesh and the sensor file."""
    return _part_checks(inp) + _sensor_checks(inp)


def _cycle_figures(timeline: Timeline, run: ProgramRun, inp: VerifyInputs) -> Check:
    """plan.json's cycle.* and the header's cycle line against the program's own timeline at speed_fraction 1."""
    own = timeline.cycle
    # v * f and a * f^2 run every move 1/f times as long; settle and capture do not scale.
    at1 = {"motion_s": own["motion_s"] * run.fraction, "settle_s": own["settle_s"], "capture_s": own["capture_s"]}
    at1 = {"total_s": sum(at1.values()), **at1}
    claims = [(f"plan.json's cycle.{k}", inp.doc["cycle"].get(k), at1[k], 0.0) for k in at1]
    header = _main_header(inp).get("cycle")
    if isinstance(header, dict):
        claims += [(f"the program header's cycle {k.removesuffix('_s')}", header[k], at1[k], HEADER_SECONDS_ROUNDING)
                   for k in at1]
    elif header is not None:
        claims.append(("the program header's cycle line", header, at1["total_s"], 0.0))
    bad = []
    for what, claimed, want, rounding in claims:
        value = number(claimed)
        if value is None or abs(value - want) > max(CYCLE_FIGURE_TOLERANCE_S, CYCLE_FIGURE_TOLERANCE * want) + rounding:
            shown = repr(claimed) if value is None else f"{value:.3f} s"
            bad.append(f"{what} {shown}, the program's own {want:.3f} s")
    tol_text = f"tolerance {1000 * CYCLE_FIGURE_TOLERANCE_S:g} ms or {100 * CYCLE_FIGURE_TOLERANCE:g} %"
    if bad:
        return Check("cycle figures", False, f"{'; '.join(bad)} ({tol_text})")
    return Check("cycle figures", True, f"plan.json's cycle.* and the header's cycle line are the program's own "
                                        f"timeline at speed_fraction 1 ({at1['total_s']:.3f} s; {tol_text})")


def _view_poses(run: ProgramRun, inp: VerifyInputs) -> Check:
    """Each view in plan.json (joints, position, quaternion) and poses.csv against the program's capture targets
    and the arm's own FK with the sensor file's mount; the view counts of plan.json, poses.csv, the header."""
    from scipy.spatial.transform import Rotation

    from vpdrake.cell.sensor import DEFAULT_SENSOR_FILE, load_sensor_spec
    from vpdrake.views.poses_csv import read_poses_csv
    from vpdrake.mesh.workpieces import pose_to_matrix

    doc, config = inp.doc, inp.config
    spec = load_sensor_spec(inp.folder / config.sensor_file if config.sensor_file else DEFAULT_SENSOR_FILE,
                            config.sensor_mount)
    robot = config.robot_model()
    X_WB = pose_to_matrix(config.robot_base_xyzrpy)
    captured = [(v, np.asarray(q, float)) for kind, q, v, _ in run.waypoints if kind == "view"]
    views = doc["views"]
    csv_path = inp.folder / "poses.csv"
    try:
        rows = read_poses_csv(csv_path) if csv_path.is_file() else None
    except (VpdrakeError, ValueError) as e:
        return Check("view poses", False, f"poses.csv cannot be read back ({str(e)[:80]})")
    header = _main_header(inp).get("views")
    counts = [("plan.json's views", len(views))] + ([("poses.csv's rows", len(rows))] if rows is not None else []) \
        + ([("the program header's views", header)] if header is not None else [])
    wrong = [f"{what} {n}" for what, n in counts if n != len(captured)]
    if wrong:
        return Check("view poses", False, f"the program captures {len(captured)} views, {', '.join(wrong)}")
    for n, (index, q) in enumerate(captured):
        v = views[n]
        if v.get("index") != n or index != n:
            return Check("view poses", False, f"plan.json's views[{n}] has index {v.get('index')!r} and the program "
                                              f"captures view {index} there; both must be {n}")
        X = X_WB @ robot.fk(q) @ spec.X_FS
        try:
            dq = float(np.max(np.abs(np.asarray(v["joints"], float) - q)))
            claimed = [("plan.json", np.asarray(v["position"], float),
                        Rotation.from_quat(np.roll(np.asarray(v["quaternion_wxyz"], float), -1)).as_matrix())]
        except (KeyError, TypeError, ValueError):
            return Check("view poses", False, f"plan.json's views[{n}] lacks numeric joints, position, quaternion_wxyz")
        if dq > JOINT_TOLERANCE_RAD:
            return Check("view poses", False, f"plan.json's views[{n}].joints are {dq:.2e} rad off the program's "
                                              "capture target")
        if rows is not None:
            claimed.append(("poses.csv", rows[n][:3, 3], rows[n][:3, :3]))
        for where, p, R in claimed:
            dp = float(np.linalg.norm(p - X[:3, 3]))
            angle = float(Rotation.from_matrix(R.T @ X[:3, :3]).magnitude())
            if dp > POSE_TOLERANCE_M or angle > POSE_TOLERANCE_RAD:
                return Check("view poses", False, f"{where}'s view {n} is {1000 * dp:.3f} mm and {angle:.2e} rad off "
                                                  f"where the program's joints put the sensor ({robot.name}'s FK, "
                                                  f"the sensor file's mount)")
    return Check("view poses", True, f"{len(captured)} views: plan.json's joints, positions and quaternions"
                                     + (" and poses.csv" if rows is not None else "") + f" are {robot.name}'s FK of "
                                     f"the program's capture targets (within {1000 * POSE_TOLERANCE_M:g} mm, "
                                     f"{POSE_TOLERANCE_RAD:g} rad)")


def unchecked_records(inp: VerifyInputs, reference_cell: CellConfig | None) -> list[Check]:
    """The lines for what the folder states that verify cannot judge from outside it, each saying why."""
    config = inp.config
    out = []
    if reference_cell is None:
        out.append(not_checked("cell", f"the cell (the arm {config.robot}, its base pose, the table, collision margin "
                                       f"{1000 * config.collision_margin_m:g} mm, motion, capture wiring) is "
                                       "plan.json's own; no cell file was given to compare it with"))
    out.append(not_checked("planning records", "candidates, planner, sequence, visibility, coverage_curve, "
                                               "timings_s, created and vpdrake_version record how the plan was made; "
                                               "the replay does not re-plan"))
    out.append(not_checked("path counts", "path.duration_s, path.waypoints and path.via_points restate cycle.motion_s "
                                          "and program.waypoints, which are checked; nothing reads them"))
    out.append(not_checked("coverage.seed_voxel", "the seed paper's voxel figure comes from noisy point clouds the "
                                                  "replay does not render"))
    drawn = [name for name in ("log.mcap", "review.html", "report.png") if (inp.folder / name).is_file()]
    if drawn:
        out.append(not_checked(", ".join(drawn), "drawn for people from the plan; verify does not read them"))
    return out


def _cell_check(config: CellConfig, reference: CellConfig) -> Check:
    """plan.json's cell against the cell file the caller gives: the arm, its base, table, margin, motion, capture."""
    from vpdrake.controllers import controller_of as _controller

    keys = ("robot", "robot_base_xyzrpy", "table", "camera_model", "collision_margin_m", "motion", "capture")
    a, b = config.to_dict(), reference.to_dict()
    for k in keys:
        d = _first_difference(a[k], b[k], k)
        if d is not None:
            return Check("cell", False, f"plan.json's cell.{d} is not the given cell file's")
    if _controller(config).name != _controller(reference).name:
        return Check("cell", False, f"plan.json's controller {_controller(config).name} is not the given cell's "
                                    f"{_controller(reference).name}")
    return Check("cell", True, f"plan.json's cell is the given cell file's ({', '.join(keys)}, controller)")


def _views_coverage_check(replayed: list[dict], doc: dict[str, Any], captures: list[int],
                          coverage: dict[str, float]) -> Check:
    """Each view's coverage after its capture (every area) and its gain, as plan.json states them, against the
    replay's (program order, cumulative)."""
    if len(replayed) != len(doc["views"]):
        return Check("coverage", False, f"the program captures {len(replayed)} views, plan.json lists "
                                        f"{len(doc['views'])}")
    for n, (r, v) in enumerate(zip(replayed, doc["views"])):
        claimed = v.get("coverage") if isinstance(v.get("coverage"), dict) else {}
        figures = [(f"coverage ({key})", claimed.get(key), r["coverage"][key]) for key in r["coverage"]
                   if key in claimed or key == "reachable"] + [("gain", v.get("gain"), r["gain"])]
        for what, c, got in figures:
            value = number(c)
            if value is None or abs(got - value) > COVERAGE_TOLERANCE:
                shown = f"{value:.4f}" if value is not None else repr(c)
                what = "coverage" if what == "coverage (reachable)" else what
                return Check("coverage", False, f"after the capture on line {captures[n]} (view {n}) {what} is "
                                                f"{got:.4f}, plan.json {shown} (tolerance {COVERAGE_TOLERANCE})")
    return Check("coverage", True, f"{coverage['reachable']:.4f} of the reachable area, plan.json "
                                   f"{doc['coverage']['reachable']:.4f}; every view's coverage and gain as plan.json "
                                   f"states them (tolerance {COVERAGE_TOLERANCE})")


# plan.json's workpiece areas and the area basis's names for them.
_AREA_KEYS = (("area_m2", "total_area"), ("inspectable_area_m2", "inspectable"),
              ("measurable_area_m2", "measurable"), ("reachable_area_m2", "reachable"))


def _coverage_figures(coverage: dict[str, float], areas: dict[str, float], inp: VerifyInputs) -> Check:
    """plan.json's coverage.* and workpiece areas and the header's coverage line against the replay's own
    measurement on its freshly built area basis."""
    doc = inp.doc
    claims = [(f"plan.json's coverage.{k}", doc["coverage"].get(k), got, COVERAGE_TOLERANCE)
              for k, got in coverage.items() if k in doc["coverage"] or k == "reachable"]
    header = _main_header(inp).get("coverage")
    if isinstance(header, dict):
        claims += [(f"the program header's coverage of the {k} area", header[k], coverage[k],
                    COVERAGE_TOLERANCE + HEADER_COVERAGE_ROUNDING) for k in header]
    elif header is not None:
        claims.append(("the program header's coverage line", header, coverage["reachable"], 0.0))
    bad = []
    # The areas first: a part edited with its sha256 shows there (the coverage follows from them).
    for key, basis_key in _AREA_KEYS:
        value, got = number(doc["workpiece"].get(key)), areas[basis_key]
        if key in doc["workpiece"] and (value is None or abs(value - got) > AREA_TOLERANCE * max(got, 1e-12)):
            shown = f"{value:.6g} m^2" if value is not None else repr(doc["workpiece"][key])
            bad.append(f"plan.json's workpiece.{key} {shown}, the replay's area basis {got:.6g} m^2")
    for what, claimed, got, tol in claims:
        value = number(claimed)
        if value is None or abs(value - got) > tol:
            shown = repr(claimed) if value is None else f"{value:.4f}"
            bad.append(f"{what} {shown}, the replay measures {got:.4f}")
    if bad:
        return Check("coverage figures", False, f"{'; '.join(bad)} (tolerance {COVERAGE_TOLERANCE} of an area; "
                                                f"areas {AREA_TOLERANCE:g} relative)")
    return Check("coverage figures", True, f"plan.json's coverage.*, its workpiece areas and the header's coverage "
                                           f"line are the replay's own (tolerance {COVERAGE_TOLERANCE}; areas "
                                           f"{AREA_TOLERANCE:g} relative)")


def _path_figures(min_clear: float, collision_free: bool, within_limits: bool, doc: dict[str, Any]) -> Check:
    """path.min_clearance_m and plan.json's verified flags against the replay's clearance, collision and joint
    position checks."""
    bad = []
    claimed = number(doc.get("path", {}).get("min_clearance_m"))
    if claimed is None or abs(claimed - min_clear) > CLEARANCE_TOLERANCE_M:
        shown = f"{1000 * claimed:.1f} mm" if claimed is not None else repr(doc.get("path", {}).get("min_clearance_m"))
        bad.append(f"plan.json's path.min_clearance_m {shown}, the replay {1000 * min_clear:.1f} mm")
    verified = doc.get("verified") if isinstance(doc.get("verified"), dict) else {}
    for key, got in (("collision_free", collision_free), ("reachable", within_limits)):
        if key in verified and verified[key] is not got:
            bad.append(f"plan.json's verified.{key} {verified[key]!r}, the replay {str(got).lower()}")
    if bad:
        return Check("path figures", False, f"{'; '.join(bad)} (clearance tolerance "
                                            f"{1000 * CLEARANCE_TOLERANCE_M:g} mm)")
    return Check("path figures", True, f"plan.json's path.min_clearance_m {1000 * claimed:.1f} mm and its verified "
                                       f"flags are the replay's (tolerance {1000 * CLEARANCE_TOLERANCE_M:g} mm)")


def coverage_target(doc: dict[str, Any], given: float | None = None) -> tuple[float | None, str]:
    """(target, where it comes from) for a plan's coverage of the reachable area; (None, why not) where no target
    binds it. The caller's target first; then plan.json's coverage.target; a plan of the fewest views reaching a
    target (planner.objective set_cover) that states none was made for `vpdrake plan`'s default."""
    if given is not None:
        return float(given), "the target verify was given"
    stated = doc["coverage"].get("target")
    if number(stated) is not None:
        return float(stated), "plan.json's coverage.target"
    if isinstance(doc.get("setup"), dict):
        return None, ("a setup of a multi-setup plan has no target of its own; verify of the whole folder checks "
                      "the union against the top plan.json's whole-surface coverage")
    objective = doc.get("planner", {}).get("objective") if isinstance(doc.get("planner"), dict) else None
    if objective == "set_cover":
        return DEFAULT_COVERAGE_TARGET, (f"`vpdrake plan`'s default {DEFAULT_COVERAGE_TARGET:g}: plan.json states no "
                                         "coverage.target for its fewest-views plan")
    return None, (f"plan.json's planner.objective is {objective!r} (views by count, `--views K`), which no coverage "
                  "target binds, and plan.json records neither a target nor K; give verify a target to check one")


def _target_check(reachable: float, doc: dict[str, Any], given: float | None) -> Check:
    """The replayed coverage of the reachable area against the coverage target the plan was made for."""
    target, source = coverage_target(doc, given)
    if target is None:
        return not_checked("coverage target", source)
    ok = reachable >= target - COVERAGE_TOLERANCE
    return Check("coverage target", ok, f"the replay measures {reachable:.4f} of the reachable area, "
                                        f"{'at least' if ok else 'below'} the target {target:g} ({source}; "
                                        f"tolerance {COVERAGE_TOLERANCE})")
