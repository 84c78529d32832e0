"""EMERALD's config. Defaults: the paper's Tables 10 and 11 (Pendulum column); `configs/` sets the
other families' values and the budgets of the `paper` and `cpu` presets."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from metazoo.config import ComponentConfig


class EmeraldConfig(ComponentConfig):
    """The ARM (psi, tau, rho, phi), its offline training, and what the policy sees."""

    latent_dim: int = Field(8, gt=0, description="Size of the abstract state x (Table 10 'Latent Dim'; for "
                            "Pendulum the table's 2 loses state information, 8 is the released code's value).")
    context_dim: int = Field(12, gt=0, description="Size of the task embedding z (Table 10 'Context Dim').")
    hidden_dim: int = Field(32, gt=0, description="Hidden size of psi, tau and the LSTM (Table 10).")
    reward_hidden_dim: int = Field(8, gt=0, description="Hidden size of rho (Table 10 'Hidden Dim rho').")
    psi_layers: int = Field(3, gt=0, description="Hidden layers of psi (the released code uses 3).")
    tau_layers: int = Field(3, gt=0, description="Hidden layers of tau (a 'deep MLP', App. G).")
    history_length: int = Field(100, gt=0, description="H, past transitions phi sees (Table 11).")
    learning_rate: float = Field(1e-4, gt=0, description="ARM Adam learning rate (Table 10).")
    weight_decay: float = Field(1e-5, ge=0, description="ARM weight decay (Table 10).")
    transition_weight: float = Field(1.0, ge=0, description="Weight of the latent transition loss (Table 11).")
    reward_weight: float = Field(1.0, ge=0, description="Weight of the reward loss (Table 11).")
    beta: float = Field(0.01, ge=0, description="Weight of the regulariser (Table 11 'Regularization').")
    c_d: float = Field(0.1, gt=0, description="C_d of the regulariser (unspecified in the paper; 0.1 in the code).")
    reconstruction_weight: float = Field(
        0.0, ge=0, description="Weight of a state-reconstruction loss, the mean squared error of a decoder D(x) "
        "against the standardised state (not in the paper, which has no decoder: 0 builds none). Asks x to keep "
        "state coordinates that predict neither the reward nor x's own next value.")
    offline_steps: int = Field(50_000, gt=0, description="Random-policy transitions for ARM training "
                               "(App. M); deducted from the total budget.")
    offline_tasks: int = Field(11, gt=0, description="Training tasks the offline data is split over "
                               "(Table 10 '# Envs').")
    epochs: int = Field(3000, gt=0, description="Passes over the offline data (Table 11 'Train Epochs').")
    batch_size: int = Field(256, gt=0, description="ARM minibatch size (Table 11).")
    max_minutes: float = Field(0.0, ge=0, description="Stop ARM training after this many minutes (0: no limit).")
    task_aware: bool = Field(True, description="False gives the task-agnostic ablation of Fig. 5 (z = 0).")
    train_encoder: bool = Field(True, description="Train phi jointly (paper); False detaches z as the "
                                "released code does, leaving phi random.")
    regulariser: Literal["pairwise", "frobenius"] = Field(
        "pairwise", description="'pairwise': mean of exp(-C_d ||psi(s+)-psi(s-)||^2) over random pairs "
        "(paper); 'frobenius': exp(-C_d ||X+ - X-||_F) over the batch (released code).")
    context: Literal["task", "trailing"] = Field(
        "task", description="Where z comes from in ARM training. 'task' (paper, Algorithm 1): one z per group "
        "of samples of one task, from a window of that task's transitions that neither contains nor "
        "immediately precedes the group's samples. 'trailing': each sample's own trailing window (lets phi "
        "pass r_{t-1} and s_t through z; kept as an ablation). Policy time always uses the trailing window.")
    context_groups: int = Field(8, gt=0, description="Task groups per ARM minibatch with context 'task', each "
                                "of batch_size // context_groups samples sharing one z (the paper: 1).")
    phi_readout: Literal["last", "mean"] = Field(
        "last", description="z from the LSTM's hidden state after the last row of the window ('last', App. G) or "
        "from the mean of its hidden states over the window's rows ('mean').")
    context_input: Literal["transition", "change"] = Field(
        "transition", description="What phi reads of each context transition, standardised: 'transition' the row "
        "[s, a, r, s'] (paper); 'change' [s, a, r, s' - s], the same information with the state change, where a "
        "task's dynamics show, at its own scale instead of a small difference of two large columns.")
    target: Literal["online", "detached"] = Field(
        "online", description="psi(s', z) in the transition loss: 'online' gets gradients (paper); 'detached' "
        "stops them, so the transition loss cannot be met by shrinking x (as in self-predictive methods).")
    mix_tasks: bool = Field(True, description="Batches (or task groups) come in shuffled task order (True) or "
                            "walk tasks one after another (False, the released code).")
    policy_input: Literal["raw", "standardised"] = Field(
        "raw", description="What the policy sees of x: 'raw' x = psi(s, z) (paper); 'standardised' x shifted and "
        "scaled per coordinate by its mean and std over the offline data (fixed after the ARM fit; an invertible "
        "affine map, so the same information), for policies whose first layer saturates on x's offsets.")
    episodes_per_trial: int = Field(1, gt=0, description="Episodes per task trial; phi's history resets "
                                    "at every trial (Algorithm 2 resets per episode).")
