"""KUKA KRL export of an inspection plan: program.src (what runs) and program.dat (its targets, tool and load).

A pure function of plan.json, as the URScript writer is: `vpdrake verify` regenerates both files and
compares them line by line, so everything here depends on plan.json alone.

program.src is plain KRL without the BAS package (no inline forms, no BAS(#INITMOV)): it sets
$BASE = $NULLFRAME, $TOOL (the N35's optical frame in the flange, FRAME {X, Y, Z mm, A, B, C deg},
KUKA's ZYX Euler angles: R = Rz(A) Ry(B) Rx(C)) and $LOAD (M the mass in kg; CM the centre of mass
in the flange, X, Y, Z in mm, with A, B, C (deg, the same angles) turning the flange axes into the
principal axes of inertia; J {X, Y, Z} the principal moments JX, JY, JZ about those axes in kg m^2:
plan.json's inertia tensor I_F = R diag(JX, JY, JZ) R^T, `load_frame`; a tensor diagonal in the
flange axes keeps them, A = B = C = 0), then per axis $VEL_AXIS[i] and $ACC_AXIS[i] in
percent of the axis' maximum (the arm's v_max and a_max in its robot.yaml) times SPEED_FRACTION and
its square, and a PTP to every target (E6AXIS in degrees, A1..A6 the arm's joints in plan.json's
order, E1..E6 = 0). At each view: WAIT SEC settle (an advance-run stop, so the wait starts when the
arm has stopped), then the cell's capture handshake in VP_CAPTURE.

Percentages are whole numbers: $VEL_AXIS and $ACC_AXIS are INT in the KUKA System Software (1..100 %),
and KRL rounds a REAL assigned to an INT. vpdrake therefore rounds the cell's limits down to whole
percent (axis_percentages), never above motion.speed / motion.accel, and times the program at those
(krl.motion_params); at a SPEED_FRACTION f < 1 the controller runs round(p * f) and round(p * f * f)
percent, which `verify` times as such (at small fractions, about 0.1 and below for the bundled arms,
that rounding moves the cycle more than verify's tolerance off plan.json's cycle / f, and a
percentage that rounds to 0 is refused).

No C_PTP: the synchronised PTP profile vpdrake times (vpdrake.planning.movej) does not blend, so
every PTP stops at its target and a plan that blends at a via is refused (re-plan with
motion.blend_m: 0).

Capture I/O: KRL numbers its digital I/O from 1, the cell (cell.yaml's capture, as UR) from 0, so
the cell's output n is $OUT[n + 1] and its input n is $IN[n + 1]. The acknowledgement timeout uses
$TIMER[1] and its $TIMER_FLAG[1]; a timeout HALTs the program on that line, and Start waits again.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from vpdrake.cell.config import CaptureConfig, CellConfig, cell_config_from_dict
from vpdrake.cell.sensor_mount import Payload, principal_axes
from vpdrake.controllers.base import check_steps, with_turn_lines
from vpdrake.controllers.base import fixed as base_fixed
from vpdrake.controllers.urscript.writer import ProgramHeader, ProgramStep, program_steps
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.names import COMMENT_BAD, sanitize, sanitize_name

MAIN_FILE, DATA_FILE = "program.src", "program.dat"
MODULE = "program"              # DEF program() in program.src, DEFDAT program in program.dat
TOOL_NAME, LOAD_NAME = "VP_TOOL", "VP_LOAD"
CAPTURE_NAME, AWAIT_NAME = "VP_CAPTURE", "VP_AWAIT_ACK"
TIMER = 1                       # $TIMER[1] times the acknowledgement wait
PULSE_MIN_S = 0.012             # KRL's PULSE lasts at least 12 ms
DECIMALS = 12


def fixed(v: float, decimals: int = DECIMALS) -> str:
    """Fixed-point literal with `decimals` decimals (no exponent; -0 written as 0)."""
    return base_fixed(v, decimals)


def scalar(v: float) -> str:
    """Short fixed-point literal (at least one decimal, at most 9)."""
    s = f"{float(v):.9f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def whole_percent(used: float, limit: float, what: str) -> int:
    """100 * used / limit rounded down to a whole percent (KRL's INT percentages), 1..100."""
    p = min(100, math.floor(100.0 * min(used, limit) / limit + 1e-9))
    if p < 1:
        raise VpdrakeError(f"the cell's {what} {used:g} is below 1 % of the axis' maximum {limit:g}, KRL's smallest "
                           f"setting; raise it in the cell file")
    return p


def axis_percentages(config: CellConfig) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """($VEL_AXIS, $ACC_AXIS) per axis: the cell's motion.speed / motion.accel in whole percent of the arm's axis
    limits (rounded down, at most 100)."""
    robot, m = config.robot_model(), config.motion
    return (tuple(whole_percent(m.speed, v, "motion.speed") for v in robot.v_max),
            tuple(whole_percent(m.accel, a, "motion.accel") for a in robot.a_max))


def target_name(k: int, step: ProgramStep) -> str:
    """The E6AXIS name of waypoint k: XP<k>_HOME, XP<k>_VIA or XP<k>_VIEW<index> (at most 24 characters)."""
    kind = f"VIEW{int(step.view_index)}" if step.kind == "view" else step.kind.upper()
    return f"XP{k}_{kind}"


def tool_frame(X_FS: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """($TOOL's X, Y, Z in mm, its A, B, C in deg) for the sensor frame in the flange: R = Rz(A) Ry(B) Rx(C)."""
    X = np.asarray(X_FS, dtype=float)
    return 1000.0 * X[:3, 3], Rotation.from_matrix(X[:3, :3]).as_euler("ZYX", degrees=True)


def load_frame(payload: Payload) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """($LOAD's CM X, Y, Z in mm, its A, B, C in deg, J's JX, JY, JZ in kg m^2): the principal axes of the payload's
    inertia about its centre of mass, R = Rz(A) Ry(B) Rx(C) in the flange, and the moments about them."""
    moments, R = principal_axes(payload.inertia_F)
    abc = Rotation.from_matrix(R).as_euler("ZYX", degrees=True) if not np.array_equal(R, np.eye(3)) else np.zeros(3)
    return 1000.0 * np.asarray(payload.cog_F, dtype=float), abc, moments


def _aggregate(items: Sequence[tuple[str, str]]) -> str:
    return "{" + ",".join(f"{k} {v}" for k, v in items) + "}"


def e6axis(q: np.ndarray) -> str:
    """An E6AXIS aggregate: A1..A6 in degrees (12 decimals), E1..E6 = 0."""
    return _aggregate([(f"A{i + 1}", fixed(math.degrees(v))) for i, v in enumerate(q)] +
                      [(f"E{i + 1}", "0.0") for i in range(6)])


def _check_steps(steps: Sequence[ProgramStep]) -> None:
    check_steps(steps, "KRL's synchronised PTP as vpdrake times it stops at every target")


def _header(h: ProgramHeader, n_views: int, what: str) -> list[str]:
    c = h.cycle
    return [
        f"  ; vpdrake inspection program (KRL, {sanitize_name(h.robot)}): {what}",
        f"  ; workpiece: {sanitize_name(h.workpiece)}",
        f"  ; part sha256: {sanitize_name(h.part_sha256, 64)}",
        f"  ; plan.json sha256: {sanitize_name(h.plan_sha256, 64)}",
        f"  ; created: {sanitize(h.created, COMMENT_BAD, 64)}",
        f"  ; vpdrake version: {sanitize(h.version, COMMENT_BAD, 32)}",
        f"  ; views: {n_views}",
        f"  ; coverage: {h.coverage_reachable:.4f} of the reachable area, {h.coverage_inspectable:.4f} of the "
        "inspectable area",
        f"  ; cycle: {c['total_s']:.3f} s at SPEED_FRACTION 1.0 (motion {c['motion_s']:.3f} s, settle "
        f"{c['settle_s']:.3f} s, capture {c['capture_s']:.3f} s)",
        "  ; Check it with `vpdrake verify` after any edit; only SPEED_FRACTION (program.src) may change.",
    ]


def _capture_subprograms(capture: CaptureConfig, capture_s: float) -> list[str]:
    """VP_CAPTURE(VIEW) (and VP_AWAIT_ACK) for the cell's handshake."""
    if capture.handshake == "none":
        return [
            f"DEF {CAPTURE_NAME}(VIEW:IN)",
            '  ; Capture handshake "none" (simulation): no sensor is wired; stand still for the capture time.',
            "  DECL INT VIEW",
            f"  WAIT SEC {scalar(capture_s)}",
            "END",
        ]
    if capture.pulse_s < PULSE_MIN_S:
        raise VpdrakeError(f"capture pulse_s {capture.pulse_s:g} s is shorter than KRL's shortest PULSE "
                           f"({PULSE_MIN_S:g} s); lengthen it in the cell file")
    out, inp = capture.trigger_output + 1, capture.ack_input + 1
    ms = int(round(1000 * capture.timeout_s))
    return [
        f"DEF {CAPTURE_NAME}(VIEW:IN)",
        f"  ; Trigger the N35 with a pulse on $OUT[{out}] (the cell's digital output {capture.trigger_output}), then wait "
        f"for $IN[{inp}]",
        f"  ; (its input {capture.ack_input}), the N35 PC's acknowledgement: low before the pulse, high after it.",
        "  DECL INT VIEW",
        f"  {AWAIT_NAME}(FALSE)",
        f"  PULSE($OUT[{out}], TRUE, {scalar(capture.pulse_s)})",
        f"  {AWAIT_NAME}(TRUE)",
        "END",
        "",
        f"DEF {AWAIT_NAME}(LEVEL:IN)",
        f"  ; Wait until $IN[{inp}] reads LEVEL, at most {scalar(capture.timeout_s)} s by $TIMER[{TIMER}]; then halt on "
        "the HALT below,",
        "  ; and wait again when the operator presses Start: the program never runs on without the acknowledgement.",
        "  DECL BOOL LEVEL",
        "  REPEAT",
        f"    $TIMER_STOP[{TIMER}] = TRUE",
        f"    $TIMER[{TIMER}] = -{ms}",
        f"    $TIMER_STOP[{TIMER}] = FALSE",
        f"    WAIT FOR ($IN[{inp}] == LEVEL) OR $TIMER_FLAG[{TIMER}]",
        f"    $TIMER_STOP[{TIMER}] = TRUE",
        f"    IF $IN[{inp}] <> LEVEL THEN",
        f"      HALT  ; no acknowledgement on $IN[{inp}] within {scalar(capture.timeout_s)} s: check the N35 PC, "
        "then press Start",
        "    ENDIF",
        f"  UNTIL $IN[{inp}] == LEVEL",
        "END",
    ]


def render_krl(steps: Sequence[ProgramStep], *, config: CellConfig, X_FS: np.ndarray, payload: Payload,
               header: ProgramHeader, speed_fraction: float = 1.0) -> dict[str, str]:
    """{program.src: text, program.dat: text} for the steps (home .. home) in the cell."""
    _check_steps(steps)
    f = float(speed_fraction)
    if not (math.isfinite(f) and 0.0 < f <= 1.0):
        raise VpdrakeError(f"speed_fraction must be in (0, 1], got {speed_fraction!r}; edit it to a fraction of full "
                           "speed")
    cog, inertia = np.asarray(payload.cog_F, dtype=float), np.asarray(payload.inertia_F, dtype=float)
    if not (payload.mass_kg > 0 and cog.shape == (3,) and np.all(np.isfinite(cog)) and inertia.shape == (3, 3)
            and np.all(np.isfinite(inertia))):
        raise ValueError(f"the payload needs a positive mass, a finite centre of mass and inertia, got {payload}")
    vel, acc = axis_percentages(config)
    names = [target_name(k, s) for k, s in enumerate(steps)]
    n_views = sum(s.kind == "view" for s in steps)
    m = config.motion

    xyz, abc = tool_frame(X_FS)
    tool = _aggregate([(k, fixed(v)) for k, v in zip("XYZ", xyz)] + [(k, fixed(v)) for k, v in zip("ABC", abc)])
    cm_xyz, cm_abc, moments = load_frame(payload)
    cm = _aggregate([(k, fixed(v)) for k, v in zip("XYZ", cm_xyz)] + [(k, fixed(v)) for k, v in zip("ABC", cm_abc)])
    j = _aggregate([(k, fixed(v)) for k, v in zip("XYZ", moments)])
    load = "{" + f"M {fixed(payload.mass_kg)},CM {cm},J {j}" + "}"
    dat = [
        f"DEFDAT {MODULE}",
        *_header(header, n_views, "the targets, tool and load program.src runs"),
        "  ; The N35's optical frame in the flange: X, Y, Z in mm; A, B, C in deg, about Z, then the new Y, then the "
        "new X.",
        f"  DECL FRAME {TOOL_NAME}={tool}",
        "  ; The N35 and its bracket: mass in kg; centre of mass in the flange (mm) with A, B, C (deg) to the principal",
        "  ; axes of its inertia; J: the principal moments about them (kg m^2).",
        f"  DECL LOAD {LOAD_NAME}={load}",
        "  ; Axis targets in degrees (A1..A6: the arm's joints in order; no external axes), home to home.",
        *[f"  DECL E6AXIS {name}={e6axis(s.joints)}" for name, s in zip(names, steps)],
        "ENDDAT",
    ]
    src = [
        f"DEF {MODULE}()",
        *_header(header, n_views, "program.dat holds its targets, tool and load"),
        *(["  ; Capture I/O: the cell's digital output n is $OUT[n+1], its input n is $IN[n+1] (KRL counts from 1)."]
          if config.capture.handshake != "none" else []),
        "  DECL REAL SPEED_FRACTION",
        "  $BASE = $NULLFRAME",
        f"  $TOOL = {TOOL_NAME}",
        f"  $LOAD = {LOAD_NAME}",
        f"  SPEED_FRACTION = {scalar(f)}  ; 0 < SPEED_FRACTION <= 1 slows the whole program; the path stays",
        "  ; PTP speed and acceleration per axis in whole percent of its maximum (KRL rounds to INT); the",
        "  ; acceleration scales with the square so every move keeps its profile's shape in time.",
        *[f"  $VEL_AXIS[{i + 1}] = {p} * SPEED_FRACTION" for i, p in enumerate(vel)],
        *[f"  $ACC_AXIS[{i + 1}] = {p} * SPEED_FRACTION * SPEED_FRACTION" for i, p in enumerate(acc)],
        "  ; Every PTP stops at its target (no C_PTP: the synchronised profile vpdrake times does not blend).",
    ]
    for name, s in zip(names, steps):
        if s.kind == "view":
            src += [f"  PTP {name}  ; view {int(s.view_index)}", f"  WAIT SEC {scalar(m.settle_s)}  ; settle",
                    f"  {CAPTURE_NAME}({int(s.view_index)})"]
        else:
            src.append(f"  PTP {name}  ; {s.kind}")
    src += ["END", "", *_capture_subprograms(config.capture, m.capture_s)]
    return {MAIN_FILE: "\n".join(src) + "\n", DATA_FILE: "\n".join(dat) + "\n"}


def plan_header(doc: Mapping[str, Any], plan_text: str, config: CellConfig) -> ProgramHeader:
    """What the programs' comment headers state about their plan (all from plan.json)."""
    return ProgramHeader(
        workpiece=doc["workpiece"]["name"], part_sha256=doc["workpiece"]["sha256"],
        plan_sha256=hashlib.sha256(plan_text.encode()).hexdigest(), created=doc["created"],
        version=doc["vpdrake_version"], coverage_reachable=float(doc["coverage"]["reachable"]),
        coverage_inspectable=float(doc["coverage"]["inspectable"]),
        cycle={k: float(doc["cycle"][k]) for k in ("motion_s", "settle_s", "capture_s", "total_s")},
        robot=config.robot_model().label)


def krl_from_plan(doc: Mapping[str, Any], plan_text: str, speed_fraction: float = 1.0) -> dict[str, str]:
    """program.src and program.dat vpdrake writes for plan.json (`doc` parsed from `plan_text`, its exact text)."""
    try:
        config = cell_config_from_dict(doc["cell"])
        return render_krl(program_steps(doc), config=config, X_FS=np.asarray(doc["sensor"]["X_FS"], dtype=float),
                          payload=Payload.from_dict(doc["program"]["payload"]),
                          header=plan_header(doc, plan_text, config), speed_fraction=speed_fraction)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise VpdrakeError(f"plan.json cannot make a KRL program ({type(e).__name__}: "
                           f"{' '.join(str(e).split())[:120]}); re-run `vpdrake plan`") from None


# --- the turntable (vpdrake.setups.turntable_program composes a fixture's angle groups into one program) ----

TURN_NAME, TURN_TIMER = "VP_TURN_TABLE", 2


def _turn_subprogram(command) -> list[str]:
    """VP_TURN_TABLE(ANGLE) for the cell's turntable command (vpdrake.cell.turntable)."""
    head = [f"DEF {TURN_NAME}(ANGLE:IN)"]
    if command.kind == "function":
        return head + [f"  ; The integrator's {command.function}(ANGLE) turns the table to ANGLE (deg), returning "
                       "in position.", "  DECL REAL ANGLE", f"  {command.function}(ANGLE)", "END"]
    if command.pulse_s < PULSE_MIN_S:
        raise VpdrakeError(f"turntable command pulse_s {command.pulse_s:g} s is shorter than KRL's shortest PULSE "
                           f"({PULSE_MIN_S:g} s); lengthen it in the cell file")
    out, inp = command.output + 1, command.ack_input + 1
    ms = int(round(1000 * command.timeout_s))
    return head + [
        f"  ; Step the table to its next programmed angle: a pulse on $OUT[{out}] (the cell's output {command.output}),",
        f"  ; then $IN[{inp}] (its input {command.ack_input}, in position) low, then high, each within "
        f"{scalar(command.timeout_s)} s by $TIMER[{TURN_TIMER}].",
        "  DECL REAL ANGLE",
        "  DECL BOOL LEVEL",
        "  LEVEL = FALSE",
        "  REPEAT",
        "    REPEAT",
        f"      $TIMER_STOP[{TURN_TIMER}] = TRUE",
        f"      $TIMER[{TURN_TIMER}] = -{ms}",
        f"      $TIMER_STOP[{TURN_TIMER}] = FALSE",
        f"      WAIT FOR ($IN[{inp}] == LEVEL) OR $TIMER_FLAG[{TURN_TIMER}]",
        f"      $TIMER_STOP[{TURN_TIMER}] = TRUE",
        f"      IF $IN[{inp}] <> LEVEL THEN",
        f"        HALT  ; the turntable is not in position on $IN[{inp}]: check it, then press Start",
        "      ENDIF",
        f"    UNTIL $IN[{inp}] == LEVEL",
        "    IF NOT LEVEL THEN",
        f"      PULSE($OUT[{out}], TRUE, {scalar(command.pulse_s)})",
        "    ENDIF",
        "    LEVEL = NOT LEVEL",
        "  UNTIL NOT LEVEL",
        "END",
    ]


def turn_line(angle_deg: float) -> str:
    """The program.src line that turns the table to angle_deg."""
    return f"  {TURN_NAME}({angle_deg:.6f})  ; turntable"


def with_turntable(texts: Mapping[str, str], turns: Sequence[tuple[int, float]], command) -> dict[str, str]:
    """program.src with the table turned to each angle after PTP k (turns: (k, angle deg)), the arm at home."""
    out = with_turn_lines(texts[MAIN_FILE].rstrip("\n").split("\n"), "  PTP XP", turns, turn_line)
    return {MAIN_FILE: "\n".join([*out, "", *_turn_subprogram(command)]) + "\n", DATA_FILE: texts[DATA_FILE]}
