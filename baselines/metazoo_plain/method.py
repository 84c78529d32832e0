"""Plain PPO / SAC: the baseline rows of every table, as a method like any other."""

from __future__ import annotations

from stable_baselines3.common.vec_env import VecEnv

from metazoo.interfaces import Method
from metazoo_plain.config import PlainConfig


class Plain(Method):
    """No meta-learning: the agent learns on the raw state of the multi-task env."""

    name = "none"
    config_model = PlainConfig

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return venv
