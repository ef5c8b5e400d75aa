"""`vpdrake verify` as a gate: the program must be exactly what vpdrake writes for its plan.json, and must do
what the plan says when the controller runs it.

Static checks (no Drake), by the cell's controller plug-in (vpdrake.controllers): the program's bytes
against the program regenerated from plan.json (first differing line), every statement one vpdrake
writes, speed and acceleration within the cell's and the arm's limits, TCP and payload, the move
targets against plan.json's waypoints, settle and capture at every view. Here: the stated timing
against the arm's own limits, and the cycle time of the program's own moves and waits against
plan.json's. Then, only for a program that passed them, the replay: its timeline
(vpdrake.planning.movej) sampled every 10 ms in the Drake cell (collision with the cell's margin,
clearance, joint position and velocity limits) and coverage re-rendered at every capture pose.

plan.json is not trusted as the reference (#32): regenerating the program from an edited plan.json makes
the text check pass, so every figure the folder claims is judged against what does not come from it. The
folder's inputs: the part's mesh copy against plan.json's and the header's sha256 (and the bundled part's
file), the sensor file against its sha256, plan.json's sensor description and payload against that file.
The program's own timeline: plan.json's cycle.* and the header's cycle line; the arm's own FK: every view's
joints and pose and poses.csv. The replay's own measurement, on its freshly built area basis: plan.json's
coverage.*, each view's coverage and gain, the workpiece's areas, path.min_clearance_m and the verified
flags, the header's coverage line, and the coverage target the plan was made for (the caller's, plan.json's
coverage.target, or `vpdrake plan`'s default 0.95 for a plan of the fewest views). Each within a stated
tolerance. What cannot be judged so (the cell itself, records of how the plan was made, the seed's voxel
figure, a user's own mesh or sensor file) is its own "not checked: why" line (controllers.base.not_checked).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.controllers import Check, ProgramRun
from vpdrake.controllers.base import LIMIT_SLACK, is_not_checked, segment_lines
from vpdrake.planning.movej import CAPTURE, MotionParams, Timeline, program_timeline
from vpdrake.planning.claims import (CYCLE_TOLERANCE, _cell_check, _coverage_figures, _cycle_figures, _path_figures,
                                     _target_check, _view_poses, _views_coverage_check, input_checks,
                                     unchecked_records)
from vpdrake.planning.claims import coverage_target as coverage_target  # verify's API (test_verify_world)
from vpdrake.planning.verify_inputs import VerifyInputs, load_inputs  # noqa: F401 (verify's API)
from vpdrake.util.errors import VpdrakeError

REPLAY_DT_S = 0.01              # the replay samples the timeline this often
# Finite differences over REPLAY_DT_S never exceed the profile's peak speed; this covers float error.
VELOCITY_SLACK = 1e-6

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class Verification:
    """All checks and the replay's figures (None where the replay did not run)."""

    checks: list[Check]
    replayed: bool
    cycle_s: float | None = None
    coverage: dict[str, float] | None = None
    min_clearance_m: float | None = None
    joint_limit_margin_rad: float | None = None
    peak_velocity_fraction: float | None = None
    covered: np.ndarray | None = field(default=None, repr=False)  # (n,) samples the replay measured
    # Per captured view, in program order: the replay's gain and cumulative coverage (None: not replayed).
    views: list[dict[str, Any]] | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def not_checked(self) -> list[str]:
        """One line per figure verify could not judge against anything outside the folder, and why."""
        return [f"{c.name}: {c.detail}" for c in self.checks if is_not_checked(c)]

    @property
    def problems(self) -> list[str]:
        """One line per failed check."""
        return [f"{c.name}: {c.detail}" for c in self.checks if not c.ok]

    def to_json(self) -> dict[str, Any]:
        return {"ok": self.ok, "problems": self.problems, "not_checked": self.not_checked, "replayed": self.replayed,
                "checks": [{"name": c.name, "ok": c.ok, "detail": c.detail} for c in self.checks],
                "cycle_s": self.cycle_s, "coverage": self.coverage, "min_clearance_m": self.min_clearance_m,
                "joint_limit_margin_rad": self.joint_limit_margin_rad,
                "peak_velocity_fraction": self.peak_velocity_fraction, "views": self.views}


def _cycle_check(timeline: Timeline, doc: dict[str, Any], fraction: float) -> Check:
    """The program's cycle (its own moves and waits) against plan.json's, scaled for speed_fraction."""
    plan = doc["cycle"]
    # v * f and a * f^2 run every move's profile 1/f times as long; settle and capture do not scale.
    expected = plan["motion_s"] / fraction + plan["settle_s"] + plan["capture_s"]
    got = timeline.total_s
    ok = bool(abs(got - expected) <= CYCLE_TOLERANCE * expected)  # a numpy bool would not go into --json
    return Check("cycle time", ok, f"{got:.3f} s by the program's own moves and waits, plan.json "
                                   f"{expected:.3f} s (tolerance {100 * CYCLE_TOLERANCE:g} %)")


