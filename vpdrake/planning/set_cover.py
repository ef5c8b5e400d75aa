"""View selection over a visibility matrix: lazy greedy and HiGHS MIP for max coverage and partial set cover.

`A` is a (n_samples, n_views) sparse bool matrix (A[i, j]: view j measures sample i) and `weights` the
area (m^2) each sample stands for. Budgeted max coverage picks k views maximising the covered area;
partial set cover picks the fewest views reaching a target area.

The "ilp" pipeline: merge identical visibility rows (what makes the MIPs tractable at 20k-60k
samples), polish the greedy start by swap local search, run the HiGHS MIP from it (in a worker
process for large models, so the time limit holds), and meanwhile tighten a Lagrangian bound.
Every reported bound is proven; the gap is measured against the tightest one.
"""

from __future__ import annotations

import heapq
import math
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import highspy
import numpy as np
import scipy.sparse as sp

MIP_REL_GAP = 1e-4  # HiGHS stops (and calls the plan optimal) once the proven relative gap is below this
_TOL = 1e-9  # relative to the coverable area: float slack for "target reached" / "covers everything"
_SEED = 0

_banner_lock = threading.Lock()
_banner_done = False


@dataclass(frozen=True)
class CoverPlan:
    """A set of selected views with its covered area and a proven bound on how far from optimal it is."""

    views: np.ndarray  # (n_sel,) int view (column) indices, largest marginal gain first
    covered_area: float  # m^2 covered by the union of the selected views
    gains: np.ndarray  # (n_sel,) m^2 marginal area each view adds, in `views` order
    objective: str  # "max_coverage" (budget k) or "set_cover" (fewest views reaching a target area)
    optimal: bool  # proven optimal (for HiGHS: to the relative gap MIP_REL_GAP)
    gap: float  # proven relative gap: (bound - covered)/bound or (n_views - lower_bound)/n_views
    bound: float  # upper bound on covered area (max_coverage) / lower bound on #views (set_cover)
    solver: str  # "greedy" | "highs"
    seconds: float  # wall time of the call


class InfeasibleTargetError(ValueError):
    """The target area exceeds what the union of all views covers."""


# ----------------------------------------------------------------------------------------------------
# inputs


def _canonical(A) -> sp.csc_matrix:
    """A as a bool CSC matrix without duplicates or stored False entries (copies only when needed)."""
    M = sp.csc_matrix(A)
    if M.ndim != 2:
        raise ValueError(f"visibility matrix must be 2-D, got shape {M.shape}")
    if M.dtype != np.bool_ or not M.has_canonical_format or (M.nnz and not M.data.all()):
        M = M.copy()
        M.sum_duplicates()
        M = M.astype(bool)
        M.eliminate_zeros()
    return M


