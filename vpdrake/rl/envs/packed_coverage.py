"""Coverage updates from a cached visibility matrix as bit operations (the RL and planner hot path)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def pack_columns(matrix: sp.csc_matrix, mask: np.ndarray | None = None) -> np.ndarray:
    """Visibility columns (n, m) as bitsets (m, words) of uint64, optionally restricted to `mask` (n,)."""
    dense = matrix.T.toarray().astype(bool)
    if mask is not None:
        dense &= np.asarray(mask, dtype=bool)[None, :]
    bits = np.packbits(dense, axis=1, bitorder="little")
    bits = np.pad(bits, ((0, 0), (0, (-bits.shape[1]) % 8)))
    return np.ascontiguousarray(bits).view(np.uint64)


class PackedCoverage:
    """Covered samples as a bitset; each view's visibility column pre-packed to the same layout.

    Samples from `sample_surface` all stand for the same area, so a view's gain is that area times
    the number of newly set bits; `weights` (n,) restricts what counts (e.g. inspectable samples).
    """

    def __init__(self, matrix: sp.csc_matrix, sample_area: float, weights_mask: np.ndarray | None = None) -> None:
        n = matrix.shape[0]
        self._cols = pack_columns(matrix, weights_mask)   # (views, words)
        self._covered = np.zeros(self._cols.shape[1], dtype=np.uint64)
        self.sample_area = float(sample_area)
        self.num_samples = n

    def reset(self) -> None:
        """Nothing covered."""
        self._covered[:] = 0

    def gain(self, view: int) -> float:
        """Area (m^2) view would add, without changing the state."""
        return self.sample_area * int(np.bitwise_count(self._cols[view] & ~self._covered).sum())

    def add(self, view: int) -> float:
        """Mark view's samples covered; returns the area (m^2) it added."""
        col = self._cols[view]
        new = int(np.bitwise_count(col & ~self._covered).sum())
        self._covered |= col
        return self.sample_area * new

    def covered_mask(self) -> np.ndarray:
        """The covered samples as a bool mask (n,)."""
        bits = np.unpackbits(self._covered.view(np.uint8), bitorder="little")
        return bits[: self.num_samples].astype(bool)
