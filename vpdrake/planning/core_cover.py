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
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from vpdrake.planning.bounds import CoverageDual, core_views, set_cover_dual
from vpdrake.planning.cover_plan import merge_identical_rows
from vpdrake.planning.mip import MIP_MAX_NNZ, MipResult, MipTask, cpu_threads, solve_in_subprocess

# Share of the time left that the Lagrangian gets before the core MIP takes the rest.
LAGRANGIAN_SHARE = 0.5
# A core is merged (to see whether HiGHS can take it) only below this many times MIP_MAX_NNZ unmerged
# nonzeros: merging a large core takes seconds, and one this large stays too large once merged.
_MERGE_FACTOR = 4
# HiGHS's dual bound is a float within its tolerances of an integer count: round up only past this slack.
_VIEW_BOUND_SLACK = 1e-6


@dataclass(frozen=True)
class CoverProof:
    """What the bounding found: a lower bound on #views and how, and the core MIP's result (views lifted)."""

    bound: int
    method: str      # "counting" (from the caller), "lagrangian", "core" (reduced costs alone), "core mip"
    mip: MipResult   # views in the matrix's own column indices; views None when it found no cover
    core_views: int  # views in the core the MIP ran on (0: none ran)


class _Descent:
    """The set-cover Lagrangian, resumable: run it for a while, look at its multipliers, run it on."""

    def __init__(self, dual: CoverageDual, M: sp.csc_matrix, start: np.ndarray, target: float, lb: int,
                 lb_method: str) -> None:
        self.n = len(start)
        self.bound, self.method, self.u = lb, lb_method, None
        self._steps = set_cover_dual(dual, M, start, target, lb)
        self.running = True

    def run(self, until: float) -> None:
        """Step until `until` (time.time()), the start is proven optimal or the descent ends."""
        for b, u in self._steps:
            self.u = u
            if b > self.bound:
                self.bound, self.method = b, "lagrangian"
            if self.bound >= self.n or time.time() >= until:
                return
        self.running = False


def prove_cover(dual: CoverageDual, M: sp.csc_matrix, start: np.ndarray, target: float, lb: int, lb_method: str,
                deadline: float) -> CoverProof:
    """Lower-bound the fewest views of merged matrix M (weights dual.w) reaching `target` (m^2), given a cover
    `start` (greedy order) and a proven bound lb; stops by `deadline` (time.time()).

    The Lagrangian runs for LAGRANGIAN_SHARE of the time left, then the core MIP takes the rest once a
    core is small enough for HiGHS; until then the Lagrangian goes on (its cores shrink as it converges).
    """
    nothing = MipResult(views=None, dual_bound=math.nan, optimal=False)
    lag = _Descent(dual, M, start, target, lb, lb_method)
    lag.run(time.time() + (deadline - time.time()) * LAGRANGIAN_SHARE)
    while lag.bound < lag.n and lag.u is not None and time.time() < deadline:
        picked = _fitting_core(dual, M, lag.u, lag.n, lag.bound, target, deadline)
        if isinstance(picked, CoverProof):  # a core alone refuted its count: a better bound, and on
            lag.bound, lag.method = picked.bound, picked.method
        elif picked is not None:
            return _core_mip(*picked, target, deadline, lag)
        if not lag.running:
            break
        lag.run(time.time() + (deadline - time.time()) * LAGRANGIAN_SHARE)
    return CoverProof(lag.bound, lag.method, nothing, 0)


def _fitting_core(dual: CoverageDual, M: sp.csc_matrix, u: np.ndarray, n: int, bound: int, target: float,
                  deadline: float):
    """The largest count t in [bound, n) whose core HiGHS can take, as (t, core, merged matrix, weights); a
    CoverProof where a core alone refutes its count; None where no core fits."""
    size = np.diff(M.indptr)
    for t in range(n - 1, bound - 1, -1):  # fewer views, smaller core
        if time.time() >= deadline:
            return None
        core = core_views(dual, u, t, target)
        if size[core].sum() > _MERGE_FACTOR * MIP_MAX_NNZ:
            continue  # far too large even once its rows merge: skip the merge
        Mc, wc = merge_identical_rows(M[:, core], dual.w)
        if wc.sum() < target:  # even all of the core together falls short: t views cannot reach the target
            return CoverProof(t + 1, "core", MipResult(views=None, dual_bound=math.nan, optimal=False), len(core))
        if len(Mc.indices) <= MIP_MAX_NNZ:
            return t, core, Mc, wc
    return None


def _core_mip(t: int, core: np.ndarray, Mc: sp.csc_matrix, wc: np.ndarray, target: float, deadline: float,
              lag: _Descent) -> CoverProof:
    """HiGHS on the core: can t of its views reach the target? Infeasible refutes t for every view set."""
    scale = float(wc.mean())
    Mc.sort_indices()
    task = MipTask(kind="set_cover", indptr=Mc.indptr, indices=Mc.indices, shape=Mc.shape, weights=wc / scale,
                   rhs=target / scale, start=np.zeros(0, dtype=np.int64), deadline=deadline, max_views=t)
    # Always in a worker process killed at the deadline: even a small core's root can outrun HiGHS's own
    # limit by seconds, and the worker's ~0.3 s start is small next to the Lagrangian before it.
    res = solve_in_subprocess(replace(task, threads=cpu_threads()), iter(()))
    lifted = MipResult(views=None if res.views is None else core[res.views], dual_bound=res.dual_bound,
                       optimal=res.optimal, infeasible=res.infeasible)
    if res.infeasible:  # no t views of the core, hence none at all, reach the target
        return CoverProof(t + 1, "core mip", lifted, len(core))
    bound, method = lag.bound, lag.method
    if not math.isnan(res.dual_bound):
        # A cover of fewer views than the core's bound would lie in the core (it has at most t views).
        b = min(math.ceil(res.dual_bound - _VIEW_BOUND_SLACK), t + 1)
        if b > bound:
            bound, method = b, "core mip"
    return CoverProof(bound, method, lifted, len(core))
