"""Proving a cover's view count on a model too large for HiGHS whole: the Lagrangian bound first, then the
exact MIP over the views that reduced costs leave (the core); better covers found on the way.

The Lagrangian refutes counts up to about the LP bound. Past it, with a cover of n views in hand, only
selections of n - 1 views matter, and at the Lagrangian's multipliers most views cannot be part of one
(forcing them in drives the bound below the target, bounds.core_views). Over the few views left, with
the rows merged again, HiGHS decides exactly whether n - 1 views reach the target: infeasible proves the
cover optimal; a cover found there is a better plan. By turns with the Lagrangian, a local search looks for
a cover of one view fewer (greedy.CoverSearch): a better cover shrinks the gap from above.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from vpdrake.planning.bounds import CoverageDual, core_views, set_cover_dual
from vpdrake.planning.cover_plan import merge_identical_rows, union_mask
from vpdrake.planning.greedy import CoverSearch, lazy_greedy, shrink_cover
from vpdrake.planning.mip import MIP_MAX_NNZ, MipTask, solve_in_subprocess
from vpdrake.util.machine import available_cores

# Share of the time left that the Lagrangian gets before the core MIP takes the rest.
LAGRANGIAN_SHARE = 0.5
# A core is merged (to see whether HiGHS can take it) only below this many times MIP_MAX_NNZ unmerged
# nonzeros: merging a large core takes seconds, and one this large stays too large once merged.
_MERGE_FACTOR = 4
# HiGHS's dual bound is a float within its tolerances of an integer count: round up only past this slack.
_VIEW_BOUND_SLACK = 1e-6
# Seconds of one turn of the Lagrangian or the cover search (_alternate): a few hundred steps of either.
_TURN_S = 0.5
# Their turns while a core MIP runs in its worker: short, so the worker stops soon after they settle its question.
_SIDE_TURN_S = 0.1
# The shortest turn of a cover search that gains nothing, as a share of the Lagrangian's turn.
_LEAST_SEARCH_TURN = 0.5


@dataclass(frozen=True)
class CoverProof:
    """What the bounding found: a lower bound on #views and how, and the fewest-view cover seen."""

    bound: int
    method: str         # "counting" (from the caller), "lagrangian", "core" (reduced costs alone), "core mip"
    cover: np.ndarray   # the start, or a cover of fewer views (the matrix's own column indices)
    core_views: int     # views in the last core the MIP ran on (0: none ran)
    u: np.ndarray | None = None  # the multipliers that raised the Lagrangian's bound last (merged rows), else None


class _Descent:
    """The set-cover Lagrangian, resumable, with the incumbent cover (what is left to prove) and the proven bound."""

    def __init__(self, dual: CoverageDual, M: sp.csc_matrix, start: np.ndarray, target: float, lb: int,
                 lb_method: str, R: sp.csr_matrix | None = None, u0: np.ndarray | None = None) -> None:
        self.dual, self.M, self.target = dual, M, target
        self.cover = np.asarray(start, dtype=np.int64)
        self.bound, self.method, self.u = lb, lb_method, None
        self.proof_u = None  # the multipliers that raised the bound last (self.u: the descent's latest best)
        self.R = M.tocsr() if R is None else R  # rows of M, for the cover search and its shrinks
        self._steps = set_cover_dual(dual, M, self.cover, target, lb, u0=u0)
        self.running = True

    @property
    def n(self) -> int:
        """Views in the incumbent cover."""
        return len(self.cover)

    def run(self, until: float) -> None:
        """Step until `until` (time.time()), the incumbent is proven optimal or the descent ends."""
        while self.bound < self.n and time.time() < until:
            try:
                b, self.u = next(self._steps)
            except StopIteration:
                self.running = False
                return
            if b > self.bound:
                self.proof_u = self.u
            self.raise_bound(b, "lagrangian", restart=False)

    def raise_bound(self, b: int, method: str, restart: bool = True) -> None:
        """Take a proven bound b where it is tighter; `restart`: aim the descent at the counts still open."""
        if b > self.bound:
            self.bound, self.method = b, method
            if restart and self.u is not None:
                self._restart()

    def offer(self, views: np.ndarray | None) -> None:
        """Take `views` as the incumbent where it is a cover of fewer views. The descent goes on as it was: it aims
        at the fewest views not yet refuted, whatever the cover; a smaller cover only leaves less to prove."""
        if views is None or len(views) >= self.n:
            return
        if float(self.dual.w[union_mask(self.M, views)].sum()) < self.target:
            return
        self.cover = np.asarray(views, dtype=np.int64)

    def _restart(self) -> None:
        """A descent from the latest multipliers, aimed at the fewest views not yet refuted."""
        self._steps = set_cover_dual(self.dual, self.M, self.cover, self.target, self.bound, u0=self.u)
        self.running = True


