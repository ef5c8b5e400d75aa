"""URScript export of an inspection plan for a real UR arm: a pure function of plan.json (and the cell in it).

The program sets the TCP (the N35's optical frame in the flange frame `tool0`) and the payload
(sensor and bracket: `set_target_payload(m, cog, inertia)`, the inertia tensor about the centre of
mass in the flange axes as [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]; not the deprecated `set_payload`), runs
every movej at the cell's speed and acceleration scaled by one `speed_fraction` variable, settles
and captures at each view with the cell's capture handshake, and returns home. `vpdrake verify`
regenerates it from plan.json and compares line by line, so everything here must depend on
plan.json alone.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from vpdrake.cell.config import CaptureConfig, cell_config_from_dict
from vpdrake.cell.sensor_mount import Payload
from vpdrake.controllers.base import check_steps, with_turn_lines
from vpdrake.planning.movej import MotionParams
from vpdrake.util.atomic import write_text_atomic
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.names import COMMENT_BAD, sanitize, sanitize_name

PROGRAM_NAME = "vpdrake_inspection"

# How the speed-fraction line reads; verify takes the integrator's value from it.
SPEED_FRACTION_LINE = re.compile(r"^  speed_fraction = (?P<value>[0-9.]+)(?:  #.*)?$")


@dataclass(frozen=True)
class ProgramStep:
    """One movej target: "home", "via" (collision-avoiding via-point) or "view" (stop, settle, capture); joints (6,) rad."""

    kind: str
    joints: np.ndarray
    view_index: int | None = None
    blend_m: float | None = None  # m, r at a via (None: the cell's blend_m); plan.json records each via's own


@dataclass(frozen=True)
class ProgramHeader:
    """What the program's comment header states about its plan (all from plan.json)."""

    workpiece: str
    part_sha256: str
    plan_sha256: str
    created: str
    version: str
    coverage_reachable: float
    coverage_inspectable: float
    cycle: Mapping[str, float]   # motion_s, settle_s, capture_s, total_s
    robot: str                   # the arm's label (plan.json's cell.robot)


def _num(v: float) -> str:
    """Fixed-point literal: no exponent (safe for any URScript parser), 1e-12 resolution."""
    s = f"{v:.12f}"
    return "0.000000000000" if s == "-0.000000000000" else s


def _scalar(v: float) -> str:
    """Short fixed-point literal for a parameter (no exponent, at least one decimal)."""
    s = f"{v:.9f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def _await_input(name: str, inp: int, what: str, timeout: float, message: str, title: str) -> list[str]:
    """A URScript function `name(level)` waiting until standard digital input `inp` reads level, stopping the
    program with an error popup after `timeout` s (the capture's acknowledgement, the turntable's in-position)."""
    return [
        f"  def {name}(level):",
        f"    # Wait until standard digital input {inp} ({what}) reads level;",
        f"    # after {_scalar(timeout)} s stop the program with an error popup.",
        "    waited = 0.0",
        f"    while get_standard_digital_in({inp}) != level:",
        f"      if waited >= {_scalar(timeout)}:",
        f'        popup("{message}", "{title}", error=True, blocking=True)',
        "        halt",
        "      end",
        "      sleep(0.01)",
        "      waited = waited + 0.01",
        "    end",
        "  end",
    ]


def _list(values: Sequence[float]) -> str:
    return ", ".join(_num(float(v)) for v in values)


def pose_vector(X: np.ndarray) -> np.ndarray:
    """UR pose p[x, y, z, rx, ry, rz] (m, rotation vector in rad) of a 4x4 transform."""
    X = np.asarray(X, dtype=float)
    return np.concatenate([X[:3, 3], Rotation.from_matrix(X[:3, :3]).as_rotvec()])


def _check_steps(steps: Sequence[ProgramStep]) -> list[ProgramStep]:
    """Home first and last, views with distinct non-negative indices, finite 6-joint targets (URScript blends)."""
    return check_steps(steps)


def _capture_function(capture: CaptureConfig, capture_s: float) -> list[str]:
    """The capture(index) function (and its helper) for the cell's handshake."""
    if capture.handshake == "none":
        return [
            "  def capture(index):",
            '    # Capture handshake "none" (simulation): no sensor is wired; stand still for the capture time.',
            '    textmsg("vpdrake capture view ", index)',
            f"    sleep({_scalar(capture_s)})",
            "  end",
        ]
    out, inp, timeout = capture.trigger_output, capture.ack_input, capture.timeout_s
    message = (f"vpdrake: no capture acknowledgement on standard digital input {inp} within "
               f"{_scalar(timeout)} s; check the N35 PC, then restart the program")
    return [
        *_await_input("await_ack", inp, "the N35 PC's acknowledgement", timeout, message, "vpdrake capture"),
        "  def capture(index):",
        f"    # Trigger the N35 with a pulse on standard digital output {out}, then wait for its acknowledgement.",
        '    textmsg("vpdrake capture view ", index)',
        "    await_ack(False)",
        f"    set_standard_digital_out({out}, True)",
        f"    sleep({_scalar(capture.pulse_s)})",
        f"    set_standard_digital_out({out}, False)",
        "    await_ack(True)",
        "  end",
    ]


