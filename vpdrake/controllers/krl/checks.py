"""KRL's reader for `verify`: program.src and program.dat against the pair vpdrake writes for plan.json.

Checks (no Drake): both files' bytes (the URScript grammar), their text against the regenerated
pair (first differing line; only SPEED_FRACTION's value may differ), every statement one vpdrake
writes (main DEF, the capture subprograms, the .dat's declarations), $VEL_AXIS / $ACC_AXIS per axis
(whole percent, at most 100, the cell's motion as writer.axis_percentages rounds it, times
SPEED_FRACTION and its square), $BASE, $TOOL against plan.json's sensor mount and $LOAD against its
payload (mass, centre of mass, and the inertia tensor rebuilt from J and the CM frame's A, B, C),
every PTP's target (its E6AXIS in program.dat) against plan.json's waypoints, no C_PTP, a settle
WAIT SEC and the capture at every view; then the program as the controller runs it
(`ProgramRun`): its own targets, the percentages KRL runs at that SPEED_FRACTION (rounded to INT).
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
from vpdrake.controllers.krl.reader import DatModule, SrcProgram, Statement, read_dat, read_src
from vpdrake.controllers.krl.writer import (CAPTURE_NAME, DATA_FILE, LOAD_NAME, MAIN_FILE, MODULE, TOOL_NAME,
                                            axis_percentages, krl_from_plan)
from vpdrake.controllers.urscript.reader import ProgramError, program_lines, program_text_error
from vpdrake.planning.movej import MotionParams

SPEED_FRACTION_LINE = re.compile(r"^  SPEED_FRACTION = (?P<value>[0-9.]+)(?:  ;.*)?$")
AXES = ("A1", "A2", "A3", "A4", "A5", "A6")
SF = "SPEED_FRACTION"
_SETUP = ("$BASE", "$TOOL", "$LOAD", SF, *(f"${v}_AXIS[{i}]" for v in ("VEL", "ACC") for i in range(1, 7)))
TEXT, STATEMENTS, MOTION = "program text", "statements", "speed and acceleration"
TOOL, TARGETS = "tool and load", "targets, settle and capture"


def krl_int(x: float) -> int:
    """A positive REAL assigned to a KRL INT: rounded to the nearest whole number, halves up."""
    return math.floor(x + 0.5)


def _text_check(found: dict[str, list[str]], expected: dict[str, str], fraction: float) -> Check:
    for name in (MAIN_FILE, DATA_FILE):
        c = text_check(found[name], expected[name].split("\n")[:-1], fraction)
        if not c.ok:
            return Check(TEXT, False, f"{name}: {c.detail}")
    n = sum(len(v) for v in found.values())
    return Check(TEXT, True, f"{MAIN_FILE} and {DATA_FILE} identical to what vpdrake writes for plan.json ({n} lines, "
                             f"SPEED_FRACTION {fraction:g})")


def _statements_check(src: SrcProgram, dat: DatModule, exp_src: SrcProgram, exp_dat: DatModule) -> Check:
    """Every statement is one vpdrake writes; the subprograms are the cell's handshake; the .dat declares what
    vpdrake declares."""
    if src.name != MODULE.upper() or dat.name != MODULE.upper():
        return Check(STATEMENTS, False, f"the main DEF is {src.name} and the DEFDAT {dat.name}; KRL runs them as "
                                        f"{MODULE.upper()}, the files' name")
    decls = {(s.name, s.value) for s in exp_src.statements if s.kind == "decl"}
    bad = list(src.top_level_other)
    for s in src.statements:
        if s.kind == "other" or (s.kind == "decl" and (s.name, s.value) not in decls) or \
                (s.kind == "assign" and s.name not in _SETUP) or (s.kind == "call" and s.name != CAPTURE_NAME):
            bad.append(s)
    if bad:
        s = min(bad, key=lambda s: s.line)
        return Check(STATEMENTS, False, f"{MAIN_FILE} line {s.line}: {s.text[:70]!r} is not a statement vpdrake "
                                        f"writes ({len(bad)} such line(s))")
    if set(src.subprograms) != set(exp_src.subprograms):
        return Check(STATEMENTS, False, f"subprograms {sorted(src.subprograms)} differ from the cell's capture "
                                        f"handshake's {sorted(exp_src.subprograms)}")
    for name, body in src.subprograms.items():
        want = exp_src.subprograms[name]
        for (n, a), (_, b) in zip(body, want):
            if a != b:
                return Check(STATEMENTS, False, f"{MAIN_FILE} line {n}: {name} reads {a[:60]!r}, the cell's capture "
                                                f"handshake {b[:60]!r}")
        if len(body) != len(want):
            return Check(STATEMENTS, False, f"{MAIN_FILE} line {body[0][0]}: {name} has {len(body)} lines, the "
                                            f"cell's capture handshake {len(want)}")
    if dat.other:
        s = dat.other[0]
        return Check(STATEMENTS, False, f"{DATA_FILE} line {s.line}: {s.text[:70]!r} is not a declaration vpdrake "
                                        "writes")
    for d in dat.declarations.values():
        if d.name not in exp_dat.declarations or exp_dat.declarations[d.name].type != d.type:
            return Check(STATEMENTS, False, f"{DATA_FILE} line {d.line}: DECL {d.type} {d.name} is not a "
                                            "declaration vpdrake writes for this plan")
    missing = sorted(set(exp_dat.declarations) - set(dat.declarations))
    if missing:
        return Check(STATEMENTS, False, f"{DATA_FILE} lacks the declaration(s) {', '.join(missing)}")
    return Check(STATEMENTS, True, f"{len(src.statements)} statements and {len(dat.declarations)} declarations, all "
                                   "of kinds vpdrake writes")


def _assignments(src: SrcProgram, target: str) -> list[Statement]:
    return [s for s in src.statements if s.kind == "assign" and s.name == target]


def _setup(src: SrcProgram, target: str) -> tuple[Statement | None, str]:
    """The one assignment to `target` before the first PTP, or None and why not."""
    found = _assignments(src, target)
    first = src.moves[0].line if src.moves else math.inf
    if len(found) != 1 or found[0].line > first:
        return None, (f"{target} must be assigned once before the first PTP, found {len(found)} at lines "
                      f"{[s.line for s in found]}")
    return found[0], ""


def _motion_check(src: SrcProgram, config: CellConfig) -> tuple[Check, MotionParams | None]:
    """SPEED_FRACTION in (0, 1]; $VEL_AXIS[i] = p * SPEED_FRACTION, $ACC_AXIS[i] = p * SPEED_FRACTION * SPEED_FRACTION
    with p the cell's whole percent; no C_PTP. The params: what KRL runs (round(p * f) percent)."""
    robot, m = config.robot_model(), config.motion
    s, why = _setup(src, SF)
    if s is None:
        return Check(MOTION, False, why), None
    f = number(s.value[0]) if len(s.value) == 1 else None
    if f is None or not (math.isfinite(f) and 0 < f <= 1):
        return Check(MOTION, False, f"{MAIN_FILE} line {s.line}: {s.text[:50]!r}; 0 < SPEED_FRACTION <= 1"), None
    want = dict(zip(("VEL", "ACC"), axis_percentages(config)))
    limits = {"VEL": (robot.v_max, m.speed, "motion.speed", "rad/s"), "ACC": (robot.a_max, m.accel, "motion.accel",
                                                                             "rad/s^2")}
    run: dict[str, list[float]] = {"VEL": [], "ACC": []}
    for var, power in (("VEL", 1), ("ACC", 2)):
        lim, cell, key, unit = limits[var]
        for i in range(6):
            target = f"${var}_AXIS[{i + 1}]"
            s, why = _setup(src, target)
            if s is None:
                return Check(MOTION, False, why), None
            p = number(s.value[0])
            if p is None or tuple(s.value[1:]) != (SF,) * power:
                return Check(MOTION, False, f"{MAIN_FILE} line {s.line}: {target} must be a whole percent times "
                                            f"SPEED_FRACTION{' squared' if power == 2 else ''}, got "
                                            f"{s.text[:50]!r}"), None
            if p != int(p) or not 1 <= p <= 100 or p != want[var][i]:
                return Check(MOTION, False, f"{MAIN_FILE} line {s.line}: {target} = {p:g} %, the cell's {key} "
                                            f"{cell:g} {unit} is {want[var][i]} % of axis {i + 1}'s {lim[i]:g} {unit} "
                                            "(whole percent, at most 100)"), None
            eff = krl_int(p * f ** power)
            if eff < 1:
                return Check(MOTION, False, f"{MAIN_FILE} line {s.line}: at SPEED_FRACTION {f:g} {target} rounds to "
                                            "0 %, below KRL's 1 %; raise SPEED_FRACTION"), None
            run[var].append(eff / 100.0 * lim[i])
    blended = [s for s in src.moves if s.value]
    if blended:
        return Check(MOTION, False, f"{MAIN_FILE} line {blended[0].line}: C_PTP; vpdrake's synchronised PTP "
                                    "stops at every target"), None
    settles = {s.value for s in src.statements if s.kind == "wait"}
    settle = settles.pop() if len(settles) == 1 else m.settle_s
    params = MotionParams(speed=max(run["VEL"]), accel=max(run["ACC"]), settle_s=settle, capture_s=m.capture_s,
                          blend_m=0.0, reach_m=robot.reach_m, joint_speed=tuple(run["VEL"]),
                          joint_accel=tuple(run["ACC"]))
    return Check(MOTION, True, f"$VEL_AXIS {'/'.join(str(p) for p in want['VEL'])} %, $ACC_AXIS "
                               f"{'/'.join(str(p) for p in want['ACC'])} % of the axes' maxima at SPEED_FRACTION "
                               f"{f:g} on {len(src.moves)} PTPs (cell {m.speed:g} rad/s, {m.accel:g} rad/s^2)"), params


