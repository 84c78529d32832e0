"""The 2-D point robot of PEARL (Rakelly et al., 2019) and VariBAD (Zintgraf et al., 2020), in numpy.

The robot starts at the origin; an action in [-1, 1]^2 is clipped and scaled by ``max_speed`` and added
to the position; the observation is the position. The task is the goal, which the observation never
shows: a policy learns it only from rewards.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from metazoo.interfaces import Task, TaskEnv


def goal_of(task: Task) -> np.ndarray:
    """The goal position of a point-goal task."""
    values = task.values
    return np.array([float(values["goal_x"]), float(values["goal_y"])])


#: Distances this close above the radius count as on it: positions are sums of 0.1-steps, so a point
#: 0.8 from the origin may be 0.7999999999999999, and an exact boundary hit should not depend on rounding.
ROUNDING = 1e-9


def sparse_reward(distance: float, goal_radius: float) -> float:
    """PEARL's sparse reward: ``1 - distance`` within ``goal_radius`` of the goal (boundary included), 0 outside."""
    return 1.0 - distance if distance <= goal_radius + ROUNDING else 0.0


class PointGoalEnv(TaskEnv):
    """A point moving in the plane towards a hidden goal; dense reward -||position - goal||.

    With ``goal_radius`` set, the reward is PEARL's sparse one instead (see ``sparse_reward``). The
    reward is computed at the position after the move, as in both original implementations.
    """

    metadata: dict = {"render_modes": []}

    def __init__(self, max_speed: float = 0.1, goal_radius: float | None = None) -> None:
        self.max_speed = max_speed
        self.goal_radius = goal_radius
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.x = self.y = 0.0
        self.goal_x = self.goal_y = 0.0

    def set_task(self, task: Task) -> None:
        self.goal_x, self.goal_y = goal_of(task).tolist()
        self.task = task

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.x = self.y = 0.0
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        # Python floats: a numpy call per operation would cost more than the whole step.
        ax, ay = float(action[0]), float(action[1])
        self.x += min(max(ax, -1.0), 1.0) * self.max_speed
        self.y += min(max(ay, -1.0), 1.0) * self.max_speed
        distance = math.hypot(self.x - self.goal_x, self.y - self.goal_y)
        reward = -distance if self.goal_radius is None else sparse_reward(distance, self.goal_radius)
        return np.array((self.x, self.y), dtype=np.float32), reward, False, False, {}

    @property
    def position(self) -> np.ndarray:
        return np.array((self.x, self.y))
