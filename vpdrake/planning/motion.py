"""Collision-free joint paths between consecutive configurations: straight moves, else via-points."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpdrake.planning.sequencing import travel_time
from vpdrake.robot.ur_kinematics import UR10E

CLEARANCE_STEP_RAD = 0.05


@dataclass(frozen=True)
class Waypoint:
    kind: str                 # "home" | "via" | "view"
    q: np.ndarray             # (6,) rad
    view_index: int | None = None


@dataclass(frozen=True)
class JointPath:
    """Home -> (via...) -> view -> ... -> home, with its timing (synchronous joint moves) and clearance."""

    waypoints: list[Waypoint]
    times: np.ndarray         # arrival time (s) at each waypoint
    duration: float
    min_clearance: float      # m, over the densely sampled path
    collision_free: bool


def _via_points(checker, qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator, tries: int = 300) -> list[np.ndarray] | None:
    """One or two via-points that make qa -> qb collision free, or None."""
    lo, hi = np.asarray(UR10E.q_lower), np.asarray(UR10E.q_upper)
    mid = (qa + qb) / 2
    # First the natural detour: raise the arm (shoulder up, elbow folded) halfway.
    lifts = [mid + np.array([0, -d, d, 0, 0, 0]) for d in (0.3, 0.6, 0.9)]
    for q in lifts + [mid + rng.normal(0, s, 6) for s in np.linspace(0.2, 1.2, tries) ]:
        q = np.clip(q, lo, hi)
        if checker.is_free(q) and checker.edge_free(qa, q) and checker.edge_free(q, qb):
            return [q]
    for _ in range(tries):
        q1 = np.clip(qa + rng.normal(0, 0.6, 6), lo, hi)
        q2 = np.clip(qb + rng.normal(0, 0.6, 6), lo, hi)
        if all(checker.is_free(q) for q in (q1, q2)) and checker.edge_free(qa, q1) and \
                checker.edge_free(q1, q2) and checker.edge_free(q2, qb):
            return [q1, q2]
    return None


def path_clearance(checker, qs: list[np.ndarray], step: float = CLEARANCE_STEP_RAD) -> float:
    """Smallest clearance (m) along straight joint moves through qs, sampled every `step` rad."""
    best = np.inf
    for qa, qb in zip(qs[:-1], qs[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(qb - qa)) / step)))
        for t in np.linspace(0.0, 1.0, n + 1):
            best = min(best, checker.clearance(qa + t * (qb - qa)))
    return float(best)


def plan_joint_path(checker, q_home: np.ndarray, view_joints: np.ndarray, v_max: np.ndarray,
                    seed: int = 0) -> JointPath:
    """Connect home, the views in order, and home again; via-points where a straight move collides."""
    rng = np.random.default_rng(seed)
    stops = [Waypoint("home", np.asarray(q_home, float))] + \
            [Waypoint("view", np.asarray(q, float), i) for i, q in enumerate(view_joints)] + \
            [Waypoint("home", np.asarray(q_home, float))]
    waypoints = [stops[0]]
    ok = True
    for a, b in zip(stops[:-1], stops[1:]):
        if not checker.edge_free(a.q, b.q):
            vias = _via_points(checker, a.q, b.q, rng)
            if vias is None:
                ok = False
            else:
                waypoints += [Waypoint("via", q) for q in vias]
        waypoints.append(b)
    qs = [w.q for w in waypoints]
    seg = [travel_time(qa, qb, v_max) for qa, qb in zip(qs[:-1], qs[1:])]
    times = np.concatenate([[0.0], np.cumsum(seg)])
    return JointPath(waypoints, times, float(times[-1]), path_clearance(checker, qs), ok)