def _aggregate(dat: DatModule, name: str, type_: str, keys: str | tuple[str, ...]) -> tuple[dict | None, str]:
    d = dat.declarations.get(name)
    if d is None or d.type != type_ or not isinstance(d.value, dict) or set(d.value) != set(keys):
        return None, f"{DATA_FILE} needs DECL {type_} {name}={{{','.join(keys)}}}"
    return d.value, ""


def _load_error(load: dict, pay: Payload) -> str | None:
    """Why $LOAD's {M, CM {X, Y, Z, A, B, C}, J {X, Y, Z}} is not the payload (None when it is): the mass, the centre of
    mass (mm) and the inertia rebuilt from the principal moments J and the CM frame's A, B, C, R diag(J) R^T, each to
    1e-9 (kg, m, kg m^2)."""
    try:
        cm, j = load["CM"], load["J"]
        if not (isinstance(cm, dict) and set(cm) == set("XYZABC") and isinstance(j, dict) and set(j) == set("XYZ")
                and all(number(cm[k]) is not None for k in "XYZABC") and all(number(j[k]) is not None for k in "XYZ")
                and number(load["M"]) is not None):
            return "needs {M kg,CM {X,Y,Z mm,A,B,C deg},J {X,Y,Z kg m^2}} in numbers"
        if abs(load["M"] - pay.mass_kg) > 1e-9:
            return f"M {load['M']:.9g} kg, plan.json's mass {pay.mass_kg:.9g} kg"
        if not np.allclose([cm[k] / 1000.0 for k in "XYZ"], pay.cog_F, rtol=0, atol=1e-9):
            return "CM X, Y, Z is not plan.json's centre of mass"
        moments = np.array([j[k] for k in "XYZ"], dtype=float)
        if not (np.all(np.isfinite(moments)) and np.all(moments >= 0)):
            return "J X, Y, Z must be principal moments >= 0"
        R = Rotation.from_euler("ZYX", [cm[k] for k in "ABC"], degrees=True).as_matrix()
        rebuilt = R @ np.diag(moments) @ R.T
        if not np.allclose(rebuilt, pay.inertia_F, rtol=0, atol=1e-9):
            err = float(np.max(np.abs(rebuilt - pay.inertia_F)))
            return (f"its inertia (J about the CM frame A, B, C) is {err:.3g} kg m^2 off plan.json's inertia_kgm2 "
                    "about the centre of mass")
    except (TypeError, KeyError, ValueError):
        return "needs {M kg,CM {X,Y,Z mm,A,B,C deg},J {X,Y,Z kg m^2}} in numbers"
    return None


