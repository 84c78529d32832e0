"""CaDM's config. Defaults: Lee et al. (2020), "Context-aware Dynamics Model for Generalization in
Model-Based RL", and its code (younggyoseo/CaDM, run_scripts/model_free/run_ppo_cadm.py);
`configs/cadm/` sets the budgets of the `paper` and `cpu` presets."""

from __future__ import annotations

from pydantic import Field

from metazoo.config import ComponentConfig


class CadmConfig(ComponentConfig):
    """The context encoder, the forward / backward dynamics models, their offline training, and the policy input."""

    context_dim: int = Field(10, gt=0, description="Size of the context c (CaDM: context_out_dim=10).")
    context_hidden: list[int] = Field([256, 128, 64], description="Hidden sizes of the context encoder MLP "
                                      "(CaDM: (256, 128, 64), ReLU, linear output).")
    history_length: int = Field(10, gt=0, description="K, past (delta s, a) pairs the context sees (CaDM: 10).")
    future_length: int = Field(10, gt=0, description="M, next transitions each context must predict (CaDM: 10).")
    back_coeff: float = Field(0.5, ge=0, description="Weight of the backward dynamics loss (CaDM: 0.5; 0 disables "
                              "the backward model).")
    dynamics_hidden: list[int] = Field([200, 200, 200, 200], description="Hidden sizes of the forward and backward "
                                       "dynamics MLPs (CaDM: 4 x 200, swish).")
    ensemble_size: int = Field(5, gt=0, description="Ensemble members (CaDM: 5, bootstrapped); the policy reads "
                               "member 0's context, as CaDM's PPO does.")
    probabilistic: bool = Field(True, description="Forward model outputs a Gaussian (mean, log-variance) trained by "
                                "NLL (CaDM's default, PETS-style); False: deterministic, MSE.")
    dynamics_weight_decays: list[float] = Field(
        [2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4], description="L2 coefficient per dynamics layer (CaDM's values).")
    context_weight_decays: list[float] = Field(
        [2.5e-5, 5e-5, 7.5e-5, 7.5e-5], description="L2 coefficient per context-encoder layer (CaDM gives 3 for its "
        "3 hidden layers; the 4th is the output layer's).")
    learning_rate: float = Field(5e-4, gt=0, description="Adam learning rate of the model (CaDM: --lr 0.0005).")
    batch_size: int = Field(128, gt=0, description="Minibatch size per ensemble member (CaDM: 128).")
    offline_steps: int = Field(50_000, gt=0, description="Random-policy transitions for model training; deducted "
                               "from the total budget (EMERALD paper App. M: every method sees the same total).")
    offline_tasks: int = Field(0, ge=0, description="Training tasks the offline data is split over (0: all of them).")
    epochs: int = Field(50, gt=0, description="Passes over the offline data (chosen: CaDM refits a fixed number of "
                        "epochs per iteration of its model-based loop).")
    max_minutes: float = Field(0.0, ge=0, description="Stop model training after this many minutes (0: no limit).")
    episodes_per_trial: int = Field(1, gt=0, description="Episodes per task trial; CaDM's history resets every "
                                    "episode regardless.")
