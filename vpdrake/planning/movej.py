"""The one motion model: UR's synchronised `movej` (trapezoid at the program's a and v) and the program timeline.

Every consumer of time (the ordering cost, plan.json's cycle, the summary, the MCAP log, the web
review, `verify`) uses these functions, so no two places disagree on how long the program runs.

movej on a UR controller: the joint with the largest travel D (the leading axis) runs a trapezoidal
speed profile with acceleration `accel` up to `speed` (a triangle when D < speed^2 / accel); every
other joint follows the same normalised profile scaled by its own travel, so all start and stop
together and the path is a straight line in joint space.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

MOVE, SETTLE, CAPTURE = "move", "settle", "capture"
WAYPOINT_KINDS = ("home", "via", "view")


@dataclass(frozen=True)
class MotionParams:
    """How the controller runs the program: leading-joint speed (rad/s) and acceleration (rad/s^2),
    settle and capture time (s) at every view, and movej's blend radius r (m) at via-points
    (0 = every move stops at its target)."""

    speed: float
    accel: float
    settle_s: float
    capture_s: float
    blend_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed", "accel"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"MotionParams.{name} must be a positive finite number, got {v!r}")
        for name in ("settle_s", "capture_s", "blend_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"MotionParams.{name} must be a non-negative finite number, got {v!r}")

    @classmethod
    def from_cell(cls, config) -> MotionParams:
        """The motion parameters of a CellConfig (its `motion` field)."""
        m = config.motion
        return cls(speed=m.speed, accel=m.accel, settle_s=m.settle_s, capture_s=m.capture_s, blend_m=m.blend_m)


def _lead_distance(q0: np.ndarray, q1: np.ndarray) -> float:
    """Travel (rad) of the leading joint: max_i |q1_i - q0_i|."""
    return float(np.max(np.abs(np.asarray(q1, dtype=np.float64) - np.asarray(q0, dtype=np.float64))))


def profile_time(distance: float, speed: float, accel: float) -> float:
    """Duration (s) of a rest-to-rest trapezoid (triangle when short) over `distance` (rad)."""
    if distance <= 0.0:
        return 0.0
    if distance >= speed * speed / accel:
        return distance / speed + speed / accel
    return 2.0 * float(np.sqrt(distance / accel))


def profile_distance(distance: float, speed: float, accel: float, t: np.ndarray) -> np.ndarray:
    """Distance (rad) covered at times t (s) along the rest-to-rest profile over `distance`; clipped to [0, T]."""
    t = np.asarray(t, dtype=np.float64)
    if distance <= 0.0:
        return np.zeros_like(t)
    T = profile_time(distance, speed, accel)
    v_peak = min(speed, float(np.sqrt(distance * accel)))  # the triangle's top speed
    ta = v_peak / accel
    t = np.clip(t, 0.0, T)
    accel_part = 0.5 * accel * t ** 2
    cruise_part = 0.5 * accel * ta ** 2 + v_peak * (t - ta)
    decel_part = distance - 0.5 * accel * (T - t) ** 2
    return np.where(t < ta, accel_part, np.where(t <= T - ta, cruise_part, decel_part))


def movej_time(q0: np.ndarray, q1: np.ndarray, speed: float, accel: float) -> float:
    """Duration (s) of movej(q1) from rest at q0 to rest at q1, joints in rad, speed rad/s, accel rad/s^2."""
    return profile_time(_lead_distance(q0, q1), speed, accel)


def movej_position(q0: np.ndarray, q1: np.ndarray, speed: float, accel: float, t) -> np.ndarray:
    """Joint positions (6,) at time t (s), or (n, 6) for an array of times, along movej q0 -> q1."""
    q0 = np.asarray(q0, dtype=np.float64)
    dq = np.asarray(q1, dtype=np.float64) - q0
    D = float(np.max(np.abs(dq)))
    t_arr = np.asarray(t, dtype=np.float64)
    if D <= 0.0:
        return np.broadcast_to(q0, t_arr.shape + q0.shape).copy()
    s = profile_distance(D, speed, accel, t_arr) / D
    return q0 + s[..., None] * dq


def movej_time_matrix(Q: np.ndarray, speed: float, accel: float) -> np.ndarray:
    """(m, m) movej durations (s) between all pairs of the (m, dof) configurations Q (rad)."""
    Q = np.asarray(Q, dtype=np.float64)
    m = len(Q)
    D = np.empty((m, m))
    chunk = max(1, (1 << 22) // max(1, m * Q.shape[1]))  # bounds the (chunk, m, dof) temporary to ~32 MB
    for s in range(0, m, chunk):
        D[s:s + chunk] = np.max(np.abs(Q[s:s + chunk, None, :] - Q[None, :, :]), axis=2)
    knee = speed * speed / accel
    return np.where(D >= knee, D / speed + speed / accel, 2.0 * np.sqrt(D / accel))


@dataclass(frozen=True)
class Segment:
    """One piece of the program's timeline: a movej (q0 -> q1), or standing still at q0 (settle, capture)."""

    kind: str             # MOVE | SETTLE | CAPTURE
    t0: float             # start (s)
    duration: float       # s
    q0: np.ndarray        # (6,) rad
    q1: np.ndarray        # (6,) rad; == q0 when standing still
    view_index: int | None = None  # the view of a settle / capture, or the view a move arrives at