def _tool_load_check(src: SrcProgram, dat: DatModule, doc: Mapping[str, Any]) -> Check:
    """$BASE = $NULLFRAME, $TOOL = VP_TOOL (plan.json's sensor mount), $LOAD = VP_LOAD (its payload), before the
    first PTP."""
    for target, value in (("$BASE", "$NULLFRAME"), ("$TOOL", TOOL_NAME), ("$LOAD", LOAD_NAME)):
        s, why = _setup(src, target)
        if s is None:
            return Check(TOOL, False, why)
        if s.value != (value,):
            return Check(TOOL, False, f"{MAIN_FILE} line {s.line}: {s.text[:50]!r}; vpdrake sets {target} = {value}")
    tool, why = _aggregate(dat, TOOL_NAME, "FRAME", "XYZABC")
    line = dat.declarations[TOOL_NAME].line if TOOL_NAME in dat.declarations else 1
    X_FS = np.asarray(doc["sensor"]["X_FS"], dtype=float)
    if tool is None or any(number(tool[k]) is None for k in "XYZABC"):
        return Check(TOOL, False, why or f"{DATA_FILE} line {line}: {TOOL_NAME} needs numbers")
    R = Rotation.from_euler("ZYX", [tool[k] for k in "ABC"], degrees=True).as_matrix()
    t = np.array([tool[k] for k in "XYZ"]) / 1000.0
    if not (np.allclose(R, X_FS[:3, :3], rtol=0, atol=1e-9) and np.allclose(t, X_FS[:3, 3], rtol=0, atol=1e-9)):
        return Check(TOOL, False, f"{DATA_FILE} line {line}: {TOOL_NAME} is not plan.json's sensor mount")
    load, why = _aggregate(dat, LOAD_NAME, "LOAD", ("M", "CM", "J"))
    line = dat.declarations[LOAD_NAME].line if LOAD_NAME in dat.declarations else 1
    if load is None:
        return Check(TOOL, False, why)
    why = _load_error(load, Payload.from_dict(doc["program"]["payload"]))
    if why is not None:
        return Check(TOOL, False, f"{DATA_FILE} line {line}: {LOAD_NAME} is not plan.json's payload: {why}")
    return Check(TOOL, True, "$TOOL is plan.json's sensor mount, $LOAD its payload, $BASE $NULLFRAME")