def _weights(weights, n_samples: int) -> np.ndarray:
    """(n_samples,) float64 non-negative finite sample areas (m^2)."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n_samples,):
        raise ValueError(f"weights must have shape ({n_samples},) to match the matrix rows, got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative (sample areas in m^2)")
    return w


def _column_rows(A: sp.csc_matrix, j: int) -> np.ndarray:
    """Row indices of column j."""
    return A.indices[A.indptr[j]:A.indptr[j + 1]]


def _union_mask(A: sp.csc_matrix, views: np.ndarray) -> np.ndarray:
    """(n_samples,) bool: rows measured by any of `views`."""
    mask = np.zeros(A.shape[0], dtype=bool)
    if len(views):
        mask[A[:, np.asarray(views, dtype=np.int64)].indices] = True
    return mask


def coverable_area(A, weights) -> float:
    """Area (m^2) of the samples that at least one view measures: the most any plan can cover."""
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    return float(w[np.unique(A.indices)].sum())


def covered_area(A, weights, views) -> float:
    """Area (m^2) covered by the union of `views`."""
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    return float(w[_union_mask(A, _views_array(views, A.shape[1]))].sum())


def _views_array(views, n_views: int) -> np.ndarray:
    """Validated (n,) int64 view indices."""
    v = np.asarray(views, dtype=np.int64).reshape(-1)
    if v.size and (v.min() < 0 or v.max() >= n_views):
        raise ValueError(f"view indices must lie in [0, {n_views}), got range [{v.min()}, {v.max()}]")
    return v


def merge_identical_rows(A, weights) -> tuple[sp.csc_matrix, np.ndarray]:
    """Merge samples with identical visibility rows (weights summed); drop rows with zero weight or no view.

    Returns the (n_merged, n_views) bool CSC matrix and its (n_merged,) weights, rows in first-seen order.
    """
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    R = A.tocsr()
    R.sort_indices()
    keep = np.flatnonzero((w > 0) & (np.diff(R.indptr) > 0))
    group_of = np.empty(len(keep), dtype=np.int64)
    first: dict[bytes, int] = {}
    reps: list[int] = []
    indptr, indices = R.indptr, R.indices
    for n, i in enumerate(keep):
        key = indices[indptr[i]:indptr[i + 1]].tobytes()
        g = first.setdefault(key, len(reps))
        if g == len(reps):
            reps.append(int(i))
        group_of[n] = g
    merged_w = np.bincount(group_of, weights=w[keep], minlength=len(reps)).astype(np.float64)
    return R[np.asarray(reps, dtype=np.int64)].tocsc(), merged_w


# ----------------------------------------------------------------------------------------------------
# greedy


def _greedy(A: sp.csc_matrix, w: np.ndarray, *, k: int | None = None, target: float | None = None,
            candidates: np.ndarray | None = None,
            initial: np.ndarray | None = None) -> tuple[list[int], list[float], np.ndarray]:
    """Lazy greedy: (chosen views, their marginal gains (m^2), final covered mask (n_samples,) bool).

    Stops after k views, once the covered area (counting `initial`) reaches `target`, or when no
    candidate adds area. Stale gains in the heap are upper bounds (coverage is submodular), so a
    recomputed gain that still beats the next stale one is the true maximum.
    """
    covered = np.zeros(A.shape[0], dtype=bool)
    if initial is not None and len(initial):
        covered |= _union_mask(A, initial)
    area = float(w[covered].sum())
    cand = np.arange(A.shape[1]) if candidates is None else np.unique(np.asarray(candidates, dtype=np.int64))
    gains0 = A[:, cand].T @ np.where(covered, 0.0, w) if len(cand) else np.zeros(0)
    heap = [(-float(g), int(j)) for g, j in zip(gains0, cand) if g > 0]
    heapq.heapify(heap)
    views: list[int] = []
    gains: list[float] = []
    while heap and (k is None or len(views) < k) and (target is None or area < target):
        _, j = heapq.heappop(heap)
        rows = _column_rows(A, j)
        new = rows[~covered[rows]]
        g = float(w[new].sum())
        if g <= 0.0:
            continue
        if heap and g < -heap[0][0]:
            heapq.heappush(heap, (-g, j))
            continue
        covered[new] = True
        area += g
        views.append(j)
        gains.append(g)
    return views, gains, covered


def _max_coverage_bound(A: sp.csc_matrix, w: np.ndarray, k: int, covered: np.ndarray, area: float,
                        coverable: float) -> float:
    """Upper bound (m^2) on the best k-view coverage, given the greedy solution's covered mask and area.

    The tighter of the classic greedy guarantee area / (1 - (1 - 1/k)^k) and the online bound
    (coverable area, area + the k largest marginal gains w.r.t. the solution).
    """
    if k <= 0:
        return 0.0
    if area >= coverable * (1.0 - _TOL):
        return area
    classic = area / (1.0 - (1.0 - 1.0 / k) ** k)
    return max(area, min(classic, _online_bound(A, w, k, covered, area, coverable)))


def _swap_search(M: sp.csc_matrix, w: np.ndarray, views: np.ndarray, deadline: float) -> np.ndarray:
    """1-swap local search: replace a view by the best outside one while that adds area; same count.

    A cheap polish of the greedy start (typically +1-3 % area) that a large MIP may not reach in time.
    """
    sel = [int(j) for j in views]
    count = np.zeros(M.shape[0], dtype=np.int64)  # how many selected views see each row
    for j in sel:
        count[_column_rows(M, j)] += 1
    Mt = M.T.tocsr().astype(np.float64)
    improved = True
    while improved and time.time() < deadline:
        improved = False
        for pos in range(len(sel)):
            if time.time() >= deadline:
                break
            j = sel[pos]
            rows = _column_rows(M, j)
            loss = float(w[rows[count[rows] == 1]].sum())
            count[rows] -= 1
            gains = Mt @ np.where(count > 0, 0.0, w)
            gains[sel] = -1.0
            best = int(np.argmax(gains))
            if gains[best] > loss * (1.0 + 1e-9):
                sel[pos] = best
                count[_column_rows(M, best)] += 1
                improved = True
            else:
                count[rows] += 1
    return np.asarray(sel, dtype=np.int64)


def _shrink_cover(M: sp.csc_matrix, w: np.ndarray, views: np.ndarray, target: float, deadline: float) -> np.ndarray:
    """Drop one view at a time while a swap-polished prefix of the cover (greedy order) still reaches target."""
    best = np.asarray(_greedy(M, w, candidates=views)[0], dtype=np.int64)
    while len(best) > 1 and time.time() < deadline:
        trial = _swap_search(M, w, best[:-1], deadline)
        if w[_union_mask(M, trial)].sum() < target:
            break
        best = np.asarray(_greedy(M, w, candidates=trial)[0], dtype=np.int64)
    return best


def _set_cover_lower_bound(A: sp.csc_matrix, w: np.ndarray, target: float) -> int:
    """Fewest views whose individual areas could sum to `target` (a valid lower bound on any cover)."""
    if target <= 0:
        return 0
    col_area = np.sort(A.T @ w)[::-1]
    return int(min(np.searchsorted(np.cumsum(col_area), target) + 1, len(col_area)))


def _check_target(target_area: float, coverable: float) -> float:
    """The target relaxed by float slack; raises InfeasibleTargetError if no set of views reaches it."""
    if not math.isfinite(target_area):
        raise ValueError(f"target_area must be finite, got {target_area}")
    if target_area > coverable * (1.0 + _TOL):
        raise InfeasibleTargetError(
            f"target area {target_area:.6g} m^2 exceeds the {coverable:.6g} m^2 that the union of all "
            f"views covers; lower the target (e.g. use a target fraction of the coverable area)")
    return target_area - _TOL * coverable


def _plan(A: sp.csc_matrix, w: np.ndarray, views: list[int], gains: list[float], covered: np.ndarray, *,
          objective: str, bound: float, optimal: bool, solver: str, t0: float) -> CoverPlan:
    """Assemble a CoverPlan, computing the gap from the bound."""
    area = float(w[covered].sum())
    n = len(views)
    if objective == "max_coverage":
        bound = max(bound, area)
        gap = (bound - area) / bound if bound > 0 else 0.0
        optimal = optimal or gap <= _TOL
    else:
        bound = float(min(bound, n))
        gap = (n - bound) / n if n else 0.0
        optimal = optimal or gap == 0.0
    return CoverPlan(views=np.asarray(views, dtype=np.int64), covered_area=area,
                     gains=np.asarray(gains, dtype=np.float64), objective=objective, optimal=bool(optimal),
                     gap=float(max(gap, 0.0)), bound=float(bound), solver=solver,
                     seconds=time.perf_counter() - t0)


def greedy_max_coverage(A, weights, k: int | None = None, target_area: float | None = None) -> CoverPlan:
    """Lazy greedy view selection: stop at k views, once covered >= target_area (m^2), or when nothing adds area.

    With only k: objective "max_coverage", bound = the tightest of the (1-1/e) guarantee, the coverable
    area and the online submodular bound. With target_area (or neither: cover all coverable area):
    objective "set_cover", bound = fewest views whose individual areas reach the target. With both,
    it stops at whichever comes first (the plan may then fall short of the target).
    """
    t0 = time.perf_counter()
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    if k is not None and k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    coverable = float(w[np.unique(A.indices)].sum())
    if k is not None and target_area is None:
        views, gains, covered = _greedy(A, w, k=k)
        area = float(w[covered].sum())
        bound = _max_coverage_bound(A, w, k, covered, area, coverable)
        return _plan(A, w, views, gains, covered, objective="max_coverage", bound=bound, optimal=False,
                     solver="greedy", t0=t0)
    target = coverable if target_area is None else float(target_area)
    target_eff = _check_target(target, coverable)
    views, gains, covered = _greedy(A, w, k=k, target=target_eff)
    lb = _set_cover_lower_bound(A, w, target_eff)
    plan = _plan(A, w, views, gains, covered, objective="set_cover", bound=lb, optimal=False,
                 solver="greedy", t0=t0)
    if plan.covered_area < target_eff:  # stopped by k short of the target: not a cover at all
        plan = replace(plan, optimal=False)
    return plan


def coverage_curve(A, weights, views: np.ndarray) -> np.ndarray:
    """(len(views),) cumulative covered area (m^2) after each view, in the given order."""
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    covered = np.zeros(A.shape[0], dtype=bool)
    out = np.empty(len(views), dtype=np.float64)
    area = 0.0
    for n, j in enumerate(_views_array(views, A.shape[1])):
        rows = _column_rows(A, int(j))
        new = rows[~covered[rows]]
        covered[new] = True
        area += float(w[new].sum())
        out[n] = area
    return out


# ----------------------------------------------------------------------------------------------------
# HiGHS MIPs
#
# HiGHS checks its time limit only between phases, and root cut separation on a large coverage MIP can
# run many seconds past it. Large MIPs therefore run in a worker process that streams its incumbents
# and dual bounds back and is killed at the deadline; small ones (where the ~0.3 s worker start would
# dominate and HiGHS keeps time well) run in-process.

_SUBPROCESS_MIN_NNZ = 20_000  # merged-matrix nonzeros from which the MIP runs in a worker process
_POLISH_SHARE = 1 / 3  # at most this share of an ILP's time goes to local search on its start
_HIGHS_MARGIN_S = 0.3  # HiGHS's own limit ends this much before the deadline, to hand its result over
_WORKER_CMD = "from vpdrake.planning.set_cover import _worker_main; _worker_main()"


def _new_highs(threads: int | None = None) -> highspy.Highs:
    """A silent, seeded Highs instance (default: all cores); the once-per-process banner is kept off stdout."""
    global _banner_done
    with _banner_lock:
        if _banner_done:
            h = highspy.Highs()
        else:
            # HiGHS prints a copyright banner on stdout (fd 1) the first time a Highs is made, before any
            # option can silence it; a CLI writing JSON to stdout must not get it.
            try:
                saved = os.dup(1)
            except OSError:
                saved = None
            try:
                if saved is not None:
                    devnull = os.open(os.devnull, os.O_WRONLY)
                    os.dup2(devnull, 1)
                    os.close(devnull)
                h = highspy.Highs()
            finally:
                if saved is not None:
                    os.dup2(saved, 1)
                    os.close(saved)
            _banner_done = True
    h.setOptionValue("output_flag", False)
    h.setOptionValue("random_seed", _SEED)
    h.setOptionValue("mip_rel_gap", MIP_REL_GAP)
    h.setOptionValue("threads", threads or _threads())
    return h


def _threads() -> int:
    """CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class _MipTask:
    """Everything a (possibly remote) MIP solve needs; plain arrays so it pickles cheaply."""

    kind: str  # "max_coverage" | "set_cover"
    indptr: np.ndarray  # merged (m, n) bool CSC matrix
    indices: np.ndarray
    shape: tuple[int, int]
    weights: np.ndarray  # (m,) merged weights, scaled to mean 1
    rhs: float  # view budget k (max_coverage) or scaled target area (set_cover)
    start: np.ndarray  # MIP-start view indices
    deadline: float  # time.time() by which the result must be back
    threads: int | None = None  # HiGHS threads (None: all cores)

    def matrix(self) -> sp.csc_matrix:
        """The merged (m, n) visibility matrix."""
        return sp.csc_matrix((np.ones(len(self.indices), dtype=bool), self.indices, self.indptr),
                             shape=self.shape)


