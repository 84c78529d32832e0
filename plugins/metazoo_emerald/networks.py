"""EMERALD's networks: the LSTM task encoder phi and the ARM (psi, tau, rho)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import torch
from pydantic import Field
from torch import nn

from metazoo.config import ComponentConfig
from metazoo.interfaces import ARM, Encoder, EnvSpec
from metazoo_emerald.config import EmeraldConfig


def mlp(sizes: list[int], activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


class LSTMEncoderConfig(ComponentConfig):
    """An LSTM over the window, its last valid hidden state (or the mean of its valid hidden states) mapped
    linearly to z."""

    hidden_dim: int = Field(32, gt=0, description="LSTM hidden size.")
    output_dim: int = Field(12, gt=0, description="Size of z.")
    readout: Literal["last", "mean"] = Field(
        "last", description="Which hidden state gives z: 'last', after the last valid row; 'mean', the mean over "
        "the valid rows (every row of the window counts alike, not mostly the latest ones).")


class LSTMEncoder(Encoder):
    """LSTM task encoder: z = W h_T, h_T the hidden state after the last valid transition (or W mean_t h_t)."""

    name = "lstm"
    config_model = LSTMEncoderConfig

    def __init__(self, config: LSTMEncoderConfig, *, input_dim: int) -> None:
        super().__init__(config, input_dim=input_dim)
        self.lstm = nn.LSTM(input_dim, config.hidden_dim, batch_first=True)
        self.head = nn.Linear(config.hidden_dim, config.output_dim)

    @property
    def output_dim(self) -> int:
        return self.config.output_dim

    def forward(self, window: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        # Windows are right-padded, so the output at the last valid row is exactly the state after the
        # valid prefix; an empty history reads as a single zero row, so z is defined from the first step on.
        lengths = mask.sum(dim=1).long()
        last = (lengths - 1).clamp(min=0)
        # Rows after the longest valid prefix are padding for every env: no need to run the LSTM over them.
        out, _ = self.lstm(window[:, : max(int(lengths.max()), 1)])
        if self.config.readout == "last":
            return self.head(out[torch.arange(len(out)), last])
        valid = mask[:, : out.shape[1]].clone()
        valid[lengths == 0, 0] = 1.0  # the zero row that stands for an empty history
        return self.head((out * valid.unsqueeze(-1)).sum(1) / valid.sum(1, keepdim=True))


class EmeraldARM(ARM):
    """psi(s, z) with a linear skip from s, residual tau(x, a), reward head rho(x, a), and phi."""

    name = "emerald"
    config_model = EmeraldConfig

    def __init__(self, config: EmeraldConfig, *, spec: EnvSpec, encoder: Encoder | None = None) -> None:
        super().__init__(config, spec=spec)
        c = config
        self.phi = encoder or LSTMEncoder(
            LSTMEncoderConfig(hidden_dim=c.hidden_dim, output_dim=c.context_dim, readout=c.phi_readout),
            input_dim=spec.transition_dim,
        )
        z_dim = self.phi.output_dim
        self.psi_body = mlp([spec.obs_dim + z_dim] + [c.hidden_dim] * c.psi_layers + [c.latent_dim])
        self.psi_skip = nn.Linear(spec.obs_dim, c.latent_dim)
        self.tau = mlp([c.latent_dim + spec.action_dim] + [c.hidden_dim] * c.tau_layers + [c.latent_dim])
        self.rho = mlp([c.latent_dim + spec.action_dim, c.reward_hidden_dim, c.reward_hidden_dim, 1])
        # Only with reconstruction_weight > 0, so the paper's ARM has exactly the paper's modules.
        self.decoder = (mlp([c.latent_dim, c.hidden_dim, c.hidden_dim, spec.obs_dim])
                        if c.reconstruction_weight else None)
        # Input standardisation (set from the offline data by ``set_normalisation``; identity until then).
        # Buffers, so checkpoints carry them to policy learning, evaluation and resumed runs.
        for key, dim in (("obs", spec.obs_dim), ("row", spec.transition_dim)):
            self.register_buffer(f"{key}_mean", torch.zeros(dim))
            self.register_buffer(f"{key}_std", torch.ones(dim))

    @property
    def output_dim(self) -> int:
        return self.config.latent_dim

    def set_normalisation(self, obs: torch.Tensor, rows: torch.Tensor) -> None:
        """Per-coordinate mean and std of the states (psi's input) and of the [s, a, r, s'] rows as phi reads
        them (``context_input``)."""
        for key, x in (("obs", obs), ("row", self.context_rows(rows))):
            getattr(self, f"{key}_mean").copy_(x.mean(0))
            getattr(self, f"{key}_std").copy_(x.std(0).clamp(min=1e-6))

    def context_rows(self, rows: torch.Tensor) -> torch.Tensor:
        """Rows [s, a, r, s'] as phi reads them: unchanged, or [s, a, r, s' - s] with ``context_input="change"``."""
        if self.config.context_input == "transition":
            return rows
        n = self.spec.obs_dim
        return torch.cat([rows[..., :-n], rows[..., -n:] - rows[..., :n]], dim=-1)

    def task_embedding(self, window: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """z for each window (B, H, D) with its validity mask (B, H); zeros for the task-agnostic ARM."""
        if not self.config.task_aware:
            return window.new_zeros(len(window), self.phi.output_dim)
        rows = (self.context_rows(window) - self.row_mean) / self.row_std * mask.unsqueeze(-1)  # padding stays 0
        z = self.phi(rows, mask)
        return z if self.config.train_encoder else z.detach()

    def psi(self, obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """x = MLP([s, z]) + W s, on the standardised state."""
        s = (obs - self.obs_mean) / self.obs_std
        return self.psi_body(torch.cat([s, z], dim=-1)) + self.psi_skip(s)

    def represent(self, obs: torch.Tensor, window: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.psi(obs, self.task_embedding(window, mask))

    def losses(self, batch: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The paper's loss terms; sample i is encoded under z of window ``batch["group"][i]``."""
        c = self.config
        z = self.task_embedding(batch["window"], batch["mask"])[batch["group"]]
        x = self.psi(batch["obs"], z)
        x_next = self.psi(batch["next_obs"], z)
        if c.target == "detached":
            x_next = x_next.detach()
        xa = torch.cat([x, batch["actions"]], dim=-1)
        transition = ((x_next - (x + self.tau(xa))) ** 2).sum(dim=-1).mean()
        reward = ((batch["rewards"].reshape(-1) - self.rho(xa).reshape(-1)) ** 2).mean()
        # Random pairs (s+, s-): the same batch, shuffled, each pair encoded under s+'s z.
        perm = torch.randperm(len(x))
        x_other = self.psi(batch["obs"][perm], z)
        if c.regulariser == "pairwise":
            regulariser = torch.exp(-c.c_d * ((x - x_other) ** 2).sum(dim=-1)).mean()
        else:
            regulariser = torch.exp(-c.c_d * torch.linalg.norm(x - x_other))
        total = c.transition_weight * transition + c.reward_weight * reward + c.beta * regulariser
        terms = {"transition": transition, "reward": reward, "regulariser": regulariser}
        if self.decoder is not None:
            target = (batch["obs"] - self.obs_mean) / self.obs_std
            terms["reconstruction"] = ((self.decoder(x) - target) ** 2).mean()
            total = total + c.reconstruction_weight * terms["reconstruction"]
        return {"total": total, **terms}
