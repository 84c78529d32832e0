"""CaDM's networks: ensembles of the context encoder and of the forward / backward dynamics models.

Everything follows CaDM's code (younggyoseo/CaDM): inputs are standardised with statistics of the
offline data, the dynamics models predict the standardised state change, the context encoder reads the
(delta s, a) pairs of the last K steps (zero where the history is shorter) with delta s as it is and the
actions standardised. CaDM's default history of state differences (``--state_diff 1``) gets mean 0 and
std 1 in ``get_normalization_stats`` (``mlp_cadm_ensemble_cem_dynamics.py``), and so do discrete actions,
which enter every network one-hot.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from metazoo.interfaces import ARM, EnvSpec
from metazoo_cadm.config import CadmConfig


class EnsembleLinear(nn.Module):
    """``E`` independent linear layers applied to ``(E, B, in)`` inputs in one batched matmul."""

    def __init__(self, members: int, in_dim: int, out_dim: int) -> None:
        super().__init__()
        bound = 1.0 / in_dim ** 0.5
        self.weight = nn.Parameter(torch.empty(members, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members, 1, out_dim).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleMLP(nn.Module):
    """An MLP per ensemble member; ``l2()`` is the weighted L2 penalty of CaDM (sum w^2 / 2 per layer)."""

    def __init__(self, members: int, sizes: Sequence[int], activation: type[nn.Module],
                 decays: Sequence[float]) -> None:
        super().__init__()
        self.layers = nn.ModuleList(EnsembleLinear(members, a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True))
        self.activation = activation()
        self.decays = (list(decays) + [0.0] * len(self.layers))[:len(self.layers)]  # missing ones: 0

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = self.activation(x)
        return x

    def l2(self) -> torch.Tensor:
        return sum(d * 0.5 * (layer.weight ** 2).sum() for d, layer in zip(self.decays, self.layers, strict=True))


class CadmARM(ARM):
    """CaDM: c = g(last K (delta s, a)); forward f(s, a, c) -> delta s; backward b(s', a, c) -> s - s'.

    ``represent(obs, window, mask)`` takes metazoo's standard history windows of ``[s, a, r, s']`` rows
    and returns ``[s, c]`` (member 0's context), what CaDM's PPO policy sees.
    """

    name = "cadm"
    config_model = CadmConfig

    def __init__(self, config: CadmConfig, *, spec: EnvSpec) -> None:
        super().__init__(config, spec=spec)
        c, o, a, e = config, spec.obs_dim, spec.action_dim, config.ensemble_size
        self.context = EnsembleMLP(e, [c.history_length * (o + a), *c.context_hidden, c.context_dim], nn.ReLU,
                                   c.context_weight_decays)
        out = 2 * o if c.probabilistic else o
        self.forward_model = EnsembleMLP(e, [o + a + c.context_dim, *c.dynamics_hidden, out], nn.SiLU,
                                         c.dynamics_weight_decays)
        self.backward_model = EnsembleMLP(e, [o + a + c.context_dim, *c.dynamics_hidden, o], nn.SiLU,
                                          c.dynamics_weight_decays) if c.back_coeff > 0 else None
        self.max_logvar = nn.Parameter(torch.full((o,), 0.5))
        self.min_logvar = nn.Parameter(torch.full((o,), -10.0))
        for key, size in (("obs", o), ("act", a), ("delta", o)):
            self.register_buffer(f"{key}_mean", torch.zeros(size))
            self.register_buffer(f"{key}_std", torch.ones(size))

    @property
    def output_dim(self) -> int:
        return self.spec.obs_dim + self.config.context_dim

    def set_normalisation(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor) -> None:
        """Standardisation statistics from the offline data (CaDM recomputes them at every fit).

        One-hot (discrete) actions keep mean 0 and std 1, as in CaDM.
        """
        stats = [("obs", obs), ("delta", next_obs - obs)]
        if self.spec.action_kind == "continuous":
            stats.append(("act", actions))
        for key, x in stats:
            getattr(self, f"{key}_mean").copy_(x.mean(0))
            getattr(self, f"{key}_std").copy_(x.std(0).clamp(min=1e-6))

    def _norm(self, x: torch.Tensor, key: str) -> torch.Tensor:
        return (x - getattr(self, f"{key}_mean")) / getattr(self, f"{key}_std")

    def _context_input(self, pairs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Flattened (..., K, o + a) pairs, delta s raw and actions standardised; rows outside the history stay zero."""
        o = self.spec.obs_dim
        x = torch.cat([pairs[..., :o], self._norm(pairs[..., o:], "act")], dim=-1)
        return (x * mask.unsqueeze(-1)).flatten(-2)

    def contexts(self, pairs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Contexts of every member, (E, B, context_dim), from raw (B, K, o + a) (delta s, a) pairs."""
        x = self._context_input(pairs, mask)
        return self.context(x.unsqueeze(0).expand(self.config.ensemble_size, -1, -1))

    def pairs(self, window: torch.Tensor) -> torch.Tensor:
        """(delta s, a) pairs from ``[s, a, r, s']`` history rows."""
        o, a = self.spec.obs_dim, self.spec.action_dim
        return torch.cat([window[..., o + a + 1:] - window[..., :o], window[..., o:o + a]], dim=-1)

    def represent(self, obs: torch.Tensor, window: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return torch.cat([obs, self.contexts(self.pairs(window), mask)[0]], dim=-1)

    def _logvar(self, raw: torch.Tensor) -> torch.Tensor:
        """PETS' soft bounds between the learned min and max log-variance."""
        logvar = self.max_logvar - F.softplus(self.max_logvar - raw)
        return self.min_logvar + F.softplus(logvar - self.min_logvar)

    def losses(self, batch: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Forward + back_coeff x backward loss over the M future transitions of each context.

        ``batch`` (each tensor with a leading ensemble axis E): ``pairs`` (E, B, K, o+a), ``pairs_mask``
        (E, B, K), ``obs`` / ``next_obs`` (E, B, M, o), ``actions`` (E, B, M, a), ``future_mask`` (E, B, M).
        """
        c = self.config
        e, b, m = batch["obs"].shape[:3]
        ctx = self.context(self._context_input(batch["pairs"], batch["pairs_mask"]))  # member i on its own batch
        ctx = ctx.unsqueeze(2).expand(-1, -1, m, -1)  # the same context for each of the M transitions
        obs, nxt, act = self._norm(batch["obs"], "obs"), self._norm(batch["next_obs"], "obs"), self._norm(
            batch["actions"], "act")
        target = self._norm(batch["next_obs"] - batch["obs"], "delta")
        weight = batch["future_mask"] / batch["future_mask"].sum(dim=(1, 2), keepdim=True).clamp(min=1)
        out = self.forward_model(torch.cat([obs, act, ctx], -1).flatten(1, 2)).reshape(e, b, m, -1)
        o = self.spec.obs_dim
        sq = (out[..., :o] - target) ** 2
        mse = ((sq.mean(-1) * weight).sum(dim=(1, 2))).sum()
        if c.probabilistic:
            logvar = self._logvar(out[..., o:])
            nll = ((sq * torch.exp(-logvar) + logvar).mean(-1) * weight).sum(dim=(1, 2)).sum()
            forward = nll + 0.01 * (self.max_logvar.sum() - self.min_logvar.sum())
        else:
            forward = mse
        backward = torch.zeros(())
        if self.backward_model is not None:
            back_target = (-(batch["next_obs"] - batch["obs"]) + self.delta_mean) / self.delta_std
            back = self.backward_model(torch.cat([nxt, act, ctx], -1).flatten(1, 2)).reshape(e, b, m, -1)
            backward = ((((back - back_target) ** 2).mean(-1) * weight).sum(dim=(1, 2))).sum()
        l2 = self.context.l2() + self.forward_model.l2()
        if self.backward_model is not None:
            l2 = l2 + self.backward_model.l2()
        total = forward + c.back_coeff * backward + l2
        return {"total": total, "forward": forward, "forward_mse": mse, "backward": backward, "l2": l2}
