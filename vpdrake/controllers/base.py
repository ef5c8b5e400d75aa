"""What a controller plug-in provides, and what `verify` gets back from it.

A controller package (vpdrake/controllers/NAME/) exposes `CONTROLLER`, a `Controller`: its motion
timing (MotionParams for the cell, which the ordering cost, the timeline, the logs and `verify`
all use), its program writer (plan.json -> the files the controller runs) and its reader for
`verify` (those files -> checks and the program as the controller would run it).
"""

from __future__ import annotations

import math

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vpdrake.planning.movej import MotionParams


@dataclass(frozen=True)
class Check:
    """One verdict: what was checked, whether it passed, and where (program line numbers) if not."""

    name: str
    ok: bool
    detail: str


@dataclass(frozen=True)
class ProgramRun:
    """A program as its controller runs it: the moves' targets, the timing it states, and where each step is.

    waypoints: (kind, q (6,) rad, view index or None, blend radius m) per move target, home to home;
    lines: per waypoint, the program line of its move, its settle wait and its capture (None where absent),
    in `file`; fraction: the speed fraction (override) the integrator set, 0 < f <= 1.
    """

    waypoints: list[tuple[str, np.ndarray, int | None, float]]
    params: MotionParams
    lines: list[tuple[int, int | None, int | None]]
    fraction: float
    file: str


@dataclass(frozen=True)
class Controller:
    """A controller plug-in: its name, the files it writes (the main one first) and its three functions."""

    name: str                     # e.g. "urscript"; cell.yaml's `controller:` and robot.yaml's `controller:`
    language: str                 # e.g. "URScript", for messages and the docs
    program_files: tuple[str, ...]  # written into the plan folder; `verify` takes the first
    # The cell's motion as this controller runs it (per-joint limits, or UR's leading-joint movej).
    motion_params: Callable[[Any], MotionParams]
    # plan.json (parsed, and its exact text) -> {file name: text}; speed_fraction as the integrator may set it.
    program_texts: Callable[[Mapping[str, Any], str, float], dict[str, str]]
    # The program files' bytes beside plan.json -> checks (text, statements, limits, targets...) and the run.
    read_program: Callable[[Mapping[str, bytes], Mapping[str, Any], str, Any], tuple[list[Check], ProgramRun | None]]
    axes: tuple[int, ...] = (6,)  # the arms' joint counts its programs carry (RAPID: a seventh in extax eax_a)

    def write_program(self, folder: Path, doc: Mapping[str, Any], plan_text: str) -> list[Path]:
        """Write the program files into `folder` (atomically each); their paths."""
        from vpdrake.util.atomic import write_text_atomic

        out = []
        for name, text in self.program_texts(doc, plan_text, 1.0).items():
            path = Path(folder) / name
            write_text_atomic(path, text)
            out.append(path)
        return out


# Relative slack on limits: rounding of printed numbers, never a real excess.
LIMIT_SLACK = 1e-9
TARGET_TOLERANCE_RAD = 1e-9     # programs print 12 decimals or more


def number(v: Any) -> float | None:
    """v as a float if it is a number (not a bool), else None."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _excerpt(line: str, start: int, width: int = 70) -> str:
    """`width` characters of `line` from `start`, marked with '...' when cut at the front."""
    return ("..." if start else "") + line[start:start + width].strip()


def text_check(found: list[str], expected: list[str], fraction: float) -> Check:
    """The program's lines against those vpdrake writes for plan.json: the first differing line."""
    for n, (a, b) in enumerate(zip(found, expected), start=1):
        if a != b:
            # Show both lines from a little before the first differing character (long movej lines).
            col = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
            start = max(0, col - 30)
            return Check("program text", False, f"line {n} is {_excerpt(a, start)!r}, vpdrake writes "
                                                f"{_excerpt(b, start)!r} for this plan.json (from column {col + 1})")
    if len(found) != len(expected):
        n = min(len(found), len(expected)) + 1
        what = "has extra lines" if len(found) > len(expected) else "ends early"
        return Check("program text", False, f"the program {what} from line {n} on (vpdrake writes "
                                            f"{len(expected)} lines for this plan.json)")
    return Check("program text", True, f"identical to what vpdrake writes for plan.json ({len(found)} lines, "
                                       f"speed_fraction {fraction:g})")


def segment_lines(run: ProgramRun, kinds: list[str]) -> list[int]:
    """The program line each timeline segment runs (kinds: "move", "settle", "capture" in timeline order)."""
    lines, k = [], 0
    for kind in kinds:
        if kind == "move":
            k += 1
            lines.append(run.lines[k][0])
        elif kind == "capture":
            lines.append(run.lines[k][2])
        else:
            lines.append(run.lines[k][1])
    return lines


# --- what `verify` says it could not check, and the figures a program's header claims -------------------

NOT_CHECKED = "not checked: "


def not_checked(name: str, why: str) -> Check:
    """A line for a figure verify cannot judge against anything outside the folder: ok, saying why not checked."""
    return Check(name, True, NOT_CHECKED + why)


def is_not_checked(check: Check) -> bool:
    """Whether a Check is a 'not checked' line (vpdrake verify prints it as such, never as a pass)."""
    return check.ok and check.detail.startswith(NOT_CHECKED)


