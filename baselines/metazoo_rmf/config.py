"""RMF-RL's config. Defaults: Ni et al. (2022) and its released code (twni2016/pomdp-baselines,
`configs/meta/*/rnn.yml`); `configs/rmf/` sets the presets."""

from __future__ import annotations

from pydantic import Field

from metazoo.config import ComponentConfig


class RMFConfig(ComponentConfig):
    """Separate recurrent encoders for actor and critic, trained end to end by the RL loss."""

    sequence_length: int = Field(64, gt=0, description="Steps of a trial per chunk the GRUs are unrolled over when "
                                 "learning (the paper's 64-step sampled sequences); the hidden state is carried "
                                 "through the whole trial when acting. SAC samples chunks, PPO cuts its rollouts.")
    burn_in: int = Field(8, ge=0, description="SAC: steps before each chunk (of its trial) that refresh the stored "
                         "hidden state with the current weights, without loss (R2D2's burn-in).")
    hidden_size: int = Field(128, gt=0, description="GRU hidden size (`rnn_hidden_size: 128`).")
    action_embedding: int = Field(16, gt=0, description="Embedding of a_{t-1} (`action_embedding_size: 16`).")
    reward_embedding: int = Field(16, gt=0, description="Embedding of r_{t-1} (`reward_embedding_size: 16`).")
    obs_embedding: int = Field(32, gt=0, description="Embedding of o_t, in the GRU input and in the shortcut "
                               "branch beside the hidden state (`observ_embedding_size: 32`).")
    episodes_per_trial: int = Field(2, gt=0, description="Episodes a task is kept for; the GRU's history spans "
                                    "the trial (`max_rollouts_per_task: 2`).")
