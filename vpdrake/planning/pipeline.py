"""From a workpiece to a verified, ordered view sequence: the data flow of `vpdrake plan`.

mesh -> samples -> candidate views -> reachable views -> visibility -> plan -> order and paths -> verified.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from vpdrake.views.candidates import CandidateSet, seed_grid, seed_random, surface_views
from vpdrake.cell.config import CellConfig
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.matrix import build_visibility_matrix, measured_union
from vpdrake.coverage.cast_helpers import CastHelpers
from vpdrake.coverage.metrics import AreaBasis
from vpdrake.coverage.samples import SurfaceSamples
from vpdrake.views.reference import reference_views
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.sparse import column_rows
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.planning.motion import JointPath, check_home_free, order_and_connect
from vpdrake.controllers import cell_motion
from vpdrake.planning.sequencing import Sequence
from vpdrake.planning.cover_plan import CoverPlan, InfeasibleTargetError, coverable_area, union_mask
from vpdrake.planning.prepared import Prepared, Progress
from vpdrake.planning.refinement import REFINE_ROUNDS, keep_own_views, refine_around
from vpdrake.planning.selection import plan_views
from vpdrake.planning.time_budget import TimeBudget
from vpdrake.views.roll_search import complete_branches, search_rolls
from vpdrake.views.reachability import ReachabilityChecker, count_reasons
from vpdrake.cell.sensor import SensorSpec

CANDIDATE_SETS = ("surface", "seed-square", "seed-triangle", "seed-random")
# A part whose reachable area is below this share of its inspectable area is refused as out of reach:
# a plan over a few stray samples would only mislead (the message says to move the part).
MIN_REACHABLE_SHARE = 1e-3
# Float slack on "the candidates cannot reach --coverage": sums of ~1e5 sample areas round at ~1e-12.
TARGET_RTOL = 1e-9
# A view whose replayed coverage loses more than this share of its rendered samples (the arm, in the
# branch picked for a short order, enters the view) keeps its rendered branch (README: "1 %").
MAX_LOST_SHARE = 0.01


def make_candidates(name: str, engine: CoverageEngine) -> CandidateSet:
    """The candidate view set by name (see CANDIDATE_SETS)."""
    bounds = engine.workpiece.mesh_in_world().bounds
    if name == "surface":
        return surface_views(engine.samples, (engine.spec.depth_min, engine.spec.depth_max))
    if name == "seed-square":
        return seed_grid(bounds)
    if name == "seed-triangle":
        return seed_grid(bounds, triangular=True)
    if name == "seed-random":
        return seed_random(bounds)
    raise VpdrakeError(f"unknown candidate set {name!r}; choose one of {', '.join(CANDIDATE_SETS)}")


def prepare(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, candidates: str | CandidateSet = "surface",
            progress: Progress | None = None, roll_search: bool = True, visibility_backend: str = "local",
            visibility_workers: int | None = None, occlusion: str = "rays",
            samples: SurfaceSamples | None = None) -> Prepared:
    """Samples, candidates (a set's name or the views themselves), reachability, one visibility build, the area basis.

    `roll_search`: each surface candidate takes its reachable roll about the optical axis with the best
    clearance (vpdrake.views.roll_search) instead of its nominal roll. `visibility_backend` /
    `visibility_workers`: where the visibility matrix is built (vpdrake.coverage.matrix: "local" or "ray").
    `occlusion`: how the matrix decides occlusion ("rays" or "render", vpdrake.coverage.matrix.METHODS);
    the plan's verification renders its views either way. `samples`: the surface samples to measure (default:
    sampled from the placed part; setups pass one part-frame set placed in each).

    The basis is the same whatever candidate set plans: measurable = the reference views with the
    sensor alone; reachable = the reachable reference and surface-candidate views with the robot.
    """
    from vpdrake.cell.sanity import check_cell

    t0 = time.perf_counter()
    check_cell(config, workpiece, spec)  # an impossible cell is refused before any work
    engine = CoverageEngine(replace(config, noise=False), workpiece, spec, samples=samples)
    checker = ReachabilityChecker(config, workpiece, spec)
    check_home_free(checker, checker.robot.home)  # every program starts there: refused before any search
    surface = make_candidates("surface", engine)
    local_rays = occlusion == "rays" and visibility_backend == "local"
    # Started now, the helpers build their cells while the reference views and the roll search are made here.
    with CastHelpers.start(engine, len(surface) if local_rays else 0, visibility_workers) as helpers:
        ref = reference_views(engine)
        return _prepare(engine, checker, ref, surface, candidates, progress, roll_search,
                        dict(backend=visibility_backend, workers=visibility_workers, method=occlusion, helpers=helpers),
                        t0)


def _prepare(engine: CoverageEngine, checker: ReachabilityChecker, ref, surface: CandidateSet,
             candidates: str | CandidateSet, progress: Progress | None, roll_search: bool, build: dict,
             t0: float) -> Prepared:
    """`prepare` once its engine, checker, reference views and surface candidates exist; `build`: the
    visibility builds' arguments."""
    report = progress or (lambda stage, done, total: None)
    if roll_search:
        report("roll search", 0, len(surface))
        found = search_rolls(checker, surface, progress=lambda d, n: report("roll search", d, n),
                             all_branches=False)  # the chosen views' other branches: checked when ordered
        surface, surf_reach, surf_pending = found.candidates, found.reaches, found.pending
    else:
        report("reachability", 0, len(surface))
        surf_reach, surf_pending = checker.check_many(surface.poses), ()
        report("reachability", len(surface), len(surface))
    if isinstance(candidates, CandidateSet):
        cand = candidates
    else:
        cand = surface if candidates == "surface" else make_candidates(candidates, engine)
    # The reference views (and another set's candidates): one more reachability pass, seconds on a large part.
    n_more = len(ref) + (0 if cand is surface else len(cand))
    report("reachability", 0, n_more)
    ref_reach = checker.check_many(ref.poses)
    if cand is surface:
        cand_reach = surf_reach
    else:
        report("reachability", len(ref), n_more)
        cand_reach = checker.check_many(cand.poses)
    report("reachability", n_more, n_more)
    t1 = time.perf_counter()
    ok = lambda reaches: np.array([i for i, r in enumerate(reaches) if r.reachable], dtype=int)  # noqa: E731
    dof = checker.robot.dof
    joints = lambda reaches, idx: np.array([reaches[i].q for i in idx]).reshape(-1, dof)  # noqa: E731
    ref_ok, surf_ok, pool_index = ok(ref_reach), ok(surf_reach), ok(cand_reach)
    # The planner's columns: the reachable candidate views with the robot (the surface's, or another set's).
    pool_poses, pool_joints = ((surface.poses[surf_ok], joints(surf_reach, surf_ok)) if cand is surface
                               else (cand.poses[pool_index], joints(cand_reach, pool_index)))
    cb = (lambda d, n: progress("visibility", d, n)) if progress else None
    V = (build_visibility_matrix(engine, pool_poses, pool_joints, progress=cb, **build).matrix if len(pool_poses)
         else sp.csc_matrix((len(engine.samples), 0)))
    # The area basis needs only unions of what the reference views measure, so each of them is tested on
    # what the union does not hold yet: reachable = the reference views with the robot and the surface
    # views; measurable = that and the reference views with the sensor alone. Inspectable samples only.
    # Where another set plans (a policy's ten views), the surface views count in the union alone, so they
    # cost what they add, not a column each.
    insp = engine.samples.inspectable
    n_surf_union = 0 if cand is surface else len(surf_ok)
    n_basis = n_surf_union + len(ref_ok) + len(ref)

    def basis_progress(start: int):  # the unions as one stage
        return (lambda d, n: progress("area basis", start + d, n_basis)) if progress else None

    if cand is surface:
        seen = (np.asarray(V.sum(axis=1)).ravel() > 0) | ~insp
    else:
        seen = measured_union(engine, surface.poses[surf_ok], joints(surf_reach, surf_ok), ~insp,
                              progress=basis_progress(0), **build)
    reachable = measured_union(engine, ref.poses[ref_ok], joints(ref_reach, ref_ok), seen,
                               progress=basis_progress(n_surf_union), **build) & insp
    measurable = measured_union(engine, ref.poses, None, reachable | ~insp,
                                progress=basis_progress(n_surf_union + len(ref_ok)), **build) & insp
    t2 = time.perf_counter()
    basis = AreaBasis(engine.samples, measurable, reachable)
    pool = V
    pending = tuple(surf_pending[i] for i in pool_index) if cand is surface and surf_pending else ()
    return Prepared(engine, checker, basis, cand, count_reasons(cand_reach), pool_index,
                    [cand_reach[i] for i in pool_index], pool.tocsc(),
                    {"reachability_s": t1 - t0, "visibility_s": t2 - t1}, pending, build["method"])


