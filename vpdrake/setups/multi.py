"""One selection of views over several setups: the part's samples live in its own frame, so a sample seen in
setup 1 counts in setup 2; the fewest setups first (each costs an operator's re-fixture), then the fewest views.

Per setup: the part-frame samples placed by its X_WP, `prepare` (candidates, roll search, reachability,
visibility: cached per setup as any plan's), then the union of all setups' pools as one set cover;
each chosen setup's views are ordered, connected and verified in that setup's cell (`execute_cover`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.coverage.samples import TABLE_CONTACT_TOL_M, SurfaceSamples, assign_regions, sample_surface
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.planning.cover_plan import CoverPlan
from vpdrake.planning.pipeline import InspectionPlan, execute_cover, prepare
from vpdrake.planning.prepared import Prepared, Progress
from vpdrake.planning.selection import plan_views
from vpdrake.planning.time_budget import TimeBudget
from vpdrake.setups.choose import Pool, choose_setups
from vpdrake.setups.placement import Setup, setup_workpiece, with_yaw
from vpdrake.util.errors import VpdrakeError

YAWS_DEG = (0.0, 90.0, 180.0, 270.0)   # turns of a found setup tried on the table
YAW_PROBE_VIEWS = 300                  # surface candidates whose reachability scores a yaw
YAW_GOOD_ENOUGH = 0.98                 # a yaw reaching this share of the probes is taken without trying the rest
TARGET_RTOL = 1e-9
REPLAY_RETRIES = 1                     # covers aimed higher where the replay fell short of the target


@dataclass(frozen=True)
class SetupPlan:
    """One setup of a multi-setup plan: where the part lies, its prepared cell and its verified plan."""

    setup: Setup
    workpiece: Workpiece
    config: CellConfig
    plan: InspectionPlan
    fixture: int | None = None        # with a turntable: the fixture (1-based) this angle group belongs to
    angle_deg: float | None = None    # with a turntable: the table's angle for these views


@dataclass(frozen=True)
class MultiSetupPlan:
    """The plan over several setups: each setup's plan, and the figures of the whole part."""

    setups: list[SetupPlan]
    refused: list[tuple[Setup, str]]        # candidate setups that could not be placed, and why
    considered: int                         # setups evaluated (placed and prepared)
    views: int
    bound: float                            # proven lower bound on the views of the chosen setups
    gap: float
    coverage: dict[str, float]              # whole_surface, geometric_limit, reachable_union
    setup_change_s: float
    seconds: float
    turntable: object = None                # the cell's TurntableConfig where the plan turns the table
    dropped_angles: tuple = ()              # (fixture, why): table angles a fixture cannot be turned to
    target_of: str = "reachable_union"      # what coverage.target is a share of (vpdrake.setups.choose)
    target_met: bool = True                 # the measured whole surface reaches coverage.target
    target_reachable: bool = True           # some allowed subset's pools reach it (else: the most they reach)
    prepared: int = 0                       # setups prepared (the others were shown not to be needed)

    @property
    def fixtures(self) -> list[list[SetupPlan]]:
        """The plan's setups as the operator fixtures them: one per setup, or each fixture's angle groups."""
        if self.turntable is None:
            return [[s] for s in self.setups]
        out: dict[int, list[SetupPlan]] = {}
        for s in self.setups:
            out.setdefault(s.fixture, []).append(s)
        return [out[k] for k in sorted(out)]

    @property
    def turntable_s(self) -> float:
        """The table's rotation time over all fixtures (0 without a turntable)."""
        if self.turntable is None:
            return 0.0
        from vpdrake.setups.turntable import turntable_seconds

        return sum(turntable_seconds(self.turntable, [g.angle_deg for g in f]) for f in self.fixtures)

    @property
    def total_s(self) -> float:
        """Robot cycles plus the table's turns plus the operator's re-fixtures between setups."""
        return (sum(s.plan.path.duration for s in self.setups) + self.turntable_s
                + self.setup_change_s * (len(self.fixtures) - 1))


def part_samples(workpiece: Workpiece) -> SurfaceSamples:
    """The part's samples in its own frame (every sample inspectable until a setup puts it on the table)."""
    return sample_surface(workpiece.mesh, table_z=None)


