"""Config model of the Meta-World families (ML1 tasks and ML10)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from metazoo.config import ComponentConfig


class MetaWorldConfig(ComponentConfig):
    """Meta-World v3 (package ``metaworld`` 3.1.1): goals hidden from the observation, as in its ML benchmarks."""

    benchmark_seed: int | None = Field(
        None, ge=0, description="Seed of the benchmark's goal draws (Meta-World's own `seed`); empty: the "
        "run's seed, as Meta-World's make_ml_envs does."
    )
    reward_function_version: Literal["v1", "v2"] = Field(
        "v2", description="Meta-World's reward function version ('v2' is the package default)."
    )
    horizon: int = Field(
        500, gt=0, le=500, description="Steps per episode: Meta-World's max_path_length, 500. Shorter only "
        "for smoke tests; success rates with another horizon are not comparable to published ones."
    )
