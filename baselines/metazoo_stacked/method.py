"""Stacked: the policy sees the state and the last K transitions, flattened (Lee et al., 2020)."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecEnv

from metazoo.interfaces import AgentInfo, EnvSpec, Method
from metazoo.sequences import WindowLayout, WindowObservation, WindowReplayBuffer
from metazoo_stacked.config import StackedConfig
from metazoo_stacked.networks import StackedExtractor


class Stacked(Method):
    """Stacked (Lee et al., 2020): the policy sees the state and the last K transitions, flattened.

    Observation: ``[s_t | (s, a, r, s') of the last K steps | mask]``, the window emptied per episode.
    """

    name = "stacked"
    config_model = StackedConfig
    config: StackedConfig

    def __init__(self, config: StackedConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        self.layout = WindowLayout.of(spec, config.history_length)

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return WindowObservation(venv, self.spec, length=self.config.history_length, reset_on=self.config.reset_on)

    def agent_kwargs(self, agent: AgentInfo) -> dict[str, dict[str, Any]]:
        policy_kwargs: dict[str, Any] = {
            "features_extractor_class": StackedExtractor,
            "features_extractor_kwargs": {"layout": self.layout, "include_mask": self.config.include_mask},
        }
        if agent.on_policy:
            return {"policy_kwargs": policy_kwargs, "algo_kwargs": {}}
        # Off-policy: windows are rebuilt at sample time, so replay memory per transition does not grow with K.
        return {"policy_kwargs": policy_kwargs,
                "algo_kwargs": {"replay_buffer_class": WindowReplayBuffer,
                                "replay_buffer_kwargs": {"layout": self.layout}}}
