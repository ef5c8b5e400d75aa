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