def render_urscript(steps: Sequence[ProgramStep], *, motion: MotionParams, capture: CaptureConfig,
                    X_FS: np.ndarray, payload: Payload, header: ProgramHeader,
                    speed_fraction: float = 1.0) -> str:
    """The URScript program: TCP, payload, speed/accel/settle variables, capture handshake, every step's movej."""
    steps = _check_steps(steps)
    f = float(speed_fraction)
    if not (math.isfinite(f) and 0.0 < f <= 1.0):
        raise VpdrakeError(f"speed_fraction must be in (0, 1], got {speed_fraction!r}; edit it to a fraction of full speed")
    inertia = np.asarray(payload.inertia_F, dtype=float)
    if not (payload.mass_kg > 0 and np.all(np.isfinite(payload.cog_F)) and inertia.shape == (3, 3)
            and np.all(np.isfinite(inertia)) and np.all(np.diag(inertia) >= 0)):
        raise ValueError(f"payload needs a positive mass, a finite centre of mass and a finite inertia tensor with "
                         f"Ixx, Iyy, Izz >= 0, got {payload}")
    tcp = pose_vector(X_FS)
    cyc = header.cycle
    n_views = sum(s.kind == "view" for s in steps)
    lines = [
        f"# vpdrake inspection program (URScript, {sanitize_name(header.robot)})",
        f"# workpiece: {sanitize_name(header.workpiece)}",
        f"# part sha256: {sanitize_name(header.part_sha256, 64)}",
        f"# plan.json sha256: {sanitize_name(header.plan_sha256, 64)}",
        f"# created: {sanitize(header.created, COMMENT_BAD, 64)}",
        f"# vpdrake version: {sanitize(header.version, COMMENT_BAD, 32)}",
        f"# views: {n_views}",
        f"# coverage: {header.coverage_reachable:.4f} of the reachable area, "
        f"{header.coverage_inspectable:.4f} of the inspectable area",
        f"# cycle: {cyc['total_s']:.3f} s at speed_fraction 1.0 (motion {cyc['motion_s']:.3f} s, "
        f"settle {cyc['settle_s']:.3f} s, capture {cyc['capture_s']:.3f} s)",
        "# Joint targets in rad: base, shoulder, elbow, wrist 1, wrist 2, wrist 3. TCP: the N35's optical",
        "# frame (midway between its cameras, +z along the optical axis) in the tool flange frame.",
        "# Check it with `vpdrake verify` after any edit; only speed_fraction may change.",
        f"def {PROGRAM_NAME}():",
        f"  set_tcp(p[{_list(tcp)}])",
        f"  set_target_payload({_scalar(payload.mass_kg)}, [{_list(payload.cog_F)}], "
        f"[{_list(payload.inertia_vector())}])",
        f"  speed_fraction = {_scalar(f)}  # 0 < speed_fraction <= 1 slows the whole program; the path stays",
        f"  speed = {_scalar(motion.speed)} * speed_fraction",
        # Acceleration scales with the square so every move keeps its profile's shape in time.
        f"  accel = {_scalar(motion.accel)} * speed_fraction * speed_fraction",
        f"  settle = {_scalar(motion.settle_s)}",
        *_capture_function(capture, motion.capture_s),
    ]
    for s in steps:
        q = _list(s.joints)
        r = motion.blend_m if s.blend_m is None else s.blend_m
        if s.kind == "via" and r > 0:
            # Blends only through via-points: at a view the sensor must stand still.
            lines.append(f"  movej([{q}], a=accel, v=speed, r={_scalar(r)})  # via")
        elif s.kind == "view":
            # movej blocks until the robot stops, so only the mechanical settling time remains.
            lines += [f"  movej([{q}], a=accel, v=speed)  # view {int(s.view_index)}", "  sleep(settle)",
                      f"  capture({int(s.view_index)})"]
        else:
            lines.append(f"  movej([{q}], a=accel, v=speed)  # {s.kind}")
    lines += ["end", f"{PROGRAM_NAME}()"]
    return "\n".join(lines) + "\n"


