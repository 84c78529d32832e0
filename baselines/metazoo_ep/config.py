"""PPO-EP's config. Defaults: Zhou, Pinto and Gupta (2019), "Environment Probing Interaction Policies"
(ICLR), where stated; the rest is chosen and marked so. `configs/ep/` sets the `paper` and `cpu` budgets."""

from __future__ import annotations

from pydantic import Field

from metazoo.config import ComponentConfig


class EpConfig(ComponentConfig):
    """The probing policy, the trajectory embedding, the prediction models, and their pretraining."""

    probe_steps: int = Field(10, gt=0, description="Steps of the probing phase at the start of every episode "
                             "(Zhou et al., 2019: 10).")
    embedding_dim: int = Field(8, gt=0, description="Size of the environment embedding (Zhou et al., 2019: 8).")
    probe_hidden: list[int] = Field([32, 32], description="Hidden sizes of the probing policy (chosen).")
    embedding_hidden: list[int] = Field([32, 32], description="Hidden sizes of the embedding network (chosen).")
    model_hidden: list[int] = Field([64, 64], description="Hidden sizes of both prediction models (chosen).")
    reset_after_probe: bool = Field(True, description="Reset the env to the same task after probing, so the task "
                                    "policy gets a whole episode (the original code's epi_reset); False: the "
                                    "episode goes on from the probe's last state.")
    offline_steps: int = Field(20_000, gt=0, description="Random-policy transitions the prediction models are "
                               "trained on (chosen; the original uses a task policy's data); deducted from the budget.")
    offline_tasks: int = Field(0, ge=0, description="Training tasks used in pretraining (0: all of them).")
    probe_iterations: int = Field(300, gt=0, description="Pretraining iterations; each probes probe_batch tasks "
                                  "(those env steps are deducted from the budget too).")
    probe_batch: int = Field(8, gt=0, description="Probe trajectories (tasks) per pretraining iteration.")
    prediction_batch: int = Field(64, gt=0, description="Transitions of the probed task the prediction losses "
                                  "and the prediction-gain reward are measured on, per trajectory.")
    learning_rate: float = Field(1e-3, gt=0, description="Adam learning rate of embedding and prediction models.")
    probe_learning_rate: float = Field(1e-3, gt=0, description="Adam learning rate of the probing policy.")
    probe_init_log_std: float = Field(0.0, description="Initial log std of the Gaussian probing policy.")
    episodes_per_trial: int = Field(1, gt=0, description="Episodes per task trial; every episode is probed.")
