"""The goal-1d family: move a point along a line to a goal the policy never observes.

The goal is the task. The observation is only the position, so a policy must infer the goal
from the rewards it received (the history), which is what a meta-RL method is for.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from pydantic import Field

from metazoo import ComponentConfig, Task, TaskDistribution, TaskEnv, TaskSampler


class GoalConfig(ComponentConfig):
    """A point on [-1, 1] moved by velocity commands; the goal position is hidden."""

    horizon: int = Field(20, gt=1, description="Steps per episode.")
    step_size: float = Field(0.15, gt=0, description="Largest move per step.")


class GoalEnv(TaskEnv):
    """Position x in [-1, 1]; reward -|x - goal|; continuous velocity in [-1, 1] or {left, stay, right}."""

    def __init__(self, action_kind: str, step_size: float) -> None:
        self.action_kind = action_kind
        self.step_size = step_size
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        if action_kind == "discrete":
            self.action_space = gym.spaces.Discrete(3)
        else:
            self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.goal = 0.0
        self.x = 0.0

    def set_task(self, task: Task) -> None:
        self.goal = float(task.values["goal"])
        self.task = task

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-0.05, 0.05))
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action):
        if self.action_kind == "discrete":
            velocity = float(int(action) - 1)
        else:
            velocity = float(np.clip(np.asarray(action).reshape(-1)[0], -1.0, 1.0))
        self.x = float(np.clip(self.x + self.step_size * velocity, -1.0, 1.0))
        reward = -abs(self.x - self.goal)
        return np.array([self.x], dtype=np.float32), reward, False, False, {}


class GoalOneD(TaskSampler):
    """Reach a hidden goal on a line; train goals in [-0.5, 0.5], test goals beyond."""

    name = "goal-1d"
    config_model = GoalConfig
    action_kinds = ("continuous", "discrete")
    config: GoalConfig

    @property
    def horizon(self) -> int:
        return self.config.horizon

    def task_sets(self):
        def env(name: str, *goals: float) -> TaskDistribution:
            return TaskDistribution.product(name, self.name, goal=goals)

        return {
            "train": (env("train", -0.5, -0.25, 0.0, 0.25, 0.5),),
            "moderate": (env("goal=-0.65", -0.65), env("goal=0.65", 0.65)),
            "extreme": (env("goal=-0.9", -0.9), env("goal=0.9", 0.9)),
        }

    def make_env(self, action_kind: str) -> TaskEnv:
        return GoalEnv(action_kind, self.config.step_size)
