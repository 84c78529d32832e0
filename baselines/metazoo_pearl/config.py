"""PEARL's config. Defaults: Rakelly et al. (2019) and its released code (katerakelly/oyster,
`configs/default.py` and `launch_experiment.py`); `configs/pearl/` sets the presets."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from metazoo.config import ComponentConfig


class PearlConfig(ComponentConfig):
    """The probabilistic context encoder q(z | c), its KL weight, and the context the policy infers z from."""

    latent_dim: int = Field(5, gt=0, description="Size of z (oyster `latent_size=5`).")
    encoder_hidden: list[int] = Field([200, 200, 200], min_length=1, description="Hidden sizes of the "
                                      "per-transition MLP encoder (oyster `MlpEncoder(hidden_sizes=[200, 200, 200])`).")
    context_size: int = Field(64, gt=0, description="Transitions in the context c (oyster `embedding_batch_size"
                              "=64`; the paper uses 64-100): while acting, the last N of the current trial.")
    context: Literal["trailing", "task"] = Field(
        "trailing", description="The context SAC learns from: 'trailing', each sampled transition's own window, "
        "the last context_size transitions before it, as when acting; 'task', oyster's: batches drawn "
        "context_groups trials at a time, each trial's context_size transitions drawn at random from its stored "
        "data, one posterior per trial; faster, and level or worse in the ledger (docs/methods/pearl.md). 'task' "
        "needs SAC (PPO learns from its rollout, as it acted).")
    context_groups: int = Field(16, gt=0, description="With context 'task': trials per SAC batch, each with its "
                                "own context (oyster `meta_batch=16`).")
    kl_weight: float = Field(0.1, ge=0, description="Weight of KL(q(z|c) || N(0, I)) added to the critic "
                             "(value) loss for the encoder (oyster `kl_lambda=0.1`).")
    use_next_obs: bool = Field(True, description="Context rows are (s, a, r, s') instead of (s, a, r); oyster "
                               "turns `use_next_obs_in_context` on for dynamics-varying tasks.")
    min_variance: float = Field(1e-7, gt=0, description="Lower clamp of each factor's variance (oyster's "
                                "`_product_of_gaussians`).")
    episodes_per_trial: int = Field(1, gt=0, description="Episodes a task is kept for; the context is emptied "
                                    "at every trial, so with k > 1 it carries over into later episodes.")