def _sequence(src: SrcProgram) -> list[tuple[Statement, Statement | None, Statement | None]]:
    """Each PTP with the WAIT SEC and VP_CAPTURE call that directly follow it (None where absent)."""
    body, out = src.statements, []
    for i, s in enumerate(body):
        if s.kind != "ptp":
            continue
        nxt = body[i + 1] if i + 1 < len(body) else None
        wait = nxt if nxt is not None and nxt.kind == "wait" else None
        at = body[i + 2] if wait is not None and i + 2 < len(body) else (nxt if wait is None else None)
        cap = at if at is not None and at.kind == "call" and at.name == CAPTURE_NAME else None
        out.append((s, wait, cap))
    return out


def _target(dat: DatModule, move: Statement) -> tuple[np.ndarray | None, str]:
    """A PTP's joints (6,) rad from its E6AXIS in program.dat, or None and why not."""
    d = dat.declarations.get(move.name)
    if d is None or d.type != "E6AXIS" or not isinstance(d.value, dict):
        return None, f"{MAIN_FILE} line {move.line}: PTP {move.name} has no DECL E6AXIS {move.name} in {DATA_FILE}"
    v = d.value
    extra = set(v) - set(AXES) - {f"E{i}" for i in range(1, 7)}
    if extra or any(number(v.get(a)) is None for a in AXES) or any(v.get(f"E{i}", 0) != 0 for i in range(1, 7)):
        return None, (f"{DATA_FILE} line {d.line}: {move.name} needs A1..A6 in degrees and no external axis "
                      "(E1..E6 = 0)")
    return np.radians([v[a] for a in AXES]), ""


