"""The context-mean method: the policy sees the state and the mean of its recent transitions.

A permutation-invariant task context without any learning: the mean (s, a, r, s') row of the
last ``history_length`` transitions of the current trial. It is built on ``HistoryVecEnv``, the
history mechanism every metazoo method shares, so it only implements ``observe``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from pydantic import Field
from stable_baselines3.common.vec_env import VecEnv

from metazoo import ComponentConfig, EnvSpec, Method
from metazoo.envs import HistoryVecEnv


class ContextMeanConfig(ComponentConfig):
    """The history the mean is taken over."""

    history_length: int = Field(16, gt=0, description="Past transitions averaged into the context.")
    episodes_per_trial: int = Field(1, gt=0, description="Episodes per task; the history resets per trial.")


class ContextMeanObservation(HistoryVecEnv):
    """Observation ``[s_t, mean of the rows (s, a, r, s') before t]`` (zeros for an empty history)."""

    def __init__(self, venv: VecEnv, spec: EnvSpec, length: int) -> None:
        dim = spec.obs_dim + spec.transition_dim
        space = gym.spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
        super().__init__(venv, spec, length=length, reset_on="trial", observation_space=space)

    def observe(self, obs: np.ndarray) -> np.ndarray:
        window, mask = self.history.window()
        count = np.maximum(mask.sum(axis=1, keepdims=True), 1.0)
        context = window.sum(axis=1) / count
        return np.concatenate([np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), context], axis=1)


class ContextMean(Method):
    """The state plus the mean of the trial's recent transitions (a learning-free task context)."""

    name = "context-mean"
    config_model = ContextMeanConfig
    config: ContextMeanConfig

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return ContextMeanObservation(venv, self.spec, self.config.history_length)
