"""Stacked's features extractor: the state and the flattened window, read from a windowed observation."""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from metazoo.sequences import WindowLayout


class StackedExtractor(BaseFeaturesExtractor):
    """``[s | window rows flattened | mask]`` -> the same, optionally without the mask.

    There is no encoder: the history is the input of the policy and value MLPs, which learn from the
    RL loss alone (Lee et al., 2020, "Stacked PPO").
    """

    def __init__(self, observation_space: gym.spaces.Box, *, layout: WindowLayout, include_mask: bool = True) -> None:
        size = layout.obs_dim + layout.length * layout.row_dim + (layout.length if include_mask else 0)
        super().__init__(observation_space, features_dim=size)
        self.layout = layout
        self.include_mask = include_mask

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        # The observation is already [s | window rows | mask]: the features are it, or it without the mask.
        return observations if self.include_mask else observations[:, : -self.layout.length]
