"""ABB RAPID export of an inspection plan: program.mod, one program module, a pure function of plan.json.

`vpdrake verify` regenerates it and compares it line by line, so everything here depends on
plan.json alone. The module declares:
- `speed_fraction` (CONST num), the one value an integrator may edit, 0 < speed_fraction <= 1;
- `tVpN35` (PERS tooldata): robhold TRUE, tframe the N35's optical frame in the flange (trans in mm,
  rot a unit quaternion [q1 = w, q2, q3, q4], q1 >= 0) and tload its loaddata (mass in kg, centre of
  mass in mm, aom the principal axes of the payload's inertia about its centre of mass in the flange
  as a unit quaternion (q1 >= 0), ix, iy, iz the principal moments about them in kg m^2: plan.json's
  tensor I_F = R(aom) diag(ix, iy, iz) R(aom)^T, `load_axes`; a tensor diagonal in the flange axes
  keeps them, aom [1, 0, 0, 0]);
- one CONST jointtarget per waypoint (robax in degrees, rax_1..rax_6 the arm's joints in plan.json's
  order; extax 9E9, no external axes, but a 7-axis arm's third joint in eax_a) and `vVpApproach` (speeddata);
- PROC main(): VelSet 100, 5000 and AccSet, then MoveAbsJ to every target with zone `fine`, and
  at each view `WaitTime \\InPos, settle` and the capture handshake (VpCapture).

Motion timing (how the cell's speed is mapped): RAPID has no per-axis speed setting for MoveAbsJ,
whose axis speeds follow the speeddata and the arm's axis limits. vpdrake times each move itself and
states the time: every MoveAbsJ after the first carries `\\T:=T / speed_fraction`, T the move's
synchronised time (vpdrake.planning.movej) at joint_speed[i] = min(motion.speed, v_max[i]) and
joint_accel[i] = min(motion.accel, a_max[i]) (rapid.motion_params), so the controller runs it in T
(the speeddata does not apply to a timed move; VelSet's override, set to 100, would scale it).
AccSet's acceleration percent (uniform over the axes) is the largest of joint_accel[i] / a_max[i]
in percent, so every axis may reach the cell's acceleration, times speed_fraction squared
(AccSet's floor of 20 % only leaves more room). The first MoveAbsJ (from wherever the arm stands to
home) is untimed at vVpApproach, a slow approach; plan.json's cycle starts at home, as every
controller's. No blends: the synchronised profile does not blend, so every zone is `fine` and a plan
that blends at a via is refused (re-plan with motion.blend_m: 0).

Capture I/O: RAPID names its signals. The trigger is `doVpTrigger` and the acknowledgement
`diVpAck`; cell.yaml's trigger_output / ack_input numbers cannot name them, so the integrator maps
the two signals to the N35's lines in the I/O configuration (EIO.cfg), the comment in VpCapture says
which of the cell's numbers they stand for. A wait past timeout_s raises ERR_WAIT_MAXTIME; the
ERROR handler writes an event-log message, stops, and waits again on Start (RETRY).

A module saved back from the controller is reformatted (PERS values, number formats): verify the
program.mod vpdrake wrote.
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
from vpdrake.planning.movej import MotionParams, move_time
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.names import COMMENT_BAD, sanitize, sanitize_name

MAIN_FILE = "program.mod"
MODULE = "vpdrake_inspection"
TOOL_NAME, APPROACH_NAME = "tVpN35", "vVpApproach"
CAPTURE_NAME = "VpCapture"
TRIGGER_SIGNAL, ACK_SIGNAL = "doVpTrigger", "diVpAck"
APPROACH_SPEED = (250.0, 30.0, 250.0, 15.0)  # v_tcp mm/s, v_ori deg/s, v_leax mm/s, v_reax deg/s
VELSET = (100.0, 5000.0)                    # Override %, Max mm/s
RAMP = 100.0                                # AccSet's Ramp %
DECIMALS = 12


def fixed(v: float, decimals: int = DECIMALS) -> str:
    """Fixed-point literal with `decimals` decimals (no exponent; -0 written as 0)."""
    return base_fixed(v, decimals)


def scalar(v: float, decimals: int = 9) -> str:
    """Short fixed-point literal (at least one decimal, at most `decimals`)."""
    s = f"{float(v):.{decimals}f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def accel_percent(params: MotionParams, config: CellConfig) -> float:
    """AccSet's Acc: the largest joint_accel[i] / a_max[i] in percent (at most 100)."""
    return min(100.0, 100.0 * max(a / lim for a, lim in zip(params.joint_accel, config.robot_model().a_max)))