def _limits_check(params: MotionParams, config: CellConfig) -> Check:
    """The timing the program states against the arm's own limits (robot.yaml), never above them."""
    robot = config.robot_model()
    if params.synchronised:
        pairs = [("speed", params.joint_speed, robot.v_max, "rad/s"), ("acceleration", params.joint_accel,
                                                                      robot.a_max, "rad/s^2")]
        for what, got, limit, unit in pairs:
            for j, (g, lim) in enumerate(zip(got, limit)):
                if g > lim * (1 + LIMIT_SLACK):
                    return Check("arm limits", False, f"joint {j + 1} {what} {g:g} {unit} exceeds {robot.name}'s "
                                                      f"{lim:g} {unit}")
        return Check("arm limits", True, f"every joint's speed and acceleration within {robot.name}'s limits")
    v_lim, a_lim = float(min(robot.v_max)), float(min(robot.a_max))
    if params.speed > v_lim * (1 + LIMIT_SLACK) or params.accel > a_lim * (1 + LIMIT_SLACK):
        return Check("arm limits", False, f"v = {params.speed:g} rad/s, a = {params.accel:g} rad/s^2 exceed "
                                          f"{robot.name}'s {v_lim:g} rad/s, {a_lim:g} rad/s^2")
    return Check("arm limits", True, f"v, a within {robot.name}'s {v_lim:g} rad/s, {a_lim:g} rad/s^2")


def static_checks(inp: VerifyInputs) -> tuple[list[Check], ProgramRun | None, Timeline | None]:
    """The checks that need no Drake; the program's run and timeline when the program's own checks pass.

    The folder's inputs (part mesh, sensor file) and, for a program that reads, its figures (cycle, view poses)
    are checked too; they do not stop the replay, which measures the folder as it is."""
    checks, run = inp.controller.read_program(inp.program_files, inp.doc, inp.plan_text, inp.config)
    if run is None or not all(c.ok for c in checks):
        return checks + input_checks(inp), None, None
    checks.append(_limits_check(run.params, inp.config))
    try:
        timeline = program_timeline(run.waypoints, run.params)
    except ValueError as e:
        # movej.py blends only at via-points; a program blending at a view or home has no timeline to compare.
        return checks + [Check("cycle time", False, f"no timeline for this program: {e}")] + input_checks(inp), \
            None, None
    checks.append(_cycle_check(timeline, inp.doc, run.fraction))
    program_ok = all(c.ok for c in checks)
    checks += input_checks(inp) + [_cycle_figures(timeline, run, inp), _view_poses(run, inp)]
    return checks, (run if program_ok else None), timeline


def _where(t: float, timeline: Timeline, seg_lines: list[int]) -> str:
    """'t = 3.21 s, line 40' for a time on the timeline."""
    starts = np.array([s.t0 for s in timeline.segments])
    k = int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1))
    return f"t = {t:.2f} s, line {seg_lines[k]} ({timeline.segments[k].kind})"


