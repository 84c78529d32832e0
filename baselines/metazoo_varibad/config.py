"""VariBAD's config. Defaults: Zintgraf et al. (2020) and their code (lmzintgraf/varibad, the MuJoCo
``args_*_varibad.py`` files); `configs/varibad/` sets the per-family values and the preset budgets."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from metazoo.config import ComponentConfig


class VariBADConfig(ComponentConfig):
    """The VAE (GRU encoder, reward / state decoders), its online training, and the trial length."""

    episodes_per_trial: int = Field(2, gt=0, description="Episodes per task trial; the belief resets only "
                                    "when the task changes (max_rollouts_per_task=2 in the original).")
    latent_dim: int = Field(5, gt=0, description="Size of the Gaussian belief (latent_dim=5; 10 for dynamics "
                            "tasks in DESIGN §12).")
    hidden_size: int = Field(128, gt=0, description="GRU hidden size (encoder_gru_hidden_size=128).")
    action_embed: int = Field(16, gt=0, description="Action embedding size (action_embedding_size=16).")
    state_embed: int = Field(32, gt=0, description="State embedding size (state_embedding_size=32).")
    reward_embed: int = Field(16, gt=0, description="Reward embedding size (reward_embedding_size=16).")
    decode_reward: bool = Field(True, description="Use the reward decoder (decode_reward=True).")
    decode_state: bool = Field(False, description="Use the state decoder (decode_state; True for dynamics tasks).")
    decoder_layers: list[int] = Field([64, 32], description="Hidden layers of each decoder "
                                      "(reward_decoder_layers / state_decoder_layers=[64, 32]).")
    reward_weight: float = Field(1.0, ge=0, description="Weight of the reward reconstruction (rew_loss_coeff=1).")
    state_weight: float = Field(1.0, ge=0, description="Weight of the state reconstruction (state_loss_coeff=1).")
    kl_weight: float = Field(0.1, ge=0, description="Weight of the KL terms (kl_weight=0.1).")
    learning_rate: float = Field(1e-3, gt=0, description="VAE Adam learning rate (lr_vae=0.001).")
    buffer_trials: int = Field(10_000, gt=0, description="Complete trials kept in the VAE buffer "
                               "(size_vae_buffer=10000 trajectories).")
    batch_trials: int = Field(10, gt=0, description="Trials per VAE update (vae_batch_num_trajs=10).")
    subsample_elbos: int = Field(50, ge=0, description="ELBO terms (prefixes) sampled per trial "
                                 "(vae_subsample_elbos=50; 0: every prefix).")
    subsample_decodes: int = Field(50, ge=0, description="Reconstruction targets sampled per trial "
                                   "(vae_subsample_decodes=50; 0: the whole trial).")
    update_every: int = Field(200, gt=0, description="Env steps between VAE calls (the original: one call per "
                              "policy update of 16 x 200-800 frames; more often here, budgets being smaller).")
    updates: int = Field(1, gt=0, description="VAE gradient steps per call (num_vae_updates: 1 on the MuJoCo "
                         "tasks, 3-5 elsewhere); the run's total goes into results.json (method_summary.vae_updates).")
    policy_input: Literal["raw", "standardised"] = Field(
        "raw", description="What the policy reads besides the state: the belief [mean, logvar] as the encoder gives "
        "it ('raw'), or standardised by running statistics of the beliefs it acts on ('standardised', the "
        "original's norm_latent_for_policy=True, without its tanh embedding layer).")
