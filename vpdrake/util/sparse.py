"""Small helpers over scipy's compressed sparse matrices, shared by coverage, planning and the RL wing."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def column_rows(M: sp.csc_matrix, j: int) -> np.ndarray:
    """Row indices of column j of a CSC matrix (a view into M.indices, sorted when M's indices are)."""
    return M.indices[M.indptr[j]:M.indptr[j + 1]]
