"""Hypernetworks for meta-RL (Beck et al., 2022/2023; code jacooba/hyper), shared by RNN-HN and VI-HN.

A ``HyperNetwork`` maps a task embedding e to every weight and bias of a base MLP, which then runs on the
state alone, with per-sample weights (batched matmuls). Bias-HyperInit: the heads that output the base
parameters start with zero weights and a bias equal to a freshly initialised base layer, so at
initialisation every embedding yields the same, conventionally initialised, base network.

SB3 wiring (the smallest overrides that put a generated network where SB3 has an MLP):

- PPO: ``HyperActorCriticPolicy`` builds a ``HyperExtractor`` as its ``mlp_extractor`` whose outputs
  already are the action logits / means and the value, so ``action_net`` and ``value_net`` are identities.
- SAC: ``HyperSACPolicy`` builds ``HyperActor`` (``latent_pi`` generated, ``mu`` / ``log_std`` slices of its
  output) and ``HyperCritic`` (each Q network generated, on [s, a]).

Features are ``[s (state_dim) | task embedding]``: the state and the normalised VariBAD belief for VI-HN
(``metazoo_varibad.normalise.BeliefNormalizer``), or the output of ``RecurrentTaskEncoder`` for RNN-HN.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import torch
from metazoo_varibad.networks import TransitionGRU
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import Actor, SACPolicy
from torch import nn

from metazoo.errors import ConfigError
from metazoo.interfaces import EnvSpec
from metazoo.recurrent import CarryLayout, CarryPPOPolicy, CarrySACPolicy, RecurrentFeatures
from metazoo.sequences import WindowCritic

LayerInit = Callable[[nn.Linear, bool], None]


def orthogonal_init(out_gain: float, hidden_gain: float = math.sqrt(2)) -> LayerInit:
    """SB3's PPO initialisation: orthogonal weights (gain sqrt 2, ``out_gain`` for the output), zero bias."""

    def init(layer: nn.Linear, last: bool) -> None:
        nn.init.orthogonal_(layer.weight, gain=out_gain if last else hidden_gain)
        nn.init.zeros_(layer.bias)

    return init


def default_init(layer: nn.Linear, last: bool) -> None:
    """PyTorch's own nn.Linear initialisation (what SB3's SAC networks use)."""


