"""RMF-RL as a metazoo method: separate recurrent actor and critic encoders over the trial's history."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from metazoo.interfaces import AgentInfo, EnvSpec, Method
from metazoo.recurrent import (
    CarryLayout,
    CarryLink,
    CarryObservation,
    RecurrentActorCriticPolicy,
    RecurrentSACPolicy,
    SequenceReplayBuffer,
    SequenceRolloutBuffer,
)
from metazoo_rmf.config import RMFConfig
from metazoo_rmf.networks import RecurrentExtractor

#: Hidden-state slots of the observation: the actor's GRU and the critic's.
SLOTS = 2


class RMF(Method):
    """RMF-RL (Ni et al., 2022): recurrent model-free RL with separate GRUs for actor and critic.

    Each network's GRU state is carried step by step through the trial while acting and unrolled over
    chunks of trials when learning (``metazoo.recurrent``: SAC samples them from its replay buffer, PPO
    cuts its rollouts into them). Each GRU is trained end to end by its own network's RL loss.
    """

    name = "rmf"
    config_model = RMFConfig
    config: RMFConfig

    def __init__(self, config: RMFConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        self.layout = CarryLayout.of(spec, 1, SLOTS, config.hidden_size)

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        c = self.config
        return CarryObservation(venv, self.spec, length=1, slots=SLOTS, hidden=c.hidden_size, reset_on="trial")

    def agent_kwargs(self, agent: AgentInfo) -> dict[str, dict[str, Any]]:
        c = self.config
        policy_kwargs: dict[str, Any] = {
            "features_extractor_class": RecurrentExtractor,
            "features_extractor_kwargs": {"layout": self.layout, "hidden_size": c.hidden_size,
                                          "action_embedding": c.action_embedding,
                                          "reward_embedding": c.reward_embedding, "obs_embedding": c.obs_embedding},
            "share_features_extractor": False,
        }
        if agent.on_policy:
            return {"policy_kwargs": policy_kwargs,
                    "algo_kwargs": {"policy": RecurrentActorCriticPolicy, "rollout_buffer_class": SequenceRolloutBuffer,
                                    "rollout_buffer_kwargs": {"layout": self.layout,
                                                              "chunk_length": c.sequence_length}}}
        return {"policy_kwargs": policy_kwargs,
                "algo_kwargs": {"policy": RecurrentSACPolicy, "replay_buffer_class": SequenceReplayBuffer,
                                "replay_buffer_kwargs": {"layout": self.layout, "chunk_length": c.sequence_length,
                                                         "burn_in": c.burn_in}}}

    def callbacks(self) -> list[BaseCallback]:
        return [CarryLink()]