@dataclass(frozen=True)
class _MipResult:
    """What a HiGHS solve gave: selected views (None without a feasible solution) and the dual bound."""

    views: np.ndarray | None
    dual_bound: float  # in the (scaled) objective units; nan when HiGHS reported none
    optimal: bool


def _mip_lp(task: _MipTask) -> highspy.HighsLp:
    """The MIP as a HighsLp: columns x (n binaries) then y (m in [0, 1]); constraint matrix built in one go."""
    M = task.matrix().astype(np.float64)
    m, n = task.shape
    coverage = [-M, sp.identity(m, format="csc")]  # rows 0..m-1: y_i - sum_j A_ij x_j <= 0
    if task.kind == "max_coverage":  # max sum w_i y_i, row m: sum_j x_j <= k
        C = sp.bmat([coverage, [sp.csc_matrix(np.ones((1, n))), None]], format="csc")
        cost = np.concatenate([np.zeros(n), task.weights])
        row_lower, row_upper = np.full(m + 1, -np.inf), np.concatenate([np.zeros(m), [task.rhs]])
    else:  # min sum x_j, row m: sum_i w_i y_i >= target
        C = sp.bmat([coverage, [None, sp.csc_matrix(task.weights[None, :])]], format="csc")
        cost = np.concatenate([np.ones(n), np.zeros(m)])
        row_lower = np.concatenate([np.full(m, -np.inf), [task.rhs]])
        row_upper = np.concatenate([np.zeros(m), [np.inf]])
    C.sort_indices()
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n + m, m + 1
    lp.col_cost_ = cost
    lp.col_lower_ = np.zeros(n + m)
    lp.col_upper_ = np.ones(n + m)
    lp.row_lower_ = row_lower
    lp.row_upper_ = row_upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = n + m, m + 1
    lp.a_matrix_.start_ = C.indptr.astype(np.int32)
    lp.a_matrix_.index_ = C.indices.astype(np.int32)
    lp.a_matrix_.value_ = C.data
    lp.integrality_ = [highspy.HighsVarType.kInteger] * n + [highspy.HighsVarType.kContinuous] * m
    lp.sense_ = highspy.ObjSense.kMaximize if task.kind == "max_coverage" else highspy.ObjSense.kMinimize
    return lp


