"""The generalist's features extractor: a small 3D CNN over the voxel grid, concatenated with an MLP of the vector."""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class VoxelCNN(BaseFeaturesExtractor):
    """voxels (C, 16, 16, 16) -> a 4^3-patch conv, then 2^3-patch convs -> 2^3 x `channels[-1]`; vector -> one layer.

    Non-overlapping patches (kernel = stride): on a CPU they cost a third of 3x3x3 stride-2 layers
    for the same output size, and the grid is coarse enough that overlap adds little.
    """

    def __init__(self, observation_space: gym.spaces.Dict, channels: tuple[int, ...] = (32, 64),
                 vector_features: int = 128, features_dim: int = 256) -> None:
        super().__init__(observation_space, features_dim)
        c_in = observation_space["voxels"].shape[0]
        layers: list[nn.Module] = []
        for k, c in enumerate(channels):
            patch = 4 if k == 0 else 2
            layers += [nn.Conv3d(c_in, c, kernel_size=patch, stride=patch), nn.ReLU()]
            c_in = c
        self.cnn = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            n_cnn = self.cnn(torch.zeros((1, *observation_space["voxels"].shape))).shape[1]
        n_vec = observation_space["vector"].shape[0]
        self.vector = nn.Sequential(nn.Linear(n_vec, vector_features), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(n_cnn + vector_features, features_dim), nn.ReLU())

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.head(torch.cat([self.cnn(observations["voxels"]), self.vector(observations["vector"])], dim=1))


class VoxelCNNWithVector(VoxelCNN):
    """VoxelCNN's features followed by the raw vector, for a head that scores each action from its own entries."""

    def __init__(self, observation_space: gym.spaces.Dict, channels: tuple[int, ...] = (32, 64),
                 vector_features: int = 128, features_dim: int = 128) -> None:
        super().__init__(observation_space, channels, vector_features, features_dim)
        self.context_dim = features_dim
        self._features_dim = features_dim + observation_space["vector"].shape[0]

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([super().forward(observations), observations["vector"]], dim=1)


class PerActionHead(nn.Module):
    """Logits from one small MLP shared by all actions: each sees its direction (3), its stand-off, whether it is
    available, the unmeasured area it would see unoccluded, the unmeasured area facing its direction, and a
    context from the whole observation (the vector's layout: vpdrake.rl.generalist.observation).

    Sharing the scorer across actions means what one direction learns (view where unmeasured surface faces)
    holds for every direction, instead of 256 output rows learning it apart.
    """

    def __init__(self, context_dim: int, directions: torch.Tensor, n_standoffs: int, hidden: int = 64,
                 context: int = 32) -> None:
        super().__init__()
        n_dir = directions.shape[0]
        self.context_dim, self.n_dir, self.n_actions = context_dim, n_dir, n_dir * n_standoffs
        standoff = torch.arange(self.n_actions) // n_dir
        self.register_buffer("constant", torch.cat(
            [directions.repeat(n_standoffs, 1), (standoff.float() / max(1, n_standoffs - 1))[:, None]], dim=1))
        self.register_buffer("direction_index", torch.arange(self.n_actions) % n_dir)
        self.context = nn.Sequential(nn.Linear(context_dim, context), nn.ReLU())
        self.score = nn.Sequential(nn.Linear(context + 7, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        g, vec = latent[:, :self.context_dim], latent[:, self.context_dim:]
        a, d = self.n_actions, self.n_dir
        available, unoccluded = vec[:, :a], vec[:, a:2 * a]
        facing = vec[:, 2 * a:2 * a + d][:, self.direction_index]
        b = latent.shape[0]
        # Areas are fractions of the part's: scaled so a typical view's share is of order one.
        x = torch.cat([self.constant.expand(b, -1, -1), available[..., None], 10.0 * unoccluded[..., None],
                       10.0 * facing[..., None],
                       self.context(g)[:, None, :].expand(-1, self.n_actions, -1)], dim=2)
        return self.score(x).squeeze(-1)