# Every controller's writer puts the same header lines at the top of its program, behind its comment mark
# (URScript '#', KRL ';', RAPID '!'): the part's and plan.json's sha256, the views, coverage and cycle.
_HEADER_LINE = re.compile(r"^\s*[#;!]\s*(part sha256|plan\.json sha256|views|coverage|cycle): (.*?)\s*$")
_HEADER_COVERAGE = re.compile(r"^(?P<reachable>\d+\.\d+) of the reachable area, (?P<inspectable>\d+\.\d+) of the "
                              r"inspectable area$")
_HEADER_CYCLE = re.compile(r"^(?P<total_s>\d+\.\d+) s at speed_fraction 1\.0 \(motion (?P<motion_s>\d+\.\d+) s, "
                           r"settle (?P<settle_s>\d+\.\d+) s, capture (?P<capture_s>\d+\.\d+) s\)$", re.IGNORECASE)


def header_claims(data: bytes | str) -> dict[str, Any]:
    """The figures a program's header comment claims (the first line of each kind; absent keys: no such line).

    {"part_sha256": str, "plan_sha256": str, "views": int, "coverage": {"reachable", "inspectable"},
    "cycle": {"total_s", "motion_s", "settle_s", "capture_s"}}; a line that does not read as vpdrake writes it
    is given as the raw text under the same key (a str instead of a number or a dict).
    """
    text = data.decode("utf-8", errors="replace") if isinstance(data, bytes) else data
    out: dict[str, Any] = {}
    for line in text.splitlines():
        m = _HEADER_LINE.match(line)
        if m is None:
            continue
        key, value = m.group(1), m.group(2)
        name = {"part sha256": "part_sha256", "plan.json sha256": "plan_sha256"}.get(key, key)
        if name in out:
            continue
        if name == "views":
            out[name] = int(value) if value.isdigit() else value
        elif name in ("coverage", "cycle"):
            fm = (_HEADER_COVERAGE if name == "coverage" else _HEADER_CYCLE).match(value)
            out[name] = {k: float(v) for k, v in fm.groupdict().items()} if fm else value
        else:
            out[name] = value
    return out


def speed_fraction(lines: list[str], pattern) -> float:
    """The integrator's speed fraction, read from the line `pattern` (a compiled regex with a `value` group)
    matches: the one value an edit may change; 1.0 where the line is missing or unreadable."""
    for line in lines:
        m = pattern.match(line)
        if m:
            try:
                f = float(m.group("value"))
            except ValueError:
                return 1.0
            return f if math.isfinite(f) and 0 < f <= 1 else 1.0
    return 1.0


STEP_KINDS = ("home", "via", "view")


def check_steps(steps, no_blend: str | None = None) -> list:
    """A program's move targets (ProgramStep: kind, joints, view_index, blend_m) as every writer needs them: home
    first and last, 6 finite joints each, views with distinct non-negative integer indices; ValueError otherwise.
    `no_blend`: why this controller cannot blend (a step with a blend radius is then a VpdrakeError saying so)."""
    from vpdrake.util.errors import VpdrakeError

    if len(steps) < 2 or steps[0].kind != "home" or steps[-1].kind != "home":
        raise ValueError("a program's steps start and end at home")
    seen: set[int] = set()
    for i, s in enumerate(steps):
        if s.kind not in STEP_KINDS:
            raise ValueError(f"step {i}: kind must be one of {STEP_KINDS}, got {s.kind!r}")
        q = np.asarray(s.joints, dtype=float)
        if q.shape != np.shape(steps[0].joints) or len(q) not in (6, 7) or not np.all(np.isfinite(q)):
            raise ValueError(f"step {i} ({s.kind}): joints must be 6 or 7 finite values (rad), as many as the first "
                             f"step's, got {s.joints!r}")
        if s.kind == "view":
            idx = s.view_index
            if idx is None or isinstance(idx, bool) or int(idx) != idx or int(idx) < 0 or int(idx) in seen:
                raise ValueError(f"step {i}: a view needs a new non-negative integer view_index, got {idx!r}")
            seen.add(int(idx))
        if no_blend is not None and s.blend_m:
            raise VpdrakeError(f"plan.json blends at waypoint {i} (r = {s.blend_m:g} m); {no_blend}: re-plan with "
                               "motion.blend_m: 0")
    return list(steps)


def fixed(v: float, decimals: int) -> str:
    """Fixed-point literal with `decimals` decimals (no exponent; -0 written as 0), as KRL and RAPID read numbers."""
    s = f"{float(v):.{decimals}f}"
    return s[1:] if s.startswith("-") and float(s) == 0 else s


def with_turn_lines(lines: list[str], move_prefix: str, turns, turn_line: Callable[[float], str]) -> list[str]:
    """A program's lines with `turn_line(angle)` after its k-th move for each (k, angle deg) of `turns`; the moves
    are the lines starting with `move_prefix` (every controller's turntable program is its plain one plus these)."""
    moves = [n for n, line in enumerate(lines) if line.startswith(move_prefix)]
    after = {moves[k]: a for k, a in turns}
    out = []
    for n, line in enumerate(lines):
        out.append(line)
        if n in after:
            out.append(turn_line(after[n]))
    return out