def prove_cover(dual: CoverageDual, M: sp.csc_matrix, start: np.ndarray, target: float, lb: int, lb_method: str,
                deadline: float, R: sp.csr_matrix | None = None, u0: np.ndarray | None = None) -> CoverProof:
    """Lower-bound the fewest views of merged matrix M (weights dual.w) reaching `target` (m^2), given a cover
    `start` (greedy order) and a proven bound lb, and look for a cover of fewer views; stops by `deadline`.
    `R` is M in CSR, where the caller has it; `u0`: multipliers for the Lagrangian to start from.

    The Lagrangian (by turns with the cover search) runs for LAGRANGIAN_SHARE of the time left or until it
    ends, then a core MIP wherever a core is small enough for HiGHS, the Lagrangian again, and so on until
    the cover is proven optimal or time runs out (its cores shrink as it converges, and each proven count
    narrows the next core). Where the descent has ended and no core fits, the search has the time left.
    """
    lag = _Descent(dual, M, start, target, lb, lb_method, R, u0)
    search = CoverSearch(M, dual.w, target, lag.cover, lag.R)
    core_size = 0
    while lag.bound < lag.n and time.time() < deadline:
        _alternate(lag, search, time.time() + (deadline - time.time()) * LAGRANGIAN_SHARE, deadline)
        if lag.bound >= lag.n or lag.u is None:
            continue
        picked = _fitting_core(dual, M, lag.u, lag.n, lag.bound, target, deadline)
        if picked is not None:
            t, core, Mc, wc = picked
            if Mc is None:  # even all of the core together falls short: t views cannot reach the target
                lag.raise_bound(t + 1, "core")
            else:
                core_size = len(core)
                # Half the time left, not all: a core taken early (loose multipliers) can be far harder than
                # the one a few more seconds of the Lagrangian leave (docs/planning.md).
                _core_mip(t, core, Mc, wc, target, time.time() + (deadline - time.time()) * LAGRANGIAN_SHARE, lag,
                          search)
        elif not lag.running:  # the descent has ended and no core fits: only a better cover can help now
            n = lag.n
            _alternate(lag, search, deadline, deadline)
            if lag.n == n:
                break  # out of time: a smaller cover would have had its n - 1 tried on a core
    return CoverProof(lag.bound, lag.method, lag.cover, core_size, lag.proof_u)


def _alternate(lag: _Descent, search: CoverSearch, until: float, deadline: float) -> None:
    """The Lagrangian and the cover search by turns of _TURN_S until `until`, the incumbent is proven optimal, or
    the descent ends (a core MIP may go on from there), whichever comes first; with the descent ended at the
    call, until a smaller cover is found (its n - 1 may have a core that fits).

    One thread, two jobs that each need seconds on some part (the welded frame's bound 42 takes the
    Lagrangian ~3 s, its 42-view cover the search ~2 s; workpiece_1's bound the Lagrangian all it gets):
    turns give each its share without knowing which will finish first. With the descent ended, the search
    has the turns to itself.
    """
    ended, n = not lag.running, lag.n
    for _ in _turns(lag, search, _TURN_S, until, deadline):
        if lag.bound >= lag.n or time.time() >= until or (lag.n < n if ended else not lag.running):
            return