@dataclass(frozen=True)
class PlannedView:
    """One view of the sequence, in execution order."""

    index: int
    X_WS: np.ndarray
    joints: np.ndarray
    gain: float                     # newly covered reachable area / reachable area
    coverage: dict[str, float]      # cumulative after this view
    candidate: int                  # index into the candidate set


@dataclass(frozen=True)
class InspectionPlan:
    prepared: Prepared
    cover: CoverPlan
    sequence: Sequence
    path: JointPath
    views: list[PlannedView]
    covered: np.ndarray
    first_view: np.ndarray          # (n,) index of the first view (execution order) measuring each sample, -1 none
    coverage: dict[str, float]
    curve: list[dict[str, float]]  # coverage after 1..k views in the planner's gain order
    verified: dict[str, bool]
    timings: dict[str, float]


def replay_views(engine: CoverageEngine, basis: AreaBasis, joints: np.ndarray,
                 progress: Callable[[int, int], None] | None = None) -> tuple[list[dict], np.ndarray, list]:
    """Re-render each view with the robot at its joints; per-view gain and cumulative coverage.

    progress(done, total) after each view.
    """
    s = engine.samples
    from vpdrake.cell.diagram import xyzrpy_to_transform

    X_WB = xyzrpy_to_transform(engine.config.robot_base_xyzrpy).GetAsMatrix4()
    covered = np.zeros(len(s), dtype=bool)
    reach_area = basis.areas_m2()["reachable"]
    out, masks = [], []
    for q in joints:
        X_WS = X_WB @ engine.config.robot_model().fk(q) @ engine.spec.X_FS
        m = engine.measure(X_WS, q)
        new = m & ~covered & basis.reachable
        covered |= m
        masks.append(m)
        out.append({"X_WS": X_WS, "gain": float(s.areas[new].sum() / reach_area) if reach_area else 0.0,
                    "coverage": basis.coverage(covered)})
        if progress:
            progress(len(out), len(joints))
    return out, covered, masks


