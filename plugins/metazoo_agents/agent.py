"""PPO and SAC as metazoo agents: thin adapters over stable-baselines3's algorithms."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from metazoo.interfaces import Agent
from metazoo_agents.config import PPOConfig, SACConfig, SB3Config

ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
COMMON_FIELDS = {"n_envs", "net_arch", "activation", "adam_impl", "save_replay_buffer"}


class SB3Agent(Agent):
    """An SB3 algorithm behind the Agent interface. Subclasses name the algorithm and its config."""

    algorithm: ClassVar[type[BaseAlgorithm]]
    config: SB3Config

    def __init__(self, config: SB3Config, env: VecEnv, *, seed: int,
                 policy_kwargs: Mapping[str, Any] | None = None,
                 algo_kwargs: Mapping[str, Any] | None = None, logdir: str | None = None) -> None:
        self.config = config
        kwargs = dict(algo_kwargs or {})
        policy = kwargs.pop("policy", "MlpPolicy")
        net = {"net_arch": list(config.net_arch), "activation_fn": ACTIVATIONS[config.activation]}
        net.update(policy_kwargs or {})
        if config.adam_impl != "default":
            net["optimizer_kwargs"] = {**net.get("optimizer_kwargs", {}), config.adam_impl: True}
        settings = {k: v for k, v in config.model_dump().items() if k not in COMMON_FIELDS}
        self.model = self.algorithm(
            policy, env, seed=seed, policy_kwargs=net, tensorboard_log=logdir, verbose=0,
            device="cpu", **settings, **kwargs,
        )

    @property
    def num_timesteps(self) -> int:
        return int(self.model.num_timesteps)

    def learn(self, steps: int, callbacks: Sequence[BaseCallback] = ()) -> None:
        if steps <= 0:
            return
        self.model.learn(steps, callback=CallbackList(list(callbacks)), reset_num_timesteps=False,
                         tb_log_name="agent")

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)

    def save(self, path: str) -> None:
        self.model.save(os.path.join(path, "agent.zip"))
        if isinstance(self.model, OffPolicyAlgorithm) and getattr(self.config, "save_replay_buffer", False):
            self.model.save_replay_buffer(os.path.join(path, "replay_buffer.pkl"))

    def load(self, path: str) -> None:
        env = self.model.get_env()
        logdir = self.model.tensorboard_log
        self.model = self.algorithm.load(os.path.join(path, "agent.zip"), env=env, device="cpu",
                                         tensorboard_log=logdir)
        buffer = os.path.join(path, "replay_buffer.pkl")
        if isinstance(self.model, OffPolicyAlgorithm) and os.path.exists(buffer):
            self.model.load_replay_buffer(buffer)


class PPOAgent(SB3Agent):
    """PPO (stable-baselines3). On-policy; discrete or continuous actions."""

    name = "ppo"
    config_model = PPOConfig
    algorithm = PPO
    on_policy = True
    action_kinds = ("discrete", "continuous")


class SACAgent(SB3Agent):
    """SAC (stable-baselines3). Off-policy; continuous actions only."""

    name = "sac"
    config_model = SACConfig
    algorithm = SAC
    on_policy = False
    action_kinds = ("continuous",)
