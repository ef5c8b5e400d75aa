"""URScript export of an inspection plan for a real UR10e (offline programming), and its parser."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vpdrake.util.atomic import write_text_atomic
from vpdrake.util.errors import VpdrakeError

STEP_KINDS = ("via", "view")

_NAME_BAD = re.compile(r"[^A-Za-z0-9_.\-]")
# Header fields such as ISO dates need ':' and '+'; still nothing that can end a comment line.
_COMMENT_BAD = re.compile(r"[^A-Za-z0-9_.\-:+]")
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# Words a program name must not shadow: URScript keywords and the names this program defines.
_RESERVED = frozenset({
    "def", "end", "if", "elif", "else", "while", "for", "return", "thread", "run", "kill", "halt",
    "global", "local", "and", "or", "not", "xor", "True", "False", "sec", "capture", "speed", "accel",
    "settle", "movej", "movel", "sleep", "textmsg",
})

_FLOAT = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_MOVEJ = re.compile(r"^\s*movej\(\s*\[(?P<q>[^\]]*)\]\s*,[^)]*\)\s*(?:#\s*(?P<marker>.*?))?\s*$")
_MARKER = re.compile(r"^(?P<kind>home|via|view)(?:\s+(?P<index>\d+))?\b")


@dataclass(frozen=True)
class ProgramStep:
    """One program step: "via" (collision-avoiding via-point) or "view" (stop, settle, capture); joints (6,) rad."""

    kind: str
    joints: np.ndarray
    view_index: int | None = None


def sanitize_name(text: str, max_len: int = 64) -> str:
    """Make `text` safe inside a program: keep [A-Za-z0-9_.-], replace the rest with '_', truncate; never empty."""
    return _sanitize(text, _NAME_BAD, max_len)


def _sanitize(text: str, bad: re.Pattern[str], max_len: int) -> str:
    """Replace every character `bad` matches with '_' and truncate to `max_len` (>= 1); '_' if nothing is left."""
    cleaned = bad.sub("_", str(text))[: max(1, int(max_len))]
    return cleaned or "_"


def _joints6(q: np.ndarray, what: str) -> np.ndarray:
    """Validate a (6,) finite joint vector (rad) and return it as float64."""
    arr = np.asarray(q, dtype=float)
    if arr.shape != (6,):
        raise ValueError(f"{what}: expected 6 joint values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: joint values must be finite, got {arr.tolist()}")
    return arr


def _positive(value: float, what: str) -> float:
    """Validate a strictly positive finite number (speeds, accelerations, times)."""
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise VpdrakeError(f"{what} must be a positive number, got {value!r}")
    return v


def _num(v: float) -> str:
    """Fixed-point literal: no exponent (safe for any URScript parser), 1e-12 rad resolution."""
    s = f"{v:.12f}"
    return "0.000000000000" if s == "-0.000000000000" else s


def _scalar(v: float) -> str:
    """Short fixed-point literal for a parameter (no exponent, at least one decimal)."""
    s = f"{v:.9f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def _movej(q: np.ndarray, marker: str) -> str:
    """One movej line with its kind marker as a trailing comment (the parser reads it back)."""
    return f"  movej([{', '.join(_num(v) for v in q)}], a=accel, v=speed)  # {marker}"


def render_urscript(steps: list[ProgramStep], *, q_home: np.ndarray, workpiece: str, sha256: str,
                    version: str, created: str, joint_speed: float = 1.05, joint_accel: float = 1.4,
                    settle_s: float = 0.5, program_name: str = "vpdrake_inspection") -> str:
    """URScript program: home, every via/view step (joints rad; speed rad/s, accel rad/s^2, settle s), home."""
    if not _IDENTIFIER.fullmatch(program_name) or program_name in _RESERVED:
        raise VpdrakeError(f"program name {program_name!r} is not a usable URScript identifier; "
                           "use letters, digits and '_' (not starting with a digit, not a keyword)")
    speed = _positive(joint_speed, "joint speed (rad/s)")
    accel = _positive(joint_accel, "joint acceleration (rad/s^2)")
    settle = _positive(settle_s, "settle time (s)")
    home = _joints6(q_home, "home")

    body: list[str] = []
    n_views = 0
    for i, step in enumerate(steps):
        q = _joints6(step.joints, f"step {i} ({step.kind})")
        if step.kind == "via":
            body.append(_movej(q, "via"))
        elif step.kind == "view":
            idx = step.view_index
            if idx is None or isinstance(idx, bool) or int(idx) != idx or int(idx) < 0:
                raise ValueError(f"step {i}: a view step needs a non-negative integer view_index, got {idx!r}")
            idx = int(idx)
            body.append(_movej(q, f"view {idx}"))
            # movej blocks until the robot stops, so only the mechanical settling time remains.
            body.append("  sleep(settle)")
            body.append(f"  capture({idx})")
            n_views += 1
        else:
            raise ValueError(f"step {i}: kind must be one of {STEP_KINDS}, got {step.kind!r}")

    lines = [
        "# vpdrake inspection program (URScript, UR10e)",
        f"# workpiece: {sanitize_name(workpiece)}",
        f"# sha256: {sanitize_name(sha256, 64)}",
        f"# created: {_sanitize(created, _COMMENT_BAD, 64)}",
        f"# vpdrake version: {_sanitize(version, _COMMENT_BAD, 32)}",
        f"# views: {n_views}",
        "# Joint targets are in rad, in the order base, shoulder, elbow, wrist 1, wrist 2, wrist 3.",
        f"def {program_name}():",
        f"  speed = {_scalar(speed)}",
        f"  accel = {_scalar(accel)}",
        f"  settle = {_scalar(settle)}",
        "  def capture(index):",
        "    # Cell integrator: replace this body with the Ensenso N35 trigger of this cell.",
        '    textmsg("vpdrake capture view ", index)',
        "    set_standard_digital_out(0, True)",
        "    sleep(0.1)",
        "    set_standard_digital_out(0, False)",
        "  end",
        _movej(home, "home"),
        *body,
        _movej(home, "home"),
        "end",
        f"{program_name}()",
    ]
    return "\n".join(lines) + "\n"


def write_urscript(path: str | Path, steps: list[ProgramStep], **kw: object) -> None:
    """Render (see render_urscript for keywords) and write the program atomically."""
    write_text_atomic(path, render_urscript(steps, **kw))  # type: ignore[arg-type]


def parse_urscript(text: str) -> list[tuple[str, np.ndarray]]:
    """Movej targets in program order: [("home"|"via"|"view", joints (6,) rad), ...]."""
    out: list[tuple[str, np.ndarray]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.lstrip().startswith("movej("):
            continue
        m = _MOVEJ.match(line)
        if m is None:
            raise VpdrakeError(f"line {lineno}: cannot read the movej target: {line.strip()[:80]!r}")
        values = [v.strip() for v in m.group("q").split(",")]
        if len(values) != 6 or not all(re.fullmatch(_FLOAT, v) for v in values):
            raise VpdrakeError(f"line {lineno}: a movej target needs 6 numbers, got {m.group('q').strip()[:80]!r}")
        marker = _MARKER.match(m.group("marker") or "")
        if marker is None:
            raise VpdrakeError(f"line {lineno}: movej without a '# home', '# via' or '# view N' marker")
        out.append((marker.group("kind"), np.array([float(v) for v in values])))
    return out