def _start_vector(M: sp.csc_matrix, views: np.ndarray) -> np.ndarray:
    """(n_views + n_rows,) MIP start: x_j = 1 for `views`, y_i = 1 for the rows they cover."""
    x = np.zeros(M.shape[1])
    x[views] = 1.0
    return np.concatenate([x, _union_mask(M, views).astype(np.float64)])


def _finite_or_nan(v: float) -> float:
    """v, or nan when HiGHS reports +-inf (no bound yet)."""
    v = float(v)
    return v if math.isfinite(v) else math.nan


def _solve_in_process(task: _MipTask, report=None) -> _MipResult:
    """Solve the task's MIP here; `report(msg)` (if given) receives incumbents and dual bounds as found."""
    n = task.shape[1]
    h = _new_highs(task.threads)
    h.setOptionValue("time_limit", max(task.deadline - _HIGHS_MARGIN_S - time.time(), 1e-3))
    if h.passModel(_mip_lp(task)) == highspy.HighsStatus.kError:
        raise RuntimeError("HiGHS rejected the coverage MIP model")
    sol = highspy.HighsSolution()
    sol.col_value = _start_vector(task.matrix(), task.start)
    sol.value_valid = True
    h.setSolution(sol)  # an infeasible start is simply not used
    if report is not None:
        # the log is the only place HiGHS publishes its dual bound while solving; send it, not print it
        h.setOptionValue("output_flag", True)
        h.setOptionValue("log_to_console", False)
        h.setOptionValue("mip_min_logging_interval", 0.2)
        h.cbMipImprovingSolution += lambda e: report(
            ("solution", np.flatnonzero(np.asarray(e.data_out.mip_solution)[:n] > 0.5)))
        h.cbMipLogging += lambda e: report(("bound", _finite_or_nan(e.data_out.mip_dual_bound)))
    if h.run() == highspy.HighsStatus.kError:
        raise RuntimeError(f"HiGHS failed: {h.modelStatusToString(h.getModelStatus())}")
    info = h.getInfo()
    views = None
    if info.primal_solution_status == 2:  # kSolutionStatusFeasible
        views = np.flatnonzero(np.asarray(h.getSolution().col_value[:n]) > 0.5)
    return _MipResult(views=views, dual_bound=_finite_or_nan(info.mip_dual_bound),
                      optimal=h.getModelStatus() == highspy.HighsModelStatus.kOptimal)


