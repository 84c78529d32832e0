"""RNN-HN's config. Defaults: Beck et al. (2022/2023, "Hypernetworks in Meta-RL") and their code
(jacooba/hyper, config/default_conf.py); `configs/rnn-hn/` sets per-family values and preset budgets."""

from __future__ import annotations

from pydantic import Field

from metazoo.config import ComponentConfig


class RNNHNConfig(ComponentConfig):
    """The recurrent task encoder, the hypernetwork, and the history it reads."""

    episodes_per_trial: int = Field(2, gt=0, description="Episodes per task trial; the history resets only when "
                                    "the task changes (the code base's BAMDP trials, as VariBAD).")
    sequence_length: int = Field(64, gt=0, description="Steps of a trial per chunk the encoder's GRU is unrolled "
                                 "over when learning; its state is carried through the whole trial when acting, as "
                                 "the original's. SAC samples chunks, PPO cuts its rollouts into them.")
    burn_in: int = Field(8, ge=0, description="SAC: steps before each chunk (of its trial) that refresh the stored "
                         "hidden state with the current weights, without loss (R2D2's burn-in).")
    hidden_size: int = Field(128, gt=0, description="GRU hidden size (encoder_gru_hidden_size=128, as VariBAD).")
    task_embed_dim: int = Field(25, gt=0, description="Size of the task embedding the hypernetwork reads (25).")
    hyper_layers: list[int] = Field([], description="Hidden layers of the hypernetwork between the embedding and "
                                    "its heads (hypernet_layers=[] in the original).")
