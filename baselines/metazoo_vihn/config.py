"""VI-HN's config: VariBAD's (the encoder and its ELBO, unchanged) plus the hypernetwork of Beck et al.
(2022/2023; jacooba/hyper)."""

from __future__ import annotations

from typing import Literal

from metazoo_varibad.config import VariBADConfig
from pydantic import Field


class VIHNConfig(VariBADConfig):
    """VariBAD's VAE settings, and the hypernetwork that turns the belief into the actor and the critic."""

    task_embed_dim: int = Field(25, gt=0, description="The normalised belief [mean, logvar] is embedded (linear + "
                                "tanh) to this size before the hypernetwork's heads (the original's latent_encoder, "
                                "policy_latent_embedding_dim).")
    hyper_layers: list[int] = Field([], description="Further hidden layers of the hypernetwork "
                                    "(hypernet_layers=[] in the original).")
    task_aware: bool = Field(True, description="False: the hypernetwork reads zeros instead of the belief (the VAE "
                             "still trains), so the policy is a generated but task-blind network; a probe of what "
                             "the belief adds, not part of VI-HN.")
    policy_input: Literal["standardised"] = Field(
        "standardised", description="VI-HN always standardises the belief by running statistics (the original's "
        "norm_latent_for_policy=True).")
    blind_input: Literal["zeros", "clock"] = Field(
        "zeros", description="What the hypernetwork reads instead of the belief when task_aware is false: zeros, "
        "or the clock (the step in the trial over the trial's length, in every belief coordinate, standardised "
        "like the belief; PPO only), which is the part of the belief that is the same for every task.")
