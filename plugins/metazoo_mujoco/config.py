"""Config model of the HalfCheetah families (volume and direction)."""

from __future__ import annotations

from pydantic import Field

from metazoo.config import ComponentConfig


class HalfCheetahConfig(ComponentConfig):
    """HalfCheetah on gymnasium's MuJoCo HalfCheetah-v5 model, with the paper's reward (App. L)."""

    ctrl_cost: float = Field(
        0.05, ge=0, description="Weight of the control cost ||a||^2 in the reward: 0.05 as in the paper "
        "(App. L), 0.1 in gymnasium's HalfCheetah-v5."
    )
    reset_noise: float = Field(
        0.1, ge=0, description="Scale of the start-state noise (gymnasium's reset_noise_scale: uniform on "
        "positions, Gaussian on velocities)."
    )
    horizon: int = Field(
        1000, gt=0, description="Steps per episode: 1000 as in the paper (Table 12). Shorter only for "
        "smoke tests; results with another horizon are not comparable to the paper's."
    )
