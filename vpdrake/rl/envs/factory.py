"""Environments for a real cell and workpiece: the cached visibility matrix of a candidate set.

A factory holds only arrays, so it pickles: subprocess vector environments build their own copies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from vpdrake.coverage.metrics import normalisation_mask
from vpdrake.rl.envs.discrete import DiscreteViewEnv


@dataclass
class DiscreteEnvFactory:
    """The arguments of a DiscreteViewEnv; calling it builds one (a Drake diagram per call)."""

    matrix: sp.csc_matrix
    sample_area: float
    count_mask: np.ndarray
    region: np.ndarray
    num_regions: int
    poses: np.ndarray
    bounds_W: np.ndarray
    reachable: np.ndarray
    budget: int
    coverage_target: float | None = None

    def __call__(self) -> DiscreteViewEnv:
        return DiscreteViewEnv(self.matrix, self.sample_area, self.count_mask, self.region, self.num_regions,
                               self.poses, self.bounds_W, reachable=self.reachable, budget=self.budget,
                               coverage_target=self.coverage_target)


def discrete_env_factory(prep, budget: int, normalisation: str = "inspectable",
                         coverage_target: float | None = None) -> DiscreteEnvFactory:
    """A factory of DiscreteViewEnvs over every candidate of `prep` (planning.pipeline); unreachable ones masked.

    normalisation "inspectable" (ours) or "total_area" (the seed's reward: the whole mesh area).
    """
    s = prep.engine.samples
    m = len(prep.candidates)
    pool = prep.pool_matrix.tocsc()
    # Place the reachable columns at their candidate indices; unreachable candidates see nothing.
    cols = np.zeros(m + 1, dtype=np.int64)
    counts = np.zeros(m, dtype=np.int64)
    counts[prep.pool_index] = np.diff(pool.indptr)
    cols[1:] = np.cumsum(counts)
    full = sp.csc_matrix((pool.data, pool.indices, cols), shape=(len(s), m))
    mask = normalisation_mask(s, normalisation)
    reachable = np.zeros(m, dtype=bool)
    reachable[prep.pool_index] = True
    return DiscreteEnvFactory(full, float(s.areas[0]), mask, s.region, s.num_regions, prep.candidates.poses,
                              prep.engine.workpiece.mesh_in_world().bounds, reachable, int(budget), coverage_target)


def discrete_env_from_prepared(prep, budget: int, normalisation: str = "inspectable") -> DiscreteViewEnv:
    """A DiscreteViewEnv over every candidate of `prep`; unreachable ones masked."""
    return discrete_env_factory(prep, budget, normalisation)()
