"""Config models of the agents. Defaults are SB3's, with the paper's policy size (Table 11: 64)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from metazoo.config import ComponentConfig, EntropyCoefficient, LayerSizes


class SB3Config(ComponentConfig):
    """Settings every SB3 agent shares."""

    learning_rate: float = Field(3e-4, gt=0, description="Adam learning rate of actor and critic.")
    gamma: float = Field(0.99, gt=0, le=1, description="Discount factor.")
    n_envs: int = Field(1, gt=0, description="Parallel envs in the training vector env.")
    net_arch: LayerSizes = Field([64, 64], description="Hidden layer sizes of actor and critic (positive ints).")
    activation: Literal["tanh", "relu"] = Field("tanh", description="Hidden activation.")
    adam_impl: Literal["default", "foreach", "fused"] = Field(
        "fused", description="torch implementation of the policy's Adam: 'fused' (the default) and 'foreach' "
        "update all parameters in a few kernels, 'default' is torch's per-parameter loop (SB3's own choice); "
        "equal up to float rounding, fused measured 1.1x (SAC) and 1.2x (PPO) faster on Pendulum.")


class PPOConfig(SB3Config):
    """Proximal Policy Optimisation (Schulman et al., 2017), SB3's implementation."""

    n_envs: int = Field(4, gt=0, description="Parallel envs in the training vector env.")
    n_steps: int = Field(512, gt=1, description="Steps per env per rollout; the last rollout of a run is cut "
                         "to the steps left, so that PPO never exceeds its budget.")
    batch_size: int = Field(64, gt=1, description="Minibatch size.")
    n_epochs: int = Field(10, gt=0, description="Optimisation epochs per rollout.")
    gae_lambda: float = Field(0.95, ge=0, le=1, description="GAE lambda.")
    clip_range: float = Field(0.2, gt=0, description="PPO clipping parameter.")
    ent_coef: float = Field(0.0, ge=0, description="Entropy bonus coefficient.")
    vf_coef: float = Field(0.5, ge=0, description="Value loss coefficient.")
    max_grad_norm: float = Field(0.5, gt=0, description="Gradient clipping norm.")
    normalize_advantage: bool = Field(True, description="Normalise advantages per minibatch.")

    @model_validator(mode="after")
    def _batch_fits_rollout(self) -> PPOConfig:
        rollout = self.n_steps * self.n_envs
        if self.batch_size > rollout:
            raise ValueError(f"batch_size {self.batch_size} is larger than a rollout of n_steps x n_envs = "
                             f"{rollout} transitions; lower agent.batch_size or raise agent.n_steps")
        return self


class SACConfig(SB3Config):
    """Soft Actor-Critic (Haarnoja et al., 2018), SB3's implementation."""

    activation: Literal["tanh", "relu"] = Field("relu", description="Hidden activation.")
    buffer_size: int = Field(1_000_000, gt=0, description="Replay buffer capacity (transitions).")
    batch_size: int = Field(256, gt=0, description="Minibatch size.")
    learning_starts: int = Field(1000, ge=0, description="Random-action steps before learning starts.")
    tau: float = Field(0.005, gt=0, le=1, description="Target network Polyak coefficient.")
    train_freq: int = Field(1, gt=0, description="Env steps between updates.")
    gradient_steps: int = Field(1, description="Gradient steps per update (-1: as many as env steps).")
    ent_coef: EntropyCoefficient = Field("auto", description="Entropy temperature: a number, 'auto' to learn "
                                         "it, or 'auto_<initial value>'.")
    save_replay_buffer: bool = Field(True, description="Checkpoint the replay buffer (needed to resume exactly).")

    @model_validator(mode="after")
    def _batch_fits_buffer(self) -> SACConfig:
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size {self.batch_size} is larger than the replay buffer ({self.buffer_size} "
                             "transitions); lower agent.batch_size or raise agent.buffer_size")
        return self
