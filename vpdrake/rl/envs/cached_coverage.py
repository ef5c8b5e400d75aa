"""Coverage from a cached visibility matrix as a Drake system: one discrete action = one view."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from vpdrake.rl.envs.packed_coverage import pack_columns


class CachedCoverageSystem(LeafSystem):
    """Covered samples (a bitset in the Context's discrete state) updated from the chosen view's cached column.

    Input `action` (1: view index). Outputs `observations` (view features of the last view, last gain,
    cumulative coverage, coverage per region, fraction of the budget used), `reward` (1: the step's
    gain, newly covered area / normalising area) and `coverage` (1). One measurement every `period`
    seconds of simulated time (periodic update at t = 0, period, ...), as with the rendered
    CoverageSystem.

    Everything lives in discrete state and the outputs are state output ports, so a step runs one Python
    callback (the update) and Drake copies state as plain vectors: the bitset is held as 32-bit words, each
    exact in a double (an abstract-valued numpy state would be deep-copied at every update).
    """

    def __init__(self, matrix: sp.csc_matrix, sample_area: float, count_mask: np.ndarray, region: np.ndarray,
                 num_regions: int, view_features: np.ndarray, budget: int, period: float = 1.0) -> None:
        super().__init__()
        cols = pack_columns(matrix, count_mask).view(np.uint32)   # (views, words)
        words = cols.shape[1]
        self._area = float(sample_area)
        self._norm = float(sample_area * np.count_nonzero(count_mask)) or 1.0
        regions = np.zeros((num_regions, matrix.shape[0]), dtype=bool)
        valid = (region >= 0) & np.asarray(count_mask, bool)
        regions[region[valid], np.flatnonzero(valid)] = True
        region_bits = pack_columns(sp.csc_matrix(regions.T)).view(np.uint32)
        self._region_count = np.maximum(regions.sum(axis=1), 1)
        self._features = np.asarray(view_features, dtype=float)
        self._n_features = self._features.shape[1]
        self._budget = int(budget)
        self.num_views = matrix.shape[1]
        self.obs_size = self._n_features + 3 + num_regions
        # Each view touches few words of the bitset: keep its non-zero words, their indices and the regions' bits
        # there, so a step works on those alone.
        # Row 0 of each view's mask counts every new bit (the columns are already restricted to count_mask).
        counting = np.vstack([np.full(words, 0xFFFFFFFF, dtype=np.uint32), region_bits])
        self._nz = [np.flatnonzero(c) for c in cols]
        self._col_nz = [c[nz] for c, nz in zip(cols, self._nz)]
        self._counting_nz = [counting[:, nz] for nz in self._nz]
        self._per_sample = np.concatenate([[self._area / self._norm], 1.0 / self._region_count])
        # Two groups: the covered words, and the observation itself (its coverage, region shares and budget
        # used are the episode's running totals); the reward has a group of its own. All outputs are state
        # output ports, read by C++.
        self._bits = self.DeclareDiscreteState(np.zeros(words))
        self._obs = self.DeclareDiscreteState(np.zeros(self.obs_size))
        self._gain = self.DeclareDiscreteState(1)
        self._action = self.DeclareVectorInputPort("action", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)
        self.DeclareStateOutputPort("observations", self._obs)
        self.DeclareStateOutputPort("reward", self._gain)
        total = self._n_features + 1
        self.DeclareVectorOutputPort("coverage", 1, lambda c, o: o.SetAtIndex(
            0, c.get_discrete_state(self._obs).GetAtIndex(total)), {self.xd_ticket()})

    def reset(self, context: Context) -> None:
        """Nothing covered, no step taken."""
        state = context.get_mutable_discrete_state()
        for group in (self._bits, self._obs, self._gain):
            state.get_mutable_vector(group).SetZero()

    def _Update(self, context: Context, state: DiscreteValues) -> None:
        # Drake hands the update the current discrete state to change in place.
        a = int(self._action.Eval(context)[0])
        if not 0 <= a < self.num_views:
            raise ValueError(f"action {a} outside [0, {self.num_views})")
        bits, obs = state.get_mutable_value(self._bits), state.get_mutable_value(self._obs)
        nz, col, nf = self._nz[a], self._col_nz[a], self._n_features
        covered = bits[nz].astype(np.uint32)
        new = col & ~covered
        bits[nz] = covered | col
        # [new samples, new samples per region] -> [gain, coverage gained per region]
        gains = np.add.reduce(np.bitwise_count(self._counting_nz[a] & new), axis=1) * self._per_sample
        obs[:nf] = self._features[a]
        obs[nf] = gains[0]
        obs[nf + 1:-1] += gains      # coverage, then each region's covered share
        obs[-1] = (round(obs[-1] * self._budget) + 1) / self._budget
        state.get_mutable_value(self._gain)[0] = gains[0]