def _worker_main() -> None:
    """MIP worker process: a pickled _MipTask on stdin; pickled progress messages and the result on stdout."""
    out = os.fdopen(os.dup(1), "wb")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # whatever HiGHS prints must not corrupt the message stream
    os.close(devnull)
    task = pickle.load(sys.stdin.buffer)

    def report(msg: tuple) -> None:
        pickle.dump(msg, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()

    report(("done", _solve_in_process(task, report)))
    out.close()


def _solve_in_subprocess(task: _MipTask, side: Iterator) -> _MipResult:
    """Solve the task's MIP in a worker process killed at task.deadline, stepping `side` while it runs."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])  # so the worker imports this very vpdrake
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    try:
        proc = subprocess.Popen([sys.executable, "-c", _WORKER_CMD], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
    except OSError:  # no interpreter to start (embedded Python): solve here, time limit as HiGHS keeps it
        return _solve_in_process(task)
    state: dict = {"views": None, "bound": math.nan, "done": None}

    def read() -> None:
        try:
            while True:
                kind, value = pickle.load(proc.stdout)
                if kind == "solution":
                    state["views"] = value
                elif kind == "bound" and not math.isnan(value):
                    state["bound"] = value
                elif kind == "done":
                    state["done"] = value
        except (EOFError, pickle.UnpicklingError, OSError, ValueError):
            pass  # stream ended, or cut mid-message by the kill

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        try:
            proc.stdin.write(pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL))
            proc.stdin.close()
        except BrokenPipeError:
            pass  # the worker died at start-up; its exit code tells below
        for _ in side:  # this process would only wait: bound meanwhile
            if proc.poll() is not None or time.time() >= task.deadline:
                break
        try:
            proc.wait(timeout=max(task.deadline - time.time(), 0.0))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=5.0)
    proc.stdout.close()
    if state["done"] is not None:
        return state["done"]
    if proc.returncode not in (0, -signal.SIGKILL):
        raise RuntimeError(f"the HiGHS worker process failed (exit code {proc.returncode})")
    return _MipResult(views=state["views"], dual_bound=state["bound"], optimal=False)


def _record(values: Iterator, into: list) -> Iterator:
    """Pass `values` through, keeping the latest in into[0]."""
    for v in values:
        into[0] = v
        yield v


def _solve_mip(task: _MipTask, side: Iterator) -> _MipResult:
    """Solve in-process when small, else in a worker process that cannot overrun the deadline.

    `side` (a Lagrangian bound iterator) is stepped while the worker runs, or after an in-process
    solve that did not prove optimality, until the deadline.
    """
    if len(task.indices) >= _SUBPROCESS_MIN_NNZ:
        # leave a core to the Lagrangian bound computed here meanwhile (HiGHS's MIP is mostly serial)
        return _solve_in_subprocess(replace(task, threads=max(1, _threads() - 1)), side)
    res = _solve_in_process(task)
    if not res.optimal:
        for _ in side:
            if time.time() >= task.deadline:
                break
    return res


class _CoverageDual:
    """Lagrangian bounds: for any u in [0, w], no t views cover more than sum(w - u) + top_t(A^T u).

    (Relax y_i <= sum_j A_ij x_j with multipliers u_i.) Minimising over u by projected subgradient
    approaches the LP bound in a few hundred sparse products, while the MIP's root LP may take minutes;
    every iterate is a valid bound, so stopping early is always safe.
    """

    def __init__(self, M: sp.csc_matrix, w: np.ndarray):
        self.w = w
        self._At = M.T.tocsr().astype(np.float64)
        self._A = M.tocsr().astype(np.float64)

    def value(self, u: np.ndarray, t: int) -> tuple[float, np.ndarray]:
        """(Upper bound (m^2) on any t-view coverage, the t columns attaining it)."""
        s = self._At @ u
        top = np.argpartition(-s, t - 1)[:t] if t < len(s) else np.arange(len(s))
        return float((self.w - u).sum() + s[top].sum()), top

    def descend(self, u: np.ndarray, t: int, target: float) -> Iterator[tuple[float, np.ndarray]]:
        """Polyak steps towards `target` (a t-view coverage achieved): yields (best bound so far, its u)."""
        step, stall, best, best_u = 2.0, 0, math.inf, u
        while step >= 1e-3:
            val, top = self.value(u, t)
            if val < best * (1.0 - 1e-9):
                best, best_u, stall = val, u, 0
            else:
                stall += 1
                if stall >= 40:  # no progress: shorten the step
                    step, stall = step * 0.5, 0
            yield best, best_u
            if best <= target:
                return  # the bound meets an achieved coverage: nothing left to prove
            ind = np.zeros(self._At.shape[0])
            ind[top] = 1.0
            g = self._A @ ind - 1.0  # d/du_i: (#chosen columns covering i) - 1
            g[((u <= 0.0) & (g > 0.0)) | ((u >= self.w) & (g < 0.0))] = 0.0  # projected on the box
            nn = float(g @ g)
            if nn == 0.0:
                return
            u = np.clip(u - step * max(val - target, 1e-12 * val) / nn * g, 0.0, self.w)


def _max_coverage_dual(dual: _CoverageDual, covered: np.ndarray, k: int, area: float) -> Iterator[float]:
    """Upper bounds (m^2) on the best k-view coverage, from the incumbent's uncovered rows as start."""
    for val, _ in dual.descend(np.where(covered, 0.0, dual.w), k, area):
        yield val


def _set_cover_dual(dual: _CoverageDual, M: sp.csc_matrix, order: np.ndarray, target: float,
                    lb: int) -> Iterator[int]:
    """Lower bounds on #views: t is refuted once some u bounds every t-view coverage below target.

    `order` is a cover in greedy order; its prefixes give the achieved t-view coverages to aim at.
    """
    curve = coverage_curve(M, dual.w, order)
    u = None
    t = lb
    while 0 < t < len(order):
        if u is None:
            u = np.where(_union_mask(M, order[:t]), 0.0, dual.w)
        refuted = False
        for val, u in dual.descend(u, t, float(curve[t - 1])):
            if val < target * (1.0 - 1e-9):
                refuted = True
                break
            yield t
        if not refuted:
            return
        t += 1
        yield t


def _online_bound(A: sp.csc_matrix, w: np.ndarray, k: int, covered: np.ndarray, area: float,
                  coverable: float) -> float:
    """Upper bound (m^2) on any k-view coverage from one solution: area + its k largest marginal gains."""
    marginal = A.T @ np.where(covered, 0.0, w)
    return min(coverable, area + float(np.sort(marginal)[::-1][:k].sum()))


def _dedupe(views: np.ndarray) -> np.ndarray:
    """views without repeats, first occurrences kept in order."""
    _, first = np.unique(views, return_index=True)
    return views[np.sort(first)]


def ilp_max_coverage(A, weights, k: int, time_limit: float = 30.0,
                     warm_start: np.ndarray | None = None) -> CoverPlan:
    """Budgeted max coverage by HiGHS MIP: max sum w_i y_i s.t. sum x_j <= k, y_i <= sum_j A_ij x_j.

    Runs on the merged rows. MIP start: the better of `warm_start` and the greedy plan, polished by
    1-swap local search. The whole call keeps to `time_limit` seconds. The bound is the tightest of
    HiGHS's dual bound, a Lagrangian bound (computed while HiGHS runs), the greedy bound and the
    submodular bound of the returned solution. Views adding nothing are dropped.
    """
    t0 = time.perf_counter()
    deadline = time.time() + time_limit
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    coverable = float(w[np.unique(A.indices)].sum())
    greedy = greedy_max_coverage(A, w, k=k)  # cheap next to the MIP, and its (1-1/e) bound holds for OPT
    start = greedy.views
    if warm_start is not None:
        given = _dedupe(_views_array(warm_start, A.shape[1]))[:k]  # an over-budget start would be rejected
        if w[_union_mask(A, given)].sum() > greedy.covered_area:
            start = given
    M, wm = merge_identical_rows(A, w)
    res = _MipResult(views=None, dual_bound=math.nan, optimal=True)
    lagrangian = [math.inf]
    if not greedy.optimal:
        start = _swap_search(M, wm, start, time.time() + (deadline - time.time()) * _POLISH_SHARE)
        scale = float(wm.mean())  # objective in "mean merged row" units suits HiGHS's tolerances
        task = _MipTask(kind="max_coverage", indptr=M.indptr, indices=M.indices, shape=M.shape,
                        weights=wm / scale, rhs=float(k), start=start, deadline=deadline)
        covered_m = _union_mask(M, start)
        dual = _max_coverage_dual(_CoverageDual(M, wm), covered_m, k, float(wm[covered_m].sum()))
        res = _solve_mip(task, _record(dual, lagrangian))
        if not math.isnan(res.dual_bound):
            lagrangian[0] = min(lagrangian[0], res.dual_bound * scale)
    chosen = start
    if res.views is not None and len(res.views) <= k:
        if w[_union_mask(A, res.views)].sum() >= w[_union_mask(A, start)].sum():
            chosen = res.views
    views, gains, covered = _greedy(A, w, candidates=chosen)
    area = float(w[covered].sum())
    bound = min(greedy.bound, _online_bound(A, w, k, covered, area, coverable), lagrangian[0])
    return _plan(A, w, views, gains, covered, objective="max_coverage", bound=bound,
                 optimal=res.optimal, solver="highs", t0=t0)


def ilp_set_cover(A, weights, target_area: float, time_limit: float = 30.0,
                  warm_start: np.ndarray | None = None) -> CoverPlan:
    """Partial set cover by HiGHS MIP: min sum x_j s.t. sum w_i y_i >= target_area (m^2), y_i <= sum_j A_ij x_j.

    Runs on the merged rows. MIP start: the smaller of `warm_start` (completed greedily if short) and
    the greedy cover, shrunk by swap local search. The whole call keeps to `time_limit` seconds. The
    lower bound is the best of HiGHS's, a Lagrangian one (computed while HiGHS runs) and the
    largest-views count. Raises InfeasibleTargetError (a ValueError) when the target exceeds the union
    of all views.
    """
    t0 = time.perf_counter()
    deadline = time.time() + time_limit
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    coverable = float(w[np.unique(A.indices)].sum())
    target_eff = _check_target(float(target_area), coverable)
    greedy = greedy_max_coverage(A, w, target_area=target_area)
    start = greedy.views
    if warm_start is not None:
        given = _dedupe(_views_array(warm_start, A.shape[1]))
        if w[_union_mask(A, given)].sum() < target_eff:  # complete a short start so it is a cover
            extra, _, _ = _greedy(A, w, target=target_eff, initial=given)
            given = np.concatenate([given, np.asarray(extra, dtype=np.int64)])
        if len(given) < len(start):
            start = given
    lb = int(greedy.bound)
    res = _MipResult(views=None, dual_bound=math.nan, optimal=True)
    if lb < len(start):
        M, wm = merge_identical_rows(A, w)
        start = _shrink_cover(M, wm, start, target_eff, time.time() + (deadline - time.time()) * _POLISH_SHARE)
        scale = float(wm.mean())
        task = _MipTask(kind="set_cover", indptr=M.indptr, indices=M.indices, shape=M.shape,
                        weights=wm / scale, rhs=target_eff / scale, start=start, deadline=deadline)
        lagrangian = [lb]
        dual = _set_cover_dual(_CoverageDual(M, wm), M, start, target_eff, lb)  # start is in greedy order
        res = _solve_mip(task, _record(dual, lagrangian))
        lb = max(lb, lagrangian[0])
        if not math.isnan(res.dual_bound):
            lb = max(lb, math.ceil(res.dual_bound - 1e-6))
    chosen = start
    if res.views is not None and len(res.views) < len(start):
        found = res.views
        if w[_union_mask(A, found)].sum() < target_eff:
            # HiGHS's feasibility tolerance let the cover fall short by a hair: top it up greedily
            extra, _, _ = _greedy(A, w, target=target_eff, initial=found)
            found = np.concatenate([found, np.asarray(extra, dtype=np.int64)])
        if len(found) < len(start):
            chosen = found
    views, gains, covered = _greedy(A, w, candidates=chosen)
    return _plan(A, w, views, gains, covered, objective="set_cover", bound=lb, optimal=res.optimal,
                 solver="highs", t0=t0)


# ----------------------------------------------------------------------------------------------------
# entry point


def _better(greedy: CoverPlan, ilp: CoverPlan) -> CoverPlan:
    """The better of a greedy and an ILP plan for the same problem, with the tighter of both bounds."""
    if greedy.objective == "max_coverage":
        best = ilp if ilp.covered_area >= greedy.covered_area else greedy
        bound = max(min(greedy.bound, ilp.bound), best.covered_area)
        gap = (bound - best.covered_area) / bound if bound > 0 else 0.0
        optimal = best.optimal or gap <= _TOL
    else:
        best = ilp if len(ilp.views) <= len(greedy.views) else greedy
        bound = float(min(max(greedy.bound, ilp.bound), len(best.views)))
        gap = (len(best.views) - bound) / len(best.views) if len(best.views) else 0.0
        optimal = best.optimal or gap == 0.0
    return replace(best, bound=float(bound), gap=float(max(gap, 0.0)), optimal=bool(optimal))


def plan_views(A, weights, *, k: int | None = None, target_fraction: float | None = None,
               planner: str = "ilp", time_limit: float = 30.0) -> CoverPlan:
    """Select views: k views of largest coverage, or fewest views covering target_fraction of the coverable area.

    planner "greedy" or "ilp" (HiGHS from the greedy start; the better plan of the two is returned with
    the tighter of their bounds). `time_limit` (s) bounds the whole call.
    """
    t0 = time.perf_counter()
    if (k is None) == (target_fraction is None):
        raise ValueError("give exactly one of k (view budget) or target_fraction (of the coverable area)")
    if planner not in ("greedy", "ilp"):
        raise ValueError(f"planner must be 'greedy' or 'ilp', got {planner!r}")
    A = _canonical(A)
    w = _weights(weights, A.shape[0])
    if k is not None:
        greedy = greedy_max_coverage(A, w, k=k)
    else:
        if not 0.0 <= target_fraction <= 1.0:
            raise ValueError(f"target_fraction must lie in [0, 1], got {target_fraction}")
        target = float(target_fraction) * float(w[np.unique(A.indices)].sum())
        greedy = greedy_max_coverage(A, w, target_area=target)
    if planner == "greedy" or greedy.optimal:
        return replace(greedy, seconds=time.perf_counter() - t0)
    remaining = time_limit - (time.perf_counter() - t0)
    try:
        if k is not None:
            ilp = ilp_max_coverage(A, w, k, time_limit=remaining, warm_start=greedy.views)
        else:
            ilp = ilp_set_cover(A, w, target, time_limit=remaining, warm_start=greedy.views)
    except RuntimeError:  # HiGHS failed outright: the greedy plan and its bound still stand
        return replace(greedy, seconds=time.perf_counter() - t0)
    return replace(_better(greedy, ilp), seconds=time.perf_counter() - t0)
