"""URScript's reader for `verify`: program.script's bytes against the program vpdrake writes for plan.json.

Checks (no Drake): the text (first differing line), every statement one vpdrake writes, movej a and v
within the cell's and the arm's limits, TCP and payload (set_target_payload with plan.json's mass,
centre of mass and inertia; never the deprecated set_payload), the targets against plan.json's waypoints,
settle and capture at every view; then the program as the controller runs it (`ProgramRun`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor_mount import Payload
from vpdrake.controllers.base import (LIMIT_SLACK, TARGET_TOLERANCE_RAD, Check, ProgramRun, number, speed_fraction,
                                      text_check)
from vpdrake.controllers.urscript.writer import SPEED_FRACTION_LINE, pose_vector, program_from_plan
from vpdrake.controllers.urscript.reader import (Program, ProgramError, Statement, program_lines, program_text_error,
                                             read_program)
from vpdrake.planning.movej import MotionParams

PROGRAM_FILE = "program.script"
JOINT_NAMES = ("base", "shoulder", "elbow", "wrist 1", "wrist 2", "wrist 3")
# What the main function of a vpdrake program may assign and call.
_VARIABLES = ("speed_fraction", "speed", "accel", "settle")
_CALLS = ("set_tcp", "set_target_payload", "capture")
# URScript's deprecated payload calls: set_target_payload replaces them (and carries the inertia).
_DEPRECATED_PAYLOAD = ("set_payload", "set_payload_mass", "set_payload_cog")


def _statements_check(prog: Program, expected: Program) -> Check:
    """Every statement is one vpdrake writes; the nested functions are the cell's capture handshake."""
    bad = [s for s in prog.top_level_other]
    for s in prog.statements:
        if s.kind == "other" or (s.kind == "assign" and s.name not in _VARIABLES) or \
                (s.kind == "call" and s.name not in _CALLS):
            bad.append(s)
    if bad:
        s = min(bad, key=lambda s: s.line)
        return Check("statements", False, f"line {s.line}: {s.text[:70]!r} is not a statement vpdrake writes "
                                          f"({len(bad)} such line(s))")
    if set(prog.functions) != set(expected.functions):
        return Check("statements", False, f"functions {sorted(prog.functions)} differ from the cell's capture "
                                          f"handshake's {sorted(expected.functions)}")
    for name, body in prog.functions.items():
        for (n, a), (_, b) in zip(body, expected.functions[name]):
            if a != b:
                return Check("statements", False, f"line {n}: {name}() reads {a[:60]!r}, the cell's capture "
                                                  f"handshake {b[:60]!r}")
        if len(body) != len(expected.functions[name]):
            return Check("statements", False, f"line {body[0][0]}: {name}() has {len(body)} lines, the cell's "
                                              f"capture handshake {len(expected.functions[name])}")
    return Check("statements", True, f"{len(prog.statements)} statements, all of kinds vpdrake writes")


def _motion_check(prog: Program, config: CellConfig) -> tuple[Check, MotionParams | None]:
    """Every movej's a and v: numbers, equal across moves, within the cell's motion limits and the arm's own."""
    m = config.motion
    robot = config.robot_model()
    v_joint, a_joint = float(np.min(robot.v_max)), float(np.min(robot.a_max))
    assigned = {s.name: s.line for s in prog.statements if s.kind == "assign"}

    def source(s: Statement, key: str) -> str:
        # Name the line that set the variable a movej argument reads, where the excess was typed.
        var = re.search(rf"\b{key}=([A-Za-z_]\w*)", s.text)
        return f" ({key}={var.group(1)}, set on line {assigned[var.group(1)]})" if var and var.group(1) in assigned else ""

    values = set()
    for s in prog.moves:
        a, v, r = (number(s.kwargs.get(k)) for k in ("a", "v", "r"))
        if a is None or v is None or set(s.kwargs) - {"a", "v", "r"} or ("r" in s.kwargs and r is None):
            return Check("speed and acceleration", False, f"line {s.line}: movej needs numeric a= and v= "
                                                          f"(and only r= besides), got {s.text[:60]!r}"), None
        if not (0 < v <= m.speed * (1 + LIMIT_SLACK) and v <= v_joint * (1 + LIMIT_SLACK)):
            return Check("speed and acceleration", False, f"line {s.line}: movej v = {v:g} rad/s{source(s, 'v')}, "
                                                          f"the cell allows 0 < v <= {min(m.speed, v_joint):g}"), None
        if not (0 < a <= m.accel * (1 + LIMIT_SLACK) and a <= a_joint * (1 + LIMIT_SLACK)):
            return Check("speed and acceleration", False, f"line {s.line}: movej a = {a:g} rad/s^2{source(s, 'a')}, "
                                                          f"the cell allows 0 < a <= {min(m.accel, a_joint):g} "
                                                          f"({robot.name}'s limit {a_joint:g})"), None
        if r is not None and not 0 <= r <= m.blend_m * (1 + LIMIT_SLACK):
            return Check("speed and acceleration", False, f"line {s.line}: movej r = {r:g} m, the cell blends "
                                                          f"with 0 <= r <= {m.blend_m:g}"), None
        values.add((a, v))
    if len(values) != 1:
        return Check("speed and acceleration", False, f"the moves use {len(values)} different (a, v); "
                                                      "vpdrake writes one for all"), None
    a, v = values.pop()
    settles = {float(s.args[0]) for s in prog.statements if s.kind == "sleep" and number(s.args[0]) is not None}
    settle = settles.pop() if len(settles) == 1 else m.settle_s
    params = MotionParams(speed=v, accel=a, settle_s=settle, capture_s=m.capture_s, blend_m=m.blend_m,
                          reach_m=robot.reach_m)
    return Check("speed and acceleration", True, f"v = {v:g} rad/s, a = {a:g} rad/s^2 on {len(prog.moves)} moves "
                                                 f"(cell limits {m.speed:g}, {m.accel:g})"), params


