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
    Constants, bounds, observation and start states are gymnasium's; the step integrates the
    classic cart-pole equations (Barto et al., 1983) with the force the action asks for.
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

    def force_of(self, action) -> float:
        if self.action_kind == "continuous":
            return float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0)) * self.push_force
        return self.push_force if int(action) == 1 else -self.push_force

    def step(self, action):
        x, x_dot, theta, theta_dot = self.state
        force = self.force_of(action)
        cos, sin = np.cos(theta), np.sin(theta)
        temp = (force + self.polemass_length * theta_dot**2 * sin) / self.total_mass
        theta_acc = (self.gravity * sin - cos * temp) / (
            self.length * (4.0 / 3.0 - self.masspole * cos**2 / self.total_mass)
        )
        x_acc = temp - self.polemass_length * theta_acc * cos / self.total_mass
        x, x_dot = x + self.tau * x_dot, x_dot + self.tau * x_acc
        theta, theta_dot = theta + self.tau * theta_dot, theta_dot + self.tau * theta_acc
        self.state = np.array([x, x_dot, theta, theta_dot], dtype=np.float64)
        terminated = bool(abs(x) > self.x_threshold or abs(theta) > self.theta_threshold_radians)
        reward = self.failure_reward if terminated else 1.0
        if self.render_mode == "human":
            self.render()
        return np.array(self.state, dtype=np.float32), float(reward), terminated, False, {}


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