def _lost_fraction(M, j: int, measured: np.ndarray) -> float:
    """Fraction of column j's samples (rendered at the checker's branch) that a replay did not measure."""
    col = column_rows(M, j)
    return float(np.count_nonzero(~measured[col]) / len(col)) if len(col) else 0.0


def _plan_pool(prep: Prepared, weights: np.ndarray, views: int | None, target: float | None, planner: str,
               budget: TimeBudget, candidates, start: np.ndarray | None = None,
               multipliers: np.ndarray | None = None) -> CoverPlan:
    """plan_views on the pool: `views` of most coverage, or the fewest reaching `target` (m2); clear errors."""
    if views is not None:
        return plan_views(prep.pool_matrix, weights, k=min(views, prep.pool_matrix.shape[1]), planner=planner,
                          time_limit=budget.cover_s, polish_share=budget.polish_share, start=start)
    poolable = coverable_area(prep.pool_matrix, weights)
    if target > poolable * (1 + TARGET_RTOL):
        reachable = prep.basis.areas_m2()["reachable"]
        raise VpdrakeError(f"the {candidates} candidates reach {poolable / reachable:.3f} of the "
                           f"reachable area, below --coverage {target / reachable:g}; lower --coverage or use "
                           "--candidates surface")
    try:
        return plan_views(prep.pool_matrix, weights, target_fraction=min(1.0, target / poolable), planner=planner,
                          time_limit=budget.cover_s, polish_share=budget.polish_share, start=start,
                          multipliers=multipliers)
    except InfeasibleTargetError as e:
        raise VpdrakeError(f"coverage target cannot be met: {e}") from None


