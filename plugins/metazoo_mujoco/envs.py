"""HalfCheetah with switchable dynamics and direction, built on gymnasium's HalfCheetah-v5 env class.

The task sets the scale of every body mass and of every joint damping (HalfCheetah volume, CaDM's
protocol) and the running direction d (HalfCheetah direction). Both scale the model's values stored
at construction, in place on the MuJoCo model, so that no number of task changes can drift them.
"""

from __future__ import annotations

from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

from metazoo.interfaces import Task, TaskEnv


class VariedHalfCheetah(HalfCheetahEnv, TaskEnv):
    """HalfCheetah-v5 whose masses, dampings and direction follow the task.

    Task parameters (each optional, default 1): ``mass`` and ``damping`` scale
    ``model.body_mass`` and ``model.dof_damping`` from their originals; ``direction`` d gives the
    reward ``d * x_velocity - ctrl_cost * ||a||^2`` (gymnasium's forward reward weight is d).
    """

    def __init__(self, ctrl_cost: float = 0.05, reset_noise: float = 0.1) -> None:
        super().__init__(ctrl_cost_weight=ctrl_cost, reset_noise_scale=reset_noise)
        self.original_mass = self.model.body_mass.copy()
        self.original_damping = self.model.dof_damping.copy()

    def set_task(self, task: Task) -> None:
        values = task.values
        self.model.body_mass[:] = self.original_mass * float(values.get("mass", 1.0))
        self.model.dof_damping[:] = self.original_damping * float(values.get("damping", 1.0))
        self._forward_reward_weight = float(values.get("direction", 1.0))
        self.task = task
