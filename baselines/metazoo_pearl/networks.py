"""PEARL's networks: the product-of-Gaussians context encoder and the SB3 policies that share it.

One ``PosteriorEncoder`` per policy, owned by the policy. Every features extractor the policy builds
(SAC: actor, critic, critic target; PPO: policy and value) reads the window through it, without owning
it, and returns ``[s | z]`` with z ~ q(z | c) by reparameterisation. The actor's z is detached; the
critic's (value function's) z carries the gradient of the critic loss plus ``kl_weight`` x KL to the
prior, which ``_add_to_backward`` adds in the same backward pass: the encoder is trained by exactly
``critic_loss + kl_weight * KL`` through the critic's optimiser, as in PEARL, without touching SB3's losses.
With PPO, z's noise is derived from the observation (``observation_noise``), so PPO's probability ratio
compares the same z before and after an update.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.sac.policies import Actor
from torch import nn
from torch.nn import functional as F

from metazoo.sequences import SharedRows, WindowLayout, WindowSACPolicy, parameter_versions, shared_rows
from metazoo_pearl.buffer import task_contexts

_LOW32 = 0xFFFFFFFF


def _mix32(h: torch.Tensor) -> torch.Tensor:
    """A 32-bit integer hash (Mueller's ``0x45d9f3b`` mixer) on int64 tensors holding values below 2^32;
    products stay below 2^59, so nothing overflows."""
    h = (((h >> 16) ^ h) * 0x45D9F3B) & _LOW32
    h = (((h >> 16) ^ h) * 0x45D9F3B) & _LOW32
    return (h >> 16) ^ h


def observation_noise(observations: torch.Tensor, dim: int, salt: torch.Tensor) -> torch.Tensor:
    """Standard normal noise (B, dim) that is a fixed function of each observation's float32 bits and ``salt``.

    The same observation always gets the same noise, in any batch, so a z drawn from it when acting is drawn
    again, exactly, whenever that observation is evaluated later; distinct observations get independent-looking
    draws. Bits are hashed per column, summed, hashed again, then turned into Gaussians by Box-Muller.
    """
    bits = observations.detach().float().contiguous().view(torch.int32).long() & _LOW32
    columns = torch.arange(bits.shape[1], device=bits.device)
    row = _mix32(_mix32(bits ^ _mix32(columns + salt)).sum(dim=1) & _LOW32)
    draws = _mix32(row[:, None] ^ _mix32(torch.arange(2 * dim, device=bits.device) + salt + bits.shape[1]))
    uniform = (draws.double() + 0.5) / 2.0**32
    u1, u2 = uniform[:, :dim], uniform[:, dim:]
    return (torch.sqrt(-2.0 * torch.log(u1)) * torch.cos(2.0 * torch.pi * u2)).to(observations.dtype)


class PosteriorEncoder(nn.Module):
    """q(z | c) = prod_n N(mu_n, var_n): an MLP maps each context row to one Gaussian factor.

    The product of the valid rows' factors is Gaussian with precision ``sum_n 1 / var_n`` and mean
    ``var * sum_n mu_n / var_n``; an empty context gives the prior N(0, I) (PEARL, Eq. 4 and App. A).
    ``noise_salt`` (drawn from torch's seeded generator, saved with the weights) keys ``observation_noise``.
    """

    def __init__(self, *, input_dim: int, latent_dim: int, hidden: list[int], min_variance: float = 1e-7) -> None:
        super().__init__()
        self.input_dim = input_dim
        self.latent_dim = latent_dim
        self.min_variance = min_variance
        self.net = nn.Sequential(*create_mlp(input_dim, 2 * latent_dim, list(hidden), nn.ReLU))
        self.register_buffer("noise_salt", torch.randint(0, 2**31, ()))
        # (source, versions, whether its graph is still free for a caller, (mean, variance)); see ``kept``.
        self._kept: tuple[object, tuple[Any, ...], bool, tuple[torch.Tensor, torch.Tensor]] | None = None
        self._kept_noise: tuple[torch.Tensor, tuple[int, int], torch.Tensor] | None = None
        # (source, its version, detached (mean, variance)) from before the last optimiser step; see ``stepped``.
        self._before_step: tuple[object, int, tuple[torch.Tensor, torch.Tensor]] | None = None

    def factors(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-row means and variances, each (..., latent_dim); variances by softplus, clamped."""
        params = self.net(rows[..., : self.input_dim])
        mu, raw = params.split(self.latent_dim, dim=-1)
        return mu, F.softplus(raw.contiguous()).clamp(min=self.min_variance)  # contiguous: the vectorised kernel

    @staticmethod
    def product(mu_n: torch.Tensor, var_n: torch.Tensor, masks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, variance) (..., K, latent_dim) of the products of the factors (..., N, latent_dim) that each of
        the K masks (..., K, N) marks; the prior N(0, I) for an all-zero mask. The sums over N are products
        with the masks, so unmarked rows weigh exactly 0."""
        inv = 1.0 / var_n
        precision = masks @ inv
        has_context = masks.sum(dim=-1, keepdim=True) > 0
        var = torch.where(has_context, 1.0 / precision.clamp(min=1e-12), torch.ones_like(precision))
        mean = torch.where(has_context, var * (masks @ (mu_n * inv)), torch.zeros_like(precision))
        return mean, var

    def forward(self, window: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, variance) of q(z | c), each (B, latent_dim), for windows (B, H, D) and masks (B, H)."""
        mean, var = self.product(*self.factors(window), mask.unsqueeze(-2))
        return mean.squeeze(-2), var.squeeze(-2)

    def shared(self, rows: SharedRows) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, variance) (2, B, latent_dim) of the windows of s and of s' of a sampled batch, from one pass
        of the MLP over the rows they share."""
        mean, var = self.product(*self.factors(rows.rows), rows.masks.transpose(0, 1))
        return mean.transpose(0, 1), var.transpose(0, 1)

    def kept(self, source: object, compute: Callable[[], tuple[torch.Tensor, torch.Tensor]], *,
             graph: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """``compute()``, kept for the next calls with the same ``source`` while neither it nor a weight changes.

        The networks of a policy read one batch through this encoder several times with the same weights:
        SAC's actor and critic read s, its actor and critic target read s' (one ``SharedRows`` for both), PPO's
        policy and value function read each minibatch. The first call computes with grad whenever grad is on,
        and the graph goes to the first caller that asks for it (``graph=True``); one graph serves one backward,
        so a later caller asking for a graph gets a new pass. A change is seen from version counters (of the
        weights, and of ``source`` if it is a tensor), which fused Adam does not bump: whoever steps an optimiser
        over the encoder calls ``forget`` or ``stepped`` after each step (the policies hook one to their
        optimisers).
        """
        source_version = getattr(source, "_version", 0)
        before = self._before_step
        if not graph and before is not None and before[0] is source and before[1] == source_version:
            return before[2]
        versions = (parameter_versions(self), source_version)
        kept = self._kept
        if kept is not None and kept[0] is source and kept[1] == versions and (not graph or kept[2]):
            if graph:
                self._kept = (*kept[:2], False, kept[3])  # its graph is taken
            return kept[3]
        result = compute()
        self._kept = (source, versions, torch.is_grad_enabled() and not graph, result)
        self._before_step = None
        return result

    def noise_of(self, observations: torch.Tensor) -> torch.Tensor:
        """``observation_noise`` of a batch under this encoder's salt, kept for the next call with the same
        batch (PPO's policy and value function read each batch, and the hash is a good part of their cost)."""
        key = (observations._version, self.noise_salt._version)
        kept = self._kept_noise
        if kept is not None and kept[0] is observations and kept[1] == key:
            return kept[2]
        noise = observation_noise(observations, self.latent_dim, self.noise_salt)
        self._kept_noise = (observations, key, noise)
        return noise

    def forget(self, *_: Any) -> None:
        """Drop the result kept by ``kept`` (the weights changed); any arguments are ignored, so that it serves as
        an optimiser's step hook."""
        self._kept = None
        self._before_step = None

    def stepped(self, *_: Any) -> None:
        """An optimiser's step hook that keeps the batch's posteriors from before the step for the batch's later
        reads without a graph, and drops them for everything else (``forget``).

        SAC's actor loss evaluates Q(s, pi(s)) after the critic's step: with this hook its z comes from the
        posterior inferred before that step, as oyster's ``min_q_new_actions`` reuses the ``task_z`` of the
        update, and the encoder does not run again over the batch. A read with a graph, or of another batch,
        computes anew."""
        kept = self._kept
        self.forget()
        if kept is not None:
            source, versions, _, (mean, var) = kept
            self._before_step = (source, versions[1], (mean.detach(), var.detach()))

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        # a batch's posteriors (and graph) never travel
        return {**state, "_kept": None, "_kept_noise": None, "_before_step": None}


def kl_to_prior(mean: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, var) || N(0, I)) per row, summed over latent dimensions."""
    return 0.5 * (var + mean.pow(2) - 1.0 - var.log()).sum(dim=-1)


class _AddToBackward(torch.autograd.Function):
    """Identity on ``x``; in the backward pass, ``penalty`` (a scalar) receives gradient 1.

    Any loss computed from the output thus has the gradient of ``loss + penalty`` w.r.t. whatever
    ``penalty`` depends on, while its value (and SB3's logged losses) stay unchanged.
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, penalty: torch.Tensor) -> torch.Tensor:
        return x.clone()

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return grad, grad.new_ones(())


def _add_to_backward(x: torch.Tensor, penalty: torch.Tensor) -> torch.Tensor:
    return _AddToBackward.apply(x, penalty)


class PearlExtractor(BaseFeaturesExtractor):
    """``[s | window | mask]`` -> ``[s | z]``, z ~ q(z | c) by reparameterisation, z = mean + sqrt(var) * eps.

    ``detach=True`` (the actor's extractor): z carries no gradient. Otherwise (the critic's) the
    critic loss trains the encoder, and ``kl_weight`` x mean KL(q(z|c) || N(0, I)) joins its gradient.
    ``reproducible=True`` (PPO): eps is ``observation_noise`` of the observation instead of a fresh draw, so
    the z an action was taken with is the z its log-probability is evaluated with later (PPO's ratio is 1
    before the first update), and the policy and the value function share one sample per observation.
    The encoder is held as a plain attribute, not a submodule: it belongs to the policy, and SAC's
    Polyak update must not average it with itself.
    """

    def __init__(self, observation_space: gym.spaces.Box, *, layout: WindowLayout, encoder: PosteriorEncoder,
                 kl_weight: float, detach: bool = False, reproducible: bool = False) -> None:
        super().__init__(observation_space, features_dim=layout.obs_dim + encoder.latent_dim)
        self.layout = layout
        object.__setattr__(self, "encoder", encoder)
        self.kl_weight = kl_weight
        self.detach = detach
        self.reproducible = reproducible

    def posterior(self, observations: torch.Tensor, graph: bool | None = None) -> tuple[
        torch.Tensor, torch.Tensor, torch.Tensor
    ]:
        """(state, mean, variance) of a batch of windowed observations, kept by the encoder for the policy's
        other networks (``PosteriorEncoder.kept``; ``graph``: whether the caller backpropagates through it,
        by default whenever grad is on); from the rows the batch shares with its partner (s or s') when the
        replay buffer sampled it with them (``shared_rows``); from each trial's context when the batch was
        sampled trial by trial (``task_contexts``: one posterior per context, shared by s and s')."""
        graph = torch.is_grad_enabled() if graph is None else graph
        state, window, mask = self.layout.split(observations)
        contexts = task_contexts(observations)
        if contexts is not None:
            mean, var = self.encoder.kept(contexts, lambda: self.encoder(contexts.rows, contexts.mask), graph=graph)
            return state, mean[contexts.group], var[contexts.group]
        found = shared_rows(observations)
        if found is None:
            mean, var = self.encoder.kept(observations, lambda: self.encoder(window, mask), graph=graph)
            return state, mean, var
        shared, which = found
        mean, var = self.encoder.kept(shared, lambda: self.encoder.shared(shared), graph=graph)
        return state, mean[which], var[which]

    def noise(self, observations: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        """The eps of z = mean + sqrt(var) * eps for each observation."""
        if self.reproducible:
            return self.encoder.noise_of(observations)
        return torch.randn_like(mean)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        grad = torch.is_grad_enabled() and not self.detach
        state, mean, var = self.posterior(observations, graph=grad)  # with grad whenever it is on: for the critic
        if not grad:
            mean, var = mean.detach(), var.detach()
        with torch.set_grad_enabled(grad):
            features = torch.cat([state, mean + var.sqrt() * self.noise(observations, mean)], dim=1)
        if grad and self.kl_weight > 0:
            features = _add_to_backward(features, self.kl_weight * self.kl(observations, mean, var))
        return features

    @staticmethod
    def kl(observations: torch.Tensor, mean: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
        """The KL term of a batch: the mean over its samples of KL(q(z|c) || N(0, I)), each with its own context;
        for a batch sampled trial by trial, the sum over its contexts, as oyster sums it over its meta-batch."""
        per_sample = kl_to_prior(mean, var)
        contexts = task_contexts(observations)
        return per_sample.mean() if contexts is None else (per_sample * contexts.kl_share).sum()


class _SharedEncoderPolicy:
    """Mixin for SB3 policies: builds the policy's ``context_encoder`` once and hands it to every extractor."""

    context_encoder_kwargs: dict[str, Any]
    context_encoder: PosteriorEncoder

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        if "context_encoder" not in self._modules:  # type: ignore[attr-defined]
            self.context_encoder = PosteriorEncoder(**self.context_encoder_kwargs)
        return self.features_extractor_class(  # type: ignore[attr-defined]
            self.observation_space, encoder=self.context_encoder, **self.features_extractor_kwargs,  # type: ignore[attr-defined]
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        data["context_encoder_kwargs"] = self.context_encoder_kwargs
        return data


class PearlSACPolicy(_SharedEncoderPolicy, WindowSACPolicy):
    """SAC's policy with PEARL's encoder: trained by the critic's optimiser, detached for the actor."""

    def __init__(self, *args: Any, context_encoder_kwargs: dict[str, Any], **kwargs: Any) -> None:
        self.context_encoder_kwargs = dict(context_encoder_kwargs)
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        actor = super().make_actor(features_extractor)
        actor.features_extractor.detach = True
        return actor

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        params = list(self.critic.parameters()) + list(self.context_encoder.parameters())
        self.critic.optimizer = self.optimizer_class(params, lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic.optimizer.register_step_post_hook(self.context_encoder.stepped)


class PearlPPOPolicy(_SharedEncoderPolicy, ActorCriticPolicy):
    """PPO's policy with PEARL's encoder: trained by the value loss (plus the KL), detached for the policy;
    z's noise is a function of the observation (``PearlExtractor.reproducible``)."""

    def __init__(self, *args: Any, context_encoder_kwargs: dict[str, Any], **kwargs: Any) -> None:
        self.context_encoder_kwargs = dict(context_encoder_kwargs)
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)
        self.pi_features_extractor.detach = True
        self.pi_features_extractor.reproducible = self.vf_features_extractor.reproducible = True
        self.optimizer.register_step_post_hook(self.context_encoder.forget)