def _targets_check(src: SrcProgram, dat: DatModule, doc: Mapping[str, Any], config: CellConfig) -> Check:
    """The PTP targets are plan.json's waypoints in order; each view settles, then captures its index."""
    waypoints = doc["program"]["waypoints"]
    seq = _sequence(src)
    if len(seq) != len(waypoints):
        return Check(TARGETS, False, f"the program has {len(seq)} PTP targets, plan.json {len(waypoints)} waypoints")
    for k, ((move, wait, cap), w) in enumerate(zip(seq, waypoints)):
        what = f"view {w['view']}" if w["kind"] == "view" else w["kind"]
        q, why = _target(dat, move)
        if q is None:
            return Check(TARGETS, False, why)
        dq = q - np.asarray(w["joints"], dtype=float)
        j = int(np.argmax(np.abs(dq)))
        if abs(dq[j]) > TARGET_TOLERANCE_RAD:
            return Check(TARGETS, False, f"{DATA_FILE} line {dat.declarations[move.name].line}: {move.name} (PTP on "
                                         f"{MAIN_FILE} line {move.line}) is {dq[j]:+.4f} rad off plan.json's waypoint "
                                         f"{k} ({what}) on axis {AXES[j]}")
        if w["kind"] == "view":
            if wait is None or wait.value < config.motion.settle_s * (1 - LIMIT_SLACK):
                return Check(TARGETS, False, f"{MAIN_FILE} line {move.line}: {what} is not followed by WAIT SEC of at "
                                             f"least {config.motion.settle_s:g} s (settle)")
            if cap is None or list(cap.value) != [w["view"]]:
                return Check(TARGETS, False, f"{MAIN_FILE} line {move.line}: {what} is not followed by "
                                             f"{CAPTURE_NAME}({w['view']})")
        elif wait is not None or cap is not None:
            extra = wait or cap
            return Check(TARGETS, False, f"{MAIN_FILE} line {extra.line}: {extra.text[:40]!r} after a {what} target "
                                         "(only views settle and capture)")
    views = sum(w["kind"] == "view" for w in waypoints)
    caps = sum(s.kind == "call" and s.name == CAPTURE_NAME for s in src.statements)
    waits = sum(s.kind == "wait" for s in src.statements)
    if caps != views or waits != views:
        return Check(TARGETS, False, f"{caps} captures and {waits} WAIT SEC for {views} views")
    return Check(TARGETS, True, f"{len(seq)} targets as in plan.json; each of the {views} views settles and captures")


def _run(src: SrcProgram, dat: DatModule, params: MotionParams, fraction: float) -> ProgramRun:
    """The program's own run: its PTP targets from program.dat, the percentages KRL runs, its settle wait."""
    seq = _sequence(src)
    wps, lines = [], []
    for k, (move, wait, cap) in enumerate(seq):
        kind = "home" if k in (0, len(seq) - 1) else ("view" if cap is not None else "via")
        wps.append((kind, _target(dat, move)[0], int(cap.value[0]) if cap is not None else None, 0.0))
        lines.append((move.line, wait.line if wait is not None else None, cap.line if cap is not None else None))
    return ProgramRun(wps, params, lines, fraction, MAIN_FILE)


def read_krl(files: Mapping[str, bytes], doc: Mapping[str, Any], plan_text: str,
             config: CellConfig) -> tuple[list[Check], ProgramRun | None]:
    """program.src and program.dat's checks and, where they all pass, the program as the controller runs it."""
    for name in (MAIN_FILE, DATA_FILE):
        error = program_text_error(files[name])
        if error is not None:
            return [Check(TEXT, False, f"{name} line {error.line}: {error.reason}")], None
    found = {name: program_lines(files[name]) for name in (MAIN_FILE, DATA_FILE)}
    fraction = speed_fraction(found[MAIN_FILE], SPEED_FRACTION_LINE)
    expected = krl_from_plan(doc, plan_text, speed_fraction=fraction)
    checks = [_text_check(found, expected, fraction)]
    try:
        src = read_src(files[MAIN_FILE])
        try:
            dat = read_dat(files[DATA_FILE])
        except ProgramError as e:
            return checks + [Check("program structure", False, f"{DATA_FILE} {e}")], None
    except ProgramError as e:
        return checks + [Check("program structure", False, f"{MAIN_FILE} {e}")], None
    checks.append(_statements_check(src, dat, read_src(expected[MAIN_FILE]), read_dat(expected[DATA_FILE])))
    motion, params = _motion_check(src, config)
    checks += [motion, _tool_load_check(src, dat, doc), _targets_check(src, dat, doc, config)]
    if not all(c.ok for c in checks[1:]) or params is None:
        return checks, None
    return checks, _run(src, dat, params, fraction)


TURN_LINE = re.compile(r"^  VP_TURN_TABLE\((?P<angle>-?[0-9]+\.[0-9]+)\)(?:  ;.*)?$")


def read_turns(files: Mapping[str, bytes]) -> list[tuple[int, float]]:
    """(line, angle deg) of every turntable command in program.src, in program order (the controller's lines)."""
    return [(n, float(m.group("angle"))) for n, line in enumerate(program_lines(files[MAIN_FILE]), start=1)
            if (m := TURN_LINE.match(line))]
