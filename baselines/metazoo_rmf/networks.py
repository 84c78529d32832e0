"""RMF-RL's recurrent features extractor: a GRU over embeddings of (a_{t-1}, r_{t-1}, o_t).

One instance per network (actor, critic, and SAC's critic target), never shared: each is trained
only by its own network's loss. For a windowed observation ``[o_t | window | mask]`` whose window
holds the n <= H transitions (o_k, a_k, r_k, o'_k) of the trial so far, the GRU reads

    step 0: (0, 0, o_0),  step k: (a_{k-1}, r_{k-1}, o_k),  step n: (a_{n-1}, r_{n-1}, o_t)

from a zero hidden state, and the features are ``[h_n | relu(W o_t)]`` (the hidden state and the
current-observation shortcut of twni2016/pomdp-baselines' actor and critic).
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from metazoo.sequences import WindowLayout


def _embedder(inputs: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, outputs), nn.ReLU())


class RecurrentExtractor(BaseFeaturesExtractor):
    """GRU features of the trial's history up to and including the current observation."""

    def __init__(self, observation_space: gym.spaces.Box, *, layout: WindowLayout, hidden_size: int = 128,
                 action_embedding: int = 16, reward_embedding: int = 16, obs_embedding: int = 32) -> None:
        super().__init__(observation_space, features_dim=hidden_size + obs_embedding)
        self.layout = layout
        self.action_dim = layout.row_dim - 2 * layout.obs_dim - 1
        self.embed_action = _embedder(self.action_dim, action_embedding)
        self.embed_reward = _embedder(1, reward_embedding)
        self.embed_obs = _embedder(layout.obs_dim, obs_embedding)
        self.shortcut = _embedder(layout.obs_dim, obs_embedding)
        self.gru = nn.GRU(action_embedding + reward_embedding + obs_embedding, hidden_size, batch_first=True)
        for name, param in self.gru.named_parameters():  # as pomdp-baselines: orthogonal weights, zero biases
            if "weight" in name:
                nn.init.orthogonal_(param)
            else:
                nn.init.zeros_(param)

    def sequences(self, observations: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(prev actions, prev rewards, observations), each (B, H + 1, .), and the index n of the current step."""
        o, a = self.layout.obs_dim, self.action_dim
        state, window, mask = self.layout.split(observations)
        count = mask.sum(dim=1).round().long()
        pad = window.new_zeros(len(window), 1, window.shape[-1])
        shifted = torch.cat([pad, window], dim=1)  # row k-1 sits at step k
        prev_actions, prev_rewards = shifted[..., o:o + a], shifted[..., o + a:o + a + 1]
        steps = torch.arange(self.layout.length + 1, device=window.device)
        current = (steps[None, :] == count[:, None]).unsqueeze(-1)
        obs = torch.where(current, state.unsqueeze(1), torch.cat([window[..., :o], pad[..., :o]], dim=1))
        return prev_actions, prev_rewards, obs, count

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        prev_actions, prev_rewards, obs, count = self.sequences(observations)
        inputs = torch.cat([self.embed_action(prev_actions), self.embed_reward(prev_rewards), self.embed_obs(obs)],
                           dim=-1)
        # Causal: the output at step n depends on steps 0..n only, so the padding after it is never read.
        out, _ = self.gru(inputs)
        hidden = out[torch.arange(len(out), device=out.device), count]
        state = observations[:, : self.layout.obs_dim]
        return torch.cat([hidden, self.shortcut(state)], dim=1)