def _payload_error(s: Statement, doc: dict[str, Any]) -> str | None:
    """Why a set_target_payload call is not plan.json's payload (None when it is): mass, cog, inertia to 1e-9."""
    pay = Payload.from_dict(doc["program"]["payload"])
    if len(s.args) != 3 or s.kwargs:
        return "set_target_payload(m, [cx, cy, cz], [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]) with no other arguments"
    m, cog, inertia = s.args
    if number(m) is None or abs(float(m) - pay.mass_kg) > 1e-9:
        return f"mass {m!r} kg, plan.json's {pay.mass_kg:.9g}"
    try:
        cog_ok = np.allclose(np.asarray(cog, float), pay.cog_F, rtol=0, atol=1e-9)
    except (TypeError, ValueError):
        cog_ok = False
    if not (isinstance(cog, list) and len(cog) == 3 and cog_ok):
        return "centre of mass is not plan.json's cog_m"
    want = np.asarray(pay.inertia_vector())
    try:
        got = np.asarray(inertia, dtype=float)
    except (TypeError, ValueError):
        got = np.zeros(0)
    if not (isinstance(inertia, list) and got.shape == (6,)):
        return "the inertia needs 6 numbers [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]"
    k = int(np.argmax(np.abs(got - want)))
    if abs(got[k] - want[k]) > 1e-9:
        name = ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")[k]
        return f"inertia {name} = {got[k]:.9g} kg m^2, plan.json's {want[k]:.9g}"
    return None


def _tcp_payload_check(prog: Program, doc: dict[str, Any]) -> Check:
    """set_tcp and set_target_payload once each, before the first move, with plan.json's sensor mount and payload
    (mass, centre of mass and inertia to 1e-9); the deprecated set_payload calls are refused."""
    first_move = prog.moves[0].line if prog.moves else math.inf
    tcp_ref = pose_vector(np.asarray(doc["sensor"]["X_FS"], dtype=float))
    old = [s for s in prog.statements if s.name in _DEPRECATED_PAYLOAD]
    if old:
        return Check("tcp and payload", False, f"line {old[0].line}: {old[0].name} is deprecated and carries no "
                                               "inertia; vpdrake writes set_target_payload(m, cog, inertia)")
    for name in ("set_tcp", "set_target_payload"):
        calls = [s for s in prog.statements if s.kind == "call" and s.name == name]
        if len(calls) != 1 or calls[0].line > first_move:
            return Check("tcp and payload", False, f"{name} must appear once before the first movej, found "
                                                   f"{len(calls)} at lines {[s.line for s in calls]}")
        s = calls[0]
        if name == "set_tcp":
            try:
                kind, values = s.args[0]
                ok = kind == "pose" and np.allclose(values, tcp_ref, rtol=0, atol=1e-9)
            except (TypeError, ValueError, IndexError):
                ok = False
            if not ok:
                return Check("tcp and payload", False, f"line {s.line}: {s.text[:70]!r} is not plan.json's "
                                                       "sensor mount")
        else:
            why = _payload_error(s, doc)
            if why is not None:
                return Check("tcp and payload", False, f"line {s.line}: {s.text[:50]!r}... is not plan.json's "
                                                       f"payload: {why}")
    return Check("tcp and payload", True, "set_tcp is plan.json's sensor mount, set_target_payload its payload "
                                          "(mass, centre of mass, inertia)")


def _sequence(prog: Program) -> list[tuple[Statement, Statement | None, Statement | None]]:
    """Each movej with the sleep and capture call that directly follow it (None where absent)."""
    body = prog.statements
    out = []
    for i, s in enumerate(body):
        if s.kind != "movej":
            continue
        nxt = body[i + 1] if i + 1 < len(body) else None
        nxt2 = body[i + 2] if i + 2 < len(body) else None
        sleep = nxt if nxt is not None and nxt.kind == "sleep" else None
        cap_at = nxt2 if sleep is not None else nxt
        cap = cap_at if cap_at is not None and cap_at.kind == "call" and cap_at.name == "capture" else None
        out.append((s, sleep, cap))
    return out