def placed_samples(samples_P: SurfaceSamples, X_WP: np.ndarray, table_z: float) -> SurfaceSamples:
    """samples_P in the world as X_WP places them; those lying on the table top (or the turntable's, where the part
    rests: table_z), facing down, not inspectable."""
    points = samples_P.points @ X_WP[:3, :3].T + X_WP[:3, 3]
    normals = samples_P.normals @ X_WP[:3, :3].T
    inspectable = ~((points[:, 2] <= table_z + TABLE_CONTACT_TOL_M) & (normals[:, 2] < -0.9))
    region = assign_regions(points, inspectable, samples_P.num_regions)
    return replace(samples_P, points=points, normals=normals, inspectable=inspectable, region=region)


def _placed(config: CellConfig, workpiece: Workpiece, setup: Setup) -> tuple[CellConfig, Workpiece]:
    wp = setup_workpiece(workpiece, setup)
    return replace(config, workpiece_pose=tuple(wp.pose_xyzrpy)), wp


def _placement_problem(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, setup: Setup) -> str:
    """Why the setup cannot be placed (the one-setup part's checks: on the table, clear of the robot, in reach), or ""."""
    from vpdrake.cell.sanity import check_cell

    cfg, wp = _placed(config, workpiece, setup)
    try:
        check_cell(cfg, wp, spec)
    except VpdrakeError as e:
        return str(e)
    return ""


def _yaw_score(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, setup: Setup) -> tuple[float, str]:
    """(share of probe candidates reachable, "") for a setup, or (-1, why) where it cannot be placed."""
    from vpdrake.coverage.engine import CoverageEngine
    from vpdrake.views.candidates import surface_views
    from vpdrake.views.reachability import ReachabilityChecker

    why = _placement_problem(config, workpiece, spec, setup)
    if why:
        return -1.0, why
    cfg, wp = _placed(config, workpiece, setup)
    engine = CoverageEngine(replace(cfg, noise=False), wp, spec)
    poses = surface_views(engine.samples, (spec.depth_min, spec.depth_max)).poses
    pick = np.random.default_rng(0).choice(len(poses), size=min(YAW_PROBE_VIEWS, len(poses)), replace=False)
    reaches = ReachabilityChecker(cfg, wp, spec).check_many(poses[np.sort(pick)])
    return float(np.mean([r.reachable for r in reaches])), ""


def best_yaw(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, setup: Setup) -> tuple[Setup | None, str]:
    """The setup turned to the yaw (of YAWS_DEG) at which the robot reaches most probe views; None and why if none
    can be placed."""
    best, why = None, ""
    for yaw in YAWS_DEG:
        turned = setup if yaw == 0 else with_yaw(setup, workpiece, math.radians(yaw), config.table.top_z)
        score, reason = _yaw_score(config, workpiece, spec, turned)
        if score < 0:
            why = why or reason
        elif best is None or score > best[0] + 1e-9:
            best = (score, turned)
        if best is not None and best[0] >= YAW_GOOD_ENOUGH:
            break  # each yaw builds its own cell: seconds
    return (best[1], "") if best else (None, why)


def _union(preps: list[Prepared]) -> tuple[sp.csc_matrix, np.ndarray]:
    """All setups' pools side by side over the part's samples, and each column's setup position."""
    M = sp.hstack([p.pool_matrix for p in preps], format="csc")
    owner = np.concatenate([np.full(p.pool_matrix.shape[1], i) for i, p in enumerate(preps)])
    return M, owner


def _coverable(M: sp.csc_matrix, cols: np.ndarray, weights: np.ndarray) -> float:
    rows = np.unique(M[:, cols].indices) if len(cols) else np.zeros(0, dtype=int)
    return float(weights[rows].sum())


