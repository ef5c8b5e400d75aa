"""RAPID's reader for `verify`: program.mod's bytes against the module vpdrake writes for plan.json.

Checks (no Drake): the bytes (the URScript grammar), the text against the regenerated module (first
differing line; only speed_fraction's value may differ), every statement and declaration one
vpdrake writes (PROC main, the capture procedure, the module data), VelSet 100 and AccSet (the cell's
acceleration in percent of the axes' maxima, at most 100, times speed_fraction squared), every
timed MoveAbsJ's \\T against the synchronised time of the program's own targets at the cell's
per-axis limits, zone fine everywhere, the tooldata against plan.json's sensor mount and payload
(the inertia rebuilt from ix, iy, iz about aom), every target (its jointtarget) against plan.json's
waypoints, a settle WaitTime \\InPos and the capture at every view; then the program as the
controller runs it (`ProgramRun`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor_mount import Payload
from vpdrake.controllers.base import (LIMIT_SLACK, TARGET_TOLERANCE_RAD, Check, ProgramRun, number, speed_fraction,
                                      text_check)
from vpdrake.controllers.rapid.reader import Module, Statement, evaluate, read_module
from vpdrake.controllers.rapid.writer import (APPROACH_NAME, CAPTURE_NAME, MAIN_FILE, MODULE, NO_AXIS, RAMP,
                                              SEVENTH_AXIS, TOOL_NAME, VELSET, accel_percent, rapid_from_plan)
from vpdrake.controllers.urscript.reader import ProgramError, program_lines, program_text_error
from vpdrake.planning.movej import MotionParams, move_time

SPEED_FRACTION_LINE = re.compile(r"^  CONST num speed_fraction := (?P<value>[0-9.]+);(?:  !.*)?$")
SF = "SPEED_FRACTION"
AXES = ("rax_1", "rax_2", "rax_3", "rax_4", "rax_5", "rax_6")


def axis_names(dof: int) -> tuple[str, ...]:
    """RAPID's name of each chain joint: a 7-axis arm's seventh (the chain's third) is eax_a."""
    return AXES if dof == 6 else AXES[:SEVENTH_AXIS] + ("eax_a",) + AXES[SEVENTH_AXIS:]
TIME_TOLERANCE_S = 1e-9         # \T is printed with 12 decimals
TEXT, STATEMENTS, MOTION = "program text", "statements", "speed and acceleration"
TOOL, TARGETS = "tool and load", "targets, settle and capture"


def _value(expr, names: dict[str, float]) -> float | None:
    """An expression's value, or None where it names an unknown variable or divides by zero."""
    try:
        return evaluate(expr, names)
    except (KeyError, ZeroDivisionError):
        return None


def _statements_check(mod: Module, expected: Module) -> Check:
    """Every statement and declaration is one vpdrake writes; the other procedures are the cell's handshake."""
    if mod.name != MODULE.upper():
        return Check(STATEMENTS, False, f"the module is {mod.name}; vpdrake writes MODULE {MODULE}")
    bad = list(mod.other) + [s for s in mod.statements if s.kind == "other" or
                             (s.kind == "call" and s.name != CAPTURE_NAME.upper())]
    if bad:
        s = min(bad, key=lambda s: s.line)
        return Check(STATEMENTS, False, f"line {s.line}: {s.text[:70]!r} is not a statement vpdrake writes "
                                        f"({len(bad)} such line(s))")
    for d in mod.declarations.values():
        e = expected.declarations.get(d.name)
        if e is None or (e.storage, e.type) != (d.storage, d.type):
            return Check(STATEMENTS, False, f"line {d.line}: {d.storage} {d.type} {d.label} is not a declaration "
                                            "vpdrake writes for this plan")
    missing = sorted(set(expected.declarations) - set(mod.declarations))
    if missing:
        return Check(STATEMENTS, False, f"the module lacks the declaration(s) {', '.join(missing)}")
    if set(mod.procedures) != set(expected.procedures):
        return Check(STATEMENTS, False, f"procedures {sorted(mod.procedures)} differ from the cell's capture "
                                        f"handshake's {sorted(expected.procedures)}")
    for key, body in mod.procedures.items():
        want = expected.procedures[key]
        name = body[0][1].split("(")[0].split()[-1]
        for (n, a), (_, b) in zip(body, want):
            if a != b:
                return Check(STATEMENTS, False, f"line {n}: {name} reads {a[:60]!r}, the cell's capture handshake "
                                                f"{b[:60]!r}")
        if len(body) != len(want):
            return Check(STATEMENTS, False, f"line {body[0][0]}: {name} has {len(body)} lines, the cell's capture "
                                            f"handshake {len(want)}")
    return Check(STATEMENTS, True, f"{len(mod.statements)} statements and {len(mod.declarations)} declarations, all "
                                   "of kinds vpdrake writes")


def _target(mod: Module, move: Statement, dof: int = 6) -> tuple[np.ndarray | None, str]:
    """A MoveAbsJ's joints (dof,) rad from its CONST jointtarget (a 7-axis arm's seventh in eax_a), or None and
    why not."""
    d = mod.declarations.get(move.name)
    v = d.value if d is not None else None
    seventh = dof == 7
    ok = (d is not None and d.type == "JOINTTARGET" and isinstance(v, list) and len(v) == 2 and
          all(isinstance(p, list) and len(p) == 6 for p in v) and all(number(x) is not None for x in v[0]) and
          all(x == NO_AXIS for x in v[1][seventh:]) and
          (not seventh or (number(v[1][0]) is not None and v[1][0] != NO_AXIS)))
    if not ok:
        where = f"line {d.line}: {d.label}" if d is not None else f"line {move.line}: MoveAbsJ {move.label}"
        if seventh:
            return None, (f"{where} needs a jointtarget [[6 angles in degrees],[the seventh joint's angle, 9E9 x 5]] "
                          "(eax_a: the arm's third joint)")
        return None, f"{where} needs a jointtarget [[6 angles in degrees],[9E9 x 6]] (no external axes)"
    deg = np.asarray(v[0], dtype=float)
    if seventh:
        deg = np.insert(deg, SEVENTH_AXIS, float(v[1][0]))
    return np.radians(deg), ""


def _setup(mod: Module, kind: str) -> tuple[Statement | None, str]:
    found = [s for s in mod.statements if s.kind == kind]
    first = mod.moves[0].line if mod.moves else math.inf
    if len(found) != 1 or found[0].line > first:
        return None, (f"{kind.capitalize()} must appear once before the first MoveAbsJ, found {len(found)} at lines "
                      f"{[s.line for s in found]}")
    return found[0], ""


def _motion_check(mod: Module, config: CellConfig) -> tuple[Check, MotionParams | None]:
    """speed_fraction in (0, 1]; VelSet 100, 5000; AccSet the cell's percent * speed_fraction^2, 100; every move
    after the first timed at its synchronised time / speed_fraction, zone fine, the vpdrake tool."""
    from vpdrake.controllers.rapid import motion_params

    d = mod.declarations.get(SF)
    f = number(d.value) if d is not None and d.storage == "CONST" and d.type == "NUM" else None
    if f is None or not (math.isfinite(f) and 0 < f <= 1):
        return Check(MOTION, False, f"line {d.line if d else 1}: speed_fraction must be a CONST num, "
                                    "0 < speed_fraction <= 1"), None
    names = {SF: f}
    cell = motion_params(config)
    vel, why = _setup(mod, "velset")
    if vel is None:
        return Check(MOTION, False, why), None
    if tuple(_value(e, names) for e in vel.value) != VELSET:
        return Check(MOTION, False, f"line {vel.line}: {vel.text[:40]!r}; vpdrake sets VelSet {VELSET[0]:g}, "
                                    f"{VELSET[1]:g} (an override would scale every timed move)"), None
    acc, why = _setup(mod, "accset")
    if acc is None:
        return Check(MOTION, False, why), None
    want = accel_percent(cell, config)
    form = [x for _, x in acc.value[0][1:]] == [SF, SF] and all(op == "*" for op, _ in acc.value[0])
    p = number(acc.value[0][0][1])
    if not form or p is None or not 0 < p <= 100 or abs(p - want) > 1e-9 or _value(acc.value[1], names) != RAMP:
        return Check(MOTION, False, f"line {acc.line}: {acc.text[:50]!r}; the cell's motion.accel is {want:.6g} % of "
                                    f"the axes' maxima (at most 100), times speed_fraction squared, Ramp "
                                    f"{RAMP:g}"), None
    prev = None
    for k, s in enumerate(mod.moves):
        v = s.value
        if v["zone"] != "FINE" or v["tool"] != TOOL_NAME.upper() or v["speed"] != APPROACH_NAME.upper():
            return Check(MOTION, False, f"line {s.line}: MoveAbsJ needs {APPROACH_NAME}, zone fine (the synchronised "
                                        f"profile does not blend) and {TOOL_NAME}"), None
        q, _ = _target(mod, s, config.robot_model().dof)
        if q is None:
            return Check(MOTION, False, f"line {s.line}: MoveAbsJ {s.label} has no readable jointtarget"), None
        t_want = move_time(prev, q, cell) if prev is not None else 0.0
        prev = q
        if v["t"] is None and t_want == 0.0:
            continue
        form = v["t"] is not None and len(v["t"]) == 2 and v["t"][1] == ("/", SF) and number(v["t"][0][1]) is not None
        if not form or abs(v["t"][0][1] - t_want) > TIME_TOLERANCE_S:
            got = f"\\T {v['t'][0][1]:.6f} s" if form else "no \\T:=T / speed_fraction"
            return Check(MOTION, False, f"line {s.line}: MoveAbsJ {s.label} has {got}; its synchronised time at the "
                                        f"cell's per-axis limits is {t_want:.6f} s"
                                        + (" (the first move, to home, is untimed)" if k == 0 else "")), None
    waits = {s.value[1] for s in mod.statements if s.kind == "wait"}
    settle = waits.pop() if len(waits) == 1 else config.motion.settle_s
    params = MotionParams(speed=cell.speed * f, accel=cell.accel * f * f, settle_s=settle, capture_s=cell.capture_s,
                          blend_m=0.0, reach_m=cell.reach_m, joint_speed=tuple(v * f for v in cell.joint_speed),
                          joint_accel=tuple(a * f * f for a in cell.joint_accel))
    return Check(MOTION, True, f"{len(mod.moves) - 1} timed MoveAbsJ at the cell's per-axis limits over speed_fraction "
                               f"{f:g}, AccSet {want:.6g} %, zone fine"), params


def _load_error(load: object, pay: Payload) -> str | None:
    """Why loaddata [mass, [cog mm], [aom q1..q4], ix, iy, iz] is not the payload (None when it is): the mass, the
    centre of mass and the inertia rebuilt from the moments about the aom axes, R diag(ix, iy, iz) R^T, to 1e-9."""
    try:
        mass, cog, aom, *moments = load  # type: ignore[misc]
        q = np.asarray(aom, dtype=float)
        cog_mm = np.asarray(cog, dtype=float)
        if not (number(mass) is not None and cog_mm.shape == (3,) and q.shape == (4,) and len(moments) == 3
                and all(number(x) is not None for x in moments)):
            return "loaddata needs [kg,[cog mm],[q1,q2,q3,q4],ix,iy,iz] in numbers"
    except (TypeError, ValueError):
        return "loaddata needs [kg,[cog mm],[q1,q2,q3,q4],ix,iy,iz] in numbers"
    if abs(mass - pay.mass_kg) > 1e-9:
        return f"mass {mass:.9g} kg, plan.json's {pay.mass_kg:.9g} kg"
    if not np.allclose(cog_mm / 1000.0, pay.cog_F, rtol=0, atol=1e-9):
        return "cog is not plan.json's centre of mass"
    if abs(np.linalg.norm(q) - 1) > 1e-9:
        return f"aom {q.tolist()} is not a unit quaternion"
    j = np.asarray(moments, dtype=float)
    if not np.all(j >= 0):
        return "ix, iy, iz must be principal moments >= 0"
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    rebuilt = R @ np.diag(j) @ R.T
    if not np.allclose(rebuilt, pay.inertia_F, rtol=0, atol=1e-9):
        err = float(np.max(np.abs(rebuilt - pay.inertia_F)))
        return f"its inertia (ix, iy, iz about aom) is {err:.3g} kg m^2 off plan.json's inertia_kgm2"
    return None


def _tool_check(mod: Module, doc: Mapping[str, Any]) -> Check:
    """PERS tooldata tVpN35 := [TRUE, [trans, rot], [mass, cog, aom, ix, iy, iz]]: plan.json's mount and payload
    (its inertia rebuilt from ix, iy, iz about the aom axes)."""
    d = mod.declarations.get(TOOL_NAME.upper())
    X_FS = np.asarray(doc["sensor"]["X_FS"], dtype=float)
    why = None
    try:
        robhold, (trans, rot), load = d.value
        q = np.asarray(rot, dtype=float)
        R = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
        ok = (d.storage == "PERS" and d.type == "TOOLDATA" and robhold is True and abs(np.linalg.norm(q) - 1) < 1e-9
              and np.allclose(R, X_FS[:3, :3], rtol=0, atol=1e-9)
              and np.allclose(np.asarray(trans, dtype=float) / 1000.0, X_FS[:3, 3], rtol=0, atol=1e-9))
        if ok:
            why = _load_error(load, Payload.from_dict(doc["program"]["payload"]))
    except (AttributeError, TypeError, ValueError):
        ok = False
    where = f"line {d.line}: " if d is not None else ""
    if not ok:
        return Check(TOOL, False, f"{where}{TOOL_NAME} is not plan.json's sensor mount and payload (PERS tooldata "
                                  "[TRUE,[[x,y,z] mm,[q1,q2,q3,q4]],[kg,[cog mm],[q1,q2,q3,q4],ix,iy,iz]])")
    if why is not None:
        return Check(TOOL, False, f"{where}{TOOL_NAME}'s load is not plan.json's payload: {why}")
    return Check(TOOL, True, f"{TOOL_NAME} is plan.json's sensor mount and payload (mass, centre of mass, inertia)")


def _sequence(mod: Module) -> list[tuple[Statement, Statement | None, Statement | None]]:
    """Each MoveAbsJ with the WaitTime and VpCapture call that directly follow it (None where absent)."""
    body, out = mod.statements, []
    for i, s in enumerate(body):
        if s.kind != "move":
            continue
        nxt = body[i + 1] if i + 1 < len(body) else None
        wait = nxt if nxt is not None and nxt.kind == "wait" else None
        at = body[i + 2] if wait is not None and i + 2 < len(body) else (nxt if wait is None else None)
        cap = at if at is not None and at.kind == "call" and at.name == CAPTURE_NAME.upper() else None
        out.append((s, wait, cap))
    return out


def _targets_check(mod: Module, doc: Mapping[str, Any], config: CellConfig) -> Check:
    """The MoveAbsJ targets are plan.json's waypoints in order; each view settles in position, then captures."""
    waypoints = doc["program"]["waypoints"]
    seq = _sequence(mod)
    if len(seq) != len(waypoints):
        return Check(TARGETS, False, f"the program has {len(seq)} MoveAbsJ targets, plan.json {len(waypoints)} "
                                     "waypoints")
    for k, ((move, wait, cap), w) in enumerate(zip(seq, waypoints)):
        what = f"view {w['view']}" if w["kind"] == "view" else w["kind"]
        q, why = _target(mod, move, config.robot_model().dof)
        if q is None:
            return Check(TARGETS, False, why)
        dq = q - np.asarray(w["joints"], dtype=float)
        j = int(np.argmax(np.abs(dq)))
        if abs(dq[j]) > TARGET_TOLERANCE_RAD:
            d = mod.declarations[move.name]
            return Check(TARGETS, False, f"line {d.line}: {d.label} (MoveAbsJ on line "
                                         f"{move.line}) is {dq[j]:+.4f} rad off plan.json's waypoint {k} ({what}) on "
                                         f"{axis_names(len(q))[j]}")
        if w["kind"] == "view":
            if wait is None or not wait.value[0] or wait.value[1] < config.motion.settle_s * (1 - LIMIT_SLACK):
                return Check(TARGETS, False, f"line {move.line}: {what} is not followed by WaitTime \\InPos of at "
                                             f"least {config.motion.settle_s:g} s (settle)")
            if cap is None or list(cap.value) != [w["view"]]:
                return Check(TARGETS, False, f"line {move.line}: {what} is not followed by {CAPTURE_NAME} "
                                             f"{w['view']}")
        elif wait is not None or cap is not None:
            extra = wait or cap
            return Check(TARGETS, False, f"line {extra.line}: {extra.text[:40]!r} after a {what} target (only views "
                                         "settle and capture)")
    views = sum(w["kind"] == "view" for w in waypoints)
    caps = sum(s.kind == "call" and s.name == CAPTURE_NAME.upper() for s in mod.statements)
    waits = sum(s.kind == "wait" for s in mod.statements)
    if caps != views or waits != views:
        return Check(TARGETS, False, f"{caps} captures and {waits} WaitTime for {views} views")
    return Check(TARGETS, True, f"{len(seq)} targets as in plan.json; each of the {views} views settles and captures")


def _run(mod: Module, params: MotionParams, fraction: float, dof: int) -> ProgramRun:
    """The program's own run: its targets from the jointtargets, the timing its \\T states, its settle wait."""
    seq = _sequence(mod)
    wps, lines = [], []
    for k, (move, wait, cap) in enumerate(seq):
        kind = "home" if k in (0, len(seq) - 1) else ("view" if cap is not None else "via")
        wps.append((kind, _target(mod, move, dof)[0], int(cap.value[0]) if cap is not None else None, 0.0))
        lines.append((move.line, wait.line if wait is not None else None, cap.line if cap is not None else None))
    return ProgramRun(wps, params, lines, fraction, MAIN_FILE)


def read_rapid(files: Mapping[str, bytes], doc: Mapping[str, Any], plan_text: str,
               config: CellConfig) -> tuple[list[Check], ProgramRun | None]:
    """program.mod's checks and, where they all pass, the program as the controller runs it."""
    data = files[MAIN_FILE]
    error = program_text_error(data)
    if error is not None:
        return [Check(TEXT, False, f"{MAIN_FILE} line {error.line}: {error.reason}")], None
    found = program_lines(data)
    fraction = speed_fraction(found, SPEED_FRACTION_LINE)
    expected_text = rapid_from_plan(doc, plan_text, speed_fraction=fraction)
    checks = [text_check(found, expected_text.split("\n")[:-1], fraction)]
    try:
        mod = read_module(data)
    except ProgramError as e:
        return checks + [Check("program structure", False, str(e))], None
    checks.append(_statements_check(mod, read_module(expected_text)))
    motion, params = _motion_check(mod, config)
    checks += [motion, _tool_check(mod, doc), _targets_check(mod, doc, config)]
    if not all(c.ok for c in checks[1:]) or params is None:
        return checks, None
    return checks, _run(mod, params, fraction, config.robot_model().dof)


TURN_LINE = re.compile(r"^    VpTurnTable (?P<angle>-?[0-9]+\.[0-9]+);(?:  !.*)?$")


def read_turns(files: Mapping[str, bytes]) -> list[tuple[int, float]]:
    """(line, angle deg) of every turntable command in program.mod, in program order (the controller's lines)."""
    return [(n, float(m.group("angle"))) for n, line in enumerate(program_lines(files[MAIN_FILE]), start=1)
            if (m := TURN_LINE.match(line))]
