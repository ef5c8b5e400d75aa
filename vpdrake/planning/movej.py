"""The one motion model: a synchronised joint move (trapezoid) and the program timeline.

Two forms of the same profile, chosen by the controller plug-in (vpdrake.controllers):
- UR's `movej` (MotionParams without per-joint limits): the leading joint runs at the program's a and v;
- a synchronised PTP under per-joint limits (KUKA's PTP, ABB's MoveAbsJ: `joint_speed`, `joint_accel`):
  the move's normalised progress s in [0, 1] runs the fastest trapezoid that keeps every joint i
  within its speed v_i and acceleration a_i, i.e. s' <= min_i v_i / D_i and s'' <= min_i a_i / D_i
  for travels D_i. With v_i = v and a_i = a for every joint both forms give the same time.

Every consumer of time (the ordering cost, plan.json's cycle, the summary, the MCAP log, the web
review, `verify`) uses these functions, so no two places disagree on how long the program runs.

movej on a UR controller: the joint with the largest travel D (the leading axis) runs a trapezoidal
speed profile with acceleration `accel` up to `speed` (a triangle when D < speed^2 / accel); every
other joint follows the same normalised profile scaled by its own travel, so all start and stop
together and the path is a straight line in joint space.

Blends (`movej(..., r=...)`, only at via-points): the next move starts while the previous one
decelerates into the via, and during that overlap the two moves' displacements add (superposition,
the parabolic blend of LSPB: the velocity runs linearly from the first move's to the second's), so
the joint path rounds the via's corner and the program is exactly the overlap time τ shorter.
UR's r is a TCP radius; here it is converted by one stated rule (an approximation of the
controller, whose blend is not published): the blend starts when the incoming move's leading joint
has ρ = r / reach_m rad left to its via (reach_m: the arm's datasheet reach, so ρ is an arc of the
arm's own length), i.e. τ = sqrt(2ρ / accel), capped at both moves' ramp times so that only a
ramp overlaps a ramp. It is granted only where no joint needs more than the program's
acceleration during the overlap (max_j |dq2_j / D2 − dq1_j / D1| <= 1 with D the leading travel);
joint speeds stay within `speed` because the overlap never exceeds a ramp.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

MOVE, SETTLE, CAPTURE = "move", "settle", "capture"
WAYPOINT_KINDS = ("home", "via", "view")
ARM_AXES = (6, 7)   # joints per configuration: a 6-axis arm or a redundant 7-axis one (vpdrake.robot.urdf_arm)


@dataclass(frozen=True)
class MotionParams:
    """How the controller runs the program: leading-joint speed (rad/s) and acceleration (rad/s^2),
    settle and capture time (s) at every view, the blend radius r (m) the planner asks for at
    via-points (0 = every move stops at its target; each via carries the r it was granted) and the
    arm's reach (m), which turns r into a joint-space radius."""

    speed: float
    accel: float
    settle_s: float
    capture_s: float
    blend_m: float = 0.0
    reach_m: float = 1.3
    joint_speed: tuple[float, ...] | None = None   # rad/s per joint (None: `speed` on the leading joint, UR movej)
    joint_accel: tuple[float, ...] | None = None   # rad/s^2 per joint

    def __post_init__(self) -> None:
        for name in ("speed", "accel", "reach_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"MotionParams.{name} must be a positive finite number, got {v!r}")
        for name in ("settle_s", "capture_s", "blend_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"MotionParams.{name} must be a non-negative finite number, got {v!r}")
        if (self.joint_speed is None) != (self.joint_accel is None):
            raise ValueError("MotionParams needs both joint_speed and joint_accel, or neither")
        for name in ("joint_speed", "joint_accel"):
            v = getattr(self, name)
            if v is not None and not (len(v) in ARM_AXES and all(np.isfinite(x) and x > 0 for x in v)):
                raise ValueError(f"MotionParams.{name} must be 6 or 7 positive finite numbers (one per joint), "
                                 f"got {v!r}")
        if self.joint_speed is not None and self.blend_m > 0:
            raise ValueError("a synchronised PTP profile (joint_speed) does not blend: blend_m must be 0")

    @property
    def synchronised(self) -> bool:
        """Per-joint limits (KUKA PTP, ABB MoveAbsJ) rather than UR's leading-joint movej."""
        return self.joint_speed is not None

    def lead_time_scales(self, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Lv, La) for displacements dq (..., 6): max_i |dq_i| / v_i and max_i |dq_i| / a_i (s and s^2).

        The synchronised move over them takes profile_time(1, 1 / Lv, 1 / La)."""
        D = np.abs(dq)
        return (D / np.asarray(self.joint_speed)).max(axis=-1), (D / np.asarray(self.joint_accel)).max(axis=-1)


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


def _sync_time(Lv, La):
    """profile_time(1, 1 / Lv, 1 / La) for arrays of lead time scales (0 where both are 0)."""
    Lv, La = np.asarray(Lv, dtype=np.float64), np.asarray(La, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        cruise = Lv * Lv >= La                       # the progress reaches its top speed 1 / Lv
        T = np.where(cruise, Lv + np.where(Lv > 0, La / Lv, 0.0), 2.0 * np.sqrt(La))
    return T


def move_time(q0: np.ndarray, q1: np.ndarray, params: MotionParams) -> float:
    """Duration (s) of one move q0 -> q1 (rest to rest) as the params' controller runs it."""
    if not params.synchronised:
        return movej_time(q0, q1, params.speed, params.accel)
    Lv, La = params.lead_time_scales(np.asarray(q1, dtype=np.float64) - np.asarray(q0, dtype=np.float64))
    return float(_sync_time(Lv, La))


def move_position(q0: np.ndarray, q1: np.ndarray, params: MotionParams, t) -> np.ndarray:
    """Joint positions at time(s) t (s) along the move q0 -> q1: (6,) or (n, 6)."""
    if not params.synchronised:
        return movej_position(q0, q1, params.speed, params.accel, t)
    q0 = np.asarray(q0, dtype=np.float64)
    dq = np.asarray(q1, dtype=np.float64) - q0
    Lv, La = params.lead_time_scales(dq)
    t_arr = np.asarray(t, dtype=np.float64)
    if La <= 0.0:
        return np.broadcast_to(q0, t_arr.shape + q0.shape).copy()
    s = profile_distance(1.0, 1.0 / Lv, 1.0 / La, t_arr)
    return q0 + s[..., None] * dq


def move_time_matrix(Q: np.ndarray, params: MotionParams) -> np.ndarray:
    """(m, m) move durations (s) between all pairs of the (m, dof) configurations Q (rad)."""
    if not params.synchronised:
        return movej_time_matrix(Q, params.speed, params.accel)
    Q = np.asarray(Q, dtype=np.float64)
    m = len(Q)
    T = np.empty((m, m))
    inv_v, inv_a = 1.0 / np.asarray(params.joint_speed), 1.0 / np.asarray(params.joint_accel)
    chunk = max(1, (1 << 22) // max(1, m * Q.shape[1]))  # bounds the (chunk, m, dof) temporary to ~32 MB
    for s in range(0, m, chunk):
        D = np.abs(Q[s:s + chunk, None, :] - Q[None, :, :])
        T[s:s + chunk] = _sync_time((D * inv_v).max(axis=2), (D * inv_a).max(axis=2))
    return T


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


def ramp_time(distance: float, speed: float, accel: float) -> float:
    """Duration (s) of one ramp (acceleration or deceleration) of the rest-to-rest profile over `distance`."""
    return min(speed, float(np.sqrt(max(distance, 0.0) * accel))) / accel


def blend_overlap(q_prev: np.ndarray, q_via: np.ndarray, q_next: np.ndarray, r: float, speed: float,
                  accel: float, reach_m: float) -> float:
    """Overlap τ (s) of movej q_prev -> q_via and q_via -> q_next under a blend of TCP radius r (m); 0 if none.

    τ = sqrt(2 (r / reach_m) / accel), capped at both moves' ramps; 0 where a joint would need more
    than `accel` during the overlap (see the module docstring) or either move is empty.
    """
    q_prev, q_via, q_next = (np.asarray(q, dtype=np.float64) for q in (q_prev, q_via, q_next))
    d1, d2 = q_via - q_prev, q_next - q_via
    D1, D2 = float(np.max(np.abs(d1))), float(np.max(np.abs(d2)))
    if r <= 0.0 or D1 <= 0.0 or D2 <= 0.0:
        return 0.0
    # During the overlap the first move decelerates (-accel * d1 / D1) while the second accelerates.
    if float(np.max(np.abs(d2 / D2 - d1 / D1))) > 1.0 + 1e-12:
        return 0.0
    tau = float(np.sqrt(2.0 * (r / reach_m) / accel))
    return min(tau, ramp_time(D1, speed, accel), ramp_time(D2, speed, accel))


@dataclass(frozen=True)
class Segment:
    """One piece of the program's timeline: a movej (q0 -> q1), or standing still at q0 (settle, capture).

    A move that leaves a blended via starts before the previous move ends: the two overlap by the blend's τ.
    """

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
    # (a blended via: the middle of its overlap, where the path passes nearest it)
    blends: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # (n_waypoints,) overlap τ (s)

    @property
    def total_s(self) -> float:
        """Program duration (s), home to home."""
        return max(s.t0 + s.duration for s in self.segments) if self.segments else 0.0

    @property
    def cycle(self) -> dict[str, float]:
        """{motion_s, settle_s, capture_s, total_s}: where the cycle time goes (blend overlaps counted once)."""
        part = {kind: sum(s.duration for s in self.segments if s.kind == kind) for kind in (SETTLE, CAPTURE)}
        total = self.total_s
        return {"motion_s": float(total - part[SETTLE] - part[CAPTURE]), "settle_s": float(part[SETTLE]),
                "capture_s": float(part[CAPTURE]), "total_s": float(total)}

    @property
    def capture_times(self) -> list[float]:
        """Start time (s) of each capture, in program order."""
        return [s.t0 for s in self.segments if s.kind == CAPTURE]

    def position(self, t) -> np.ndarray:
        """Joint positions at time(s) t (s): (6,) or (n, 6); clipped to the program's span.

        The start plus every move's displacement scaled by its profile's progress at t, so where two
        moves overlap (a blend) their displacements add.
        """
        if not self.segments:
            raise ValueError("an empty timeline (fewer than two waypoints and no view) has no positions")
        t_arr = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), 0.0, self.total_s)
        out = np.broadcast_to(self.segments[0].q0, (len(t_arr), len(self.segments[0].q0))).copy()
        p = self.params
        for s in self.segments:
            if s.kind != MOVE:
                continue
            dq = s.q1 - s.q0
            D = float(np.max(np.abs(dq)))
            if D <= 0.0:
                continue
            if p.synchronised:
                Lv, La = p.lead_time_scales(dq)
                out += profile_distance(1.0, 1.0 / Lv, 1.0 / La, t_arr - s.t0)[:, None] * dq
                continue
            out += (profile_distance(D, p.speed, p.accel, t_arr - s.t0) / D)[:, None] * dq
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


def _as_waypoint(w) -> tuple[str, np.ndarray, int | None, float]:
    """(kind, q, view_index, blend_m) from a tuple (blend_m optional) or an object with those attributes."""
    if hasattr(w, "kind"):
        kind, q, idx, r = w.kind, w.q, w.view_index, getattr(w, "blend_m", 0.0)
    else:
        kind, q, idx, *rest = w
        r = rest[0] if rest else 0.0
    if kind not in WAYPOINT_KINDS:
        raise ValueError(f"waypoint kind must be one of {WAYPOINT_KINDS}, got {kind!r}")
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 1 or len(q) not in ARM_AXES or not np.all(np.isfinite(q)):
        raise ValueError(f"waypoint joints must be 6 or 7 finite values (rad), got {q!r}")
    r = float(r or 0.0)
    if not (np.isfinite(r) and r >= 0):
        raise ValueError(f"a waypoint's blend radius must be a non-negative number (m), got {r!r}")
    if r > 0 and kind != "via":
        # At a view the sensor must stand still for settle and capture; home is where the program starts and ends.
        raise ValueError(f"only via-points blend; a {kind} waypoint has blend radius {r:g} m")
    return kind, q, idx, r


def program_timeline(waypoints: Iterable | Sequence, params: MotionParams) -> Timeline:
    """The timeline of a path's waypoints [(kind, q, view_index[, blend_m]), ...]: a movej to each, settle +
    capture at views, and the next move starting early at a via with a blend radius (see blend_overlap)."""
    wps = [_as_waypoint(w) for w in waypoints]
    taus = np.zeros(len(wps))
    for i in range(1, len(wps) - 1):
        if wps[i][3] > 0:
            taus[i] = blend_overlap(wps[i - 1][1], wps[i][1], wps[i + 1][1], wps[i][3], params.speed, params.accel,
                                    params.reach_m)
    segments: list[Segment] = []
    arrivals = []
    t = 0.0  # when the move into the current waypoint ends
    for i, (kind, q, idx, _) in enumerate(wps):
        if i > 0:
            q_prev = wps[i - 1][1]
            d = move_time(q_prev, q, params)
            start = t - taus[i - 1]  # a blended via lets this move start during the previous one's ramp
            segments.append(Segment(MOVE, start, d, q_prev, q, idx if kind == "view" else None))
            t = start + d
        arrivals.append(t - 0.5 * taus[i])
        if kind == "view":
            # movej blocks until the robot stops; the sensor then waits for the arm to settle and captures.
            segments.append(Segment(SETTLE, t, params.settle_s, q, q, idx))
            t += params.settle_s
            segments.append(Segment(CAPTURE, t, params.capture_s, q, q, idx))
            t += params.capture_s
    return Timeline(segments, params, np.asarray(arrivals), taus)
