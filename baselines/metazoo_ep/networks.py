"""PPO-EP's networks: the probing policy, the trajectory embedding and the two prediction models.

The prediction-gain reward of a probe trajectory is the error of the vanilla model f0(s, a) minus the error
of the embedding-conditioned model f(s, a, e) on transitions of the probed task (Zhou et al., 2019).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from metazoo.interfaces import EnvSpec
from metazoo_ep.config import EpConfig


def mlp(in_dim: int, out_dim: int, hidden: list[int]) -> nn.Sequential:
    return nn.Sequential(*create_mlp(in_dim, out_dim, hidden, nn.ReLU))


class ProbePolicy(nn.Module):
    """The environment-probing policy: Gaussian on [-1, 1] (scaled to the bounds) or categorical."""

    def __init__(self, spec: EnvSpec, hidden: list[int], init_log_std: float) -> None:
        super().__init__()
        self.spec = spec
        self.net = mlp(spec.obs_dim, spec.action_dim, hidden)
        self.log_std = nn.Parameter(torch.full((spec.action_dim,), init_log_std))

    def act(self, obs: torch.Tensor, deterministic: bool) -> tuple[np.ndarray, torch.Tensor]:
        """Env actions and their log-probabilities (summed over action dimensions)."""
        out = self.net(obs)
        if self.spec.action_kind == "discrete":
            dist = torch.distributions.Categorical(logits=out)
            a = out.argmax(-1) if deterministic else dist.sample()
            return a.numpy(), dist.log_prob(a)
        mean = torch.tanh(out)
        dist = torch.distributions.Normal(mean, self.log_std.exp())
        a = mean if deterministic else dist.sample()
        low, high = (torch.as_tensor(x, dtype=torch.float32) for x in (self.spec.action_low, self.spec.action_high))
        env_action = low + 0.5 * (a.clamp(-1, 1) + 1) * (high - low)
        return env_action.detach().numpy(), dist.log_prob(a).sum(-1)


class EpModels(nn.Module):
    """Embedding e = E(probe trajectory); f(s, a, e) and f0(s, a) predict the standardised state change."""

    def __init__(self, config: EpConfig, spec: EnvSpec) -> None:
        super().__init__()
        o, a = spec.obs_dim, spec.action_dim
        self.spec = spec
        self.config = config
        self.embedding = mlp(config.probe_steps * (2 * o + a), config.embedding_dim, config.embedding_hidden)
        self.epi_model = mlp(o + a + config.embedding_dim, o, config.model_hidden)
        self.vanilla_model = mlp(o + a, o, config.model_hidden)
        for key, size in (("obs", o), ("act", a), ("delta", o)):
            self.register_buffer(f"{key}_mean", torch.zeros(size))
            self.register_buffer(f"{key}_std", torch.ones(size))

    def set_normalisation(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor) -> None:
        for key, x in (("obs", obs), ("act", actions), ("delta", next_obs - obs)):
            getattr(self, f"{key}_mean").copy_(x.mean(0))
            getattr(self, f"{key}_std").copy_(x.std(0).clamp(min=1e-6))

    def norm(self, x: torch.Tensor, key: str) -> torch.Tensor:
        return (x - getattr(self, f"{key}_mean")) / getattr(self, f"{key}_std")

    def embed(self, rows: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, P, [s, a, r, s']) probe rows (zero where the probe ended early) -> (B, embedding_dim)."""
        o, a = self.spec.obs_dim, self.spec.action_dim
        s, act, nxt = rows[..., :o], rows[..., o:o + a], rows[..., o + a + 1:]
        x = torch.cat([self.norm(s, "obs"), self.norm(act, "act"), self.norm(nxt - s, "delta")], dim=-1)
        return self.embedding((x * mask.unsqueeze(-1)).flatten(1))

    def prediction_errors(self, batch: Mapping[str, torch.Tensor], embedding: torch.Tensor) -> tuple[
        torch.Tensor, torch.Tensor
    ]:
        """Per-trajectory MSEs (B,) of f(s, a, e) and f0(s, a) on (B, N, ...) transitions of each probed task."""
        s, act = self.norm(batch["obs"], "obs"), self.norm(batch["actions"], "act")
        target = self.norm(batch["next_obs"] - batch["obs"], "delta")
        e = embedding.unsqueeze(1).expand(-1, s.shape[1], -1)
        epi = ((self.epi_model(torch.cat([s, act, e], -1)) - target) ** 2).mean(dim=(1, 2))
        vanilla = ((self.vanilla_model(torch.cat([s, act], -1)) - target) ** 2).mean(dim=(1, 2))
        return epi, vanilla


def prediction_gain(epi_error: torch.Tensor, vanilla_error: torch.Tensor) -> torch.Tensor:
    """The probing policy's reward per trajectory: how much the embedding lowers the prediction error."""
    return (vanilla_error - epi_error).detach()