def replay(inp: VerifyInputs, run: ProgramRun, timeline: Timeline, progress: Progress | None = None,
           coverage_target: float | None = None) -> Verification:
    """Run the program's timeline in the Drake cell: collisions, clearance, joint limits, coverage at the captures;
    then every figure the folder claims against the replay's own measurement, and the coverage target."""
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.planning.pipeline import CANDIDATE_SETS, prepare, replay_views

    doc, config = inp.doc, inp.config
    wp = doc["workpiece"]
    # Relative paths are the folder's own copies (absolute ones: plans of older versions). The copies are
    # checked against plan.json by input_checks; the replay measures them as they are.
    part = inp.folder / wp["source"]
    if not part.is_file():
        raise VpdrakeError(f"the part's mesh {part} is missing; copy the whole program folder or re-plan it")
    workpiece = load_workpiece(part, units=wp.get("units", "m"), pose=wp["pose_xyzrpy"],
                               table_z=config.table.top_z)
    sensor = inp.folder / config.sensor_file if config.sensor_file else None
    if sensor is not None and not sensor.is_file():
        raise VpdrakeError(f"the sensor file {sensor} is missing; copy the whole program folder or re-plan it")
    spec = load_sensor_spec(sensor, config.sensor_mount)
    # Verification needs the area basis, which is the same whatever set planned (reference and surface
    # views); a policy's views are not regenerated: the replay takes the program's own joints.
    name = doc["candidates"]["set"]
    samples = None
    if isinstance(doc.get("setup"), dict):
        # A setup of a multi-setup plan measures the part's own samples placed in this setup (vpdrake.setups).
        from vpdrake.setups.multi import part_samples, placed_samples
        from vpdrake.setups.turntable import support_z

        samples = placed_samples(part_samples(workpiece), workpiece.X_WP(), support_z(config))
    prep = prepare(config, workpiece, spec, name if name in CANDIDATE_SETS else "surface", progress,
                   samples=samples)
    seg_lines = segment_lines(run, [seg.kind for seg in timeline.segments])
    t, Q = timeline.sample(REPLAY_DT_S)
    checks: list[Check] = []

    robot = config.robot_model()
    lo, hi = robot.lower, robot.upper
    margins = np.minimum(Q - lo, hi - Q)
    i = int(np.argmin(margins.min(axis=1)))
    margin = float(margins[i].min())
    checks.append(Check("joint positions", margin >= 0,
                        f"smallest margin to a joint limit {margin:.4f} rad"
                        + ("" if margin >= 0 else f" ({robot.joint_names[int(np.argmin(margins[i]))]} at "
                                                  f"{_where(t[i], timeline, seg_lines)})")))
    dt = np.diff(t)
    keep = dt > 1e-12
    frac = np.abs(np.diff(Q, axis=0)[keep] / dt[keep, None]) / np.asarray(robot.v_max)
    peak = float(frac.max()) if frac.size else 0.0
    k = int(np.argmax(frac.max(axis=1))) if frac.size else 0
    checks.append(Check("joint velocities", peak <= 1 + VELOCITY_SLACK,
                        f"peak {100 * peak:.1f} % of a joint's speed limit"
                        + ("" if peak <= 1 + VELOCITY_SLACK else f" at {_where(t[keep][k], timeline, seg_lines)}")))

    clearance = np.empty(len(Q))
    first_hit = None
    for n, q in enumerate(Q):
        clearance[n] = prep.checker.clearance(q)
        if first_hit is None and not prep.checker.is_free(q):
            first_hit = n
        if progress and n % 100 == 0:
            progress("replay", n, len(Q))
    if progress:
        progress("replay", len(Q), len(Q))
    min_clear = float(clearance.min())
    checks.append(Check("collisions", first_hit is None,
                        f"{len(Q)} samples every {1000 * REPLAY_DT_S:g} ms, clearance >= {1000 * min_clear:.1f} mm "
                        f"(cell margin {1000 * config.collision_margin_m:g} mm)"
                        + ("" if first_hit is None else
                           f"; within the margin at {_where(t[first_hit], timeline, seg_lines)}")))

    q_capture = timeline.position(np.array(timeline.capture_times)).reshape(-1, robot.dof)
    renders = (lambda d, n: progress("coverage", d, n)) if progress else None
    if progress:
        progress("coverage", 0, len(q_capture))
    replayed, covered, _ = replay_views(prep.engine, prep.basis, q_capture, renders)
    coverage = prep.basis.coverage(covered)
    captures = [seg_lines[n] for n, s in enumerate(timeline.segments) if s.kind == CAPTURE]
    checks.append(_views_coverage_check(replayed, doc, captures, coverage))
    checks.append(_coverage_figures(coverage, prep.basis.areas_m2(), inp))
    checks.append(_path_figures(min_clear, first_hit is None, margin >= 0, doc))
    checks.append(_target_check(coverage["reachable"], doc, coverage_target))
    views = [{"gain": r["gain"], "coverage": r["coverage"]} for r in replayed]
    return Verification(checks, True, timeline.total_s, coverage, min_clear, margin, peak, covered, views)


def verify_program(program: str | Path, progress: Progress | None = None, *, coverage_target: float | None = None,
                   cell: CellConfig | None = None) -> tuple[Verification, dict[str, Any]]:
    """Check the program against its plan.json, then replay it; returns the verdict and plan.json.

    `coverage_target`: the fraction of the reachable area the plan must cover (default: plan.json's
    coverage.target, else `vpdrake plan`'s 0.95 for a fewest-views plan); `cell`: the cell the program is for,
    compared with plan.json's. Both come from outside the folder: without them those figures are plan.json's own.
    """
    inp = load_inputs(program)
    checks, run, timeline = static_checks(inp)
    if cell is not None:
        checks.append(_cell_check(inp.config, cell))
    unchecked = unchecked_records(inp, cell)
    if run is None or timeline is None:
        # A program that is not the planned one is rejected as it stands; replaying it proves nothing.
        return Verification(checks + unchecked, False, timeline.total_s if timeline else None), inp.doc
    result = replay(inp, run, timeline, progress, coverage_target)
    return Verification(checks + result.checks + unchecked, True, result.cycle_s, result.coverage,
                        result.min_clearance_m, result.joint_limit_margin_rad, result.peak_velocity_fraction,
                        result.covered, result.views), inp.doc
