"""Proving a cover's view count on a model too large for HiGHS whole: the Lagrangian bound first, then the
exact MIP over the views that reduced costs leave (the core).

The Lagrangian refutes counts up to about the LP bound. Past it, with a cover of n views in hand, only
selections of n - 1 views matter, and at the Lagrangian's multipliers most views cannot be part of one
(forcing them in drives the bound below the target, bounds.core_views). Over the few views left, with
the rows merged again, HiGHS decides exactly whether n - 1 views reach the target: infeasible proves the
cover optimal; a cover found there is a better plan.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from vpdrake.planning.bounds import CoverageDual, core_views, set_cover_dual
from vpdrake.planning.cover_plan import merge_identical_rows
from vpdrake.planning.mip import MIP_MAX_NNZ, MipResult, MipTask, solve_mip

# Share of the time left that the Lagrangian gets before the core MIP takes the rest.
LAGRANGIAN_SHARE = 0.5
# HiGHS's dual bound is a float within its tolerances of an integer count: round up only past this slack.
_VIEW_BOUND_SLACK = 1e-6


@dataclass(frozen=True)
class CoverProof:
    """What the bounding found: a lower bound on #views and how, and the core MIP's result (views lifted)."""

    bound: int
    method: str      # "counting" (from the caller), "lagrangian", "core" (reduced costs alone), "core mip"
    mip: MipResult   # views in the matrix's own column indices; views None when it found no cover
    core_views: int  # views in the core the MIP ran on (0: none ran)


def prove_cover(dual: CoverageDual, M: sp.csc_matrix, start: np.ndarray, target: float, lb: int, lb_method: str,
                deadline: float) -> CoverProof:
    """Lower-bound the fewest views of merged matrix M (weights dual.w) reaching `target` (m^2), given a cover
    `start` (greedy order) and a proven bound lb; stops by `deadline` (time.time())."""
    nothing = MipResult(views=None, dual_bound=math.nan, optimal=False)
    n = len(start)
    w = dual.w
    bound, method, u = lb, lb_method, None
    lagrangian_deadline = time.time() + (deadline - time.time()) * LAGRANGIAN_SHARE
    for b, u in set_cover_dual(dual, M, start, target, lb):
        if b > bound:
            bound, method = b, "lagrangian"
        if bound >= n or time.time() >= lagrangian_deadline:
            break
    if bound >= n or u is None:
        return CoverProof(bound, method, nothing, 0)
    # The largest count still open whose core HiGHS can take (fewer views, smaller core).
    for t in range(n - 1, bound - 1, -1):
        core = core_views(dual, u, t, target)
        Mc, wc = merge_identical_rows(M[:, core], w)
        if wc.sum() < target:  # even all of the core together falls short: t views cannot reach the target
            return CoverProof(t + 1, "core", nothing, len(core))
        if len(Mc.indices) <= MIP_MAX_NNZ:
            break
    else:
        return CoverProof(bound, method, nothing, 0)
    scale = float(wc.mean())
    Mc.sort_indices()
    task = MipTask(kind="set_cover", indptr=Mc.indptr, indices=Mc.indices, shape=Mc.shape, weights=wc / scale,
                   rhs=target / scale, start=np.zeros(0, dtype=np.int64), deadline=deadline, max_views=t)
    res = solve_mip(task, iter(()))
    lifted = MipResult(views=None if res.views is None else core[res.views], dual_bound=res.dual_bound,
                       optimal=res.optimal, infeasible=res.infeasible)
    if res.infeasible:  # no t views of the core, hence none at all, reach the target
        return CoverProof(t + 1, "core mip", lifted, len(core))
    if not math.isnan(res.dual_bound):
        # A cover of fewer views than the core's bound would lie in the core (it has at most t views).
        b = min(math.ceil(res.dual_bound - _VIEW_BOUND_SLACK), t + 1)
        if b > bound:
            bound, method = b, "core mip"
    return CoverProof(bound, method, lifted, len(core))
