"""VI-HN as a metazoo method: VariBAD's encoder, trained by its ELBO only, gives a belief that is standardised by
running statistics and embedded (linear + tanh, 25-d) by the hypernetwork, which turns it into the actor and the
critic; the base networks see the state only."""

from __future__ import annotations

from typing import Any

from metazoo_rnnhn.networks import hyper_kwargs
from metazoo_varibad.method import VariBAD
from metazoo_varibad.normalise import BeliefNormalizer
from stable_baselines3.common.vec_env import VecEnv

from metazoo.errors import ConfigError
from metazoo.interfaces import AgentInfo
from metazoo_vihn.config import VIHNConfig


class VIHN(VariBAD):
    """VI-HN (Beck et al., 2022): VariBAD's belief (detached, normalised) -> tanh embedding -> hypernetwork."""

    name = "vi-hn"
    config_model = VIHNConfig
    config: VIHNConfig

    def agent_kwargs(self, agent: AgentInfo) -> dict[str, dict[str, Any]]:
        kwargs = super().agent_kwargs(agent)
        hyper = hyper_kwargs(agent.on_policy, self.spec.obs_dim, [self.config.task_embed_dim,
                                                                  *self.config.hyper_layers])
        kwargs.setdefault("algo_kwargs", {}).update(hyper["algo_kwargs"])
        if self.clock_input and not agent.on_policy:
            raise ConfigError("method.blind_input=clock works with PPO only (SAC's replay buffer re-encodes "
                              "the beliefs it stores); use --agent ppo or method.blind_input=zeros")
        reads_column = self.config.task_aware or self.clock_input
        kwargs["policy_kwargs"] = {**hyper["policy_kwargs"], "features_extractor_class": BeliefNormalizer,
                                   "features_extractor_kwargs": {"state_dim": self.spec.obs_dim,
                                                                 "task_aware": reads_column}}
        return kwargs

    @property
    def clock_input(self) -> bool:
        """Whether the policy's belief columns hold the trial's clock (the ``blind_input=clock`` probe)."""
        return not self.config.task_aware and self.config.blind_input == "clock"

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        wrapped = super().wrap_env(venv, training=training)
        if self.clock_input:
            wrapped.clock = self.trial_length
        return wrapped
