"""Config models of the classic-control families."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from metazoo.config import ComponentConfig


class CartPoleConfig(ComponentConfig):
    """CartPole with push force f and pole half-length l varied (CaDM's protocol)."""

    failure_reward: float = Field(
        0.0, description="Reward of the step that drops the pole: 0 as in the paper's indicator reward "
        "(App. L), 1 as in gymnasium."
    )


class PendulumConfig(ComponentConfig):
    """Pendulum with mass m and length l varied (CaDM's protocol)."""

    start: Literal["anywhere", "bottom"] = Field(
        "anywhere", description="Initial state: 'anywhere' as gymnasium (angle and speed uniform), or "
        "'bottom' (hanging down, small noise: every episode is a swing-up)."
    )
