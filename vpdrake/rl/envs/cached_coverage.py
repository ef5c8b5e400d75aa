"""Coverage from a cached visibility matrix as a Drake system: one discrete action = one view."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State

from vpdrake.rl.envs.packed_coverage import pack_columns


class CachedCoverageSystem(LeafSystem):
    """Covered samples (a bitset in the Context) updated from the chosen view's cached column.

    Input `action` (1: view index). Outputs `observations` (view features of the last view, last gain,
    cumulative coverage, coverage per region, fraction of the budget used), `reward` (1: the step's
    gain, newly covered area / normalising area) and `coverage` (1). One measurement every `period`
    seconds of simulated time (periodic update at t = 0, period, ...), as with the rendered
    CoverageSystem.
    """

    def __init__(self, matrix: sp.csc_matrix, sample_area: float, count_mask: np.ndarray, region: np.ndarray,
                 num_regions: int, view_features: np.ndarray, budget: int, period: float = 1.0) -> None:
        super().__init__()
        self._cols = pack_columns(matrix, count_mask)
        words = self._cols.shape[1]
        self._area = float(sample_area)
        self._norm = float(sample_area * np.count_nonzero(count_mask)) or 1.0
        regions = np.zeros((num_regions, matrix.shape[0]), dtype=bool)
        valid = (region >= 0) & np.asarray(count_mask, bool)
        regions[region[valid], np.flatnonzero(valid)] = True
        self._region_bits = pack_columns(sp.csc_matrix(regions.T))
        self._region_count = np.maximum(regions.sum(axis=1), 1)
        self._features = np.asarray(view_features, dtype=float)
        self._budget = int(budget)
        self.num_views = matrix.shape[1]
        self.obs_size = self._features.shape[1] + 3 + num_regions
        self._covered = self.DeclareAbstractState(AbstractValue.Make(np.zeros(words, dtype=np.uint64)))
        # [steps taken, last view (-1 none), last gain, coverage]
        self._xd = self.DeclareDiscreteState(np.array([0.0, -1.0, 0.0, 0.0]))
        self.DeclareVectorInputPort("action", 1)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._Update)
        self.DeclareVectorOutputPort("observations", self.obs_size, self._CalcObs,
                                     {self.xd_ticket(), self.xa_ticket()})
        self.DeclareVectorOutputPort("reward", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._xd).GetAtIndex(2)),
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("coverage", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._xd).GetAtIndex(3)),
                                     {self.xd_ticket()})

    def steps(self, context: Context) -> int:
        return int(context.get_discrete_state(self._xd).GetAtIndex(0))

    def reset(self, context: Context) -> None:
        """Nothing covered, no step taken."""
        context.get_mutable_abstract_state(self._covered).set_value(np.zeros(self._cols.shape[1], dtype=np.uint64))
        context.get_mutable_discrete_state(self._xd).SetFromVector([0.0, -1.0, 0.0, 0.0])

    def _Update(self, context: Context, state: State) -> None:
        a = int(round(self.get_input_port(0).Eval(context)[0]))
        covered = context.get_abstract_state(self._covered).get_value()
        xd = context.get_discrete_state(self._xd).get_value()
        if not 0 <= a < self.num_views:
            raise ValueError(f"action {a} outside [0, {self.num_views})")
        col = self._cols[a]
        new = int(np.bitwise_count(col & ~covered).sum())
        total = xd[3] + self._area * new / self._norm
        state.get_mutable_abstract_state(self._covered).set_value(covered | col)
        state.get_mutable_discrete_state(self._xd).SetFromVector([xd[0] + 1, a, self._area * new / self._norm, total])

    def _CalcObs(self, context: Context, output: BasicVector) -> None:
        xd = context.get_discrete_state(self._xd).get_value()
        covered = context.get_abstract_state(self._covered).get_value()
        last = int(xd[1])
        feat = self._features[last] if last >= 0 else np.zeros(self._features.shape[1])
        regions = np.bitwise_count(self._region_bits & covered[None, :]).sum(axis=1) / self._region_count
        output.SetFromVector(np.concatenate([feat, [xd[2], xd[3]], regions, [xd[0] / self._budget]]))