def _better(views: np.ndarray, plan: CoverPlan, M, weights: np.ndarray) -> bool:
    """Whether `views` (columns of M, which extends the plan's matrix) beat `plan`: fewer views for a target,
    more area for a view budget."""
    if plan.objective == "set_cover":
        return len(views) < len(plan.views)
    return float(weights[union_mask(M, views)].sum()) > plan.covered_area * (1.0 + 1e-9)


def plan_inspection(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, *, views: int | None = None,
                    coverage: float | None = 0.95, planner: str = "ilp", candidates: str | CandidateSet = "surface",
                    budget: TimeBudget | None = None, progress: Progress | None = None,
                    roll_search: bool = True, visibility_backend: str = "local",
                    visibility_workers: int | None = None, occlusion: str = "rays",
                    refine_views: int = REFINE_ROUNDS) -> InspectionPlan:
    """Plan, order, connect and verify the views for a workpiece (K views, or coverage C of the reachable area).

    planner "given": `candidates` are the views to take (a policy's); the reachable ones that add coverage
    are kept, and only ordering, paths and verification run. `refine_views`: for a plan not proven optimal,
    rounds of views around its own (vpdrake.planning.refinement.refine_around); where they find fewer views
    (more coverage with K views), a second planning pass goes on from them and proves its bound over the
    candidates and the plan's own views (refinement.keep_own_views). `budget`: each stage's seconds
    (default: TimeBudget()).
    """
    t0 = time.perf_counter()
    budget = TimeBudget() if budget is None else budget
    prep = prepare(config, workpiece, spec, candidates, progress, roll_search=roll_search,
                   visibility_backend=visibility_backend, visibility_workers=visibility_workers, occlusion=occlusion)
    basis, s = prep.basis, prep.engine.samples
    areas = basis.areas_m2()
    if areas["reachable"] <= MIN_REACHABLE_SHARE * areas["inspectable"] or len(prep.pool_index) == 0:
        frac = areas["reachable"] / areas["inspectable"] if areas["inspectable"] else 0.0
        raise VpdrakeError(f"the robot reaches {100 * frac:.1f} % of the inspectable surface from "
                           f"{len(prep.pool_index)} of {len(prep.candidates)} candidate views; "
                           "move the part closer to the robot (--pose) or check its units (--units mm)")
    weights = s.areas * basis.reachable
    report = progress or (lambda stage, done, total: None)
    t1 = time.perf_counter()
    report("planner", 0, 1)  # HiGHS reports nothing while it runs: the line says when it started and ended
    if planner == "given":
        from vpdrake.planning.greedy import greedy_max_coverage

        # Every given view that adds area, largest gain first (the order only matters for the curve).
        cover = greedy_max_coverage(prep.pool_matrix, weights, k=prep.pool_matrix.shape[1])
    else:
        if views is not None and views < 1:
            raise VpdrakeError("--views must be at least 1")
        target = None if views is not None else coverage * areas["reachable"]
        cover = _plan_pool(prep, weights, views, target, planner, budget, candidates)
        if refine_views and not cover.optimal:  # within the planner's stage: a few hundred views a round, seconds
            wider, found = refine_around(prep, weights, cover, target, refine_views, budget)
            if _better(found, cover, wider.pool_matrix, weights):
                # The second pass: the search goes on from the views found and the bound is proven over the
                # candidates and the plan's own views, from the first pass's multipliers.
                own, start = keep_own_views(prep, wider, found)
                again = _plan_pool(own, weights, views, target, planner, budget, candidates, start=start,
                                   multipliers=cover.multipliers)
                # Its seconds: both passes and the views around the first (plan.json planner.seconds).
                prep, cover = own, replace(again, seconds=time.perf_counter() - t1)
    t2 = time.perf_counter()
    report("planner", 1, 1)
    return execute_cover(prep, cover, config, budget, progress, {"planner_s": t2 - t1}, t0)