def _targets_check(prog: Program, doc: dict[str, Any], config: CellConfig) -> Check:
    """The movej targets are plan.json's waypoints in order; each view settles then captures its index."""
    waypoints = doc["program"]["waypoints"]
    seq = _sequence(prog)
    if len(seq) != len(waypoints):
        return Check("targets, settle and capture", False, f"the program has {len(seq)} movej targets, plan.json "
                                                           f"{len(waypoints)} waypoints")
    for k, ((move, sleep, cap), w) in enumerate(zip(seq, waypoints)):
        what = f"view {w['view']}" if w["kind"] == "view" else w["kind"]
        dq = move.q - np.asarray(w["joints"], dtype=float)
        j = int(np.argmax(np.abs(dq)))
        if abs(dq[j]) > TARGET_TOLERANCE_RAD:
            return Check("targets, settle and capture", False, f"line {move.line}: movej target is {dq[j]:+.4f} rad "
                                                               f"off plan.json's waypoint {k} ({what}) on the "
                                                               f"{JOINT_NAMES[j]} joint")
        if w["kind"] == "view":
            settle = number(sleep.args[0]) if sleep is not None and len(sleep.args) == 1 else None
            if settle is None or settle < config.motion.settle_s * (1 - LIMIT_SLACK):
                return Check("targets, settle and capture", False, f"line {move.line}: {what} is not followed by "
                                                                   f"sleep(settle) of at least "
                                                                   f"{config.motion.settle_s:g} s")
            if cap is None or list(cap.args) != [w["view"]]:
                return Check("targets, settle and capture", False, f"line {move.line}: {what} is not followed "
                                                                   f"by capture({w['view']})")
        elif sleep is not None or cap is not None:
            extra = sleep or cap
            return Check("targets, settle and capture", False, f"line {extra.line}: {extra.text[:40]!r} after a "
                                                               f"{what} target (only views settle and capture)")
    captures = [s for s in prog.statements if s.kind == "call" and s.name == "capture"]
    sleeps = [s for s in prog.statements if s.kind == "sleep"]
    views = [w for w in waypoints if w["kind"] == "view"]
    if len(captures) != len(views) or len(sleeps) != len(views):
        return Check("targets, settle and capture", False, f"{len(captures)} captures and {len(sleeps)} sleeps for "
                                                           f"{len(views)} views")
    return Check("targets, settle and capture", True, f"{len(seq)} targets as in plan.json; each of the "
                                                      f"{len(views)} views settles and captures")


def _run(prog: Program, params: MotionParams, fraction: float) -> ProgramRun:
    """The program's own run: its movej targets, a, v and r (blends), its settle sleep, the cell's capture time."""
    seq = _sequence(prog)
    wps, lines = [], []
    for k, (move, sleep, cap) in enumerate(seq):
        kind = "home" if k in (0, len(seq) - 1) else ("view" if cap is not None else "via")
        wps.append((kind, move.q, int(cap.args[0]) if cap is not None else None, number(move.kwargs.get("r")) or 0.0))
        lines.append((move.line, sleep.line if sleep is not None else None, cap.line if cap is not None else None))
    return ProgramRun(wps, params, lines, fraction, PROGRAM_FILE)


def read_urscript(files: Mapping[str, bytes], doc: Mapping[str, Any], plan_text: str,
                  config: CellConfig) -> tuple[list[Check], ProgramRun | None]:
    """program.script's checks and, where they all pass, the program as the controller runs it."""
    data = files[PROGRAM_FILE]
    error = program_text_error(data)
    if error is not None:
        # The controller would run other lines than any reader that splits them elsewhere: nothing to compare.
        return [Check("program text", False, f"{PROGRAM_FILE} line {error.line}: {error.reason}")], None
    found = program_lines(data)
    fraction = speed_fraction(found, SPEED_FRACTION_LINE)
    expected_text = program_from_plan(doc, plan_text, speed_fraction=fraction)
    checks = [text_check(found, expected_text.split("\n")[:-1], fraction)]
    try:
        prog = read_program(data)
    except ProgramError as e:
        return checks + [Check("program structure", False, str(e))], None
    expected = read_program(expected_text)
    checks.append(_statements_check(prog, expected))
    motion, params = _motion_check(prog, config)
    checks += [motion, _tcp_payload_check(prog, doc), _targets_check(prog, doc, config)]
    if not all(c.ok for c in checks[1:]) or params is None:
        return checks, None
    return checks, _run(prog, params, fraction)


TURN_LINE = re.compile(r"^  turn_table\((?P<angle>-?[0-9]+\.[0-9]+)\)(?:  #.*)?$")


def read_turns(files: Mapping[str, bytes]) -> list[tuple[int, float]]:
    """(line, angle deg) of every turntable command in program.script, in program order (the controller's lines)."""
    return [(n, float(m.group("angle"))) for n, line in enumerate(program_lines(files[PROGRAM_FILE]), start=1)
            if (m := TURN_LINE.match(line))]
