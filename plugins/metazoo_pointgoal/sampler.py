"""Point-goal task samplers: goals on the unit half circle, test angles disjoint from the training ones.

Goals are at angle theta on the unit circle, ``(cos theta, sin theta)``. ``train`` has 21 goals every
9 degrees over the upper half circle [0, 180]; ``test`` the 20 angles half-way between them (an
interpolation test: no test angle is a training angle); ``extrapolation`` 10 goals below the
horizontal, 9 to 45 degrees outside either end of the training arc.
"""

from __future__ import annotations

import math

from metazoo.interfaces import ActionKind, Task, TaskDistribution, TaskEnv, TaskSampler, TaskSets
from metazoo_pointgoal.config import PointGoalConfig, PointGoalSparseConfig
from metazoo_pointgoal.envs import PointGoalEnv

STEP_DEGREES = 9.0
TRAIN_ANGLES = tuple(i * STEP_DEGREES for i in range(21))
TEST_ANGLES = tuple((i + 0.5) * STEP_DEGREES for i in range(20))
EXTRAPOLATION_ANGLES = tuple(a for k in range(1, 6) for a in (-k * STEP_DEGREES, 180.0 + k * STEP_DEGREES))


def goal_task(family: str, degrees: float) -> Task:
    """The task whose goal is on the unit circle at ``degrees``."""
    theta = math.radians(degrees)
    return Task.of(family, goal_x=round(math.cos(theta), 6), goal_y=round(math.sin(theta), 6))


def goal_set(family: str, name: str, angles: tuple[float, ...]) -> TaskDistribution:
    return TaskDistribution(name=name, tasks=tuple(goal_task(family, a) for a in angles))


class PointGoalSampler(TaskSampler):
    """2-D point robot to a hidden goal on the unit half circle (PEARL, VariBAD); dense reward; 20 steps."""

    name = "point-goal"
    config_model = PointGoalConfig
    action_kinds = ("continuous",)
    config: PointGoalConfig

    @property
    def horizon(self) -> int:
        return self.config.horizon

    def task_sets(self) -> TaskSets:
        return {
            "train": (goal_set(self.name, "train", TRAIN_ANGLES),),
            "test": (goal_set(self.name, "test", TEST_ANGLES),),
            "extrapolation": (goal_set(self.name, "extrapolation", EXTRAPOLATION_ANGLES),),
        }

    def make_env(self, action_kind: ActionKind) -> TaskEnv:
        return PointGoalEnv(max_speed=self.config.max_speed)


class PointGoalSparseSampler(PointGoalSampler):
    """The point robot with PEARL's sparse reward (1 - distance within 0.2 of the goal, else 0); 20 steps."""

    name = "point-goal-sparse"
    config_model = PointGoalSparseConfig
    config: PointGoalSparseConfig

    def make_env(self, action_kind: ActionKind) -> TaskEnv:
        return PointGoalEnv(max_speed=self.config.max_speed, goal_radius=self.config.goal_radius)