def program_steps(doc: Mapping[str, Any]) -> list[ProgramStep]:
    """The movej targets a plan.json document lists (program.waypoints), home to home."""
    return [ProgramStep(w["kind"], np.asarray(w["joints"], dtype=float), w.get("view"),
                        float(w["blend_m"]) if "blend_m" in w else None)
            for w in doc["program"]["waypoints"]]


def program_from_plan(doc: Mapping[str, Any], plan_text: str, speed_fraction: float = 1.0) -> str:
    """The program vpdrake writes for plan.json (`doc` parsed from `plan_text`, the file's exact text)."""
    try:
        config = cell_config_from_dict(doc["cell"])
        from vpdrake.controllers.urscript import motion_params

        motion = motion_params(config)
        payload = Payload.from_dict(doc["program"]["payload"])
        header = ProgramHeader(
            workpiece=doc["workpiece"]["name"], part_sha256=doc["workpiece"]["sha256"],
            plan_sha256=hashlib.sha256(plan_text.encode()).hexdigest(), created=doc["created"],
            version=doc["vpdrake_version"], coverage_reachable=float(doc["coverage"]["reachable"]),
            coverage_inspectable=float(doc["coverage"]["inspectable"]),
            cycle={k: float(doc["cycle"][k]) for k in ("motion_s", "settle_s", "capture_s", "total_s")},
            robot=config.robot_model().label)
        steps = program_steps(doc)
        X_FS = np.asarray(doc["sensor"]["X_FS"], dtype=float)
        return render_urscript(steps, motion=motion, capture=config.capture, X_FS=X_FS, payload=payload,
                               header=header, speed_fraction=speed_fraction)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise VpdrakeError(f"plan.json cannot make a program ({type(e).__name__}: {' '.join(str(e).split())[:120]}); "
                           "re-run `vpdrake plan`") from None


def write_program(path, doc: Mapping[str, Any], plan_text: str) -> None:
    """Render the program of a plan.json document and write it atomically."""
    write_text_atomic(path, program_from_plan(doc, plan_text))


def parse_urscript(text: str) -> list[tuple[str, np.ndarray]]:
    """Movej targets in program order by their markers: [("home"|"via"|"view", joints (6,) rad), ...]."""
    from vpdrake.controllers.urscript.reader import read_program

    return [(m.marker_kind, m.q) for m in read_program(text).moves]


# --- the turntable (vpdrake.setups.turntable_program composes a fixture's angle groups into one program) ----

TURN_FUNCTION = "turn_table"


def _turn_function(command) -> list[str]:
    """turn_table(angle) (and its wait) for the cell's turntable command (vpdrake.cell.turntable)."""
    if command.kind == "function":
        return [f"  def {TURN_FUNCTION}(angle):",
                f"    # The integrator's {command.function}(angle) turns the table to angle (deg) and returns in position.",
                '    textmsg("vpdrake turntable to ", angle)',
                f"    {command.function}(angle)",
                "  end"]
    out, inp, timeout = command.output, command.ack_input, command.timeout_s
    message = (f"vpdrake: the turntable is not in position (standard digital input {inp}) within "
               f"{_scalar(timeout)} s; check the table, then restart the program")
    return [
        *_await_input("await_table", inp, "the turntable's in-position line", timeout, message, "vpdrake turntable"),
        f"  def {TURN_FUNCTION}(angle):",
        f"    # Step the table to its next programmed angle (angle, deg): a pulse on standard digital output {out},",
        f"    # then wait for its in-position line (low first, so a stuck line is caught).",
        '    textmsg("vpdrake turntable to ", angle)',
        "    await_table(False)",
        f"    set_standard_digital_out({out}, True)",
        f"    sleep({_scalar(command.pulse_s)})",
        f"    set_standard_digital_out({out}, False)",
        "    await_table(True)",
        "  end",
    ]


def turn_line(angle_deg: float) -> str:
    """The program line that turns the table to angle_deg."""
    return f"  {TURN_FUNCTION}({angle_deg:.6f})  # turntable"


def with_turntable(texts: Mapping[str, str], turns: Sequence[tuple[int, float]], command) -> dict[str, str]:
    """program.script with the table turned to each angle after move k (turns: (k, angle deg)), the arm at home."""
    out = with_turn_lines(texts["program.script"].split("\n"), "  movej(", turns, turn_line)
    first = next(n for n, line in enumerate(out) if line.startswith("  movej("))
    # nested functions come before the first move, as capture()'s
    return {"program.script": "\n".join([*out[:first], *_turn_function(command), *out[first:]])}