@dataclass(frozen=True)
class Timeline:
    """The program as the controller runs it: moves between the waypoints, settle and capture at every view."""

    segments: list[Segment]
    params: MotionParams
    arrival_times: np.ndarray = field(repr=False)  # (n_waypoints,) s: when the robot reaches each waypoint

    @property
    def total_s(self) -> float:
        """Program duration (s), home to home."""
        return self.segments[-1].t0 + self.segments[-1].duration if self.segments else 0.0

    @property
    def cycle(self) -> dict[str, float]:
        """{motion_s, settle_s, capture_s, total_s}: where the cycle time goes."""
        part = {kind: sum(s.duration for s in self.segments if s.kind == kind) for kind in (MOVE, SETTLE, CAPTURE)}
        return {"motion_s": part[MOVE], "settle_s": part[SETTLE], "capture_s": part[CAPTURE],
                "total_s": self.total_s}

    @property
    def capture_times(self) -> list[float]:
        """Start time (s) of each capture, in program order."""
        return [s.t0 for s in self.segments if s.kind == CAPTURE]

    def position(self, t) -> np.ndarray:
        """Joint positions at time(s) t (s): (6,) or (n, 6); clipped to the program's span."""
        if not self.segments:
            raise ValueError("an empty timeline (fewer than two waypoints and no view) has no positions")
        t_arr = np.atleast_1d(np.asarray(t, dtype=np.float64))
        starts = np.array([s.t0 for s in self.segments])
        k = np.clip(np.searchsorted(starts, t_arr, side="right") - 1, 0, len(self.segments) - 1)
        out = np.empty((len(t_arr), 6))
        p = self.params
        for i in np.unique(k):
            s = self.segments[i]
            sel = k == i
            if s.kind == MOVE:
                out[sel] = movej_position(s.q0, s.q1, p.speed, p.accel, t_arr[sel] - s.t0)
            else:
                out[sel] = s.q0
        return out if np.ndim(t) else out[0]

    def sample(self, dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
        """Times t (n,) every dt s from 0 to the end (the end included) and the joints q (n, 6) there."""
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        total = self.total_s
        t = np.arange(0.0, total, dt)
        if len(t) == 0 or t[-1] < total:
            t = np.append(t, total)
        return t, self.position(t)


def _as_waypoint(w) -> tuple[str, np.ndarray, int | None]:
    """(kind, q, view_index) from a tuple or an object with those attributes."""
    if hasattr(w, "kind"):
        kind, q, idx = w.kind, w.q, w.view_index
    else:
        kind, q, idx = w
    if kind not in WAYPOINT_KINDS:
        raise ValueError(f"waypoint kind must be one of {WAYPOINT_KINDS}, got {kind!r}")
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ValueError(f"waypoint joints must be 6 finite values (rad), got {q!r}")
    return kind, q, idx


def program_timeline(waypoints: Iterable | Sequence, params: MotionParams) -> Timeline:
    """The timeline of a path's waypoints [(kind, q, view_index), ...]: a movej to each, settle + capture at views."""
    if params.blend_m > 0:
        raise ValueError("blended moves (blend_m > 0) are not modelled: every movej here stops at its target")
    wps = [_as_waypoint(w) for w in waypoints]
    segments: list[Segment] = []
    arrivals = []
    t = 0.0
    for i, (kind, q, idx) in enumerate(wps):
        if i > 0:
            q_prev = wps[i - 1][1]
            d = movej_time(q_prev, q, params.speed, params.accel)
            segments.append(Segment(MOVE, t, d, q_prev, q, idx if kind == "view" else None))
            t += d
        arrivals.append(t)
        if kind == "view":
            # movej blocks until the robot stops; the sensor then waits for the arm to settle and captures.
            segments.append(Segment(SETTLE, t, params.settle_s, q, q, idx))
            t += params.settle_s
            segments.append(Segment(CAPTURE, t, params.capture_s, q, q, idx))
            t += params.capture_s
    return Timeline(segments, params, np.asarray(arrivals))
