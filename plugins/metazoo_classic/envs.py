"""The classic-control envs with switchable dynamics, built on gymnasium's own implementations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from gymnasium.envs.classic_control.pendulum import PendulumEnv

from metazoo.interfaces import ActionKind, Task, TaskEnv


class VariedCartPole(CartPoleEnv, TaskEnv):
    """CartPole whose push force and pole half-length follow the task.

    With ``action_kind="continuous"`` the action is a force in [-1, 1] times the task's push force,
    so that SAC runs on it; the discrete action is gymnasium's {0: left, 1: right} at full force.
    """

    def __init__(self, action_kind: ActionKind = "discrete", failure_reward: float = 0.0) -> None:
        super().__init__()
        self.action_kind = action_kind
        self.failure_reward = failure_reward
        self.push_force = self.force_mag
        if action_kind == "continuous":
            self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def set_task(self, task: Task) -> None:
        values = task.values
        self.push_force = float(values["force"])
        self.length = float(values["length"])
        # Derived quantities gymnasium caches at construction time.
        self.total_mass = self.masspole + self.masscart
        self.polemass_length = self.masspole * self.length
        self.task = task

    def step(self, action):
        if self.action_kind == "continuous":
            a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
            self.force_mag = abs(a) * self.push_force
            obs, reward, terminated, truncated, info = super().step(1 if a >= 0 else 0)
        else:
            self.force_mag = self.push_force
            obs, reward, terminated, truncated, info = super().step(int(action))
        if terminated:
            reward = self.failure_reward
        return obs, float(reward), terminated, truncated, info


class VariedPendulum(PendulumEnv, TaskEnv):
    """Pendulum whose mass and length follow the task; optionally every episode starts hanging down."""

    def __init__(self, start: str = "anywhere") -> None:
        super().__init__()
        self.start = start

    def set_task(self, task: Task) -> None:
        values = task.values
        self.m = float(values["mass"])
        self.l = float(values["length"])
        self.task = task

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        if self.start == "bottom":
            noise = self.np_random.uniform(-0.05, 0.05, size=2)
            self.state = np.array([np.pi + noise[0], noise[1]])
            obs = self._get_obs()
        return obs, info
