"""RMF-RL as a metazoo method: windowed observations read by separate recurrent actor and critic encoders."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecEnv

from metazoo.interfaces import AgentInfo, EnvSpec, Method
from metazoo.sequences import WindowLayout, WindowObservation, WindowReplayBuffer, WindowSACPolicy
from metazoo_rmf.config import RMFConfig
from metazoo_rmf.networks import RecurrentExtractor


class RMF(Method):
    """RMF-RL (Ni et al., 2022): recurrent model-free RL with separate GRUs for actor and critic.

    Each network unrolls its own GRU over the current trial's last ``window_length`` transitions from
    a zero hidden state and is trained end to end by its own RL loss (SAC: actor / critic losses; PPO:
    policy / value losses, the embeddings recomputed in every epoch).
    """

    name = "rmf"
    config_model = RMFConfig
    config: RMFConfig

    def __init__(self, config: RMFConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        self.layout = WindowLayout.of(spec, config.window_length)

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return WindowObservation(venv, self.spec, length=self.config.window_length, reset_on="trial")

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
            return {"policy_kwargs": policy_kwargs, "algo_kwargs": {}}
        return {"policy_kwargs": policy_kwargs,
                "algo_kwargs": {"policy": WindowSACPolicy, "replay_buffer_class": WindowReplayBuffer,
                                "replay_buffer_kwargs": {"layout": self.layout}}}
