"""Config models of the point-goal families."""

from __future__ import annotations

from pydantic import Field

from metazoo.config import ComponentConfig


class PointGoalConfig(ComponentConfig):
    """A 2-D point robot that must reach a goal on the unit half circle; dense reward -||position - goal||."""

    horizon: int = Field(
        20, gt=0, description="Steps per episode: 20 as in PEARL's point robot (VariBAD uses 100). At the "
        "top speed of 0.1 per step a goal at distance 1 takes 10 steps."
    )
    max_speed: float = Field(
        0.1, gt=0, description="Largest move per step along each axis: actions in [-1, 1] are clipped and "
        "scaled by it (0.1 in PEARL and VariBAD)."
    )


class PointGoalSparseConfig(PointGoalConfig):
    """The point robot with PEARL's sparse reward: 1 - ||position - goal|| within the goal radius, else 0."""

    goal_radius: float = Field(
        0.2, gt=0, description="Distance to the goal within which the sparse reward is paid (0.2 in PEARL "
        "and VariBAD)."
    )
