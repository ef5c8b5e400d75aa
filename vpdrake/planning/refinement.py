"""Views around a plan not proven optimal: more candidates where its views sit, and the start of a second pass.

A plan's views sit on the candidates' grid of directions and positions; on the seed's meshes its best n - 1
views fall short of the target by a hair, and views between the grid's nodes carry them past it, and so
again below each cover found (workpiece_1 16 -> 15 or 14 views, abc_mesh_1_scale_4 24 -> 20;
docs/planning-at-scale.md). `refine_pool` adds the reachable views around given pool views
(vpdrake.views.neighbours) to a prepared pool; `refine_around` runs the rounds for a plan and says where
the second planning pass starts; `keep_own_views` leaves out again the views tried that its plan does not
use, for that pass, which proves the bound.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from vpdrake.coverage.matrix import build_visibility_matrix
from vpdrake.planning.cover_plan import CoverPlan, union_mask
from vpdrake.planning.greedy import CoverSearch, lazy_greedy, swap_search
from vpdrake.planning.prepared import Prepared
from vpdrake.planning.time_budget import TimeBudget
from vpdrake.views.candidates import CandidateSet
from vpdrake.views.neighbours import neighbour_views
from vpdrake.views.reachability import count_reasons
from vpdrake.views.roll_search import search_rolls

# Rounds in a row without a cover of fewer views before the views around a plan stop (plan_inspection's
# refine_views, the CLI's --refine-views): each view fewer has taken one or two rounds (docs/planning.md).
REFINE_ROUNDS = 3


def refine_pool(prep: Prepared, views: np.ndarray) -> Prepared:
    """`prep` with the reachable views around the pool's `views` (vpdrake.views.neighbours) added as candidates.

    Each neighbour takes its best reachable roll (the roll search, as the surface candidates do) and is
    rendered with the robot like the pool; the area basis stays as it was, so targets and coverage keep
    their meaning. Pool columns keep their indices: the new views come after them.
    """
    t0 = time.perf_counter()
    src = prep.pool_index[np.asarray(views, dtype=np.int64)]
    spec = prep.engine.spec
    near = neighbour_views(prep.candidates.poses[src], 0.5 * (spec.depth_min + spec.depth_max),
                           tuple(_labels(prep.candidates)[i] for i in src))
    # Without pending branches in the pool, its views carry all their free branches: so do the new ones.
    found = search_rolls(prep.checker, near, all_branches=not prep.pool_pending)
    ok = np.array([i for i, r in enumerate(found.reaches) if r.reachable], dtype=int)
    joints = np.array([found.reaches[i].q for i in ok]).reshape(-1, prep.checker.robot.dof)
    V = build_visibility_matrix(prep.engine, found.candidates.poses[ok], joints, method=prep.occlusion).matrix \
        if len(ok) else sp.csc_matrix((len(prep.engine.samples), 0), dtype=bool)
    wider = _with_views(prep, found.candidates, count_reasons(found.reaches), ok, [found.reaches[i] for i in ok],
                        [found.pending[i] for i in ok] if found.pending else [], sp.csc_matrix(V),
                        prep.neighbours + len(near))
    return replace(wider, timings={**prep.timings,
                                   "neighbours_s": prep.timings.get("neighbours_s", 0.0) + time.perf_counter() - t0})


def refine_around(prep: Prepared, weights: np.ndarray, cover: CoverPlan, target: float | None, rounds: int,
                  budget: TimeBudget) -> tuple[Prepared, np.ndarray]:
    """(The pool with views around the plan's, the best selection found in it) for a plan not proven optimal.

    With a target, the selection that matters is the incumbent cover's best n - 1 views (swap-polished),
    which fall short: each round adds the views around those not refined around yet (the cover's too) and
    polishes the selection with them; once it reaches the target it is the new cover and the rounds aim one
    view below it. They stop after `rounds` rounds in a row without a cover of fewer views, or past
    `budget.refine_s` (checked between rounds); the result is the last cover (the plan's, if none was found). With K views:
    `rounds` rounds polishing the plan's views. A cover not proven optimal has two views or more (one view
    is optimal wherever a view is needed); at a cover of one view the rounds stop.
    """
    def polish(p: Prepared, R: sp.csr_matrix, sel: np.ndarray) -> np.ndarray:
        return swap_search(p.pool_matrix, weights, sel, time.time() + budget.polish_s, R)

    stop = time.time() + budget.refine_s
    best = np.asarray(cover.views, dtype=np.int64)
    sel = best if target is None else polish(prep, prep.pool_matrix.tocsr(), best[:-1])
    around = np.union1d(best, sel)
    done: set[int] = set()
    idle = 0
    while idle < rounds and time.time() < stop:
        new = np.array([j for j in around if int(prep.pool_index[j]) not in done], dtype=np.int64)
        if len(new) == 0:
            break
        done.update(int(i) for i in prep.pool_index[new])
        prep = refine_pool(prep, new)
        # The pool's rows once a round, for its polishes and search: each would convert them again, a
        # large pool's conversion costing a good share of a round (docs/planning.md).
        R = prep.pool_matrix.tocsr()
        sel = polish(prep, R, sel)
        idle += 1
        if target is None:
            around = sel
            continue
        found = sel if weights[union_mask(prep.pool_matrix, sel)].sum() >= target else None
        if found is None:
            # Perturbed and polished for a while: what the new views allow beyond the nearest local optimum.
            # (The search looks below the cover it is given, from all but its last view: sel and one more.)
            search = CoverSearch(prep.pool_matrix, weights, target, np.append(sel, sel[0]), R)
            found = search.run(time.time() + budget.refine_search_s)
            sel = search.current
        if found is not None:  # the new cover, in greedy order: its last view adds least, the next aim drops it
            best = np.asarray(lazy_greedy(prep.pool_matrix, weights, candidates=found)[0], dtype=np.int64)
            idle = 0
            if len(best) < 2:
                break
            sel = polish(prep, R, best[:-1])
            around = np.union1d(best, sel)
        else:
            around = sel
    return prep, (sel if target is None else best)


def keep_own_views(base: Prepared, wider: Prepared, views: np.ndarray) -> tuple[Prepared, np.ndarray]:
    """(`base` with those of `wider`'s added views that `views` uses, `views` in its columns).

    The views around a plan that its cover does not use are left out again: the bound is then proven over
    the candidates and the plan's own views, where the LP of all the views tried is weaker (workpiece_1: with
    the 676 views around its plan the LP admits 14 views, with the 10 its 15-view cover uses it refutes 14).
    """
    n0 = base.pool_matrix.shape[1]
    views = np.asarray(views, dtype=np.int64)
    new = np.sort(views[views >= n0])
    src = wider.pool_index[new]
    labels = _labels(wider.candidates)
    own = CandidateSet(base.candidates.name, wider.candidates.poses[src], tuple(labels[i] for i in src))
    reasons = {k: (len(new) if k == "ok" else 0) for k in base.candidate_reasons}
    kept = _with_views(base, own, reasons, np.arange(len(new)), [wider.pool_reach[j] for j in new],
                       [wider.pool_pending[j] for j in new] if wider.pool_pending else [],
                       wider.pool_matrix[:, new], len(new))
    column = {int(j): n0 + k for k, j in enumerate(new)}
    return replace(kept, timings=wider.timings), np.array([column.get(int(j), int(j)) for j in views], dtype=np.int64)


def _with_views(prep: Prepared, added: CandidateSet, reasons: dict[str, int], reachable: np.ndarray, reaches: list,
                pending: list, columns: sp.csc_matrix, neighbours: int) -> Prepared:
    """`prep` with the candidates `added` (their reachability `reasons` counted), of which those at `reachable`
    join the pool with their `reaches`, IK branches still `pending` (where the pool keeps them) and matrix
    `columns`; `neighbours`: the candidates around plans now among them."""
    base = prep.candidates
    cand = CandidateSet(base.name, np.concatenate([base.poses, added.poses]), _labels(base) + _labels(added))
    return replace(prep, candidates=cand, neighbours=neighbours,
                   candidate_reasons={k: n + reasons[k] for k, n in prep.candidate_reasons.items()},
                   pool_index=np.concatenate([prep.pool_index, len(base) + np.asarray(reachable, dtype=int)]),
                   pool_reach=prep.pool_reach + list(reaches),
                   pool_pending=prep.pool_pending + tuple(pending) if prep.pool_pending else (),
                   pool_matrix=sp.hstack([prep.pool_matrix, columns], format="csc"))


def _labels(cand: CandidateSet) -> tuple[str, ...]:
    """A label per candidate: the set's own, or "candidate i" where it has none."""
    return cand.labels or tuple(f"candidate {i}" for i in range(len(cand)))
