"""RMF-RL's recurrent features extractor: a GRU over embeddings of (a_{t-1}, r_{t-1}, o_t).

One instance per network (actor, critic, and SAC's critic target), never shared: each is trained
only by its own network's loss. Over a trial the GRU reads

    step 0: (0, 0, o_0),  step k: (a_{k-1}, r_{k-1}, o_k)

from a zero hidden state, and the features at step t are ``[h_t | relu(W o_t)]`` (the hidden state and
the current-observation shortcut of twni2016/pomdp-baselines' actor and critic). How the GRU gets to
h_t (one cell step from the carried state, or an unroll over a sampled chunk) is
``metazoo.recurrent.RecurrentFeatures``.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from torch import nn

from metazoo.recurrent import CarryLayout, RecurrentFeatures


def _embedder(inputs: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, outputs), nn.ReLU())


class RecurrentExtractor(RecurrentFeatures):
    """GRU features of the trial's history up to and including the current observation."""

    def __init__(self, observation_space: gym.spaces.Box, *, layout: CarryLayout, hidden_size: int = 128,
                 action_embedding: int = 16, reward_embedding: int = 16, obs_embedding: int = 32) -> None:
        super().__init__(observation_space, layout=layout, features_dim=hidden_size + obs_embedding)
        window = layout.window
        self.obs_dim = window.obs_dim
        self.action_dim = window.row_dim - 2 * window.obs_dim - 1
        self.embed_action = _embedder(self.action_dim, action_embedding)
        self.embed_reward = _embedder(1, reward_embedding)
        self.embed_obs = _embedder(window.obs_dim, obs_embedding)
        self.shortcut = _embedder(window.obs_dim, obs_embedding)
        self.gru = nn.GRU(action_embedding + reward_embedding + obs_embedding, hidden_size, batch_first=True)
        for name, param in self.gru.named_parameters():  # as pomdp-baselines: orthogonal weights, zero biases
            if "weight" in name:
                nn.init.orthogonal_(param)
            else:
                nn.init.zeros_(param)

    def inputs(self, state: torch.Tensor, prev: torch.Tensor) -> torch.Tensor:
        o, a = self.obs_dim, self.action_dim
        return torch.cat([self.embed_action(prev[..., o:o + a]), self.embed_reward(prev[..., o + a:o + a + 1]),
                          self.embed_obs(state)], dim=-1)

    def readout(self, hidden: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        return torch.cat([hidden, self.shortcut(state)], dim=1)
