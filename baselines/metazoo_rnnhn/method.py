"""RNN-HN as a metazoo method: a GRU task encoder trained end to end by the RL loss feeds a hypernetwork
that generates the actor and the critic, whose base networks see the state only."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from metazoo.interfaces import AgentInfo, Method
from metazoo.recurrent import CarryLayout, CarryLink, CarryObservation, SequenceReplayBuffer, SequenceRolloutBuffer
from metazoo_rnnhn.config import RNNHNConfig
from metazoo_rnnhn.networks import (
    RecurrentHyperPPOPolicy,
    RecurrentHyperSACPolicy,
    RecurrentTaskEncoder,
    hyper_kwargs,
)

#: Hidden-state slots of the observation: the actor's encoder and the critic's (SAC).
SLOTS = 2


class RNNHN(Method):
    """RNN-HN (Beck et al., 2022): recurrent encoder -> 25-d embedding -> hypernetwork -> base actor / critic.

    The encoders' GRU states are carried through the trial while acting and unrolled over chunks of
    trials when learning (``metazoo.recurrent``: SAC samples them, PPO cuts its rollouts into them).
    """

    name = "rnn-hn"
    config_model = RNNHNConfig
    config: RNNHNConfig

    @property
    def layout(self) -> CarryLayout:
        return CarryLayout.of(self.spec, 1, SLOTS, self.config.hidden_size)

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        c = self.config
        return CarryObservation(venv, self.spec, length=1, slots=SLOTS, hidden=c.hidden_size, reset_on="trial")

    def agent_kwargs(self, agent: AgentInfo) -> dict[str, dict[str, Any]]:
        c = self.config
        kwargs = hyper_kwargs(agent.on_policy, self.spec.obs_dim, c.hyper_layers)
        kwargs["policy_kwargs"].update(
            features_extractor_class=RecurrentTaskEncoder,
            features_extractor_kwargs={"spec": self.spec, "embed_dim": c.task_embed_dim, "hidden_size": c.hidden_size,
                                       "slots": SLOTS},
        )
        if agent.on_policy:  # one encoder for policy and value, unrolled over pieces of the rollout
            kwargs["algo_kwargs"].update(policy=RecurrentHyperPPOPolicy, rollout_buffer_class=SequenceRolloutBuffer,
                                         rollout_buffer_kwargs={"layout": self.layout,
                                                                "chunk_length": c.sequence_length})
        else:  # actor and critic each train their own encoder, over sampled chunks of trials
            kwargs["algo_kwargs"].update(policy=RecurrentHyperSACPolicy, replay_buffer_class=SequenceReplayBuffer,
                                         replay_buffer_kwargs={"layout": self.layout, "chunk_length": c.sequence_length,
                                                               "burn_in": c.burn_in})
        return kwargs

    def callbacks(self) -> list[BaseCallback]:
        return [CarryLink()]
