"""MaskablePPO's multi-input policy with the per-action head (vpdrake.rl.generalist.features.PerActionHead)."""

from __future__ import annotations

import torch
from sb3_contrib.common.maskable.policies import MaskableMultiInputActorCriticPolicy

from vpdrake.rl.generalist.actions import STANDOFF_FRACTIONS, hemisphere_directions
from vpdrake.rl.generalist.features import PerActionHead


class PerActionPolicy(MaskableMultiInputActorCriticPolicy):
    """The actor scores every action with one shared MLP; the critic is SB3's MLP over the same features.

    Needs VoxelCNNWithVector as the features extractor and an empty policy net (net_arch {"pi": []}), so
    the head reads the features and the raw vector directly.
    """

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        n_actions = int(self.action_space.n)
        dirs = torch.as_tensor(hemisphere_directions(n_actions // len(STANDOFF_FRACTIONS)), dtype=torch.float32)
        self.action_net = PerActionHead(self.features_extractor.context_dim, dirs, len(STANDOFF_FRACTIONS))
        # The optimizer super() made holds the replaced head's parameters: make it again.
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
