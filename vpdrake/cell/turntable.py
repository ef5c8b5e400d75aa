"""The cell's turntable (cell.yaml `turntable:`): a rotary table on the work table that the part sits on.

The part is turned about the table's vertical axis between groups of views, so one fixture shows the
robot more of the part. This module holds its description (typed like the other cell sections), the
angles views are taken at, the part frame at an angle, and the rotation time of the table's
trapezoidal speed profile (what a turn costs in the cycle). It imports nothing of vpdrake.cell.config,
which holds a `TurntableConfig | None`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np

from vpdrake.util.errors import VpdrakeError
from vpdrake.util.typed_yaml import Range, check_fields, one_line

_MAX_M = 100.0
ANGLE_TOL_DEG = 1e-9
MAX_ANGLES = 36          # each angle is one more prepared cell (candidates, reachability, visibility)
TurntableCommandKind = Literal["digital_out", "function"]


@dataclass(frozen=True)
class TurntableCommand:
    """How the program turns the table, configured like the capture handshake.

    "digital_out": pulse standard digital output `output` for `pulse_s` (the table's own controller steps
    to its next programmed angle: the plan's angles, listed in the program and SETUPS.md), then wait up to
    `timeout_s` for standard digital input `ack_input` ("in position"), low before the pulse so a stuck
    line is caught; no acknowledgement stops the program. "function": call the controller routine
    `function` with the target angle in degrees (the integrator supplies it, e.g. driving the table as an
    external axis); it returns once the table stands at that angle.
    """

    kind: TurntableCommandKind = "digital_out"
    output: Annotated[int, Range(0, 7)] = 1
    ack_input: Annotated[int, Range(0, 7)] = 1
    pulse_s: Annotated[float, Range(0.0, 60.0, lo_open=True, unit="s")] = 0.05
    timeout_s: Annotated[float, Range(0.0, 3600.0, lo_open=True, unit="s")] = 30.0
    function: Annotated[str, one_line(24)] = "vp_turn_table"

    def __post_init__(self) -> None:
        check_fields(self, "cell", "turntable.command.")
        if not (self.function[0].isalpha() and all(c.isalnum() or c == "_" for c in self.function)):
            raise VpdrakeError(f"cell turntable.command.function {self.function!r} is not a routine name (a letter, "
                               "then letters, digits or _); name the controller routine that turns the table")


@dataclass(frozen=True)
class TurntableConfig:
    """A rotary table: its vertical axis at `axis_xy`, its top `height` above the table top, a disc of `radius`;
    views are taken at `angles_deg` or, where that is empty, every `step_deg` from `limits_deg[0]` to
    `limits_deg[1]`. The table starts and ends a setup at `limits_deg[0]` (the fixture angle)."""

    axis_xy: Annotated[tuple[float, float], Range(-_MAX_M, _MAX_M, unit="m")] = (1.25, -0.6)
    height: Annotated[float, Range(0.0, 2.0, lo_open=True, unit="m")] = 0.05
    radius: Annotated[float, Range(0.0, 5.0, lo_open=True, unit="m")] = 0.25
    limits_deg: Annotated[tuple[float, float], Range(-720.0, 720.0, unit="deg")] = (0.0, 270.0)
    step_deg: Annotated[float, Range(0.0, 360.0, lo_open=True, unit="deg")] = 90.0
    angles_deg: Annotated[tuple[float, ...], Range(-720.0, 720.0, unit="deg")] = ()
    speed_deg_s: Annotated[float, Range(0.0, 3600.0, lo_open=True, unit="deg/s")] = 45.0
    accel_deg_s2: Annotated[float, Range(0.0, 36000.0, lo_open=True, unit="deg/s^2")] = 90.0
    command: TurntableCommand = field(default_factory=TurntableCommand)

    def __post_init__(self) -> None:
        check_fields(self, "cell", "turntable.")
        lo, hi = self.limits_deg
        if not lo < hi:
            raise VpdrakeError(f"cell turntable.limits_deg [{lo:g}, {hi:g}] is reversed or empty; give [low, high] "
                               "with low < high")
        out = [a for a in self.angles_deg if not lo - ANGLE_TOL_DEG <= a <= hi + ANGLE_TOL_DEG]
        if out:
            raise VpdrakeError(f"cell turntable.angles_deg {out[0]:g} lies outside limits_deg [{lo:g}, {hi:g}]; "
                               "keep every angle within the table's limits")
        if len(set(self.angles_deg)) != len(self.angles_deg):
            raise VpdrakeError("cell turntable.angles_deg lists an angle twice; list each angle once")
        if len(self.angles()) > MAX_ANGLES:
            raise VpdrakeError(f"cell turntable: {len(self.angles())} angles, at most {MAX_ANGLES} (each is one more "
                               "cell to prepare); raise step_deg or list angles_deg")

    def angles(self) -> tuple[float, ...]:
        """The table angles views are taken at (deg), ascending."""
        if self.angles_deg:
            return tuple(sorted(float(a) for a in self.angles_deg))
        lo, hi = self.limits_deg
        n = int(math.floor((hi - lo) / self.step_deg + 1e-9))
        return tuple(lo + k * self.step_deg for k in range(n + 1))

    @property
    def home_deg(self) -> float:
        """The angle the table stands at when a setup starts and ends (the operator fixtures the part there)."""
        return float(self.limits_deg[0])

    def top_z(self, table_top_z: float) -> float:
        """World z of the turntable's top, where the part rests."""
        return table_top_z + self.height

    def check_in(self, config: Any) -> None:
        """VpdrakeError in one line where the disc overhangs the work table, or its digital I/O is the capture's."""
        (cx, cy), (sx, sy) = config.table.center_xy, config.table.size_xy
        x, y = self.axis_xy
        over = max(cx - sx / 2 - (x - self.radius), x + self.radius - (cx + sx / 2),
                   cy - sy / 2 - (y - self.radius), y + self.radius - (cy + sy / 2))
        if over > 1e-9:
            raise VpdrakeError(f"cell turntable at x {x:g}, y {y:g} (radius {self.radius:g} m) overhangs the table by "
                               f"{1000 * over:.0f} mm (table x {cx - sx / 2:g} to {cx + sx / 2:g}, y {cy - sy / 2:g} to "
                               f"{cy + sy / 2:g} m); move turntable.axis_xy onto the table")
        c = self.command
        if c.kind == "digital_out" and config.capture.handshake == "digital_out" and \
                (c.output == config.capture.trigger_output or c.ack_input == config.capture.ack_input):
            raise VpdrakeError(f"cell turntable.command uses output {c.output} / input {c.ack_input}, and the capture "
                               f"handshake output {config.capture.trigger_output} / input {config.capture.ack_input}; "
                               "give the turntable its own lines")


def rotation_time(delta_deg: float, speed_deg_s: float, accel_deg_s2: float) -> float:
    """Seconds the table takes to turn |delta_deg| from rest to rest: trapezoidal profile (triangular if short)."""
    d, v, a = abs(float(delta_deg)), float(speed_deg_s), float(accel_deg_s2)
    if d <= ANGLE_TOL_DEG:
        return 0.0
    if d >= v * v / a:  # reaches full speed: accelerate, cruise, decelerate
        return d / v + v / a
    return 2.0 * math.sqrt(d / a)


def turn_sequence(turntable: TurntableConfig, angles: list[float]) -> list[tuple[float, float, float]]:
    """(from, to, seconds) of each turn of a setup: home -> each group's angle in order -> home."""
    stops = [turntable.home_deg, *angles, turntable.home_deg]
    return [(a, b, rotation_time(b - a, turntable.speed_deg_s, turntable.accel_deg_s2))
            for a, b in zip(stops[:-1], stops[1:]) if abs(b - a) > ANGLE_TOL_DEG]


def X_axis_rotation(turntable: TurntableConfig, angle_deg: float) -> np.ndarray:
    """4x4 rotation by angle_deg about the turntable's vertical axis (in the world)."""
    t = math.radians(angle_deg)
    c, s = math.cos(t), math.sin(t)
    x, y = turntable.axis_xy
    X = np.eye(4)
    X[:2, :2] = [[c, -s], [s, c]]
    X[:2, 3] = [x - c * x + s * y, y - s * x - c * y]
    return X


def X_WP_at(turntable: TurntableConfig, X_WP: np.ndarray, angle_deg: float) -> np.ndarray:
    """The part frame in the world with the table turned by angle_deg from the fixture pose X_WP (at home_deg)."""
    return X_axis_rotation(turntable, angle_deg - turntable.home_deg) @ np.asarray(X_WP, dtype=float)