def _turns(lag: _Descent, search: CoverSearch, turn: float, until: float, deadline: float) -> Iterator[None]:
    """Turns of `turn` s (to `until` at most), the Lagrangian's (while it runs) and the search's; one item each.

    A search round begun may run on to `deadline`. A cover the search finds becomes the incumbent, and the
    search then looks for one view fewer.
    """
    search_turn = turn
    while lag.bound < lag.n:
        if lag.running:
            lag.run(min(until, time.time() + turn))
            yield
            if lag.bound >= lag.n:
                return
        if search.n != lag.n:  # a core MIP found a smaller cover
            search.aim_below(lag.cover)
        before = search.best_area
        found = search.run(min(until, time.time() + (search_turn if lag.running else turn)), deadline)
        if found is not None:
            lag.offer(shrink_cover(lag.M, lag.dual.w, found, lag.target, deadline, lag.R))
            search.aim_below(lag.cover)
        # A search that gained no area in its turn gets half the next (down to half the Lagrangian's):
        # on some parts it stalls just short of the target while the bound still climbs, on others it gains
        # in most turns until it finds its cover (docs/planning.md).
        stalled = found is None and search.best_area <= before
        search_turn = max(turn * _LEAST_SEARCH_TURN, search_turn / 2) if stalled else turn
        yield


def _fitting_core(dual: CoverageDual, M: sp.csc_matrix, u: np.ndarray, n: int, bound: int, target: float,
                  deadline: float):
    """The largest count t in [bound, n) whose core HiGHS can take, as (t, core, merged matrix, weights), with
    matrix None where the core alone refutes t; None where no core fits."""
    size = np.diff(M.indptr)
    for t in range(n - 1, bound - 1, -1):  # fewer views, smaller core
        if time.time() >= deadline:
            return None
        core = core_views(dual, u, t, target)
        if size[core].sum() > _MERGE_FACTOR * MIP_MAX_NNZ:
            continue  # far too large even once its rows merge: skip the merge
        Mc, wc = merge_identical_rows(M[:, core], dual.w)
        if wc.sum() < target:
            return t, core, None, None
        if len(Mc.indices) <= MIP_MAX_NNZ:
            return t, core, Mc, wc
    return None


def _core_mip(t: int, core: np.ndarray, Mc: sp.csc_matrix, wc: np.ndarray, target: float, deadline: float,
              lag: _Descent, search: CoverSearch) -> None:
    """HiGHS on the core until `deadline`: can t of its views reach the target? Its answer goes into `lag`
    (infeasible refutes t for every view set; its dual bound holds for every cover of at most t views; a
    cover found is a better incumbent)."""
    scale = float(wc.mean())
    Mc.sort_indices()
    task = MipTask(kind="set_cover", indptr=Mc.indptr, indices=Mc.indices, shape=Mc.shape, weights=wc / scale,
                   rhs=target / scale, start=np.zeros(0, dtype=np.int64), deadline=deadline, max_views=t)
    # Always in a worker process killed at the deadline: even a small core's root can outrun HiGHS's own
    # limit by seconds, and the worker's ~0.3 s start is small next to the Lagrangian before it. Meanwhile
    # the Lagrangian and the search go on here, in short turns, on a core of their own (HiGHS's branching is
    # mostly serial); the worker is stopped once they settle its question.
    side = _turns(lag, search, _SIDE_TURN_S, deadline, deadline)
    res = solve_in_subprocess(replace(task, threads=max(1, available_cores() - 1)), side,
                              lambda: lag.bound > t or lag.n <= t)
    if res.infeasible:  # no t views of the core, hence none at all, reach the target
        lag.raise_bound(t + 1, "core mip")
        return
    if not math.isnan(res.dual_bound):
        # A cover of at most t views lies in the core (with t - k more views it is a t-view selection reaching
        # the target, and those use core views only): the core's bound holds for it, t + 1 for the others.
        lag.raise_bound(min(math.ceil(res.dual_bound - _VIEW_BOUND_SLACK), t + 1), "core mip")
    if res.views is not None:
        lag.offer(_topped_up(lag.M, lag.dual.w, core[res.views], target))


def _topped_up(M: sp.csc_matrix, w: np.ndarray, views: np.ndarray, target: float) -> np.ndarray:
    """`views`, topped up greedily where HiGHS's feasibility tolerance let them fall short of the target by a hair."""
    if float(w[union_mask(M, views)].sum()) >= target:
        return views
    extra, _, _ = lazy_greedy(M, w, target=target, initial=views)
    return np.concatenate([views, np.asarray(extra, dtype=np.int64)])
