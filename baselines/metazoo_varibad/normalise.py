"""The belief [mean, logvar] standardised by running statistics before the policy reads it, as the original
policies do with ``norm_latent_for_policy=True`` (lmzintgraf/varibad and its fork jacooba/hyper,
``models/policy.py``: ``latent_rms``, updated by ``Policy.update_rms`` from each rollout before the update).
VI-HN always standardises; VariBAD does with ``method.policy_input=standardised``.

``BeliefNormalizer`` is the policy's features extractor; ``BeliefStatsCallback`` feeds it the beliefs of the
observations the agent collects and updates every normaliser of the policy at the end of each rollout
(PPO: before each update, as the original; SAC: after each ``train_freq`` chunk of steps).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class BeliefNormalizer(BaseFeaturesExtractor):
    """``[s | belief]`` -> ``[s | (belief - mean) / sqrt(var + 1e-8)]``; the statistics are buffers (saved with
    the policy) that only ``update`` changes, so every forward pass of a batch uses the same ones.

    ``task_aware=False`` (VI-HN's ``task_aware`` probe) gives ``[s | 0]``: VI-HN's hypernetwork then generates one
    network for every belief.
    """

    def __init__(self, observation_space: gym.spaces.Box, *, state_dim: int, task_aware: bool = True) -> None:
        super().__init__(observation_space, features_dim=int(np.prod(observation_space.shape)))
        self.state_dim = state_dim
        self.task_aware = task_aware
        start = RunningMeanStd(shape=(self.features_dim - state_dim,))
        self.register_buffer("belief_mean", torch.as_tensor(start.mean, dtype=torch.float32))
        self.register_buffer("belief_var", torch.as_tensor(start.var, dtype=torch.float32))
        self.register_buffer("belief_count", torch.tensor(start.count, dtype=torch.float64))

    @torch.no_grad()
    def update(self, beliefs: np.ndarray) -> None:
        """Fold a batch of beliefs (N, 2 x latent) into the statistics (SB3's parallel-variance update)."""
        stats = RunningMeanStd(shape=self.belief_mean.shape)
        stats.mean, stats.var = self.belief_mean.double().cpu().numpy(), self.belief_var.double().cpu().numpy()
        stats.count = float(self.belief_count)
        stats.update(np.asarray(beliefs, dtype=np.float64))
        self.belief_mean.copy_(torch.as_tensor(stats.mean))
        self.belief_var.copy_(torch.as_tensor(stats.var))
        self.belief_count.fill_(stats.count)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        state, belief = observations[:, : self.state_dim], observations[:, self.state_dim:]
        if not self.task_aware:
            return torch.cat([state, torch.zeros_like(belief)], dim=1)
        return torch.cat([state, (belief - self.belief_mean) / torch.sqrt(self.belief_var + 1e-8)], dim=1)


class BeliefStatsCallback(BaseCallback):
    """Collects the beliefs of the observations the agent acts on and updates the policy's ``BeliefNormalizer``
    modules with them at the end of every rollout."""

    def __init__(self, state_dim: int) -> None:
        super().__init__()
        self.state_dim = state_dim
        self._pending: list[np.ndarray] = []

    def _on_step(self) -> bool:
        obs = np.asarray(self.locals["new_obs"])
        self._pending.append(obs.reshape(len(obs), -1)[:, self.state_dim:].copy())
        return True

    def _on_rollout_end(self) -> None:
        if not self._pending:
            return
        beliefs = np.concatenate(self._pending)
        self._pending = []
        for module in self.model.policy.modules():
            if isinstance(module, BeliefNormalizer):
                module.update(beliefs)