def plan_setups(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, candidates: list[Setup], *,
                count: int | None = None, coverage: float = 0.95, planner: str = "ilp", budget: TimeBudget | None = None,
                setup_change_s: float = 30.0, search_yaw: bool = True, strict: bool = False,
                progress: Progress | None = None, turntable: bool = False,
                target_of: str = "reachable_union") -> MultiSetupPlan:
    """Plan over `candidates` (setup 1 first): the fewest setups (or exactly `count`) whose views reach
    `coverage` of `target_of` (what all setups together reach, or the geometric limit: what the sensor alone could
    measure in some setup; vpdrake.setups.choose), then the fewest views, each setup ordered and verified.

    `strict`: a candidate that cannot be placed is an error (setups the user listed) rather than skipped.
    `budget`: each stage's seconds (each subset's cover search gets a planning pass). `turntable`: each setup is
    a fixture on the cell's turntable, seen at each of its angles (vpdrake.setups.turntable); the fewest fixtures
    first, then the fewest views over all their angles."""
    t0 = time.perf_counter()
    budget = TimeBudget() if budget is None else budget
    say = progress or (lambda stage, done, total: None)
    refused: list[tuple[Setup, str]] = []
    placed: list[Setup] = []
    fixture_angles: list[list[float]] = []   # with a turntable: each placed fixture's angles
    notes: list[tuple[int, str]] = []        # with a turntable: (fixture, why some of its angles were dropped)
    if turntable:
        from vpdrake.setups import turntable as tt_setups

        tt = tt_setups.require_turntable(config)
        candidates = [tt_setups.on_turntable(s, workpiece, config) for s in candidates]
        search_yaw = False  # the table turns the part: no yaw to search
    for s in candidates:
        say("setups", len(placed) + len(refused), len(candidates))
        if turntable:
            why = _placement_problem(config, workpiece, spec, s) or tt_setups.footprint_problem(s, workpiece, config)
            angles, dropped = tt_setups.clear_angles(config, workpiece, spec, s) if not why else ([], "")
            why = why or ("" if angles else dropped)
            turned = None if why else s
            if turned is not None:
                fixture_angles.append(angles)
                if dropped:
                    notes.append((len(placed) + 1, f"{s.source}: table angles "
                                                   f"{[a for a in tt.angles() if a not in angles]} dropped: {dropped}"))
        elif search_yaw and s.source != "as given":
            turned, why = best_yaw(config, workpiece, spec, s)
        else:  # taken as it lies: only its placement is checked, no reach probed
            why = _placement_problem(config, workpiece, spec, s)
            turned = None if why else s
        if turned is None:
            if strict:
                raise VpdrakeError(f"setup {s.index} ({s.source}) cannot be placed: {why}")
            refused.append((s, why))
            continue
        placed.append(replace(turned, index=len(placed) + 1))
    say("setups", len(candidates), len(candidates))
    if not placed:
        raise VpdrakeError("no setup of the part can be placed in the cell; " + (refused[0][1] if refused else ""))
    if count is not None and count > len(placed):
        raise VpdrakeError(f"--setups {count}: only {len(placed)} setups of the part can be placed "
                           f"({len(refused)} refused); ask for fewer")
    samples_P = part_samples(workpiece)
    weights = samples_P.areas
    rest_z = config.table.top_z if not turntable else tt_setups.support_z(config)
    # One cell per setup, or per (fixture, table angle); each fixture's cells are prepared when the choice asks.
    cells_of = [[(None, s)] for s in placed] if not turntable else \
        [[(c.angle_deg, c.setup) for c in tt_setups.angle_cells(i, s, tt, fixture_angles[i])]
         for i, s in enumerate(placed)]
    made: dict[int, list] = {}   # fixture -> [(angle, setup, cfg, wp, prep)]

    def pool(i: int) -> Pool:
        made[i] = []
        for angle, s in cells_of[i]:
            cfg, wp = _placed(config, workpiece, s)
            prep = prepare(cfg, wp, spec, "surface", progress, samples=placed_samples(samples_P, wp.X_WP(), rest_z))
            made[i].append((angle, s, cfg, wp, prep))
        preps = [m[4] for m in made[i]]
        rows = np.zeros(len(weights), dtype=bool)
        rows[np.unique(_union(preps)[0].indices)] = True
        return Pool(rows, np.any([p.basis.reachable for p in preps], axis=0),
                    np.any([p.basis.measurable for p in preps], axis=0))

    inspectable = [np.any([placed_samples(samples_P, s.X_WP, rest_z).inspectable for _, s in cells], axis=0)
                   for cells in cells_of]
    choice = choose_setups(len(placed), pool, inspectable, weights, coverage, target_of=target_of, count=count)
    # The prepared cells side by side: `cell_fixture` maps a cell to its fixture.
    views_of = [(f, m) for f in sorted(made) for m in made[f]]
    cell_fixture = np.array([f for f, _ in views_of])
    M, cell_owner = _union([m[4] for _, m in views_of])
    owner = cell_fixture[cell_owner]
    cover, subset, cols = _best_cover(M, owner, weights, choice.subsets, planner, budget)
    chosen_cols = cols[cover.views]
    # The replay (rendered, each view at its ordered branch) may measure a little less than the matrix said: where
    # it falls short of a target the pools reach, views are added (a greedy cover of twice the shortfall over what
    # the replays missed) and only the setups given views are ordered and verified again.
    executed: dict[int, tuple[tuple[int, ...], SetupPlan]] = {}
    for attempt in range(REPLAY_RETRIES + 1):
        for i, (fixture, (angle, s, cfg, wp, prep)) in enumerate(views_of):
            mine = tuple(int(c) - int(np.flatnonzero(cell_owner == i)[0]) for c in chosen_cols if cell_owner[c] == i)
            if fixture not in subset or not mine or (i in executed and executed[i][0] == mine):
                continue
            local = CoverPlan(np.asarray(mine, dtype=int), 0.0, np.zeros(len(mine)), "set_cover", cover.optimal,
                              cover.gap, cover.bound, cover.solver, cover.seconds, cover.bound_method)
            plan = execute_cover(prep, local, cfg, budget, progress)
            executed[i] = (mine, SetupPlan(s, wp, cfg, plan) if not turntable else
                           SetupPlan(replace(s, index=fixture + 1), wp, cfg, plan, fixture + 1, angle))
        plans = [executed[i][1] for i in sorted(executed)]
        covered = np.zeros(len(weights), dtype=bool)
        for sp_ in plans:
            covered |= sp_.plan.covered
        short = choice.target - float(weights[covered].sum())
        if not choice.met or short <= choice.target * TARGET_RTOL or attempt == REPLAY_RETRIES:
            break
        missed = np.where(covered, 0.0, weights)
        rest = np.setdiff1d(cols, chosen_cols)
        gain = _coverable(M, rest, missed)
        if gain <= 0:
            break
        more = plan_views(M[:, rest], missed, target_fraction=min(1.0, 2 * short / gain), planner="greedy")
        chosen_cols = np.concatenate([chosen_cols, rest[more.views]])
    total = float(weights.sum())
    reach = np.any([m[4].basis.reachable for _, m in views_of], axis=0)
    figures = {"whole_surface": float(weights[covered].sum() / total), "geometric_limit": choice.limit / total,
               "reachable_union": choice.reach / total,
               "of_reachable_union": float(weights[covered & reach].sum() / choice.reach) if choice.reach else 0.0,
               "target": choice.target / total}
    return MultiSetupPlan(plans, refused, len(placed), int(sum(len(p.plan.views) for p in plans)), cover.bound,
                          cover.gap, figures, setup_change_s, time.perf_counter() - t0,
                          tt if turntable else None, tuple(notes), target_of=target_of,
                          target_met=choice.met and figures["whole_surface"] >= figures["target"] * (1 - TARGET_RTOL),
                          target_reachable=choice.met, prepared=len(choice.prepared))


def _best_cover(M: sp.csc_matrix, owner: np.ndarray, weights: np.ndarray, subsets: list, planner: str,
                budget: TimeBudget) -> tuple[CoverPlan, tuple[int, ...], np.ndarray]:
    """The cover of the subset (of `subsets`, each with the area its cover aims at) served with the fewest views:
    each ranked by a greedy cover, then the planner's cover (the MIP to its proven bound) of the best only."""
    def cover_of(S, goal, how):
        cols = np.flatnonzero(np.isin(owner, S))
        coverable = _coverable(M, cols, weights)
        frac = min(1.0, goal / coverable) if coverable else 0.0
        return plan_views(M[:, cols], weights, target_fraction=frac, planner=how, time_limit=budget.cover_s,
                          polish_share=budget.polish_share), cols

    S, goal = subsets[0]
    if len(subsets) > 1:
        ranked = []
        for S_, goal_ in subsets:
            c, _ = cover_of(S_, goal_, "greedy")
            ranked.append(((len(c.views), -c.covered_area), S_, goal_))
        _, S, goal = min(ranked, key=lambda r: r[0])
    cover, cols = cover_of(S, goal, planner)
    return cover, S, cols
