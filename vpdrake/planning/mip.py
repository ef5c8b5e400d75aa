"""The HiGHS MIPs for view selection (max coverage, partial set cover) and the worker process that runs large ones.

HiGHS checks its time limit only between phases, and root cut separation on a large coverage MIP can
run many seconds past it. Large MIPs therefore run in a worker process that streams its incumbents
and dual bounds back and is killed at the deadline; small ones (where the ~0.3 s worker start would
dominate and HiGHS keeps time well) run in-process.
"""

from __future__ import annotations

import math
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import highspy
import numpy as np
import scipy.sparse as sp

from vpdrake.planning.cover_plan import union_mask
from vpdrake.util.machine import available_cores

MIP_REL_GAP = 1e-4  # HiGHS stops (and calls the plan optimal) once the proven relative gap is below this
SUBPROCESS_MIN_NNZ = 20_000  # merged-matrix nonzeros from which the MIP runs in a worker process
# Beyond this many merged-matrix nonzeros HiGHS cannot finish its root LP within a plan's time limit (the
# default part's 5.8 M took 290 s with dual simplex on the shared 2-core machine, docs/planning-at-scale.md):
# the core it would take goes to the Lagrangian bound instead.
MIP_MAX_NNZ = 1_500_000
HIGHS_MARGIN_S = 0.3  # HiGHS's own limit ends this much before the deadline, to hand its result over
_SEED = 0
_WORKER_CMD = "from vpdrake.planning.mip import _worker_main; _worker_main()"

_banner_lock = threading.Lock()
_banner_done = False


@dataclass(frozen=True)
class MipTask:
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
    max_views: int | None = None  # set_cover only: at most this many views (infeasible: no such cover)

    def matrix(self) -> sp.csc_matrix:
        """The merged (m, n) visibility matrix."""
        return sp.csc_matrix((np.ones(len(self.indices), dtype=bool), self.indices, self.indptr),
                             shape=self.shape)


@dataclass(frozen=True)
class MipResult:
    """What a HiGHS solve gave: selected views (None without a feasible solution) and the dual bound."""

    views: np.ndarray | None
    dual_bound: float  # in the (scaled) objective units; nan when HiGHS reported none
    optimal: bool
    infeasible: bool = False  # proven: no selection meets the constraints (e.g. the target within max_views)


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
    h.setOptionValue("threads", threads or available_cores())
    return h


def _mip_lp(task: MipTask) -> highspy.HighsLp:
    """The MIP as a HighsLp: columns x (n binaries) then y (m in [0, 1]); constraint matrix built in one go."""
    M = task.matrix().astype(np.float64)
    m, n = task.shape
    coverage = [-M, sp.identity(m, format="csc")]  # rows 0..m-1: y_i - sum_j A_ij x_j <= 0
    if task.kind == "max_coverage":  # max sum w_i y_i, row m: sum_j x_j <= k
        C = sp.bmat([coverage, [sp.csc_matrix(np.ones((1, n))), None]], format="csc")
        cost = np.concatenate([np.zeros(n), task.weights])
        row_lower, row_upper = np.full(m + 1, -np.inf), np.concatenate([np.zeros(m), [task.rhs]])
    else:  # min sum x_j, row m: sum_i w_i y_i >= target (and row m + 1: sum_j x_j <= max_views)
        blocks = [coverage, [None, sp.csc_matrix(task.weights[None, :])]]
        row_lower = np.concatenate([np.full(m, -np.inf), [task.rhs]])
        row_upper = np.concatenate([np.zeros(m), [np.inf]])
        if task.max_views is not None:
            blocks.append([sp.csc_matrix(np.ones((1, n))), None])
            row_lower, row_upper = np.append(row_lower, -np.inf), np.append(row_upper, task.max_views)
        C = sp.bmat(blocks, format="csc")
        cost = np.concatenate([np.ones(n), np.zeros(m)])
    C.sort_indices()
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n + m, C.shape[0]
    lp.col_cost_ = cost
    lp.col_lower_ = np.zeros(n + m)
    lp.col_upper_ = np.ones(n + m)
    lp.row_lower_ = row_lower
    lp.row_upper_ = row_upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = n + m, C.shape[0]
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
    return np.concatenate([x, union_mask(M, views).astype(np.float64)])


