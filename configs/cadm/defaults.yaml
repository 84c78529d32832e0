# CaDM (PPO / SAC) on every family: Lee et al. (2020) and their code (run_ppo_cadm.py): K=10 past pairs, M=10
# future transitions, context 10, backward coefficient 0.5, a 5-member ensemble of 4x200 swish models.
# Offline random-policy data is deducted from the family's budget (configs/families/<family>.yaml).
method:
  context_dim: 10
  history_length: 10
  future_length: 10
  back_coeff: 0.5
  ensemble_size: 5
  learning_rate: 0.0005
  batch_size: 128
presets:
  paper:
    method: {offline_steps: 50000, epochs: 50}
  cpu:
    # smaller model and ensemble so that pretraining takes well under a minute on one core
    method: {offline_steps: 5000, epochs: 10, ensemble_size: 2, dynamics_hidden: [128, 128, 128, 128]}