class HyperNetwork(nn.Module):
    """Generates the base MLP ``in_dim -> hidden... -> out_dim`` from an embedding and evaluates it.

    ``trunk`` are the hypernetwork's own hidden layers over the embedding (tanh, the original policy's
    activation for its latent embedding and ``hypernet_layers``; ``hypernet_layers=[]`` there, i.e. linear heads
    on the embedding); one head per base layer outputs its weight and bias.
    """

    def __init__(self, in_dim: int, embed_dim: int, hidden: Sequence[int], out_dim: int, *,
                 activation: type[nn.Module] = nn.ReLU, trunk: Sequence[int] = (),
                 base_init: LayerInit = default_init) -> None:
        super().__init__()
        sizes = [in_dim, *hidden, out_dim]
        self.shapes = list(zip(sizes[1:], sizes[:-1], strict=True))  # (out, in) of each base layer
        layers: list[nn.Module] = []
        width = embed_dim
        for h in trunk:
            layers += [nn.Linear(width, h), nn.Tanh()]
            width = h
        self.trunk = nn.Sequential(*layers)
        self.heads = nn.ModuleList(nn.Linear(width, o * i + o) for o, i in self.shapes)
        self.activation = activation()
        self.base_init = base_init
        self.reset_heads()

    @torch.no_grad()
    def reset_heads(self) -> None:
        """Bias-HyperInit: zero head weights; head biases = the parameters of a freshly initialised base layer."""
        for k, (head, (o, i)) in enumerate(zip(self.heads, self.shapes, strict=True)):
            base = nn.Linear(i, o)
            self.base_init(base, k == len(self.shapes) - 1)
            head.weight.zero_()
            head.bias.copy_(torch.cat([base.weight.reshape(-1), base.bias]))

    def base_parameters(self, embedding: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per-sample (weight (B, out, in), bias (B, out)) of every base layer."""
        f = self.trunk(embedding)
        params = []
        for head, (o, i) in zip(self.heads, self.shapes, strict=True):
            flat = head(f)
            params.append((flat[:, : o * i].reshape(-1, o, i), flat[:, o * i:]))
        return params

    def forward(self, x: torch.Tensor, embedding: torch.Tensor, *, frozen: bool = False) -> torch.Tensor:
        """The generated base net on ``x``: the same numbers as applying ``base_parameters``, faster.

        ``frozen``: the generated weights are constants (no gradient to the hypernetwork or the embedding),
        for SAC's actor loss, which needs dQ/da only.
        """
        f = self.trunk(embedding)
        if frozen:
            f = f.detach()
        h = x
        for k, (head, (o, i)) in enumerate(zip(self.heads, self.shapes, strict=True)):
            weight, bias = (head.weight.detach(), head.bias.detach()) if frozen else (head.weight, head.bias)
            h = self._layer(h, f, weight, bias, o, i)
            if k < len(self.shapes) - 1:
                h = self.activation(h)
        return h

    @staticmethod
    def _layer(h: torch.Tensor, f: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, o: int,
               i: int) -> torch.Tensor:
        """One generated layer, ``W(f) h + b(f)``, in the cheaper of two contraction orders.

        A head is linear in the trunk's output f: W(f)[o, i] = sum_k A[o, i, k] f_k + a[o, i]. Either order
        costs B x o x i x width multiply-adds; they differ in the intermediate they write: per-sample weights
        W(f) (B, o, i) then a batched matrix-vector product, or the outer product h x f (B, i x width) then
        one dense matmul with A. The smaller intermediate is faster on a CPU: per-sample weights for layers
        with at most ``width`` outputs (the output layers), the outer product for the hidden layers
        (2.5x faster than per-sample weights, forward and backward, for a 64 x 64 layer and a 25-d embedding).
        """
        width = f.shape[1]
        out_bias = f @ weight[o * i:].T + bias[o * i:]
        if o <= width:
            generated = (f @ weight[: o * i].T + bias[: o * i]).reshape(-1, o, i)
            return torch.bmm(generated, h[:, :, None])[..., 0] + out_bias
        outer = (h[:, :, None] * f[:, None, :]).flatten(1)  # (B, i * width)
        return outer @ weight[: o * i].reshape(o, -1).T + h @ bias[: o * i].reshape(o, i).T + out_bias


class HyperHead(nn.Module):
    """A HyperNetwork on inputs ``[s | embedding | extra]``: the base net sees [s, extra], the HN the embedding.

    ``extra`` is SAC's action for a Q network (empty for actors and PPO's critic).
    """

    def __init__(self, state_dim: int, features_dim: int, extra_dim: int, hidden: Sequence[int], out_dim: int,
                 **kwargs: Any) -> None:
        super().__init__()
        if features_dim <= state_dim:
            raise ConfigError("a hypernetwork needs a task embedding after the state in its features; "
                              "check the method's state_dim")
        self.state_dim, self.features_dim = state_dim, features_dim
        self.net = HyperNetwork(state_dim + extra_dim, features_dim - state_dim, hidden, out_dim, **kwargs)

    def forward(self, x: torch.Tensor, *, frozen: bool = False) -> torch.Tensor:
        base_in = torch.cat([x[:, : self.state_dim], x[:, self.features_dim:]], dim=1)
        return self.net(base_in, x[:, self.state_dim: self.features_dim], frozen=frozen)


class HyperExtractor(nn.Module):
    """PPO's ``mlp_extractor``: generated actor (to the distribution's inputs) and critic (to the value)."""

    def __init__(self, state_dim: int, features_dim: int, pi: Sequence[int], vf: Sequence[int], pi_out: int,
                 activation: type[nn.Module], trunk: Sequence[int]) -> None:
        super().__init__()
        common = {"activation": activation, "trunk": trunk}
        self.policy_net = HyperHead(state_dim, features_dim, 0, pi, pi_out, base_init=orthogonal_init(0.01),
                                    **common)
        self.value_net = HyperHead(state_dim, features_dim, 0, vf, 1, base_init=orthogonal_init(1.0), **common)
        self.latent_dim_pi, self.latent_dim_vf = pi_out, 1

    def reset_heads(self) -> None:
        self.policy_net.net.reset_heads()
        self.value_net.net.reset_heads()

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value_net(features)


class HyperActorCriticPolicy(ActorCriticPolicy):
    """PPO policy whose actor and critic are generated by hypernetworks (kwargs ``state_dim``, ``hyper_layers``).

    The Gaussian's state-independent log-std stays an ordinary parameter, as in SB3 and the original.
    """

    def __init__(self, *args: Any, state_dim: int, hyper_layers: Sequence[int] = (), **kwargs: Any) -> None:
        self._hyper = {"state_dim": state_dim, "trunk": list(hyper_layers)}  # _build (below) runs inside init
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        arch = self.net_arch
        pi, vf = (arch.get("pi", []), arch.get("vf", [])) if isinstance(arch, dict) else (arch, arch)
        space = self.action_space
        pi_out = int(space.n) if isinstance(space, gym.spaces.Discrete) else get_action_dim(space)
        self.mlp_extractor = HyperExtractor(self._hyper["state_dim"], self.features_dim, pi, vf, pi_out,
                                            self.activation_fn, self._hyper["trunk"])

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.action_net, self.value_net = nn.Identity(), nn.Identity()
        self.mlp_extractor.reset_heads()  # ortho_init re-initialised every Linear of the extractor
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)


class _Slice(nn.Module):
    def __init__(self, start: int, stop: int) -> None:
        super().__init__()
        self.start, self.stop = start, stop

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, self.start: self.stop]


class HyperActor(Actor):
    """SAC actor: the generated base net outputs [mean | log_std] of the squashed Gaussian."""

    def __init__(self, *args: Any, state_dim: int, trunk: Sequence[int] = (), **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.use_sde:
            raise ConfigError("hypernetwork SAC actors do not support use_sde; leave agent.use_sde false")
        a = get_action_dim(self.action_space)
        self.latent_pi = HyperHead(state_dim, self.features_dim, 0, self.net_arch, 2 * a,
                                   activation=self.activation_fn, trunk=trunk)
        self.mu, self.log_std = _Slice(0, a), _Slice(a, 2 * a)


class HyperCritic(WindowCritic):
    """SAC critic: every Q network is generated; its base net sees [s, a] (no extractor backward for the actor)."""

    def __init__(self, *args: Any, state_dim: int, trunk: Sequence[int] = (), **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        a = get_action_dim(self.action_space)
        self.q_networks = []
        for idx in range(self.n_critics):
            q = HyperHead(state_dim, kwargs["features_dim"], a, kwargs["net_arch"], 1,
                          activation=kwargs.get("activation_fn", nn.ReLU), trunk=trunk)
            self.add_module(f"qf{idx}", q)  # replaces the plain MLP registered under this name
            self.q_networks.append(q)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Q values; for actions that carry a gradient (SAC's actor loss) the generated weights are constants.

        That loss uses dQ/da only: the gradients it would leave on the critic's hypernetwork and extractor
        are discarded by the critic's next ``zero_grad``, so the update is the same and the backward pass
        skips the heads. A critic that shares its extractor with the actor keeps SB3's behaviour.
        """
        frozen = actions.requires_grad and not self.share_features_extractor
        with torch.set_grad_enabled(not (frozen or self.share_features_extractor) and torch.is_grad_enabled()):
            features = self.extract_features(obs, self.features_extractor)
        qvalue_input = torch.cat([features, actions], dim=1)
        return tuple(q_net(qvalue_input, frozen=frozen) for q_net in self.q_networks)