def _finite_or_nan(v: float) -> float:
    """v, or nan when HiGHS reports +-inf (no bound yet)."""
    v = float(v)
    return v if math.isfinite(v) else math.nan


def solve_in_process(task: MipTask, report: Callable[[tuple], None] | None = None) -> MipResult:
    """Solve the task's MIP here; `report(msg)` (if given) receives incumbents and dual bounds as found."""
    n = task.shape[1]
    h = _new_highs(task.threads)
    h.setOptionValue("time_limit", max(task.deadline - HIGHS_MARGIN_S - time.time(), 1e-3))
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
    status = h.getModelStatus()
    return MipResult(views=views, dual_bound=_finite_or_nan(info.mip_dual_bound),
                     optimal=status == highspy.HighsModelStatus.kOptimal,
                     infeasible=status == highspy.HighsModelStatus.kInfeasible)


def _worker_main() -> None:
    """MIP worker process: a pickled MipTask on stdin; pickled progress messages and the result on stdout."""
    out = os.fdopen(os.dup(1), "wb")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # whatever HiGHS prints must not corrupt the message stream
    os.close(devnull)
    task = pickle.load(sys.stdin.buffer)

    def report(msg: tuple) -> None:
        pickle.dump(msg, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()

    report(("done", solve_in_process(task, report)))
    out.close()


def solve_in_subprocess(task: MipTask, side: Iterator, done: Callable[[], bool] = lambda: False) -> MipResult:
    """Solve the task's MIP in a worker process killed at task.deadline, stepping `side` while it runs.

    The worker is killed early too once `done()` (checked after each side step) says nothing is left to prove.
    """
    from vpdrake.util.folders import child_env

    try:
        proc = subprocess.Popen([sys.executable, "-c", _WORKER_CMD], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=child_env())
    except OSError:  # no interpreter to start (embedded Python): solve here, time limit as HiGHS keeps it
        return solve_in_process(task)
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
    payload = pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL)

    def write() -> None:
        try:
            proc.stdin.write(payload)
            proc.stdin.close()
        except (BrokenPipeError, OSError, ValueError):
            pass  # the worker died at start-up (its exit code tells below) or was killed at the deadline

    # The pipe takes the task only as fast as the worker reads it, after its imports (a second or more on a
    # loaded machine): written from a thread, so that the deadline below holds even then.
    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    try:
        finished = False
        for _ in side:  # this process would only wait: bound meanwhile
            finished = done()
            if finished or proc.poll() is not None or time.time() >= task.deadline:
                break
        try:
            proc.wait(timeout=0.0 if finished else max(task.deadline - time.time(), 0.0))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=5.0)
    writer.join(timeout=5.0)
    proc.stdout.close()
    if state["done"] is not None:
        return state["done"]
    if proc.returncode not in (0, -signal.SIGKILL):
        raise RuntimeError(f"the HiGHS worker process failed (exit code {proc.returncode})")
    return MipResult(views=state["views"], dual_bound=state["bound"], optimal=False)


def solve_mip(task: MipTask, side: Iterator, done: Callable[[], bool] = lambda: False) -> MipResult:
    """Solve in-process when small, in a worker process that cannot overrun the deadline when large, and not
    at all beyond MIP_MAX_NNZ, where only `side` runs.

    `side` (a Lagrangian bound iterator) is stepped while the worker runs, or after an in-process
    solve that did not prove optimality, until the deadline or until `done()`.
    """
    if len(task.indices) > MIP_MAX_NNZ:
        _step_until(side, task.deadline, done)
        return MipResult(views=None, dual_bound=math.nan, optimal=False)
    if len(task.indices) >= SUBPROCESS_MIN_NNZ:
        # leave a core to the Lagrangian bound computed here meanwhile (HiGHS's MIP is mostly serial)
        return solve_in_subprocess(replace(task, threads=max(1, available_cores() - 1)), side, done)
    res = solve_in_process(task)
    if not res.optimal:
        _step_until(side, task.deadline, done)
    return res


def _step_until(side: Iterator, deadline: float, done: Callable[[], bool]) -> None:
    """Step `side` until it ends, the deadline passes or `done()`."""
    for _ in side:
        if done() or time.time() >= deadline:
            break