def target_name(k: int, step: ProgramStep) -> str:
    """The jointtarget of waypoint k: jtWp<k>Home, jtWp<k>Via or jtWp<k>View<index>."""
    kind = f"View{int(step.view_index)}" if step.kind == "view" else step.kind.capitalize()
    return f"jtWp{k}{kind}"


def tool_frame(X_FS: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(trans in mm, rot as [q1 = w, q2, q3, q4], q1 >= 0) of the sensor frame in the flange."""
    X = np.asarray(X_FS, dtype=float)
    x, y, z, w = Rotation.from_matrix(X[:3, :3]).as_quat(canonical=True)
    return 1000.0 * X[:3, 3], np.array([w, x, y, z])


def load_axes(payload: Payload) -> tuple[np.ndarray, np.ndarray]:
    """(loaddata's aom as [q1 = w, q2, q3, q4], q1 >= 0; its ix, iy, iz in kg m^2): the principal axes of the
    payload's inertia about its centre of mass in the flange, and the moments about them."""
    moments, R = principal_axes(payload.inertia_F)
    if np.array_equal(R, np.eye(3)):
        return np.array([1.0, 0.0, 0.0, 0.0]), moments
    x, y, z, w = Rotation.from_matrix(R).as_quat(canonical=True)
    return np.array([w, x, y, z]), moments


def _list(values: Sequence[float]) -> str:
    return "[" + ",".join(fixed(v) for v in values) + "]"


# ABB's 7-axis arm, the IRB 14000 YuMi, programs its seventh joint in the jointtarget's first external axis
# eax_a: ABB numbers the arm's joints 1, 2, 7, 3, 4, 5, 6 from the body out, so ABB's joint 7 is the chain's third.
SEVENTH_AXIS = 2          # the chain index of the joint a 7-axis arm's jointtarget holds in eax_a
NO_AXIS = 9e9             # RAPID's value of an external axis that is not connected


def jointtarget_axes(q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(robax rax_1..rax_6, extax eax_a..eax_f) in degrees of the joints q (6 or 7, rad, chain order)."""
    deg = np.degrees(np.asarray(q, dtype=float))
    ext = np.full(6, NO_AXIS)
    if len(deg) == 7:
        ext[0], deg = deg[SEVENTH_AXIS], np.delete(deg, SEVENTH_AXIS)
    return deg, ext


def _jointtarget(q: Sequence[float]) -> str:
    rob, ext = jointtarget_axes(q)
    return f"[{_list(rob)},[{','.join('9E9' if v == NO_AXIS else fixed(v) for v in ext)}]]"


def _check_steps(steps: Sequence[ProgramStep]) -> None:
    check_steps(steps, "vpdrake's MoveAbsJ timing stops at every target (zone fine)")


def _capture_proc(capture: CaptureConfig, capture_s: float) -> list[str]:
    """PROC VpCapture(num view) for the cell's handshake."""
    if capture.handshake == "none":
        return [
            f"  PROC {CAPTURE_NAME}(num view)",
            '    ! Capture handshake "none" (simulation): no sensor is wired; stand still for the capture time.',
            f"    WaitTime {scalar(capture_s)};",
            "  ENDPROC",
        ]
    t = scalar(capture.timeout_s)
    return [
        f"  PROC {CAPTURE_NAME}(num view)",
        f"    ! Trigger the N35 with a pulse on {TRIGGER_SIGNAL} (map it to the cell's digital output "
        f"{capture.trigger_output}), then wait",
        f"    ! for {ACK_SIGNAL} (the cell's input {capture.ack_input}), the N35 PC's acknowledgement: low before "
        "the pulse, high after it.",
        f"    WaitDI {ACK_SIGNAL}, 0 \\MaxTime:={t};",
        f"    PulseDO \\PLength:={scalar(capture.pulse_s)}, {TRIGGER_SIGNAL};",
        f"    WaitDI {ACK_SIGNAL}, 1 \\MaxTime:={t};",
        "  ERROR",
        "    IF ERRNO = ERR_WAIT_MAXTIME THEN",
        f'      ErrWrite "vpdrake capture", "No acknowledgement on {ACK_SIGNAL} within {t} s" '
        '\\RL2:="Check the N35 PC, then press Start to wait again";',
        "      Stop;",
        "      RETRY;",
        "    ENDIF",
        "    RAISE;",
        "  ENDPROC",
    ]


def render_rapid(steps: Sequence[ProgramStep], *, config: CellConfig, params: MotionParams, X_FS: np.ndarray,
                 payload: Payload, header: ProgramHeader, speed_fraction: float = 1.0) -> str:
    """program.mod for the steps (home .. home) in the cell, timed at `params` (synchronised)."""
    _check_steps(steps)
    f = float(speed_fraction)
    if not (math.isfinite(f) and 0.0 < f <= 1.0):
        raise VpdrakeError(f"speed_fraction must be in (0, 1], got {speed_fraction!r}; edit it to a fraction of full "
                           "speed")
    cog, inertia = np.asarray(payload.cog_F, dtype=float), np.asarray(payload.inertia_F, dtype=float)
    if not (payload.mass_kg > 0 and cog.shape == (3,) and np.all(np.isfinite(cog)) and inertia.shape == (3, 3)
            and np.all(np.isfinite(inertia))):
        raise ValueError(f"the payload needs a positive mass, a finite centre of mass and inertia, got {payload}")
    trans, rot = tool_frame(X_FS)
    aom, moments = load_axes(payload)
    load = f"[{fixed(payload.mass_kg)},{_list(1000.0 * cog)},{_list(aom)},{','.join(fixed(v) for v in moments)}]"
    names = [target_name(k, s) for k, s in enumerate(steps)]
    n_views = sum(s.kind == "view" for s in steps)
    c, m = header.cycle, config.motion
    lines = [
        f"MODULE {MODULE}",
        f"  ! vpdrake inspection program (RAPID, {sanitize_name(header.robot)})",
        f"  ! workpiece: {sanitize_name(header.workpiece)}",
        f"  ! part sha256: {sanitize_name(header.part_sha256, 64)}",
        f"  ! plan.json sha256: {sanitize_name(header.plan_sha256, 64)}",
        f"  ! created: {sanitize(header.created, COMMENT_BAD, 64)}",
        f"  ! vpdrake version: {sanitize(header.version, COMMENT_BAD, 32)}",
        f"  ! views: {n_views}",
        f"  ! coverage: {header.coverage_reachable:.4f} of the reachable area, {header.coverage_inspectable:.4f} of "
        "the inspectable area",
        f"  ! cycle: {c['total_s']:.3f} s at speed_fraction 1.0 (motion {c['motion_s']:.3f} s, settle "
        f"{c['settle_s']:.3f} s, capture {c['capture_s']:.3f} s)",
        "  ! Check it with `vpdrake verify` after any edit; only speed_fraction may change.",
        f"  CONST num speed_fraction := {scalar(f)};  ! 0 < speed_fraction <= 1 slows the whole program; the path stays",
        "  ! The N35's optical frame in the flange (mm, unit quaternion) and its load with the bracket: mass kg,",
        "  ! centre of mass in the flange (mm), the principal axes of its inertia (aom, unit quaternion) and the",
        "  ! moments about them (ix, iy, iz, kg m^2).",
        f"  PERS tooldata {TOOL_NAME} := [TRUE,[{_list(trans)},{_list(rot)}],{load}];",
        "  ! The approach to home from wherever the arm stands (untimed); the moves after it are timed (\\T).",
        f"  CONST speeddata {APPROACH_NAME} := [{','.join(scalar(v) for v in APPROACH_SPEED)}];",
        "  ! Axis targets in degrees (rax_1..rax_6: the arm's joints in order; no external axes), home to home."
        if len(steps[0].joints) == 6 else
        "  ! Axis targets in degrees (rax_1, rax_2, eax_a, rax_3..rax_6: the arm's joints in order, its seventh, the "
        "third, in eax_a as ABB's YuMi), home to home.",
        *[f"  CONST jointtarget {name} := {_jointtarget(s.joints)};" for name, s in zip(names, steps)],
        "",
        "  PROC main()",
        "    ! Each timed MoveAbsJ lasts its synchronised time at the cell's per-axis limits over speed_fraction;",
        "    ! the acceleration scales with its square so every move keeps its profile's shape in time.",
        f"    VelSet {scalar(VELSET[0])}, {scalar(VELSET[1])};",
        f"    AccSet {scalar(accel_percent(params, config), DECIMALS)} * speed_fraction * speed_fraction, {scalar(RAMP)};",
    ]
    for k, (name, s) in enumerate(zip(names, steps)):
        t = move_time(steps[k - 1].joints, s.joints, params) if k else 0.0
        timed = f" \\T:={fixed(t)} / speed_fraction" if t > 0 else ""
        what = f"view {int(s.view_index)}" if s.kind == "view" else s.kind
        lines.append(f"    MoveAbsJ {name}, {APPROACH_NAME}{timed}, fine, {TOOL_NAME};  ! {what}")
        if s.kind == "view":
            lines += [f"    WaitTime \\InPos, {scalar(m.settle_s)};  ! settle", f"    {CAPTURE_NAME} {int(s.view_index)};"]
    lines += ["  ENDPROC", "", *_capture_proc(config.capture, m.capture_s), "ENDMODULE"]
    return "\n".join(lines) + "\n"


def plan_header(doc: Mapping[str, Any], plan_text: str, config: CellConfig) -> ProgramHeader:
    """What the program's comment header states about its plan (all from plan.json)."""
    return ProgramHeader(
        workpiece=doc["workpiece"]["name"], part_sha256=doc["workpiece"]["sha256"],
        plan_sha256=hashlib.sha256(plan_text.encode()).hexdigest(), created=doc["created"],
        version=doc["vpdrake_version"], coverage_reachable=float(doc["coverage"]["reachable"]),
        coverage_inspectable=float(doc["coverage"]["inspectable"]),
        cycle={k: float(doc["cycle"][k]) for k in ("motion_s", "settle_s", "capture_s", "total_s")},
        robot=config.robot_model().label)


def rapid_from_plan(doc: Mapping[str, Any], plan_text: str, speed_fraction: float = 1.0) -> str:
    """The program.mod vpdrake writes for plan.json (`doc` parsed from `plan_text`, its exact text)."""
    from vpdrake.controllers.rapid import motion_params

    try:
        config = cell_config_from_dict(doc["cell"])
        return render_rapid(program_steps(doc), config=config, params=motion_params(config),
                            X_FS=np.asarray(doc["sensor"]["X_FS"], dtype=float),
                            payload=Payload.from_dict(doc["program"]["payload"]),
                            header=plan_header(doc, plan_text, config), speed_fraction=speed_fraction)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise VpdrakeError(f"plan.json cannot make a RAPID program ({type(e).__name__}: "
                           f"{' '.join(str(e).split())[:120]}); re-run `vpdrake plan`") from None


# --- the turntable (vpdrake.setups.turntable_program composes a fixture's angle groups into one program) ----

TURN_NAME = "VpTurnTable"


def _turn_proc(command) -> list[str]:
    """PROC VpTurnTable(num angle) for the cell's turntable command (vpdrake.cell.turntable)."""
    if command.kind == "function":
        return [f"  PROC {TURN_NAME}(num angle)",
                f"    ! The integrator's {command.function} turns the table to angle (deg), returning in position.",
                f"    {command.function} angle;", "  ENDPROC"]
    return [
        f"  PROC {TURN_NAME}(num angle)",
        "    ! Step the table to its next programmed angle: a pulse on doVpTable (map it to the cell's output "
        f"{command.output}),",
        f"    ! then diVpTableInPos (the cell's input {command.ack_input}) low, then high, each within "
        f"{scalar(command.timeout_s)} s.",
        f"    WaitDI diVpTableInPos, 0 \\MaxTime:={scalar(command.timeout_s)};",
        f"    PulseDO \\PLength:={scalar(command.pulse_s)}, doVpTable;",
        f"    WaitDI diVpTableInPos, 1 \\MaxTime:={scalar(command.timeout_s)};",
        "  ERROR",
        "    IF ERRNO = ERR_WAIT_MAXTIME THEN",
        '      ErrWrite "vpdrake turntable", "the turntable is not in position; check it, then press Start";',
        "      Stop;",
        "      RETRY;",
        "    ENDIF",
        "  ENDPROC",
    ]


def turn_line(angle_deg: float) -> str:
    """The program.mod line that turns the table to angle_deg."""
    return f"    {TURN_NAME} {angle_deg:.6f};  ! turntable"


def with_turntable(texts: Mapping[str, str], turns: Sequence[tuple[int, float]], command) -> dict[str, str]:
    """program.mod with the table turned to each angle after MoveAbsJ k (turns: (k, angle deg)), the arm at home."""
    out = with_turn_lines(texts[MAIN_FILE].rstrip("\n").split("\n"), "    MoveAbsJ ", turns, turn_line)
    end = out.index("ENDMODULE")
    return {MAIN_FILE: "\n".join([*out[:end], "", *_turn_proc(command), *out[end:]]) + "\n"}
