"""An independent reading of a URScript program's timing, for tests: its own parser, its own movej profile.

Nothing here imports vpdrake. The program is read statement by statement: assignments of numbers
(`speed = 2.0 * speed_fraction`), `movej([...], a=..., v=...[, r=...])`, `sleep(...)` and calls of the
program's own functions (`capture(0)`), whose unconditional sleeps count; a function that waits on a
digital input (`get_standard_digital_in`) is reported, since how long the sensor takes to answer is
not in the program.

UR's movej is a synchronised trapezoid per move: the leading joint (largest |dq|) runs at speed v
and acceleration a, t = |dq| / v + v / a when |dq| > v^2 / a, else 2 sqrt(|dq| / a) (a triangle);
every move starts and ends at rest. A via with a blend radius r > 0 lets the next move start
before the robot reaches the via: by vpdrake's documented rule (docs/motion.md) the overlap is
tau = sqrt(2 (r / reach) / a) capped at the ramp (v_peak / a) of either move, reach the arm's reach.
"""

from __future__ import annotations

import ast
import math
import re
from dataclasses import dataclass, field

_ASSIGN = re.compile(r"^\s*(?P<name>[A-Za-z_]\w*)\s*=\s*(?P<expr>[^#]+?)\s*(?:#.*)?$")
_MOVEJ = re.compile(r"^\s*movej\(\s*\[(?P<q>[^\]]*)\]\s*(?P<kw>(?:,\s*\w+\s*=\s*[^,)]+)*)\s*\)\s*(?:#\s*(?P<tag>.*))?$")
_SLEEP = re.compile(r"^\s*sleep\((?P<expr>[^)]*)\)\s*$")
_CALL = re.compile(r"^\s*(?P<name>[A-Za-z_]\w*)\((?P<args>[^)]*)\)\s*$")
_DEF = re.compile(r"^\s*def\s+(?P<name>\w+)\((?P<args>[^)]*)\):\s*$")


def trapezoid_time(d: float, v: float, a: float) -> float:
    """Rest-to-rest duration (s) of a leading-joint travel d (rad) at speed v and acceleration a."""
    d = abs(d)
    if d == 0.0:
        return 0.0
    return d / v + v / a if d > v * v / a else 2.0 * math.sqrt(d / a)


def ramp_time(d: float, v: float, a: float) -> float:
    """Duration (s) of the acceleration (or deceleration) of that move."""
    return min(v, math.sqrt(abs(d) * a)) / a


