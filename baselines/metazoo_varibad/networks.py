"""VariBAD's VAE: a GRU encoder over (a_{t-1}, s_t, r_t) giving a Gaussian belief, and its decoders.

Rows are metazoo's transition rows ``[s, a, r, s']`` (metazoo.history.transition_rows); the encoder reads
``(a, s', r)`` of each row, i.e. the action taken, the state it led to and the reward received, which is
the original's input triple (a_{t-1}, s_t, r_t). The belief after ``k`` rows is (mean_k, logvar_k); the
belief of the empty history (k = 0) comes from the zero hidden state.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from metazoo.gru import unroll
from metazoo.interfaces import EnvSpec


def gaussian_kl(mean_q: torch.Tensor, logvar_q: torch.Tensor, mean_p: torch.Tensor,
                logvar_p: torch.Tensor) -> torch.Tensor:
    """KL(N(mean_q, diag e^logvar_q) || N(mean_p, diag e^logvar_p)), summed over the last dimension."""
    ratio = torch.exp(logvar_q - logvar_p)
    return 0.5 * (logvar_p - logvar_q - 1.0 + ratio + (mean_q - mean_p).pow(2) / torch.exp(logvar_p)).sum(-1)


def kl_to_previous(mean: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL of each belief (B, T+1, L) to the one before it; the first belief's is to the prior N(0, I)."""
    prev_mean = torch.cat([torch.zeros_like(mean[:, :1]), mean[:, :-1]], dim=1)
    prev_logvar = torch.cat([torch.zeros_like(logvar[:, :1]), logvar[:, :-1]], dim=1)
    return gaussian_kl(mean, logvar, prev_mean, prev_logvar)


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """ReLU MLP with a linear output."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.ReLU()]
        in_dim = h
    return nn.Sequential(*layers, nn.Linear(in_dim, out_dim))


class TransitionGRU(nn.Module):
    """A GRU over ReLU embeddings of (a, s', r) of each transition row (VariBAD's encoder body).

    The GRU starts as the original's ``RNNEncoder``: orthogonal weight matrices (gain 1), zero biases.
    """

    def __init__(self, spec: EnvSpec, *, hidden_size: int = 128, action_embed: int = 16, state_embed: int = 32,
                 reward_embed: int = 16) -> None:
        super().__init__()
        self.obs_dim, self.action_dim = spec.obs_dim, spec.action_dim
        self.hidden_size = hidden_size
        self.embed_action = nn.Linear(spec.action_dim, action_embed)
        self.embed_state = nn.Linear(spec.obs_dim, state_embed)
        self.embed_reward = nn.Linear(1, reward_embed)
        self.gru = nn.GRU(action_embed + state_embed + reward_embed, hidden_size, batch_first=True)
        for name, param in self.gru.named_parameters():  # the original's RNNEncoder initialisation
            if name.startswith("bias"):
                nn.init.zeros_(param)
            else:
                nn.init.orthogonal_(param)

    def embed(self, rows: torch.Tensor) -> torch.Tensor:
        o, a = self.obs_dim, self.action_dim
        return torch.cat([F.relu(self.embed_action(rows[..., o:o + a])),
                          F.relu(self.embed_state(rows[..., o + a + 1:])),
                          F.relu(self.embed_reward(rows[..., o + a:o + a + 1]))], dim=-1)

    def forward(self, rows: torch.Tensor) -> torch.Tensor:
        """Hidden states (B, T+1, hidden) after 0..T rows of ``rows`` (B, T, D), starting from zero."""
        out = unroll(self.gru, self.embed(rows))  # the hand-written backward: long unrolls, small batches
        return torch.cat([torch.zeros_like(out[:, :1]), out], dim=1)

    def step(self, rows: torch.Tensor, hidden: torch.Tensor) -> torch.Tensor:
        """The hidden state (B, hidden) after one more row (B, D): the online, incremental update."""
        g = self.gru
        return torch.gru_cell(self.embed(rows), hidden, g.weight_ih_l0, g.weight_hh_l0, g.bias_ih_l0, g.bias_hh_l0)


class BeliefEncoder(nn.Module):
    """VariBAD's encoder: TransitionGRU, then linear heads for the belief's mean and log-variance."""

    def __init__(self, spec: EnvSpec, *, latent_dim: int = 5, hidden_size: int = 128, action_embed: int = 16,
                 state_embed: int = 32, reward_embed: int = 16) -> None:
        super().__init__()
        self.latent_dim = latent_dim
        self.version = 0  # the number of updates the weights have had; beliefs cached elsewhere check it
        self.rnn = TransitionGRU(spec, hidden_size=hidden_size, action_embed=action_embed,
                                 state_embed=state_embed, reward_embed=reward_embed)
        self.mean = nn.Linear(hidden_size, latent_dim)
        self.logvar = nn.Linear(hidden_size, latent_dim)

    @property
    def hidden_size(self) -> int:
        return self.rnn.hidden_size

    def belief(self, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, logvar) of the belief held in ``hidden`` (any leading shape)."""
        return self.mean(hidden), self.logvar(hidden)

    def prefix_beliefs(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Beliefs (B, T+1, L) after 0..T rows: index 0 is the prior belief of the empty history."""
        return self.belief(self.rnn(rows))

    def flat_beliefs(self, rows: torch.Tensor) -> torch.Tensor:
        """[mean | logvar] (B, T+1, 2L) after 0..T rows: what the policy sees."""
        return torch.cat(self.prefix_beliefs(rows), dim=-1)


class VariBADVAE(nn.Module):
    """Encoder plus reward decoder p(r | z, s, a, s') and/or state decoder p(s' | z, s, a); the ELBO."""

    def __init__(self, spec: EnvSpec, config) -> None:  # config: VariBADConfig (kept untyped: no cycle)
        super().__init__()
        c = config
        self.spec = spec
        self.config = c
        self.encoder = BeliefEncoder(spec, latent_dim=c.latent_dim, hidden_size=c.hidden_size,
                                     action_embed=c.action_embed, state_embed=c.state_embed,
                                     reward_embed=c.reward_embed)
        o, a = spec.obs_dim, spec.action_dim
        self.reward_decoder = mlp(c.latent_dim + 2 * o + a, c.decoder_layers, 1) if c.decode_reward else None
        self.state_decoder = mlp(c.latent_dim + o + a, c.decoder_layers, o) if c.decode_state else None

    @staticmethod
    def elbo_indices(lengths: torch.Tensor, count: int, span: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, E) belief indices in 0..lengths (the ELBO terms) and their validity.

        ``count`` distinct prefixes per trial, drawn without replacement (with replacement only for a trial
        with fewer than ``count`` prefixes), as the original's ``compute_loss`` for trials of unequal length;
        ``count == 0``: every prefix.
        """
        limit = lengths + 1
        steps = torch.arange(span + 1)
        if count == 0:
            idx = steps.expand(len(lengths), -1)
            return idx, (idx < limit[:, None]).float()
        repeated = (torch.rand(len(lengths), count) * limit[:, None]).long()
        if count > span + 1:
            return repeated, torch.ones_like(repeated, dtype=torch.float32)
        keys = torch.rand(len(lengths), span + 1).masked_fill(steps >= limit[:, None], 2.0)
        distinct = keys.argsort(dim=1)[:, :count]
        idx = torch.where((limit >= count)[:, None], distinct, repeated)
        return idx, torch.ones_like(idx, dtype=torch.float32)

    @staticmethod
    def decode_indices(lengths: torch.Tensor, elbos: int, count: int, span: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, E, Dn) transition indices in 0..lengths-1 decoded by each ELBO term, and their validity.

        Each ELBO term draws its own ``count`` targets, with replacement (the original's
        ``vae_subsample_decodes``); ``count == 0``: the whole trial for every term.
        """
        if count == 0:
            idx = torch.arange(span).expand(len(lengths), elbos, -1)
            return idx, (idx < lengths[:, None, None]).float()
        idx = (torch.rand(len(lengths), elbos, count) * lengths[:, None, None]).long()
        return idx, torch.ones_like(idx, dtype=torch.float32)

    def losses(self, rows: torch.Tensor, lengths: torch.Tensor) -> dict[str, torch.Tensor]:
        """The negative ELBO of trials ``rows`` (B, T, D), zero-padded after ``lengths`` (B,).

        For each sampled prefix k (the ELBO term) a latent is drawn from belief k and decodes sampled
        transitions of the *whole* trial (past and future); the KL of belief k is to belief k-1 (k = 0: to
        N(0, I)). As in the original's ``compute_loss`` (vae_avg_elbo_terms = vae_avg_reconstruction_terms =
        False): reconstruction errors are summed over targets and ELBO terms, then averaged over trials;
        the KL is summed over ELBO terms *and* over trials.
        """
        c, o, a = self.config, self.spec.obs_dim, self.spec.action_dim
        span = rows.shape[1]
        mean, logvar = self.encoder.prefix_beliefs(rows)
        trial = torch.arange(len(rows))
        e_idx, e_ok = self.elbo_indices(lengths, c.subsample_elbos, span)
        d_idx, d_ok = self.decode_indices(lengths, e_idx.shape[1], c.subsample_decodes, span)
        mu, lv = mean[trial[:, None], e_idx], logvar[trial[:, None], e_idx]
        z = mu + torch.exp(0.5 * lv) * torch.randn_like(mu)  # (B, E, L)
        target = rows[trial[:, None, None], d_idx]  # (B, E, Dn, D)
        zz = z[:, :, None].expand(-1, -1, target.shape[2], -1)
        weight = e_ok[:, :, None] * d_ok
        out: dict[str, torch.Tensor] = {}
        total = torch.zeros(())
        if self.reward_decoder is not None:
            inputs = torch.cat([zz, target[..., : o + a], target[..., o + a + 1:]], dim=-1)
            err = (self.reward_decoder(inputs).squeeze(-1) - target[..., o + a]).pow(2)
            out["reward"] = (err * weight).sum(dim=(1, 2)).mean()
            total = total + c.reward_weight * out["reward"]
        if self.state_decoder is not None:
            pred = self.state_decoder(torch.cat([zz, target[..., : o + a]], dim=-1))
            err = (pred - target[..., o + a + 1:]).pow(2).mean(-1)
            out["state"] = (err * weight).sum(dim=(1, 2)).mean()
            total = total + c.state_weight * out["state"]
        kl = kl_to_previous(mean, logvar)[trial[:, None], e_idx]
        out["kl"] = (kl * e_ok).sum()
        out["total"] = total + c.kl_weight * out["kl"]
        return out
