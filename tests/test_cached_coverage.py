"""Bitset coverage updates equal the boolean-mask computation."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from vpdrake.rl.envs.packed_coverage import PackedCoverage


def test_packed_updates_equal_mask_arithmetic():
    rng = np.random.default_rng(5)
    n, m = 1003, 40  # n not a multiple of 64: the padding bits must never count
    dense = rng.uniform(size=(n, m)) < 0.08
    mask = rng.uniform(size=n) < 0.9
    A = sp.csc_matrix(dense)
    area = 1.6e-5
    packed = PackedCoverage(A, area, mask)
    covered = np.zeros(n, dtype=bool)
    for j in rng.permutation(m):
        expected = area * np.count_nonzero(dense[:, j] & mask & ~covered)
        assert np.isclose(packed.gain(j), expected)
        assert np.isclose(packed.add(j), expected)
        covered |= dense[:, j] & mask
        assert np.array_equal(packed.covered_mask(), covered)
    packed.reset()
    assert not packed.covered_mask().any()