def _eval(expr: str, env: dict[str, float]) -> float:
    """A number from +, -, *, / over literals and earlier variables; anything else is an error."""
    def ev(n):
        if isinstance(n, ast.Expression):
            return ev(n.body)
        if isinstance(n, ast.Constant) and isinstance(n.value, (int, float)) and not isinstance(n.value, bool):
            return float(n.value)
        if isinstance(n, ast.Name):
            return env[n.id]
        if isinstance(n, ast.UnaryOp) and isinstance(n.op, (ast.USub, ast.UAdd)):
            return -ev(n.operand) if isinstance(n.op, ast.USub) else ev(n.operand)
        if isinstance(n, ast.BinOp) and isinstance(n.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
            x, y = ev(n.left), ev(n.right)
            return {ast.Add: x + y, ast.Sub: x - y, ast.Mult: x * y, ast.Div: x / y}[type(n.op)]
        raise ValueError(f"not a number expression: {expr!r}")
    return ev(ast.parse(expr.strip(), mode="eval"))


@dataclass
class Move:
    q: list[float]
    a: float
    v: float
    r: float
    tag: str


@dataclass
class Reading:
    """What the program does, in order: its movej targets (with a, v, r), sleeps and function calls."""

    moves: list[Move] = field(default_factory=list)
    variables: dict[str, float] = field(default_factory=dict)
    sleeps: list[float] = field(default_factory=list)                # sleep(...) in the main program
    calls: list[tuple[str, float, bool]] = field(default_factory=list)  # (function, its own sleeps, waits on input)


def _blocks(text: str) -> dict[str, list[tuple[int, str]]]:
    """Each def's statements as (nesting depth inside it, statement), comments dropped, in file order."""
    bodies: dict[str, list[tuple[int, str]]] = {}
    stack: list[str] = []   # open blocks: a def's name, or "while" / "if"
    for raw in text.splitlines():
        s = raw.strip() if _MOVEJ.match(raw) else raw.split("#", 1)[0].strip()
        if not s:
            continue
        m = _DEF.match(s)
        if m:
            stack.append("def " + m["name"])
            bodies[m["name"]] = []
            continue
        if s == "end":
            stack.pop()
            continue
        defs = [i for i, o in enumerate(stack) if o.startswith("def ")]
        if defs:   # the program's last line, its call, lies outside every def
            bodies[stack[defs[-1]][4:]].append((len(stack) - 1 - defs[-1], s))
        if re.match(r"^(while|if)\b.*:$", s):   # its condition is a statement of the enclosing block
            stack.append(s.split()[0])
    return bodies


def read_program(text: str) -> Reading:
    """Read a URScript program: the variables, movej targets, sleeps and calls of its main (first) def."""
    bodies = _blocks(text)
    if not bodies:
        raise ValueError("no def ...(): in the program")
    main = next(iter(bodies))
    functions = {}   # name -> (its unconditional sleep expressions, whether it waits on a digital input)
    for name, body in bodies.items():
        if name != main:
            functions[name] = ([m["expr"] for d, s in body if d == 0 and (m := _SLEEP.match(s))],
                               any("get_standard_digital_in" in s for _, s in body))
    for name, (sleeps, waits) in list(functions.items()):   # a function calling one that waits, waits
        calls = [c["name"] for _, s in bodies[name] if (c := _CALL.match(s))]
        functions[name] = (sleeps, waits or any(functions.get(c, ((), False))[1] for c in calls))
    out, env = Reading(), {}
    for depth, s in bodies[main]:
        if depth:
            raise ValueError(f"a block inside the main program is not read here: {s!r}")
        if m := _MOVEJ.match(s):
            q = [float(x) for x in m["q"].split(",")]
            kw = dict(re.findall(r"(\w+)\s*=\s*([^,)]+)", m["kw"]))
            out.moves.append(Move(q, _eval(kw["a"], env), _eval(kw["v"], env), _eval(kw.get("r", "0"), env),
                                  (m["tag"] or "").strip()))
        elif m := _SLEEP.match(s):
            out.sleeps.append(_eval(m["expr"], env))
        elif (m := _ASSIGN.match(s)) and "(" not in m["expr"]:
            env[m["name"]] = _eval(m["expr"], env)
        elif (m := _CALL.match(s)) and m["name"] in functions:
            sleeps, waits = functions[m["name"]]
            out.calls.append((m["name"], sum(_eval(e, env) for e in sleeps), waits))
    out.variables = env
    return out


def motion_time(reading: Reading, reach_m: float | None = None) -> float:
    """Seconds of motion: each movej's trapezoid from the previous target, less each blend's overlap.

    The first movej (to home, from wherever the arm stands) is the start and takes no time here.
    """
    moves = reading.moves
    total = 0.0
    for k in range(1, len(moves)):
        d = max(abs(b - a) for a, b in zip(moves[k - 1].q, moves[k].q))
        total += trapezoid_time(d, moves[k].v, moves[k].a)
    for k in range(1, len(moves) - 1):
        r = moves[k].r
        if r <= 0:
            continue
        if reach_m is None:
            raise ValueError("a blended movej needs the arm's reach")
        d1 = max(abs(b - a) for a, b in zip(moves[k - 1].q, moves[k].q))
        d2 = max(abs(b - a) for a, b in zip(moves[k].q, moves[k + 1].q))
        a, v = moves[k].a, moves[k].v
        total -= min(math.sqrt(2.0 * (r / reach_m) / a), ramp_time(d1, v, a),
                     ramp_time(d2, moves[k + 1].v, moves[k + 1].a))
    return total


def cycle(text: str, capture_wait_s: float, reach_m: float | None = None) -> dict[str, float]:
    """{motion_s, settle_s, capture_s, total_s} of a program: its moves, its sleeps between moves, and per
    capture call the function's own sleeps, or `capture_wait_s` (the cell's capture time) for a call that
    waits on the sensor's acknowledgement (the program cannot say how long that takes)."""
    r = read_program(text)
    motion = motion_time(r, reach_m)
    settle = sum(r.sleeps)
    capture = sum(capture_wait_s if waits else held for name, held, waits in r.calls if name == "capture")
    return {"motion_s": motion, "settle_s": settle, "capture_s": capture, "total_s": motion + settle + capture}
