"""What every view-selection module shares: the matrix and weight inputs, areas, and CoverPlan with its one gap rule.

`A` is a (n_samples, n_views) sparse bool matrix (A[i, j]: view j measures sample i) and `weights` the
area (m^2) each sample stands for. Budgeted max coverage picks k views maximising the covered area;
partial set cover picks the fewest views reaching a target area.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from vpdrake.util.sparse import column_rows

# Relative to the coverable area: float slack for "target reached" / "covers everything" / "gap closed".
# Sums of ~1e5 sample areas carry ~1e-12 relative rounding; 1e-9 is far above that, far below a sample.
AREA_RTOL = 1e-9

OBJECTIVES = ("max_coverage", "set_cover")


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
    # How the bound was proven: "greedy" (the (1-1/e) / online submodular bound), "counting" (view areas),
    # "lagrangian" (the LP dual by subgradient), "mip" (HiGHS's dual bound), "exhaustive" (covers all).
    bound_method: str = "greedy"
    # Set cover: the multipliers that raised the Lagrangian's bound last (a core MIP may have raised it since),
    # one per row of the matrix; a later plan on more or fewer columns of the same rows may start from them
    # (plan_views' multipliers). None where no Lagrangian step raised the bound.
    multipliers: np.ndarray | None = None


class InfeasibleTargetError(ValueError):
    """The target area exceeds what the union of all views covers."""


def canonical_matrix(A) -> sp.csc_matrix:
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


def sample_weights(weights, n_samples: int) -> np.ndarray:
    """(n_samples,) float64 non-negative finite sample areas (m^2)."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n_samples,):
        raise ValueError(f"weights must have shape ({n_samples},) to match the matrix rows, got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative (sample areas in m^2)")
    return w


def views_array(views, n_views: int) -> np.ndarray:
    """Validated (n,) int64 view indices."""
    v = np.asarray(views, dtype=np.int64).reshape(-1)
    if v.size and (v.min() < 0 or v.max() >= n_views):
        raise ValueError(f"view indices must lie in [0, {n_views}), got range [{v.min()}, {v.max()}]")
    return v


def union_mask(A: sp.csc_matrix, views: np.ndarray) -> np.ndarray:
    """(n_samples,) bool: rows measured by any of `views` (A canonical)."""
    mask = np.zeros(A.shape[0], dtype=bool)
    if len(views):
        mask[A[:, np.asarray(views, dtype=np.int64)].indices] = True
    return mask


def column_sums(A: sp.csc_matrix, v: np.ndarray) -> np.ndarray:
    """(n_views,) A^T v for a canonical bool A: the sum of v over each view's rows, without the float copy of
    A's entries that scipy's product makes (0.16 s, not 0.54 s, on 31 M entries; equal to ~1e-13)."""
    out = np.zeros(A.shape[1])
    filled = np.flatnonzero(np.diff(A.indptr))
    if len(filled):  # reduceat over the non-empty columns' starts: each segment ends where the next begins
        out[filled] = np.add.reduceat(v[A.indices].astype(np.float64, copy=False), A.indptr[filled])
    return out


def coverable(A: sp.csc_matrix, w: np.ndarray) -> float:
    """Area (m^2) of the rows some view measures, for a canonical A and validated w."""
    seen = np.zeros(A.shape[0], dtype=bool)
    seen[A.indices] = True  # a mask, not np.unique: that sorts all entries (0.3 s on the largest parts)
    return float(w[seen].sum())


def coverable_area(A, weights) -> float:
    """Area (m^2) of the samples that at least one view measures: the most any plan can cover."""
    A = canonical_matrix(A)
    return coverable(A, sample_weights(weights, A.shape[0]))


def covered_area(A, weights, views) -> float:
    """Area (m^2) covered by the union of `views`."""
    A = canonical_matrix(A)
    w = sample_weights(weights, A.shape[0])
    return float(w[union_mask(A, views_array(views, A.shape[1]))].sum())


def coverage_curve(A, weights, views: np.ndarray) -> np.ndarray:
    """(len(views),) cumulative covered area (m^2) after each view, in the given order."""
    A = canonical_matrix(A)
    w = sample_weights(weights, A.shape[0])
    covered = np.zeros(A.shape[0], dtype=bool)
    out = np.empty(len(views), dtype=np.float64)
    area = 0.0
    for n, j in enumerate(views_array(views, A.shape[1])):
        rows = column_rows(A, int(j))
        new = rows[~covered[rows]]
        covered[new] = True
        area += float(w[new].sum())
        out[n] = area
    return out


def merge_identical_rows(A, weights) -> tuple[sp.csc_matrix, np.ndarray]:
    """Merge samples with identical visibility rows (weights summed); drop rows with zero weight or no view.

    Returns the (n_merged, n_views) bool CSC matrix and its (n_merged,) weights, rows in first-seen order.
    """
    R, merged_w, _ = merged_row_groups(A, weights)
    return R.tocsc(), merged_w


def merged_row_groups(A, weights) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """`merge_identical_rows` with the merged matrix in CSR, for a caller that needs it both ways (one
    conversion fewer: 0.5 s on the largest parts), and, per row of A, the merged row it went into (-1: dropped)."""
    A = canonical_matrix(A)
    w = sample_weights(weights, A.shape[0])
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
    group = np.full(A.shape[0], -1, dtype=np.int64)
    group[keep] = group_of
    return R[np.asarray(reps, dtype=np.int64)], merged_w, group


def check_target(target_area: float, coverable_m2: float) -> float:
    """The target relaxed by float slack; raises InfeasibleTargetError if no set of views reaches it."""
    if not math.isfinite(target_area):
        raise ValueError(f"target_area must be finite, got {target_area}")
    if target_area > coverable_m2 * (1.0 + AREA_RTOL):
        raise InfeasibleTargetError(
            f"target area {target_area:.6g} m^2 exceeds the {coverable_m2:.6g} m^2 that the union of all "
            f"views covers; lower the target (e.g. use a target fraction of the coverable area)")
    return target_area - AREA_RTOL * coverable_m2


def finish_plan(w: np.ndarray, views: list[int], gains: list[float], covered: np.ndarray, *, objective: str,
                bound: float, optimal: bool, solver: str, t0: float, method: str) -> CoverPlan:
    """Assemble a CoverPlan; the gap (and optimality once it closes) follows from the bound, here only.

    `method` names how the bound was proven (CoverPlan.bound_method).
    """
    area = float(w[covered].sum())
    n = len(views)
    if objective == "max_coverage":
        bound = max(bound, area)
        gap = (bound - area) / bound if bound > 0 else 0.0
        optimal = optimal or gap <= AREA_RTOL
    else:
        bound = float(min(bound, n))
        gap = (n - bound) / n if n else 0.0
        optimal = optimal or gap == 0.0
    return CoverPlan(views=np.asarray(views, dtype=np.int64), covered_area=area,
                     gains=np.asarray(gains, dtype=np.float64), objective=objective, optimal=bool(optimal),
                     gap=float(max(gap, 0.0)), bound=float(bound), solver=solver,
                     seconds=time.perf_counter() - t0, bound_method=method)