class HyperSACPolicy(SACPolicy):
    """SAC policy with ``HyperActor`` and ``HyperCritic`` (kwargs ``state_dim``, ``hyper_layers``)."""

    def __init__(self, *args: Any, state_dim: int, hyper_layers: Sequence[int] = (), **kwargs: Any) -> None:
        self._hyper = {"state_dim": state_dim, "trunk": list(hyper_layers)}
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> HyperActor:
        kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return HyperActor(**kwargs, **self._hyper).to(self.device)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> HyperCritic:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return HyperCritic(**kwargs, **self._hyper).to(self.device)


def hyper_kwargs(on_policy: bool, state_dim: int, hyper_layers: Sequence[int]) -> dict[str, dict[str, Any]]:
    """Agent kwargs that swap in the hypernetwork policy for PPO (on-policy) or SAC."""
    policy = HyperActorCriticPolicy if on_policy else HyperSACPolicy
    return {"algo_kwargs": {"policy": policy},
            "policy_kwargs": {"state_dim": state_dim, "hyper_layers": list(hyper_layers)}}


class RecurrentHyperSACPolicy(CarrySACPolicy, HyperSACPolicy):
    """``HyperSACPolicy`` whose encoders carry their GRU states (``metazoo.recurrent``): RNN-HN with SAC."""


class RecurrentHyperPPOPolicy(CarryPPOPolicy, HyperActorCriticPolicy):
    """``HyperActorCriticPolicy`` whose encoder carries its GRU state (``metazoo.recurrent``): RNN-HN with PPO."""


class RecurrentTaskEncoder(RecurrentFeatures):
    """RNN-HN's encoder: VariBAD's GRU body over the trial's transitions, then a linear + tanh task embedding.

    Returns ``[s | e]``, e in (-1, 1)^25 (the original policy's ``latent_encoder``, a linear layer and its
    tanh activation); trained by the RL loss through the hypernetwork. At step t the GRU reads the
    transition before s_t (a zero row at the trial's first step), so h_t summarises the trial so far.
    Reads a ``CarryLayout`` observation (a one-row window, ``slots`` hidden states) or a sequence batch.
    """

    def __init__(self, observation_space: gym.spaces.Box, *, spec: EnvSpec, embed_dim: int = 25,
                 hidden_size: int = 128, slots: int = 2) -> None:
        super().__init__(observation_space, layout=CarryLayout.of(spec, 1, slots, hidden_size),
                         features_dim=spec.obs_dim + embed_dim)
        self.rnn = TransitionGRU(spec, hidden_size=hidden_size)
        self.embed = nn.Linear(hidden_size, embed_dim)

    @property
    def gru(self) -> nn.GRU:  # type: ignore[override]
        return self.rnn.gru

    def inputs(self, state: torch.Tensor, prev: torch.Tensor) -> torch.Tensor:
        return self.rnn.embed(prev)

    def readout(self, hidden: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        return torch.cat([state, torch.tanh(self.embed(hidden))], dim=1)
