"""Search the roll of each candidate view about its optical axis for the reachable pose with the best clearance.

The N35 hangs 0.33 m off the flange, so rolling a view moves the flange and decides the arm's
configuration: a view out of reach or in collision at one roll is often fine at another. What the
sensor measures depends on the roll only through the baseline's direction in the image, and a roll of
180 deg swaps the two cameras (principal point at the image centre): the same measurement. So each
candidate keeps its baseline class (its nominal roll, within +-30 deg) and tries both of its
half-turns; the kept roll is rendered, not assumed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vpdrake.views.candidates import CandidateSet
from vpdrake.views.reachability import Reach, ReachabilityChecker, flange_target, rotate_about_optical_axis

# Rolls tried around each candidate's nominal roll: half-turns (same measurement) x small offsets.
ROLL_OFFSETS_DEG = (0.0, 30.0, -30.0, 180.0, 210.0, 150.0)
# Clearances to the part and table beyond this (3x the default collision margin) count as equal: the
# search stops at the first roll that has it, and the distance query looks no further.
CLEARANCE_INFLUENCE_M = 0.03
# Clearances within this of each other tie; the roll nearest the nominal baseline direction wins.
CLEARANCE_TIE_M = 0.002


@dataclass(frozen=True)
class RollSearch:
    """One pose per input candidate (the best reachable roll, else the nominal pose) and its reachability."""

    candidates: CandidateSet
    reaches: list[Reach]
    rolls_deg: np.ndarray       # (n,) roll kept relative to the nominal pose
    clearance_m: np.ndarray     # (n,) clearance to the cell of the kept configuration (inf: beyond the influence)
    poses_tried: int
    # all_branches=False: per candidate, the kept roll's IK branches after the first free one, not yet
    # collision checked (complete_branches adds the free ones); empty otherwise.
    pending: tuple[np.ndarray, ...] = ()


def preference(offset_deg: float) -> float:
    """How far a roll offset turns the baseline from the nominal pose's direction (deg; 0 for 0 and 180)."""
    return abs(((offset_deg + 90.0) % 180.0) - 90.0)


def search_rolls(checker: ReachabilityChecker, cand: CandidateSet,
                 offsets_deg: tuple[float, ...] = ROLL_OFFSETS_DEG,
                 progress: Callable[[int, int], None] | None = None, all_branches: bool = True) -> RollSearch:
    """For every pose of `cand`, the reachable roll in `offsets_deg` whose arm keeps the most clearance to the
    cell (saturating at CLEARANCE_INFLUENCE_M; ties go to the roll nearest the nominal baseline direction).

    all_branches=False leaves each kept roll's other IK branches unchecked (RollSearch.pending): a plan
    orders a few views of thousands, and checking every branch of every view was most of the search.
    """
    order = sorted(offsets_deg, key=preference)   # nominal first: the tie-break and the fallback
    poses, reaches, rolls, clear, pending = [], [], [], [], []
    tried = 0
    # Every rolled pose's IK in one batched solve: cheap next to the collision checks, unlike pose by pose.
    rolled = np.stack([rotate_about_optical_axis(cand.poses, np.radians(off)) for off in order], axis=1) \
        if len(cand) else np.zeros((0, len(order), 4, 4))
    solutions = checker.robot.ik_solutions(flange_target(rolled.reshape(-1, 4, 4), checker.X_WB, checker.X_FS),
                                           q_ref=checker.robot.home) if len(rolled) else []
    n_rolls = len(order)
    best: list = [None] * len(cand)           # per candidate: (clearance, offset, pose, branches, index of the first free)
    active = np.ones(len(cand), dtype=bool)   # no roll with a clearance beyond the influence found yet
    for r, off in enumerate(order):
        idx = np.flatnonzero(active)
        tried += len(idx)
        # One roll for every candidate still searching: each collision check is independent of the others,
        # so they run as parallel batches, a branch level at a time, with the same outcomes as one by one.
        # Ranked by the branch the checker would pick (the free one closest to home); the other branches
        # are collision checked only for the roll kept, the costly part of the search.
        for i, first in _first_free_many(checker, [rolled[i, r] for i in idx],
                                         [solutions[i * n_rolls + r] for i in idx], idx):
            branches = solutions[i * n_rolls + r]
            c = checker.environment_clearance(branches[first], CLEARANCE_INFLUENCE_M)
            if best[i] is None or c > best[i][0] + CLEARANCE_TIE_M:
                best[i] = (c, off, rolled[i, r], branches, first)
            if np.isinf(c):
                active[i] = False
        if progress:
            progress(int(len(cand) - active.sum()) if r < n_rolls - 1 else len(cand), len(cand))
    for i, X in enumerate(cand.poses):
        if best[i] is None:
            # Every branch of every roll collided or there was none: the nominal roll's outcome, as
            # checker.check(X) would find it, without checking its branches again.
            nominal = solutions[i * len(order)]
            if order[0] != 0.0:
                reaches.append(checker.check(X))
            else:
                reaches.append(Reach("collision", None, np.zeros((0, checker.robot.dof))) if len(nominal) else None)
            poses.append(X), rolls.append(order[0]), clear.append(np.nan)
            pending.append(np.zeros((0, checker.robot.dof)))
        else:
            c, off, Xr, branches, first = best[i]
            reach = Reach("ok", branches[first], branches[first:first + 1])
            rest = np.asarray(branches[first + 1:]).reshape(-1, checker.robot.dof)
            if all_branches:
                reach, rest = complete_branches(checker, reach, rest), rest[:0]
            poses.append(Xr), reaches.append(reach), rolls.append(off), clear.append(c), pending.append(rest)
    unsolved = [i for i, r in enumerate(reaches) if r is None]
    if unsolved:
        X_BF = flange_target(cand.poses[unsolved], checker.X_WB, checker.X_FS)
        for i, status in zip(unsolved, checker.robot.ik_status_batch(X_BF)):
            reason = "out_of_reach" if status == "out_of_reach" else "joint_limits"
            reaches[i] = Reach(reason, None, np.zeros((0, checker.robot.dof)))
    return RollSearch(CandidateSet(cand.name, np.array(poses).reshape(-1, 4, 4), cand.labels), reaches,
                      np.array(rolls), np.array(clear), tried, () if all_branches else tuple(pending))


def _first_free_many(checker: ReachabilityChecker, poses: list[np.ndarray], branches: list[np.ndarray],
                     keys: np.ndarray) -> list[tuple[int, int]]:
    """(key, index of its first collision-free branch) for each pose that has one (checker.free_branches)."""
    flags = checker.free_branches(poses, branches, first_only=True)
    return [(int(keys[j]), int(np.argmax(f))) for j, f in enumerate(flags) if f.any()]


def complete_branches(checker: ReachabilityChecker, reach: Reach, pending: np.ndarray) -> Reach:
    """`reach` with the collision-free ones of its `pending` IK branches added after its own (home-closest first)."""
    if len(pending) == 0:
        return reach
    free = pending[checker.are_free(list(pending))]
    return Reach(reach.reason, reach.q, np.concatenate([reach.branches, free]))