def execute_cover(prep: Prepared, cover: CoverPlan, config: CellConfig, budget: TimeBudget | None = None,
                  progress: Progress | None = None, timings: dict[str, float] | None = None,
                  t0: float | None = None) -> InspectionPlan:
    """Order, connect and verify the views a cover chose from `prep`'s pool: the plan as the robot runs it."""
    t0 = time.perf_counter() if t0 is None else t0
    budget = TimeBudget() if budget is None else budget
    report = progress or (lambda stage, done, total: None)
    basis, s = prep.basis, prep.engine.samples
    t2 = time.perf_counter()
    chosen = [int(j) for j in cover.views]
    branches = [(complete_branches(prep.checker, prep.pool_reach[j], prep.pool_pending[j]) if prep.pool_pending
                 else prep.pool_reach[j]).branches for j in chosen]
    motion = cell_motion(config)
    renders = lambda d, n: report("verification", d, n)  # noqa: E731
    vias: dict = {}  # the moves planned, for an ordering redone below
    report("ordering", 0, 1)
    seq, path = order_and_connect(prep.checker, prep.checker.robot.home, branches, motion,
                                  budget=budget, vias=vias)
    report("ordering", 1, 1)
    # Verification: the ordered joints re-rendered in the cell, the path's collisions and the joint limits.
    report("verification", 0, len(seq.joints))
    replay, covered, masks = replay_views(prep.engine, basis, seq.joints, renders)
    # The matrix was rendered with the checker's branch; another branch, picked for a shorter order,
    # may put the arm into the view. Such views keep the rendered branch, and the order is redone.
    lost = [j for m, j in zip(masks, seq.order)
            if _lost_fraction(prep.pool_matrix, chosen[j], m) > MAX_LOST_SHARE]
    if lost:
        for j in lost:
            branches[j] = prep.pool_reach[chosen[j]].q[None, :]
        report("ordering", 0, 1)
        seq, path = order_and_connect(prep.checker, prep.checker.robot.home, branches, motion,
                                      budget=budget, vias=vias)
        report("ordering", 1, 1)
        report("verification", 0, len(seq.joints))
        replay, covered, masks = replay_views(prep.engine, basis, seq.joints, renders)
    t3 = time.perf_counter()
    first_view = np.full(len(s), -1, dtype=np.int64)
    for i in range(len(masks) - 1, -1, -1):
        first_view[masks[i]] = i
    views_out = []
    for i, (r, q, j) in enumerate(zip(replay, seq.joints, seq.order)):
        views_out.append(PlannedView(i, r["X_WS"], q, r["gain"], r["coverage"], int(prep.pool_index[chosen[j]])))
    limits_ok = prep.checker.robot.within_limits(seq.joints)
    verified = {"reachable": limits_ok and all(prep.checker.is_free(q) for q in seq.joints),
                "collision_free": path.collision_free}
    curve_masks = np.zeros(len(s), dtype=bool)
    curve = []
    for j in cover.views:
        col = column_rows(prep.pool_matrix, j)
        curve_masks[col] = True
        curve.append(basis.coverage(curve_masks))
    t4 = time.perf_counter()
    timings = {**prep.timings, **(timings or {}), "sequencing_s": t3 - t2, "verification_s": t4 - t3,
               "total_s": t4 - t0}
    return InspectionPlan(prep, cover, seq, path, views_out, covered, first_view, basis.coverage(covered), curve,
                          verified, timings)
