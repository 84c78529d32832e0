"""Stacked's config. Defaults: Lee et al. (2020, CaDM), whose "Stacked PPO" baseline feeds the policy the
state and the last K=10 transitions; `configs/stacked/` sets the budgets of the `paper` and `cpu` presets."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from metazoo.config import ComponentConfig


class StackedConfig(ComponentConfig):
    """The window of past transitions the policy sees next to the state."""

    history_length: int = Field(10, gt=0, description="K, past transitions stacked into the observation "
                                "(Lee et al., 2020: K=10, the same history as CaDM's context).")
    reset_on: Literal["episode", "trial"] = Field(
        "episode", description="When the window empties: at every episode (Lee et al., 2020) or at every "
        "task trial of episodes_per_trial episodes.")
    episodes_per_trial: int = Field(1, gt=0, description="Episodes per task trial (1: a new task every "
                                    "episode, CaDM's protocol).")
    include_mask: bool = Field(True, description="Also give the policy the validity mask of the window "
                               "rows (False: zero padding only, as a plain flattened stack).")
